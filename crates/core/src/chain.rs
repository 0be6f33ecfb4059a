//! Generic rigid-body dynamics of a serial kinematic chain of revolute and prismatic joints
//! (Featherstone, "Rigid Body Dynamics Algorithms", 2008): forward kinematics, the geometric
//! Jacobian and `Jdot qdot`, inverse dynamics (RNEA), gravity, the mass matrix (CRBA) and forward
//! dynamics. Generic over the joint count `N` at compile time, allocation-free, deterministic.
//! A chain is built from a URDF by `teleop-scenario`; fixed joints are merged into their parent
//! body there ([`Inertial::transformed`], [`Inertial::combined`]).
//!
//! Conventions. Units SI (m, kg, rad, s; torques Nm for revolute, N for prismatic joints). All
//! inherent methods of [`Chain`] work in the BASE frame; the [`crate::Robot`] implementation
//! expresses position, Jacobian and `Jdot qdot` in [`Chain::task`] instead. Body `i`'s frame is
//! joint `i`'s frame (`origin`, in body `i - 1`'s frame or the base) moved by `q_i` along `axis`.
//! 6-row quantities ([`Chain::jacobian`], [`Chain::jacobian_dot`], [`Chain::jdot_qd`]) put the
//! LINEAR rows first (0..3: velocity or classical acceleration of the tip frame's origin), then
//! the ANGULAR rows (3..6), base axes: Pinocchio's `LOCAL_WORLD_ALIGNED` frame Jacobian.
//! Internally the recursions run on spatial vectors in base coordinates (Plücker coordinates at
//! the base origin, angular part first), so composite and articulated inertias add without
//! coordinate transforms. Every method works on fixed-size stack values only (no allocation).

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::math::{Jacobian, Matrix, Vector};
use crate::robot::{RigidBodyTerms, Robot};

/// How a joint moves its child body along its axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// A rotation about the axis by `q` (rad).
    Revolute,
    /// A translation along the axis by `q` (m).
    Prismatic,
}

/// A body's mass properties: its mass, the centre of mass and the rotational inertia about the
/// centre of mass, both in the body's own frame (URDF `<inertial>`, with its `<origin>` applied).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// kg.
    pub mass: f64,
    /// Centre of mass in the body frame (m).
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, axes of the body frame (kg m^2), symmetric.
    pub inertia: Matrix3<f64>,
}

/// One moving joint of the chain and the body it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainJoint {
    pub kind: JointKind,
    /// The joint frame at `q = 0` in the parent body's frame (URDF `<origin>`, with the fixed
    /// joints between the previous moving joint and this one composed in). The child body's frame
    /// is the joint frame moved by `q` along `axis`.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// The child body's mass properties in its frame, with everything rigidly attached to it
    /// (fixed joints) merged in.
    pub body: Inertial,
    /// Joint range `[lower, upper]` (rad or m; URDF `<limit>`; infinite for a continuous joint).
    pub limits: [f64; 2],
    /// Actuator limits (URDF `<limit effort velocity>`): Nm or N, rad/s or m/s.
    pub effort: f64,
    pub velocity: f64,
    /// URDF `<dynamics damping friction>`: viscous (Nms/rad) and Coulomb (Nm).
    pub damping: f64,
    pub friction: f64,
    /// The actuator's reflected rotor inertia (kg m^2, or kg for a prismatic joint), added to
    /// `M`'s diagonal (MuJoCo's and Pinocchio's `armature`; URDF has no element for it, so a
    /// scenario gives it). 0 from a URDF.
    pub armature: f64,
}

/// A serial chain of `N` moving joints from a fixed base to a tip frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain<const N: usize> {
    /// Short name for reports (the URDF's robot name).
    pub name: &'static str,
    /// Joints from the base outwards.
    pub joints: [ChainJoint; N],
    /// The tip frame in the last joint's child body frame.
    pub tip: Isometry3<f64>,
    /// Gravity acceleration in the base frame (m/s^2), e.g. `[0, 0, -9.81]`.
    pub gravity: Vector3<f64>,
    /// The task frame in the base frame. [`crate::Robot`]'s forward kinematics, Jacobian and
    /// `Jdot qdot` are expressed in it: its `y` axis points up (against gravity) and its origin is
    /// where the tip is at the chain's home posture, as the PHANToM's task frame is.
    pub task: Isometry3<f64>,
}

// =============================================================================================
// Spatial algebra (private): 6-D motion and force vectors as pairs of 3-vectors, all expressed
// in the BASE frame with Plücker coordinates at the base origin (Featherstone's "world frame"
// variant of the recursive algorithms: no per-joint coordinate transforms are needed, every
// quantity of every body can be summed directly).
// =============================================================================================

/// A spatial motion vector (twist, spatial acceleration, joint motion subspace): angular part
/// `w`, linear part `v` = velocity of the body-fixed point at the base origin.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Motion {
    w: Vector3<f64>,
    v: Vector3<f64>,
}

/// A spatial force vector: moment `n` about the base origin, force `f`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Force {
    n: Vector3<f64>,
    f: Vector3<f64>,
}

