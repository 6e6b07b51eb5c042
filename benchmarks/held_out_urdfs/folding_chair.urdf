<?xml version="1.0"?>
<!-- A folding chair: a frame with legs, a seat folding up about its back edge and a backrest
     folding down. Held out of all training data (benchmarks/pretrained.py). -->
<robot name="folding_chair">
  <link name="frame">
    <visual><origin xyz="0.2 0.2 0.22"/><geometry><box size="0.03 0.03 0.44"/></geometry></visual>
    <visual><origin xyz="-0.2 0.2 0.22"/><geometry><box size="0.03 0.03 0.44"/></geometry></visual>
    <visual><origin xyz="0.2 -0.2 0.22"/><geometry><box size="0.03 0.03 0.44"/></geometry></visual>
    <visual><origin xyz="-0.2 -0.2 0.22"/><geometry><box size="0.03 0.03 0.44"/></geometry></visual>
    <visual><origin xyz="0 -0.2 0.44"/><geometry><box size="0.43 0.03 0.03"/></geometry></visual>
  </link>
  <link name="seat"><visual><origin xyz="0 0.2 0"/><geometry>
    <box size="0.42 0.4 0.03"/></geometry></visual></link>
  <link name="backrest">
    <visual><origin xyz="0 0 0.22"/><geometry><box size="0.42 0.03 0.36"/></geometry></visual>
  </link>
  <joint name="seat_fold" type="revolute"><parent link="frame"/><child link="seat"/>
    <origin xyz="0 -0.2 0.46"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.4" effort="1" velocity="1"/></joint>
  <joint name="back_fold" type="revolute"><parent link="frame"/><child link="backrest"/>
    <origin xyz="0 -0.2 0.46"/><axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="1.2" effort="1" velocity="1"/></joint>
</robot>
