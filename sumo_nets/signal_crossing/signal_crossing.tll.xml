<?xml version="1.0" encoding="UTF-8"?>
<!-- Fixed-time program of the crossing's traffic light (cycle 50 s, starting at t = 0).
     One character per link, in SUMO's link-index order:
        0-2  north_in  (right, straight, left)      3-5  east_in  (right, straight, left)
        6-8  south_in  (right, straight, left)      9-11 west_in  (right, straight, left)
     G: green with priority, g: green, yield to oncoming (left turns), y: yellow, r: red.
     The x axis (east_in, west_in) has green first; the y axis (north_in, south_in) after it. -->
<tlLogics xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/tllogic_file.xsd">
    <tlLogic id="centre" type="static" programID="0" offset="0">
        <phase duration="20" state="rrrGGgrrrGGg"/>  <!-- x axis green,  0-20 s -->
        <phase duration="3"  state="rrryyyrrryyy"/>  <!-- x axis yellow, 20-23 s -->
        <phase duration="2"  state="rrrrrrrrrrrr"/>  <!-- all red,       23-25 s -->
        <phase duration="20" state="GGgrrrGGgrrr"/>  <!-- y axis green,  25-45 s -->
        <phase duration="3"  state="yyyrrryyyrrr"/>  <!-- y axis yellow, 45-48 s -->
        <phase duration="2"  state="rrrrrrrrrrrr"/>  <!-- all red,       48-50 s -->
    </tlLogic>
</tlLogics>