impl Motion {
    #[inline(always)]
    fn zero() -> Self {
        Motion { w: Vector3::zeros(), v: Vector3::zeros() }
    }
    #[inline(always)]
    fn add(&self, o: &Motion) -> Motion {
        Motion { w: self.w + o.w, v: self.v + o.v }
    }
    #[inline(always)]
    fn scale(&self, s: f64) -> Motion {
        Motion { w: self.w * s, v: self.v * s }
    }
    /// `self x m` (motion cross product, `crm(self) m`).
    #[inline(always)]
    fn cross_motion(&self, m: &Motion) -> Motion {
        Motion { w: self.w.cross(&m.w), v: self.w.cross(&m.v) + self.v.cross(&m.w) }
    }
    /// `self x* f` (force cross product, `crf(self) f`).
    #[inline(always)]
    fn cross_force(&self, f: &Force) -> Force {
        Force { n: self.w.cross(&f.n) + self.v.cross(&f.f), f: self.w.cross(&f.f) }
    }
    /// The power pairing `m . f`.
    #[inline(always)]
    fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }
    #[inline(always)]
    fn to_vec(self) -> Vector6<f64> {
        Vector6::new(self.w.x, self.w.y, self.w.z, self.v.x, self.v.y, self.v.z)
    }
}

impl Force {
    #[inline(always)]
    fn zero() -> Self {
        Force { n: Vector3::zeros(), f: Vector3::zeros() }
    }
    #[inline(always)]
    fn add(&self, o: &Force) -> Force {
        Force { n: self.n + o.n, f: self.f + o.f }
    }
    #[inline(always)]
    fn to_vec(self) -> Vector6<f64> {
        Vector6::new(self.n.x, self.n.y, self.n.z, self.f.x, self.f.y, self.f.z)
    }
}

/// A rigid body's spatial inertia at the base origin, base axes, in the compact form
/// `[[Ibar, [h]x], [-[h]x, m 1]]`: mass `m`, first moment `h = m c` and the rotational inertia
/// `Ibar` about the base origin.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RigidInertia {
    m: f64,
    h: Vector3<f64>,
    ibar: Matrix3<f64>,
}

impl RigidInertia {
    #[inline(always)]
    fn zero() -> Self {
        RigidInertia { m: 0.0, h: Vector3::zeros(), ibar: Matrix3::zeros() }
    }
    /// A body with mass properties `b` (in its frame) whose frame is at `(rot, pos)` in the base.
    #[inline(always)]
    fn of_body(b: &Inertial, rot: &Matrix3<f64>, pos: &Vector3<f64>) -> Self {
        let c = rot * b.com + pos;
        let ic = rot * b.inertia * rot.transpose();
        RigidInertia { m: b.mass, h: c * b.mass, ibar: ic + parallel_axis(b.mass, &c) }
    }
    #[inline(always)]
    fn add(&self, o: &RigidInertia) -> RigidInertia {
        RigidInertia { m: self.m + o.m, h: self.h + o.h, ibar: self.ibar + o.ibar }
    }
    /// `I m`: the momentum of the body moving with twist `m`.
    #[inline(always)]
    fn mul(&self, m: &Motion) -> Force {
        Force { n: self.ibar * m.w + self.h.cross(&m.v), f: m.v * self.m - self.h.cross(&m.w) }
    }
    /// The full 6x6 matrix (for the articulated inertias of ABA).
    #[inline(always)]
    fn to_matrix(self) -> Matrix6<f64> {
        let hx = skew(&self.h);
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.ibar);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-hx));
        out[(3, 3)] = self.m;
        out[(4, 4)] = self.m;
        out[(5, 5)] = self.m;
        out
    }
}

/// `[v]x`, the cross-product matrix.
#[inline(always)]
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `m (|d|^2 1 - d d^T)`: the parallel-axis term of a point mass `m` at offset `d`.
#[inline(always)]
fn parallel_axis(m: f64, d: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m
}

/// Rotation by `angle` about the unit axis `a` (Rodrigues).
#[inline(always)]
fn axis_rotation(a: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    Matrix3::new(
        c + t * a.x * a.x,
        t * a.x * a.y - s * a.z,
        t * a.x * a.z + s * a.y,
        t * a.x * a.y + s * a.z,
        c + t * a.y * a.y,
        t * a.y * a.z - s * a.x,
        t * a.x * a.z - s * a.y,
        t * a.y * a.z + s * a.x,
        c + t * a.z * a.z,
    )
}

// =============================================================================================
// Inertial
// =============================================================================================

impl Inertial {
    /// No mass, no inertia.
    pub fn zero() -> Self {
        Inertial { mass: 0.0, com: Vector3::zeros(), inertia: Matrix3::zeros() }
    }

    /// The same body expressed in a frame in which the body's own frame sits at `pose`: the centre
    /// of mass becomes `pose * com`, the inertia about it `R I R^T`.
    pub fn transformed(&self, pose: &Isometry3<f64>) -> Inertial {
        let r = pose.rotation.to_rotation_matrix().into_inner();
        Inertial {
            mass: self.mass,
            com: pose.transform_point(&Point3::from(self.com)).coords,
            inertia: r * self.inertia * r.transpose(),
        }
    }

    /// The rigid union of two bodies given in the same frame: the masses add, the centre of mass
    /// is the mass-weighted mean, the inertia about it follows from the parallel-axis theorem.
    /// If the total mass is not positive the centre of mass is the origin and the inertias just
    /// add (so two zero bodies give [`Inertial::zero`]).
    pub fn combined(&self, other: &Inertial) -> Inertial {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Inertial { mass: 0.0, com: Vector3::zeros(), inertia: self.inertia + other.inertia };
        }
        // Exact when one part is massless (a frame-only link merged in).
        let com = if other.mass == 0.0 {
            self.com
        } else if self.mass == 0.0 {
            other.com
        } else {
            (self.com * self.mass + other.com * other.mass) / mass
        };
        let inertia = self.inertia
            + parallel_axis(self.mass, &(self.com - com))
            + other.inertia
            + parallel_axis(other.mass, &(other.com - com));
        Inertial { mass, com, inertia }
    }
}

// =============================================================================================
// Chain
// =============================================================================================

