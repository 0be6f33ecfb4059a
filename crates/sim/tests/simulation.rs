//! The in-process simulation on the shipped scenarios: determinism, the output format, the
//! actuator bound, the summary metrics recomputed from the rows, and the paper's claims
//! (Section V) as regression tests.

use std::path::{Path, PathBuf};

use teleop_core::DelayProfile;
use teleop_record as output;
use teleop_scenario::Scenario;
use teleop_sim::{header_for, simulate, SimRun};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn load(name: &str) -> Scenario {
    let path = configs_dir().join(format!("{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn load_short(name: &str, duration_s: f64) -> Scenario {
    let mut s = load(name);
    s.set_duration(duration_s).unwrap();
    s
}

fn shipped_configs() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(configs_dir())
        .expect("configs dir")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 5, "expected at least 5 shipped scenarios, found {files:?}");
    files
}

/// Column access by name.
struct Table<'a> {
    run: &'a SimRun,
}

impl<'a> Table<'a> {
    fn new(run: &'a SimRun) -> Self {
        assert_eq!(run.rows.len() % run.header.len(), 0, "rows are not whole");
        Table { run }
    }

    fn col_index(&self, name: &str) -> usize {
        self.run.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name:?}"))
    }

    fn col(&self, name: &str) -> Vec<f64> {
        let j = self.col_index(name);
        self.run.rows.chunks(self.run.header.len()).map(|r| r[j]).collect()
    }

    fn rows(&self) -> usize {
        self.run.row_count()
    }
}

fn rms(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        0.0
    } else {
        (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt()
    }
}

fn max_abs(xs: &[f64]) -> f64 {
    xs.iter().fold(0.0, |m: f64, x| m.max(x.abs()))
}

fn max_of(xs: &[f64]) -> f64 {
    xs.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

fn assert_close(what: &str, a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (|diff| = {} > {tol})", (a - b).abs());
}

// ---------------------------------------------------------------------------------------------
// Determinism and output format.

#[test]
fn two_runs_are_bitwise_identical() {
    let s = load_short("comparison", 2.0);
    for kind in ["paper", "baseline"] {
        let a = simulate(&s, kind).expect("the scenario has the controller");
        let b = simulate(&s, kind).expect("the scenario has the controller");
        assert_eq!(a.header, b.header);
        assert_eq!(a.rows.len(), b.rows.len());
        assert_eq!(a.row_count(), 1000, "2 s at 2 ms");
        for (i, (x, y)) in a.rows.iter().zip(&b.rows).enumerate() {
            assert_eq!(
                x.to_bits(),
                y.to_bits(),
                "row {} column {}: {x} vs {y}",
                i / a.header.len(),
                a.header[i % a.header.len()]
            );
        }
        // Everything but the wall clock is the same.
        let (mut sa, mut sb) = (a.summary.clone(), b.summary.clone());
        sa.wall_time_s = 0.0;
        sb.wall_time_s = 0.0;
        sa.real_time_factor = 0.0;
        sb.real_time_factor = 0.0;
        assert_eq!(sa, sb);
    }
}

#[test]
fn write_csv_is_byte_identical_and_round_trips() {
    let s = load_short("comparison", 2.0);
    let run = simulate(&s, "paper").expect("the scenario has the controller");
    let dir = tempfile::tempdir().unwrap();
    let (p1, p2) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    output::write_csv(&p1, &run.header, &run.rows).unwrap();
    // A second, independent run written to another file.
    let again = simulate(&s, "paper").expect("the scenario has the controller");
    output::write_csv(&p2, &again.header, &again.rows).unwrap();
    let (b1, b2) = (std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    assert!(b1 == b2, "samples CSV differs between two runs");

    // The file is the header plus one line per row, and every value parses back to the same bits
    // (shortest round-trip decimal).
    let text = String::from_utf8(b1).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), run.header.join(","));
    let mut k = 0;
    for line in lines {
        let vals: Vec<f64> = line.split(',').map(|v| v.parse::<f64>().unwrap()).collect();
        assert_eq!(vals.len(), run.header.len(), "line {}", k + 2);
        for (j, v) in vals.iter().enumerate() {
            let want = run.rows[k * run.header.len() + j];
            assert_eq!(v.to_bits(), want.to_bits(), "row {k}, column {}: {v} vs {want}", run.header[j]);
        }
        k += 1;
    }
    assert_eq!(k, run.row_count());
}

