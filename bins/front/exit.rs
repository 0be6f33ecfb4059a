//! The `main` skeleton every executable shares: parse the flags, run,
//! and map the outcome to the documented exit codes.
//!
//! Exit codes: 0 success; 1 a run or I/O failure; 2 bad usage, a bad scenario or sweep file, or
//! an unusable address or real-time setting; 3 (`teleop` only) gains whose conditions fail,
//! without `--allow-unproven-gains`.

use std::process::ExitCode;

use clap::{FromArgMatches, Parser};

/// A run or I/O failure.
pub const EXIT_FAILURE: u8 = 1;
/// Bad usage or configuration.
pub const EXIT_USAGE: u8 = 2;

/// An error with the exit code it maps to.
#[derive(Debug)]
pub struct Failure {
    pub code: u8,
    pub error: anyhow::Error,
}

impl Failure {
    /// Bad usage or configuration (exit 2).
    pub fn usage(e: impl Into<anyhow::Error>) -> Self {
        Failure { code: EXIT_USAGE, error: e.into() }
    }

    /// A failure with a given exit code.
    pub fn with_code(code: u8, e: impl Into<anyhow::Error>) -> Self {
        Failure { code, error: e.into() }
    }
}

impl<E: Into<anyhow::Error>> From<E> for Failure {
    /// Anything else is a run or I/O failure (exit 1).
    fn from(e: E) -> Self {
        Failure { code: EXIT_FAILURE, error: e.into() }
    }
}

/// Parse `A` (clap prints usage errors and exits 2 itself), run, print a failure as
/// `NAME: error: ...` on stderr and exit with its code.
pub fn main<A: Parser>(name: &str, run: impl FnOnce(A) -> Result<(), Failure>) -> ExitCode {
    main_with(name, A::command(), run)
}

/// [`main`] with the command line of `A` as `command` has it (values known only at run time,
/// such as the registered controllers' names, added to it).
pub fn main_with<A: FromArgMatches>(
    name: &str,
    command: clap::Command,
    run: impl FnOnce(A) -> Result<(), Failure>,
) -> ExitCode {
    let args = A::from_arg_matches(&command.get_matches()).unwrap_or_else(|e| e.exit());
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("{name}: error: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}