/// Everything [`Chain::terms`] computes in one pass, in the BASE frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainTerms<const N: usize> {
    /// `M(q)` (CRBA, exactly symmetric).
    pub mass: Matrix<N>,
    /// `C(q, qdot) qdot` (no gravity).
    pub coriolis_qd: Vector<N>,
    /// `g(q)`.
    pub gravity: Vector<N>,
    /// Tip frame origin in the base frame (m).
    pub tip_position: Vector3<f64>,
    /// Geometric Jacobian of the tip frame (rows 0..3 linear, 3..6 angular; base axes; at the tip
    /// origin), as [`Chain::jacobian`].
    pub jacobian: SMatrix<f64, 6, N>,
    /// `Jdot qdot`, as [`Chain::jdot_qd`].
    pub jdot_qd: SVector<f64, 6>,
}

/// Forward kinematics of every body, base frame.
#[derive(Debug, Clone, Copy)]
struct Kinematics<const N: usize> {
    /// Rotation of body `i`'s frame.
    rot: [Matrix3<f64>; N],
    /// Origin of body `i`'s frame.
    pos: [Vector3<f64>; N],
    /// Motion subspace of joint `i` (unit twist of body `i` relative to its parent).
    s: [Motion; N],
    tip_rot: Matrix3<f64>,
    tip_pos: Vector3<f64>,
}

/// The velocity pass: body twists and the velocity-product accelerations (qdd = 0, no gravity).
#[derive(Debug, Clone, Copy)]
struct Velocities<const N: usize> {
    /// Twist of body `i`.
    v: [Motion; N],
    /// `v_i x S_i qd_i`: the joint's velocity-product acceleration.
    c: [Motion; N],
}

impl<const N: usize> Chain<N> {
    /// A chain with its task frame from [`Chain::with_home`] at `q = 0`. Joint axes are
    /// normalised (a zero axis is left as it is and makes the joint inert).
    pub fn new(name: &'static str, joints: [ChainJoint; N], tip: Isometry3<f64>, gravity: Vector3<f64>) -> Self {
        let mut joints = joints;
        for j in &mut joints {
            let n = j.axis.norm();
            if n > 0.0 {
                j.axis /= n;
            }
        }
        Chain { name, joints, tip, gravity, task: Isometry3::identity() }.with_home(&Vector::<N>::zeros())
    }

    /// Sets [`Chain::task`]: `y` against gravity (`-gravity / |gravity|`; base `z` if gravity is
    /// zero), `x` the base `x` axis made orthogonal to `y` and normalised (if base `x` is parallel
    /// to `y`, within `1e-9`, the base `y` axis is used the same way instead), `z = x cross y`,
    /// and the origin where the tip is at `q_home`.
    pub fn with_home(mut self, q_home: &Vector<N>) -> Self {
        let gn = self.gravity.norm();
        let y = if gn > 0.0 { -self.gravity / gn } else { Vector3::z() };
        let mut x = Vector3::x() - y * y.x;
        if x.norm() < 1e-9 {
            x = Vector3::y() - y * y.y;
        }
        let x = x.normalize();
        let z = x.cross(&y);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let origin = self.tip_position(q_home);
        self.task = Isometry3::from_parts(Translation3::from(origin), UnitQuaternion::from_rotation_matrix(&rot));
        self
    }

    /// Forward kinematics of all bodies and the joint motion subspaces.
    #[inline(always)]
    fn kinematics(&self, q: &Vector<N>) -> Kinematics<N> {
        let mut k = Kinematics {
            rot: [Matrix3::identity(); N],
            pos: [Vector3::zeros(); N],
            s: [Motion::zero(); N],
            tip_rot: Matrix3::identity(),
            tip_pos: Vector3::zeros(),
        };
        let mut r_parent = Matrix3::identity();
        let mut p_parent = Vector3::zeros();
        for (i, j) in self.joints.iter().enumerate() {
            let r_joint = r_parent * j.origin.rotation.to_rotation_matrix().into_inner();
            let p_joint = r_parent * j.origin.translation.vector + p_parent;
            let z = r_joint * j.axis;
            match j.kind {
                JointKind::Revolute => {
                    k.rot[i] = r_joint * axis_rotation(&j.axis, q[i]);
                    k.pos[i] = p_joint;
                    k.s[i] = Motion { w: z, v: p_joint.cross(&z) };
                }
                JointKind::Prismatic => {
                    k.rot[i] = r_joint;
                    k.pos[i] = p_joint + z * q[i];
                    k.s[i] = Motion { w: Vector3::zeros(), v: z };
                }
            }
            r_parent = k.rot[i];
            p_parent = k.pos[i];
        }
        k.tip_rot = r_parent * self.tip.rotation.to_rotation_matrix().into_inner();
        k.tip_pos = r_parent * self.tip.translation.vector + p_parent;
        k
    }

    #[inline(always)]
    fn velocities(kin: &Kinematics<N>, qd: &Vector<N>) -> Velocities<N> {
        let mut out = Velocities { v: [Motion::zero(); N], c: [Motion::zero(); N] };
        let mut v = Motion::zero();
        for i in 0..N {
            let vj = kin.s[i].scale(qd[i]);
            out.c[i] = v.cross_motion(&vj);
            v = v.add(&vj);
            out.v[i] = v;
        }
        out
    }

    /// The spatial acceleration that stands for gravity: the base accelerating against it.
    #[inline(always)]
    fn gravity_accel(&self) -> Motion {
        Motion { w: Vector3::zeros(), v: -self.gravity }
    }

