//! The node runtime that `master` and `slave` both run: the thin shell around a
//! [`NodeCore`] (the scenario's side, the watchdog, the link's sending half: all of a tick's
//! logic, the same [`teleop_core::Side::step`] as `teleop sim`) and its link's receiving half
//! (the [`crate::Endpoint`]). The shell owns the socket, a receiver thread that judges every
//! datagram as it arrives ([`crate::link::Receiver`]), the fixed-rate loop on a dedicated thread,
//! the sample writer and the log thread, and writes `summary.json` on exit.

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crossbeam_channel::{bounded, Receiver, Sender};
use teleop_bridge::{Handled, PlantLink};
use teleop_core::SideName;
use teleop_record::RowSender;
use teleop_rt::settings;
use teleop_rt::{Clock, FixedRate, MonotonicClock, RtStatus, Runtime, TickSlot};
use teleop_scenario::{ExternalPlantSpec, PlantSource, RobotKind, Scenario, Sides, WithRobot};
use teleop_wire::{Key, MAX_DATAGRAM};

use crate::endpoint::Endpoint;
use crate::link::{HeardSlot, Link, Receiver as LinkReceiver, StopOnDrop};
use crate::plant::{ExternalPlant, PlantDatagram, PlantReceiver, PLANT_QUEUE};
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
    /// Where this side's robot runs (the built-in model, or a process serving the plant bridge).
    pub plant: PlantSource,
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
    #[error("external plant at {address}: {reason}")]
    PlantConfig { address: SocketAddr, reason: String },
    #[error("external plant at {address}: {refusal}; the node does not start")]
    PlantRefused { address: SocketAddr, refusal: teleop_bridge::Refusal },
    #[error(
        "external plant at {address}: no answer to {hellos} hellos in {waited_s:.1} s (is the plant running and \
         listening there? connect_timeout_s of [{role}.plant] sets the wait)"
    )]
    PlantUnreachable { address: SocketAddr, hellos: u64, waited_s: f64, role: &'static str },
}

/// The shell's handle on the bridge socket: the tick sends through it, the plant receiver thread
/// queues what arrives.
#[derive(Debug)]
pub struct PlantIo {
    socket: UdpSocket,
    queue: Receiver<PlantDatagram>,
    /// The hello the plant welcomed, sent again to keep the session alive until the first tick.
    hello: Vec<u8>,
}

