<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-17T02:45:51.142096+00:00 by Eclipse SUMO libsumo 1.28.0
<libsumoConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/libsumoConfiguration.xsd">

    <input>
        <net-file value="build/sumo/grid.net.xml"/>
        <route-files value="build/sumo/grid.rou.xml"/>
    </input>

    <output>
        <statistic-output value="/work/main/build/sumo/stats.xml"/>
    </output>

    <time>
        <step-length value="0.1"/>
    </time>

    <processing>
        <collision.action value="warn"/>
        <collision.check-junctions value="true"/>
    </processing>

    <report>
        <error-log value="/work/main/build/sumo/sumo-warnings.log"/>
        <no-step-log value="true"/>
    </report>

    <random_number>
        <seed value="1"/>
    </random_number>

</libsumoConfiguration>
-->

<statistics xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/statistic_file.xsd">
    <performance clockBegin="1797475551.15" clockEnd="1797475555.48" clockDuration="4.33" traciDuration="20.73" realTimeFactor="27.70" vehicleUpdatesPerSecond="7525.62" personUpdatesPerSecond="0.00" begin="0.00" end="120.00" duration="120.00"/>
    <vehicles loaded="60" inserted="60" running="22" waiting="0"/>
    <teleports total="0" jam="0" yield="0" wrongLane="0"/>
    <safety collisions="34" emergencyStops="1" emergencyBraking="104"/>
    <persons loaded="0" running="0" jammed="0"/>
    <personTeleports total="0" abortWait="0" wrongDest="0"/>
</statistics>