    /// Pose of the tip frame in the base frame.
    pub fn tip_pose(&self, q: &Vector<N>) -> Isometry3<f64> {
        let k = self.kinematics(q);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(k.tip_rot));
        Isometry3::from_parts(Translation3::from(k.tip_pos), rot)
    }

    /// Origin of the tip frame in the base frame (m).
    pub fn tip_position(&self, q: &Vector<N>) -> Vector3<f64> {
        self.kinematics(q).tip_pos
    }

    #[inline(always)]
    fn jacobian_from(kin: &Kinematics<N>) -> SMatrix<f64, 6, N> {
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        for i in 0..N {
            let s = &kin.s[i];
            let lin = s.v + s.w.cross(&kin.tip_pos);
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&s.w);
        }
        jac
    }

    /// `[classical linear acceleration of the tip origin; angular acceleration]` from the tip
    /// body's twist `v` and spatial acceleration `a`.
    #[inline(always)]
    fn classical_tip(p: &Vector3<f64>, v: &Motion, a: &Motion) -> SVector<f64, 6> {
        let pd = v.v + v.w.cross(p);
        let lin = a.v + a.w.cross(p) + v.w.cross(&pd);
        SVector::<f64, 6>::new(lin.x, lin.y, lin.z, a.w.x, a.w.y, a.w.z)
    }

    /// Geometric Jacobian of the tip frame: `[v_tip; omega] = J qdot`, with `v_tip` the velocity
    /// of the tip frame's origin (rows 0..3) and `omega` the angular velocity (rows 3..6), both in
    /// base-frame axes (Pinocchio's `LOCAL_WORLD_ALIGNED` frame Jacobian). Column `i` is
    /// `[z_i x (p_tip - p_i); z_i]` for a revolute joint, `[z_i; 0]` for a prismatic one.
    pub fn jacobian(&self, q: &Vector<N>) -> SMatrix<f64, 6, N> {
        Self::jacobian_from(&self.kinematics(q))
    }

    /// `Jdot` of [`Chain::jacobian`] along `qd` (same layout).
    pub fn jacobian_dot(&self, q: &Vector<N>, qd: &Vector<N>) -> SMatrix<f64, 6, N> {
        let kin = self.kinematics(q);
        let vel = Self::velocities(&kin, qd);
        let p = kin.tip_pos;
        let v_tip = if N > 0 { vel.v[N - 1] } else { Motion::zero() };
        let pd = v_tip.v + v_tip.w.cross(&p);
        let mut out = SMatrix::<f64, 6, N>::zeros();
        for i in 0..N {
            let s = &kin.s[i];
            // S_i moves with body i (and its parent): dS_i/dt = v_i x S_i.
            let sd = vel.v[i].cross_motion(s);
            let lin = sd.v + sd.w.cross(&p) + s.w.cross(&pd);
            out.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            out.fixed_view_mut::<3, 1>(3, i).copy_from(&sd.w);
        }
        out
    }

    /// `Jdot qdot`: at `qddot = 0`, the classical acceleration of the tip origin (rows 0..3, m/s^2)
    /// and the angular acceleration of the tip (rows 3..6, rad/s^2), base axes.
    pub fn jdot_qd(&self, q: &Vector<N>, qd: &Vector<N>) -> SVector<f64, 6> {
        let kin = self.kinematics(q);
        let vel = Self::velocities(&kin, qd);
        let mut a = Motion::zero();
        for c in &vel.c {
            a = a.add(c);
        }
        let v = if N > 0 { vel.v[N - 1] } else { Motion::zero() };
        Self::classical_tip(&kin.tip_pos, &v, &a)
    }

    /// Inverse dynamics with gravity (RNEA): `tau = M qddot + C qdot + g` (Nm or N per joint).
    pub fn inverse_dynamics(&self, q: &Vector<N>, qd: &Vector<N>, qdd: &Vector<N>) -> Vector<N> {
        let kin = self.kinematics(q);
        self.rnea_from(&kin, qd, qdd, true)
    }

    /// RNEA on given kinematics; `with_gravity` adds `g`.
    #[inline(always)]
    fn rnea_from(&self, kin: &Kinematics<N>, qd: &Vector<N>, qdd: &Vector<N>, with_gravity: bool) -> Vector<N> {
        let mut f = [Force::zero(); N];
        let mut v = Motion::zero();
        let mut a = if with_gravity { self.gravity_accel() } else { Motion::zero() };
        for i in 0..N {
            let s = &kin.s[i];
            let vj = s.scale(qd[i]);
            a = a.add(&v.cross_motion(&vj)).add(&s.scale(qdd[i]));
            v = v.add(&vj);
            let inertia = RigidInertia::of_body(&self.joints[i].body, &kin.rot[i], &kin.pos[i]);
            f[i] = inertia.mul(&a).add(&v.cross_force(&inertia.mul(&v)));
        }
        let mut tau = Vector::<N>::zeros();
        let mut acc = Force::zero();
        for i in (0..N).rev() {
            acc = acc.add(&f[i]);
            tau[i] = kin.s[i].dot(&acc) + self.joints[i].armature * qdd[i];
        }
        tau
    }

    /// Gravity torque `g(q)`: the joint torques that hold the chain still (`= dV/dq`).
    pub fn gravity_torque(&self, q: &Vector<N>) -> Vector<N> {
        let kin = self.kinematics(q);
        // Only mass and first moment matter: g_i = S_i . (Ic_i a_g), a_g = [0; -gravity].
        let mut m = 0.0;
        let mut h = Vector3::zeros();
        let mut out = Vector::<N>::zeros();
        for i in (0..N).rev() {
            let b = &self.joints[i].body;
            m += b.mass;
            h += (kin.rot[i] * b.com + kin.pos[i]) * b.mass;
            let force = Force { n: -h.cross(&self.gravity), f: -self.gravity * m };
            out[i] = kin.s[i].dot(&force);
        }
        out
    }

    /// `C(q, qdot) qdot` (no gravity): RNEA at `qddot = 0` with gravity off.
    pub fn coriolis_qd(&self, q: &Vector<N>, qd: &Vector<N>) -> Vector<N> {
        let kin = self.kinematics(q);
        self.rnea_from(&kin, qd, &Vector::<N>::zeros(), false)
    }

    /// World-frame inertias of all bodies.
    #[inline(always)]
    fn body_inertias(&self, kin: &Kinematics<N>) -> [RigidInertia; N] {
        std::array::from_fn(|i| RigidInertia::of_body(&self.joints[i].body, &kin.rot[i], &kin.pos[i]))
    }

    /// CRBA on world-frame body inertias: `M_ji = S_j . (Ic_i S_i)` for `j <= i`.
    #[inline(always)]
    fn crba_from(&self, kin: &Kinematics<N>, bodies: &[RigidInertia; N]) -> Matrix<N> {
        let mut mass = Matrix::<N>::zeros();
        let mut ic = RigidInertia::zero();
        for i in (0..N).rev() {
            ic = ic.add(&bodies[i]);
            let f = ic.mul(&kin.s[i]);
            for j in 0..=i {
                let mji = kin.s[j].dot(&f);
                mass[(j, i)] = mji;
                mass[(i, j)] = mji;
            }
            mass[(i, i)] += self.joints[i].armature;
        }
        mass
    }

    /// Joint-space inertia matrix `M(q)` (CRBA; exactly symmetric).
    pub fn mass_matrix(&self, q: &Vector<N>) -> Matrix<N> {
        let kin = self.kinematics(q);
        let bodies = self.body_inertias(&kin);
        self.crba_from(&kin, &bodies)
    }

    /// Forward dynamics `qddot = M^-1 (tau - C qdot - g)` without joint damping or friction (those
    /// are the plant's). Uses [`Chain::forward_dynamics_crba`], the faster of the two here at 3, 6
    /// and 7 joints: criterion medians (`crates/bench/benches/chain.rs`, Panda-like arm, a shared
    /// 2-core AMD EPYC) ABA 363 / 775 / 835 ns, CRBA + Cholesky 301 / 594 / 755 ns at 3 / 6 / 7
    /// joints (for comparison, `terms()` 747 ns and RNEA 562 ns at 7).
    #[inline]
    pub fn forward_dynamics(&self, q: &Vector<N>, qd: &Vector<N>, tau: &Vector<N>) -> Vector<N> {
        self.forward_dynamics_crba(q, qd, tau)
    }

    /// Forward dynamics by the articulated-body algorithm (Featherstone's ABA, all quantities in
    /// the base frame). `M` must be positive definite (every joint moves some inertia), else the
    /// result is not finite.
    pub fn forward_dynamics_aba(&self, q: &Vector<N>, qd: &Vector<N>, tau: &Vector<N>) -> Vector<N> {
        let kin = self.kinematics(q);
        // Pass 1: velocities, velocity-product accelerations, bias forces.
        let mut ia = [Matrix6::<f64>::zeros(); N];
        let mut pa = [Vector6::<f64>::zeros(); N];
        let mut c = [Vector6::<f64>::zeros(); N];
        let mut v = Motion::zero();
        for i in 0..N {
            let vj = kin.s[i].scale(qd[i]);
            c[i] = v.cross_motion(&vj).to_vec();
            v = v.add(&vj);
            let inertia = RigidInertia::of_body(&self.joints[i].body, &kin.rot[i], &kin.pos[i]);
            ia[i] = inertia.to_matrix();
            pa[i] = v.cross_force(&inertia.mul(&v)).to_vec();
        }
        // Pass 2: articulated inertias, tip to base.
        let mut u_vec = [Vector6::<f64>::zeros(); N];
        let mut d = [0.0; N];
        let mut u = [0.0; N];
        for i in (0..N).rev() {
            let s = kin.s[i].to_vec();
            let ui = ia[i] * s;
            let di = s.dot(&ui) + self.joints[i].armature;
            let ti = tau[i] - s.dot(&pa[i]);
            u_vec[i] = ui;
            d[i] = di;
            u[i] = ti;
            if i > 0 {
                let inv = 1.0 / di;
                let i_a = ia[i] - ui * ui.transpose() * inv;
                let p_a = pa[i] + i_a * c[i] + ui * (ti * inv);
                ia[i - 1] += i_a;
                pa[i - 1] += p_a;
            }
        }
        // Pass 3: accelerations, base to tip.
        let mut qdd = Vector::<N>::zeros();
        let mut a = self.gravity_accel().to_vec();
        for i in 0..N {
            let a_p = a + c[i];
            qdd[i] = (u[i] - u_vec[i].dot(&a_p)) / d[i];
            a = a_p + kin.s[i].to_vec() * qdd[i];
        }
        qdd
    }

    /// Forward dynamics by CRBA, the bias `C qdot + g` by RNEA, and an in-place Cholesky solve.
    /// `M` must be positive definite, else the result is not finite.
    pub fn forward_dynamics_crba(&self, q: &Vector<N>, qd: &Vector<N>, tau: &Vector<N>) -> Vector<N> {
        let kin = self.kinematics(q);
        let bodies = self.body_inertias(&kin);
        let mass = self.crba_from(&kin, &bodies);
        // Bias by RNEA with qdd = 0 and gravity, sharing the body inertias.
        let mut f = [Force::zero(); N];
        let mut v = Motion::zero();
        let mut a = self.gravity_accel();
        for i in 0..N {
            let vj = kin.s[i].scale(qd[i]);
            a = a.add(&v.cross_motion(&vj));
            v = v.add(&vj);
            f[i] = bodies[i].mul(&a).add(&v.cross_force(&bodies[i].mul(&v)));
        }
        let mut rhs = *tau;
        let mut acc = Force::zero();
        for i in (0..N).rev() {
            acc = acc.add(&f[i]);
            rhs[i] -= kin.s[i].dot(&acc);
        }
        cholesky_solve(mass, rhs)
    }

    /// Gravity potential `V(q) = -sum_b m_b gravity . c_b` (J), zero when every centre of mass is
    /// at the base origin; `dV/dq = g(q)`.
    pub fn potential_energy(&self, q: &Vector<N>) -> f64 {
        let kin = self.kinematics(q);
        let mut v = 0.0;
        for i in 0..N {
            let b = &self.joints[i].body;
            v -= b.mass * self.gravity.dot(&(kin.rot[i] * b.com + kin.pos[i]));
        }
        v
    }

    /// The exact partial derivatives `dM/dq_k`, `k = 0..N`, in closed form. With world-frame
    /// motion subspaces `S_i`, composite inertias `Ic_l` and `M_ij = S_i . (Ic_j S_j)` (`i <= j`),
    /// moving joint `k` moves everything distal to it rigidly, which gives
    /// `dM_ij/dq_k = 0` for `k <= i`,
    /// `-(S_k x S_i) . (Ic_j S_j)` for `i < k <= j`, and
    /// `-(S_k x S_i) . (Ic_k S_j) - (S_k x S_j) . (Ic_k S_i)` for `j < k`. `O(N^3)`.
    pub fn mass_partials(&self, q: &Vector<N>) -> [Matrix<N>; N] {
        let kin = self.kinematics(q);
        let bodies = self.body_inertias(&kin);
        let mut ic = [RigidInertia::zero(); N];
        let mut acc = RigidInertia::zero();
        for i in (0..N).rev() {
            acc = acc.add(&bodies[i]);
            ic[i] = acc;
        }
        let mut out = [Matrix::<N>::zeros(); N];
        for k in 0..N {
            let sk = &kin.s[k];
            let d = &mut out[k];
            for i in 0..k {
                let ski = sk.cross_motion(&kin.s[i]);
                for j in i..N {
                    let val = if j >= k {
                        -ski.dot(&ic[j].mul(&kin.s[j]))
                    } else {
                        let skj = sk.cross_motion(&kin.s[j]);
                        -ski.dot(&ic[k].mul(&kin.s[j])) - skj.dot(&ic[k].mul(&kin.s[i]))
                    };
                    d[(i, j)] = val;
                    d[(j, i)] = val;
                }
            }
        }
        out
    }

    /// `M`, `C qdot`, `g`, the tip position, the 6xN Jacobian and `Jdot qdot` in one pass over
    /// the chain (one forward kinematics, one set of world-frame body inertias).
    pub fn terms(&self, q: &Vector<N>, qd: &Vector<N>) -> ChainTerms<N> {
        let kin = self.kinematics(q);
        let mut f = [Force::zero(); N];
        let mut bodies = [RigidInertia::zero(); N];
        let mut v = Motion::zero();
        let mut a = Motion::zero();
        for i in 0..N {
            let inertia = RigidInertia::of_body(&self.joints[i].body, &kin.rot[i], &kin.pos[i]);
            let vj = kin.s[i].scale(qd[i]);
            a = a.add(&v.cross_motion(&vj));
            v = v.add(&vj);
            f[i] = inertia.mul(&a).add(&v.cross_force(&inertia.mul(&v)));
            bodies[i] = inertia;
        }
        let mut mass = Matrix::<N>::zeros();
        let mut coriolis_qd = Vector::<N>::zeros();
        let mut gravity = Vector::<N>::zeros();
        let mut ic = RigidInertia::zero();
        let mut fc = Force::zero();
        for i in (0..N).rev() {
            ic = ic.add(&bodies[i]);
            fc = fc.add(&f[i]);
            let s = &kin.s[i];
            coriolis_qd[i] = s.dot(&fc);
            let fg = Force { n: -ic.h.cross(&self.gravity), f: -self.gravity * ic.m };
            gravity[i] = s.dot(&fg);
            let fs = ic.mul(s);
            for j in 0..=i {
                let mji = kin.s[j].dot(&fs);
                mass[(j, i)] = mji;
                mass[(i, j)] = mji;
            }
            mass[(i, i)] += self.joints[i].armature;
        }
        ChainTerms {
            mass,
            coriolis_qd,
            gravity,
            tip_position: kin.tip_pos,
            jacobian: Self::jacobian_from(&kin),
            jdot_qd: Self::classical_tip(&kin.tip_pos, &v, &a),
        }
    }

    /// Joint `i`'s range for bounds: `limits`, with infinite ends replaced by `[-pi, pi]`.
    fn finite_range(&self, i: usize) -> [f64; 2] {
        let [lo, hi] = self.joints[i].limits;
        if lo.is_finite() && hi.is_finite() {
            [lo, hi]
        } else {
            [-std::f64::consts::PI, std::f64::consts::PI]
        }
    }
}

