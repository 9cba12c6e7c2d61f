<?xml version="1.0"?>
<!-- A 3-DoF Cartesian (gantry) robot: prismatic x, y, z axes; paper 001, Example 1. -->
<robot name="cartesian3">
  <link name="base"/>
  <link name="carriage_x">
    <inertial><origin xyz="0 0 0"/><mass value="4.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial>
  </link>
  <link name="carriage_y">
    <inertial><origin xyz="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
  </link>
  <link name="quill">
    <inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial>
  </link>
  <link name="peg"/>
  <joint name="x" type="prismatic">
    <parent link="base"/><child link="carriage_x"/><origin xyz="0 0 0.5"/>
    <axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="200" velocity="1"/>
  </joint>
  <joint name="y" type="prismatic">
    <parent link="carriage_x"/><child link="carriage_y"/><origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-0.5" upper="0.5" effort="200" velocity="1"/>
  </joint>
  <joint name="z" type="prismatic">
    <parent link="carriage_y"/><child link="quill"/><origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-0.4" upper="0.2" effort="200" velocity="1"/>
  </joint>
  <joint name="peg_tip" type="fixed">
    <parent link="quill"/><child link="peg"/><origin xyz="0 0 -0.2"/>
  </joint>
</robot>
