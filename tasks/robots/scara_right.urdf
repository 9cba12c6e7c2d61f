<?xml version="1.0"?>
<!-- A four-joint SCARA arm (paper 000, Sec. 6: the right arm of the dual-arm workcell), base at
     y = -0.35 m in the workcell frame. Joints: shoulder (revolute z), elbow (revolute z), quill
     (prismatic z, down is negative), wrist (revolute z); "scara_right_flange" is the arm's end point (the
     6-axis force sensor and the hinged gripper sit below it, see runtime/simulation/dual_arm.py).
     Figures: link lengths 0.425 m + 0.375 m, quill stroke 0.21 m, joint ranges +-105 deg / +-157 deg /
     +-360 deg, joint speeds from the Omron Adept Cobra s800 datasheet (reach 800 mm, robot mass 43 kg,
     of which about 25 kg is the fixed base column). The moving masses (inner link 9 kg with the elbow
     motor, outer link 6 kg with the quill and wrist drives, quill 1.5 kg, wrist and flange 0.8 kg)
     are our split of the remaining 18 kg; inertias are those of uniform boxes (I = m (a^2 + b^2)/12,
     the sections given in each link's comment). -->
<robot name="scara_right">
  <link name="scara_right_base"/>
  <!-- inner link: 0.425 x 0.16 x 0.12 m box, 9 kg -->
  <link name="scara_right_link1">
    <inertial><origin xyz="0.2125 0 0"/><mass value="9.0"/>
      <inertia ixx="0.03000" ixy="0" ixz="0" iyy="0.14627" iyz="0" izz="0.15467"/></inertial>
  </link>
  <!-- outer link: 0.375 x 0.12 x 0.10 m box, 6 kg -->
  <link name="scara_right_link2">
    <inertial><origin xyz="0.1875 0 0"/><mass value="6.0"/>
      <inertia ixx="0.01220" ixy="0" ixz="0" iyy="0.07531" iyz="0" izz="0.07751"/></inertial>
  </link>
  <!-- quill (ball-screw spline): 0.02 m x 0.02 m x 0.40 m, 1.5 kg -->
  <link name="scara_right_quill_shaft">
    <inertial><origin xyz="0 0 0.0"/><mass value="1.5"/>
      <inertia ixx="0.02005" ixy="0" ixz="0" iyy="0.02005" iyz="0" izz="0.00010"/></inertial>
  </link>
  <!-- wrist and flange: 0.08 x 0.08 x 0.06 m, 0.8 kg -->
  <link name="scara_right_wrist_body">
    <inertial><origin xyz="0 0 -0.03"/><mass value="0.8"/>
      <inertia ixx="0.00067" ixy="0" ixz="0" iyy="0.00067" iyz="0" izz="0.00085"/></inertial>
  </link>
  <link name="scara_right_flange"/>
  <joint name="scara_right_shoulder" type="revolute">
    <parent link="scara_right_base"/><child link="scara_right_link1"/><origin xyz="0 -0.35 0.387"/>
    <axis xyz="0 0 1"/><limit lower="-1.833" upper="1.833" effort="200" velocity="6.5"/>
  </joint>
  <joint name="scara_right_elbow" type="revolute">
    <parent link="scara_right_link1"/><child link="scara_right_link2"/><origin xyz="0.425 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-2.740" upper="2.740" effort="100" velocity="6.5"/>
  </joint>
  <joint name="scara_right_quill" type="prismatic">
    <parent link="scara_right_link2"/><child link="scara_right_quill_shaft"/><origin xyz="0.375 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-0.21" upper="0.0" effort="400" velocity="1.1"/>
  </joint>
  <joint name="scara_right_wrist" type="revolute">
    <parent link="scara_right_quill_shaft"/><child link="scara_right_wrist_body"/><origin xyz="0 0 -0.20"/>
    <axis xyz="0 0 1"/><limit lower="-6.283" upper="6.283" effort="20" velocity="34.0"/>
  </joint>
  <joint name="scara_right_flange_joint" type="fixed">
    <parent link="scara_right_wrist_body"/><child link="scara_right_flange"/><origin xyz="0 0 -0.06"/>
  </joint>
</robot>
