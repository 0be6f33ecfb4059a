//! Real-time settings for the tick thread: `SCHED_FIFO`, `mlockall` and CPU affinity. `try`
//! (the default) warns and goes on where not permitted; `enforce` fails with a clear message;
//! `off` does nothing.

use serde::{Deserialize, Serialize};

/// How hard to insist on real-time settings (`--rt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RtMode {
    /// Fail with a clear message when a setting is refused.
    Enforce,
    /// Apply what is permitted and warn about the rest.
    Try,
    /// Change nothing.
    Off,
}

/// What was applied, for `summary.json`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct RtStatus {
    pub sched_fifo: bool,
    pub priority: i32,
    pub mlockall: bool,
    pub cpu: Option<usize>,
    /// `/dev/cpu_dma_latency` held at 0 us for the run (no deep idle states: the PM QoS request
    /// cyclictest makes too), where permitted.
    pub cpu_dma_latency_zero: bool,
    /// The fair scheduler's time slice of the thread (ns) when it runs without `SCHED_FIFO` and
    /// asked for one (`--fair-slice-us`), as the kernel reports it after the request.
    #[serde(default)]
    pub fair_slice_ns: Option<u64>,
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
/// process). A thread left without `SCHED_FIFO` (`off`, or refused under `try`) asks for a fair
/// slice of `fair_slice_ns` when that is not 0 ([`request_slice`]).
pub fn apply(mode: RtMode, priority: i32, cpu: Option<usize>, fair_slice_ns: u64) -> Result<RtStatus, RtError> {
    let mut status = apply_rt(mode, priority, cpu)?;
    if !status.sched_fifo && fair_slice_ns > 0 {
        if request_slice(fair_slice_ns) {
            status.fair_slice_ns = current_slice_ns();
        } else {
            status.warnings.push(format!(
                "fair-scheduler slice of {} us refused: {}",
                fair_slice_ns / 1000,
                std::io::Error::last_os_error()
            ));
        }
    }
    Ok(status)
}

fn apply_rt(mode: RtMode, priority: i32, cpu: Option<usize>) -> Result<RtStatus, RtError> {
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
    if lock_all_memory() {
        status.mlockall = true;
    } else {
        fail(format!("mlockall failed: {}", std::io::Error::last_os_error()))?;
    }
    if set_fifo(priority) {
        status.sched_fifo = true;
    } else {
        fail(format!("SCHED_FIFO priority {priority} refused: {}", std::io::Error::last_os_error()))?;
    }
    if let Some(c) = cpu {
        if pin_to_cpu(c) {
            status.cpu = Some(c);
        } else {
            fail(format!("CPU affinity to core {c} refused: {}", std::io::Error::last_os_error()))?;
        }
    }
    Ok(status)
}

/// Undo `SCHED_FIFO` on the calling thread (used after the loop, before writing files).
pub fn back_to_normal() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid, initialized sched_param that outlives the call; pid 0 is the
    // calling thread. The result is ignored: SCHED_OTHER is always permitted.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}

