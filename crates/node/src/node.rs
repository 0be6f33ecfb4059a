//! The node runtime that `master` and `slave` both run: the thin shell around a
//! [`NodeCore`] (the scenario's side, the watchdog, the link's sending half: all of a tick's
//! logic, the same [`teleop_core::Side::step`] as `teleop sim`) and its link's receiving half
//! (the [`crate::Endpoint`]). The shell owns the socket, a receiver thread that judges every
//! datagram as it arrives ([`crate::link::Receiver`]), the fixed-rate loop on a dedicated thread,
//! the sample writer and the log thread, and writes `summary.json` on exit.

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crossbeam_channel::{bounded, Receiver, Sender};
use teleop_core::SideName;
use teleop_record::RowSender;
use teleop_rt::settings;
use teleop_rt::{Clock, FixedRate, MonotonicClock, RtStatus, Runtime, TickSlot};
use teleop_scenario::{RobotKind, Scenario, Sides, WithRobot};
use teleop_wire::{Key, MAX_DATAGRAM};

use crate::endpoint::Endpoint;
use crate::link::{HeardSlot, Link, Receiver as LinkReceiver, StopOnDrop};
use crate::summary::{NodeSummary, NODE_SUMMARY_SCHEMA_VERSION};
use crate::tick::{CoreConfig, NodeCore};
use crate::watchdog::LinkState;

pub use crate::tick::Event;

/// Everything a node run needs, checked by the front end.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    pub role: SideName,
    pub scenario: Scenario,
    /// The controller's name (one the scenario has).
    pub controller: String,
    pub bind: SocketAddr,
    pub peer: SocketAddr,
    /// Accept datagrams only from this address (default: any).
    pub accept_from: Option<SocketAddr>,
    pub out_dir: PathBuf,
    /// Real-time settings, spin and the shared start instant.
    pub runtime: Runtime,
    /// Pre-shared key: authenticate what is sent, require it of what is received.
    pub key: Option<Key>,
    /// `--mcap`, `--live` (see [`crate::recording`]).
    pub recording: teleop_live::RecordingArgs,
}

