<?xml version="1.0" encoding="UTF-8"?>
<!-- A SUMO lead vehicle that slows down, stops for 4 s and drives on, with the ego behind it.
     Net: sumo_nets/bendy_road (one 3.5 m lane per direction; the eastbound lane "east_0" runs
     straight for 100 m, bends left with radius 150 m over 30 deg, runs straight for 60 m, bends
     back right with radius 150 m and runs straight to its end, 467.1 m along the lane).

     departPos is where SUMO puts the FRONT bumper, measured along the lane from its start. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">

    <!-- Passenger car, 4.2 m x 1.72 m, SUMO's driver without random dawdling. -->
    <vType id="car" vClass="passenger" length="4.2" width="1.72" minGap="2.5"
           accel="2.6" decel="4.5" emergencyDecel="9.0" sigma="0"
           maxSpeed="20" speedFactor="1" speedDev="0"/>

    <!-- The lead: front bumper 60 m along the lane at 15 m/s (35.8 m of road between the ego's
         front and its rear: 2.4 s at 15 m/s). SUMO's driver brakes for its stop in the first bend
         (front bumper at 150 m, at most 4.5 m/s^2), stands 4 s, then accelerates to 15 m/s and
         drives to the end of the road. Listed first: SUMO inserts
         vehicles in file order. -->
    <vehicle id="lead" type="car" depart="0" departLane="0" departPos="60" departSpeed="15">
        <route edges="east"/>
        <stop lane="east_0" endPos="150" duration="4"/>
    </vehicle>

    <!-- Ego: front bumper 20 m along the lane at its desired speed aif.v_des = 15 m/s (below the
         lane's limit of 16.67 m/s). Its trip ends 240 m along the lane, in the second bend
         (arrivalPos). -->
    <vehicle id="ego" type="car" depart="0" departLane="0" departPos="20" departSpeed="15"
             arrivalPos="240">
        <route edges="east"/>
        <param key="aif.controller" value="active_inference"/>
        <param key="aif.v_des" value="15"/>
    </vehicle>
</routes>
