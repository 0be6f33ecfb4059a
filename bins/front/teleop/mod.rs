//! `teleop`: the toolkit's command line, a thin clap layer over the library crates: the
//! simulation, comparisons, gain checks, sweeps, plots and reports, and the real-time processes
//! (`teleop master`, `teleop slave`, `teleop delay-proxy`, the same as the executables of those
//! names). [`main`] runs it with a controller registry: the toolkit's own in the `teleop`
//! executable, or one with more controllers in an executable built with them
//! (docs/ADD-A-CONTROLLER.md).
//!
//! Exit codes: 0 success; 1 a run or I/O failure; 2 bad usage or a bad scenario file; 3 gains
//! whose conditions the controller's check does not prove, without `--allow-unproven-gains`.

mod mcap_cmd;
mod robot_cmd;
mod sweep_cmd;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::builder::{PossibleValue, PossibleValuesParser};
use clap::{CommandFactory, Parser, Subcommand};
use teleop_node::cli::NodeArgs;
use teleop_node::NodeSummary;
use teleop_node::Reject;
use teleop_node::SideName;
use teleop_proxy::cli::ProxyArgs;
use teleop_proxy::{DirectionSummary, ProxySummary};
use teleop_record::{write_json, CsvWriter, SummaryError};
use teleop_scenario::{Registry, Scenario};
use teleop_sim::Summary;

use crate::Failure;

/// Exit code of gains whose conditions fail.
const EXIT_UNPROVEN: u8 = 3;

#[derive(Parser, Debug)]
#[command(
    name = "teleop",
    version,
    about = "Bilateral teleoperation under time-varying delays and actuator saturation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
