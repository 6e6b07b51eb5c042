<?xml version="1.0"?>
<!-- A pan-tilt camera mount: a base, a yoke panning about the vertical axis, a camera head
     tilting in the yoke. Held out of all training data (benchmarks/pretrained.py). -->
<robot name="pan_tilt_camera">
  <link name="base"><visual><origin xyz="0 0 0.03"/><geometry>
    <cylinder radius="0.16" length="0.06"/></geometry></visual></link>
  <link name="yoke">
    <visual><origin xyz="0 0 0.03"/><geometry><box size="0.26 0.1 0.04"/></geometry></visual>
    <visual><origin xyz="0.12 0 0.18"/><geometry><box size="0.03 0.08 0.3"/></geometry></visual>
    <visual><origin xyz="-0.12 0 0.18"/><geometry><box size="0.03 0.08 0.3"/></geometry></visual>
  </link>
  <link name="head">
    <visual><geometry><box size="0.18 0.3 0.14"/></geometry></visual>
    <visual><origin xyz="0 0.19 0" rpy="1.5708 0 0"/><geometry>
      <cylinder radius="0.05" length="0.08"/></geometry></visual>
  </link>
  <joint name="pan" type="revolute"><parent link="base"/><child link="yoke"/>
    <origin xyz="0 0 0.06"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="tilt" type="revolute"><parent link="yoke"/><child link="head"/>
    <origin xyz="0 0 0.26"/><axis xyz="1 0 0"/>
    <limit lower="-0.9" upper="0.9" effort="1" velocity="1"/></joint>
</robot>
