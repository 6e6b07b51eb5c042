<?xml version="1.0"?>
<!-- An excavator: tracks, a cab slewing about the vertical axis, a boom, a stick and a
     bucket. Held out of all training data (benchmarks/pretrained.py). -->
<robot name="excavator">
  <link name="tracks">
    <visual><origin xyz="0 0.18 0.06"/><geometry><box size="0.6 0.12 0.12"/></geometry></visual>
    <visual><origin xyz="0 -0.18 0.06"/><geometry><box size="0.6 0.12 0.12"/></geometry></visual>
    <visual><origin xyz="0 0 0.1"/><geometry><box size="0.3 0.3 0.06"/></geometry></visual>
  </link>
  <link name="cab"><visual><origin xyz="-0.05 0 0.1"/><geometry>
    <box size="0.36 0.3 0.2"/></geometry></visual></link>
  <link name="boom"><visual><origin xyz="0.2 0 0"/><geometry>
    <box size="0.4 0.06 0.06"/></geometry></visual></link>
  <link name="stick"><visual><origin xyz="0.15 0 0"/><geometry>
    <box size="0.3 0.05 0.05"/></geometry></visual></link>
  <link name="bucket"><visual><origin xyz="0.06 0 -0.03"/><geometry>
    <box size="0.12 0.16 0.08"/></geometry></visual></link>
  <joint name="slew" type="revolute"><parent link="tracks"/><child link="cab"/>
    <origin xyz="0 0 0.13"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="boom_lift" type="revolute"><parent link="cab"/><child link="boom"/>
    <origin xyz="0.13 0 0.1"/><axis xyz="0 -1 0"/>
    <limit lower="0.1" upper="0.9" effort="1" velocity="1"/></joint>
  <joint name="stick_swing" type="revolute"><parent link="boom"/><child link="stick"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.6" upper="1.8" effort="1" velocity="1"/></joint>
  <joint name="bucket_curl" type="revolute"><parent link="stick"/><child link="bucket"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="1.2" effort="1" velocity="1"/></joint>
</robot>
