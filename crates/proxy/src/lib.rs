//! `teleop-proxy`: the delay proxy between master and slave.
//!
//! The forwarding itself is sans-I/O ([`forward`]): a [`Forwarder`] takes datagrams with their
//! arrival instants, maps their send times, impairs them and releases them by the core's pure
//! release rule ([`teleop_core::delay::release_time`]: the earliest `r >= arrival` with
//! `r - T(r) >= t_send`). This module is the I/O shell around it: two listening sockets (one for
//! what the master sends, one for what the slave sends), a receiver thread per socket and a
//! scheduler thread that keeps release instants precisely (sleep, then spin for the last
//! stretch), never with tokio's 1 ms timers. Datagrams are forwarded unchanged. Each listening
//! socket takes datagrams only from its node (refused ones are counted, and logged at most once a
//! second per direction); with `--key-file` the proxy forwards only what verifies under the key;
//! timestamps no real clock could produce are refused ([`send_time`]). Everything else, judging
//! the datagram included, is the receiving node's business.
//!
//! How the threads share the forwarding state ([`Forwarder::into_parts`]):
//! - each receiver thread owns its direction's [`Ingress`] (send-time mapping, impairment rule,
//!   profile, counters), so the release rule (a bisection, or a longer forward search for a
//!   profile with `|Tdot| >= 1`) runs outside any lock and the two directions never wait for
//!   each other;
//! - the one [`ReleaseQueue`] sits behind a mutex held only for a push or a pop (`O(log n)`, no
//!   allocation after warm-up); a receiver unparks the scheduler only when its datagram becomes
//!   the earliest release. The receivers run real-time one priority below the scheduler (with
//!   `--rt try`/`enforce`), so an ordinary process cannot preempt one holding the lock and hold
//!   up the releases;
//! - the scheduler thread owns the [`Egress`] (release statistics, packet-log entries).
//!
//! A single `Mutex<Forwarder>` would have made a receiver hold the lock, and so delay the
//! scheduler's pops at a release instant, for the length of a `release_time` computation.

pub mod cli;
pub mod forward;
pub mod impair;
pub mod recording;
pub mod send_time;
pub mod summary;

use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, Sender};
use teleop_core::delay::DelayProfile;
use teleop_rt::settings::{self, RtError};
use teleop_rt::{rxstamp, Clock, MonotonicClock, Runtime};
use teleop_wire::{Key, MAX_DATAGRAM};

pub use forward::{
    Admitted, Direction, DirectionSettings, Egress, EgressStats, Forwarder, Handled, Ingested, Ingress, IngressCounts,
    MappedBy, PacketLog, Parts, Refusal, Release, ReleaseQueue,
};
pub use impair::{ImpairmentRule, Impairments, Verdict};
pub use send_time::SendTimeMap;
pub use summary::{DirectionSummary, ImpairmentSettings, ProfileNames, ProxyRole, ProxySummary};

/// Proxy settings.
#[derive(Debug, Clone)]
pub struct ProxyOptions {
    /// Where the master sends.
    pub listen_master: SocketAddr,
    /// Where the slave sends.
    pub listen_slave: SocketAddr,
    /// The slave's address (what the master sends goes there, from `listen_slave`).
    pub slave: SocketAddr,
    /// The master's address (what the slave sends goes there, from `listen_master`).
    pub master: SocketAddr,
    /// The only source `listen_master` takes datagrams from (normally `master`).
    pub accept_master_from: SocketAddr,
    /// The only source `listen_slave` takes datagrams from (normally `slave`).
    pub accept_slave_from: SocketAddr,
    /// With a key, only datagrams that verify under it are forwarded.
    pub key: Option<Key>,
    /// `T_m`, on what the master sends.
    pub delay_master_to_slave: DelayProfile,
    /// `T_s`, on what the slave sends.
    pub delay_slave_to_master: DelayProfile,
    pub impair_master_to_slave: Impairments,
    pub impair_slave_to_master: Impairments,
    pub seed: u64,
    pub out_dir: PathBuf,
    /// Stop after this long (None: until SIGINT/SIGTERM).
    pub duration_s: Option<f64>,
    /// Real-time settings, spin and the shared start instant.
    pub runtime: Runtime,
    /// `--mcap`, `--live` (see [`recording`]).
    pub recording: teleop_live::RecordingArgs,
}

