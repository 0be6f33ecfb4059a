<!--
PHANToM Premium 1.5A: the toolkit's built-in robot "phantom-1.5a" (docs/MODEL.md sections 1.1-1.4,
crates/core/src/robot.rs) as a MuJoCo MJCF model, for scripts/mujoco_plant.py. Every number is
from [robot."phantom-1.5a"] of configs/comparison-nopayload.toml (the same in every scenario
that uses the robot), or derived from those numbers as stated below.
python/tests/test_phantom_mjcf.py checks that MuJoCo's rigid-body dynamics of this file
reproduce the built-in closed form M(q), C(q, qd) qd, g(q) and the tip position h(q).

Frames. MuJoCo's world frame IS the toolkit's task frame: y up, gravity (0, -9.81, 0), the
origin at the end effector at q = 0 (so the site "tip" is at h(q)). At q1 = 0 the arm points
along +z. The shoulder (where the yaw axis meets the two elevation axes) is at (0, l2, -l1).

Joints, served by the plant in the order of the <motor> actuators:
  j1  base yaw about +y;
  j2  upper-arm elevation from the horizontal, about -x (positive raises the elbow);
  j3  forearm angle from the downward vertical, an ABSOLUTE angle, about -x (positive swings the
      tip forward). As on the real device the parallelogram drives it: j3 turns the crank "df"
      about the shoulder, and the coupler "c" carries the motion to the forearm "a".
  elbow, crank: passive hinges (relative angles), not served.

The parallelogram. A serial chain cannot give the forearm an absolute angle (MODEL.md section
1.3), so the model is a closed chain: base -> be (j2) -> a (elbow hinge at l1 along be), and
base -> df (j3) -> c (crank hinge at l3 along df). Two fixed-tendon equalities close it:
  elbow = j3 - j2   (the forearm's absolute angle is q3)
  crank = j2 - j3   (the coupler stays parallel to the upper arm)
With these, the coupler's far end (l1 along c) coincides with the point l3 along the forearm
from the elbow at every angle: the parallelogram shoulder-elbow-(that point)-crank end. The
angle form is linear in qpos (no drift of the loop's closure point, and no singularity where the
four bars line up, which a point "connect" constraint has inside the joint range at
q3 - q2 = +-pi/2). The constraints are as stiff as MuJoCo allows (solimp 0.9999, its maximum);
what is left of their softness makes the accelerations of j1..j3 differ from the closed form by
at most 1.2e-4 of their size (measured at 200 states by python/tests/test_phantom_mjcf.py).

Segments (MODEL.md 1.1; local x is the hinge axis in every segment):
  be   turns with q2 about the shoulder; local z along the upper arm, COM l5 along it (l5 < 0:
       behind the shoulder). Its published inertia is about the SHOULDER (M22 = Ibe_xx + ...
       has no mbe l5^2), so the COM inertia below is Ibe - mbe l5^2 on x and y.
  df   turns with q3 about the shoulder; local y along the crank, pointing up at q3 = 0; COM
       l6 along +y (the counterweight, opposite the crank end). Inertia about the shoulder too
       (M33 has no mdf l6^2): COM inertia Idf - mdf l6^2 on x and z.
  a    the forearm, length l2, COM l2/2 from the elbow, orientation q3; local y along it
       (pointing up at q3 = 0, the forearm hangs along -y). Inertia about its COM.
  c    the coupler, from the crank end (l3 along the q3 direction) parallel to the upper arm,
       COM l1/2 along it, orientation q2; local z along it. Inertia about its COM.
  base turns with q1; only its inertia about the yaw axis matters: ibase_yy. Its mass (1 g, on
       the yaw axis) and its x, z inertia have no effect: the base does not translate or tilt.

Two changes the published numbers need before MuJoCo takes them. The published hinge inertias
Ibe_xx = 11.09e-4 and Idf_xx = 7.11e-4 exceed Iyy + Izz (10.651e-4 and 6.875e-4): no rigid body
has such a tensor (MuJoCo refuses it: "A + B >= C"). The hinge-axis inertia of be and df enters
the dynamics only as a constant on M22 and M33, exactly as a rotor inertia on the joint does, so
the excess is moved to the joint's armature: 0.44e-4 kg m^2 on j2 (be keeps Ixx = 10.65e-4
about the shoulder) and 0.24e-4 on j3 (df keeps 6.87e-4). M(q) is unchanged.
(scripts/mujoco_plant.py's armature option replaces the served joints' armature: do not use it
with this file, or M22 and M33 lose these amounts.)

Derived numbers (l5 = -0.0368, l6 = 0.0527, masses of MODEL.md 1.1):
  be COM inertia: xx 10.65e-4 - 0.2359 l5^2 = 7.45534784e-4, yy 10.06e-4 - 0.2359 l5^2 =
    6.86534784e-4, zz 0.591e-4
  df COM inertia: xx 6.87e-4 - 0.1906 l6^2 = 1.57648526e-4, yy 0.629e-4, zz 6.246e-4 -
    0.1906 l6^2 = 0.95248526e-4

