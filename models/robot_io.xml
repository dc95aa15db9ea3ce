<!-- Actuators and sensors of one robot (string.Template: $name). Velocity servos on the
     wheels; the IMU's accelerometer (gravity direction, hence tilt) and the chassis
     orientation, from which only the yaw is read (a heading sensor). -->
<actuators>
  <velocity name="${name}_wheel_l" joint="${name}_wheel_l" kv="0.1" ctrlrange="-40 40" forcelimited="true" forcerange="-0.3 0.3"/>
  <velocity name="${name}_wheel_r" joint="${name}_wheel_r" kv="0.1" ctrlrange="-40 40" forcelimited="true" forcerange="-0.3 0.3"/>
</actuators>
<sensors>
  <accelerometer name="${name}_acc" site="${name}_imu"/>
  <framequat name="${name}_quat" objtype="site" objname="${name}_imu"/>
  <jointpos name="${name}_enc_l" joint="${name}_wheel_l"/>
  <jointpos name="${name}_enc_r" joint="${name}_wheel_r"/>
</sensors>
