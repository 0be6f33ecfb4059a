//! Raw scenario to checked [`Scenario`]: every number finite, positive where it must be, lengths
//! matching the robot's joint count (the sides are built as `[f64; N]`-typed plant data for the
//! chosen robot, so no later code checks a length or a joint count).

use std::path::{Path, PathBuf};

use teleop_core::chain::Chain;
use teleop_core::delay::{DelayError, DelayProfile};
use teleop_core::plant::{Exogenous, Friction, Impedance, Payload, PlantConfig, PlantState, Sine, Stops, Wall};
use teleop_core::robot::{Phantom, PhantomGeometry, Robot, Segment};
use teleop_core::{PlanarArm, SideName, Vector};

use crate::plant::PlantSource;
use crate::urdf::AnyChain;

use crate::raw::*;
use crate::registry::{Configured, Registry, Table};
use crate::{ConfigError, DelaySpecError, Parsed};

/// One side, checked, for a robot with `N` joints: its plant configuration (stops at the robot's
/// joint limits, gravity, sub-steps) and its initial state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideSpec<const N: usize> {
    pub plant: PlantConfig<N>,
    pub initial: PlantState<N>,
    /// The side's sensor model; `None`: perfect sensors.
    pub sensor: Option<teleop_core::SensorConfig<N>>,
}

/// The robot and both sides, typed by the joint count.
#[derive(Debug, Clone, PartialEq)]
pub struct Sides<const N: usize, R> {
    pub robot: R,
    pub master: SideSpec<N>,
    pub slave: SideSpec<N>,
}

impl<const N: usize, R> Sides<N, R> {
    /// The specification of one side.
    pub fn spec(&self, side: SideName) -> &SideSpec<N> {
        match side {
            SideName::Master => &self.master,
            SideName::Slave => &self.slave,
        }
    }
}

/// The robot and the sides of a scenario, one variant per model. Code that needs the joint count
/// as a type goes through [`Scenario::dispatch`], the one place this is matched on.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)] // built once per run
pub enum Setup {
    Phantom(Sides<3, Phantom>),
    Planar(Sides<2, PlanarArm>),
    /// A robot from a URDF, by joint count (the counts [`SCENARIO_CHAIN_JOINTS`] lists).
    Chain2(Sides<2, Chain<2>>),
    Chain6(Sides<6, Chain<6>>),
    Chain7(Sides<7, Chain<7>>),
}

impl Setup {
    /// The robot's joint count.
    pub fn joints(&self) -> usize {
        match self {
            Setup::Phantom(_) => 3,
            Setup::Planar(_) | Setup::Chain2(_) => 2,
            Setup::Chain6(_) => 6,
            Setup::Chain7(_) => 7,
        }
    }
}

/// The joint counts a scenario's URDF robot may have: each is compiled into every executable
/// (the simulation, the nodes, the sweeps, for clippy and the tests too), so the list is kept
/// to the shipped arms: the planar arm, the UR5e, the Panda.
pub const SCENARIO_CHAIN_JOINTS: [usize; 3] = [2, 6, 7];

/// Link watchdog settings (ms) and the safe state's damping, with defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSpec {
    pub hold_after_ms: f64,
    pub safe_after_ms: f64,
    pub recover_ms: f64,
    pub startup_grace_ms: f64,
    /// `B` of the safe state, `tau = clip(P(-B qdot / tau_M))` (Nm s/rad). The default, 0.08, is
    /// `tau_M K1` of the paper's gains at `tau_M = 0.2` Nm: the damping the safe state had when it
    /// was the paper controller's `-K1 qdot` term.
    pub safe_damping_nms_per_rad: f64,
}

impl Default for LinkSpec {
    fn default() -> Self {
        LinkSpec {
            hold_after_ms: 50.0,
            safe_after_ms: 200.0,
            recover_ms: 100.0,
            startup_grace_ms: 1000.0,
            safe_damping_nms_per_rad: 0.08,
        }
    }
}