/// A node could not run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("cannot bind UDP {addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("cannot create output directory {path}: {source}")]
    OutDir { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Rt(#[from] settings::RtError),
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Scenario(#[from] teleop_scenario::ConfigError),
    #[error("{0}")]
    Layout(#[from] teleop_record::mcap::LayoutError),
    #[error("the tick thread panicked")]
    TickThread,
    #[error("the receiver thread panicked")]
    ReceiverThread,
}

/// A node's core with its socket, the slot its receiver thread fills and its queues: what the
/// loop thread runs each deadline.
#[derive(Debug)]
pub struct NodeTick<const N: usize, R> {
    pub core: NodeCore<N, R>,
    link: Link,
    heard: Arc<HeardSlot<N>>,
    tx: [u8; MAX_DATAGRAM],
    rows: RowSender,
    events: Sender<Event>,
    dropped_events: u64,
}

impl<const N: usize, R: RobotKind<N>> NodeTick<N, R> {
    /// The shell around `core`: `socket` bound (the tick's handle: it only sends), what was
    /// heard from `heard`, rows to `rows`, events to `events`.
    pub fn new(
        core: NodeCore<N, R>,
        socket: UdpSocket,
        heard: Arc<HeardSlot<N>>,
        rows: RowSender,
        events: Sender<Event>,
    ) -> std::io::Result<Self> {
        Ok(NodeTick { core, link: Link::new(socket)?, heard, tx: [0; MAX_DATAGRAM], rows, events, dropped_events: 0 })
    }

    /// One deadline at `now_ns`: what the receiver thread heard since the last one (or, if it
    /// holds the slot right now, nothing new: it stays for the next tick); the core's tick; its
    /// datagram to the socket, its row to the writer, its events to the log thread (a full queue
    /// drops and counts).
    pub fn tick(&mut self, slot: TickSlot, now_ns: u64) {
        let heard = self.heard.try_take().unwrap_or_else(|| self.core.heard().without_news());
        let out = self.core.tick(slot, now_ns, heard, &mut self.tx);
        if let Some(t) = out.transmit {
            let delivered = self.link.send(&self.tx[..t.len], t.destination);
            self.core.record_send(delivered);
        }
        if let Some(row) = out.row {
            self.rows.send(row);
        }
        for e in out.events.iter() {
            if self.events.try_send(e).is_err() {
                self.dropped_events += 1;
            }
        }
    }

    /// The summary's tracking and timing part, with the receiving half's counters (allocates:
    /// call it after the run).
    pub fn summary(&self, endpoint: &Endpoint<N>) -> crate::summary::TickSummary {
        self.core.summary(Some(endpoint), self.rows.dropped(), self.dropped_events)
    }
}

/// A random session id (from the OS; time and pid as a fallback), never 0 (the echo of a node
/// that has heard no one).
pub fn random_session_id() -> u64 {
    use std::io::Read;
    let mut b = [0u8; 8];
    let id = if std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut b)).is_ok() {
        u64::from_le_bytes(b)
    } else {
        let t = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        t ^ ((std::process::id() as u64) << 32) ^ 0x9e37_79b9_7f4a_7c15
    };
    id.max(1)
}

/// Run a node until its duration ends or `stop` is set (SIGINT, SIGTERM). Writes
/// `samples.csv` while running and `summary.json` at the end; returns the summary.
pub fn run(opts: NodeOptions, stop: Arc<AtomicBool>) -> Result<NodeSummary, NodeError> {
    opts.scenario.dispatch(RunWith(opts.clone(), stop))
}

/// [`run_with`] for the scenario's robot.
struct RunWith(NodeOptions, Arc<AtomicBool>);

impl WithRobot for RunWith {
    type Output = Result<NodeSummary, NodeError>;

    fn with<const N: usize, R: RobotKind<N>>(self, _: &Scenario, sides: &Sides<N, R>) -> Self::Output {
        run_with(self.0, sides, self.1)
    }
}

fn run_with<const N: usize, R: RobotKind<N>>(
    opts: NodeOptions,
    sides: &Sides<N, R>,
    stop: Arc<AtomicBool>,
) -> Result<NodeSummary, NodeError> {
    std::fs::create_dir_all(&opts.out_dir)
        .map_err(|source| NodeError::OutDir { path: opts.out_dir.clone(), source })?;
    let socket = UdpSocket::bind(opts.bind).map_err(|source| NodeError::Bind { addr: opts.bind, source })?;
    let local = socket.local_addr()?;
    let session_id = random_session_id();
    let s = &opts.scenario;
    let controller = s.require_controller(&opts.controller)?;
    let config = CoreConfig {
        role: opts.role,
        session_id,
        peer: opts.peer,
        accept_from: opts.accept_from,
        key: opts.key.clone(),
    };
    let (core, endpoint) = NodeCore::<N, R>::new(s, sides, controller, config);
    let header = core.columns().header();
    let layout = core.columns().layout("t", crate::recording::live_every(s.rate_hz))?;
    let recording = crate::recording::open(&opts, layout, session_id)?;
    let (rows, writer) =
        teleop_record::rows::spawn_tapped(&opts.out_dir.join("samples.csv"), header, 4096, recording.tap)?;
    let (events_tx, events_rx) = bounded::<Event>(1024);
    let role = opts.role;
    let event_tap = recording.events;
    let logger =
        std::thread::Builder::new().name("log".into()).spawn(move || log_events(role, events_rx, event_tap))?;
    let authenticated = opts.key.is_some();
    tracing::info!(
        role = role.as_str(),
        %local,
        peer = %opts.peer,
        session = format_args!("{session_id:016x}"),
        authenticated,
        "node starting"
    );
    if !authenticated {
        tracing::warn!(
            role = role.as_str(),
            %local,
            "link NOT authenticated (no --key-file): anyone who can send datagrams to this port can steer \
             this robot (the session ids, its only check, travel in clear); give both nodes the same --key-file"
        );
    }

    let granted = teleop_rt::udp::set_receive_buffer(&socket, crate::link::RECEIVE_BUFFER).unwrap_or(0);
    if granted < crate::link::RECEIVE_BUFFER {
        tracing::info!(
            role = role.as_str(),
            granted,
            asked = crate::link::RECEIVE_BUFFER,
            "the kernel granted a smaller UDP receive buffer (net.core.rmem_max): a flood fills it sooner"
        );
    }
    let slot = Arc::new(HeardSlot::new(endpoint.snapshot()));
    let receiver = LinkReceiver::new(socket.try_clone()?, endpoint, slot.clone());
    let stats_socket = socket.try_clone()?;
    let node = NodeTick::new(core, socket, slot, rows, events_tx)?;
    let receiver_stop = Arc::new(AtomicBool::new(false));
    let (origin_tx, origin_rx) = bounded::<std::time::Instant>(1);
    let receiver_thread = {
        let stop = receiver_stop.clone();
        std::thread::Builder::new().name(format!("{}-rx", role.as_str())).spawn(move || -> Option<Endpoint<N>> {
            if !settings::batch_priority() {
                tracing::warn!(role = role.as_str(), "SCHED_BATCH refused: the receiver thread may preempt the tick");
            }
            // The tick thread's t = 0, so that both judge time alike; none if it never started.
            let origin = origin_rx.recv().ok()?;
            Some(receiver.run(&MonotonicClock::starting_at(origin), &stop))
        })?
    };
    let ticks = opts.scenario.ticks();
    let period_ns = opts.scenario.period_us * 1000;
    let spin_ns = opts.runtime.spin_us * 1000;
    let Runtime { rt: rt_mode, rt_priority: prio, cpu, start_at, fair_slice_ns, .. } = opts.runtime;
    let meter = settings::CpuMeter::start();
    let (status_tx, status_rx) = bounded::<RtStatus>(1);
    let tick_thread = std::thread::Builder::new().name(format!("{}-tick", role.as_str())).spawn(
        move || -> Result<(NodeTick<N, R>, RtStatus, bool), settings::RtError> {
            let _stop_receiver = StopOnDrop(receiver_stop);
            let status = settings::apply(rt_mode, prio, cpu, fair_slice_ns)?;
            let _ = status_tx.try_send(status.clone());
            let mut node = node;
            let origin = teleop_rt::timing::wait_until(start_at);
            let _ = origin_tx.send(origin);
            let clock = MonotonicClock::starting_at(origin);
            let mut rate = FixedRate::new(period_ns, spin_ns);
            while !stop.load(Ordering::Relaxed) && !node.core.failed() {
                let slot = rate.wait(&clock);
                if slot.index >= ticks {
                    break;
                }
                node.tick(slot, clock.now_ns());
            }
            settings::back_to_normal();
            Ok((node, status, stop.load(Ordering::Relaxed)))
        },
    )?;
    // Report what real-time settings could not be applied now, not after the run.
    if let Ok(status) = status_rx.recv() {
        for w in &status.warnings {
            tracing::warn!(role = role.as_str(), "real-time setting not applied: {w}");
        }
    }
    let joined = tick_thread.join();
    let endpoint = receiver_thread.join();
    let (node, status, stopped_by_signal) = match joined {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => return Err(NodeError::Rt(e)),
        Err(_) => return Err(NodeError::TickThread),
    };
    let endpoint = endpoint.ok().flatten().ok_or(NodeError::ReceiverThread)?;
    let mut tick = node.summary(&endpoint);
    tick.packets.kernel_drops = teleop_rt::udp::kernel_drops(&stats_socket);
    let NodeTick { rows, events, .. } = node;
    drop(rows);
    drop(events);
    let (rows_written, tap) = writer.join().map_err(|_| NodeError::TickThread)??;
    let _ = logger.join();
    let summary = NodeSummary {
        schema_version: NODE_SUMMARY_SCHEMA_VERSION,
        role,
        scenario: opts.scenario.name.clone(),
        controller: opts.controller.clone(),
        rate_hz: opts.scenario.rate_hz,
        duration_s: opts.scenario.duration_s,
        tau_max_nm: opts.scenario.tau_max_nm,
        session_id,
        bind: local,
        peer: opts.peer,
        rt: status,
        spin_us: opts.runtime.spin_us,
        stopped_by_signal,
        rows_written,
        cpu: meter.usage(),
        tick,
        config: opts.scenario.document.clone(),
        recording: None,
    };
    let path = opts.out_dir.join("summary.json");
    let mut summary = summary;
    crate::recording::finish(recording.session, tap, |counts| {
        summary.recording = counts;
        summary.write(&path)?;
        std::fs::read(&path)
    })?;
    Ok(summary)
}

/// The log thread: turns tick events into tracing records, at most one line per reason per second.
fn log_events(role: SideName, rx: Receiver<Event>, mut recording: Option<crate::recording::EventTap>) {
    let role = role.as_str();
    let mut last_reject_log: Option<Instant> = None;
    let mut last_unexpected_tag_log: Option<Instant> = None;
    let mut last_overrun_log: Option<Instant> = None;
    let mut suppressed_overruns = 0u64;
    let due = |last: &Option<Instant>| last.is_none_or(|t| t.elapsed().as_secs_f64() >= 1.0);
    for e in rx.iter() {
        if let Some(r) = &mut recording {
            r.note(&e);
        }
        match e {
            Event::Overrun { tick, skipped, lateness_us } => {
                if due(&last_overrun_log) {
                    tracing::warn!(
                        role,
                        tick,
                        skipped,
                        lateness_us,
                        suppressed = suppressed_overruns,
                        "tick overrun: deadlines skipped"
                    );
                    last_overrun_log = Some(Instant::now());
                    suppressed_overruns = 0;
                } else {
                    suppressed_overruns += 1;
                }
            }
            Event::Rejected { reason, total } => {
                if due(&last_reject_log) {
                    tracing::warn!(role, reason = reason.as_str(), total, "datagram rejected");
                    last_reject_log = Some(Instant::now());
                }
            }
            Event::UnexpectedTag { total } => {
                if last_unexpected_tag_log.is_none_or(|t| t.elapsed().as_secs_f64() >= 5.0) {
                    tracing::warn!(
                        role,
                        total,
                        "refused a tagged (authenticated) datagram: this node has no --key-file, so it cannot check \
                         the tag; the sender has a key. Give both nodes the same --key-file (unexpected_tag)"
                    );
                    last_unexpected_tag_log = Some(Instant::now());
                }
            }
            Event::OwnStateImplausible { tick, joint, field, value } => tracing::error!(
                role,
                tick,
                joint,
                field = field.as_str(),
                value,
                "own joint state outside the plausibility bounds ([plausibility]); safe for the rest of the run"
            ),
            Event::PeerSession { id } => tracing::info!(role, session = format_args!("{id:016x}"), "peer session"),
            Event::FirstSample { tick } => tracing::info!(role, tick, "first remote sample"),
            Event::PlantFailure { tick } => tracing::error!(role, tick, "plant failed numerically; stopping"),
            Event::Link(t) => {
                let level_safe = t.to == LinkState::Safe;
                if level_safe {
                    tracing::warn!(role, tick = t.tick, from = t.from.as_str(), to = t.to.as_str(), "link state");
                } else {
                    tracing::info!(role, tick = t.tick, from = t.from.as_str(), to = t.to.as_str(), "link state");
                }
            }
        }
    }
}
