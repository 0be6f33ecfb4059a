//! `teleop-rt`: what a real-time process (`master`, `slave`, `delay-proxy`) needs and the
//! simulation does not: the monotonic clock and the fixed-rate loop with absolute deadlines
//! ([`timing`]), the lateness histogram, real-time settings and the CPU meter ([`settings`]),
//! signal handling and logging set-up, the flags every real-time executable shares
//! ([`RuntimeArgs`]), and kernel receive timestamps for UDP sockets ([`rxstamp`]).

pub mod rxstamp;
pub mod settings;
pub mod timing;
pub mod udp;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::SystemTime;

pub use settings::{CpuMeter, CpuUsage, RtError, RtMode, RtStatus};
pub use timing::{Clock, FixedRate, Histogram, LatencySummary, MonotonicClock, TickSlot};

/// The flags shared by `master`, `slave` and `delay-proxy` (flattened into each one's options).
#[derive(Debug, Clone, clap::Args)]
pub struct RuntimeArgs {
    /// Real-time settings for the time-keeping thread: SCHED_FIFO, mlockall, CPU affinity and
    /// /dev/cpu_dma_latency.
    #[arg(long, value_enum, default_value_t = RtMode::Try)]
    pub rt: RtMode,
    /// SCHED_FIFO priority (1..=99). Default: 80 for the nodes, 85 for the proxy (a release is
    /// short and must not wait for a node's spin).
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub rt_priority: Option<i32>,
    /// Pin the time-keeping thread to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Spin for this long before each deadline (us); the rest of the wait sleeps. Default: 100
    /// for the nodes, 40 for the proxy.
    #[arg(long)]
    pub spin_us: Option<u64>,
    /// When the time-keeping thread runs without SCHED_FIFO (refused, or --rt off), ask the
    /// kernel's fair scheduler for this time slice (us): on Linux 6.12 and later a thread with a
    /// shorter slice than the running one preempts it on waking, so the tick does not wait out
    /// another thread's slice of milliseconds. Needs no privilege. 0 leaves the kernel's
    /// default. Range 100..=100000.
    #[arg(long, default_value_t = 100)]
    pub fair_slice_us: u64,
    /// Start the session clock at this wall-clock time (ms since the Unix epoch), so that the
    /// master, the slave and the proxy share t = 0. Default: start at once.
    #[arg(long)]
    pub start_at_unix_ms: Option<u64>,
    /// Log filter, in `RUST_LOG` syntax (e.g. `info`, `warn`, `teleop_node=debug`). Default:
    /// `RUST_LOG`, else `info`.
    #[arg(long, value_name = "FILTER")]
    pub log: Option<String>,
    /// Log line format on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// Per-executable defaults for the optional [`RuntimeArgs`].
#[derive(Debug, Clone, Copy)]
pub struct RuntimeDefaults {
    pub rt_priority: i32,
    pub spin_us: u64,
}

/// [`RuntimeArgs`], checked and with defaults filled in.
#[derive(Debug, Clone, PartialEq)]
pub struct Runtime {
    pub rt: RtMode,
    pub rt_priority: i32,
    pub cpu: Option<usize>,
    pub spin_us: u64,
    /// The fair-class slice to ask for without SCHED_FIFO (ns); 0: the kernel's default.
    pub fair_slice_ns: u64,
    pub start_at: Option<SystemTime>,
}

/// A runtime flag is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RuntimeArgsError {
    #[error("--cpu {cpu}: this machine has CPUs 0..={last}")]
    NoSuchCpu { cpu: usize, last: usize },
    #[error("--spin-us {0}: must be at most 10000 (10 ms)")]
    SpinTooLong(u64),
    #[error("--fair-slice-us {0}: must be 0 (the kernel's default) or 100..=100000 (the range the kernel accepts)")]
    FairSlice(u64),
}