/// The bounds a node puts on every joint state it takes, remote or its own (`[plausibility]`):
/// each position within the robot's joint limits widened by `joint_margin_rad`, each velocity
/// within `max_speed_rad_s` in magnitude.
///
/// The defaults are for the PHANToM scenarios (docs/MODEL.md section 7.2): every shipped scenario
/// stays inside the joint range and below 1.6 rad/s (planar arm: 4.1 rad/s), under either
/// controller; driven into the stops (both delays zero, the 0.6 Nm hand input of
/// `comparison.toml`) the PHANToM goes at most 0.112 rad past a limit, at up to 10.1 rad/s,
/// against the stops' 10 Nm/rad. The defaults are about twice that.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlausibilitySpec {
    pub joint_margin_rad: f64,
    pub max_speed_rad_s: f64,
}

impl Default for PlausibilitySpec {
    fn default() -> Self {
        PlausibilitySpec { joint_margin_rad: 0.2, max_speed_rad_s: 20.0 }
    }
}

/// A validated scenario: everything a run needs, every number explicit.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub source: PathBuf,
    pub name: String,
    pub description: String,
    pub duration_s: f64,
    pub rate_hz: f64,
    /// Tick period in whole microseconds (`1e6 / rate_hz`, checked to be an integer).
    pub period_us: u64,
    pub substeps: u32,
    /// The controller run unless a flag says otherwise (one of [`Scenario::controllers`]).
    pub controller: String,
    /// The largest actuator limit `tau_M` (Nm): the one of every joint unless
    /// `saturation.tau_max_nm` lists one per joint.
    pub tau_max_nm: f64,
    /// `tau_M` per joint (Nm), base to tip.
    pub tau_max_per_joint_nm: Vec<f64>,
    /// The model named by `robot.model` (its joint count is the `N` of [`Scenario::setup`]).
    pub robot: RobotModel,
    /// The robot and both sides, typed by the joint count.
    pub setup: Setup,
    /// `T_m`, applied to what the master sends.
    pub delay_master_to_slave: DelayProfile,
    /// `T_s`, applied to what the slave sends.
    pub delay_slave_to_master: DelayProfile,
    /// The controllers the scenario has tables for (or whose entry has a default table), in the
    /// registry's order.
    pub controllers: Vec<Configured>,
    /// The controllers the executable knows (whatever the scenario has tables for).
    pub registry: Registry,
    pub link: LinkSpec,
    pub plausibility: PlausibilitySpec,
    /// The robot's joint names, base to tip: a URDF's moving joints, `j1`, `j2`, ... for the
    /// built-in models (what an external plant must have, PLANT-BRIDGE.md).
    pub joint_names: Vec<String>,
    /// Where the master's plant runs (`[master.plant]`).
    pub master_plant: PlantSource,
    /// Where the slave's plant runs (`[slave.plant]`).
    pub slave_plant: PlantSource,
    /// The schema's fields as parsed (flags applied).
    pub raw: RawScenario,
    /// The whole scenario as run (flags and defaults applied, every controller table included),
    /// echoed into every `summary.json` as `config`: a run can be repeated from it
    /// ([`Scenario::from_document`]).
    pub document: toml::Table,
}

impl Scenario {
    /// Tick period (s).
    pub fn period_s(&self) -> f64 {
        self.period_us as f64 * 1e-6
    }

    /// Where `side`'s plant runs.
    pub fn plant(&self, side: SideName) -> &PlantSource {
        match side {
            SideName::Master => &self.master_plant,
            SideName::Slave => &self.slave_plant,
        }
    }

    /// An error naming the first side whose plant is external (`[master.plant]`,
    /// `[slave.plant]`): the simulation integrates the built-in model of both sides and cannot
    /// drive another process.
    pub fn require_builtin_plants(&self) -> Result<(), ConfigError> {
        match SideName::BOTH.into_iter().find(|&side| self.plant(side).is_external()) {
            None => Ok(()),
            Some(side) => Err(ConfigError {
                file: self.source.clone(),
                field: format!("{}.plant", side.as_str()),
                reason: "an external plant runs only in the nodes (`master`, `slave`); the simulation integrates \
                         the built-in model (remove the table, or set kind = \"builtin\")"
                    .into(),
            }),
        }
    }