impl PlantIo {
    /// The tick's handle: `socket` (a handle of the bridge socket, connected to the plant; set
    /// non-blocking here), datagrams from `queue`; `hello` keeps the session alive before the
    /// start.
    pub fn new(socket: UdpSocket, queue: Receiver<PlantDatagram>, hello: Vec<u8>) -> std::io::Result<Self> {
        socket.set_nonblocking(true)?;
        Ok(PlantIo { socket, queue, hello })
    }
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
    plant: Option<PlantIo>,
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
        Ok(NodeTick {
            core,
            link: Link::new(socket)?,
            heard,
            tx: [0; MAX_DATAGRAM],
            rows,
            events,
            dropped_events: 0,
            plant: None,
        })
    }

    /// With the core's external plant reached through `io`.
    pub fn with_plant(mut self, io: PlantIo) -> Self {
        self.plant = Some(io);
        self
    }

    /// Until `start_at` is 150 ms away, say hello to the plant every 100 ms (its session stays
    /// alive: a plant may end one that has sent nothing for 1 s). Before the real-time loop.
    pub fn keep_plant_alive(&mut self, start_at: Option<SystemTime>) {
        let (Some(p), Some(at)) = (&self.plant, start_at) else { return };
        loop {
            let Ok(left) = at.duration_since(SystemTime::now()) else { return };
            if left <= Duration::from_millis(150) {
                return;
            }
            let _ = p.socket.send(&p.hello);
            std::thread::sleep(Duration::from_millis(100).min(left - Duration::from_millis(150)));
        }
    }

    /// The bye to the plant at the end of the run, at `now_ns`.
    pub fn plant_bye(&mut self, now_ns: u64) {
        if let (Some(io), Some(p)) = (&self.plant, self.core.external_plant_mut()) {
            let _ = io.socket.send(p.bye(now_ns));
        }
    }

    /// One deadline at `now_ns`: what the receiver thread heard since the last one (or, if it
    /// holds the slot right now, nothing new: it stays for the next tick); the core's tick; its
    /// datagram to the socket, its row to the writer, its events to the log thread (a full queue
    /// drops and counts).
    pub fn tick(&mut self, slot: TickSlot, now_ns: u64) {
        if let Some(p) = &self.plant {
            // What the plant sent since the last tick, each judged at its arrival (at most a
            // queue's worth: a flood waits for the next tick).
            for _ in 0..PLANT_QUEUE {
                let Ok(d) = p.queue.try_recv() else { break };
                self.core.plant_handle(d.at_ns, &d.bytes[..d.len]);
            }
        }
        let heard = self.heard.try_take().unwrap_or_else(|| self.core.heard().without_news());
        let out = self.core.tick(slot, now_ns, heard, &mut self.tx);
        if let (Some(p), Some(d)) = (&self.plant, self.core.plant_datagram()) {
            let delivered = p.socket.send(d).is_ok();
            self.core.record_plant_send(delivered);
        }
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
    let (mut core, endpoint) = NodeCore::<N, R>::new(s, sides, controller, config);
    let mut plant_parts = None;
    if let PlantSource::External(spec) = &opts.plant {
        let (link, socket, hello) = connect_plant::<N>(spec, s, session_id, opts.role)?;
        core = core.with_external_plant(ExternalPlant::new(link, spec.address, s.period_s()));
        plant_parts = Some((socket, hello));
    }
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
    let mut node = NodeTick::new(core, socket, slot, rows, events_tx)?;
    let receiver_stop = Arc::new(AtomicBool::new(false));
    let (origin_tx, origin_rx) = bounded::<std::time::Instant>(1);
    let plant_dropped = Arc::new(AtomicU64::new(0));
    let (plant_origin_tx, plant_origin_rx) = bounded::<std::time::Instant>(1);
    let plant_thread = match plant_parts {
        None => None,
        Some((socket, hello)) => {
            let (queue_tx, queue_rx) = bounded::<PlantDatagram>(PLANT_QUEUE);
            let mut receiver = PlantReceiver::new(socket.try_clone()?, queue_tx, plant_dropped.clone());
            node = node.with_plant(PlantIo::new(socket, queue_rx, hello)?);
            let stop = receiver_stop.clone();
            Some(std::thread::Builder::new().name(format!("{}-plant-rx", role.as_str())).spawn(move || {
                let Ok(origin) = plant_origin_rx.recv() else { return };
                receiver.discard_queued();
                receiver.run(&MonotonicClock::starting_at(origin), &stop);
            })?)
        }
    };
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
            node.keep_plant_alive(start_at);
            let origin = teleop_rt::timing::wait_until(start_at);
            let _ = origin_tx.send(origin);
            let _ = plant_origin_tx.send(origin);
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
            node.plant_bye(clock.now_ns());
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
    if let Some(t) = plant_thread {
        t.join().map_err(|_| NodeError::ReceiverThread)?;
    }
    let (node, status, stopped_by_signal) = match joined {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => return Err(NodeError::Rt(e)),
        Err(_) => return Err(NodeError::TickThread),
    };
    let endpoint = endpoint.ok().flatten().ok_or(NodeError::ReceiverThread)?;
    let mut tick = node.summary(&endpoint);
    if let Some(p) = &mut tick.plant {
        p.queue_dropped = plant_dropped.load(Ordering::Relaxed);
    }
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

/// Say hello to the external plant of `spec` until it welcomes (the bridge's link, the socket
/// connected to the plant, and the hello it welcomed), refuses, or `connect_timeout_s` passes.
/// The robot's joint names and the scenario's period are what the plant must have.
fn connect_plant<const N: usize>(
    spec: &ExternalPlantSpec,
    s: &Scenario,
    session_id: u64,
    role: SideName,
) -> Result<(PlantLink<N>, UdpSocket, Vec<u8>), NodeError> {
    let address = spec.address;
    let cfg = crate::plant::link_config(spec, s.joint_names.clone(), s.period_us * 1000);
    let session = ((session_id >> 32) as u32 ^ session_id as u32).max(1);
    let mut link =
        PlantLink::<N>::new(cfg, session).map_err(|e| NodeError::PlantConfig { address, reason: e.to_string() })?;
    let any: SocketAddr = if address.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { ([0u16; 8], 0).into() };
    let socket = UdpSocket::bind(any)?;
    socket.connect(address)?;
    socket.set_read_timeout(Some(Duration::from_millis(20)))?;
    tracing::info!(role = role.as_str(), plant = %address, joints = N, "connecting to the external plant");
    let start = Instant::now();
    let now_ns = || start.elapsed().as_nanos() as u64;
    let mut tx = [0u8; teleop_bridge::wire::MAX_LEN];
    let mut rx = [0u8; teleop_bridge::wire::MAX_LEN];
    let mut hello = Vec::new();
    loop {
        if let Some(len) =
            link.poll_hello(now_ns(), &mut tx).map_err(|e| NodeError::PlantConfig { address, reason: e.to_string() })?
        {
            hello = tx[..len].to_vec();
            // Refused while the plant is not up yet (ICMP): the next hello tries again.
            let _ = socket.send(&hello);
        }
        if let Ok(len) = socket.recv(&mut rx) {
            match link.handle(now_ns(), &rx[..len]) {
                Handled::Welcomed => {
                    tracing::info!(role = role.as_str(), plant = %address, "external plant welcomed the node");
                    return Ok((link, socket, hello));
                }
                Handled::Refused => {
                    let refusal = link.refusal().cloned().unwrap_or(teleop_bridge::Refusal::Mismatch {
                        what: "handshake",
                        ours: String::new(),
                        theirs: String::new(),
                    });
                    return Err(NodeError::PlantRefused { address, refusal });
                }
                _ => {}
            }
        }
        let waited_s = start.elapsed().as_secs_f64();
        if waited_s > spec.connect_timeout_s {
            let hellos = link.counters().hellos_sent;
            return Err(NodeError::PlantUnreachable { address, hellos, waited_s, role: role.as_str() });
        }
    }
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
            Event::PlantLost { tick } => tracing::error!(
                role,
                tick,
                "external plant lost: no reply in time for more than hold_limit ticks; safe until it answers again"
            ),
            Event::PlantBack { tick } => tracing::warn!(role, tick, "external plant answers again; recovering"),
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
