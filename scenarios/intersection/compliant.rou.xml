<?xml version="1.0" encoding="UTF-8"?>
<!-- Intersection with priority, compliant variant: the other vehicle on the give-way road
     brakes for the ego, lets it pass first, then crosses.
     Net: sumo_nets/priority_crossing, junction centre at (0, 0), lanes 3.5 m.
       priority road along x: west_in -> east_out, eastbound lane centre y = -1.75
       give-way road along y: south_in -> north_out, northbound lane centre x = +1.75
       (the other vehicle comes from the ego's right)
     Both incoming lanes start 150 m from the centre and end at the junction edge, 7.5 m from it.

     departPos is where SUMO puts the FRONT bumper, measured along the lane from its start:
       west_in:  front x = departPos - 150        south_in: front y = departPos - 150
     and the footprint centre is half a car length (2.1 m) behind the front bumper. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">

    <!-- Passenger car, 4.2 m x 1.72 m. sigma="0", speedFactor 1 without deviation and
         maxSpeed 10: SUMO's own driver holds exactly 10 m/s unless it has to brake. -->
    <vType id="ego_car" vClass="passenger" length="4.2" width="1.72" minGap="2.5"
           accel="2.6" decel="4.5" emergencyDecel="9.0" sigma="0"
           maxSpeed="10" speedFactor="1" speedDev="0"/>

    <!-- The other vehicle: the same car. decel is the deceleration SUMO's driver plans its stops
         with, and it brakes as late as that allows: with the default 4.5 m/s^2 it would start
         braking for the ego only about 4.9 s into the run (20 m before the centre). decel="1.3"
         makes it ease off early and gently, from about 2.1 s, as in the paper.
         impatience="0": it never forces its way in after waiting. -->
    <vType id="other_car" vClass="passenger" length="4.2" width="1.72" minGap="2.5"
           accel="2.6" decel="1.3" emergencyDecel="9.0" sigma="0"
           maxSpeed="10" speedFactor="1" speedDev="0" impatience="0"/>

    <route id="eastbound" edges="west_in east_out"/>
    <route id="northbound" edges="south_in north_out"/>

    <!-- Ego on the priority road: footprint centre at x = -65 (65 m before the junction centre),
         front bumper at x = -62.9, so departPos = 150 - 62.9 = 87.1.
         aif.controller marks the vehicle the active inference driver controls;
         aif.v_des is its desired speed (m/s). -->
    <vehicle id="ego" type="ego_car" route="eastbound" depart="0" departLane="0"
             departPos="87.1" departSpeed="10">
        <param key="aif.controller" value="active_inference"/>
        <param key="aif.v_des" value="10"/>
    </vehicle>

    <!-- Other vehicle on the give-way road: footprint centre at y = -68.25 (3.25 m further from
         the centre than the ego), front bumper at y = -66.15, so departPos = 150 - 66.15 = 83.85.
         At 10 m/s both would reach the centre within 0.33 s of each other. -->
    <vehicle id="other" type="other_car" route="northbound" depart="0" departLane="0"
             departPos="83.85" departSpeed="10"/>
</routes>
