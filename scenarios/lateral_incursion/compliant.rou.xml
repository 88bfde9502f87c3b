<?xml version="1.0" encoding="UTF-8"?>
<!-- Lateral incursion, compliant variant.
     Net: sumo_nets/two_lane_road (x axis, eastbound lane "east" centre y = -1.825,
     westbound lane "west" centre y = +1.825, both lanes 3.65 m, posted limit 17.88 m/s = 40 mph).
     The ego drives east, the other vehicle comes towards it in the opposite lane, keeps its lane
     centre and its speed, and passes the ego.

     departPos is where SUMO puts the FRONT bumper, measured along the lane from its start:
       east lane starts at x = -100 and runs towards +x: front x = departPos - 100
       west lane starts at x = +500 and runs towards -x: front x = 500 - departPos
     and the footprint centre is half a car length (2.1 m) behind the front bumper. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">

    <!-- Passenger car, 4.2 m x 1.72 m. sigma="0" (no random dawdling), speedFactor 1 with no
         deviation and maxSpeed 17.88: SUMO's own driver holds exactly 17.88 m/s on this road. -->
    <vType id="car" vClass="passenger" length="4.2" width="1.72" minGap="2.5"
           accel="2.6" decel="4.5" emergencyDecel="9.0" sigma="0"
           maxSpeed="17.88" speedFactor="1" speedDev="0"/>

    <route id="eastbound" edges="east"/>
    <route id="westbound" edges="west"/>

    <!-- Ego: footprint centre at x = 0, so front bumper at x = 2.1 and departPos = 2.1 + 100 = 102.1.
         aif.controller marks the vehicle the active inference driver controls;
         aif.v_des is its desired speed (m/s), the 40 mph of the scenario. -->
    <vehicle id="ego" type="car" route="eastbound" depart="0" departLane="0"
             departPos="102.1" departSpeed="17.88">
        <param key="aif.controller" value="active_inference"/>
        <param key="aif.v_des" value="17.88"/>
    </vehicle>

    <!-- Other vehicle: footprint centre at x = 200 (200 m ahead of the ego), heading west, so its
         front bumper is at x = 197.9 and departPos = 500 - 197.9 = 302.1. -->
    <vehicle id="other" type="car" route="westbound" depart="0" departLane="0"
             departPos="302.1" departSpeed="17.88"/>
</routes>
