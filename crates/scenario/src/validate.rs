//! Raw scenario to checked [`Scenario`]: every number finite, positive where it must be, lengths
//! matching the robot's joint count, kinds known.

use std::path::{Path, PathBuf};

use teleop_core::controller::{BaselineGains, PaperGains};
use teleop_core::delay::{DelayProfile, Trace};
use teleop_core::plant::{Exogenous, Friction, Impedance, Payload, PlantConfig, PlantState, Sine, Stops, Wall};
use teleop_core::robot::{Phantom, PhantomGeometry, Robot, Segment};
use teleop_core::{PlanarArm, Vector};

use crate::raw::*;
use crate::{ConfigError, ControllerKind};

/// The robot both sides use. (Built once per run; the size difference of the variants is of no
/// consequence.)
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum RobotSpec {
    Phantom(Phantom),
    Planar(PlanarArm),
}

impl RobotSpec {
    pub fn joints(&self) -> usize {
        match self {
            RobotSpec::Phantom(_) => 3,
            RobotSpec::Planar(_) => 2,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            RobotSpec::Phantom(r) => r.name(),
            RobotSpec::Planar(r) => r.name(),
        }
    }

    /// The largest `|g_i|` over the joint range, per joint (for [34]'s design rule).
    pub fn max_gravity_torque(&self) -> Vec<f64> {
        match self {
            RobotSpec::Phantom(r) => r.max_gravity_torque().as_slice().to_vec(),
            RobotSpec::Planar(r) => r.max_gravity_torque().as_slice().to_vec(),
        }
    }

    fn gravity(&self) -> f64 {
        match self {
            RobotSpec::Phantom(r) => r.gravity,
            RobotSpec::Planar(r) => r.gravity,
        }
    }

    fn limits(&self) -> Vec<[f64; 2]> {
        match self {
            RobotSpec::Phantom(r) => r.joint_limits().to_vec(),
            RobotSpec::Planar(r) => r.joint_limits().to_vec(),
        }
    }
}

/// The operator's exogenous input on a side.
#[derive(Debug, Clone, PartialEq)]
pub enum InputSpec {
    None,
    IntendedPoint([Sine; 3]),
    JointTorque(Vec<Sine>),
}

/// One side, checked. Vectors have the robot's joint count.
#[derive(Debug, Clone, PartialEq)]
pub struct SideSpec {
    pub initial_q_rad: Vec<f64>,
    pub initial_qd_rad_s: Vec<f64>,
    pub initial_phi_rad: f64,
    pub friction: Friction,
    /// Stop stiffness and damping; limits are the robot's.
    pub stops: Option<(f64, f64)>,
    pub impedance: Option<Impedance>,
    pub input: InputSpec,
    pub payload: Option<Payload>,
    pub wall: Option<Wall>,
}

/// Link watchdog settings (ms), with defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSpec {
    pub hold_after_ms: f64,
    pub safe_after_ms: f64,
    pub recover_ms: f64,
    pub startup_grace_ms: f64,
}

impl Default for LinkSpec {
    fn default() -> Self {
        LinkSpec { hold_after_ms: 50.0, safe_after_ms: 200.0, recover_ms: 100.0, startup_grace_ms: 1000.0 }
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
    pub controller: ControllerKind,
    pub tau_max_nm: f64,
    pub robot: RobotSpec,
    /// `T_m`, applied to what the master sends.
    pub delay_master_to_slave: DelayProfile,
    /// `T_s`, applied to what the slave sends.
    pub delay_slave_to_master: DelayProfile,
    pub master: SideSpec,
    pub slave: SideSpec,
    pub paper_master: PaperGains,
    pub paper_slave: PaperGains,
    pub baseline: BaselineGains,
    pub link: LinkSpec,
    /// The file as parsed, echoed into every `summary.json`.
    pub raw: RawScenario,
}

impl Scenario {
    /// Tick period (s).
    pub fn period_s(&self) -> f64 {
        self.period_us as f64 * 1e-6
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
        Ok(())
    }

