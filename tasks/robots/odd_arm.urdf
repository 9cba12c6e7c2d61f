<?xml version="1.0"?>
<!-- The URDF conventions no other task exercises (hybridgen hold-out pass, 2026-12-15): the base
     mounted off the origin and rotated, a fixed joint with a rotation mid-chain, axes negative
     (j1, j6), not of unit length (j2: 0 2 0), unaligned and not normalised (j4: 1 1 0), a
     prismatic joint along -x between revolute ones, a continuous joint, a near-massless link
     (1e-6 kg) next to a link of 50-80 kg m^2, and a tool frame on a fixed joint. -->
<robot name="odd_arm">
  <link name="world"/>
  <joint name="mount" type="fixed">
    <parent link="world"/><child link="base"/>
    <origin xyz="0.3 -0.2 0.5" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="base">
    <inertial><origin xyz="0 0 0.05"/><mass value="3.0"/><inertia ixx="0.02" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-2.5" upper="2.5" effort="60" velocity="2"/>
  </joint>
  <link name="l1">
    <inertial><origin xyz="0 0.01 0.08" rpy="0.2 0 0"/><mass value="2.0"/><inertia ixx="0.011" iyy="0.012" izz="0.006" ixy="0.001" ixz="-0.0005" iyz="0.0007"/></inertial>
  </link>
  <joint name="odd_fixed" type="fixed">
    <parent link="l1"/><child link="l1b"/>
    <origin xyz="0.02 0 0.15" rpy="0.5 -0.3 0.7"/>
  </joint>
  <link name="l1b">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1b"/><child link="l2"/>
    <origin xyz="0 0 0.05" rpy="-0.5 0.3 -0.7"/><axis xyz="0 2 0"/>
    <limit lower="-1.8" upper="1.8" effort="50" velocity="2"/>
  </joint>
  <link name="l2">
    <inertial><origin xyz="0.15 0 0" rpy="0 0.1 0"/><mass value="1.5"/><inertia ixx="0.002" iyy="0.015" izz="0.015" ixy="0" ixz="0.0002" iyz="0"/></inertial>
  </link>
  <joint name="j3" type="prismatic">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-0.1" upper="0.2" effort="120" velocity="0.5"/>
  </joint>
  <link name="l3">
    <inertial><origin xyz="0.05 0 0"/><mass value="1.0"/><inertia ixx="0.001" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j4" type="revolute">
    <parent link="l3"/><child link="l4"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="1 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="30" velocity="3"/>
  </joint>
  <link name="l4">
    <inertial><origin xyz="0 0 0"/><mass value="1e-6"/><inertia ixx="1e-12" iyy="1e-12" izz="1e-12" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j5" type="continuous">
    <parent link="l4"/><child link="l5"/>
    <origin xyz="0.05 0 0" rpy="0 1.5707963 0"/><axis xyz="0 0 1"/>
    <limit effort="20" velocity="3"/>
  </joint>
  <link name="l5">
    <inertial><origin xyz="0 0 0.04"/><mass value="5.0"/><inertia ixx="50" iyy="50" izz="80" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j6" type="revolute">
    <parent link="l5"/><child link="l6"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2.0" upper="2.0" effort="15" velocity="3"/>
  </joint>
  <link name="l6">
    <inertial><origin xyz="0 0 0.03"/><mass value="0.3"/><inertia ixx="0.0003" iyy="0.0003" izz="0.0002" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="l6"/><child link="tool"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