#[test]
fn header_names_the_columns() {
    let comparison = load_short("comparison", 0.1);
    let h = header_for(&comparison, comparison.require_controller("paper").expect("paper"));
    let want: Vec<String> = std::iter::once("t".to_string())
        .chain(["qm", "qs", "taum", "taus", "em", "es"].iter().flat_map(|p| (1..=3).map(move |i| format!("{p}{i}"))))
        .collect();
    for w in &want {
        assert!(h.contains(w), "header(3) lacks {w:?}: {h:?}");
    }
    assert_eq!(h[0], "t", "time first");
    let mut sorted = h.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), h.len(), "duplicate column names in {h:?}");

    let planar = load("planar-free-motion");
    let h2 = header_for(&planar, planar.require_controller("paper").expect("paper"));
    for w in ["qm1", "qm2", "qs2", "taum2", "taus2", "em2", "es2"] {
        assert!(h2.contains(&w.to_string()), "header(2) lacks {w}");
    }
    for w in ["qm3", "qs3", "taum3", "taus3", "em3", "es3"] {
        assert!(!h2.contains(&w.to_string()), "header(2) has {w}");
    }
    // The run's header is the same function's.
    let run = simulate(&comparison, "paper").expect("the scenario has the controller");
    assert_eq!(run.header, h);
    // Every controller of a scenario writes the same columns (the paper's estimates are 0 for
    // the others), so runs line up column by column.
    for name in comparison.controller_names() {
        assert_eq!(header_for(&comparison, comparison.require_controller(name).expect("has it")), h, "{name}");
    }
}

// ---------------------------------------------------------------------------------------------
// The actuator bound and the metrics.

/// `|tau| <= tau_M` in every row of every shipped scenario (full duration, both controllers); no
/// run stops early and every value is finite.
#[test]
fn torque_never_exceeds_tau_max() {
    for path in shipped_configs() {
        let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let n = s.joints();
        for kind in ["paper", "baseline"] {
            let run = simulate(&s, kind).expect("the scenario has the controller");
            let what = format!("{} / {}", s.name, kind);
            assert_eq!(run.summary.failure, None, "{what}");
            assert_eq!(run.row_count() as u64, s.ticks(), "{what}: rows");
            assert!(run.rows.iter().all(|x| x.is_finite()), "{what}: non-finite value");
            let t = Table::new(&run);
            for side in ["taum", "taus"] {
                for i in 1..=n {
                    let col = t.col(&format!("{side}{i}"));
                    let worst = max_abs(&col);
                    assert!(worst <= s.tau_max_nm, "{what}: max |{side}{i}| = {worst} > tau_M = {}", s.tau_max_nm);
                }
            }
        }
    }
}

