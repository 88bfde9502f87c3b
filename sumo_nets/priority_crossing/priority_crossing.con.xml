<?xml version="1.0" encoding="UTF-8"?>
<!-- Connections of the give-way road (all its straight, right and left links).
     netconvert would build the same connections by itself; they are listed here only to set
     visibility: the distance (m) before the junction from which a driver on the give-way road can
     see the traffic on the priority road. SUMO's default is 4.5 m, and with it a driver on a minor
     link slows down on every approach (to a speed at which it could still stop after seeing a
     foe 4.5 m before the junction), whether or not a foe is coming. This crossing has an
     unobstructed view along the whole arm (150 m), so vehicles on the give-way road keep their
     speed when the priority road is clear and brake only for an actual foe.
     Note: listing connections for an edge replaces all of netconvert's own connections of that
     edge, so every link of south_in and north_in is listed. -->
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <!-- northbound, from the south arm -->
    <connection from="south_in" to="north_out" fromLane="0" toLane="0" visibility="150"/>
    <connection from="south_in" to="east_out"  fromLane="0" toLane="0" visibility="150"/>
    <connection from="south_in" to="west_out"  fromLane="0" toLane="0" visibility="150"/>
    <!-- southbound, from the north arm -->
    <connection from="north_in" to="south_out" fromLane="0" toLane="0" visibility="150"/>
    <connection from="north_in" to="west_out"  fromLane="0" toLane="0" visibility="150"/>
    <connection from="north_in" to="east_out"  fromLane="0" toLane="0" visibility="150"/>
</connections>
