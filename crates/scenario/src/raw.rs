//! The scenario file as written: every field named with its unit, unknown fields rejected, and
//! every choice (`controller`, `robot.model`, a delay's or an input's `kind`) a typed enum, so
//! that [`crate::validate`] checks values, never names, when it makes a [`crate::Scenario`].
//!
//! The tagged enums ([`RawRobot`], [`RawDelay`], [`RawInput`]) are read through a flat table
//! (`deny_unknown_fields`, every field optional) and converted (`serde(try_from)`), rather than by
//! serde's own internally tagged representation: that one buffers the table before it knows the
//! variant, and an error inside it (`amplitude_s = "x"`) then names neither the field nor its
//! line. Read this way, type errors and unknown fields keep their exact dotted path and position;
//! a field the kind needs but lacks, or one it does not use, is reported on the table with the
//! field and the kind named in the reason. They are written (the `config` echo in summaries) in
//! the same shape they are read.

use std::fmt;

use serde::{Deserialize, Serialize};

/// The fields of a scenario file other than the controllers' gains tables, which the controller
/// registry reads (`crate::registry`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub duration_s: f64,
    pub rate_hz: f64,
    /// RK4 sub-steps per tick.
    pub substeps: u32,
    /// The controller `teleop sim` runs unless `--controller` says otherwise (a registered
    /// controller's name; the scenario must have its table).
    pub controller: String,
    pub saturation: RawSaturation,
    pub robot: RawRobot,
    pub delays: RawDelays,
    pub master: RawSide,
    pub slave: RawSide,
    /// Link watchdog and networking defaults used by the nodes; optional for the simulation.
    #[serde(default)]
    pub link: Option<RawLink>,
    /// What the nodes take for a possible joint state (every remote sample, and their own plant);
    /// optional, ignored by the simulation. When the file has none, the echo of a validated
    /// scenario holds the defaults that were applied.
    #[serde(default)]
    pub plausibility: Option<RawPlausibility>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawSaturation {
    pub tau_max_nm: OneOrPerJoint,
}

/// One number for every joint, or one per joint (`tau_max_nm`, `armature_kg_m2`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum OneOrPerJoint {
    All(f64),
    PerJoint(Vec<f64>),
}

impl<'de> Deserialize<'de> for OneOrPerJoint {
    /// By hand, so that a wrong type says what is expected (an untagged enum only says that no
    /// variant matched).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = OneOrPerJoint;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number (every joint) or a list of numbers (one per joint)")
            }
            fn visit_f64<E: serde::de::Error>(self, x: f64) -> Result<OneOrPerJoint, E> {
                Ok(OneOrPerJoint::All(x))
            }
            fn visit_i64<E: serde::de::Error>(self, x: i64) -> Result<OneOrPerJoint, E> {
                Ok(OneOrPerJoint::All(x as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, x: u64) -> Result<OneOrPerJoint, E> {
                Ok(OneOrPerJoint::All(x as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<OneOrPerJoint, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element::<f64>()? {
                    v.push(x);
                }
                Ok(OneOrPerJoint::PerJoint(v))
            }
        }
        d.deserialize_any(V)
    }
}

/// The robot model both sides use, as `robot.model` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, Serialize)]
pub enum RobotModel {
    /// The PHANToM Premium 1.5A, 3 joints.
    #[serde(rename = "phantom-1.5a")]
    Phantom,
    /// A planar two-link arm, 2 joints.
    #[serde(rename = "planar-2link")]
    Planar,
    /// A serial chain from a URDF file (`robot.urdf`), 1 to 7 joints.
    #[serde(rename = "urdf")]
    Urdf,
}

impl RobotModel {
    /// The name in scenario files (also the robot's `Robot::name`).
    pub fn as_str(self) -> &'static str {
        match self {
            RobotModel::Phantom => "phantom-1.5a",
            RobotModel::Planar => "planar-2link",
            RobotModel::Urdf => "urdf",
        }
    }
}