/// The summary's metrics, recomputed from the rows: RMS and max of `qm_i - qs_i`, `em_i`, `es_i`
/// over the second half of the rows; max `|tau|` per joint over all rows; share of rows with
/// `|tau_i| > 0.95 tau_M` on any joint; the q ranges.
#[test]
fn summary_matches_rows() {
    const TOL: f64 = 1e-12;
    // With the shipped tau_M = 0.2 the torques stay below 0.95 tau_M, so the saturated fraction
    // is 0 there; a run with tau_M = 0.1 saturates part of the time and checks the count itself.
    let mut saturating = 0;
    for (name, kind, tau_max) in [
        ("comparison", "paper", None),
        ("comparison", "baseline", None),
        ("planar-free-motion", "paper", None),
        ("comparison", "paper", Some(0.1)),
    ] {
        let mut s = load(name);
        if let Some(t) = tau_max {
            s.set_tau_max_nm(t);
        }
        let run = simulate(&s, kind).expect("the scenario has the controller");
        let sum = &run.summary;
        let t = Table::new(&run);
        let n = s.joints();
        let rows = t.rows();
        let what = format!("{name} / {} / tau_M {}", kind, s.tau_max_nm);
        assert_eq!(sum.joints, n);
        assert_eq!(sum.ticks, rows as u64);
        assert_close(&format!("{what}: duration"), sum.duration_s, rows as f64 * s.period_s(), 1e-9);
        assert_eq!(sum.controller, kind);
        assert_eq!(sum.scenario, s.name);
        assert_eq!(sum.tau_max_nm, s.tau_max_nm);

        let second = rows / 2..rows;
        for i in 1..=n {
            let qm = t.col(&format!("qm{i}"));
            let qs = t.col(&format!("qs{i}"));
            let sync: Vec<f64> = second.clone().map(|k| qm[k] - qs[k]).collect();
            assert_close(&format!("{what}: rms sync {i}"), sum.rms_sync_error_rad[i - 1], rms(&sync), TOL);
            assert_close(&format!("{what}: max sync {i}"), sum.max_sync_error_rad[i - 1], max_abs(&sync), TOL);
            let em = &t.col(&format!("em{i}"))[second.clone()];
            let es = &t.col(&format!("es{i}"))[second.clone()];
            assert_close(&format!("{what}: rms em {i}"), sum.rms_error_master_rad[i - 1], rms(em), TOL);
            assert_close(&format!("{what}: rms es {i}"), sum.rms_error_slave_rad[i - 1], rms(es), TOL);
            assert_close(&format!("{what}: max em {i}"), sum.max_error_master_rad[i - 1], max_abs(em), TOL);
            assert_close(&format!("{what}: max es {i}"), sum.max_error_slave_rad[i - 1], max_abs(es), TOL);
            let taum = t.col(&format!("taum{i}"));
            let taus = t.col(&format!("taus{i}"));
            assert_close(&format!("{what}: max taum {i}"), sum.max_abs_torque_nm.master[i - 1], max_abs(&taum), TOL);
            assert_close(&format!("{what}: max taus {i}"), sum.max_abs_torque_nm.slave[i - 1], max_abs(&taus), TOL);
            let range = |q: &[f64]| [q.iter().copied().fold(f64::INFINITY, f64::min), max_of(q)];
            assert_eq!(sum.q_range_rad.master[i - 1], range(&qm), "{what}: master q{i} range");
            assert_eq!(sum.q_range_rad.slave[i - 1], range(&qs), "{what}: slave q{i} range");
        }
        let threshold = 0.95 * s.tau_max_nm;
        for (side, reported) in [("taum", sum.saturated_fraction.master), ("taus", sum.saturated_fraction.slave)] {
            let cols: Vec<Vec<f64>> = (1..=n).map(|i| t.col(&format!("{side}{i}"))).collect();
            let saturated = (0..rows).filter(|&k| cols.iter().any(|c| c[k].abs() > threshold)).count();
            let frac = saturated as f64 / rows as f64;
            assert_close(&format!("{what}: saturated fraction {side}"), reported, frac, TOL);
            if tau_max.is_some() && frac > 0.0 && frac < 1.0 {
                saturating += 1;
            }
        }
    }
    assert!(saturating > 0, "the tau_M = 0.1 run never saturated: the saturated-fraction check tested nothing");
}

