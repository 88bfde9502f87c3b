<?xml version="1.0" encoding="UTF-8"?>
<!-- Signalised orthogonal crossing of two roads (the geometry of priority_crossing) with one lane per direction; junction centre at (0, 0).
     Coordinates are metres and are kept as written: build with offset.disable-normalization
     (see ../build.sh). Each arm is 150 m long. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <!-- type="traffic_light": the links from the higher-priority road (the x axis) are major and
         those from the lower-priority road (the y axis) are minor (link state "m"): a vehicle on
         the give-way road drives on only if it can pass before the vehicles on the priority road.
         How far ahead those drivers can see the priority road is set in priority_crossing.con.xml. -->
    <node id="centre" x="0.0"    y="0.0"    type="traffic_light"/>
    <node id="west"   x="-150.0" y="0.0"    type="dead_end"/>
    <node id="east"   x="150.0"  y="0.0"    type="dead_end"/>
    <node id="south"  x="0.0"    y="-150.0" type="dead_end"/>
    <node id="north"  x="0.0"    y="150.0"  type="dead_end"/>
</nodes>
