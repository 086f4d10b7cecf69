<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-13 10:46:28.478465 by Eclipse SUMO randomTrips.py v1.28.0
<configuration>
    <net-file value="/work/main/onnx/datasets/v1/maps/gen_roundabout_r40_5arm_2lane.net.xml"/>
    <output-trip-file value="/work/main/onnx/datasets/v1/_work/runs/gen_roundabout_r40_5arm_2lane_train_0/trips.xml"/>
    <trip-attributes value="type=&quot;mix&quot; departLane=&quot;best&quot; departSpeed=&quot;max&quot;"/>
    <fringe-factor value="5"/>
    <allow-fringe.min-length value="20.0"/>
    <edge-permission value="passenger"/>
    <seed value="148592"/>
    <min-distance value="50.0"/>
    <end value="570.0"/>
    <period value="5.6703 4.0472 6.6667"/>
    <random-depart value="True"/>
</configuration>
-->

<!-- generated on 2026-12-13T10:46:28.465113+00:00 by Eclipse SUMO duarouter 1.28.0
<duarouterConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/duarouterConfiguration.xsd">

    <input>
        <net-file value="/work/main/onnx/datasets/v1/maps/gen_roundabout_r40_5arm_2lane.net.xml"/>
        <route-files value="/work/main/onnx/datasets/v1/_work/runs/gen_roundabout_r40_5arm_2lane_train_0/trips.xml"/>
    </input>

    <output>
        <output-file value="routes.rou.xml"/>
        <alternatives-output value="NUL"/>
    </output>

    <report>
        <no-warnings value="true"/>
        <ignore-errors value="true"/>
        <no-step-log value="true"/>
    </report>

</duarouterConfiguration>
-->