    /// Change the rate (a `--rate-hz` flag), with the same check as the file's.
    pub fn set_rate_hz(&mut self, rate_hz: f64) -> Result<(), ConfigError> {
        let v = Checker { file: &self.source };
        self.period_us = v.period_us("rate_hz (flag --rate-hz)", rate_hz)?;
        self.rate_hz = rate_hz;
        self.raw.rate_hz = rate_hz;
        Ok(())
    }

    /// The side's plant configuration for a robot with `N` joints.
    ///
    /// # Panics
    /// If `N` is not the robot's joint count (a programming error: dispatch on
    /// [`RobotSpec::joints`] first).
    pub fn plant_config<const N: usize>(&self, side: &SideSpec) -> PlantConfig<N> {
        assert_eq!(N, self.robot.joints(), "plant_config::<N> called with the wrong joint count");
        let limits = self.robot.limits();
        PlantConfig {
            impedance: side.impedance,
            exogenous: match &side.input {
                InputSpec::None => Exogenous::None,
                InputSpec::IntendedPoint(w) => Exogenous::IntendedPoint(*w),
                InputSpec::JointTorque(w) => Exogenous::JointTorque(std::array::from_fn(|i| w[i])),
            },
            friction: side.friction,
            stops: side.stops.map(|(stiffness, damping)| Stops {
                limits: std::array::from_fn(|i| limits[i]),
                stiffness,
                damping,
            }),
            wall: side.wall,
            payload: side.payload,
            gravity: self.robot.gravity(),
            substeps: self.substeps,
        }
    }

    /// The side's initial state for a robot with `N` joints (same panic rule as `plant_config`).
    pub fn initial_state<const N: usize>(&self, side: &SideSpec) -> PlantState<N> {
        assert_eq!(N, self.robot.joints(), "initial_state::<N> called with the wrong joint count");
        PlantState {
            q: Vector::<N>::from_fn(|i, _| side.initial_q_rad[i]),
            qd: Vector::<N>::from_fn(|i, _| side.initial_qd_rad_s[i]),
            phi: side.initial_phi_rad,
            phid: 0.0,
        }
    }
}

struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    fn fail<T>(&self, field: &str, reason: impl Into<String>) -> Result<T, ConfigError> {
        Err(ConfigError { file: self.file.to_path_buf(), field: field.to_string(), reason: reason.into() })
    }

    fn finite(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        if x.is_finite() {
            Ok(x)
        } else {
            self.fail(field, format!("must be a finite number (got {x})"))
        }
    }

    fn positive(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        self.finite(field, x)?;
        if x > 0.0 {
            Ok(x)
        } else {
            self.fail(field, format!("must be > 0 (got {x})"))
        }
    }

    fn non_negative(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        self.finite(field, x)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            self.fail(field, format!("must be >= 0 (got {x})"))
        }
    }

    fn vector(&self, field: &str, v: &[f64], n: usize) -> Result<Vec<f64>, ConfigError> {
        if v.len() != n {
            return self.fail(field, format!("must have {n} entries, one per joint (got {})", v.len()));
        }
        for (i, &x) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), x)?;
        }
        Ok(v.to_vec())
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

    fn limits(&self, field: &str, v: &[[f64; 2]], n: usize) -> Result<Vec<[f64; 2]>, ConfigError> {
        if v.len() != n {
            return self.fail(field, format!("must have {n} [low, high] pairs (got {})", v.len()));
        }
        for (i, p) in v.iter().enumerate() {
            let f = format!("{field}[{i}]");
            self.finite(&f, p[0])?;
            self.finite(&f, p[1])?;
            if p[0] >= p[1] {
                return self.fail(&f, format!("low must be below high (got [{}, {}])", p[0], p[1]));
            }
        }
        Ok(v.to_vec())
    }
}

