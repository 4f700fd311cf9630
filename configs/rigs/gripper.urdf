<?xml version="1.0"?>
<!-- A small two-jaw gripper on a wrist, hand-written for puppet (no meshes). The right jaw is linked to the
     left one by a gear pair: URDF <mimic> with multiplier -1, so the jaws open and close symmetrically.
     Frames: x forward (the jaws point along +x), z up; lengths in metres, angles in radians. -->
<robot name="gripper">
  <link name="base_link"/>
  <link name="wrist_link"/>
  <link name="palm"/>
  <link name="jaw_left"/>
  <link name="jaw_right"/>
  <link name="tip_left"/>
  <link name="tip_right"/>
  <joint name="wrist" type="revolute">
    <parent link="base_link"/><child link="wrist_link"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="1" velocity="3"/>
  </joint>
  <joint name="palm_mount" type="fixed">
    <parent link="wrist_link"/><child link="palm"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="jaw_left" type="revolute">
    <parent link="palm"/><child link="jaw_left"/>
    <origin xyz="0 0.015 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.9" effort="1" velocity="4"/>
  </joint>
  <joint name="jaw_right" type="revolute">
    <parent link="palm"/><child link="jaw_right"/>
    <origin xyz="0 -0.015 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="0" effort="1" velocity="4"/>
    <mimic joint="jaw_left" multiplier="-1" offset="0"/>
  </joint>
  <joint name="tip_left_fixed" type="fixed">
    <parent link="jaw_left"/><child link="tip_left"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="tip_right_fixed" type="fixed">
    <parent link="jaw_right"/><child link="tip_right"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
  </joint>
</robot>
