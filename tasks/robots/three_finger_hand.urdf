<?xml version="1.0"?>
<!-- Three copies of example-robot-data's finger_edu (TriFinger Edu finger) around a palm,
     120 degrees apart, each bending towards the centre: the hand of paper 001, Sec. 5-6.
     Links, joints, limits and inertias are the finger_edu ones (meshes dropped); finger k
     has every name prefixed "f<k>_" and its base 0.09 m from the palm axis. -->
<robot name="three_finger_hand">
  <link name="palm"/>
  <joint name="f0_mount" type="fixed">
    <parent link="palm"/><child link="f0_finger_base_link"/>
    <origin xyz="-0.000000 0.090000 0" rpy="0 0 0.000000"/>
  </joint>
  <material name="f0_fingeredu_material">
    <color rgba="0.6 0.6 0.6 1.0"/>
  </material>
  <link name="f0_finger_base_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.1 0 0.4"/>
      <mass value="1"/>
      <inertia ixx="0.0608333333333" ixy="0" ixz="0" iyy="0.0566666666667" iyz="0" izz="0.0108333333333"/>
    </inertial>
  </link>
  <link name="f0_finger_upper_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.079 0 0"/>
      <mass value="0.14854"/>
      <inertia ixx="0.00003" ixy="0.00005" ixz="0.00000" iyy="0.00041" iyz="0.00000" izz="0.00041"/>
    </inertial>
  </link>
  <link name="f0_finger_middle_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 -0.019 -0.079"/>
      <mass value="0.14854"/>
      <inertia ixx="0.00041" ixy="0.00000" ixz="0.00000" iyy="0.00041" iyz="0.00005" izz="0.00003"/>
    </inertial>
  </link>
  <link name="f0_finger_lower_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 -0.009 -0.089"/>
      <mass value="0.03070"/>
      <inertia ixx="0.00012" ixy="0.00000" ixz="0.00000" iyy="0.00012" iyz="0.00000" izz="0.00000"/>
    </inertial>
  </link>
  <link name="f0_finger_tip_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.66666666667e-07" ixy="0" ixz="0" iyy="1.66666666667e-07" iyz="0" izz="1.66666666667e-07"/>
    </inertial>
  </link>
  <joint name="f0_finger_lower_to_tip_joint" type="fixed">
    <parent link="f0_finger_lower_link"/>
    <child link="f0_finger_tip_link"/>
    <origin xyz="0 -0.008 -0.16"/>
  </joint>
  <joint name="f0_finger_base_to_upper_joint" type="revolute">
    <parent link="f0_finger_base_link"/>
    <child link="f0_finger_upper_link"/>
    <limit effort="1000" lower="-1.57079632679" upper="1.57079632679" velocity="1000"/>
    <axis xyz="-1 0 0"/>
    <origin rpy="0 0 0" xyz="0 0 0"/>
  </joint>
  <joint name="f0_finger_upper_to_middle_joint" type="revolute">
    <parent link="f0_finger_upper_link"/>
    <child link="f0_finger_middle_link"/>
    <limit effort="1000" lower="-1.57079632679" upper="1.57079632679" velocity="1000"/>
    <axis xyz="0 1 0"/>
    <origin rpy="0 0 0" xyz="0 -0.014 0"/>
  </joint>
  <joint name="f0_finger_middle_to_lower_joint" type="revolute">
    <parent link="f0_finger_middle_link"/>
    <child link="f0_finger_lower_link"/>
    <limit effort="1000" lower="-3.14159265359" upper="3.14159265359" velocity="1000"/>
    <axis xyz="0 1 0"/>
    <origin rpy="0 0 0" xyz="0 -0.03745 -0.16"/>
  </joint>
  <joint name="f1_mount" type="fixed">
    <parent link="palm"/><child link="f1_finger_base_link"/>
    <origin xyz="-0.077942 -0.045000 0" rpy="0 0 2.094395"/>
  </joint>
  <material name="f1_fingeredu_material">
    <color rgba="0.6 0.6 0.6 1.0"/>
  </material>
  <link name="f1_finger_base_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.1 0 0.4"/>
      <mass value="1"/>
      <inertia ixx="0.0608333333333" ixy="0" ixz="0" iyy="0.0566666666667" iyz="0" izz="0.0108333333333"/>
    </inertial>
  </link>
  <link name="f1_finger_upper_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.079 0 0"/>
      <mass value="0.14854"/>
      <inertia ixx="0.00003" ixy="0.00005" ixz="0.00000" iyy="0.00041" iyz="0.00000" izz="0.00041"/>
    </inertial>
  </link>
  <link name="f1_finger_middle_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 -0.019 -0.079"/>
      <mass value="0.14854"/>
      <inertia ixx="0.00041" ixy="0.00000" ixz="0.00000" iyy="0.00041" iyz="0.00005" izz="0.00003"/>
    </inertial>
  </link>
  <link name="f1_finger_lower_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 -0.009 -0.089"/>
      <mass value="0.03070"/>
      <inertia ixx="0.00012" ixy="0.00000" ixz="0.00000" iyy="0.00012" iyz="0.00000" izz="0.00000"/>
    </inertial>
  </link>
  <link name="f1_finger_tip_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.66666666667e-07" ixy="0" ixz="0" iyy="1.66666666667e-07" iyz="0" izz="1.66666666667e-07"/>
    </inertial>
  </link>
  <joint name="f1_finger_lower_to_tip_joint" type="fixed">
    <parent link="f1_finger_lower_link"/>
    <child link="f1_finger_tip_link"/>
    <origin xyz="0 -0.008 -0.16"/>
  </joint>
  <joint name="f1_finger_base_to_upper_joint" type="revolute">
    <parent link="f1_finger_base_link"/>
    <child link="f1_finger_upper_link"/>
    <limit effort="1000" lower="-1.57079632679" upper="1.57079632679" velocity="1000"/>
    <axis xyz="-1 0 0"/>
    <origin rpy="0 0 0" xyz="0 0 0"/>
  </joint>
  <joint name="f1_finger_upper_to_middle_joint" type="revolute">
    <parent link="f1_finger_upper_link"/>
    <child link="f1_finger_middle_link"/>
    <limit effort="1000" lower="-1.57079632679" upper="1.57079632679" velocity="1000"/>
    <axis xyz="0 1 0"/>
    <origin rpy="0 0 0" xyz="0 -0.014 0"/>
  </joint>
  <joint name="f1_finger_middle_to_lower_joint" type="revolute">
    <parent link="f1_finger_middle_link"/>
    <child link="f1_finger_lower_link"/>
    <limit effort="1000" lower="-3.14159265359" upper="3.14159265359" velocity="1000"/>
    <axis xyz="0 1 0"/>
    <origin rpy="0 0 0" xyz="0 -0.03745 -0.16"/>
  </joint>
  <joint name="f2_mount" type="fixed">
    <parent link="palm"/><child link="f2_finger_base_link"/>
    <origin xyz="0.077942 -0.045000 0" rpy="0 0 4.188790"/>
  </joint>
  <material name="f2_fingeredu_material">
    <color rgba="0.6 0.6 0.6 1.0"/>
  </material>
  <link name="f2_finger_base_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.1 0 0.4"/>
      <mass value="1"/>
      <inertia ixx="0.0608333333333" ixy="0" ixz="0" iyy="0.0566666666667" iyz="0" izz="0.0108333333333"/>
    </inertial>
  </link>
  <link name="f2_finger_upper_link">
    <inertial>
      <origin rpy="0 0 0" xyz="-0.079 0 0"/>
      <mass value="0.14854"/>
      <inertia ixx="0.00003" ixy="0.00005" ixz="0.00000" iyy="0.00041" iyz="0.00000" izz="0.00041"/>
    </inertial>
  </link>
  <link name="f2_finger_middle_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 -0.019 -0.079"/>
      <mass value="0.14854"/>
      <inertia ixx="0.00041" ixy="0.00000" ixz="0.00000" iyy="0.00041" iyz="0.00005" izz="0.00003"/>
    </inertial>
  </link>
  <link name="f2_finger_lower_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 -0.009 -0.089"/>
      <mass value="0.03070"/>
      <inertia ixx="0.00012" ixy="0.00000" ixz="0.00000" iyy="0.00012" iyz="0.00000" izz="0.00000"/>
    </inertial>
  </link>
  <link name="f2_finger_tip_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.66666666667e-07" ixy="0" ixz="0" iyy="1.66666666667e-07" iyz="0" izz="1.66666666667e-07"/>
    </inertial>
  </link>
  <joint name="f2_finger_lower_to_tip_joint" type="fixed">
    <parent link="f2_finger_lower_link"/>
    <child link="f2_finger_tip_link"/>
    <origin xyz="0 -0.008 -0.16"/>
  </joint>
  <joint name="f2_finger_base_to_upper_joint" type="revolute">
    <parent link="f2_finger_base_link"/>
    <child link="f2_finger_upper_link"/>
    <limit effort="1000" lower="-1.57079632679" upper="1.57079632679" velocity="1000"/>
    <axis xyz="-1 0 0"/>
    <origin rpy="0 0 0" xyz="0 0 0"/>
  </joint>
  <joint name="f2_finger_upper_to_middle_joint" type="revolute">
    <parent link="f2_finger_upper_link"/>
    <child link="f2_finger_middle_link"/>
    <limit effort="1000" lower="-1.57079632679" upper="1.57079632679" velocity="1000"/>
    <axis xyz="0 1 0"/>
    <origin rpy="0 0 0" xyz="0 -0.014 0"/>
  </joint>
  <joint name="f2_finger_middle_to_lower_joint" type="revolute">
    <parent link="f2_finger_middle_link"/>
    <child link="f2_finger_lower_link"/>
    <limit effort="1000" lower="-3.14159265359" upper="3.14159265359" velocity="1000"/>
    <axis xyz="0 1 0"/>
    <origin rpy="0 0 0" xyz="0 -0.03745 -0.16"/>
  </joint>
</robot>