pub(crate) fn validate(raw: RawScenario, file: &Path) -> Result<Scenario, ConfigError> {
    let v = Checker { file };
    if raw.name.trim().is_empty() {
        return v.fail("name", "must not be empty");
    }
    let duration_s = v.positive("duration_s", raw.duration_s)?;
    let period_us = v.period_us("rate_hz", raw.rate_hz)?;
    if raw.substeps == 0 || raw.substeps > 1000 {
        return v.fail("substeps", format!("must be in 1..=1000 (got {})", raw.substeps));
    }
    let controller = match ControllerKind::parse(&raw.controller) {
        Some(c) => c,
        None => return v.fail("controller", format!("must be \"paper\" or \"baseline\" (got {:?})", raw.controller)),
    };
    let tau_max_nm = v.positive("saturation.tau_max_nm", raw.saturation.tau_max_nm)?;
    let robot = robot(&v, &raw.robot)?;
    let n = robot.joints();
    let dt = period_us as f64 * 1e-6;
    let delay_master_to_slave = delay(&v, "delays.master_to_slave", &raw.delays.master_to_slave, file)?;
    let delay_slave_to_master = delay(&v, "delays.slave_to_master", &raw.delays.slave_to_master, file)?;
    let master = side(&v, "master", &raw.master, n)?;
    let slave = side(&v, "slave", &raw.slave, n)?;
    let paper_master = paper_gains(&v, "paper.master", &raw.paper.master, dt)?;
    let paper_slave = paper_gains(&v, "paper.slave", &raw.paper.slave, dt)?;
    let baseline = BaselineGains {
        kp: v.positive("baseline.kp_nm", raw.baseline.kp_nm)?,
        lambda: v.positive("baseline.lambda_per_rad", raw.baseline.lambda_per_rad)?,
        damping: v.non_negative("baseline.damping_nms_per_rad", raw.baseline.damping_nms_per_rad)?,
    };
    let link = match &raw.link {
        None => LinkSpec::default(),
        Some(l) => {
            let d = LinkSpec::default();
            let hold = v.positive("link.hold_after_ms", l.hold_after_ms.unwrap_or(d.hold_after_ms))?;
            let safe = v.positive("link.safe_after_ms", l.safe_after_ms.unwrap_or(d.safe_after_ms))?;
            let recover = v.non_negative("link.recover_ms", l.recover_ms.unwrap_or(d.recover_ms))?;
            let grace = v.positive("link.startup_grace_ms", l.startup_grace_ms.unwrap_or(d.startup_grace_ms))?;
            if safe <= hold {
                return v.fail("link.safe_after_ms", format!("must be above hold_after_ms ({safe} <= {hold})"));
            }
            LinkSpec { hold_after_ms: hold, safe_after_ms: safe, recover_ms: recover, startup_grace_ms: grace }
        }
    };
    Ok(Scenario {
        source: file.to_path_buf(),
        name: raw.name.clone(),
        description: raw.description.clone(),
        duration_s,
        rate_hz: raw.rate_hz,
        period_us,
        substeps: raw.substeps,
        controller,
        tau_max_nm,
        robot,
        delay_master_to_slave,
        delay_slave_to_master,
        master,
        slave,
        paper_master,
        paper_slave,
        baseline,
        link,
        raw,
    })
}