    /// Number of ticks in `duration_s`.
    pub fn ticks(&self) -> u64 {
        (self.duration_s * 1e6 / self.period_us as f64).round() as u64
    }

    /// Change the duration (a `--duration` flag), with the same check as the file's.
    pub fn set_duration(&mut self, duration_s: f64) -> Result<(), ConfigError> {
        let v = Checker { file: &self.source };
        self.duration_s = v.positive("duration_s (flag --duration)", duration_s)?;
        self.raw.duration_s = duration_s;
        self.document.insert("duration_s".into(), toml::Value::Float(duration_s));
        Ok(())
    }

    /// Change the rate (a `--rate-hz` flag), with the same check as the file's.
    pub fn set_rate_hz(&mut self, rate_hz: f64) -> Result<(), ConfigError> {
        let v = Checker { file: &self.source };
        self.period_us = v.period_us("rate_hz (flag --rate-hz)", rate_hz)?;
        self.rate_hz = rate_hz;
        self.raw.rate_hz = rate_hz;
        self.document.insert("rate_hz".into(), toml::Value::Float(rate_hz));
        Ok(())
    }
}

/// The value checks of scenario files, naming the file and the field in their errors.
#[derive(Debug)]
pub(crate) struct Checker<'a> {
    pub(crate) file: &'a Path,
}

impl Checker<'_> {
    pub(crate) fn fail<T>(&self, field: &str, reason: impl Into<String>) -> Result<T, ConfigError> {
        Err(ConfigError { file: self.file.to_path_buf(), field: field.to_string(), reason: reason.into() })
    }

    pub(crate) fn finite(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        if x.is_finite() {
            Ok(x)
        } else {
            self.fail(field, format!("must be a finite number (got {x})"))
        }
    }

    pub(crate) fn positive(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        self.finite(field, x)?;
        if x > 0.0 {
            Ok(x)
        } else {
            self.fail(field, format!("must be > 0 (got {x})"))
        }
    }

    pub(crate) fn non_negative(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        self.finite(field, x)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            self.fail(field, format!("must be >= 0 (got {x})"))
        }
    }

    /// `N` finite numbers; `what` says what the entries are, for the message.
    fn array<const N: usize>(&self, field: &str, v: &[f64], what: &str) -> Result<[f64; N], ConfigError> {
        if v.len() != N {
            return self.fail(field, format!("must have {N} entries, {what} (got {})", v.len()));
        }
        for (i, &x) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), x)?;
        }
        Ok(std::array::from_fn(|i| v[i]))
    }

    fn period_us(&self, field: &str, rate_hz: f64) -> Result<u64, ConfigError> {
        self.positive(field, rate_hz)?;
        let period_us = 1e6 / rate_hz;
        if (period_us - period_us.round()).abs() > 1e-9 * period_us.max(1.0) || period_us.round() < 1.0 {
            return self.fail(
                field,
                format!("must give a whole number of microseconds per tick (1e6 / {rate_hz} = {period_us} us)"),
            );
        }
        Ok(period_us.round() as u64)
    }

    fn limits<const N: usize>(&self, field: &str, v: &[[f64; 2]]) -> Result<[[f64; 2]; N], ConfigError> {
        if v.len() != N {
            return self.fail(field, format!("must have {N} [low, high] pairs (got {})", v.len()));
        }
        for (i, p) in v.iter().enumerate() {
            let f = format!("{field}[{i}]");
            self.finite(&f, p[0])?;
            self.finite(&f, p[1])?;
            if p[0] >= p[1] {
                return self.fail(&f, format!("low must be below high (got [{}, {}])", p[0], p[1]));
            }
        }
        Ok(std::array::from_fn(|i| v[i]))
    }
}