/// Solves `M x = b` for a symmetric positive definite `M` by the square-root-free Cholesky
/// factorisation `M = L D L^T` (unit lower `L`, diagonal `D`), in place; only the lower triangle
/// of `M` is read. Not finite if `M` is not positive definite.
#[inline(always)]
fn cholesky_solve<const N: usize>(mut m: Matrix<N>, mut b: Vector<N>) -> Vector<N> {
    // Column by column; below the diagonal, rows not yet reached hold `U_ik = L_ik D_k`, which
    // row `i` turns into `L_ik` when it is reached.
    let mut d_inv = [0.0; N];
    for j in 0..N {
        let mut d = m[(j, j)];
        for k in 0..j {
            let u = m[(j, k)];
            let l = u * d_inv[k];
            m[(j, k)] = l;
            d -= l * u;
        }
        d_inv[j] = 1.0 / d;
        for i in (j + 1)..N {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = s;
        }
    }
    // L y = b, then D z = y.
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= m[(i, k)] * b[k];
        }
        b[i] = s;
    }
    for i in 0..N {
        b[i] *= d_inv[i];
    }
    // L^T x = z.
    for i in (0..N).rev() {
        let mut s = b[i];
        for k in (i + 1)..N {
            s -= m[(k, i)] * b[k];
        }
        b[i] = s;
    }
    b
}

