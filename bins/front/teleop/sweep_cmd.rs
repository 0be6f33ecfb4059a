//! `teleop sweep`: parameter sweeps (the `teleop-sweep` crate) from the command line.
//!
//! Exit codes: 0 done; 1 a run or I/O failure; 2 a bad sweep file, bad arguments or an output
//! directory that holds something else; 130 interrupted (SIGINT/SIGTERM) with every finished row
//! kept: run the same command with `--resume`.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::{Args, Subcommand, ValueEnum};
use teleop_sweep::progress::ProgressMode;
use teleop_sweep::runner::{cancel_on_signals, default_jobs, validate_points};
use teleop_sweep::table::DEFAULT_METRIC;
use teleop_sweep::{RunOptions, Shard, Sweep, SweepError};

use teleop_scenario::Registry;

use crate::Failure;

/// Run a sweep: `teleop sweep SWEEP.toml --out DIR`, or one of the actions below.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    action: Option<Action>,
    /// The sweep file (see configs/sweeps/).
    #[arg(required = true)]
    sweep: Option<PathBuf>,
    /// Output directory: results.csv, sweep.json, points/<id>/ for --samples.
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// Worker threads (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only shard K of N (1 <= K <= N): the points whose id % N == K - 1.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Continue the sweep already in --out: run only the points without a row.
    #[arg(long)]
    resume: bool,
    /// Also write samples.csv, summary.json and scenario.toml for these point ids.
    #[arg(long, value_delimiter = ',', value_name = "ID,...")]
    samples: Vec<usize>,
    /// Progress on stderr: a bar on a terminal, a log line every 5 s otherwise.
    #[arg(long, value_enum, default_value = "auto")]
    progress: ProgressArg,
}