impl fmt::Display for RobotModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `[robot]`: `model` and the parameter table of the same name (only that one).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(try_from = "RobotTable", into = "RobotTable")]
#[allow(clippy::large_enum_variant)] // parsed once per run
pub enum RawRobot {
    Phantom(RawPhantom),
    Planar(RawPlanar),
    Urdf(RawUrdf),
}

impl RawRobot {
    pub fn model(&self) -> RobotModel {
        match self {
            RawRobot::Phantom(_) => RobotModel::Phantom,
            RawRobot::Planar(_) => RobotModel::Planar,
            RawRobot::Urdf(_) => RobotModel::Urdf,
        }
    }
}

/// `[robot]` with `urdf`: the chain from `base_link` to `tip_link` of a URDF file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct RawUrdf {
    /// The file, relative to the scenario file.
    pub urdf: String,
    /// Default: the URDF's root link.
    pub base_link: Option<String>,
    /// Default: the one leaf link below the base.
    pub tip_link: Option<String>,
    /// Gravity along the base frame's `-z` (m/s^2); default 9.81.
    pub gravity_m_s2: Option<f64>,
    /// The arm compensates its own gravity (as the Panda's and the UR e-Series' torque
    /// interfaces do): the plant and the controllers' nominal model see an arm without gravity;
    /// the payload still feels it. Default false.
    pub gravity_compensated: Option<bool>,
    /// The posture at which the task frame's origin is the tip (rad or m, one per joint);
    /// default zeros.
    pub home_q_rad: Option<Vec<f64>>,
    /// Reflected rotor inertia per joint (kg m^2), which URDF cannot express; default 0.
    pub armature_kg_m2: Option<OneOrPerJoint>,
}

/// `[robot]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RobotTable {
    /// Required unless `urdf` is given (then it may only be "urdf").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model: Option<RobotModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    urdf: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    base_link: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tip_link: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gravity_m_s2: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gravity_compensated: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    home_q_rad: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    armature_kg_m2: Option<OneOrPerJoint>,
    #[serde(default, rename = "phantom-1.5a")]
    phantom: Option<RawPhantom>,
    #[serde(default, rename = "planar-2link")]
    planar: Option<RawPlanar>,
}

