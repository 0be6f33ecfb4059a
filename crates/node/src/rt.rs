//! Real-time settings for the tick thread: `SCHED_FIFO`, `mlockall` and CPU affinity. `try`
//! (the default) warns and goes on where not permitted; `enforce` fails with a clear message;
//! `off` does nothing.

use serde::Serialize;

/// How hard to insist on real-time settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RtMode {
    Enforce,
    Try,
    Off,
}

impl RtMode {
    pub fn parse(s: &str) -> Option<RtMode> {
        match s {
            "enforce" => Some(RtMode::Enforce),
            "try" => Some(RtMode::Try),
            "off" => Some(RtMode::Off),
            _ => None,
        }
    }
}

/// What was applied, for `summary.json`.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct RtStatus {
    pub sched_fifo: bool,
    pub priority: i32,
    pub mlockall: bool,
    pub cpu: Option<usize>,
    /// `/dev/cpu_dma_latency` held at 0 us for the run (no deep idle states: the PM QoS request
    /// cyclictest makes too), where permitted.
    pub cpu_dma_latency_zero: bool,
    /// One line per setting that could not be applied.
    pub warnings: Vec<String>,
}

/// A real-time setting was required (`--rt enforce`) and could not be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--rt enforce: {0} (run as root or grant CAP_SYS_NICE and CAP_IPC_LOCK, or use --rt try)")]
pub struct RtError(pub String);

/// The open PM QoS request; closing it ends the request, so it is kept for the process's life.
static DMA_LATENCY: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Ask the kernel to keep CPUs out of idle states with an exit latency above 0 us, as cyclictest
/// does: in a VM this avoids a hypervisor round trip on every wake-up. Not required by `enforce`.
fn hold_cpu_dma_latency_zero() -> bool {
    use std::io::Write;
    if DMA_LATENCY.get().is_some() {
        return true;
    }
    match std::fs::OpenOptions::new().write(true).open("/dev/cpu_dma_latency") {
        Ok(mut f) => f.write_all(&0i32.to_ne_bytes()).is_ok() && DMA_LATENCY.set(f).is_ok(),
        Err(_) => false,
    }
}

/// Apply the settings to the calling thread (and `mlockall` and the PM QoS request to the
/// process).
pub fn apply(mode: RtMode, priority: i32, cpu: Option<usize>) -> Result<RtStatus, RtError> {
    let mut status = RtStatus { priority, cpu: None, ..RtStatus::default() };
    if mode == RtMode::Off {
        return Ok(status);
    }
    status.cpu_dma_latency_zero = hold_cpu_dma_latency_zero();
    if !status.cpu_dma_latency_zero {
        status.warnings.push("cannot hold /dev/cpu_dma_latency at 0 (deep idle states stay allowed)".into());
    }
    let mut fail = |what: String| -> Result<(), RtError> {
        if mode == RtMode::Enforce {
            Err(RtError(what))
        } else {
            status.warnings.push(what);
            Ok(())
        }
    };
    // SAFETY: plain libc calls on the calling thread with valid, initialized arguments.
    unsafe {
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0 {
            status.mlockall = true;
        } else {
            fail(format!("mlockall failed: {}", std::io::Error::last_os_error()))?;
        }
        let param = libc::sched_param { sched_priority: priority };
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 {
            status.sched_fifo = true;
        } else {
            fail(format!("SCHED_FIFO priority {priority} refused: {}", std::io::Error::last_os_error()))?;
        }
        if let Some(c) = cpu {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(c, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                status.cpu = Some(c);
            } else {
                fail(format!("CPU affinity to core {c} refused: {}", std::io::Error::last_os_error()))?;
            }
        }
    }
    Ok(status)
}

/// Undo `SCHED_FIFO` on the calling thread (used after the loop, before writing files).
pub fn back_to_normal() {
    // SAFETY: as above.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
    }
}

/// CPU time (user + system) this process has used so far, in seconds.
pub fn process_cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct we pass; a zeroed rusage is a valid initial value.
    unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_SELF, &mut u) != 0 {
            return 0.0;
        }
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        tv(u.ru_utime) + tv(u.ru_stime)
    }
}

/// Wall and CPU time of a process from a starting point, for `summary.json`.
#[derive(Debug, Clone, Copy)]
pub struct CpuMeter {
    started: std::time::Instant,
    cpu_at_start: f64,
}

impl CpuMeter {
    pub fn start() -> Self {
        CpuMeter { started: std::time::Instant::now(), cpu_at_start: process_cpu_seconds() }
    }

    /// Insert `wall_time_s`, `cpu_time_s` and `cpu_share_of_one_core` (CPU over wall time).
    pub fn record(&self, m: &mut serde_json::Map<String, serde_json::Value>) {
        let wall = self.started.elapsed().as_secs_f64();
        let cpu = process_cpu_seconds() - self.cpu_at_start;
        m.insert("wall_time_s".into(), wall.into());
        m.insert("cpu_time_s".into(), cpu.into());
        m.insert("cpu_share_of_one_core".into(), (if wall > 0.0 { cpu / wall } else { 0.0 }).into());
    }
}