fn robot(v: &Checker, r: &RawRobot) -> Result<RobotSpec, ConfigError> {
    match r.model.as_str() {
        "phantom-1.5a" => {
            if r.planar.is_some() {
                return v.fail("robot.planar-2link", "given, but robot.model is \"phantom-1.5a\"");
            }
            let Some(p) = &r.phantom else {
                return v.fail("robot.phantom-1.5a", "missing: the parameter table of the chosen model");
            };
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
            let limits = v.limits(&f("joint_limits_rad"), &p.joint_limits_rad, 3)?;
            let geo = PhantomGeometry {
                ibase_yy: v.positive(&f("ibase_yy_kg_m2"), p.ibase_yy_kg_m2)?,
                l1: v.positive(&f("l1_m"), p.l1_m)?,
                l2: v.positive(&f("l2_m"), p.l2_m)?,
                l3: v.finite(&f("l3_m"), p.l3_m)?,
                l5: v.finite(&f("l5_m"), p.l5_m)?,
                l6: v.finite(&f("l6_m"), p.l6_m)?,
                gravity: v.non_negative(&f("gravity_m_s2"), p.gravity_m_s2)?,
                limits: [limits[0], limits[1], limits[2]],
            };
            Ok(RobotSpec::Phantom(Phantom::new(
                seg("a", &p.a)?,
                seg("c", &p.c)?,
                seg("be", &p.be)?,
                seg("df", &p.df)?,
                geo,
            )))
        }
        "planar-2link" => {
            if r.phantom.is_some() {
                return v.fail("robot.phantom-1.5a", "given, but robot.model is \"planar-2link\"");
            }
            let Some(p) = &r.planar else {
                return v.fail("robot.planar-2link", "missing: the parameter table of the chosen model");
            };
            let f = |k: &str| format!("robot.planar-2link.{k}");
            let limits = v.limits(&f("joint_limits_rad"), &p.joint_limits_rad, 2)?;
            Ok(RobotSpec::Planar(PlanarArm {
                l1: v.positive(&f("l1_m"), p.l1_m)?,
                l2: v.positive(&f("l2_m"), p.l2_m)?,
                m1: v.positive(&f("m1_kg"), p.m1_kg)?,
                m2: v.positive(&f("m2_kg"), p.m2_kg)?,
                gravity: v.non_negative(&f("gravity_m_s2"), p.gravity_m_s2)?,
                limits: [limits[0], limits[1]],
            }))
        }
        other => v.fail("robot.model", format!("must be \"phantom-1.5a\" or \"planar-2link\" (got {other:?})")),
    }
}

fn delay(v: &Checker, field: &str, d: &RawDelay, file: &Path) -> Result<DelayProfile, ConfigError> {
    let f = |k: &str| format!("{field}.{k}");
    let forbid = |name: &str, present: bool| -> Result<(), ConfigError> {
        if present {
            v.fail(&f(name), format!("not used by kind {:?}", d.kind))
        } else {
            Ok(())
        }
    };
    let need = |name: &str, x: Option<f64>| -> Result<f64, ConfigError> {
        match x {
            Some(x) => Ok(x),
            None => v.fail(&f(name), format!("missing: required by kind {:?}", d.kind)),
        }
    };
    match d.kind.as_str() {
        "constant" => {
            forbid("amplitude_s", d.amplitude_s.is_some())?;
            forbid("omega_rad_s", d.omega_rad_s.is_some())?;
            forbid("file", d.file.is_some())?;
            Ok(DelayProfile::Constant { delay_s: v.non_negative(&f("delay_s"), need("delay_s", d.delay_s)?)? })
        }
        "sin-squared" | "cos-squared" => {
            forbid("delay_s", d.delay_s.is_some())?;
            forbid("file", d.file.is_some())?;
            let amplitude_s = v.non_negative(&f("amplitude_s"), need("amplitude_s", d.amplitude_s)?)?;
            let omega_rad_s = v.finite(&f("omega_rad_s"), need("omega_rad_s", d.omega_rad_s)?)?;
            Ok(if d.kind == "sin-squared" {
                DelayProfile::SinSquared { amplitude_s, omega_rad_s }
            } else {
                DelayProfile::CosSquared { amplitude_s, omega_rad_s }
            })
        }
        "trace" => {
            forbid("delay_s", d.delay_s.is_some())?;
            forbid("amplitude_s", d.amplitude_s.is_some())?;
            forbid("omega_rad_s", d.omega_rad_s.is_some())?;
            let Some(name) = &d.file else { return v.fail(&f("file"), "missing: required by kind \"trace\"") };
            let path = file.parent().unwrap_or(Path::new(".")).join(name);
            let text = match std::fs::read_to_string(&path) {
                Ok(t) => t,
                Err(e) => return v.fail(&f("file"), format!("cannot read {}: {e}", path.display())),
            };
            let points = parse_trace(&text).map_err(|reason| ConfigError {
                file: file.to_path_buf(),
                field: f("file"),
                reason: format!("{}: {reason}", path.display()),
            })?;
            Trace::new(points)
                .map(DelayProfile::Trace)
                .or_else(|e| v.fail(&f("file"), format!("{}: {e}", path.display())))
        }
        other => v.fail(
            &f("kind"),
            format!("must be \"constant\", \"sin-squared\", \"cos-squared\" or \"trace\" (got {other:?})"),
        ),
    }
}

