<?xml version="1.0"?>
<!-- The paper's 2-link planar arm (Section 5) written as a URDF by symtdc: point masses
     m1 = m2 = 0.5 kg at the link ends, l1 = 1 m, l2 = 0.8 m, Coulomb friction 0.02 N m.
     The arm moves in the x-z plane (gravity along -z); both axes are -y so that q1 is
     measured from +x towards +z as in the paper. Zero rotational inertia: point masses. -->
<robot name="paper_2link">
  <link name="base"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="50" velocity="20"/>
    <dynamics damping="0" friction="0.02"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="50" velocity="20"/>
    <dynamics damping="0" friction="0.02"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.8 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