// =============================================================================================
// Bounds on the gravity torque (for Robot::max_gravity_torque)
// =============================================================================================

impl<const N: usize> Chain<N> {
    /// Geometric bounds of the chain that hold at every `q` in the (finite) joint range:
    /// `perp[i][b]`, an upper bound on the distance of body `b`'s centre of mass from joint `i`'s
    /// axis (`b >= i`, revolute `i`), and `factor[i]`, a bound on `|g x z_i| / |g|` (revolute) or
    /// `|g . z_i| / |g|` (prismatic): its value at `q = 0` when every revolute joint before `i`
    /// turns about the gravity direction (then it cannot change), else 1.
    fn gravity_geometry(&self) -> ([[f64; N]; N], [f64; N]) {
        // reach[k][b]: a bound on |c_b - p_k| (p_k the origin of body k's frame), b >= k.
        let mut reach = [[0.0; N]; N];
        let mut perp = [[0.0; N]; N];
        let perp_of = |v: &Vector3<f64>, a: &Vector3<f64>| (v - a * a.dot(v)).norm();
        for b in 0..N {
            let com = &self.joints[b].body.com;
            reach[b][b] = com.norm();
            for k in (0..b).rev() {
                let next = &self.joints[k + 1];
                let mut step = next.origin.translation.vector.norm();
                if next.kind == JointKind::Prismatic {
                    let [lo, hi] = self.finite_range(k + 1);
                    step += lo.abs().max(hi.abs()) * next.axis.norm();
                }
                reach[k][b] = step + reach[k + 1][b];
            }
            for i in 0..=b {
                let a = &self.joints[i].axis;
                // Body i's frame origin lies on joint i's axis (revolute), and the axis is fixed in
                // body i: the perpendicular offsets inside body i are exact.
                perp[i][b] = if i == b {
                    perp_of(com, a)
                } else {
                    let next = &self.joints[i + 1];
                    let mut d = perp_of(&next.origin.translation.vector, a);
                    if next.kind == JointKind::Prismatic {
                        let [lo, hi] = self.finite_range(i + 1);
                        d += lo.abs().max(hi.abs()) * next.axis.norm();
                    }
                    d + reach[i + 1][b]
                };
            }
        }
        let mut factor = [1.0; N];
        let gn = self.gravity.norm();
        if gn > 0.0 {
            let ghat = self.gravity / gn;
            let kin = self.kinematics(&Vector::<N>::zeros());
            let mut aligned = true;
            for (i, f) in factor.iter_mut().enumerate() {
                let s = &kin.s[i];
                match self.joints[i].kind {
                    JointKind::Revolute => {
                        let z = s.w;
                        if aligned {
                            *f = ghat.cross(&z).norm().min(1.0);
                        }
                        if ghat.cross(&z).norm() > 1e-12 {
                            aligned = false;
                        }
                    }
                    JointKind::Prismatic => {
                        if aligned {
                            *f = ghat.dot(&s.v).abs().min(1.0);
                        }
                    }
                }
            }
        }
        (perp, factor)
    }

