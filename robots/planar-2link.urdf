<?xml version="1.0"?>
<!--
  The project's planar two-link arm (docs/MODEL.md section 1.5, crates/core/src/planar.rs,
  `PlanarArm::default()`, `[robot."planar-2link"]`), written 2026-12-21 from those numbers:
  l1 = 0.20 m, l2 = 0.15 m, m1 = 0.10 kg, m2 = 0.06 kg, uniform rods (centre of mass at half
  length, I = m l^2 / 12 about the centre), q1 in [-1.6, 1.6], q2 in [-2.4, 2.4] rad.

  Frames: base_link has z up. At q = 0 the arm hangs along -z. Both joint axes are (0, -1, 0),
  so a positive angle swings the tip toward +x and the arm moves in the base x-z plane
  (MODEL.md's vertical x-y plane, with its y "up" being z here). q1 (planar_joint1) is link 1's
  absolute angle from the downward vertical, q2 (planar_joint2) the elbow angle relative to link 1.
  Each link frame sits at its joint; the link runs along its -z. The fixed joint tip_joint puts
  the link `tip` at the end of link 2.

  Assumed (not in MODEL.md): each rod's inertia about its own long axis (z) is 0; about the two
  transverse axes m l^2 / 12 (y is the in-plane rotation axis, x the third axis). Effort limit
  0.2 Nm and velocity limit 10 rad/s for both joints. No damping or friction. No visuals.
  Total mass 0.16 kg. The tip is at (l1 sin q1 + l2 sin(q1+q2), 0, -(l1 cos q1 + l2 cos(q1+q2)))
  here; planar.rs measures the same point from its q = 0 position, with y up.
-->
<robot name="planar-2link">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.00033333333333333335" ixy="0" ixz="0" iyy="0.00033333333333333335" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="planar_joint1" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link1"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.6" upper="1.6" effort="0.2" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="0.0001125" ixy="0" ixz="0" iyy="0.0001125" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="planar_joint2" type="revolute">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.4" upper="2.4" effort="0.2" velocity="10"/>
  </joint>
  <link name="tip"/>
  <joint name="tip_joint" type="fixed">
    <origin xyz="0 0 -0.15" rpy="0 0 0"/>
    <parent link="link2"/>
    <child link="tip"/>
  </joint>
</robot>
