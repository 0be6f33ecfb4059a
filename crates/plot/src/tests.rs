//! End-to-end tests: synthetic run directories in the system temp dir.
//!
//! Set `TELEOP_PLOT_KEEP=1` to keep the directories (their paths are
//! printed) for looking at the figures.

use super::*;
use std::fmt::Write as _;
use std::sync::atomic::AtomicUsize;

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
/// Default master-to-slave lag of the synthetic runs, s.
const LAG: f64 = 0.3;
/// A figure with only its title encodes to about 25-35 kB; with subplots
/// (grid, labels, curves) it is 90 kB and up.
const MIN_FIGURE_BYTES: u64 = 60_000;

/// A fresh, empty directory, removed on drop unless `TELEOP_PLOT_KEEP` is set.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!(
            "teleop-plot-{name}-{}-{nanos}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::SeqCst)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn write(&self, file: &str, text: &str) {
        std::fs::write(self.0.join(file), text).unwrap();
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::env::var_os("TELEOP_PLOT_KEEP").is_some() {
            eprintln!("kept {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Which torque columns a synthetic run has.
#[derive(Clone, Copy)]
enum Torques {
    Both,
    MasterOnly,
    None,
}

/// `samples.csv` text for `n` joints over `secs` seconds at 2 ms ticks:
/// the slave follows the master `lag` seconds late, torques saturate at ±`tau`,
/// plus columns the plotter must ignore.
fn synthetic_csv(n: usize, secs: f64, tau: f64, lag: f64, torques: Torques) -> String {
    let mut header = vec!["t".to_string()];
    for k in 1..=n {
        header.push(format!("qm{k}"));
        header.push(format!("qs{k}"));
        header.push(format!("dqm{k}"));
        header.push(format!("em{k}"));
        match torques {
            Torques::Both => {
                header.push(format!("taum{k}"));
                header.push(format!("taus{k}"));
            }
            Torques::MasterOnly => header.push(format!("taum{k}")),
            Torques::None => {}
        }
    }
    header.push("phi".into());
    header.push("state".into());

    let mut out = header.join(",");
    out.push('\n');
    let ticks = (secs / 0.002).round() as usize;
    for i in 0..=ticks {
        let t = i as f64 * 0.002;
        let mut row = vec![t];
        for k in 1..=n {
            let w = 0.6 + 0.25 * k as f64;
            let amp = 0.5 / k as f64;
            let qm = amp * (w * t).sin();
            let td = (t - lag).max(0.0);
            let qs = amp * (1.0 - (-2.0 * t).exp()) * (w * td).sin();
            let u = 1.8 * tau * (1.3 * w * t + k as f64).sin() + 0.1 * tau * (40.0 * t).sin();
            row.extend([qm, qs, amp * w * (w * t).cos(), qm - qs]);
            match torques {
                Torques::Both => row.extend([u.clamp(-tau, tau), (-0.8 * u).clamp(-tau, tau)]),
                Torques::MasterOnly => row.push(u.clamp(-tau, tau)),
                Torques::None => {}
            }
        }
        row.push((0.5 * t).cos());
        row.push(f64::from(u8::from(t > 2.0)));
        let mut line = String::new();
        for (j, v) in row.iter().enumerate() {
            if j > 0 {
                line.push(',');
            }
            write!(line, "{v}").unwrap();
        }
        out.push_str(&line);
        out.push('\n');
    }
    out
}

fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(bytes.starts_with(PNG_SIGNATURE), "{} is not a PNG", path.display());
    assert!(bytes.len() as u64 >= MIN_FIGURE_BYTES, "{} is only {} bytes", path.display(), bytes.len());
}

#[test]
fn three_joints_both_sides_with_summary() {
    let dir = TempDir::new("n3");
    dir.write("samples.csv", &synthetic_csv(3, 10.0, 0.3, LAG, Torques::Both));
    dir.write("summary.json", r#"{"scenario":"free motion","controller":"adaptive-sat","tau_max_nm":0.3,"rms":[0.1]}"#);
    let written = plot_run(&dir.0).unwrap();
    assert_eq!(written, vec![dir.0.join(POSITIONS_PNG), dir.0.join(TORQUES_PNG)]);
    for p in &written {
        assert_png(p);
    }
}

#[test]
fn two_joints_master_torques_only_no_summary() {
    let dir = TempDir::new("n2");
    dir.write("samples.csv", &synthetic_csv(2, 4.0, 0.2, LAG, Torques::MasterOnly));
    let written = plot_run(&dir.0).unwrap();
    assert_eq!(written, vec![dir.0.join(POSITIONS_PNG), dir.0.join(TORQUES_PNG)]);
    for p in &written {
        assert_png(p);
    }
}

#[test]
fn positions_only_when_no_torques() {
    let dir = TempDir::new("notau");
    dir.write("samples.csv", &synthetic_csv(2, 2.0, 0.2, LAG, Torques::None));
    let written = plot_run(&dir.0).unwrap();
    assert_eq!(written, vec![dir.0.join(POSITIONS_PNG)]);
    assert_png(&written[0]);
    assert!(!dir.0.join(TORQUES_PNG).exists());
}

#[test]
fn torques_only_and_nan_gaps() {
    let dir = TempDir::new("tauonly");
    let mut csv = String::from("t,taus1,taus2\n");
    for i in 0..3000 {
        let t = f64::from(i) * 0.002;
        let a = if (1000..1100).contains(&i) {
            "NaN".to_string()
        } else {
            format!("{}", (0.5 * (3.0 * t).sin()).clamp(-0.2, 0.2))
        };
        writeln!(csv, "{t},{a},{}", 0.05 * t.cos()).unwrap();
    }
    dir.write("samples.csv", &csv);
    let written = plot_run(&dir.0).unwrap();
    assert_eq!(written, vec![dir.0.join(TORQUES_PNG)]);
    assert_png(&written[0]);
}

#[test]
fn malformed_csv_is_an_error_naming_the_line() {
    let dir = TempDir::new("bad");
    dir.write("samples.csv", "t,qm1,qs1\n0,0,0\n0.002,0.1,oops\n0.004,0,0\n");
    match plot_run(&dir.0) {
        Err(PlotError::MalformedCsv { line, ref reason, .. }) => {
            assert_eq!(line, 3);
            assert!(reason.contains("qs1") && reason.contains("oops"), "{reason}");
        }
        other => panic!("expected MalformedCsv, got {other:?}"),
    }
    dir.write("samples.csv", "t,qm1,qs1\n0,0,0\n0.002,0.1\n");
    let err = plot_run(&dir.0).unwrap_err();
    assert!(matches!(err, PlotError::MalformedCsv { line: 3, .. }), "{err:?}");
    assert!(err.to_string().contains(":3:"), "{err}");
    assert!(!dir.0.join(POSITIONS_PNG).exists());
}

#[test]
fn other_input_errors() {
    let dir = TempDir::new("errs");
    assert!(matches!(plot_run(&dir.0), Err(PlotError::Io { .. })));

    dir.write("samples.csv", "t,phi\n0,1\n0.002,2\n");
    assert!(matches!(plot_run(&dir.0), Err(PlotError::NothingToPlot(_))));

    dir.write("samples.csv", "t,qm1,qs1\n0,0,0\n");
    dir.write("summary.json", "{not json");
    assert!(matches!(plot_run(&dir.0), Err(PlotError::Summary { .. })));

    dir.write("summary.json", r#"{"tau_max_nm":"big","scenario":"a very long scenario name that goes on and on and on","controller":"and an equally long controller name, for the title"}"#);
    assert_eq!(plot_run(&dir.0).unwrap().len(), 1);

    dir.write("samples.csv", "t,qm40\n0,0\n");
    assert!(matches!(plot_run(&dir.0), Err(PlotError::TooManyJoints { joints: 40, .. })));
}

#[test]
fn comparison_of_two_controllers() {
    let a = TempDir::new("cmp-a");
    let b = TempDir::new("cmp-b");
    let out_dir = TempDir::new("cmp-out");
    a.write("samples.csv", &synthetic_csv(3, 6.0, 0.2, 0.1, Torques::Both));
    // A different run: shorter, two joints only.
    b.write("samples.csv", &synthetic_csv(2, 4.0, 0.2, LAG, Torques::MasterOnly));
    let out = out_dir.0.join("sub").join("sync_error.png");
    let written = plot_comparison(&[("proposed", &a.0), ("baseline P+d", &b.0)], &out).unwrap();
    assert_eq!(written, out);
    assert_png(&out);

    assert!(matches!(plot_comparison(&[], &out), Err(PlotError::NothingToPlot(_))));
    assert!(matches!(plot_comparison(&[("a", &a.0)], &out_dir.0.join("x.jpg")), Err(PlotError::NotPng(_))));
    b.write("samples.csv", "t,qm1,qs1\n0,0\n");
    assert!(matches!(plot_comparison(&[("a", &a.0), ("b", &b.0)], &out), Err(PlotError::MalformedCsv { line: 2, .. })));
}

#[test]
fn errors_are_send_sync_and_display() {
    fn check<T: Send + Sync + std::error::Error + 'static>() {}
    check::<PlotError>();
    let e = PlotError::MalformedCsv { path: PathBuf::from("run/samples.csv"), line: 7, reason: "bad".into() };
    assert_eq!(e.to_string(), "run/samples.csv:7: bad");
}