    /// The closed-form bound of [`crate::Robot::max_gravity_torque`]:
    /// `|g_i| <= |g| factor_i sum_{b >= i} m_b perp_ib` (revolute), `|g| factor_i sum m_b`
    /// (prismatic).
    fn gravity_bound_closed_form(&self, perp: &[[f64; N]; N], factor: &[f64; N]) -> Vector<N> {
        let gn = self.gravity.norm();
        Vector::<N>::from_fn(|i, _| {
            let mut s = 0.0;
            for (b, jb) in self.joints.iter().enumerate().skip(i) {
                let m = jb.body.mass.abs();
                s += match self.joints[i].kind {
                    JointKind::Revolute => m * perp[i][b],
                    JointKind::Prismatic => m,
                };
            }
            // A relative 1e-9 for rounding: the bound can be reached exactly.
            gn * factor[i] * s * (1.0 + 1e-9)
        })
    }

    /// For `N <= 2`: the maximum over a grid of 201 points per joint plus a sound margin, the
    /// Lipschitz bound `sum_k L_ik h_k / 2` of `g_i` between grid points (`h_k` the grid step;
    /// `L_ik = |g| sum_b m_b r` with `r` the perpendicular reach of the moving part).
    fn gravity_bound_grid(&self, perp: &[[f64; N]; N]) -> Vector<N> {
        const STEPS: usize = 201;
        let gn = self.gravity.norm();
        let mut lips = [[0.0; N]; N];
        for (i, row) in lips.iter_mut().enumerate() {
            for (k, l) in row.iter_mut().enumerate() {
                let mut s = 0.0;
                for (b, jb) in self.joints.iter().enumerate().skip(i.max(k)) {
                    let m = jb.body.mass.abs();
                    let r = if k <= i {
                        // Turning joint k turns joint i's axis and the lever together.
                        match (self.joints[k].kind, self.joints[i].kind) {
                            (JointKind::Prismatic, _) => 0.0,
                            (JointKind::Revolute, JointKind::Revolute) => perp[i][b],
                            (JointKind::Revolute, JointKind::Prismatic) => 1.0,
                        }
                    } else {
                        match self.joints[k].kind {
                            JointKind::Prismatic => 1.0,
                            JointKind::Revolute => perp[k][b],
                        }
                    };
                    s += m * r;
                }
                *l = gn * s;
            }
        }
        let mut best = Vector::<N>::zeros();
        let total = STEPS.pow(N as u32);
        let mut q = Vector::<N>::zeros();
        let mut step = [0.0; N];
        for (k, h) in step.iter_mut().enumerate() {
            let [lo, hi] = self.finite_range(k);
            *h = (hi - lo) / (STEPS - 1) as f64;
        }
        for idx in 0..total {
            let mut rest = idx;
            for k in 0..N {
                let s = rest % STEPS;
                rest /= STEPS;
                q[k] = self.finite_range(k)[0] + step[k] * s as f64;
            }
            let g = self.gravity_torque(&q);
            for i in 0..N {
                best[i] = best[i].max(g[i].abs());
            }
        }
        for i in 0..N {
            let margin: f64 = (0..N).map(|k| lips[i][k] * step[k] * 0.5).sum();
            best[i] = (best[i] + margin) * (1.0 + 1e-9);
        }
        best
    }
}