Friction and joint stops (MODEL.md 1.4). MuJoCo has no tanh friction and no spring stops;
both are MuJoCo constraint rows here, made to give (nearly) the built-in force laws. MuJoCo
gives such a row the force f = -(qdd + B v + K d r) / R, then bounds it (friction:
|f| <= frictionloss; limit: pushing out only); qdd, v are the joint's acceleration and
velocity, r the distance to the limit (negative beyond it), R = (1 - d) / d * w0, w0 the
joint's dof_invweight0 (279.84, 489.54, 1356.30 1/(kg m^2) for j1, j2, j3; a tendon of the
joint alone has the same tendon_invweight0), and for a negative solref (-k, -b) K = k / d^2,
B = b / d. With d = 1e-4 (solimp, MuJoCo's minimum) that is
  f = -(b v + k r) / ((1 - d) w0) - eps qdd,    eps = d / ((1 - d) w0):
a spring-damper, plus a small inertia eps while the row is not at its bound (3.6e-7, 2.0e-7,
7.4e-8 kg m^2 on j1, j2, j3). So b, k = (the wanted Nms/rad, Nm/rad) * 0.9999 * w0:
  friction  three saturated dampers per joint, the joint's own frictionloss row and two
            fixed tendons of that joint alone (j1_friction_2, _3, ...), each with its own row:
              bound F (Nm)      0.002635   0.004466   0.002899    (sum 0.01)
              slope s (Nms/rad) 0.04397    0.03619    0.01224     (F / s = 0.0599, 0.1234,
                                                                   0.2369 rad/s)
              f = -sum F clip(s qd / F, -1, 1)
            b = s * 0.9999 * w0 in solreffriction "0 -b" (j1: 12.3033, 10.1264, 3.42489; j2:
            21.5228, 17.7146, 5.99134; j3: 59.6305, 49.0795, 16.5994). The sum is the
            piecewise-linear fit of the built-in -0.01 tanh(10 qd) with the smallest largest
            error for three pieces: at most 1.74e-4 Nm apart at any velocity, the same bound
            0.01 Nm beyond 0.24 rad/s (tanh: 0.9826 of it there, 0.99991 at 0.5 rad/s). damping
            5e-4 is the built-in viscous part, exact. (One row, frictionloss 0.01 with a slope
            of 0.1, would be 2.4e-3 Nm off; MuJoCo's default solreffriction and solimpfriction
            make frictionloss nearly static friction, which holds a joint against up to 0.01 Nm,
            where tanh lets it creep.)
  stops     the range of MODEL.md 1.1 as joint limits, solreflimit "-k -b" with k = 10 * 0.9999
            * w0 (2798.11, 4894.88, 13561.6) and b = 0.05 * 0.9999 * w0 (13.9906, 24.4744,
            67.8082): beyond a limit f = -10 (q - limit) - 0.05 qd, pushing out only. The
            built-in stop is -10 (q - limit) - 0.1 qd while moving further in and the spring
            alone while moving out. A MuJoCo limit damps both ways, so it gets half the damping:
            about the same energy taken per contact (with 0.1 both ways, runs that hit the stops
            drift about 5 times further from the built-in model's).
The test pins both laws; if the masses change, w0 changes and so must b and k.

Differences from the built-in model that remain:
  - the equality constraints are soft (1.2e-4 of the accelerations, above);
  - friction: three pieces against tanh, above; stops: the damping while moving out, above;
  - each friction or limit row not at its bound adds its eps of inertia: the three friction
    rows of a joint moving slower than 0.06 rad/s together 1.1e-6, 6.1e-7, 2.2e-7 kg m^2, at
    most 8e-4 of M11 and 2.5e-4 of M22, M33;
  - no payload: the slave's pendulum payload of MODEL.md section 2.3 (every scenario but
    configs/comparison-nopayload.toml) is not modelled. This file is the robot of
    configs/comparison-nopayload.toml.
Integrator: RK4 at 0.5 ms, as the built-in plant (MODEL.md 7.1: 4 RK4 substeps per 2 ms tick, the
torque held); mujoco_plant.py sets the timestep to period / substeps. In 2 s runs without
friction and stops, MuJoCo's RK4 stayed within 1e-7 to 2e-6 rad of an RK4 of the closed form,
its Euler integrator 1e-2 to 0.6 rad.
The geoms are for the viewer only: no contacts, no mass (inertiafromgeom false).
-->
<mujoco model="phantom-1.5a">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.0005" gravity="0 -9.81 0" integrator="RK4"/>

  <default>
    <!-- solimp d = 1e-4 (MuJoCo's minimum): the friction and limit rows give the force their
         solref asks, -(b v + k r) / ((1 - d) w0), and little else (see above) -->
    <joint type="hinge" damping="0" frictionloss="0" armature="0"
           solimpfriction="0.0001 0.0001 0.001 0.5 2" solimplimit="0.0001 0.0001 0.001 0.5 2"/>
    <tendon solimpfriction="0.0001 0.0001 0.001 0.5 2"/>
    <geom type="capsule" size="0.004" contype="0" conaffinity="0" rgba="0.7 0.7 0.75 1"/>
    <!-- d = 0.9999 (MuJoCo's maximum): the parallelogram as stiff as MuJoCo allows -->
    <equality solref="0.002 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
  </default>

  <worldbody>
    <site name="origin" pos="0 0 0" size="0.003" rgba="1 0 0 1"/>
    <body name="base" pos="0 0.17 -0.215">
      <joint name="j1" axis="0 1 0" range="-1.57 1.57" damping="5e-4" frictionloss="0.002635"
             solreffriction="0 -12.3033" solreflimit="-2798.11 -13.9906"/>
      <inertial pos="0 0 0" mass="0.001" diaginertia="11.87e-4 11.87e-4 11.87e-4"/>
      <geom type="cylinder" fromto="0 -0.03 0 0 -0.01 0" size="0.03" rgba="0.3 0.3 0.3 1"/>

      <body name="be">
        <joint name="j2" axis="-1 0 0" range="-1.0 1.57" damping="5e-4" frictionloss="0.002635"
               solreffriction="0 -21.5228" solreflimit="-4894.88 -24.4744" armature="0.44e-4"/>
        <inertial pos="0 0 -0.0368" mass="0.2359"
                  diaginertia="7.45534784e-4 6.86534784e-4 0.591e-4"/>
        <geom fromto="0 0 -0.04 0 0 0.215"/>

        <body name="a" pos="0 0 0.215">
          <joint name="elbow" axis="-1 0 0"/>
          <inertial pos="0 -0.085 0" mass="0.0202"
                    diaginertia="0.4864e-4 0.001843e-4 0.4864e-4"/>
          <geom fromto="0 0 0 0 -0.17 0"/>
          <site name="tip" pos="0 -0.17 0" size="0.004" rgba="0 0.6 1 1"/>
        </body>
      </body>

      <body name="df">
        <joint name="j3" axis="-1 0 0" range="-0.5 2.0" damping="5e-4" frictionloss="0.002635"
               solreffriction="0 -59.6305" solreflimit="-13561.6 -67.8082" armature="0.24e-4"/>
        <inertial pos="0 0.0527 0" mass="0.1906"
                  diaginertia="1.57648526e-4 0.629e-4 0.95248526e-4"/>
        <geom fromto="0 0.0527 0 0 -0.0325 0"/>

        <body name="c" pos="0 -0.0325 0">
          <joint name="crank" axis="-1 0 0"/>
          <inertial pos="0 0 0.1075" mass="0.0249"
                    diaginertia="0.959e-4 0.959e-4 0.0051e-4"/>
          <geom fromto="0 0 0 0 0 0.215" size="0.003"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- The other two segments of each joint's friction (the first is the joint's own
         frictionloss): tendons of one joint each, so that each has a friction row of its own. -->
    <fixed name="j1_friction_2" frictionloss="0.004466" solreffriction="0 -10.1264">
      <joint joint="j1" coef="1"/></fixed>
    <fixed name="j1_friction_3" frictionloss="0.002899" solreffriction="0 -3.42489">
      <joint joint="j1" coef="1"/></fixed>
    <fixed name="j2_friction_2" frictionloss="0.004466" solreffriction="0 -17.7146">
      <joint joint="j2" coef="1"/></fixed>
    <fixed name="j2_friction_3" frictionloss="0.002899" solreffriction="0 -5.99134">
      <joint joint="j2" coef="1"/></fixed>
    <fixed name="j3_friction_2" frictionloss="0.004466" solreffriction="0 -49.0795">
      <joint joint="j3" coef="1"/></fixed>
    <fixed name="j3_friction_3" frictionloss="0.002899" solreffriction="0 -16.5994">
      <joint joint="j3" coef="1"/></fixed>

    <!-- elbow + j2 - j3 = 0: the forearm's absolute angle is q3 -->
    <fixed name="close_forearm">
      <joint joint="elbow" coef="1"/>
      <joint joint="j2" coef="1"/>
      <joint joint="j3" coef="-1"/>
    </fixed>
    <!-- crank + j3 - j2 = 0: the coupler stays parallel to the upper arm -->
    <fixed name="close_coupler">
      <joint joint="crank" coef="1"/>
      <joint joint="j3" coef="1"/>
      <joint joint="j2" coef="-1"/>
    </fixed>
  </tendon>

  <equality>
    <tendon name="parallelogram_forearm" tendon1="close_forearm"/>
    <tendon name="parallelogram_coupler" tendon1="close_coupler"/>
  </equality>

  <!-- The served joints, in this order: mujoco_plant.py serves the joints of the motors. It
       applies the bridge's torque to these dofs directly (qfrc_applied); ctrl stays 0. -->
  <actuator>
    <motor name="m1" joint="j1"/>
    <motor name="m2" joint="j2"/>
    <motor name="m3" joint="j3"/>
  </actuator>
</mujoco>