/// The proxy could not run.
#[derive(Debug, thiserror::Error)]
pub enum ProxyError {
    #[error("cannot bind UDP {addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("{0}")]
    Rt(#[from] RtError),
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("a proxy thread panicked")]
    Thread,
}

/// Run the proxy until `stop` (or its duration). Writes `packets.csv` and `summary.json`, and
/// returns the summary.
pub fn run(opts: ProxyOptions, stop: Arc<AtomicBool>) -> Result<ProxySummary, ProxyError> {
    std::fs::create_dir_all(&opts.out_dir)?;
    let bind = |addr| UdpSocket::bind(addr).map_err(|source| ProxyError::Bind { addr, source });
    let sock_m = bind(opts.listen_master)?;
    let sock_s = bind(opts.listen_slave)?;
    // Kernel receive stamps from the first datagram on, so that what queues up before the
    // receivers read (during the wait for t = 0, or a stall) keeps its arrival times.
    for (sock, direction) in [(&sock_m, Direction::MasterToSlave), (&sock_s, Direction::SlaveToMaster)] {
        if let Err(e) = rxstamp::enable(sock) {
            tracing::warn!(
                direction = direction.as_str(),
                "no kernel receive timestamps ({e}): datagrams are stamped when read, so a receiver \
                 that reads late can make the send-time map refuse genuine ones"
            );
        }
    }
    // Before t = 0: making the recording takes time the receivers must not lose.
    let (session, mut recorder) =
        teleop_live::Session::open(&opts.recording, "teleop delay-proxy", &recording::channels())?;
    if let Some(r) = &mut recorder {
        r.metadata(
            "run",
            teleop_record::mcap::entries([
                ("role", "proxy".to_string()),
                ("delay_m2s", opts.delay_master_to_slave.describe()),
                ("delay_s2m", opts.delay_slave_to_master.describe()),
                ("seed", opts.seed.to_string()),
                ("clock", "session: ns since the run's shared t = 0 (--start-at-unix-ms)".to_string()),
            ]),
        );
    }
    // Lock the memory before t = 0 (mlockall takes 5-10 ms here), so that the receivers read from
    // the first datagram on; their own `apply` finds it done.
    if opts.runtime.rt != teleop_rt::RtMode::Off {
        let _ = settings::lock_all_memory();
    }
    let origin = teleop_rt::timing::wait_until_shared(opts.runtime.start_at);
    let meter = settings::CpuMeter::start();
    let clock = MonotonicClock::starting_at(origin);
    let forwarder = Forwarder::new(
        DirectionSettings {
            profile: opts.delay_master_to_slave.clone(),
            impairments: opts.impair_master_to_slave,
            source: opts.accept_master_from,
        },
        DirectionSettings {
            profile: opts.delay_slave_to_master.clone(),
            impairments: opts.impair_slave_to_master,
            source: opts.accept_slave_from,
        },
        opts.seed,
        opts.key.clone(),
    );
    let Parts { master_to_slave, slave_to_master, queue, egress } = forwarder.into_parts();
    let shared = Arc::new(Shared { queue: Mutex::new(queue), scheduler: OnceLock::new() });
    let (log_tx, log_rx) = bounded::<PacketLog>(65536);
    let log_path = opts.out_dir.join("packets.csv");
    let logger =
        std::thread::Builder::new().name("packet-log".into()).spawn(move || write_log(log_path, log_rx, recorder))?;

    let Runtime { rt: rt_mode, rt_priority: prio, cpu, spin_us, fair_slice_ns, .. } = opts.runtime;
    let mut receivers = Vec::new();
    for (ingress, sock) in [(master_to_slave, sock_m.try_clone()?), (slave_to_master, sock_s.try_clone()?)] {
        let shared = shared.clone();
        let stop = stop.clone();
        receivers.push(std::thread::Builder::new().name(format!("rx-{}", ingress.direction().as_str())).spawn(
            move || {
                // The receivers share the queue's lock with the release thread: one preempted
                // by an ordinary process while holding it would hold up the releases (priority
                // inversion: 13-18 ms late releases with two busy loops beside the proxy). Real
                // time just below the release thread, they are not; they sleep in `recv` and
                // work microseconds per datagram. What is refused here is refused for the
                // release thread too (the same mode and rights), which reports it.
                let _ = settings::apply(rt_mode, prio - 1, None, 0);
                receive(ingress, sock, clock, &shared, &stop)
            },
        )?);
    }

    let end_ns = opts.duration_s.map(|d| (d * 1e9) as u64);
    let sched_stop = stop.clone();
    let sched_shared = shared.clone();
    let targets = [(sock_s, opts.slave), (sock_m, opts.master)];
    let timing = SchedulerTiming { clock, spin_ns: spin_us * 1000, end_ns };
    let scheduler = std::thread::Builder::new().name("release".into()).spawn(move || {
        let status = settings::apply(rt_mode, prio, cpu, fair_slice_ns)?;
        let r = schedule(&sched_shared, egress, &targets, timing, &sched_stop, &log_tx);
        settings::back_to_normal();
        Ok::<_, RtError>((r, status))
    })?;
    let _ = shared.scheduler.set(scheduler.thread().clone());
    shared.wake();
    let ((egress, log_rows_dropped), status) = scheduler.join().map_err(|_| ProxyError::Thread)??;
    stop.store(true, Ordering::Relaxed);
    let mut counts = [IngressCounts::default(); 2];
    for r in receivers {
        let ingress = r.join().map_err(|_| ProxyError::Thread)?;
        counts[ingress.direction() as usize] = ingress.counts();
    }
    let (packets_logged, mut recorder) = logger.join().map_err(|_| ProxyError::Thread)??;
    for w in &status.warnings {
        tracing::warn!("proxy real-time setting not applied: {w}");
    }
    let direction = |d: Direction| DirectionSummary::new(counts[d as usize], egress.stats(d));
    let summary = ProxySummary {
        schema_version: summary::SCHEMA_VERSION,
        role: ProxyRole::Proxy,
        master_to_slave: direction(Direction::MasterToSlave),
        slave_to_master: direction(Direction::SlaveToMaster),
        profiles: ProfileNames {
            master_to_slave: opts.delay_master_to_slave.describe(),
            slave_to_master: opts.delay_slave_to_master.describe(),
        },
        impairments: ImpairmentSettings {
            master_to_slave: opts.impair_master_to_slave,
            slave_to_master: opts.impair_slave_to_master,
            seed: opts.seed,
        },
        packets_logged,
        log_rows_dropped,
        spin_us: opts.runtime.spin_us,
        rt: status,
        listen_master: opts.listen_master,
        listen_slave: opts.listen_slave,
        master: opts.master,
        slave: opts.slave,
        accept_master_from: opts.accept_master_from,
        accept_slave_from: opts.accept_slave_from,
        verifies_tags: opts.key.is_some(),
        cpu: meter.usage(),
        recording: None,
    };
    let mut summary = summary;
    summary.recording = session.close(recorder.as_mut());
    let path = opts.out_dir.join("summary.json");
    summary.write(&path)?;
    if let Some(mut r) = recorder {
        r.attach("summary.json", "application/json", 0, &std::fs::read(&path)?);
        r.finish()?;
    }
    Ok(summary)
}