/// The delay columns are the scenario's profiles at each row's time, and time advances by dt.
#[test]
fn time_and_delay_columns() {
    let s = load_short("comparison", 2.0);
    let run = simulate(&s, "paper").expect("the scenario has the controller");
    let t = Table::new(&run);
    let time = t.col("t");
    let dm = t.col("delay_m_s");
    let ds = t.col("delay_s_s");
    for k in 0..t.rows() {
        assert_close("t", time[k], k as f64 * s.period_s(), 1e-12);
        // T_m = 0.6 sin^2 t, T_s = 0.4 cos^2 2t (MODEL.md section 6; configs/comparison.toml).
        assert_close("T_m", dm[k], 0.6 * time[k].sin().powi(2), 1e-12);
        assert_close("T_s", ds[k], 0.4 * (2.0 * time[k]).cos().powi(2), 1e-12);
    }
    // MODEL.md section 7: the first row is the initial state.
    for (i, (m, sl)) in [(0.0, 0.1), (0.0, 0.1), (0.0, -0.1)].iter().enumerate() {
        assert_eq!(t.col(&format!("qm{}", i + 1))[0], *m);
        assert_eq!(t.col(&format!("qs{}", i + 1))[0], *sl);
    }
}

// ---------------------------------------------------------------------------------------------
// The paper's claims (Section V), full 20 s runs.

/// With the payload, the paper's controller keeps a smaller RMS sync error than [34] on every
/// joint (MODEL.md section 7, "Expected shape").
#[test]
fn comparison_paper_beats_baseline_on_every_joint() {
    let s = load("comparison");
    let p = simulate(&s, "paper").expect("the scenario has the controller").summary;
    let b = simulate(&s, "baseline").expect("the scenario has the controller").summary;
    for i in 0..3 {
        assert!(
            p.rms_sync_error_rad[i] < b.rms_sync_error_rad[i],
            "joint {}: paper {} !< baseline {}",
            i + 1,
            p.rms_sync_error_rad[i],
            b.rms_sync_error_rad[i]
        );
    }
}

/// Fig. 4 vs Fig. 3: the wall at q1 = 0.1 stops the slave (within 0.02 rad of penetration), the
/// slave goes past 0.2 rad without it, and the master is pushed back by the wall.
#[test]
fn obstacle_stops_slave_and_pushes_master_back() {
    let obstacle = simulate(&load("obstacle"), "paper").expect("the scenario has the controller");
    let free = simulate(&load("free-motion"), "paper").expect("the scenario has the controller");
    let (to, tf) = (Table::new(&obstacle), Table::new(&free));
    let slave_obstacle = max_of(&to.col("qs1"));
    let slave_free = max_of(&tf.col("qs1"));
    let master_obstacle = max_of(&to.col("qm1"));
    let master_free = max_of(&tf.col("qm1"));
    assert!(slave_obstacle < 0.1 + 0.02, "obstacle: slave max q1 = {slave_obstacle}");
    assert!(slave_free > 0.2, "free-motion: slave max q1 = {slave_free}");
    assert!(master_obstacle < master_free, "master max q1: obstacle {master_obstacle} !< free-motion {master_free}");
    // The summary's range says the same.
    assert_eq!(obstacle.summary.q_range_rad.slave[0][1], slave_obstacle);
}

/// [34] tracks well without the payload: its RMS sync error on joint 2 is at least 3x smaller
/// than with it.
#[test]
fn baseline_suffers_from_the_payload() {
    let with = simulate(&load("comparison"), "baseline").expect("the scenario has the controller").summary;
    let without = simulate(&load("comparison-nopayload"), "baseline").expect("the scenario has the controller").summary;
    let (a, b) = (with.rms_sync_error_rad[1], without.rms_sync_error_rad[1]);
    assert!(3.0 * b <= a, "joint 2 RMS sync: without payload {b}, with payload {a} (ratio {})", a / b);
}

