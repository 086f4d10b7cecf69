<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-16T22:59:35.304128+00:00 by Eclipse SUMO libsumo 1.28.0
<libsumoConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/libsumoConfiguration.xsd">

    <input>
        <net-file value="/work/main/build/pyenv/lib/python3.11/site-packages/sumo/tools/game/bs3d/bs.net.xml"/>
        <route-files value="build/sumo-city/bs.rou.xml"/>
    </input>

    <output>
        <statistic-output value="/work/main/build/sumo-city/stats.xml"/>
    </output>

    <time>
        <step-length value="0.1"/>
    </time>

    <processing>
        <collision.action value="warn"/>
        <collision.check-junctions value="true"/>
    </processing>

    <report>
        <no-warnings value="true"/>
        <no-step-log value="true"/>
    </report>

    <random_number>
        <seed value="1"/>
    </random_number>

</libsumoConfiguration>
-->

<statistics xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/statistic_file.xsd">
    <performance clockBegin="1797461975.38" clockEnd="1797462138.07" clockDuration="162.69" traciDuration="2290.32" realTimeFactor="2.21" vehicleUpdatesPerSecond="3830.37" personUpdatesPerSecond="0.00" begin="0.00" end="360.00" duration="360.00"/>
    <vehicles loaded="375" inserted="375" running="240" waiting="0"/>
    <teleports total="5" jam="0" yield="5" wrongLane="0"/>
    <safety collisions="864" emergencyStops="96" emergencyBraking="2573"/>
    <persons loaded="0" running="0" jammed="0"/>
    <personTeleports total="0" abortWait="0" wrongDest="0"/>
</statistics>
