<!-- One differential-drive robot (string.Template: $name, $pos, $quat).
     Chassis 15 x 10 x 4 cm, 1 kg; two driven sphere wheels of 4 cm radius on hinges about
     the chassis y axis; a low-friction caster sphere at the back; an IMU site at the
     chassis centre. Robot geoms have contype 2 / conaffinity 1: they touch the terrain
     (contype 1) but never each other. -->
<body name="$name" pos="$pos" quat="$quat">
  <freejoint name="${name}_free"/>
  <geom name="${name}_chassis" type="box" size="0.075 0.05 0.02" mass="1.0"
        contype="2" conaffinity="1" rgba="0.2 0.4 0.8 1"/>
  <site name="${name}_imu" pos="0 0 0" size="0.01"/>
  <body name="${name}_wheel_l" pos="0.05 0.07 0">
    <joint name="${name}_wheel_l" type="hinge" axis="0 1 0" damping="0.001" armature="0.002"/>
    <geom type="sphere" size="0.04" mass="0.1" contype="2" conaffinity="1" friction="1.2 0.01 0.001"
          rgba="0.1 0.1 0.1 1"/>
  </body>
  <body name="${name}_wheel_r" pos="0.05 -0.07 0">
    <joint name="${name}_wheel_r" type="hinge" axis="0 1 0" damping="0.001" armature="0.002"/>
    <geom type="sphere" size="0.04" mass="0.1" contype="2" conaffinity="1" friction="1.2 0.01 0.001"
          rgba="0.1 0.1 0.1 1"/>
  </body>
  <geom name="${name}_caster" type="sphere" size="0.02" pos="-0.065 0 -0.02" mass="0.05"
        contype="2" conaffinity="1" priority="1" friction="0.01 0.001 0.0001" rgba="0.5 0.5 0.5 1"/>
</body>