impl RuntimeArgs {
    /// Check the flags and fill in `defaults`.
    pub fn resolve(&self, defaults: RuntimeDefaults) -> Result<Runtime, RuntimeArgsError> {
        if let Some(cpu) = self.cpu {
            let n = std::thread::available_parallelism().map_or(1, |n| n.get());
            if cpu >= n {
                return Err(RuntimeArgsError::NoSuchCpu { cpu, last: n - 1 });
            }
        }
        let spin_us = self.spin_us.unwrap_or(defaults.spin_us);
        if spin_us > 10_000 {
            return Err(RuntimeArgsError::SpinTooLong(spin_us));
        }
        if self.fair_slice_us != 0 && !(100..=100_000).contains(&self.fair_slice_us) {
            return Err(RuntimeArgsError::FairSlice(self.fair_slice_us));
        }
        Ok(Runtime {
            rt: self.rt,
            rt_priority: self.rt_priority.unwrap_or(defaults.rt_priority),
            cpu: self.cpu,
            spin_us,
            fair_slice_ns: self.fair_slice_us * 1000,
            start_at: self.start_at_unix_ms.map(timing::unix_ms),
        })
    }

    /// Install the log subscriber on stderr (once per process).
    pub fn init_logging(&self) {
        init_logging(self.log.as_deref(), self.log_format);
    }
}

/// Log to stderr with a filter (`filter`, else `RUST_LOG`, else `info`).
pub fn init_logging(filter: Option<&str>, format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = match filter {
        Some(f) => EnvFilter::try_new(f).unwrap_or_else(|_| EnvFilter::new("info")),
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
    };
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    // A second initialisation in one process (tests) is not an error worth reporting.
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

/// A flag set by SIGINT or SIGTERM.
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    Ok(stop)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        runtime: RuntimeArgs,
    }

    const NODE: RuntimeDefaults = RuntimeDefaults { rt_priority: 80, spin_us: 100 };

    #[test]
    fn defaults_fill_in_and_flags_override() {
        let r = Cli::parse_from(["x"]).runtime.resolve(NODE).unwrap();
        assert_eq!((r.rt, r.rt_priority, r.spin_us, r.cpu, r.start_at), (RtMode::Try, 80, 100, None, None));
        let r = Cli::parse_from([
            "x",
            "--rt",
            "off",
            "--rt-priority",
            "90",
            "--spin-us",
            "7",
            "--start-at-unix-ms",
            "1000",
        ])
        .runtime
        .resolve(NODE)
        .unwrap();
        assert_eq!((r.rt, r.rt_priority, r.spin_us), (RtMode::Off, 90, 7));
        assert_eq!(r.start_at, Some(timing::unix_ms(1000)));
        assert_eq!(Cli::parse_from(["x"]).runtime.resolve(NODE).unwrap().fair_slice_ns, 100_000);
        let r = Cli::parse_from(["x", "--fair-slice-us", "0"]).runtime.resolve(NODE).unwrap();
        assert_eq!(r.fair_slice_ns, 0, "0 keeps the kernel's slice");
    }

    #[test]
    fn bad_values_are_refused() {
        assert!(Cli::try_parse_from(["x", "--rt", "sometimes"]).is_err());
        assert!(Cli::try_parse_from(["x", "--rt-priority", "0"]).is_err());
        let many = Cli::parse_from(["x", "--cpu", "100000"]).runtime.resolve(NODE);
        assert!(matches!(many, Err(RuntimeArgsError::NoSuchCpu { cpu: 100000, .. })), "{many:?}");
        let spin = Cli::parse_from(["x", "--spin-us", "20000"]).runtime.resolve(NODE);
        assert_eq!(spin, Err(RuntimeArgsError::SpinTooLong(20000)));
        for us in [1, 99, 100_001] {
            let slice = Cli::parse_from(["x", "--fair-slice-us", &us.to_string()]).runtime.resolve(NODE);
            assert_eq!(slice, Err(RuntimeArgsError::FairSlice(us)));
        }
    }
}
