<?xml version="1.0"?>
<!--
  Franka Research 3 (FR3) with an eye-in-hand JAI CM-030 GE camera (8 mm lens).

  KINEMATICS: Franka's published parameters ("Robot and interface
  specifications", Franka's FCI documentation), in Craig's (modified)
  Denavit-Hartenberg convention: joint i moves frame i-1 to frame i by
  A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i) (metres):

      joint     a_{i-1}    d_i      alpha_{i-1}   theta_i
      1         0          0.333    0             q1
      2         0          0        -pi/2         q2
      3         0          0.316    +pi/2         q3
      4         0.0825     0        +pi/2         q4
      5        -0.0825     0.384    -pi/2         q5
      6         0          0        +pi/2         q6
      7         0.088      0        +pi/2         q7
      flange    0          0.107    0             0

  Frame 0 is the robot's base frame O and the flange frame F is what FCI
  reports as O_T_EE when no end effector is configured (F_T_EE = identity).

  URDF form: link i's frame is DH frame i. Since Rx(alpha) Tx(a) = Tx(a)
  Rx(alpha) and Rz(theta) Tz(d) = Tz(d) Rz(theta), A_i = [Tx(a_{i-1})
  Rx(alpha_{i-1}) Tz(d_i)] Rz(theta_i): joint i's origin is the constant
  part, xyz (a_{i-1}, -d_i sin alpha_{i-1}, d_i cos alpha_{i-1}), rpy
  (alpha_{i-1} 0 0), and every revolute joint turns about its z axis.

  JOINT LIMITS: Franka's published FR3 limits (the same document): position
  q_min = (-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159) rad,
  q_max = (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159) rad;
  velocity (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26) rad/s; torque 87 N m
  (joints 1-4) and 12 N m (joints 5-7). Acceleration (10 rad/s^2) and jerk
  (5000 rad/s^3) limits have no URDF field: the Franka driver
  (crates/link/src/franka) holds them.

  MASSES: Franka publishes the arm's weight (about 17.8 kg) but no link
  masses or inertias. The masses below are ours, summing to 17.8 kg, and each
  link's inertia is that of its collision cylinder of that mass (solid
  cylinder: I_axis = m r^2/2, I_perp = m (3 r^2 + L^2)/12). The collision
  cylinders are the links' housings and tubes, coarsely.

  CAMERA: frame `camera` is the camera frame c of the controller, as on the
  PUMA 260 and the UR5e: origin at the optical centre, z along the optical
  axis (out of the lens), x along the image rows, y down the columns.
  Hand-eye transform F_T_c (flange -> camera), the joint `camera_mount`:
  optical axis along the flange axis z_F, optical centre 105 mm in front of
  the flange face (bracket 8 mm on the ISO 9409-1-31.5-4-M5 flange + body
  66 mm + lens 31 mm), no rotation. This is our mount, not a published one.
-->
<robot name="fr3">
  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="grey"><color rgba="0.6 0.62 0.65 1"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>

  <!-- Base frame O = DH frame 0, on the mounting surface, z up along joint 1. -->
  <link name="fr3_link0">
    <inertial>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <mass value="2.9"/>
      <inertia ixx="1.2470e-02" ixy="0" ixz="0" iyy="1.2470e-02" iyz="0" izz="9.2800e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.18"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.18"/></geometry>
    </collision>
  </link>
  <joint name="fr3_joint1" type="revolute">
    <parent link="fr3_link0"/>
    <child link="fr3_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.7437" upper="2.7437" effort="87" velocity="2.62"/>
  </joint>

  <link name="fr3_link1">
    <inertial>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="1.1430e-02" ixy="0" ixz="0" iyy="1.1430e-02" iyz="0" izz="4.8600e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="fr3_joint2" type="revolute">
    <parent link="fr3_link1"/>
    <child link="fr3_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7837" upper="1.7837" effort="87" velocity="2.62"/>
  </joint>

  <link name="fr3_link2">
    <inertial>
      <origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="2.4898e-02" ixy="0" ixz="0" iyy="2.4898e-02" iyz="0" izz="4.8600e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.316"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.316"/></geometry>
    </collision>
  </link>
  <joint name="fr3_joint3" type="revolute">
    <parent link="fr3_link2"/>
    <child link="fr3_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9007" upper="2.9007" effort="87" velocity="2.62"/>
  </joint>

  <link name="fr3_link3">
    <inertial>
      <origin xyz="0.04 0 -0.06" rpy="0 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="4.8300e-03" ixy="0" ixz="0" iyy="4.8300e-03" iyz="0" izz="4.1400e-03"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="fr3_joint4" type="revolute">
    <parent link="fr3_link3"/>
    <child link="fr3_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0421" upper="-0.1518" effort="87" velocity="2.62"/>
  </joint>

  <link name="fr3_link4">
    <inertial>
      <origin xyz="-0.0825 0.19 0" rpy="1.5707963267948966 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="1.8687e-02" ixy="0" ixz="0" iyy="1.8687e-02" iyz="0" izz="2.8750e-03"/>
    </inertial>
    <visual>
      <origin xyz="-0.0825 0.19 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="-0.0825 0.19 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="fr3_joint5" type="revolute">
    <parent link="fr3_link4"/>
    <child link="fr3_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8065" upper="2.8065" effort="12" velocity="5.26"/>
  </joint>

  <link name="fr3_link5">
    <inertial>
      <origin xyz="0 0.03 -0.12" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="9.8958e-03" ixy="0" ixz="0" iyy="9.8958e-03" iyz="0" izz="3.1250e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0.03 -0.12" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.03 -0.12" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="fr3_joint6" type="revolute">
    <parent link="fr3_link5"/>
    <child link="fr3_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.5445" upper="4.5169" effort="12" velocity="4.18"/>
  </joint>

  <link name="fr3_link6">
    <inertial>
      <origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/>
      <mass value="1.6"/>
      <inertia ixx="2.3333e-03" ixy="0" ixz="0" iyy="2.3333e-03" iyz="0" izz="2.0000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="fr3_joint7" type="revolute">
    <parent link="fr3_link6"/>
    <child link="fr3_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0159" upper="3.0159" effort="12" velocity="5.26"/>
  </joint>

  <link name="fr3_link7">
    <inertial>
      <origin xyz="0 0 0.0535" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="1.1683e-03" ixy="0" ixz="0" iyy="1.1683e-03" iyz="0" izz="8.1000e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0535" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.107"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0535" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.107"/></geometry>
    </collision>
  </link>
  <!-- Flange frame F: d = 0.107 m along joint 7's axis. -->
  <joint name="fr3_flange_joint" type="fixed">
    <parent link="fr3_link7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>

  <!-- Hand-eye transform F_T_c. -->
  <joint name="camera_mount" type="fixed">
    <parent link="flange"/>
    <child link="camera"/>
    <origin xyz="0 0 0.105" rpy="0 0 0"/>
  </joint>

  <!-- Camera frame c: optical centre, z out of the lens. Body 44 x 29 x 66 mm
       behind a 34 mm x 31 mm lens. -->
  <link name="camera">
    <inertial>
      <origin xyz="0 0 -0.055" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="2.135e-04" ixy="0" ixz="0" iyy="2.364e-04" iyz="0" izz="5.785e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.064" rpy="0 0 0"/>
      <geometry><box size="0.044 0.029 0.066"/></geometry>
      <material name="black"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.0155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.017" length="0.031"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.064" rpy="0 0 0"/>
      <geometry><box size="0.044 0.029 0.066"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 -0.0155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.017" length="0.031"/></geometry>
    </collision>
  </link>
</robot>
