<?xml version="1.0"?>
<!-- Schunk SDH (3 fingers, 7 DoF) for gmctl, written from shared/reference/sdh-hand.md.
     Primitive collision shapes: box palm, cylinder finger bases, capsule links (r = 0.014 m).
     The knuckle DoF drives two revolute joints with the same angle: knuckle (finger1, axis +z)
     and knuckle_mirror (finger2, axis -z); pybullet ignores <mimic>, so drive both.
     Load in pybullet with URDF_USE_IMPLICIT_CYLINDER (gmctl.hand.kinematics.PYBULLET_LOAD_FLAGS). -->
<robot name="schunk_sdh">
  <link name="palm">
    <inertial>
      <origin xyz="-0.00955 0 0.0357" rpy="0 0 0"/>
      <mass value="1.03"/>
      <inertia ixx="0.00178909626666667" ixy="0" ixz="0" iyy="0.00160949945833333" iyz="0" izz="0.00237548985833333"/>
    </inertial>
    <visual>
      <origin xyz="-0.00955 0 0.0357" rpy="0 0 0"/>
      <geometry><box size="0.1131 0.122 0.0772"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.00955 0 0.0357" rpy="0 0 0"/>
      <geometry><box size="0.1131 0.122 0.0772"/></geometry>
    </collision>
  </link>
  <link name="finger1_base">
    <inertial>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <mass value="0.047"/>
      <inertia ixx="9.7819925e-06" ixy="0" ixz="0" iyy="9.7819925e-06" iyz="0" izz="1.179136e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0224" length="0.0315"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0224" length="0.0315"/></geometry>
    </collision>
  </link>
  <joint name="knuckle" type="revolute">
    <parent link="palm"/>
    <child link="finger1_base"/>
    <origin xyz="0.01905 0.033 0.0745" rpy="0 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5707963267949" effort="5" velocity="1.5"/>
  </joint>
  <link name="finger1_proximal">
    <inertial>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <mass value="0.167"/>
      <inertia ixx="0.000190633979166667" ixy="0" ixz="0" iyy="0.000190633979166667" iyz="0" izz="1.6366e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0865"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0865"/></geometry>
    </collision>
  </link>
  <joint name="finger1_proximal" type="revolute">
    <parent link="finger1_base"/>
    <child link="finger1_proximal"/>
    <origin xyz="0 0 0.0165" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5" velocity="1.5"/>
  </joint>
  <link name="finger1_distal">
    <inertial>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <mass value="0.093"/>
      <inertia ixx="5.73054375e-05" ixy="0" ixz="0" iyy="5.73054375e-05" iyz="0" izz="9.114e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0545"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0545"/></geometry>
    </collision>
  </link>
  <joint name="finger1_distal" type="revolute">
    <parent link="finger1_proximal"/>
    <child link="finger1_distal"/>
    <origin xyz="0 0 0.0865" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5" velocity="1.5"/>
  </joint>
  <link name="finger1_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0001"/>
      <inertia ixx="1e-09" ixy="0" ixz="0" iyy="1e-09" iyz="0" izz="1e-09"/>
    </inertial>
  </link>
  <joint name="finger1_tip_joint" type="fixed">
    <parent link="finger1_distal"/>
    <child link="finger1_tip"/>
    <origin xyz="0.014 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="thumb_base">
    <inertial>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <mass value="0.047"/>
      <inertia ixx="9.7819925e-06" ixy="0" ixz="0" iyy="9.7819925e-06" iyz="0" izz="1.179136e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0224" length="0.0315"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0224" length="0.0315"/></geometry>
    </collision>
  </link>
  <joint name="thumb_base_joint" type="fixed">
    <parent link="palm"/>
    <child link="thumb_base"/>
    <origin xyz="-0.03811 0 0.0745" rpy="0 0 0"/>
  </joint>
  <link name="thumb_proximal">
    <inertial>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <mass value="0.167"/>
      <inertia ixx="0.000190633979166667" ixy="0" ixz="0" iyy="0.000190633979166667" iyz="0" izz="1.6366e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0865"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0865"/></geometry>
    </collision>
  </link>
  <joint name="thumb_proximal" type="revolute">
    <parent link="thumb_base"/>
    <child link="thumb_proximal"/>
    <origin xyz="0 0 0.0165" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5" velocity="1.5"/>
  </joint>
  <link name="thumb_distal">
    <inertial>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <mass value="0.093"/>
      <inertia ixx="5.73054375e-05" ixy="0" ixz="0" iyy="5.73054375e-05" iyz="0" izz="9.114e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0545"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0545"/></geometry>
    </collision>
  </link>
  <joint name="thumb_distal" type="revolute">
    <parent link="thumb_proximal"/>
    <child link="thumb_distal"/>
    <origin xyz="0 0 0.0865" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5" velocity="1.5"/>
  </joint>
  <link name="thumb_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0001"/>
      <inertia ixx="1e-09" ixy="0" ixz="0" iyy="1e-09" iyz="0" izz="1e-09"/>
    </inertial>
  </link>
  <joint name="thumb_tip_joint" type="fixed">
    <parent link="thumb_distal"/>
    <child link="thumb_tip"/>
    <origin xyz="0.014 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="finger2_base">
    <inertial>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <mass value="0.047"/>
      <inertia ixx="9.7819925e-06" ixy="0" ixz="0" iyy="9.7819925e-06" iyz="0" izz="1.179136e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0224" length="0.0315"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.01475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0224" length="0.0315"/></geometry>
    </collision>
  </link>
  <joint name="knuckle_mirror" type="revolute">
    <parent link="palm"/>
    <child link="finger2_base"/>
    <origin xyz="0.01905 -0.033 0.0745" rpy="0 0 3.14159265358979"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="1.5707963267949" effort="5" velocity="1.5"/>
    <mimic joint="knuckle" multiplier="1" offset="0"/>
  </joint>
  <link name="finger2_proximal">
    <inertial>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <mass value="0.167"/>
      <inertia ixx="0.000190633979166667" ixy="0" ixz="0" iyy="0.000190633979166667" iyz="0" izz="1.6366e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0865"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.04325" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0865"/></geometry>
    </collision>
  </link>
  <joint name="finger2_proximal" type="revolute">
    <parent link="finger2_base"/>
    <child link="finger2_proximal"/>
    <origin xyz="0 0 0.0165" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5" velocity="1.5"/>
  </joint>
  <link name="finger2_distal">
    <inertial>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <mass value="0.093"/>
      <inertia ixx="5.73054375e-05" ixy="0" ixz="0" iyy="5.73054375e-05" iyz="0" izz="9.114e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0545"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.02725" rpy="0 0 0"/>
      <geometry><capsule radius="0.014" length="0.0545"/></geometry>
    </collision>
  </link>
  <joint name="finger2_distal" type="revolute">
    <parent link="finger2_proximal"/>
    <child link="finger2_distal"/>
    <origin xyz="0 0 0.0865" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267949" upper="1.5707963267949" effort="5" velocity="1.5"/>
  </joint>
  <link name="finger2_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0001"/>
      <inertia ixx="1e-09" ixy="0" ixz="0" iyy="1e-09" iyz="0" izz="1e-09"/>
    </inertial>
  </link>
  <joint name="finger2_tip_joint" type="fixed">
    <parent link="finger2_distal"/>
    <child link="finger2_tip"/>
    <origin xyz="0.014 0 0.045" rpy="0 0 0"/>
  </joint>
</robot>