#[allow(clippy::large_enum_variant)] // parsed once per process
enum Command {
    /// Run the deterministic in-process simulation of a scenario.
    /// Writes samples.csv, summary.json, positions.png and torques.png into --out.
    Sim {
        #[command(flatten)]
        run: RunArgs,
        /// Controller to run (default: the scenario's `controller`).
        #[arg(long)]
        controller: Option<String>,
        /// Also record the run as an MCAP file (the nodes' channel names; see README).
        #[arg(long, value_name = "FILE")]
        mcap: Option<PathBuf>,
    },
    /// Join the MCAP recordings of a networked run (DIR/master, DIR/slave, DIR/proxy) into one
    /// file on the shared session clock (default DIR/run.mcap).
    MergeMcap {
        dir: PathBuf,
        /// Output file (default: DIR/run.mcap).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print every gain condition with its numbers and the feasible theta interval.
    CheckGains {
        scenario: PathBuf,
        /// Controller whose conditions to check (default: every one the scenario has gains for).
        #[arg(long)]
        controller: Option<String>,
    },
    /// Draw PNG figures (positions, torques) for a run directory.
    Plot { dir: PathBuf },
    /// Print one table for a networked run directory (master/, slave/, proxy/, and sim/ if present).
    Report { dir: PathBuf },
    /// Run every controller on a scenario and print a side-by-side table.
    ///
    /// Runs every controller the scenario has gains for (a table named after it: [paper],
    /// [baseline], [pd], [wave], ...). Writes one directory per controller (paper/, baseline/,
    /// ...), comparison.json, comparison.txt and sync-error.png into --out.
    Compare {
        #[command(flatten)]
        run: RunArgs,
    },
    /// Run a parameter sweep in parallel (results.csv, --resume, --shard), or merge, plot, table.
    Sweep(sweep_cmd::SweepArgs),
    /// List the controllers this executable knows, with their scenario tables and columns.
    Controllers,
    /// Check a URDF: print the chain as the toolkit models it, or (--json) its dynamics at one
    /// state.
    Robot(robot_cmd::RobotArgs),
    /// The master side as a real-time process (the `master` executable).
    Master(NodeArgs),
    /// The slave side as a real-time process (the `slave` executable).
    Slave(NodeArgs),
    /// The delay proxy between the nodes (the `delay-proxy` executable).
    DelayProxy(ProxyArgs),
}

/// What `sim` and `compare` share.
#[derive(clap::Args, Debug)]
struct RunArgs {
    scenario: PathBuf,
    /// Override the scenario's duration (s).
    #[arg(long)]
    duration: Option<f64>,
    /// Override the scenario's rate (Hz), as the nodes' --rate-hz; the period must be a whole
    /// number of microseconds.
    #[arg(long)]
    rate_hz: Option<f64>,
    /// Output directory (created).
    #[arg(long)]
    out: PathBuf,
    /// Run even when the gain conditions are not satisfied.
    #[arg(long)]
    allow_unproven_gains: bool,
    /// Skip the PNG plots.
    #[arg(long)]
    no_plots: bool,
}

/// Run the `teleop` command line with the controllers of `registry`.
pub fn main(registry: Registry) -> ExitCode {
    let command = with_controllers(Cli::command(), &registry);
    crate::exit::main_with("teleop", command, |cli: Cli| run(cli.command, &registry))
}

/// The command line with `--controller`'s values and their help taken from `registry`.
fn with_controllers(command: clap::Command, registry: &Registry) -> clap::Command {
    let values: Vec<PossibleValue> = registry.entries().map(|e| PossibleValue::new(e.name()).help(e.about())).collect();
    let parser = PossibleValuesParser::new(values);
    let set = |c: clap::Command| c.mut_arg("controller", |a| a.value_parser(parser.clone()));
    command
        .mut_subcommand("sim", set)
        .mut_subcommand("check-gains", set)
        .mut_subcommand("master", set)
        .mut_subcommand("slave", set)
}

fn config_error(e: impl Into<anyhow::Error>) -> Failure {
    Failure::usage(e)
}

fn run(cmd: Command, registry: &Registry) -> Result<(), Failure> {
    match cmd {
        Command::Sim { run: args, controller, mcap } => {
            let s = load(&args.scenario, args.duration, args.rate_hz, registry)?;
            let name = controller.unwrap_or_else(|| s.controller.clone());
            s.require_controller(&name).map_err(config_error)?;
            let out = args.out.clone();
            let summary = sim_one(&s, &name, &out, &args, mcap.as_deref())?;
            print_run(&summary, &out);
            Ok(())
        }
        Command::CheckGains { scenario, controller } => {
            let s = load(&scenario, None, None, registry)?;
            let one = controller.is_some();
            let names = match controller {
                Some(c) => {
                    s.require_controller(&c).map_err(config_error)?;
                    vec![c]
                }
                None => s.controller_names().into_iter().map(String::from).collect(),
            };
            let mut all = true;
            for name in names {
                let r = s.check_gains(&name).map_err(config_error)?;
                println!("== {name} controller, scenario {} ==", s.name);
                print!("{r}");
                all &= r.proven();
            }
            if !one {
                print!("{}", absent_note(&s));
            }
            if all {
                Ok(())
            } else {
                Err(Failure::with_code(EXIT_UNPROVEN, anyhow::anyhow!("some gain conditions fail (see above)")))
            }
        }
        Command::Plot { dir } => {
            let files = teleop_plot::plot_run(&dir).with_context(|| format!("plotting {}", dir.display()))?;
            for f in files {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Report { dir } => {
            print!("{}", report(&dir)?);
            Ok(())
        }
        Command::Compare { run: args } => {
            let s = load(&args.scenario, args.duration, args.rate_hz, registry)?;
            let out = args.out.clone();
            let mut runs = Vec::new();
            for c in &s.controllers {
                runs.push((c.label(), c.name(), sim_one(&s, c.name(), &out.join(c.name()), &args, None)?));
            }
            let table = compare_table(&runs) + &absent_note(&s);
            print!("{table}");
            std::fs::write(out.join("comparison.txt"), &table)?;
            let comparison: teleop_sim::Comparison =
                runs.iter().map(|(_, name, summary)| (name.to_string(), summary.clone())).collect();
            write_json(&out.join("comparison.json"), &comparison)?;
            if !args.no_plots {
                let png = out.join("sync-error.png");
                let dirs: Vec<(String, PathBuf)> =
                    runs.iter().map(|(label, name, _)| (label.to_string(), out.join(name))).collect();
                let refs: Vec<(&str, &Path)> = dirs.iter().map(|(l, d)| (l.as_str(), d.as_path())).collect();
                teleop_plot::plot_comparison(&refs, &png).context("drawing the comparison plot")?;
                println!("wrote {}", png.display());
            }
            Ok(())
        }
        Command::Sweep(args) => sweep_cmd::run(args, registry),
        Command::MergeMcap { dir, out } => mcap_cmd::merge(&dir, out),
        Command::Controllers => {
            print!("{}", controllers(registry));
            Ok(())
        }
        Command::Robot(args) => robot_cmd::run(&args),
        Command::Master(args) => crate::node::run(SideName::Master, args, registry),
        Command::Slave(args) => crate::node::run(SideName::Slave, args, registry),
        Command::DelayProxy(args) => crate::proxy::run(args),
    }
}

/// `teleop controllers`: each registered controller, its scenario table and its own columns.
fn controllers(registry: &Registry) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    for e in registry.entries() {
        let _ = writeln!(t, "{:<12} {}", e.name(), e.about());
        let table = match e.default_table() {
            Some(_) => format!("[{}] (optional: without it, the controller's defaults)", e.name()),
            None => format!("[{}] (a scenario has the controller when it has this table)", e.name()),
        };
        let _ = writeln!(t, "{:<12} table {table}", "");
        for c in e.columns() {
            let _ = writeln!(t, "{:<12} column {}m / {}s ({}): {}", "", c.name, c.name, c.unit, c.about);
        }
    }
    t
}

fn load(path: &Path, duration: Option<f64>, rate_hz: Option<f64>, registry: &Registry) -> Result<Scenario, Failure> {
    let mut s = Scenario::load_with(path, registry).map_err(config_error)?;
    if let Some(d) = duration {
        s.set_duration(d).map_err(config_error)?;
    }
    if let Some(r) = rate_hz {
        s.set_rate_hz(r).map_err(config_error)?;
    }
    Ok(s)
}

/// Check gains, simulate (rows streamed to `samples.csv`), write `summary.json` and the plots
/// into `out`.
fn sim_one(s: &Scenario, name: &str, out: &Path, args: &RunArgs, mcap: Option<&Path>) -> Result<Summary, Failure> {
    s.require_builtin_plants().map_err(config_error)?;
    let controller = s.require_controller(name).map_err(config_error)?;
    let report = s.check_gains(name).map_err(config_error)?;
    if !report.proven() {
        let failures = report.failures().join("\n  ");
        if !args.allow_unproven_gains {
            return Err(Failure::with_code(
                EXIT_UNPROVEN,
                anyhow::anyhow!(
                    "{}: the {name} controller's gains are not proven stable:\n  {failures}\n(run `teleop check-gains {}` for all numbers, or pass --allow-unproven-gains)",
                    s.source.display(),
                    s.source.display()
                ),
            ));
        }
        eprintln!("teleop: warning: running with unproven gains:\n  {failures}");
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let samples = out.join("samples.csv");
    let mut csv = CsvWriter::create(&samples, &teleop_sim::header_for(s, controller))
        .with_context(|| format!("creating {}", samples.display()))?;
    let recording = match mcap {
        Some(path) => Some(mcap_cmd::open_sim(s, controller, path).map_err(Failure::usage)?),
        None => None,
    };
    let mut tee = mcap_cmd::Tee { csv: &mut csv, mcap: recording };
    let summary = teleop_sim::simulate_into(s, controller, &report, &mut tee)
        .with_context(|| format!("writing {}", samples.display()))?;
    let recording = tee.mcap.take();
    csv.finish().with_context(|| format!("writing {}", samples.display()))?;
    write_json(&out.join("summary.json"), &summary)?;
    if let Some((mut rec, _, _)) = recording {
        let json = std::fs::read(out.join("summary.json"))?;
        rec.attach("summary.json", "application/json", 0, &json);
        rec.finish().context("finishing the MCAP recording")?;
    }
    if !args.no_plots {
        teleop_plot::plot_run(out).with_context(|| format!("plotting {}", out.display()))?;
    }
    if let Some(f) = &summary.failure {
        return Err(anyhow::anyhow!("{f} (samples so far written to {})", out.display()).into());
    }
    Ok(summary)
}

/// One line naming the controllers a scenario has no gains for (empty when it has all).
fn absent_note(s: &Scenario) -> String {
    let absent: Vec<&str> = s.registry.names().into_iter().filter(|n| !s.has_controller(n)).collect();
    if absent.is_empty() {
        String::new()
    } else {
        format!(
            "not run: {} (scenario {} has no gains table for {}; docs/CONTROLLERS.md gives defaults for the PHANToM only)\n",
            absent.join(", "),
            s.name,
            if absent.len() == 1 { "it" } else { "them" }
        )
    }
}

fn fmt_vec(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.5}")).collect::<Vec<_>>().join(" ")
}

fn print_run(s: &Summary, out: &Path) {
    println!(
        "scenario {} | controller {} | {} ticks, {:.3} s simulated",
        s.scenario, s.controller, s.ticks, s.duration_s
    );
    println!("  RMS sync error (rad, 2nd half): {}", fmt_vec(&s.rms_sync_error_rad));
    println!("  max sync error (rad, 2nd half): {}", fmt_vec(&s.max_sync_error_rad));
    println!(
        "  RMS e_m / e_s (rad):            {} / {}",
        fmt_vec(&s.rms_error_master_rad),
        fmt_vec(&s.rms_error_slave_rad)
    );
    println!(
        "  max |tau| master / slave (Nm):  {} / {}   (tau_M = {})",
        fmt_vec(&s.max_abs_torque_nm.master),
        fmt_vec(&s.max_abs_torque_nm.slave),
        s.tau_max_nm
    );
    println!(
        "  saturated share master / slave: {:.4} / {:.4}",
        s.saturated_fraction.master, s.saturated_fraction.slave
    );
    if let Some(p) = &s.passivity {
        let least =
            |c: &teleop_sim::ChannelSummary| c.min_sent_minus_received_j.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "  wave channel E_recv (J) master / slave: {} / {}   least E_sent - E_recv {:.3e} / {:.3e} J",
            fmt_vec(&p.master.e_recv_j),
            fmt_vec(&p.slave.e_recv_j),
            least(&p.master),
            least(&p.slave)
        );
    }
    println!("  wall time {:.4} s, {:.0}x real time", s.wall_time_s, s.real_time_factor);
    println!("  output in {}", out.display());
}

/// The side-by-side table of `teleop compare`, one column per controller.
fn compare_table(runs: &[(&str, &str, Summary)]) -> String {
    use std::fmt::Write as _;
    let Some((_, _, first)) = runs.first() else { return String::new() };
    let mut t = String::new();
    let _ = writeln!(t, "scenario {} ({} s, second-half metrics)", first.scenario, first.duration_s);
    let _ = write!(t, "{:<34}", "metric");
    for (label, _, _) in runs {
        let _ = write!(t, " {:>14}", label);
    }
    let _ = writeln!(t);
    let row = |t: &mut String, name: String, value: &dyn Fn(&Summary) -> f64| {
        let _ = write!(t, "{name:<34}");
        for (_, _, s) in runs {
            let _ = write!(t, " {:>14.6}", value(s));
        }
        let _ = writeln!(t);
    };
    for i in 0..first.joints {
        row(&mut t, format!("RMS sync error joint {} (rad)", i + 1), &|s| s.rms_sync_error_rad[i]);
    }
    for i in 0..first.joints {
        row(&mut t, format!("max sync error joint {} (rad)", i + 1), &|s| s.max_sync_error_rad[i]);
    }
    for i in 0..first.joints {
        row(&mut t, format!("max |tau_m{}| (Nm)", i + 1), &|s| s.max_abs_torque_nm.master[i]);
    }
    for i in 0..first.joints {
        row(&mut t, format!("max |tau_s{}| (Nm)", i + 1), &|s| s.max_abs_torque_nm.slave[i]);
    }
    row(&mut t, "saturated share master".into(), &|s| s.saturated_fraction.master);
    row(&mut t, "saturated share slave".into(), &|s| s.saturated_fraction.slave);
    if runs.iter().any(|(_, _, s)| s.passivity.is_some()) {
        // Wave channel: the least margin E_sent - E_recv over the run (>= 0: passive); `-` for
        // the state controllers, which have no channel accounts.
        let _ = write!(t, "{:<34}", "wave: min E_sent - E_recv (J)");
        for (_, _, s) in runs {
            match &s.passivity {
                Some(p) => {
                    let m = p.master.min_sent_minus_received_j.iter().chain(&p.slave.min_sent_minus_received_j);
                    let _ = write!(t, " {:>14.3e}", m.copied().fold(f64::INFINITY, f64::min));
                }
                None => {
                    let _ = write!(t, " {:>14}", "-");
                }
            }
        }
        let _ = writeln!(t);
    }
    row(&mut t, "wall time (s)".into(), &|s| s.wall_time_s);
    t
}

/// A run directory's summary as [`report`] shows it.
enum Loaded<T> {
    /// Absent or unreadable: `-` in its cells.
    Missing,
    /// Present but not a summary of this kind and version: a one-line note.
    Bad(String),
    Read(T),
}

impl<T> Loaded<T> {
    fn get(&self) -> Option<&T> {
        match self {
            Loaded::Read(s) => Some(s),
            _ => None,
        }
    }

