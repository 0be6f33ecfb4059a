//! The parallel run: validate every point, check or start the output directory, run what is
//! missing on a rayon pool, append each finished row (a writer thread batches, writes and
//! fsyncs), and sort the table when the run is complete.

use std::collections::HashSet;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::manifest::{Manifest, MANIFEST_JSON};
use crate::point::{self, ConfigError, SamplesOut};
use crate::progress::{Progress, ProgressMode};
use crate::results::{self, Appender, Columns, Metrics, RESULTS_CSV};
use crate::spec::Sweep;
use crate::SweepError;

/// A deterministic share of the points: shard `index` of `count` (from 1) holds the ids `i` with
/// `i % count == index - 1`, so every shard gets a mix of the sweep (neighbouring points cost
/// about the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// `K/N` with `1 <= K <= N`.
    pub fn parse(s: &str) -> Result<Shard, SweepError> {
        let bad = || SweepError::Usage(format!("--shard {s:?}: expected K/N with 1 <= K <= N (e.g. 2/8)"));
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) =
            (k.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse::<usize>().map_err(|_| bad())?);
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The ids of this shard among `total` points.
    pub fn ids(self, total: usize) -> impl Iterator<Item = usize> {
        (self.index - 1..total).step_by(self.count)
    }
}

/// What a run is asked to do.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    /// Worker threads.
    pub jobs: usize,
    pub shard: Option<Shard>,
    /// Continue the sweep already in `out`.
    pub resume: bool,
    /// Point ids that also write `points/<id>/samples.csv` (beside the sweep file's `samples`).
    pub samples: Vec<usize>,
    pub progress: ProgressMode,
    /// Set (by a signal handler) to stop starting new points; finished rows stay.
    pub cancel: Arc<AtomicBool>,
}

