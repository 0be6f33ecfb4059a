//! Helpers shared by the black-box tests: spawn the `teleop` executable, locate the shipped
//! configs, build bad configs by text substitution in a temp dir.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The outcome of one `teleop` invocation.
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

/// Run `teleop` with `args` from the package root.
pub fn teleop<I, S>(args: I) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let out: Output = Command::new(env!("CARGO_BIN_EXE_teleop"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("spawn teleop");
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// A shipped scenario file, by name without `.toml`.
pub fn config(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(format!("{name}.toml"));
    assert!(p.is_file(), "{} missing", p.display());
    p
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

/// Parse a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", path.display()))
}

/// Follow a dotted path (`a.b.c`) into a JSON value.
pub fn json_at<'a>(v: &'a serde_json::Value, dotted: &str) -> Option<&'a serde_json::Value> {
    dotted.split('.').try_fold(v, |v, k| v.get(k))
}
