<?xml version="1.0" encoding="UTF-8"?>
<!-- Red-light runner, compliant variant: at a signalised crossing the ego has green, the other
     vehicle comes from the ego's right, faces red and stops at its stop line.
     Net: sumo_nets/signal_crossing (the geometry of priority_crossing with a traffic light whose
     fixed-time program is in signal_crossing.tll.xml): junction centre at (0, 0), lanes 3.5 m,
       x axis: west_in -> east_out, eastbound lane centre y = -1.75, green 0-20 s, yellow 20-23 s
       y axis: south_in -> north_out, northbound lane centre x = +1.75, red 0-25 s
     Both incoming lanes start 150 m from the centre and end at the stop line, 7.5 m from it.

     departPos is where SUMO puts the FRONT bumper, measured along the lane from its start:
       west_in:  front x = departPos - 150        south_in: front y = departPos - 150
     and the footprint centre is half a car length (2.1 m) behind the front bumper. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">

    <!-- Passenger car, 4.2 m x 1.72 m. sigma="0", speedFactor 1 without deviation and
         maxSpeed 10: SUMO's own driver holds exactly 10 m/s unless it has to brake. -->
    <vType id="ego_car" vClass="passenger" length="4.2" width="1.72" minGap="2.5"
           accel="2.6" decel="4.5" emergencyDecel="9.0" sigma="0"
           maxSpeed="10" speedFactor="1" speedDev="0"/>

    <!-- The other vehicle: the same car. decel="2.5" is the deceleration SUMO's driver plans its
         stop at the red light with (it brakes as late as that allows). -->
    <vType id="other_car" vClass="passenger" length="4.2" width="1.72" minGap="2.5"
           accel="2.6" decel="2.5" emergencyDecel="9.0" sigma="0"
           maxSpeed="10" speedFactor="1" speedDev="0" impatience="0"/>

    <route id="eastbound" edges="west_in east_out"/>
    <route id="northbound" edges="south_in north_out"/>

    <!-- Ego: footprint centre at x = -65 (65 m before the junction centre), front bumper at
         x = -62.9, so departPos = 150 - 62.9 = 87.1. aif.v_des is its desired speed (m/s). -->
    <vehicle id="ego" type="ego_car" route="eastbound" depart="0" departLane="0"
             departPos="87.1" departSpeed="10">
        <param key="aif.controller" value="active_inference"/>
        <param key="aif.v_des" value="10"/>
    </vehicle>

    <!-- Other vehicle: footprint centre at y = -68.25, front bumper at y = -66.15, so
         departPos = 150 - 66.15 = 83.85. At 10 m/s it would reach the centre 0.33 s after the
         ego. -->
    <vehicle id="other" type="other_car" route="northbound" depart="0" departLane="0"
             departPos="83.85" departSpeed="10"/>
</routes>
