<?xml version="1.0" encoding="UTF-8"?>
<!-- One 3.5 m lane per direction, right-hand traffic; the same edges as priority_crossing (the edge priorities matter only when the light is off). Each lane lies to the right of its
     node-to-node line (spreadType="right"), so:
       x axis (priority 3): eastbound lanes centre y = -1.75, westbound y = +1.75
       y axis (priority 1): northbound lanes centre x = +1.75, southbound x = -1.75
     Edge ids read "<arm>_in" (towards the centre) and "<arm>_out" (away from it).
     speed = 13.89 m/s (50 km/h) is the posted limit; the vehicles' own maxSpeed keeps them at 10 m/s. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <!-- priority road -->
    <edge id="west_in"   from="west"   to="centre" priority="3" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
    <edge id="east_out"  from="centre" to="east"   priority="3" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
    <edge id="east_in"   from="east"   to="centre" priority="3" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
    <edge id="west_out"  from="centre" to="west"   priority="3" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
    <!-- give-way road -->
    <edge id="south_in"  from="south"  to="centre" priority="1" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
    <edge id="north_out" from="centre" to="north"  priority="1" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
    <edge id="north_in"  from="north"  to="centre" priority="1" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
    <edge id="south_out" from="centre" to="south"  priority="1" numLanes="1" width="3.5" speed="13.89" spreadType="right"/>
</edges>