/// The planar arm runs with 2 joints and tracks (RMS sync error < 0.1 rad on each joint).
#[test]
fn planar_runs_with_two_joints() {
    let s = load("planar-free-motion");
    assert_eq!(s.joints(), 2);
    let run = simulate(&s, "paper").expect("the scenario has the controller");
    assert_eq!(run.header, header_for(&s, s.require_controller("paper").expect("paper")));
    assert_eq!(run.header.len(), 1 + 10 * 2 + 1 + 4 + 2);
    assert_eq!(run.summary.joints, 2);
    assert_eq!(run.summary.failure, None);
    assert_eq!(run.summary.rms_sync_error_rad.len(), 2);
    for (i, e) in run.summary.rms_sync_error_rad.iter().enumerate() {
        assert!(e.is_finite() && *e < 0.1, "joint {}: RMS sync error {e}", i + 1);
    }
    assert!(run.summary.max_sync_error_rad.iter().all(|e| e.is_finite()));
}

/// Sanity: without delays both controllers synchronize better than with the paper's delays, on
/// every joint, in `free-motion` (the hand-driven scenario of Fig. 3).
///
/// (`comparison` is not used here: its 0.6 Nm joint-3 input drives the arms into the joint stops
/// when the delays are short, so its RMS sync error is not monotonic in the delay.)
#[test]
fn zero_delay_tracks_better_than_paper_delays() {
    let delayed = load("free-motion");
    let mut undelayed = delayed.clone();
    undelayed.delay_master_to_slave = DelayProfile::Constant { delay_s: 0.0 };
    undelayed.delay_slave_to_master = DelayProfile::Constant { delay_s: 0.0 };
    for kind in ["paper", "baseline"] {
        let d = simulate(&delayed, kind).expect("the scenario has the controller").summary;
        let z = simulate(&undelayed, kind).expect("the scenario has the controller").summary;
        assert_eq!(z.failure, None);
        for i in 0..3 {
            assert!(
                z.rms_sync_error_rad[i] < d.rms_sync_error_rad[i],
                "{}: joint {}: zero delay {} !< paper delays {}",
                kind,
                i + 1,
                z.rms_sync_error_rad[i],
                d.rms_sync_error_rad[i]
            );
        }
    }
}

/// The generic chain in the plant: `planar-free-motion` with its arm read from
/// `robots/planar-2link.urdf` instead of the hand-derived `PlanarArm` runs the same 20 s: every
/// joint position of both sides within 1e-9 rad at every tick, for the paper's controller and
/// [34] (whose nominal gravity is the model's too).
#[test]
fn the_planar_arm_from_its_urdf_runs_as_the_hand_derived_one() {
    let path = configs_dir().join("planar-free-motion.toml");
    let text = std::fs::read_to_string(&path).expect("reads");
    let start = text.find("[robot]").expect("a [robot] table");
    let end = text.find("[delays]").expect("a [delays] table");
    let urdf = configs_dir().join("../robots/planar-2link.urdf");
    let robot = format!("[robot]\nurdf = {:?}\n\n", urdf.to_str().expect("utf-8"));
    let dir = tempfile::tempdir().expect("temp dir");
    let generic_path = dir.path().join("planar-free-motion-urdf.toml");
    std::fs::write(&generic_path, format!("{}{robot}{}", &text[..start], &text[end..])).expect("writes");
    let hand = load("planar-free-motion");
    let generic = Scenario::load(&generic_path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(generic.joints(), 2);
    for controller in ["paper", "baseline"] {
        let a = simulate(&hand, controller).expect("runs");
        let b = simulate(&generic, controller).expect("runs");
        assert_eq!(a.header, b.header);
        assert_eq!(a.row_count(), b.row_count());
        let (ta, tb) = (Table::new(&a), Table::new(&b));
        let mut worst = 0.0f64;
        for col in ["qm1", "qm2", "qs1", "qs2"] {
            for (x, y) in ta.col(col).iter().zip(tb.col(col)) {
                worst = worst.max((x - y).abs());
            }
        }
        assert!(worst <= 1e-9, "{controller}: positions differ by up to {worst:e} rad");
        // Not trivially equal: the arm moved.
        assert!(max_abs(&ta.col("qs1")) > 0.05, "{controller}: the slave did not move");
        println!("{controller}: largest position difference {worst:e} rad over {} ticks", a.row_count());
    }
}