<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <vehicle id="0" type="mix" depart="0.57" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="1" type="mix" depart="13.39" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="2" type="mix" depart="32.79" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="3" type="mix" depart="32.89" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="4" type="mix" depart="34.62" departLane="best" departSpeed="max">
        <route edges="in1 ring1 out2"/>
    </vehicle>
    <vehicle id="5" type="mix" depart="37.63" departLane="best" departSpeed="max">
        <route edges="in3 ring3 out4"/>
    </vehicle>
    <vehicle id="6" type="mix" depart="39.16" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="7" type="mix" depart="62.49" departLane="best" departSpeed="max">
        <route edges="out3"/>
    </vehicle>
    <vehicle id="8" type="mix" depart="78.39" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="9" type="mix" depart="90.34" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="10" type="mix" depart="96.25" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="11" type="mix" depart="97.77" departLane="best" departSpeed="max">
        <route edges="in3 ring3 out4"/>
    </vehicle>
    <vehicle id="12" type="mix" depart="102.91" departLane="best" departSpeed="max">
        <route edges="in2 ring2 out3"/>
    </vehicle>
    <vehicle id="13" type="mix" depart="104.86" departLane="best" departSpeed="max">
        <route edges="in4"/>
    </vehicle>
    <vehicle id="14" type="mix" depart="108.37" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="15" type="mix" depart="108.63" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="16" type="mix" depart="113.69" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="17" type="mix" depart="114.73" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="18" type="mix" depart="119.39" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="19" type="mix" depart="128.89" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="20" type="mix" depart="137.73" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="21" type="mix" depart="142.35" departLane="best" departSpeed="max">
        <route edges="out3"/>
    </vehicle>
    <vehicle id="22" type="mix" depart="152.20" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="23" type="mix" depart="154.03" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="24" type="mix" depart="158.92" departLane="best" departSpeed="max">
        <route edges="in2 ring2 out3"/>
    </vehicle>
    <vehicle id="25" type="mix" depart="159.35" departLane="best" departSpeed="max">
        <route edges="out0"/>
    </vehicle>
    <vehicle id="26" type="mix" depart="161.00" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="27" type="mix" depart="165.93" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="28" type="mix" depart="169.28" departLane="best" departSpeed="max">
        <route edges="in2"/>
    </vehicle>
    <vehicle id="29" type="mix" depart="169.96" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="30" type="mix" depart="174.67" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="31" type="mix" depart="175.72" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="32" type="mix" depart="180.16" departLane="best" departSpeed="max">
        <route edges="in3 ring3 out4"/>
    </vehicle>
    <vehicle id="33" type="mix" depart="186.78" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="34" type="mix" depart="191.90" departLane="best" departSpeed="max">
        <route edges="in2 ring2 out3"/>
    </vehicle>
    <vehicle id="35" type="mix" depart="192.29" departLane="best" departSpeed="max">
        <route edges="in3 ring3 out4"/>
    </vehicle>
    <vehicle id="36" type="mix" depart="195.84" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="37" type="mix" depart="206.96" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="38" type="mix" depart="208.18" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="39" type="mix" depart="212.37" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="40" type="mix" depart="218.07" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="41" type="mix" depart="219.86" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="42" type="mix" depart="228.20" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="43" type="mix" depart="233.92" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="44" type="mix" depart="242.97" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="45" type="mix" depart="248.00" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="46" type="mix" depart="248.22" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="47" type="mix" depart="251.18" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="48" type="mix" depart="252.22" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="49" type="mix" depart="252.26" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="50" type="mix" depart="253.60" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="51" type="mix" depart="264.89" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="52" type="mix" depart="266.86" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="53" type="mix" depart="267.32" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="54" type="mix" depart="267.84" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="55" type="mix" depart="279.11" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="56" type="mix" depart="280.98" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="57" type="mix" depart="288.16" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="58" type="mix" depart="292.52" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="59" type="mix" depart="295.28" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="60" type="mix" depart="300.86" departLane="best" departSpeed="max">
        <route edges="in2 ring2 out3"/>
    </vehicle>
    <vehicle id="61" type="mix" depart="305.53" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="62" type="mix" depart="306.13" departLane="best" departSpeed="max">
        <route edges="in3 ring3 out4"/>
    </vehicle>
    <vehicle id="63" type="mix" depart="311.77" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="64" type="mix" depart="315.93" departLane="best" departSpeed="max">
        <route edges="out1"/>
    </vehicle>
    <vehicle id="65" type="mix" depart="316.95" departLane="best" departSpeed="max">
        <route edges="in2"/>
    </vehicle>
    <vehicle id="66" type="mix" depart="317.39" departLane="best" departSpeed="max">
        <route edges="in0 ring0 out1"/>
    </vehicle>
    <vehicle id="67" type="mix" depart="317.39" departLane="best" departSpeed="max">
        <route edges="in1 ring1 out2"/>
    </vehicle>
    <vehicle id="68" type="mix" depart="321.77" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="69" type="mix" depart="332.37" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="70" type="mix" depart="337.80" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="71" type="mix" depart="338.41" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="72" type="mix" depart="343.24" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="73" type="mix" depart="344.70" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="74" type="mix" depart="346.82" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="75" type="mix" depart="356.95" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="76" type="mix" depart="360.06" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="77" type="mix" depart="360.86" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 ring1 out2"/>
    </vehicle>
    <vehicle id="78" type="mix" depart="367.14" departLane="best" departSpeed="max">
        <route edges="in2 ring2 out3"/>
    </vehicle>
    <vehicle id="79" type="mix" depart="369.74" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="80" type="mix" depart="372.19" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="81" type="mix" depart="385.35" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="82" type="mix" depart="386.02" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="83" type="mix" depart="390.35" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="84" type="mix" depart="392.02" departLane="best" departSpeed="max">
        <route edges="in3 ring3 out4"/>
    </vehicle>
    <vehicle id="85" type="mix" depart="398.01" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="86" type="mix" depart="401.01" departLane="best" departSpeed="max">
        <route edges="in0 ring0 out1"/>
    </vehicle>
    <vehicle id="87" type="mix" depart="406.01" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="88" type="mix" depart="410.68" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="89" type="mix" depart="414.35" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 out0"/>
    </vehicle>
    <vehicle id="90" type="mix" depart="417.69" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="91" type="mix" depart="418.02" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="92" type="mix" depart="427.68" departLane="best" departSpeed="max">
        <route edges="in2 ring2 out3"/>
    </vehicle>
    <vehicle id="93" type="mix" depart="434.35" departLane="best" departSpeed="max">
        <route edges="in0 ring0 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="94" type="mix" depart="451.35" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="95" type="mix" depart="468.01" departLane="best" departSpeed="max">
        <route edges="in4 ring4 out0"/>
    </vehicle>
    <vehicle id="96" type="mix" depart="469.02" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="97" type="mix" depart="471.02" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="98" type="mix" depart="481.35" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 out4"/>
    </vehicle>
    <vehicle id="99" type="mix" depart="492.35" departLane="best" departSpeed="max">
        <route edges="in3 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="100" type="mix" depart="518.68" departLane="best" departSpeed="max">
        <route edges="in1 ring1 ring2 out3"/>
    </vehicle>
    <vehicle id="101" type="mix" depart="526.01" departLane="best" departSpeed="max">
        <route edges="out4"/>
    </vehicle>
    <vehicle id="102" type="mix" depart="527.69" departLane="best" departSpeed="max">
        <route edges="in2"/>
    </vehicle>
    <vehicle id="103" type="mix" depart="530.68" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="104" type="mix" depart="532.68" departLane="best" departSpeed="max">
        <route edges="in4 ring4 out0"/>
    </vehicle>
    <vehicle id="105" type="mix" depart="540.35" departLane="best" departSpeed="max">
        <route edges="in0 ring0 out1"/>
    </vehicle>
    <vehicle id="106" type="mix" depart="543.35" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="107" type="mix" depart="553.35" departLane="best" departSpeed="max">
        <route edges="in4 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="108" type="mix" depart="555.35" departLane="best" departSpeed="max">
        <route edges="in2 ring2 ring3 ring4 ring0 out1"/>
    </vehicle>
    <vehicle id="109" type="mix" depart="558.68" departLane="best" departSpeed="max">
        <route edges="in1"/>
    </vehicle>
</routes>