impl RunOptions {
    pub fn new(out: impl Into<PathBuf>) -> RunOptions {
        RunOptions {
            out: out.into(),
            jobs: default_jobs(),
            shard: None,
            resume: false,
            samples: Vec::new(),
            progress: ProgressMode::Auto,
            cancel: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// The number of cores.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Points this directory holds when complete (the shard's share, or all).
    pub points: usize,
    /// Rows already there when the run started.
    pub already_done: usize,
    /// Points run now.
    pub ran: usize,
    /// Diverged rows in the table.
    pub diverged: usize,
    /// Stopped by the cancel flag before every point had a row.
    pub interrupted: bool,
    pub wall_s: f64,
    pub results: PathBuf,
    /// A trailing partial row (from a kill) cut off on resume, in bytes.
    pub dropped_partial_bytes: usize,
    /// Sum of the points' simulation and whole-point wall times, for the overhead figure.
    pub sim_wall_s: f64,
    pub point_wall_s: f64,
}

/// What the validation of every point found.
#[derive(Debug, Clone, Copy)]
pub struct Validated {
    pub joints: usize,
}

/// Build and validate every point's scenario (in parallel on the current rayon pool). The error
/// of the lowest failing point id names the axis, the value and the reason.
pub fn validate_points(sweep: &Sweep) -> Result<Validated, SweepError> {
    let check = |id: usize| -> Result<usize, SweepError> {
        point::validate(&sweep.scenario_text(id), &sweep.base_path, &sweep.registry)
            .map(|s| point::joints(&s))
            .map_err(|e| point_error(sweep, id, e))
    };
    let joints = check(0)?;
    let bad = (1..sweep.len()).into_par_iter().find_map_first(|id| match check(id) {
        Err(e) => Some(e),
        Ok(n) if n != joints => Some(SweepError::Point {
            file: sweep.file.clone(),
            id,
            values: sweep.describe(id),
            reason: format!(
                "the robot has {n} joints but point 0's has {joints}: all points need the same joint count"
            ),
        }),
        Ok(_) => None,
    });
    match bad {
        Some(e) => Err(e),
        None => Ok(Validated { joints }),
    }
}

/// A scenario error as the axis, value and reason when its field is an axis's.
fn point_error(sweep: &Sweep, id: usize, e: ConfigError) -> SweepError {
    let field = e.field.replace('[', ".").replace(']', "");
    let hit = sweep.axes.iter().zip(sweep.values(id)).find(|(a, _)| {
        let p = a.path.as_str().replace('"', "");
        p == field || field.starts_with(&format!("{p}.")) || p.starts_with(&format!("{field}."))
    });
    match hit {
        Some((a, v)) => SweepError::Axis {
            file: sweep.file.clone(),
            axis: a.path.to_string(),
            value: v.to_string(),
            reason: format!(
                "{} (field `{}` of point {id}, built from {})",
                e.reason,
                e.field,
                sweep.base_path.display()
            ),
        },
        None => SweepError::Point { file: sweep.file.clone(), id, values: sweep.describe(id), reason: e.to_string() },
    }
}

/// The table's columns for a sweep.
pub fn columns(sweep: &Sweep, joints: usize) -> Columns {
    let axis_cols: Vec<String> = sweep.axes.iter().filter(|a| !a.is_controller()).map(|a| a.column.clone()).collect();
    Columns::new(&axis_cols, joints)
}

struct Row {
    text: String,
    diverged: bool,
    sim_wall_s: f64,
    point_wall_s: f64,
}

/// Run a sweep (or its shard) into `opts.out`.
pub fn run(sweep: &Sweep, opts: &RunOptions) -> Result<RunReport, SweepError> {
    let started = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .thread_name(|i| format!("sweep-{i}"))
        .build()
        .map_err(|e| SweepError::Usage(format!("cannot start {} worker threads: {e}", opts.jobs)))?;
    let mut samples: Vec<usize> = sweep.samples.iter().chain(&opts.samples).copied().collect();
    samples.sort_unstable();
    samples.dedup();
    if let Some(&bad) = samples.iter().find(|&&id| id >= sweep.len()) {
        return Err(SweepError::Usage(format!(
            "--samples: point {bad} does not exist (the sweep has {} points)",
            sweep.len()
        )));
    }

    let validated = pool.install(|| validate_points(sweep))?;
    let cols = columns(sweep, validated.joints);
    let header = cols.header_line();
    let out = &opts.out;
    let results_path = out.join(RESULTS_CSV);
    let manifest = Manifest::new(sweep, opts.shard, validated.joints, &cols.names);
    prepare_dir(out, &results_path, &manifest, opts.resume)?;
    let recovered = results::recover(&results_path, &header)?;

    let ids = manifest.ids();
    let done: HashSet<usize> = recovered.done.iter().copied().collect();
    let todo: Vec<usize> = ids.iter().copied().filter(|id| !done.contains(id)).collect();
    let mut report = RunReport {
        points: ids.len(),
        already_done: ids.len() - todo.len(),
        ran: 0,
        diverged: recovered.diverged,
        interrupted: false,
        wall_s: 0.0,
        results: results_path.clone(),
        dropped_partial_bytes: recovered.dropped_partial_bytes,
        sim_wall_s: 0.0,
        point_wall_s: 0.0,
    };

    if !todo.is_empty() {
        let mut progress = Progress::new(opts.progress, todo.len(), report.already_done, recovered.diverged);
        let mut appender = Appender::open(&results_path)?;
        let (tx, rx) = mpsc::sync_channel::<Row>(1024);
        let cancel = opts.cancel.clone();
        let failed: Mutex<Option<SweepError>> = Mutex::new(None);
        let fail = |e: SweepError| {
            let mut f = failed.lock().unwrap_or_else(|p| p.into_inner());
            if f.is_none() {
                *f = Some(e);
            }
        };
        let stop_all = AtomicBool::new(false);

        let writer = std::thread::Builder::new()
            .name("sweep-writer".into())
            .spawn(move || -> (Result<(), SweepError>, usize, usize, f64, f64, Progress) {
                let (mut ran, mut diverged, mut sim, mut whole) = (0, 0, 0.0, 0.0);
                let mut status = Ok(());
                let mut batch = String::new();
                loop {
                    let first = match rx.recv_timeout(Duration::from_millis(500)) {
                        Ok(r) => r,
                        Err(mpsc::RecvTimeoutError::Timeout) => {
                            progress.tick();
                            continue;
                        }
                        Err(mpsc::RecvTimeoutError::Disconnected) => break,
                    };
                    batch.clear();
                    let mut rows = vec![first];
                    rows.extend(rx.try_iter());
                    for r in &rows {
                        batch.push_str(&r.text);
                    }
                    if status.is_ok() {
                        status = appender.append(&batch);
                        if status.is_err() {
                            continue;
                        }
                        for r in rows {
                            ran += 1;
                            diverged += r.diverged as usize;
                            sim += r.sim_wall_s;
                            whole += r.point_wall_s;
                            progress.point_done(r.diverged);
                        }
                    }
                }
                progress.finish();
                (status, ran, diverged, sim, whole, progress)
            })
            .map_err(|e| SweepError::Usage(format!("cannot start the writer thread: {e}")))?;

        let out_dir = out.clone();
        pool.install(|| {
            todo.par_iter().with_max_len(1).for_each_with(tx, |tx, &id| {
                if cancel.load(Ordering::Relaxed) || stop_all.load(Ordering::Relaxed) {
                    return;
                }
                let samples_dir =
                    samples.binary_search(&id).is_ok().then(|| out_dir.join("points").join(id.to_string()));
                match run_one(sweep, id, samples_dir.as_deref()) {
                    Ok(row) => {
                        if tx.send(row).is_err() {
                            stop_all.store(true, Ordering::Relaxed);
                        }
                    }
                    Err(e) => {
                        fail(e);
                        stop_all.store(true, Ordering::Relaxed);
                    }
                }
            });
        });
        let (status, ran, diverged, sim, whole, _progress) =
            writer.join().map_err(|_| SweepError::Usage("the results writer thread panicked".into()))?;
        status?;
        if let Some(e) = failed.into_inner().unwrap_or_else(|p| p.into_inner()) {
            return Err(e);
        }
        report.ran = ran;
        report.diverged += diverged;
        report.sim_wall_s = sim;
        report.point_wall_s = whole;
    }
    let complete = report.already_done + report.ran == report.points;
    report.interrupted = !complete;
    if complete {
        results::sort_in_place(&results_path)?;
    }
    report.wall_s = started.elapsed().as_secs_f64();
    Ok(report)
}

/// Create the directory and its manifest, or check that it holds this sweep (with `resume`).
fn prepare_dir(out: &Path, results_path: &Path, manifest: &Manifest, resume: bool) -> Result<(), SweepError> {
    let bad = |reason: String| SweepError::OutDir { dir: out.to_path_buf(), reason };
    if results_path.exists() {
        if !resume {
            return Err(bad(format!(
                "already holds a sweep ({RESULTS_CSV}): pass --resume to continue it, or choose another --out"
            )));
        }
        let old =
            Manifest::read(out).map_err(|e| bad(format!("has {RESULTS_CSV} but no usable {MANIFEST_JSON}: {e}")))?;
        if old.fingerprint != manifest.fingerprint {
            return Err(bad(format!(
                "holds another sweep ({:?}, fingerprint {}; this one is {:?}, {}): the sweep file or its base scenario changed; use another --out",
                old.name, old.fingerprint, manifest.name, manifest.fingerprint
            )));
        }
        if old.shard != manifest.shard {
            let show = |s: Option<Shard>| s.map_or("the whole sweep".to_string(), |s| format!("shard {s}"));
            return Err(bad(format!("holds {}, but this run is {}", show(old.shard), show(manifest.shard))));
        }
        return Ok(());
    }
    std::fs::create_dir_all(out).map_err(SweepError::io(out))?;
    manifest.write(out)
}

/// One point: build, run, judge, format.
fn run_one(sweep: &Sweep, id: usize, samples_dir: Option<&Path>) -> Result<Row, SweepError> {
    let started = Instant::now();
    let text = sweep.scenario_text(id);
    let scenario = point::validate(&text, &sweep.base_path, &sweep.registry).map_err(|e| point_error(sweep, id, e))?;
    let samples = samples_dir.map(|dir| SamplesOut { dir, scenario_text: &text });
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| point::run_point(&scenario, samples)));
    let (metrics, verdict) = match outcome {
        Ok(Ok(m)) => {
            let v = sweep.thresholds.verdict(&m);
            (m, v)
        }
        Ok(Err(e)) => {
            let dir = samples_dir.unwrap_or(Path::new("."));
            return Err(SweepError::Io { path: dir.to_path_buf(), source: e });
        }
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            let m = panicked_metrics(&scenario, &msg);
            (m, Some(format!("the simulation panicked: {msg}")))
        }
    };
    let cells: Vec<String> = sweep
        .axes
        .iter()
        .zip(sweep.values(id))
        .filter(|(a, _)| !a.is_controller())
        .map(|(_, v)| results::format_value(v))
        .collect();
    let point_wall_s = started.elapsed().as_secs_f64();
    Ok(Row {
        text: results::format_row(id, &cells, &metrics, verdict.as_deref(), point_wall_s),
        diverged: verdict.is_some(),
        sim_wall_s: metrics.sim_wall_s,
        point_wall_s,
    })
}

