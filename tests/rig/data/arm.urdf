<?xml version="1.0"?>
<robot name="arm">
  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="slider_link"/>
  <link name="tool"/>
  <joint name="pan" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="1" velocity="3"/>
  </joint>
  <joint name="lift" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.02 0 0.05" rpy="0.1 -0.2 0.4"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="3"/>
  </joint>
  <joint name="roll" type="continuous">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="1 1 0"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="link3"/><child link="slider_link"/>
    <origin xyz="0.05 0.01 0" rpy="0 0.5 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.1" effort="1" velocity="0.2"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="slider_link"/><child link="tool"/>
    <origin xyz="0.03 0 0" rpy="0 0 1.5707963267948966"/>
  </joint>
</robot>
