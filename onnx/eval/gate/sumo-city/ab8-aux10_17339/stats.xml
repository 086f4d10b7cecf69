<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-17T07:49:53.977091+00:00 by Eclipse SUMO libsumo 1.28.0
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
    <performance clockBegin="1797493794.18" clockEnd="1797494078.18" clockDuration="284.00" traciDuration="2772.80" realTimeFactor="1.27" vehicleUpdatesPerSecond="2102.61" personUpdatesPerSecond="0.00" begin="0.00" end="360.00" duration="360.00"/>
    <vehicles loaded="375" inserted="374" running="217" waiting="1"/>
    <teleports total="6" jam="0" yield="6" wrongLane="0"/>
    <safety collisions="866" emergencyStops="43" emergencyBraking="2740"/>
    <persons loaded="0" running="0" jammed="0"/>
    <personTeleports total="0" abortWait="0" wrongDest="0"/>
</statistics>
