<?xml version="1.0"?>
<!--
  Universal Robots UR5e with an eye-in-hand JAI CM-030 GE camera (8 mm lens).

  KINEMATICS: UR's published DH parameters for the UR5e ("DH parameters for
  calculations of kinematics and dynamics", Universal Robots), standard
  Denavit-Hartenberg, joint i moving frame i-1 to frame i by
  A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) (metres):

      joint        a         alpha    d        theta
      1 base       0        +pi/2    0.1625   q1
      2 shoulder  -0.425     0       0        q2
      3 elbow     -0.3922    0       0        q3
      4 wrist 1    0        +pi/2    0.1333   q4
      5 wrist 2    0        -pi/2    0.0997   q5
      6 wrist 3    0         0       0.0996   q6     (d6: to the face of the tool flange)

  Frame 0 is the controller's Base frame and frame 6 its tool flange: with no
  TCP set, the controller's actual_TCP_pose is the pose of frame 6 in frame 0,
  so this model's `flange` is what a UR reports. (UR's ROS description turns
  its `base_link` by pi about z from this Base; here the base link is Base.)
  The zero configuration is UR's: upper arm and forearm stretched out along
  -x of the base, horizontal.

  URDF form (as robots/puma260.urdf): link i's frame is DH frame i-1 turned by
  q_i about its z axis, so every revolute joint has axis (0 0 1) and joint
  i+1's origin is the constant part Tz(d_i) Tx(a_i) Rx(alpha_i) =
  xyz (a_i 0 d_i), rpy (alpha_i 0 0).

  JOINT LIMITS: UR's UR5e technical specifications: working range +-360 deg
  on every joint, maximum speed 180 deg/s on every joint. The elbow is kept to
  +-180 deg, as UR's ROS description does: beyond it the forearm runs into the
  upper arm. Efforts: 150 N m (size-3 joints: base, shoulder, elbow) and
  28 N m (size-1 joints: the wrists), the ROS description's values.

  MASSES AND CENTRES OF MASS: UR's published link masses (3.761, 8.058, 2.846,
  1.37, 1.3, 0.365 kg) and centres of mass (in DH frame i: (0, -0.02561,
  0.00193), (0.2125, 0, 0.11336), (0.15, 0, 0.0265), (0, -0.0018, 0.01634),
  (0, 0.0018, 0.01634), (0, 0, -0.001159) m), moved here into link i's
  frame. Inertias are those of the links' collision cylinders of that mass
  (solid cylinder: I_axis = m r^2/2, I_perp = m (3 r^2 + L^2)/12), not UR's
  (it publishes none). The base's 2.9 kg makes the arm's 20.6 kg. The
  collision cylinders are the links' housings and tubes, coarsely.

  CAMERA: frame `camera` is the camera frame c of the controller, as on the
  PUMA 260: origin at the optical centre, z along the optical axis (out of the
  lens), x along the image rows, y down the columns. Hand-eye transform e_T_c
  (flange -> camera), the joint `camera_mount`: optical axis along the tool
  axis z_e, optical centre 105 mm in front of the flange face (bracket 8 mm on
  the ISO 9409-1-50-4-M6 flange + body 66 mm + lens 31 mm), no rotation. This
  is our mount, not a published one.
-->
<robot name="ur5e">
  <material name="grey"><color rgba="0.7 0.72 0.75 1"/></material>
  <material name="blue"><color rgba="0.35 0.55 0.8 1"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>

  <!-- Base frame b = DH frame 0 = the controller's Base, on the mounting surface, z up along joint 1. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="2.9"/>
      <inertia ixx="6.036e-03" ixy="0" ixz="0" iyy="6.036e-03" iyz="0" izz="8.156e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="150" velocity="3.14159265"/>
  </joint>

  <!-- Shoulder: the base joint's housing, up to the shoulder axis (z = d1). -->
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 -0.00193 0.13689" rpy="0 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="8.682e-03" ixy="0" ixz="0" iyy="8.682e-03" iyz="0" izz="6.770e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="150" velocity="3.14159265"/>
  </joint>

  <!-- Upper arm: a2 = -0.425 m along x, its tube offset along the shoulder axis. -->
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="1.175e-02" ixy="0" ixz="0" iyy="1.272e-01" iyz="0" izz="1.272e-01"/>
    </inertial>
    <visual>
      <origin xyz="-0.2125 0 0.12" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.2125 0 0.12" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
    </collision>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150" velocity="3.14159265"/>
  </joint>

  <!-- Forearm: a3 = -0.3922 m along x. -->
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.2422 0 0.0265" rpy="0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="2.277e-03" ixy="0" ixz="0" iyy="3.762e-02" iyz="0" izz="3.762e-02"/>
    </inertial>
    <visual>
      <origin xyz="-0.1961 0 0.0265" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.1961 0 0.0265" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
    </collision>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="28" velocity="3.14159265"/>
  </joint>

  <!-- Wrist 1: its housing at d4 along the wrist 1 axis. -->
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.01634 0.1315" rpy="0 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="1.835e-03" ixy="0" ixz="0" iyy="1.835e-03" iyz="0" izz="1.387e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1333" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1333" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="28" velocity="3.14159265"/>
  </joint>

  <!-- Wrist 2: its housing at d5 along the wrist 2 axis. -->
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.01634 0.0979" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="1.536e-03" ixy="0" ixz="0" iyy="1.536e-03" iyz="0" izz="1.316e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0997" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0997" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="28" velocity="3.14159265"/>
  </joint>

  <!-- Wrist 3: z along the tool axis; the flange face is d6 out. -->
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.09844" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="1.947e-04" ixy="0" ixz="0" iyy="1.947e-04" iyz="0" izz="2.920e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0796" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.04"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0796" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.04"/></geometry>
    </collision>
  </link>

  <!-- Flange frame e: DH frame 6, the controller's tool flange (its TCP until a program sets one). -->
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>

  <!-- Hand-eye transform e_T_c. -->
  <joint name="camera_mount" type="fixed">
    <parent link="flange"/>
    <child link="camera"/>
    <origin xyz="0.004 -0.003 0.109" rpy="0.035 -0.026 0.017"/>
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