// =============================================================================================
// The Robot trait, in the task frame
// =============================================================================================

impl<const N: usize> Robot<N> for Chain<N> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn mass_and_partials(&self, q: &Vector<N>) -> (Matrix<N>, [Matrix<N>; N]) {
        (self.mass_matrix(q), self.mass_partials(q))
    }

    fn mass(&self, q: &Vector<N>) -> Matrix<N> {
        self.mass_matrix(q)
    }

    /// The URDF's `<dynamics damping friction>`, when any joint has some.
    fn joint_friction(&self) -> Option<(Vector<N>, Vector<N>)> {
        let damping = Vector::<N>::from_fn(|i, _| self.joints[i].damping);
        let friction = Vector::<N>::from_fn(|i, _| self.joints[i].friction);
        (damping.iter().chain(friction.iter()).any(|x| *x != 0.0)).then_some((damping, friction))
    }

    fn gravity(&self, q: &Vector<N>) -> Vector<N> {
        self.gravity_torque(q)
    }

    fn potential_energy(&self, q: &Vector<N>) -> f64 {
        Chain::potential_energy(self, q)
    }

    /// `task^-1 * tip_position(q)`.
    fn forward_kinematics(&self, q: &Vector<N>) -> Vector3<f64> {
        self.task.inverse_transform_point(&Point3::from(self.tip_position(q))).coords
    }

    /// `R_task^T J_lin`.
    fn jacobian(&self, q: &Vector<N>) -> Jacobian<N> {
        let r = self.task.rotation.to_rotation_matrix().into_inner().transpose();
        r * Chain::jacobian(self, q).fixed_rows::<3>(0)
    }

    /// `R_task^T Jdot_lin`.
    fn jacobian_dot(&self, q: &Vector<N>, qd: &Vector<N>) -> Jacobian<N> {
        let r = self.task.rotation.to_rotation_matrix().into_inner().transpose();
        r * Chain::jacobian_dot(self, q, qd).fixed_rows::<3>(0)
    }

    /// The joints' `limits` as they are (infinite for a continuous joint).
    fn joint_limits(&self) -> [[f64; 2]; N] {
        std::array::from_fn(|i| self.joints[i].limits)
    }

    fn terms(&self, q: &Vector<N>, qd: &Vector<N>) -> RigidBodyTerms<N> {
        let t = Chain::terms(self, q, qd);
        let r = self.task.rotation.to_rotation_matrix().into_inner().transpose();
        RigidBodyTerms {
            mass: t.mass,
            coriolis_qd: t.coriolis_qd,
            gravity: t.gravity,
            h: r * (t.tip_position - self.task.translation.vector),
            jacobian: r * t.jacobian.fixed_rows::<3>(0),
            jdot_qd: r * t.jdot_qd.fixed_rows::<3>(0),
        }
    }

    /// A sound upper bound on `|g_i(q)|` over the joint range (infinite ranges read as
    /// `[-pi, pi]`), per joint. For a revolute joint `|g_i| = |sum_b m_b (z_i x (c_b - p_i)) . g|
    /// <= |g| |g^ x z_i| sum_{b >= i} m_b d_ib`, where `d_ib` bounds the distance of body `b`'s
    /// centre of mass from axis `i` by the chain's fixed lengths (the exact perpendicular offset
    /// inside body `i`, then the lengths of the links between; prismatic strokes at their largest)
    /// and `|g^ x z_i|` is used at its `q = 0` value only when every earlier revolute joint turns
    /// about the vertical (else 1); a prismatic joint: `|g| |g^ . z_i| sum m_b`. It is exact (but for a
    /// relative `1e-9` added against rounding) for a planar arm whose range reaches the
    /// horizontal, e.g. [`crate::PlanarArm`]'s. For `N <= 2` the smaller of this and a
    /// 201-point-per-joint grid maximum plus a Lipschitz margin (also sound) is returned.
    fn max_gravity_torque(&self) -> Vector<N> {
        let (perp, factor) = self.gravity_geometry();
        let closed = self.gravity_bound_closed_form(&perp, &factor);
        if N <= 2 {
            closed.inf(&self.gravity_bound_grid(&perp))
        } else {
            closed
        }
    }
}