fn panicked_metrics(s: &point::Scenario, msg: &str) -> Metrics {
    let n = point::joints(s);
    let nan = vec![f64::NAN; n];
    Metrics {
        controller: s.controller.as_str().to_string(),
        gains_proven: false,
        theta_master: None,
        theta_slave: None,
        rms_sync_error_rad: nan.clone(),
        max_sync_error_rad: nan.clone(),
        rms_error_master_rad: nan.clone(),
        rms_error_slave_rad: nan.clone(),
        max_abs_torque_master_nm: nan.clone(),
        max_abs_torque_slave_nm: nan,
        saturated_fraction_master: f64::NAN,
        saturated_fraction_slave: f64::NAN,
        at_stops_fraction_master: f64::NAN,
        at_stops_fraction_slave: f64::NAN,
        ticks: 0,
        failure: Some(msg.to_string()),
        sim_wall_s: 0.0,
    }
}

/// A flag set by SIGINT or SIGTERM (a second one ends the process at once, exit code 130).
pub fn cancel_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone())?;
        signal_hook::flag::register(sig, flag.clone())?;
    }
    Ok(flag)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::ResultsTable;

    fn small_sweep(dir: &Path, body: &str) -> Sweep {
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
        let text = format!("name = \"t\"\nbase = {:?}\n[set]\nduration_s = 0.2\n{body}", base.display().to_string());
        let file = dir.join("t.toml");
        std::fs::write(&file, &text).unwrap();
        Sweep::load(&file).unwrap()
    }

    #[test]
    fn runs_resumes_and_refuses_another_sweep() {
        let tmp = tempfile::tempdir().unwrap();
        let sweep = small_sweep(
            tmp.path(),
            "[[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n\
             [[axis]]\npath = \"paper.master.k2\"\nvalues = [5.0, 10.0, 20.0]\n",
        );
        let out = tmp.path().join("out");
        let mut opts = RunOptions::new(&out);
        opts.progress = ProgressMode::Quiet;
        opts.jobs = 2;
        opts.shard = Some(Shard { index: 1, count: 2 });
        let r = run(&sweep, &opts).unwrap();
        assert_eq!((r.points, r.ran, r.interrupted), (3, 3, false));
        let t = ResultsTable::read(&out.join(RESULTS_CSV)).unwrap();
        assert_eq!(t.ids().unwrap(), [0, 2, 4]);
        assert_eq!(t.header[1], "paper.master.k2", "axis column, the controller axis has none");
        // Again with --resume: nothing to do. Without: refused.
        opts.resume = true;
        let r = run(&sweep, &opts).unwrap();
        assert_eq!((r.already_done, r.ran), (3, 0));
        opts.resume = false;
        assert!(matches!(run(&sweep, &opts), Err(SweepError::OutDir { .. })));
        // Another shard into the same directory is refused.
        opts.resume = true;
        opts.shard = Some(Shard { index: 2, count: 2 });
        let err = run(&sweep, &opts).unwrap_err().to_string();
        assert!(err.contains("holds shard 1/2, but this run is shard 2/2"), "{err}");
    }

    #[test]
    fn a_cancelled_run_keeps_its_rows_and_reports_the_interrupt() {
        let tmp = tempfile::tempdir().unwrap();
        let sweep = small_sweep(tmp.path(), "[[axis]]\npath = \"paper.master.k2\"\nvalues = [5.0, 10.0]\n");
        let mut opts = RunOptions::new(tmp.path().join("out"));
        opts.progress = ProgressMode::Quiet;
        opts.cancel.store(true, Ordering::Relaxed);
        let r = run(&sweep, &opts).unwrap();
        assert!(r.interrupted && r.ran == 0);
        opts.cancel.store(false, Ordering::Relaxed);
        opts.resume = true;
        let r = run(&sweep, &opts).unwrap();
        assert!(!r.interrupted && r.ran == 2);
    }

    #[test]
    fn a_bad_value_is_reported_by_the_lowest_point() {
        let tmp = tempfile::tempdir().unwrap();
        let sweep = small_sweep(tmp.path(), "[[axis]]\npath = \"paper.master.k2\"\nvalues = [5.0, -1.0, -2.0]\n");
        let err = validate_points(&sweep).unwrap_err().to_string();
        assert!(err.contains("axis `paper.master.k2`, value -1.0: must be > 0"), "{err}");
    }

    #[test]
    fn shards_partition_the_points() {
        let total = 23;
        let mut all: Vec<usize> = (1..=4).flat_map(|k| Shard { index: k, count: 4 }.ids(total)).collect();
        all.sort_unstable();
        assert_eq!(all, (0..total).collect::<Vec<_>>());
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        for bad in ["0/4", "5/4", "1/0", "x", "1/", "/3", "-1/3"] {
            assert!(matches!(Shard::parse(bad), Err(SweepError::Usage(_))), "{bad}");
        }
    }
}