/// A receiver thread: read a datagram (blocking, 50 ms timeout to check `stop`), stamp it with
/// the instant it reached the socket and hand it to its direction's [`Ingress`]; queue what is
/// admitted, log what is refused (rate limited). Returns the ingress (its counters) at the end.
///
/// The instant is the kernel's receive stamp ([`rxstamp`]) where the socket gives one, so a
/// backlog read late (the thread stalled or busy starting up) keeps its real arrival times: read
/// with one late instant, a datagram looks that much slower than it was, and the send-time map
/// takes the backlog for a contradiction (a 1 kHz run's first 21 datagrams were read together at
/// 21 ms). Arrivals stay in time order, as the map expects.
fn receive(
    mut ingress: Ingress,
    sock: UdpSocket,
    clock: MonotonicClock,
    shared: &Shared,
    stop: &AtomicBool,
) -> Ingress {
    let mut buf = [0u8; MAX_DATAGRAM];
    let mut refusals = RefusalLog::new(ingress.direction());
    let _ = sock.set_read_timeout(Some(Duration::from_millis(50)));
    let mut last_arrival_ns = 0;
    while !stop.load(Ordering::Relaxed) {
        let (len, from, stamp) = match rxstamp::recv_stamped(&sock, &mut buf) {
            Ok(r) => r,
            Err(_) => continue, // timeout (checks `stop`) or an ICMP error from an earlier send
        };
        let (read_ns, realtime) = (clock.now_ns(), rxstamp::realtime_now());
        let arrival_ns = rxstamp::arrival_ns(read_ns, realtime, stamp).max(last_arrival_ns);
        last_arrival_ns = arrival_ns;
        match ingress.handle(arrival_ns, from, &buf[..len]) {
            Ingested::Admitted(admitted) => {
                if admitted.mapped_by == MappedBy::Implausible {
                    refusals.note_implausible(from, arrival_ns);
                }
                shared.push(&admitted);
            }
            Ingested::Dropped => {}
            Ingested::Refused(why) => refusals.note(why, from, arrival_ns),
        }
    }
    refusals.flush();
    ingress
}