/// `SCHED_BATCH` for the calling thread: a helper thread that must never delay the tick (a
/// node's receiver thread). The scheduler then never lets it preempt a running thread on being
/// woken, so a stream of wake-ups (a flood of datagrams) cannot push a tick that shares its CPU
/// out of its time slice without `SCHED_FIFO`; it still gets its fair share of the CPU. False
/// when refused (never, on Linux: lowering is always permitted).
pub fn batch_priority() -> bool {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid, initialized sched_param that outlives the call; pid 0 is the
    // calling thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_BATCH, &param) == 0 }
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`; false when refused. [`apply`] calls it; a process
/// may call it earlier too, before its t = 0, so that the threads applying their settings after
/// t = 0 find the memory locked (locking it takes milliseconds).
pub fn lock_all_memory() -> bool {
    // SAFETY: mlockall takes only flags and touches no memory of ours.
    unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0 }
}

/// The kernel's `struct sched_attr` (its first version, `SCHED_ATTR_SIZE_VER0`, 48 bytes).
#[repr(C)]
#[derive(Default)]
struct SchedAttr {
    size: u32,
    sched_policy: u32,
    sched_flags: u64,
    sched_nice: i32,
    sched_priority: u32,
    sched_runtime: u64,
    sched_deadline: u64,
    sched_period: u64,
}

/// Ask the kernel's fair scheduler (EEVDF, Linux 6.12 and later) for a time slice of
/// `slice_ns` for the calling thread, which stays `SCHED_OTHER` at its nice level. A thread
/// whose slice is shorter than the running thread's preempts it on waking, so a tick that shares
/// its CPU with a busy thread does not wait for that thread's default slice (1.4 ms here) to run
/// out. Needs no privilege; the kernel clamps the slice to 0.1-100 ms. False when refused (older
/// kernels ignore the field or reject the call).
pub fn request_slice(slice_ns: u64) -> bool {
    // SAFETY: getpriority takes only integers.
    let nice = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
    let attr = SchedAttr {
        size: std::mem::size_of::<SchedAttr>() as u32,
        sched_policy: libc::SCHED_OTHER as u32,
        sched_nice: nice,
        sched_runtime: slice_ns,
        ..SchedAttr::default()
    };
    // SAFETY: `attr` is a valid, initialized sched_attr of the size it declares that outlives
    // the call; pid 0 is the calling thread.
    unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const SchedAttr, 0u32) == 0 }
}

/// The calling thread's fair-class slice (ns) as the kernel reports it, or `None` when the
/// kernel does not report one.
pub fn current_slice_ns() -> Option<u64> {
    let mut attr = SchedAttr::default();
    // SAFETY: `attr` is writable and of the size passed; pid 0 is the calling thread.
    let rc = unsafe {
        libc::syscall(
            libc::SYS_sched_getattr,
            0,
            &mut attr as *mut SchedAttr,
            std::mem::size_of::<SchedAttr>() as u32,
            0u32,
        )
    };
    (rc == 0 && attr.sched_runtime > 0).then_some(attr.sched_runtime)
}

/// `SCHED_FIFO` at `priority` for the calling thread; false when refused.
fn set_fifo(priority: i32) -> bool {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: `param` is a valid, initialized sched_param that outlives the call; pid 0 is the
    // calling thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

/// Pin the calling thread to CPU `cpu`; false when refused or out of range.
fn pin_to_cpu(cpu: usize) -> bool {
    if cpu >= libc::CPU_SETSIZE as usize {
        return false;
    }
    // SAFETY: cpu_set_t is a plain bit array for which all-zero is the valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `cpu` is below CPU_SETSIZE (checked above), so CPU_SET writes inside `set`.
    unsafe { libc::CPU_SET(cpu, &mut set) };
    // SAFETY: `set` is a valid cpu_set_t and the size passed is its exact size; pid 0 is the
    // calling thread.
    unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 }
}

/// CPU time (user + system) this process has used so far, in seconds.
pub fn process_cpu_seconds() -> f64 {
    // SAFETY: rusage is a plain C struct for which all-zero is a valid value.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `u` is a valid, writable rusage that outlives the call.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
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

    /// Wall time, CPU time and their ratio since [`CpuMeter::start`].
    pub fn usage(&self) -> CpuUsage {
        let wall_time_s = self.started.elapsed().as_secs_f64();
        let cpu_time_s = process_cpu_seconds() - self.cpu_at_start;
        CpuUsage {
            wall_time_s,
            cpu_time_s,
            cpu_share_of_one_core: if wall_time_s > 0.0 { cpu_time_s / wall_time_s } else { 0.0 },
        }
    }
}

/// A process's wall and CPU time, flattened into its `summary.json`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CpuUsage {
    pub wall_time_s: f64,
    pub cpu_time_s: f64,
    /// CPU time over wall time (1.0 = one core busy all the time).
    pub cpu_share_of_one_core: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The request reaches the kernel with the layout it expects: on this project's kernels
    /// (Linux 6.12 and later) the thread's slice reads back as asked; the thread's policy stays
    /// the fair class.
    #[test]
    fn a_fair_slice_is_requested_and_read_back() {
        std::thread::spawn(|| {
            assert!(request_slice(250_000), "refused: {}", std::io::Error::last_os_error());
            assert_eq!(current_slice_ns(), Some(250_000));
            // SAFETY: sched_getscheduler takes only the pid (0: this thread).
            assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_OTHER);
        })
        .join()
        .expect("the thread ran");
    }
}