#[derive(Subcommand, Debug)]
enum Action {
    /// Join the shards of one sweep (each run with --shard K/N) into one table.
    Merge {
        /// The shards' output directories.
        #[arg(required = true, num_args = 1..)]
        dirs: Vec<PathBuf>,
        /// Directory for the merged results.csv and sweep.json (new).
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw the metric against the swept axis (one line per controller), or a heat map for two axes.
    Plot {
        dir: PathBuf,
        /// A results.csv column, or a per-joint family (its worst joint), e.g. max_sync_error_rad.
        #[arg(long, default_value = DEFAULT_METRIC)]
        metric: String,
        /// PNG file (default DIR/sweep-<metric>.png).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print the best and the worst points.
    Table {
        dir: PathBuf,
        #[arg(long, default_value = DEFAULT_METRIC)]
        metric: String,
        /// How many of each.
        #[arg(long, default_value_t = 5)]
        top: usize,
    },
    /// Check a sweep file and list its axes and points without running anything; with --point,
    /// print that point's scenario file.
    Show {
        sweep: PathBuf,
        #[arg(long)]
        point: Option<usize>,
    },
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum ProgressArg {
    Auto,
    Bar,
    Log,
    Quiet,
}

fn failure(e: SweepError) -> Failure {
    Failure { code: if e.is_bad_input() { 2 } else { 1 }, error: e.into() }
}

fn usage(msg: String) -> Failure {
    Failure { code: 2, error: anyhow!(msg) }
}

pub fn run(args: SweepArgs, registry: &Registry) -> Result<(), Failure> {
    match args.action {
        Some(Action::Merge { dirs, out }) => {
            let r = teleop_sweep::merge::merge(&dirs, &out).map_err(failure)?;
            println!(
                "merged {} directories: {} points, {} diverged; results in {}",
                r.inputs,
                r.points,
                r.diverged,
                r.results.display()
            );
            Ok(())
        }
        Some(Action::Plot { dir, metric, out }) => {
            let f = teleop_sweep::plot::plot(&dir, &metric, out.as_deref()).map_err(failure)?;
            println!("wrote {}", f.display());
            Ok(())
        }
        Some(Action::Table { dir, metric, top }) => {
            print!("{}", teleop_sweep::table::render(&dir, &metric, top).map_err(failure)?);
            Ok(())
        }
        Some(Action::Show { sweep, point }) => show(&sweep, point, registry),
        None => {
            let (Some(sweep), Some(out)) = (args.sweep, args.out) else {
                return Err(usage("teleop sweep: give a sweep file and --out DIR".into()));
            };
            let sweep = Sweep::load_with(&sweep, registry).map_err(failure)?;
            let mut opts = RunOptions::new(out);
            opts.jobs = match args.jobs {
                Some(0) => return Err(usage("--jobs must be at least 1".into())),
                Some(n) => n,
                None => default_jobs(),
            };
            opts.shard = args.shard.as_deref().map(Shard::parse).transpose().map_err(failure)?;
            opts.resume = args.resume;
            opts.samples = args.samples;
            opts.progress = match args.progress {
                ProgressArg::Auto => ProgressMode::Auto,
                ProgressArg::Bar => ProgressMode::Bar,
                ProgressArg::Log => ProgressMode::Log,
                ProgressArg::Quiet => ProgressMode::Quiet,
            };
            opts.cancel = cancel_on_signals().map_err(|e| anyhow!("cannot install the signal handlers: {e}"))?;
            let r = teleop_sweep::run(&sweep, &opts).map_err(failure)?;
            if r.dropped_partial_bytes > 0 {
                eprintln!(
                    "teleop: note: dropped a partial last row ({} bytes) left by an interrupted run",
                    r.dropped_partial_bytes
                );
            }
            let shard = opts.shard.map_or(String::new(), |s| format!(" (shard {s})"));
            let resumed = if r.already_done > 0 {
                format!(", {} already done, {} run now", r.already_done, r.ran)
            } else {
                String::new()
            };
            let rate = if r.wall_s > 0.0 { r.ran as f64 / r.wall_s } else { 0.0 };
            println!(
                "sweep {}{shard}: {} points{resumed} in {:.2} s ({rate:.1} points/s with --jobs {}), {} diverged",
                sweep.name, r.points, r.wall_s, opts.jobs, r.diverged
            );
            if r.ran > 0 && r.sim_wall_s > 0.0 {
                println!(
                    "  per point: {:.2} ms simulation, {:.3} ms overhead ({:.2} % of the simulation)",
                    1e3 * r.sim_wall_s / r.ran as f64,
                    1e3 * (r.point_wall_s - r.sim_wall_s) / r.ran as f64,
                    100.0 * (r.point_wall_s - r.sim_wall_s) / r.sim_wall_s
                );
            }
            println!("  results in {}", r.results.display());
            if r.interrupted {
                return Err(Failure {
                    code: 130,
                    error: anyhow!(
                        "interrupted: {} of {} points have a row; run the same command with --resume to finish",
                        r.already_done + r.ran,
                        r.points
                    ),
                });
            }
            Ok(())
        }
    }
}

fn show(path: &std::path::Path, point: Option<usize>, registry: &Registry) -> Result<(), Failure> {
    let sweep = Sweep::load_with(path, registry).map_err(failure)?;
    if let Some(id) = point {
        if id >= sweep.len() {
            return Err(usage(format!(
                "--point {id}: the sweep has {} points (ids 0..{})",
                sweep.len(),
                sweep.len() - 1
            )));
        }
        let text = sweep.scenario_text(id);
        teleop_sweep::point::validate(&text, &sweep.base_path, registry)
            .map_err(|e| Failure { code: 2, error: e.into() })?;
        println!("# point {id} of sweep {:?}: {}", sweep.name, sweep.describe(id));
        print!("{text}");
        return Ok(());
    }
    validate_points(&sweep).map_err(failure)?;
    println!("sweep {:?}: {} points, base {}", sweep.name, sweep.len(), sweep.base_path.display());
    for (d, dim) in sweep.dims.iter().enumerate() {
        println!("  dimension {} ({} values):", d + 1, dim.len);
        for &a in &dim.axes {
            let axis = &sweep.axes[a];
            let vals: Vec<String> = axis.values.iter().map(|v| v.to_string()).collect();
            let shown = if vals.len() > 8 {
                format!("{}, ..., {}", vals[..4].join(", "), vals[vals.len() - 2..].join(", "))
            } else {
                vals.join(", ")
            };
            println!("    {} [{}] = {shown}", axis.path, axis.scale.as_str());
        }
    }
    println!("every point validates as a scenario");
    Ok(())
}