/// How often a receiver logs what it refused, at most.
const REFUSAL_LOG_INTERVAL_NS: u64 = 1_000_000_000;

/// The refusals of one direction, and the datagrams forwarded with an implausible timestamp
/// (mapped at arrival), logged at most once per [`REFUSAL_LOG_INTERVAL_NS`]: the first at once,
/// then what came since, with the last source seen.
#[derive(Debug)]
struct RefusalLog {
    direction: Direction,
    last_log_ns: Option<u64>,
    /// Per [`Refusal`], then the implausible timestamps.
    since: [u64; 4],
    last_from: Option<SocketAddr>,
}

impl RefusalLog {
    fn new(direction: Direction) -> Self {
        RefusalLog { direction, last_log_ns: None, since: [0; 4], last_from: None }
    }

    fn note(&mut self, why: Refusal, from: SocketAddr, now_ns: u64) {
        self.count(why as usize, from, now_ns);
    }

    fn note_implausible(&mut self, from: SocketAddr, now_ns: u64) {
        self.count(3, from, now_ns);
    }

    fn count(&mut self, i: usize, from: SocketAddr, now_ns: u64) {
        self.since[i] += 1;
        self.last_from = Some(from);
        if self.last_log_ns.is_none_or(|t| now_ns.saturating_sub(t) >= REFUSAL_LOG_INTERVAL_NS) {
            self.flush();
            self.last_log_ns = Some(now_ns);
        }
    }

    fn flush(&mut self) {
        if self.since.iter().all(|n| *n == 0) {
            return;
        }
        let [source, tag, unparsed, timestamp] = self.since;
        let from = self.last_from.map_or_else(String::new, |a| a.to_string());
        tracing::warn!(
            direction = self.direction.as_str(),
            refused_source = source,
            bad_tag = tag,
            unparsed_header = unparsed,
            implausible_timestamp = timestamp,
            last_from = %from,
            "delay proxy refused datagrams (not forwarded), or forwarded them mapped at arrival (implausible_timestamp)"
        );
        self.since = [0; 4];
    }
}