/// A trace CSV: optional header line, then `t_s,delay_s` rows; `#` starts a comment.
pub fn parse_trace(text: &str) -> Result<Vec<(f64, f64)>, String> {
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut cols = line.split(',').map(str::trim);
        let (a, b) = (cols.next().unwrap_or(""), cols.next().unwrap_or(""));
        match (a.parse::<f64>(), b.parse::<f64>(), cols.next()) {
            (Ok(t), Ok(d), None) => points.push((t, d)),
            _ if points.is_empty() && a.parse::<f64>().is_err() => {} // header
            _ => return Err(format!("line {}: expected `t_s,delay_s`, got {line:?}", i + 1)),
        }
    }
    Ok(points)
}

fn sines(
    v: &Checker,
    prefix: &str,
    amp_key: &str,
    inp: &RawInput,
    amp: &[f64],
    n: usize,
) -> Result<Vec<Sine>, ConfigError> {
    let amp = v.vector(&format!("{prefix}.{amp_key}"), amp, n)?;
    let omega = v.vector(&format!("{prefix}.omega_rad_s"), &inp.omega_rad_s, n)?;
    let phase = v.vector(&format!("{prefix}.phase_rad"), &inp.phase_rad, n)?;
    Ok((0..n).map(|i| Sine { amplitude: amp[i], omega_rad_s: omega[i], phase_rad: phase[i] }).collect())
}

