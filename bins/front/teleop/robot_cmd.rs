//! `teleop robot FILE.urdf`: the chain a URDF describes, as the toolkit models it, to check a
//! robot file with. Without a state it lists the chain; with `--json` it prints the dynamics at
//! one state as one JSON object.

use std::fmt::Write as _;
use std::path::PathBuf;

use teleop_core::chain::{Chain, JointKind};
use teleop_core::math::Vector;
use teleop_scenario::urdf::{self, UrdfChain};
use teleop_scenario::with_chain;

use crate::Failure;

/// What `teleop robot` takes.
#[derive(clap::Args, Debug)]
pub struct RobotArgs {
    /// The URDF file.
    pub file: PathBuf,
    /// The chain's base link (default: the root link).
    #[arg(long, value_name = "LINK")]
    pub base: Option<String>,
    /// The chain's tip link (default: the one leaf link below the base).
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
    /// Joint positions, comma-separated, base to tip (rad or m; default zeros). `--q=-0.5,0.2`
    /// and `--q -0.5,0.2` both work.
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub q: Option<String>,
    /// Joint velocities (default zeros).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub qd: Option<String>,
    /// Joint torques or forces for the forward dynamics (default zeros).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub tau: Option<String>,
    /// Gravity along the base frame's -z (m/s^2).
    #[arg(long, default_value_t = 9.81)]
    pub gravity: f64,
    /// Print the dynamics at the state as one JSON object: joints, mass_matrix, gravity,
    /// coriolis, qdd (damping and friction off), tip_position and jacobian (6 x n, linear rows
    /// first, base frame, at the tip link's origin).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &RobotArgs) -> Result<(), Failure> {
    if !args.gravity.is_finite() {
        return Err(Failure::usage(anyhow::anyhow!("--gravity must be finite (got {})", args.gravity)));
    }
    let c = urdf::load(&args.file, args.base.as_deref(), args.tip.as_deref(), args.gravity).map_err(Failure::usage)?;
    let n = c.joints.len();
    let state = |flag: &str, v: &Option<String>| -> Result<Vec<f64>, Failure> {
        match v {
            None => Ok(vec![0.0; n]),
            Some(text) => parse_list(flag, text, n).map_err(|e| Failure::usage(anyhow::anyhow!(e))),
        }
    };
    let (q, qd, tau) = (state("--q", &args.q)?, state("--qd", &args.qd)?, state("--tau", &args.tau)?);
    if args.json {
        let v = with_chain!(&c.chain, ch => dynamics_json(&c, ch, &q, &qd, &tau));
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print!("{}", listing(&c));
    }
    Ok(())
}

/// `text` as `n` comma-separated finite numbers.
pub fn parse_list(flag: &str, text: &str, n: usize) -> Result<Vec<f64>, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != n {
        return Err(format!("{flag}: expected {n} values (one per joint), got {} in {text:?}", parts.len()));
    }
    parts
        .iter()
        .enumerate()
        .map(|(i, p)| match p.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(format!("{flag}: value {} ({p:?}) is not a finite number", i + 1)),
        })
        .collect()
}

fn dynamics_json<const N: usize>(
    c: &UrdfChain,
    ch: &Chain<N>,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
) -> serde_json::Value {
    let (q, qd, tau) =
        (Vector::<N>::from_column_slice(q), Vector::<N>::from_column_slice(qd), Vector::<N>::from_column_slice(tau));
    let m = ch.mass_matrix(&q);
    let j = ch.jacobian(&q);
    serde_json::json!({
        "joints": c.joint_names(),
        "mass_matrix": (0..N).map(|r| (0..N).map(|k| m[(r, k)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "gravity": ch.gravity_torque(&q).as_slice(),
        "coriolis": ch.coriolis_qd(&q, &qd).as_slice(),
        "qdd": ch.forward_dynamics(&q, &qd, &tau).as_slice(),
        "tip_position": ch.tip_position(&q).as_slice(),
        "jacobian": (0..6).map(|r| (0..N).map(|k| j[(r, k)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
    })
}

fn listing(c: &UrdfChain) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: robot {:?}, chain {:?} -> {:?}, {} moving joints",
        c.file.display(),
        c.robot,
        c.base,
        c.tip,
        c.joints.len()
    );
    let _ = writeln!(
        s,
        "{:>3}  {:<22} {:<10} {:<24} {:>21} {:>9} {:>9} {:>8} {:>8} {:>9}",
        "#", "joint", "kind", "axis (joint frame)", "limits", "effort", "velocity", "damping", "friction", "mass (kg)"
    );
    for (i, j) in c.joints.iter().enumerate() {
        let a = j.joint.axis;
        let [lo, hi] = j.joint.limits;
        let unit = if j.joint.kind == JointKind::Prismatic { "m" } else { "rad" };
        let limits = if lo.is_infinite() { "none".to_string() } else { format!("[{lo:.4}, {hi:.4}] {unit}") };
        let _ = writeln!(
            s,
            "{:>3}  {:<22} {:<10} {:<24} {:>21} {:>9.3} {:>9.3} {:>8.4} {:>8.4} {:>9.4}",
            i + 1,
            j.name,
            j.kind,
            format!("[{:.3}, {:.3}, {:.3}]", a.x, a.y, a.z),
            limits,
            j.joint.effort,
            j.joint.velocity,
            j.joint.damping,
            j.joint.friction,
            j.joint.body.mass
        );
    }
    if !c.fixed.is_empty() {
        let _ = writeln!(s, "fixed joints merged: {}", c.fixed.join(", "));
    }
    let _ =
        writeln!(s, "moving mass: {:.4} kg (the bodies the joints move, fixed attachments included)", c.moving_mass);
    for w in &c.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}