/// The release queue shared by the receivers and the scheduler. A receiver wakes the scheduler
/// only when its datagram becomes the earliest (in-order traffic does not wake it at all).
#[derive(Debug)]
struct Shared {
    queue: Mutex<ReleaseQueue>,
    scheduler: OnceLock<std::thread::Thread>,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, ReleaseQueue> {
        // A poisoned queue is still a valid queue: a push or pop either happened or did not.
        self.queue.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn push(&self, admitted: &Admitted) {
        let earliest = self.lock().push_admitted(admitted);
        if earliest {
            self.wake();
        }
    }

    fn wake(&self) {
        if let Some(t) = self.scheduler.get() {
            t.unpark();
        }
    }
}

/// The scheduler's clock, spin and end.
#[derive(Debug, Clone, Copy)]
struct SchedulerTiming {
    clock: MonotonicClock,
    /// Sleep until this long before a release, then spin (ns).
    spin_ns: u64,
    /// Stop at this instant (ns), if given.
    end_ns: Option<u64>,
}

/// The scheduler thread: sleep (parked) until `spin` before the next release, spin to it, send
/// everything due, and record each send in the [`Egress`]. Returns it with the count of
/// packet-log rows dropped.
fn schedule(
    shared: &Shared,
    mut egress: Egress,
    targets: &[(UdpSocket, SocketAddr); 2],
    timing: SchedulerTiming,
    stop: &AtomicBool,
    log: &Sender<PacketLog>,
) -> (Egress, u64) {
    let SchedulerTiming { clock, spin_ns, end_ns } = timing;
    let mut log_dropped = 0u64;
    loop {
        if stop.load(Ordering::Relaxed) || end_ns.is_some_and(|e| clock.now_ns() >= e) {
            break;
        }
        let now = clock.now_ns();
        let next = shared.lock().next_release();
        let Some(r) = next.filter(|r| *r <= now + spin_ns) else {
            // Sleep until shortly before the next release; a receiver unparks us for an earlier one.
            let wait = next.map_or(50_000_000, |r| r - now - spin_ns);
            std::thread::park_timeout(Duration::from_nanos(wait.min(50_000_000)));
            continue;
        };
        // Spin to the release instant, then send everything due.
        let mut t = clock.now_ns();
        while t < r {
            std::hint::spin_loop();
            t = clock.now_ns();
        }
        loop {
            let due = shared.lock().pop_due(clock.now_ns());
            let Some(p) = due else { break };
            let (sock, addr) = &targets[p.direction as usize];
            let sent = sock.send_to(p.bytes(), addr);
            let actual = clock.now_ns();
            if sent.is_err() {
                egress.on_send_failed(&p);
                continue;
            }
            let entry = egress.on_sent(&p, actual);
            if log.try_send(entry).is_err() {
                log_dropped += 1;
            }
        }
    }
    (egress, log_dropped)
}

/// The packet-log thread: `packets.csv`, one line per datagram sent, and the same entry to the
/// recording if there is one. Returns the lines written and the recorder.
fn write_log(
    path: PathBuf,
    rx: Receiver<PacketLog>,
    mut recorder: Option<teleop_record::mcap::Recorder>,
) -> std::io::Result<(u64, Option<teleop_record::mcap::Recorder>)> {
    let mut msg = teleop_record::mcap::JsonMessage::new();
    let mut w = std::io::BufWriter::with_capacity(1 << 16, std::fs::File::create(path)?);
    writeln!(w, "{}", PacketLog::csv_header())?;
    let mut n = 0u64;
    for e in rx.iter() {
        e.write_csv_line(&mut w)?;
        n += 1;
        if let Some(r) = &mut recorder {
            recording::log(r, &mut msg, &e);
        }
    }
    w.flush()?;
    Ok((n, recorder))
}

// The allocation test drives the public API with a counting allocator; compiled into this
// crate's one test binary.
#[cfg(test)]
extern crate self as teleop_proxy;
#[cfg(test)]
#[path = "../tests/forward_allocations.rs"]
mod forward_allocations;
