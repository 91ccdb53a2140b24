<?xml version="1.0"?>
<!--
  KUKA LWR4+ (7-DoF), written by hand from its standard Denavit-Hartenberg table.

  Kinematics (standard DH of the LWR4+; link i transform = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)):
      i :     1        2       3       4       5       6       7
      a :     0        0       0       0       0       0       0
      d :  0.3105     0      0.4      0      0.39     0     0.078   [m]
  alpha :  +pi/2    -pi/2   -pi/2   +pi/2   +pi/2   -pi/2     0
  This twist choice makes joint axes 2 and 6 parallel and joint 4 opposite to
  them at q = 0, the same pattern as the KUKA iiwa / LWR.
  URDF link frames equal DH frames: lwr_link_0 is DH frame 0 (base); joint
  lwr_joint_i rotates about its own z, its origin is the fixed part of DH link
  i-1, Tz(d_{i-1}) Rx(alpha_{i-1}) (identity for joint 1), so lwr_link_i is DH
  frame i-1 rotated by q_i about z. lwr_flange = DH end frame T_0_7 (fixed
  Tz(0.078) after lwr_link_7).

  Limits (KUKA LWR4+ datasheet values, as commonly quoted):
      position  +-170, +-120, +-170, +-120, +-170, +-120, +-170 deg
      velocity   110,   110,   128,   128,   204,   184,   184  deg/s
      effort     176,   176,   100,   100,   100,    38,    38  N m
  stored below in rad, rad/s and N m.

  Masses and inertias are ROUGH, not identified: links 1..7 =
  2.7, 2.7, 2.5, 2.5, 1.7, 1.6, 0.3 kg (sum 14.0 kg) plus base 2.0 kg = 16 kg,
  the datasheet total, split roughly by link size; brush 0.2 kg. Each link is a solid
  cylinder of radius 0.06 m whose length is the link's segment to the next
  joint at a distinct position, centre of mass halfway along it, in the link
  frame (Ixx=Iyy=m(3r^2+L^2)/12, Izz=m r^2/2 about the cylinder axis). Links 2,
  4 and 6 have d = 0, so their segment is the following link's segment seen in
  their own frame (along +y, -y, +y): they overlap links 3, 5 and 7. The base
  is a short cylinder (0.11 m) just above its origin. Identified dynamic
  parameters in the literature (e.g. Jubien, Gautier and Janot 2014) differ;
  do not use these for model-based torque control.

  Brush (a project choice for the sweeping task): frame "brush" is 0.15 m along
  the flange z axis, z pointing out of the flange (toward the table when the
  tool points down); bristles are a 0.12 x 0.04 x 0.03 m box just above that
  contact point, on a 0.12 m handle.
-->
<robot name="kuka_lwr4">
  <material name="lwr_orange"><color rgba="1.0 0.5 0.0 1.0"/></material>
  <material name="lwr_grey"><color rgba="0.6 0.6 0.6 1.0"/></material>
  <material name="brush_dark"><color rgba="0.15 0.15 0.15 1.0"/></material>
  <link name="lwr_link_0">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.004466666666666667" ixy="0" ixz="0" iyy="0.004466666666666667" iyz="0" izz="0.004900000000000001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.11"/></geometry>
      <material name="lwr_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.11"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_1">
    <inertial>
      <origin xyz="0 0 0.15525" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.024122306250000003" ixy="0" ixz="0" iyy="0.024122306250000003" iyz="0" izz="0.00486"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15525" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3105"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15525" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.3105"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_2">
    <inertial>
      <origin xyz="0 0.2 0" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.03843000000000001" ixy="0" ixz="0" iyy="0.00486" iyz="0" izz="0.03843000000000001"/>
    </inertial>
    <visual>
      <origin xyz="0 0.2 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.4"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.2 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.4"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_3">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.03558333333333334" ixy="0" ixz="0" iyy="0.03558333333333334" iyz="0" izz="0.0045"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.4"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.4"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_4">
    <inertial>
      <origin xyz="0 -0.195 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0339375" ixy="0" ixz="0" iyy="0.0045" iyz="0" izz="0.0339375"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.195 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.39"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 -0.195 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.39"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_5">
    <inertial>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.0230775" ixy="0" ixz="0" iyy="0.0230775" iyz="0" izz="0.00306"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.39"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.39"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_6">
    <inertial>
      <origin xyz="0 0.039 0" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.0022512" ixy="0" ixz="0" iyy="0.0028799999999999997" iyz="0" izz="0.0022512"/>
    </inertial>
    <visual>
      <origin xyz="0 0.039 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.078"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.039 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.078"/></geometry>
    </collision>
  </link>
  <link name="lwr_link_7">
    <inertial>
      <origin xyz="0 0 0.039" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00042209999999999996" ixy="0" ixz="0" iyy="0.00042209999999999996" iyz="0" izz="0.0005399999999999999"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.039" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.078"/></geometry>
      <material name="lwr_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.039" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.078"/></geometry>
    </collision>
  </link>
  <joint name="lwr_joint_1" type="revolute">
    <parent link="lwr_link_0"/>
    <child link="lwr_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.9198621771937625" effort="176.0"/>
  </joint>
  <joint name="lwr_joint_2" type="revolute">
    <parent link="lwr_link_1"/>
    <child link="lwr_link_2"/>
    <origin xyz="0 0 0.3105" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.9198621771937625" effort="176.0"/>
  </joint>
  <joint name="lwr_joint_3" type="revolute">
    <parent link="lwr_link_2"/>
    <child link="lwr_link_3"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.234021442552742" effort="100.0"/>
  </joint>
  <joint name="lwr_joint_4" type="revolute">
    <parent link="lwr_link_3"/>
    <child link="lwr_link_4"/>
    <origin xyz="0 0 0.4" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="2.234021442552742" effort="100.0"/>
  </joint>
  <joint name="lwr_joint_5" type="revolute">
    <parent link="lwr_link_4"/>
    <child link="lwr_link_5"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="3.5604716740684323" effort="100.0"/>
  </joint>
  <joint name="lwr_joint_6" type="revolute">
    <parent link="lwr_link_5"/>
    <child link="lwr_link_6"/>
    <origin xyz="0 0 0.39" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="3.2114058236695664" effort="38.0"/>
  </joint>
  <joint name="lwr_joint_7" type="revolute">
    <parent link="lwr_link_6"/>
    <child link="lwr_link_7"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="3.2114058236695664" effort="38.0"/>
  </joint>
  <link name="lwr_flange"/>
  <joint name="lwr_flange_joint" type="fixed">
    <parent link="lwr_link_7"/>
    <child link="lwr_flange"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
  </joint>
  <link name="brush">
    <inertial>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="4.1666666666666665e-05" ixy="0" ixz="0" iyy="0.000255" iyz="0" izz="0.0002666666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><box size="0.12 0.04 0.03"/></geometry>
      <material name="brush_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><box size="0.12 0.04 0.03"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.12"/></geometry>
      <material name="brush_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="brush_joint" type="fixed">
    <parent link="lwr_flange"/>
    <child link="brush"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
</robot>
