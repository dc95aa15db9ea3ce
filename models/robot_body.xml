<!-- One differential-drive robot (string.Template: $name, $pos, $quat, and $contact, the
     contact parameters validation.terrain.CONTACT).
     Chassis 15 x 10 x 4 cm, 1 kg; two driven sphere wheels of 4 cm radius on hinges about
     the chassis y axis; a low-friction caster sphere at the back; an IMU site at the
     chassis centre. Wheels and caster have contype 2 / conaffinity 1: they touch the
     terrain (contype 1) but never each other. The chassis box does not collide at all: its
     underside is 2 cm above the ground and only a tipped robot could touch it, which the
     swarm reports as invalid anyway (its collision test with the heightfield cost ~5% of
     the stepping time). Wheel and caster contacts are stiff, as for hard wheels on firm
     ground: MuJoCo's default time constant (solref 0.02) with a load-independent impedance
     (solimp 0.99 0.995 over 0.1 mm), ~0.025 mm of penetration at rest. With MuJoCo's default
     soft contacts (0.17 mm) load transfer while driving tilts the chassis, which the robot
     reads as slope; solref 0.01 was stiffer still but made some resting robots chatter. -->
<body name="$name" pos="$pos" quat="$quat">
  <freejoint name="${name}_free"/>
  <geom name="${name}_chassis" type="box" size="0.075 0.05 0.02" mass="1.0"
        contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1"/>
  <site name="${name}_imu" pos="0 0 0" size="0.01"/>
  <body name="${name}_wheel_l" pos="0.05 0.07 0">
    <joint name="${name}_wheel_l" type="hinge" axis="0 1 0" damping="0.001" armature="0.002"/>
    <geom type="sphere" size="0.04" $contact mass="0.1" contype="2" conaffinity="1" friction="1.2 0.01 0.001"
          rgba="0.1 0.1 0.1 1"/>
  </body>
  <body name="${name}_wheel_r" pos="0.05 -0.07 0">
    <joint name="${name}_wheel_r" type="hinge" axis="0 1 0" damping="0.001" armature="0.002"/>
    <geom type="sphere" size="0.04" $contact mass="0.1" contype="2" conaffinity="1" friction="1.2 0.01 0.001"
          rgba="0.1 0.1 0.1 1"/>
  </body>
  <geom name="${name}_caster" type="sphere" size="0.02" $contact pos="-0.065 0 -0.02" mass="0.05"
        contype="2" conaffinity="1" priority="1" friction="0.01 0.001 0.0001" rgba="0.5 0.5 0.5 1"/>
</body>