pub(crate) fn validate(parsed: Parsed<'_>, file: &Path, registry: &Registry) -> Result<Scenario, ConfigError> {
    let Parsed { mut raw, tables, mut document, text } = parsed;
    let v = Checker { file };
    if raw.name.trim().is_empty() {
        return v.fail("name", "must not be empty");
    }
    let duration_s = v.positive("duration_s", raw.duration_s)?;
    let period_us = v.period_us("rate_hz", raw.rate_hz)?;
    if raw.substeps == 0 || raw.substeps > 1000 {
        return v.fail("substeps", format!("must be in 1..=1000 (got {})", raw.substeps));
    }
    let dt = period_us as f64 * 1e-6;
    let delay_master_to_slave = delay("delays.master_to_slave", &raw.delays.master_to_slave, file)?;
    let delay_slave_to_master = delay("delays.slave_to_master", &raw.delays.slave_to_master, file)?;
    let mut urdf_names = None;
    let setup = match &raw.robot {
        RawRobot::Phantom(p) => {
            let robot = phantom(&v, p)?;
            Setup::Phantom(sides(&v, &raw, robot, robot.gravity)?)
        }
        RawRobot::Planar(p) => {
            let robot = planar(&v, p)?;
            Setup::Planar(sides(&v, &raw, robot, robot.gravity)?)
        }
        RawRobot::Urdf(u) => {
            let (setup, names) = urdf_setup(&v, &raw, u, file)?;
            urdf_names = Some(names);
            setup
        }
    };
    let joints = setup.joints();
    let joint_names = urdf_names.unwrap_or_else(|| (1..=joints).map(|i| format!("j{i}")).collect());
    let mut plants = [PlantSource::Builtin, PlantSource::Builtin];
    for (i, (name, side)) in [("master", &raw.master), ("slave", &raw.slave)].into_iter().enumerate() {
        plants[i] = crate::plant::validate(&v, name, side.plant.as_ref(), period_us)?;
        if plants[i].is_external() && side.sensor.is_some() {
            return v.fail(
                &format!("{name}.sensor"),
                "a sensor model is of the built-in plant; an external plant's measurements are its own (remove                  the sensor table or the external plant)",
            );
        }
    }
    let [master_plant, slave_plant] = plants;
    let tau_max_per_joint_nm = match &raw.saturation.tau_max_nm {
        OneOrPerJoint::All(x) => vec![v.positive("saturation.tau_max_nm", *x)?; joints],
        OneOrPerJoint::PerJoint(list) => {
            if list.len() != joints {
                return v.fail(
                    "saturation.tau_max_nm",
                    format!("lists {} limits; the robot has {joints} joints (or give one number for all)", list.len()),
                );
            }
            let mut out = Vec::with_capacity(joints);
            for (i, x) in list.iter().enumerate() {
                out.push(v.positive(&format!("saturation.tau_max_nm[{i}]"), *x)?);
            }
            out
        }
    };
    let tau_max_nm = tau_max_per_joint_nm.iter().copied().fold(0.0, f64::max);
    let controllers = controllers(file, registry, &tables, text, &mut document, joints, dt, tau_max_nm)?;
    if !controllers.iter().any(|c| c.name() == raw.controller) {
        let has: Vec<&str> = controllers.iter().map(Configured::name).collect();
        let reason = match registry.get(&raw.controller) {
            Some(_) => format!(
                "{:?} has no gains table in this scenario (add [{}]; the scenario has tables for: {})",
                raw.controller,
                raw.controller,
                has.join(", ")
            ),
            None => format!("unknown controller {:?} (known: {})", raw.controller, registry.names().join(", ")),
        };
        return v.fail("controller", reason);
    }
    let link = match &raw.link {
        None => LinkSpec::default(),
        Some(l) => {
            let d = LinkSpec::default();
            let hold = v.positive("link.hold_after_ms", l.hold_after_ms.unwrap_or(d.hold_after_ms))?;
            let safe = v.positive("link.safe_after_ms", l.safe_after_ms.unwrap_or(d.safe_after_ms))?;
            let recover = v.non_negative("link.recover_ms", l.recover_ms.unwrap_or(d.recover_ms))?;
            let grace = v.positive("link.startup_grace_ms", l.startup_grace_ms.unwrap_or(d.startup_grace_ms))?;
            let damping = v.non_negative(
                "link.safe_damping_nms_per_rad",
                l.safe_damping_nms_per_rad.unwrap_or(d.safe_damping_nms_per_rad),
            )?;
            if safe <= hold {
                return v.fail("link.safe_after_ms", format!("must be above hold_after_ms ({safe} <= {hold})"));
            }
            LinkSpec {
                hold_after_ms: hold,
                safe_after_ms: safe,
                recover_ms: recover,
                startup_grace_ms: grace,
                safe_damping_nms_per_rad: damping,
            }
        }
    };
    let plausibility = {
        let d = PlausibilitySpec::default();
        let p = raw.plausibility.clone().unwrap_or(RawPlausibility { joint_margin_rad: None, max_speed_rad_s: None });
        let margin =
            v.non_negative("plausibility.joint_margin_rad", p.joint_margin_rad.unwrap_or(d.joint_margin_rad))?;
        let speed = v.positive("plausibility.max_speed_rad_s", p.max_speed_rad_s.unwrap_or(d.max_speed_rad_s))?;
        // The echo shows the numbers the nodes use, defaults included.
        raw.plausibility = Some(RawPlausibility { joint_margin_rad: Some(margin), max_speed_rad_s: Some(speed) });
        let mut echo = toml::Table::new();
        echo.insert("joint_margin_rad".into(), toml::Value::Float(margin));
        echo.insert("max_speed_rad_s".into(), toml::Value::Float(speed));
        document.insert("plausibility".into(), toml::Value::Table(echo));
        PlausibilitySpec { joint_margin_rad: margin, max_speed_rad_s: speed }
    };
    Ok(Scenario {
        source: file.to_path_buf(),
        name: raw.name.clone(),
        description: raw.description.clone(),
        duration_s,
        rate_hz: raw.rate_hz,
        period_us,
        substeps: raw.substeps,
        controller: raw.controller.clone(),
        tau_max_nm,
        tau_max_per_joint_nm,
        robot: raw.robot.model(),
        setup,
        delay_master_to_slave,
        delay_slave_to_master,
        controllers,
        registry: registry.clone(),
        link,
        plausibility,
        joint_names,
        master_plant,
        slave_plant,
        raw,
        document,
    })
}

