<?xml version="1.0" encoding="UTF-8"?>
<!-- One 3.65 m lane in each direction, right-hand traffic.
     spreadType="right" (the netconvert default, written out for clarity) puts each edge's lane to
     the right of the node-to-node line y = 0:
       east (eastbound) lane: centre y = -1.825, spans y in [-3.65, 0]
       west (westbound) lane: centre y = +1.825, spans y in [0, +3.65]
     speed = 17.88 m/s is the 40 mph posted limit. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="east" from="west_end" to="east_end" numLanes="1" width="3.65" speed="17.88" priority="1" spreadType="right"/>
    <edge id="west" from="east_end" to="west_end" numLanes="1" width="3.65" speed="17.88" priority="1" spreadType="right"/>
</edges>