fn side(v: &Checker, name: &str, s: &RawSide, n: usize) -> Result<SideSpec, ConfigError> {
    let f = |k: &str| format!("{name}.{k}");
    let initial_q_rad = v.vector(&f("initial_q_rad"), &s.initial_q_rad, n)?;
    let initial_qd_rad_s = v.vector(&f("initial_qd_rad_s"), &s.initial_qd_rad_s, n)?;
    let friction = Friction {
        viscous: v.non_negative(&f("friction.viscous_nms_per_rad"), s.friction.viscous_nms_per_rad)?,
        coulomb: v.non_negative(&f("friction.coulomb_nm"), s.friction.coulomb_nm)?,
        slope: v.positive(&f("friction.coulomb_slope_s_per_rad"), s.friction.coulomb_slope_s_per_rad)?,
    };
    let stops = match &s.stops {
        None => None,
        Some(st) => Some((
            v.positive(&f("stops.stiffness_nm_per_rad"), st.stiffness_nm_per_rad)?,
            v.non_negative(&f("stops.damping_nms_per_rad"), st.damping_nms_per_rad)?,
        )),
    };
    let impedance = match &s.impedance {
        None => None,
        Some(i) => Some(Impedance {
            mass_kg: v.non_negative(&f("impedance.mass_kg"), i.mass_kg)?,
            damping_ns_per_m: v.non_negative(&f("impedance.damping_ns_per_m"), i.damping_ns_per_m)?,
            stiffness_n_per_m: v.non_negative(&f("impedance.stiffness_n_per_m"), i.stiffness_n_per_m)?,
        }),
    };
    let input = match &s.input {
        None => InputSpec::None,
        Some(inp) => match inp.kind.as_str() {
            "none" => InputSpec::None,
            "intended-point" => {
                if impedance.is_none() {
                    return v.fail(&f("input.kind"), "\"intended-point\" needs an impedance (the hand that pulls)");
                }
                if inp.amplitude_nm.is_some() {
                    return v.fail(&f("input.amplitude_nm"), "not used by kind \"intended-point\" (use amplitude_m)");
                }
                let Some(a) = &inp.amplitude_m else {
                    return v.fail(&f("input.amplitude_m"), "missing: required by kind \"intended-point\"");
                };
                let w = sines(v, &f("input"), "amplitude_m", inp, a, 3)?;
                InputSpec::IntendedPoint([w[0], w[1], w[2]])
            }
            "joint-torque" => {
                if inp.amplitude_m.is_some() {
                    return v.fail(&f("input.amplitude_m"), "not used by kind \"joint-torque\" (use amplitude_nm)");
                }
                let Some(a) = &inp.amplitude_nm else {
                    return v.fail(&f("input.amplitude_nm"), "missing: required by kind \"joint-torque\"");
                };
                InputSpec::JointTorque(sines(v, &f("input"), "amplitude_nm", inp, a, n)?)
            }
            other => {
                return v.fail(
                    &f("input.kind"),
                    format!("must be \"none\", \"intended-point\" or \"joint-torque\" (got {other:?})"),
                )
            }
        },
    };
    let (payload, initial_phi_rad) = match &s.payload {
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
            if w.joint == 0 || w.joint > n {
                return v.fail(&f("wall.joint"), format!("must be a joint number in 1..={n} (got {})", w.joint));
            }
            Some(Wall {
                joint: w.joint - 1,
                position_rad: v.finite(&f("wall.position_rad"), w.position_rad)?,
                stiffness: v.positive(&f("wall.stiffness_nm_per_rad"), w.stiffness_nm_per_rad)?,
                damping: v.non_negative(&f("wall.damping_nms_per_rad"), w.damping_nms_per_rad)?,
            })
        }
    };
    Ok(SideSpec { initial_q_rad, initial_qd_rad_s, initial_phi_rad, friction, stops, impedance, input, payload, wall })
}

fn paper_gains(v: &Checker, name: &str, g: &RawPaperGains, dt: f64) -> Result<PaperGains, ConfigError> {
    let f = |k: &str| format!("{name}.{k}");
    let mut k3 = [0.0; 4];
    for (i, &x) in g.k3.iter().enumerate() {
        k3[i] = v.non_negative(&format!("{name}.k3[{i}]"), x)?;
    }
    let out = PaperGains {
        k1: v.positive(&f("k1"), g.k1)?,
        k2: v.positive(&f("k2"), g.k2)?,
        k3,
        p1: v.positive(&f("p1"), g.p1)?,
        p2: v.positive(&f("p2"), g.p2)?,
        eps: v.positive(&f("eps"), g.eps)?,
        psi11: v.positive(&f("psi11"), g.psi11)?,
        psi12: v.positive(&f("psi12"), g.psi12)?,
        psi21: v.positive(&f("psi21"), g.psi21)?,
        psi22: v.positive(&f("psi22"), g.psi22)?,
        w1_init: v.positive(&f("w1_init"), g.w1_init)?,
        w2_init: v.positive(&f("w2_init"), g.w2_init)?,
    };
    // The explicit Euler update w += dt (-psi w + ...) stays positive only if psi dt < 1.
    if out.psi11 * dt >= 1.0 {
        return v.fail(&f("psi11"), format!("psi11 * dt must be < 1 to keep w1 > 0 (got {} * {dt})", out.psi11));
    }
    if out.psi21 * dt >= 1.0 {
        return v.fail(&f("psi21"), format!("psi21 * dt must be < 1 to keep w2 > 0 (got {} * {dt})", out.psi21));
    }
    Ok(out)
}