fn phantom(v: &Checker, p: &RawPhantom) -> Result<Phantom, ConfigError> {
    let seg = |name: &str, s: &RawSegment| -> Result<Segment, ConfigError> {
        let f = |k: &str| format!("robot.phantom-1.5a.{name}.{k}");
        Ok(Segment {
            mass: v.positive(&f("mass_kg"), s.mass_kg)?,
            ixx: v.positive(&f("ixx_kg_m2"), s.ixx_kg_m2)?,
            iyy: v.positive(&f("iyy_kg_m2"), s.iyy_kg_m2)?,
            izz: v.positive(&f("izz_kg_m2"), s.izz_kg_m2)?,
        })
    };
    let f = |k: &str| format!("robot.phantom-1.5a.{k}");
    let limits = v.limits(&f("joint_limits_rad"), &p.joint_limits_rad)?;
    let geo = PhantomGeometry {
        ibase_yy: v.positive(&f("ibase_yy_kg_m2"), p.ibase_yy_kg_m2)?,
        l1: v.positive(&f("l1_m"), p.l1_m)?,
        l2: v.positive(&f("l2_m"), p.l2_m)?,
        l3: v.finite(&f("l3_m"), p.l3_m)?,
        l5: v.finite(&f("l5_m"), p.l5_m)?,
        l6: v.finite(&f("l6_m"), p.l6_m)?,
        gravity: v.non_negative(&f("gravity_m_s2"), p.gravity_m_s2)?,
        limits,
    };
    Ok(Phantom::new(seg("a", &p.a)?, seg("c", &p.c)?, seg("be", &p.be)?, seg("df", &p.df)?, geo))
}

