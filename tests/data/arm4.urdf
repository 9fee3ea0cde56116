<?xml version="1.0"?>
<!-- symtdc's own small test arm: every joint kind the URDF source supports.
     joint1 revolute about z, joint2 revolute about an unaligned axis, joint3 prismatic
     along a rotated x, a fixed joint carrying a tool mass (merged into link3 by the
     parser), joint4 continuous about y; link inertias with products of inertia and
     offset centres of mass; viscous and Coulomb friction. -->
<robot name="arm4">
  <link name="base"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="3"/>
    <dynamics damping="0.1" friction="0.2"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.01 0.02 0.15" rpy="0.1 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.025" iyz="-0.001" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0.05 0.3" rpy="0.3 -0.2 0.5"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-2.0" upper="2.0" effort="30" velocity="3"/>
    <dynamics damping="0.05" friction="0.1"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0 0.01" rpy="0 0.2 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0.0005" iyy="0.02" iyz="0" izz="0.021"/>
    </inertial>
  </link>
  <joint name="joint3" type="prismatic">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0 0" rpy="0 0 0.2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.2" effort="100" velocity="0.5"/>
    <dynamics damping="1.0" friction="0.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
  </link>
  <joint name="tool_mount" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.1 0 0.02" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
  <joint name="joint4" type="continuous">
    <parent link="tool"/>
    <child link="link4"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0.02" friction="0.05"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0.01 0.08" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0002"/>
    </inertial>
  </link>
  <joint name="flange" type="fixed">
    <parent link="link4"/>
    <child link="flange_link"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
  <link name="flange_link"/>
</robot>
