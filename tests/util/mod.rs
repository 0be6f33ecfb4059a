//! Helpers of the black-box tests: run the executables, locate the shipped configs, build bad
//! configs by text substitution, read what a run wrote. The sub-modules: [`guard`] (who runs
//! alongside whom), [`proc`] (spawned real-time processes that never outlive a test),
//! [`summary`] (every `summary.json` key the tests read), [`samples`] (`samples.csv`) and
//! [`api`] (every use of the workspace's library APIs).

pub mod api;
pub mod attack;
pub mod guard;
pub mod proc;
pub mod samples;
pub mod summary;

// The proxy's attack and two-host tests.
pub mod figures;
pub mod launch;
pub mod netns;
pub mod proxy_counts;
pub mod relay;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

pub use guard::serial;
pub use proc::{
    session_time_s, spawn_proxy, start_direct, start_direct_with, start_in, Ports, Proc, Trio, TrioOptions, MASTER,
    PROXY,
};
pub use samples::Samples;
pub use summary::{Comparison, NodeSummary, ProxySummary, SimSummary};

/// The package root (the tests run the executables from here).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A shipped scenario file, by name without `.toml`.
pub fn config(name: &str) -> PathBuf {
    let p = root().join("configs").join(format!("{name}.toml"));
    assert!(p.is_file(), "{} missing", p.display());
    p
}

/// A path as a command-line argument (temp dirs and the checkout have UTF-8 paths).
pub fn path_str(p: &Path) -> String {
    p.to_str().expect("UTF-8 path").to_string()
}

/// `configs/comparison.toml` with every occurrence (at least one) of `from` replaced by `to`,
/// written as `file_name` into `dir`.
pub fn comparison_with(dir: &Path, file_name: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(config("comparison")).expect("read comparison.toml");
    assert!(text.contains(from), "pattern {from:?} not in configs/comparison.toml");
    let path = dir.join(file_name);
    std::fs::write(&path, text.replace(from, to)).expect("write scenario");
    path
}

/// True when `path` is a file that starts with the PNG signature.
pub fn is_png(path: &Path) -> bool {
    const SIG: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];
    std::fs::read(path).is_ok_and(|b| b.len() > SIG.len() && b[..8] == SIG)
}

/// The outcome of one run of an executable to its end.
#[derive(Debug)]
pub struct Run {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    /// Panic with both streams unless the exit code is `want`; no panic text in either stream.
    #[track_caller]
    pub fn expect_code(&self, want: i32) -> &Self {
        assert_eq!(
            self.code,
            Some(want),
            "exit code {:?}, expected {want}\n--- stdout\n{}\n--- stderr\n{}",
            self.code,
            self.stdout,
            self.stderr
        );
        self.no_panic();
        self
    }

    #[track_caller]
    pub fn no_panic(&self) -> &Self {
        for (name, text) in [("stdout", &self.stdout), ("stderr", &self.stderr)] {
            assert!(!text.contains("panicked"), "{name} shows a panic:\n{text}");
            assert!(!text.contains("RUST_BACKTRACE"), "{name} shows a panic:\n{text}");
        }
        self
    }
}

/// Run `cmd` to its end from the package root (stdin closed, no `RUST_BACKTRACE`).
pub fn run(cmd: &mut Command) -> Run {
    let out = cmd
        .current_dir(root())
        .env_remove("RUST_BACKTRACE")
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("spawn {:?}: {e}", cmd.get_program()));
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Run `teleop` with `args`, holding a [`guard::shared`] share of the cores meanwhile.
pub fn teleop<I, S>(args: I) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let _cores = guard::shared();
    run(Command::new(env!("CARGO_BIN_EXE_teleop")).args(args))
}

/// `teleop sim` of `scenario` for `duration` seconds into `out` (no plots); its summary.
pub fn simulate(scenario: &Path, duration: f64, out: &Path) -> SimSummary {
    simulate_at(scenario, duration, None, out)
}

/// [`simulate`] at `rate_hz` (`--rate-hz`) instead of the scenario's rate, if given.
pub fn simulate_at(scenario: &Path, duration: f64, rate_hz: Option<f64>, out: &Path) -> SimSummary {
    let mut args = vec!["sim".to_string(), path_str(scenario), "--duration".into(), duration.to_string()];
    if let Some(r) = rate_hz {
        args.extend(["--rate-hz".into(), r.to_string()]);
    }
    args.extend(["--no-plots".into(), "--out".into(), path_str(out)]);
    teleop(args).expect_code(0);
    let sim = SimSummary::of_run(out);
    if let Some(r) = rate_hz {
        assert_eq!(sim.rate_hz, r, "{}: the simulation ran at another rate", out.display());
    }
    sim
}