fn planar(v: &Checker, p: &RawPlanar) -> Result<PlanarArm, ConfigError> {
    let f = |k: &str| format!("robot.planar-2link.{k}");
    let limits = v.limits(&f("joint_limits_rad"), &p.joint_limits_rad)?;
    Ok(PlanarArm {
        l1: v.positive(&f("l1_m"), p.l1_m)?,
        l2: v.positive(&f("l2_m"), p.l2_m)?,
        m1: v.positive(&f("m1_kg"), p.m1_kg)?,
        m2: v.positive(&f("m2_kg"), p.m2_kg)?,
        gravity: v.non_negative(&f("gravity_m_s2"), p.gravity_m_s2)?,
        limits,
    })
}

/// The sides of a robot from a URDF file.
/// The setup of a URDF robot and its moving joints' names, base to tip.
fn urdf_setup(v: &Checker, raw: &RawScenario, u: &RawUrdf, file: &Path) -> Result<(Setup, Vec<String>), ConfigError> {
    if u.urdf.trim().is_empty() {
        return v.fail("robot.urdf", "must name a URDF file");
    }
    let path = file.parent().unwrap_or(Path::new(".")).join(&u.urdf);
    let gravity = v.non_negative("robot.gravity_m_s2", u.gravity_m_s2.unwrap_or(9.81))?;
    let arm_gravity = if u.gravity_compensated.unwrap_or(false) { 0.0 } else { gravity };
    let loaded = crate::urdf::load(&path, u.base_link.as_deref(), u.tip_link.as_deref(), arm_gravity)
        .map_err(|e| ConfigError { file: file.to_path_buf(), field: "robot.urdf".into(), reason: e.to_string() })?;
    /// The chain with the scenario's armature and home posture.
    fn configured<const N: usize>(v: &Checker, u: &RawUrdf, mut c: Chain<N>) -> Result<Chain<N>, ConfigError> {
        let field = "robot.armature_kg_m2";
        let armature: [f64; N] = match &u.armature_kg_m2 {
            None => [0.0; N],
            Some(OneOrPerJoint::All(x)) => [v.non_negative(field, *x)?; N],
            Some(OneOrPerJoint::PerJoint(list)) => {
                let a = v.array::<N>(field, list, "one per joint")?;
                for (i, x) in a.iter().enumerate() {
                    v.non_negative(&format!("{field}[{i}]"), *x)?;
                }
                a
            }
        };
        for (j, a) in c.joints.iter_mut().zip(armature) {
            j.armature = a;
        }
        match &u.home_q_rad {
            None => Ok(c),
            Some(q) => Ok(c.with_home(&Vector::<N>::from(v.array::<N>("robot.home_q_rad", q, "one per joint")?))),
        }
    }
    let names = loaded.joint_names().into_iter().map(String::from).collect();
    Ok((
        match loaded.chain {
            AnyChain::J2(c) => Setup::Chain2(sides(v, raw, configured(v, u, c)?, gravity)?),
            AnyChain::J6(c) => Setup::Chain6(sides(v, raw, configured(v, u, c)?, gravity)?),
            AnyChain::J7(c) => Setup::Chain7(sides(v, raw, configured(v, u, c)?, gravity)?),
            _ => {
                return v.fail(
                    "robot.urdf",
                    format!(
                    "{}: the chain from {:?} to {:?} has {} moving joints; a scenario's robot may have {:?} (`teleop \
                     robot` checks any chain of 1 to {})",
                    path.display(),
                    loaded.base,
                    loaded.tip,
                    loaded.joints.len(),
                    SCENARIO_CHAIN_JOINTS,
                    crate::urdf::MAX_CHAIN_JOINTS
                ),
                )
            }
        },
        names,
    ))
}