/// Why a `[robot]`, delay or input table does not match its model or kind.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TableError {
    /// Neither `robot.model` nor `robot.urdf`.
    #[error("give robot.model (\"phantom-1.5a\" or \"planar-2link\") or robot.urdf (a URDF file)")]
    NoRobot,
    /// Both a built-in model and a URDF file.
    #[error("robot.model = \"{model}\" and robot.urdf are both given: choose one")]
    ModelAndUrdf { model: RobotModel },
    /// A URDF field with a built-in model.
    #[error("field `robot.{field}` is only for a robot from robot.urdf (robot.model is \"{model}\")")]
    UrdfOnly { field: &'static str, model: RobotModel },
    /// The parameter table of the chosen model is missing.
    #[error("missing the parameter table `robot.\"{model}\"` of the chosen model")]
    MissingModelTable { model: RobotModel },
    /// The parameter table of another model is given.
    #[error("the parameter table `robot.\"{given}\"` is given, but robot.model is \"{model}\"")]
    OtherModelTable { given: RobotModel, model: RobotModel },
    /// A field the kind needs is missing.
    #[error("missing field `{field}`, required by kind \"{kind}\" (which takes {takes})")]
    Missing { field: &'static str, kind: &'static str, takes: &'static str },
    /// A field is given that the kind does not use.
    #[error("field `{field}` is not used by kind \"{kind}\" (which takes {takes})")]
    NotUsed { field: &'static str, kind: &'static str, takes: &'static str },
}

impl TryFrom<RobotTable> for RawRobot {
    type Error = TableError;

    fn try_from(t: RobotTable) -> Result<RawRobot, TableError> {
        let urdf_fields = [
            ("base_link", t.base_link.is_some()),
            ("tip_link", t.tip_link.is_some()),
            ("gravity_m_s2", t.gravity_m_s2.is_some()),
            ("gravity_compensated", t.gravity_compensated.is_some()),
            ("home_q_rad", t.home_q_rad.is_some()),
            ("armature_kg_m2", t.armature_kg_m2.is_some()),
        ];
        let model = match (t.model, &t.urdf) {
            (None, None) => return Err(TableError::NoRobot),
            (None | Some(RobotModel::Urdf), Some(_)) => RobotModel::Urdf,
            (Some(RobotModel::Urdf), None) => return Err(TableError::NoRobot),
            (Some(m), Some(_)) => return Err(TableError::ModelAndUrdf { model: m }),
            (Some(m), None) => m,
        };
        if model != RobotModel::Urdf {
            if let Some((field, _)) = urdf_fields.iter().find(|(_, given)| *given) {
                return Err(TableError::UrdfOnly { field, model });
            }
        }
        let other = |given| Err(TableError::OtherModelTable { given, model });
        let missing = TableError::MissingModelTable { model };
        match model {
            RobotModel::Urdf if t.phantom.is_some() => other(RobotModel::Phantom),
            RobotModel::Urdf if t.planar.is_some() => other(RobotModel::Planar),
            RobotModel::Phantom if t.planar.is_some() => other(RobotModel::Planar),
            RobotModel::Planar if t.phantom.is_some() => other(RobotModel::Phantom),
            RobotModel::Phantom => t.phantom.map(RawRobot::Phantom).ok_or(missing),
            RobotModel::Planar => t.planar.map(RawRobot::Planar).ok_or(missing),
            RobotModel::Urdf => Ok(RawRobot::Urdf(RawUrdf {
                urdf: t.urdf.unwrap_or_default(),
                base_link: t.base_link,
                tip_link: t.tip_link,
                gravity_m_s2: t.gravity_m_s2,
                gravity_compensated: t.gravity_compensated,
                home_q_rad: t.home_q_rad,
                armature_kg_m2: t.armature_kg_m2,
            })),
        }
    }
}

impl From<RawRobot> for RobotTable {
    fn from(r: RawRobot) -> RobotTable {
        let model = Some(r.model());
        let none = RobotTable {
            model,
            urdf: None,
            base_link: None,
            tip_link: None,
            gravity_m_s2: None,
            gravity_compensated: None,
            home_q_rad: None,
            armature_kg_m2: None,
            phantom: None,
            planar: None,
        };
        match r {
            RawRobot::Phantom(p) => RobotTable { phantom: Some(p), ..none },
            RawRobot::Planar(p) => RobotTable { planar: Some(p), ..none },
            RawRobot::Urdf(u) => RobotTable {
                model: None,
                urdf: Some(u.urdf),
                base_link: u.base_link,
                tip_link: u.tip_link,
                gravity_m_s2: u.gravity_m_s2,
                gravity_compensated: u.gravity_compensated,
                home_q_rad: u.home_q_rad,
                armature_kg_m2: u.armature_kg_m2,
                ..none
            },
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawSegment {
    pub mass_kg: f64,
    pub ixx_kg_m2: f64,
    pub iyy_kg_m2: f64,
    pub izz_kg_m2: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPhantom {
    pub gravity_m_s2: f64,
    pub ibase_yy_kg_m2: f64,
    pub l1_m: f64,
    pub l2_m: f64,
    pub l3_m: f64,
    pub l5_m: f64,
    pub l6_m: f64,
    pub joint_limits_rad: Vec<[f64; 2]>,
    pub a: RawSegment,
    pub c: RawSegment,
    pub be: RawSegment,
    pub df: RawSegment,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlanar {
    pub gravity_m_s2: f64,
    pub l1_m: f64,
    pub l2_m: f64,
    pub m1_kg: f64,
    pub m2_kg: f64,
    pub joint_limits_rad: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawDelays {
    /// `T_m`: applies to what the master sends.
    pub master_to_slave: RawDelay,
    /// `T_s`: applies to what the slave sends.
    pub slave_to_master: RawDelay,
}

/// One direction's delay, by `kind`. Its grammar as a flag is [`crate::DelaySpec`]'s; both are
/// turned into a profile by [`RawDelay::resolve`].
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case", try_from = "DelayTable")]
pub enum RawDelay {
    /// `T(t) = delay_s`.
    Constant { delay_s: f64 },
    /// `T(t) = amplitude_s sin^2(omega_rad_s t)`.
    SinSquared { amplitude_s: f64, omega_rad_s: f64 },
    /// `T(t) = amplitude_s cos^2(omega_rad_s t)`.
    CosSquared { amplitude_s: f64, omega_rad_s: f64 },
    /// A CSV `t_s,delay_s` trace; in a scenario, `file` is relative to the scenario file.
    Trace { file: String },
}

/// The value of a delay's `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum DelayKind {
    Constant,
    SinSquared,
    CosSquared,
    Trace,
}

/// A delay table as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct DelayTable {
    kind: DelayKind,
    delay_s: Option<f64>,
    amplitude_s: Option<f64>,
    omega_rad_s: Option<f64>,
    file: Option<String>,
}

/// The fields of one kind of a tagged table, for its errors.
struct Kind {
    name: &'static str,
    /// The fields it takes, for the message.
    takes: &'static str,
}

impl Kind {
    /// A field the kind needs.
    fn need<T>(&self, value: Option<T>, field: &'static str) -> Result<T, TableError> {
        value.ok_or(TableError::Missing { field, kind: self.name, takes: self.takes })
    }

    /// A field the kind does not use must be absent.
    fn unused<T>(&self, value: &Option<T>, field: &'static str) -> Result<(), TableError> {
        match value {
            Some(_) => Err(TableError::NotUsed { field, kind: self.name, takes: self.takes }),
            None => Ok(()),
        }
    }
}

impl TryFrom<DelayTable> for RawDelay {
    type Error = TableError;

    fn try_from(t: DelayTable) -> Result<RawDelay, TableError> {
        const SINE: &str = "`amplitude_s` and `omega_rad_s`";
        Ok(match t.kind {
            DelayKind::Constant => {
                let k = Kind { name: "constant", takes: "`delay_s`" };
                k.unused(&t.amplitude_s, "amplitude_s")?;
                k.unused(&t.omega_rad_s, "omega_rad_s")?;
                k.unused(&t.file, "file")?;
                RawDelay::Constant { delay_s: k.need(t.delay_s, "delay_s")? }
            }
            DelayKind::SinSquared | DelayKind::CosSquared => {
                let sin = t.kind == DelayKind::SinSquared;
                let k = Kind { name: if sin { "sin-squared" } else { "cos-squared" }, takes: SINE };
                k.unused(&t.delay_s, "delay_s")?;
                k.unused(&t.file, "file")?;
                let amplitude_s = k.need(t.amplitude_s, "amplitude_s")?;
                let omega_rad_s = k.need(t.omega_rad_s, "omega_rad_s")?;
                if sin {
                    RawDelay::SinSquared { amplitude_s, omega_rad_s }
                } else {
                    RawDelay::CosSquared { amplitude_s, omega_rad_s }
                }
            }
            DelayKind::Trace => {
                let k = Kind { name: "trace", takes: "`file`" };
                k.unused(&t.delay_s, "delay_s")?;
                k.unused(&t.amplitude_s, "amplitude_s")?;
                k.unused(&t.omega_rad_s, "omega_rad_s")?;
                RawDelay::Trace { file: k.need(t.file, "file")? }
            }
        })
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawSide {
    pub initial_q_rad: Vec<f64>,
    pub initial_qd_rad_s: Vec<f64>,
    pub friction: RawFriction,
    pub stops: Option<RawStops>,
    /// The operator's hand (master) or the environment (slave) in task space.
    pub impedance: Option<RawImpedance>,
    pub input: Option<RawInput>,
    pub payload: Option<RawPayload>,
    pub wall: Option<RawWall>,
    /// The side's sensors (`crate::sensor`); absent: perfect sensors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<crate::sensor::RawSensor>,
    /// Where the side's plant runs (`crate::plant`); absent: the built-in model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<crate::plant::RawPlant>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawFriction {
    pub viscous_nms_per_rad: f64,
    pub coulomb_nm: f64,
    pub coulomb_slope_s_per_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawStops {
    pub stiffness_nm_per_rad: f64,
    pub damping_nms_per_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawImpedance {
    pub mass_kg: f64,
    pub damping_ns_per_m: f64,
    pub stiffness_n_per_m: f64,
}

/// The operator's input on a side, by `kind`; each entry is `a sin(w t + p)`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case", try_from = "InputTable")]
pub enum RawInput {
    /// The hand pulls toward `x_d(t)`: `amplitude_m`, `omega_rad_s`, `phase_rad`, 3 entries each
    /// (x, y, z). Needs the side's `impedance`.
    IntendedPoint { amplitude_m: Vec<f64>, omega_rad_s: Vec<f64>, phase_rad: Vec<f64> },
    /// A joint torque: `amplitude_nm`, `omega_rad_s`, `phase_rad`, one entry per joint each.
    JointTorque { amplitude_nm: Vec<f64>, omega_rad_s: Vec<f64>, phase_rad: Vec<f64> },
}

/// The value of an input's `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum InputKind {
    IntendedPoint,
    JointTorque,
}

/// An input table as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct InputTable {
    kind: InputKind,
    amplitude_m: Option<Vec<f64>>,
    amplitude_nm: Option<Vec<f64>>,
    omega_rad_s: Option<Vec<f64>>,
    phase_rad: Option<Vec<f64>>,
}

impl TryFrom<InputTable> for RawInput {
    type Error = TableError;

    fn try_from(t: InputTable) -> Result<RawInput, TableError> {
        Ok(match t.kind {
            InputKind::IntendedPoint => {
                let k = Kind { name: "intended-point", takes: "`amplitude_m`, `omega_rad_s` and `phase_rad`" };
                k.unused(&t.amplitude_nm, "amplitude_nm")?;
                RawInput::IntendedPoint {
                    amplitude_m: k.need(t.amplitude_m, "amplitude_m")?,
                    omega_rad_s: k.need(t.omega_rad_s, "omega_rad_s")?,
                    phase_rad: k.need(t.phase_rad, "phase_rad")?,
                }
            }
            InputKind::JointTorque => {
                let k = Kind { name: "joint-torque", takes: "`amplitude_nm`, `omega_rad_s` and `phase_rad`" };
                k.unused(&t.amplitude_m, "amplitude_m")?;
                RawInput::JointTorque {
                    amplitude_nm: k.need(t.amplitude_nm, "amplitude_nm")?,
                    omega_rad_s: k.need(t.omega_rad_s, "omega_rad_s")?,
                    phase_rad: k.need(t.phase_rad, "phase_rad")?,
                }
            }
        })
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPayload {
    pub mass_kg: f64,
    pub length_m: f64,
    pub damping_nms_per_rad: f64,
    pub initial_angle_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawWall {
    /// 1-based joint index.
    pub joint: usize,
    pub position_rad: f64,
    pub stiffness_nm_per_rad: f64,
    pub damping_nms_per_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawLink {
    pub hold_after_ms: Option<f64>,
    pub safe_after_ms: Option<f64>,
    pub recover_ms: Option<f64>,
    /// Before the first remote sample a node tracks the peer's initial state for this long, then
    /// goes safe if the peer is still silent.
    pub startup_grace_ms: Option<f64>,
    /// The safe state's damping `B` (Nm s/rad): `tau = clip(P(-B qdot / tau_M))`, whatever
    /// controller runs.
    pub safe_damping_nms_per_rad: Option<f64>,
}

/// `[plausibility]`: bounds on a joint state, checked by the nodes (defaults in
/// [`crate::PlausibilitySpec`]).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlausibility {
    /// How far past the robot's joint limits (`joint_limits_rad`) a position may be (rad).
    pub joint_margin_rad: Option<f64>,
    /// The largest `|qdot|` of any joint (rad/s).
    pub max_speed_rad_s: Option<f64>,
}
