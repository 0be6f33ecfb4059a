<?xml version="1.0"?>
<!--
  Franka Emika Panda arm (Franka Robotics calls it "FER", Franka Emika Robot), flange only.

  Source: the maker's description package, github.com/frankarobotics/franka_description
  (formerly frankaemika/franka_description), commit 566ba44abc48be2fca16050c406562e22f85793b (tag 1.0.1, 2025-07-09), files
    robots/common/franka_arm.xacro   joint/link structure, joint axes (all z), fixed joint8 to link8
    robots/fer/kinematics.yaml       joint origins (xyz, rpy)               (last changed 1ddff9b, 2023-12-18)
    robots/fer/joint_limits.yaml     lower/upper/effort/velocity            (last changed 1ddff9b, 2023-12-18)
    robots/fer/inertials.yaml        mass, COM origin, full inertia tensor  (last changed 4bb824f, 2024-06-05)
    robots/fer/dynamics.yaml         damping, friction                      (last changed 126353b, 2024-06-18)
    robots/common/utils.xacro        how the yaml values become URDF elements
  Read 2026-12-21 from the stored snapshot of that repository; numbers copied verbatim.

  Changes against `xacro robots/fer/fer.urdf.xacro hand:=false`:
    - prefix "fer_" renamed "panda_" (the arm_id franka_ros used); base link is panda_link0, the
      world link "base" and its fixed joint "fer_base_joint" are dropped;
    - hand, fingers and TCP not included (hand:=false); tip link panda_link8 (the flange) by the
      fixed joint panda_joint8, kept as published (0.107 m along link7's z);
    - <visual>/<collision> removed (the meshes are not shipped); no self-collision (_sc) links;
    - <dynamics> keeps only the URDF attributes damping and friction; the Gazebo-only attributes
      D, K, mu_coulomb, mu_viscous of dynamics.yaml (1, 7000, 0, 16 for every joint) are dropped;
    - <safety_controller> kept as the xacro expands it.
  Note: these inertials are the maker's current published values; franka_ros' older
  franka_description/robots/common/inertial.yaml carried different (identified, Gaz et al. 2019) ones.
-->
<robot name="panda">
  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.0172 0.0004 0.0745" rpy="0 0 0"/>
      <mass value="2.3966"/>
      <inertia ixx="0.009" ixy="0.0" ixz="0.002" iyy="0.0115" iyz="0.0" izz="0.0085"/>
    </inertial>
  </link>
  <link name="panda_link1">
    <inertial>
      <origin xyz="0.00033 -0.02204 -0.04762" rpy="0 0 0"/>
      <mass value="2.7907"/>
      <inertia ixx="0.01564782655" ixy="5.31236e-06" ixz="-3.676721e-05" iyy="0.01439883526" iyz="-0.00248480843" izz="0.00500443991"/>
    </inertial>
  </link>
  <joint name="panda_joint1" type="revolute">
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87.0" velocity="2.175"/>
    <safety_controller k_position="100.0" k_velocity="40.0" soft_lower_limit="-2.8973" soft_upper_limit="2.8973"/>
    <dynamics damping="0.003" friction="0.2"/>
  </joint>
  <link name="panda_link2">
    <inertial>
      <origin xyz="0.00038 -0.09211 0.01908" rpy="0 0 0"/>
      <mass value="2.542"/>
      <inertia ixx="0.01662427728" ixy="3.086077e-05" ixz="8.3594e-06" iyy="0.00462501261" iyz="0.0035589983" izz="0.01545124526"/>
    </inertial>
  </link>
  <joint name="panda_joint2" type="revolute">
    <origin xyz="0 0 0" rpy="-1.570796326794897 0 0"/>
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87.0" velocity="2.175"/>
    <safety_controller k_position="100.0" k_velocity="40.0" soft_lower_limit="-1.7628" soft_upper_limit="1.7628"/>
    <dynamics damping="0.003" friction="0.2"/>
  </joint>
  <link name="panda_link3">
    <inertial>
      <origin xyz="0.05152 0.01696 -0.02971" rpy="0 0 0"/>
      <mass value="2.2513"/>
      <inertia ixx="0.00631741992" ixy="0.00097309955" ixz="0.00292525834" iyy="0.00866285493" iyz="0.00093469224" izz="0.00657804051"/>
    </inertial>
  </link>
  <joint name="panda_joint3" type="revolute">
    <origin xyz="0 -0.316 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87.0" velocity="2.175"/>
    <safety_controller k_position="100.0" k_velocity="40.0" soft_lower_limit="-2.8973" soft_upper_limit="2.8973"/>
    <dynamics damping="0.003" friction="0.2"/>
  </joint>
  <link name="panda_link4">
    <inertial>
      <origin xyz="-0.05113 0.05825 0.01698" rpy="0 0 0"/>
      <mass value="2.2037"/>
      <inertia ixx="0.00784585566" ixy="-0.00339591957" ixz="0.00158704074" iyy="0.00649543136" iyz="-0.00181477884" izz="0.01003079917"/>
    </inertial>
  </link>
  <joint name="panda_joint4" type="revolute">
    <origin xyz="0.0825 0 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87.0" velocity="2.175"/>
    <safety_controller k_position="100.0" k_velocity="40.0" soft_lower_limit="-3.0718" soft_upper_limit="-0.0698"/>
    <dynamics damping="0.003" friction="0.2"/>
  </joint>
  <link name="panda_link5">
    <inertial>
      <origin xyz="-0.00005 0.03730 -0.09280" rpy="0 0 0"/>
      <mass value="2.2855"/>
      <inertia ixx="0.02297014781" ixy="-9.49345e-06" ixz="-2.063156e-05" iyy="0.02095060919" iyz="0.00382345782" izz="0.00430606551"/>
    </inertial>
  </link>
  <joint name="panda_joint5" type="revolute">
    <origin xyz="-0.0825 0.384 0" rpy="-1.570796326794897 0 0"/>
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12.0" velocity="2.61"/>
    <safety_controller k_position="100.0" k_velocity="40.0" soft_lower_limit="-2.8973" soft_upper_limit="2.8973"/>
    <dynamics damping="0.003" friction="0.2"/>
  </joint>
  <link name="panda_link6">
    <inertial>
      <origin xyz="0.06572 -0.00371 0.00153" rpy="0 0 0"/>
      <mass value="1.353"/>
      <inertia ixx="0.00087964522" ixy="-0.00021487814" ixz="-0.00011911662" iyy="0.00277796968" iyz="1.274322e-05" izz="0.00286701969"/>
    </inertial>
  </link>
  <joint name="panda_joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12.0" velocity="2.61"/>
    <safety_controller k_position="100.0" k_velocity="40.0" soft_lower_limit="-0.0175" soft_upper_limit="3.7525"/>
    <dynamics damping="0.003" friction="0.2"/>
  </joint>
  <link name="panda_link7">
    <inertial>
      <origin xyz="0.00089 -0.00044 0.05491" rpy="0 0 0"/>
      <mass value="0.35973"/>
      <inertia ixx="0.00019541063" ixy="1.65231e-06" ixz="1.48826e-06" iyy="0.00019210361" iyz="-1.31132e-06" izz="0.00017936256"/>
    </inertial>
  </link>
  <joint name="panda_joint7" type="revolute">
    <origin xyz="0.088 0 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12.0" velocity="2.61"/>
    <safety_controller k_position="100.0" k_velocity="40.0" soft_lower_limit="-2.8973" soft_upper_limit="2.8973"/>
    <dynamics damping="0.003" friction="0.2"/>
  </joint>
  <link name="panda_link8"/>
  <joint name="panda_joint8" type="fixed">
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
  </joint>
</robot>