/// A delay table's profile, through the same [`RawDelay::resolve`] as a `--delay-*` flag; a
/// trace file is relative to the scenario file.
fn delay(field: &str, d: &RawDelay, file: &Path) -> Result<DelayProfile, ConfigError> {
    d.resolve(file.parent().unwrap_or(Path::new("."))).map_err(|e| {
        let (sub, reason) = match e {
            DelaySpecError::Value(DelayError::Parameter { param, value }) => {
                (param.as_str(), format!("must be a finite number >= 0 (got {value})"))
            }
            e @ (DelaySpecError::Read { .. } | DelaySpecError::TraceFile { .. }) => ("file", e.to_string()),
            // Not produced by a table (the flag grammar's own errors), or not a field's.
            e => ("", e.to_string()),
        };
        let field = if sub.is_empty() { field.to_string() } else { format!("{field}.{sub}") };
        ConfigError { file: file.to_path_buf(), field, reason }
    })
}

/// `K` sinusoids from an input's amplitude, omega and phase lists.
fn sines<const K: usize>(
    v: &Checker,
    prefix: &str,
    (amp_key, amp): (&str, &[f64]),
    omega: &[f64],
    phase: &[f64],
    what: &str,
) -> Result<[Sine; K], ConfigError> {
    let amp = v.array::<K>(&format!("{prefix}.{amp_key}"), amp, what)?;
    let omega = v.array::<K>(&format!("{prefix}.omega_rad_s"), omega, what)?;
    let phase = v.array::<K>(&format!("{prefix}.phase_rad"), phase, what)?;
    Ok(std::array::from_fn(|i| Sine { amplitude: amp[i], omega_rad_s: omega[i], phase_rad: phase[i] }))
}

/// Both sides of a scenario for `robot` (`gravity` is the payload's, the robot's own).
fn sides<const N: usize, R: Robot<N>>(
    v: &Checker,
    raw: &RawScenario,
    robot: R,
    gravity: f64,
) -> Result<Sides<N, R>, ConfigError> {
    let limits = robot.joint_limits();
    let master = side::<N>(v, "master", &raw.master, limits, gravity, raw.substeps)?;
    let slave = side::<N>(v, "slave", &raw.slave, limits, gravity, raw.substeps)?;
    Ok(Sides { robot, master, slave })
}

