<?xml version="1.0"?>
<!-- A parallel-jaw gripper: a palm on a wrist and two fingers sliding towards each other.
     Held out of all training data (benchmarks/pretrained.py). -->
<robot name="parallel_gripper">
  <link name="palm">
    <visual><origin xyz="0 0 0.04"/><geometry><box size="0.12 0.5 0.08"/></geometry></visual>
    <visual><origin xyz="0 0 -0.08"/><geometry><cylinder radius="0.05" length="0.16"/></geometry>
    </visual>
  </link>
  <link name="left_finger"><visual><origin xyz="0 0 0.14"/><geometry>
    <box size="0.1 0.05 0.28"/></geometry></visual></link>
  <link name="right_finger"><visual><origin xyz="0 0 0.14"/><geometry>
    <box size="0.1 0.05 0.28"/></geometry></visual></link>
  <joint name="left" type="prismatic"><parent link="palm"/><child link="left_finger"/>
    <origin xyz="0 -0.22 0.08"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.18" effort="1" velocity="1"/></joint>
  <joint name="right" type="prismatic"><parent link="palm"/><child link="right_finger"/>
    <origin xyz="0 0.22 0.08"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.18" effort="1" velocity="1"/></joint>
</robot>