    fn is_missing(&self) -> bool {
        matches!(self, Loaded::Missing)
    }

    /// From a typed reader's result; `missing` tells the errors of an absent or unreadable file.
    fn of<E: std::fmt::Display>(read: Result<T, E>, missing: fn(&E) -> bool) -> Loaded<T> {
        match read {
            Ok(s) => Loaded::Read(s),
            Err(e) if missing(&e) => Loaded::Missing,
            Err(e) => Loaded::Bad(e.to_string()),
        }
    }
}

/// A number as the report prints it: whole numbers without decimals, others with four.
fn num(x: f64) -> String {
    if x.fract() == 0.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.4}")
    }
}

/// A per-joint vector, four decimals each.
fn nums(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(" ")
}

/// A row of the report: its name and how a summary's cell reads.
type Row<T> = (&'static str, fn(&T) -> String);

/// The summary table of a networked run (`scripts/run-local.sh`).
fn report(dir: &Path) -> Result<String, Failure> {
    use std::fmt::Write as _;
    let node = |side: &str| {
        let read = NodeSummary::read(&dir.join(side).join("summary.json"));
        Loaded::of(read, |e| matches!(e, SummaryError::Read { .. }))
    };
    let (master, slave) = (node("master"), node("slave"));
    let proxy =
        Loaded::of(ProxySummary::read(&dir.join("proxy/summary.json")), |e| matches!(e, SummaryError::Read { .. }));
    let sim = Loaded::of(Summary::read(&dir.join("sim/summary.json")), |e| matches!(e, SummaryError::Read { .. }));
    if master.is_missing() && slave.is_missing() {
        return Err(config_error(anyhow::anyhow!("{}: no master/summary.json or slave/summary.json", dir.display())));
    }
    let mut t = String::new();
    let _ = writeln!(t, "run {}", dir.display());
    let _ = writeln!(t, "{:<34} {:>26} {:>26}", "", "master", "slave");
    for side in [&master, &slave] {
        if let Loaded::Bad(note) = side {
            let _ = writeln!(t, "note: {note}");
        }
    }
    let cell = |s: &Loaded<NodeSummary>, f: fn(&NodeSummary) -> String| s.get().map_or("-".into(), f);
    let rows: [Row<NodeSummary>; 18] = [
        ("ticks", |s| s.tick.ticks.to_string()),
        ("overruns (deadlines skipped)", |s| s.tick.overruns.to_string()),
        ("tick lateness p50 (us)", |s| num(s.tick.tick_lateness_us.p50)),
        ("tick lateness p99 (us)", |s| num(s.tick.tick_lateness_us.p99)),
        ("tick lateness p99.9 (us)", |s| num(s.tick.tick_lateness_us.p999)),
        ("tick lateness max (us)", |s| num(s.tick.tick_lateness_us.max)),
        ("packets sent", |s| s.tick.packets.sent.to_string()),
        ("packets received", |s| s.tick.packets.received.to_string()),
        ("packets lost / duplicate", |s| format!("{} / {}", s.tick.packets.lost, s.tick.packets.duplicate)),
        ("packets handshake (not used)", |s| s.tick.packets.handshake.to_string()),
        ("peer sessions adopted", |s| s.tick.packets.peer_sessions_seen.to_string()),
        ("packets rejected", |s| s.tick.packets.rejected.to_string()),
        ("link authenticated", |s| if s.tick.packets.authenticated { "yes" } else { "no" }.into()),
        ("success rate, last 100 seq", |s| num(s.tick.success_rate_last_100)),
        ("link state at the end", |s| s.tick.final_link_state.as_str().into()),
        ("time in safe state (s)", |s| num(s.tick.link.states.safe.seconds)),
        ("RMS tracking error (rad)", |s| nums(s.tick.tracking_error.rms_rad())),
        ("max |tau| (Nm)", |s| nums(&s.tick.max_abs_torque_nm)),
    ];
    for (name, f) in rows {
        let _ = writeln!(t, "{name:<34} {:>26} {:>26}", cell(&master, f), cell(&slave, f));
    }
    // Every rejection reason, in the order of PROTOCOL.md's checks.
    for reason in Reject::ALL {
        let count = |s: &Loaded<NodeSummary>| {
            s.get().map_or("-".into(), |s| s.tick.packets.rejected_by_reason.get(reason).to_string())
        };
        let name = format!("  rejected: {}", reason.as_str());
        let _ = writeln!(t, "{name:<34} {:>26} {:>26}", count(&master), count(&slave));
    }
    let own = |s: &Loaded<NodeSummary>| {
        s.get().map_or("-".into(), |s| match &s.tick.own_state_implausible {
            None => "no".into(),
            Some(o) => format!(
                "{}{} = {} at {} s",
                o.field.as_str(),
                o.joint,
                o.value.map_or("non-finite".into(), num),
                num(o.t_s)
            ),
        })
    };
    let _ = writeln!(t, "{:<34} {:>26} {:>26}", "own state out of bounds (safe)", own(&master), own(&slave));
    let kernel = |s: &Loaded<NodeSummary>| {
        s.get().map_or("-".into(), |s| s.tick.packets.kernel_drops.map_or("-".into(), |d| d.to_string()))
    };
    let _ = writeln!(t, "{:<34} {:>26} {:>26}", "kernel drops (buffer full)", kernel(&master), kernel(&slave));
    // A wave run's channel accounts (J per joint; PROTOCOL.md, "Wave kinds"): what each side
    // sent, what the peer's datagrams claimed it sent (the credit), what it used, the reservoir.
    if [&master, &slave].iter().any(|s| s.get().is_some_and(|s| s.tick.wave_channel.is_some())) {
        type Wave = fn(&teleop_node::summary::WaveChannel) -> String;
        let wave_rows: [(&str, Wave); 5] = [
            ("wave: E_sent (J)", |w| nums(&w.e_sent_j)),
            ("wave: peer's E_sent claimed (J)", |w| nums(&w.peer_e_sent_j)),
            ("wave: E_recv used (J)", |w| nums(&w.e_recv_j)),
            ("wave: reservoir (J)", |w| nums(&w.reservoir_j)),
            ("wave: bound (sqrt W)", |w| w.wave_bound.map_or("none".into(), num)),
        ];
        for (name, f) in wave_rows {
            let cell =
                |s: &Loaded<NodeSummary>| s.get().and_then(|s| s.tick.wave_channel.as_ref()).map_or("-".into(), f);
            let _ = writeln!(t, "{name:<34} {:>26} {:>26}", cell(&master), cell(&slave));
        }
    }
    // An external plant's bridge (PLANT-BRIDGE.md, "Counters"): where it ran, how it answered.
    if [&master, &slave].iter().any(|s| s.get().is_some_and(|s| s.tick.plant.is_some())) {
        type Plant = fn(&teleop_node::PlantSummary) -> String;
        let plant_rows: [(&str, Plant); 6] = [
            ("plant: external at", |p| p.address.clone()),
            ("plant: commands / replies used", |p| format!("{} / {}", p.counters.commands_sent, p.counters.replies)),
            ("plant: missing / late", |p| format!("{} / {}", p.counters.missing, p.counters.late)),
            ("plant: losses / recoveries", |p| format!("{} / {}", p.counters.losses, p.counters.recoveries)),
            ("plant: round trip p50 / p99 (us)", |p| {
                format!("{} / {}", num(p.round_trip_us.p50), num(p.round_trip_us.p99))
            }),
            ("plant: bridge at the end", |p| p.final_phase.clone()),
        ];
        for (name, f) in plant_rows {
            let cell = |s: &Loaded<NodeSummary>| {
                s.get().map_or("-".into(), |s| s.tick.plant.as_ref().map_or("built-in".into(), f))
            };
            let _ = writeln!(t, "{name:<34} {:>26} {:>26}", cell(&master), cell(&slave));
        }
    }
    match &sim {
        Loaded::Read(s) => {
            let _ = writeln!(
                t,
                "{:<34} {:>26} {:>26}",
                "in-process sim RMS error (rad)",
                nums(&s.rms_error_master_rad),
                nums(&s.rms_error_slave_rad)
            );
        }
        Loaded::Bad(note) => {
            let _ = writeln!(t, "in-process sim: {note}");
        }
        Loaded::Missing => {}
    }
    match &proxy {
        Loaded::Read(p) => {
            let _ = writeln!(t, "{:<34} {:>26} {:>26}", "delay proxy", "master->slave", "slave->master");
            let prows: [Row<DirectionSummary>; 15] = [
                ("received", |d| d.received.to_string()),
                ("forwarded", |d| d.forwarded.to_string()),
                ("dropped by impairment", |d| d.dropped_by_impairment.to_string()),
                ("refused: source (not its node)", |d| d.refused_source.to_string()),
                ("refused: bad_tag", |d| d.bad_tag.to_string()),
                ("refused: unparsed_header", |d| d.unparsed_header.to_string()),
                ("mapped at arrival", |d| d.mapped_on_arrival.to_string()),
                ("  session in probation", |d| d.probation.to_string()),
                ("  session untracked", |d| d.untracked_session.to_string()),
                ("  implausible_timestamp", |d| d.implausible_timestamp.to_string()),
                ("send errors", |d| d.send_errors.to_string()),
                ("release error p50 (us)", |d| num(d.release_error_us.p50)),
                ("release error p99 (us)", |d| num(d.release_error_us.p99)),
                ("|applied - T(t)| p99 (us)", |d| num(d.applied_minus_profile_us.p99)),
                ("|applied - T(t)| max (us)", |d| num(d.applied_minus_profile_us.max)),
            ];
            for (name, f) in prows {
                let _ = writeln!(t, "{name:<34} {:>26} {:>26}", f(&p.master_to_slave), f(&p.slave_to_master));
            }
            let from = |a: std::net::SocketAddr| a.to_string();
            let _ = writeln!(
                t,
                "{:<34} {:>26} {:>26}",
                "takes datagrams only from",
                from(p.accept_master_from),
                from(p.accept_slave_from)
            );
            let tags = if p.verifies_tags { "yes (--key-file)" } else { "no" };
            let _ = writeln!(t, "{:<34} {:>26}", "proxy verifies tags", tags);
        }
        Loaded::Bad(note) => {
            let _ = writeln!(t, "delay proxy: {note}");
        }
        Loaded::Missing => {
            let _ = writeln!(t, "delay proxy: no summary (not used, or it died)");
        }
    }
    Ok(t)
}