fn side<const N: usize>(
    v: &Checker,
    name: &str,
    s: &RawSide,
    limits: [[f64; 2]; N],
    gravity: f64,
    substeps: u32,
) -> Result<SideSpec<N>, ConfigError> {
    const PER_JOINT: &str = "one per joint";
    let f = |k: &str| format!("{name}.{k}");
    let q = v.array::<N>(&f("initial_q_rad"), &s.initial_q_rad, PER_JOINT)?;
    let qd = v.array::<N>(&f("initial_qd_rad_s"), &s.initial_qd_rad_s, PER_JOINT)?;
    let friction = Friction {
        viscous: v.non_negative(&f("friction.viscous_nms_per_rad"), s.friction.viscous_nms_per_rad)?,
        coulomb: v.non_negative(&f("friction.coulomb_nm"), s.friction.coulomb_nm)?,
        slope: v.positive(&f("friction.coulomb_slope_s_per_rad"), s.friction.coulomb_slope_s_per_rad)?,
    };
    let stops = match &s.stops {
        None => None,
        Some(st) => Some(Stops {
            limits,
            stiffness: v.positive(&f("stops.stiffness_nm_per_rad"), st.stiffness_nm_per_rad)?,
            damping: v.non_negative(&f("stops.damping_nms_per_rad"), st.damping_nms_per_rad)?,
        }),
    };
    let impedance = match &s.impedance {
        None => None,
        Some(i) => Some(Impedance {
            mass_kg: v.non_negative(&f("impedance.mass_kg"), i.mass_kg)?,
            damping_ns_per_m: v.non_negative(&f("impedance.damping_ns_per_m"), i.damping_ns_per_m)?,
            stiffness_n_per_m: v.non_negative(&f("impedance.stiffness_n_per_m"), i.stiffness_n_per_m)?,
        }),
    };
    let exogenous = match &s.input {
        None => Exogenous::None,
        Some(RawInput::IntendedPoint { amplitude_m, omega_rad_s, phase_rad }) => {
            if impedance.is_none() {
                return v.fail(&f("input.kind"), "\"intended-point\" needs an impedance (the hand that pulls)");
            }
            let amp = ("amplitude_m", amplitude_m.as_slice());
            Exogenous::IntendedPoint(sines::<3>(
                v,
                &f("input"),
                amp,
                omega_rad_s.as_slice(),
                phase_rad.as_slice(),
                "x, y, z",
            )?)
        }
        Some(RawInput::JointTorque { amplitude_nm, omega_rad_s, phase_rad }) => {
            let amp = ("amplitude_nm", amplitude_nm.as_slice());
            Exogenous::JointTorque(sines::<N>(
                v,
                &f("input"),
                amp,
                omega_rad_s.as_slice(),
                phase_rad.as_slice(),
                PER_JOINT,
            )?)
        }
    };
    let (payload, phi) = match &s.payload {
        None => (None, 0.0),
        Some(p) => (
            Some(Payload {
                mass_kg: v.positive(&f("payload.mass_kg"), p.mass_kg)?,
                length_m: v.positive(&f("payload.length_m"), p.length_m)?,
                damping: v.non_negative(&f("payload.damping_nms_per_rad"), p.damping_nms_per_rad)?,
            }),
            v.finite(&f("payload.initial_angle_rad"), p.initial_angle_rad)?,
        ),
    };
    let wall = match &s.wall {
        None => None,
        Some(w) => {
            if w.joint == 0 || w.joint > N {
                return v.fail(&f("wall.joint"), format!("must be a joint number in 1..={N} (got {})", w.joint));
            }
            Some(Wall {
                joint: w.joint - 1,
                position_rad: v.finite(&f("wall.position_rad"), w.position_rad)?,
                stiffness: v.positive(&f("wall.stiffness_nm_per_rad"), w.stiffness_nm_per_rad)?,
                damping: v.non_negative(&f("wall.damping_nms_per_rad"), w.damping_nms_per_rad)?,
            })
        }
    };
    let sensor = crate::sensor::validate::<N>(v.file, name, s.sensor.as_ref())?;
    Ok(SideSpec {
        plant: PlantConfig { impedance, exogenous, friction, stops, wall, payload, gravity, substeps },
        initial: PlantState { q: Vector::<N>::from(q), qd: Vector::<N>::from(qd), phi, phid: 0.0 },
        sensor,
    })
}

/// The controllers of a scenario: each registered entry's table, checked by the entry, or its
/// default table (inserted into the echo `document`) when the file has none.
#[allow(clippy::too_many_arguments)]
fn controllers(
    file: &Path,
    registry: &Registry,
    tables: &[(&'static str, toml::Spanned<toml::de::DeValue<'_>>)],
    text: &str,
    document: &mut toml::Table,
    joints: usize,
    period_s: f64,
    tau_max_nm: f64,
) -> Result<Vec<Configured>, ConfigError> {
    let mut out = Vec::new();
    for entry in registry.entries() {
        let name = entry.name();
        let gains = match tables.iter().find(|(n, _)| *n == name) {
            Some((_, value)) => {
                entry.parse(&Table { name, value: value.clone(), text, file, joints, period_s, tau_max_nm })?
            }
            None => match entry.default_table() {
                None => continue,
                Some(default) => {
                    let parsed = toml::de::DeTable::parse(default).map_err(|e| ConfigError {
                        file: file.to_path_buf(),
                        field: name.to_string(),
                        reason: format!("the controller's default table does not parse: {}", e.message()),
                    })?;
                    let span = parsed.span();
                    let value = toml::Spanned::new(span, toml::de::DeValue::Table(parsed.into_inner()));
                    let gains =
                        entry.parse(&Table { name, value, text: default, file, joints, period_s, tau_max_nm })?;
                    if let Ok(t) = toml::from_str::<toml::Table>(default) {
                        document.insert(name.to_string(), toml::Value::Table(t));
                    }
                    gains
                }
            },
        };
        out.push(Configured { entry: entry.clone(), gains });
    }
    Ok(out)
}
