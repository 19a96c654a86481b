<?xml version="1.0"?>
<!--
  Unimation PUMA 260 with an eye-in-hand JAI CM-030 GE camera (8 mm lens).

  KINEMATICS: standard Denavit-Hartenberg parameters, joint i moving frame i-1
  to frame i by A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) (inches):

      joint   a      alpha    d       theta
      J1      0.0   +pi/2   13.0     q1
      J2      8.0    0      -2.5     q2
      J3      0.0   -pi/2   -2.5     q3
      J4      0.0   +pi/2    8.0     q4
      J5      0.0   -pi/2    0.0     q5
      J6      0.0    0       2.5     q6      (d6: to the face of the flange)

  Sources:
  - UPenn MEAM 520 PUMA 260 handout ("PUMA260: Link Lengths and Joint Angle
    Limits"): a = 13.0, b = 2.5, c = 8.0, d = 2.5, e = 8.0, f = 2.5 in (f to the
    front of the flange), and the joint ranges used below; its course FK code
    builds exactly the table above (A1 = dh(0, pi/2, a), A2 = dh(c, 0, -b),
    A3 = dh(0, -pi/2, -d), A4 = dh(0, pi/2, e), A5 = dh(0, -pi/2, 0),
    A6 = dh(0, 0, f)).
  - A Robotics-Toolbox (P. Corke) style model "Puma 260 ... params of 8/95"
    (public MATLAB file puma260.m): the same alpha/a/d for J1..J5; it uses
    d6 = 7.25 in because it includes a tool (a pen) beyond the flange.
  The two agree; the zero configuration is the "L" pose: upper arm horizontal
  along +x of the base, forearm vertical, wrist straight (tool axis up).

  URDF form: link i's frame is DH frame i-1 turned by q_i about its z axis,
  so every revolute joint has axis (0 0 1) and joint i+1's origin is the
  constant part Tz(d_i) Tx(a_i) Rx(alpha_i) = xyz (a_i 0 d_i), rpy (alpha_i 0 0).
  1 in = 0.0254 m: 13.0 in = 0.3302 m, 8.0 in = 0.2032 m, 2.5 in = 0.0635 m.

  JOINT LIMITS: position ranges of the UPenn handout (degrees, from the zero
  pose): J1 [-180, 110], J2 [-75, 240], J3 [-235, 60], J4 [-580, 40],
  J5 [-30, 200], J6 [-215, 295]. Velocity and effort limits are plausible
  values for a 13 kg arm with a 1 kg payload, not datasheet values.

  MASSES AND INERTIAS: not published; plausible values summing to 13.0 kg
  (base column 4.5, link1 2.5, link2 3.0, link3 2.0, link4 0.5, link5 0.3,
  link6 0.2), each inertia that of the link's collision primitive of that
  mass (solid cylinder: I_axis = m r^2/2, I_perp = m (3 r^2 + L^2)/12;
  box: I_x = m (y^2 + z^2)/12). The camera (0.19 kg body + 0.06 kg lens) is
  payload, not part of the 13 kg.

  CAMERA: frame `camera` is the camera frame c of the controller: origin at the
  optical centre, z along the optical axis (out of the lens), x along the
  image rows (u, right), y down the columns (v). Hand-eye transform
  e_T_c (flange -> camera): optical axis along the tool axis z_e, optical
  centre 105 mm in front of the flange face (bracket 8 mm + body 66 mm + lens
  31 mm, the pinhole taken at the front of the lens), no rotation. This is our mount, not the paper's (it gives
  none).
-->
<robot name="puma260">
  <material name="grey"><color rgba="0.6 0.6 0.62 1"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>

  <!-- Base frame b = DH frame 0, on the mounting surface, z up along J1. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="2.220e-02" ixy="0" ixz="0" iyy="2.220e-02" iyz="0" izz="1.440e-02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.20"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.20"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="1.91986218" effort="30" velocity="2.0"/>
  </joint>

  <!-- Waist: the rotating column and shoulder housing, up to the J2 axis (z = 13 in). -->
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.28" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="7.146e-03" ixy="0" ixz="0" iyy="7.146e-03" iyz="0" izz="6.125e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.28" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.28" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.3302" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.30899694" upper="4.18879020" effort="40" velocity="2.0"/>
  </joint>

  <!-- Upper arm: 8 in along x, offset -2.5 in along the J2 axis. -->
  <link name="link2">
    <inertial>
      <origin xyz="0.09 0 -0.03" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="2.125e-03" ixy="0" ixz="0" iyy="2.050e-02" iyz="0" izz="2.083e-02"/>
    </inertial>
    <visual>
      <origin xyz="0.10 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.28 0.07 0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.10 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.28 0.07 0.06"/></geometry>
    </collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.2032 0 -0.0635" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.10152374" upper="1.04719755" effort="20" velocity="2.0"/>
  </joint>

  <!-- Elbow and forearm: the forearm runs 8 in along +y of this frame, at z = -2.5 in. -->
  <link name="link3">
    <inertial>
      <origin xyz="0 0.09 -0.0635" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="7.279e-03" ixy="0" ixz="0" iyy="1.225e-03" iyz="0" izz="7.279e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0.09 -0.0635" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.20"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.09 -0.0635" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.20"/></geometry>
    </collision>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 -0.0635" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-10.12290966" upper="0.69813170" effort="5" velocity="4.0"/>
  </joint>

  <!-- Wrist roll housing, at the far end of the forearm (z up to 8 in). -->
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="2.167e-04" ixy="0" ixz="0" iyy="2.167e-04" iyz="0" izz="2.250e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
    </collision>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.2032" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.52359878" upper="3.49065850" effort="5" velocity="4.0"/>
  </joint>

  <!-- Wrist bend, centred on the wrist centre. -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="1.080e-04" ixy="0" ixz="0" iyy="1.080e-04" iyz="0" izz="1.080e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.75245789" upper="5.14871537" effort="3" velocity="4.0"/>
  </joint>

  <!-- Flange roll: z along the tool axis; the flange face is 2.5 in out. -->
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.0410" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="6.500e-05" ixy="0" ixz="0" iyy="6.500e-05" iyz="0" izz="6.250e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0410" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.045"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0410" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.045"/></geometry>
    </collision>
  </link>

  <!-- Flange frame e: DH frame 6, on the face of the flange. -->
  <joint name="flange_joint" type="fixed">
    <parent link="link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0635" rpy="0 0 0"/>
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
