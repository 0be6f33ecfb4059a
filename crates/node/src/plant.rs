//! A node's external plant: a robot in another process, a device driver or a simulator, reached
//! through the plant bridge (PLANT-BRIDGE.md). [`ExternalPlant`] is the tick's part, sans-I/O on
//! top of [`teleop_bridge::PlantLink`]: each datagram from the plant with the instant it arrived
//! ([`ExternalPlant::handle`]), at the start of a tick the state to use ([`ExternalPlant::settle`]:
//! the reply in time, or the last state held; lost after `hold_limit` ticks held), after the step
//! the `servo_jf` of the torque applied ([`ExternalPlant::command`]). The handshake before the
//! first tick is the shell's ([`crate::node`]). Nothing here allocates after
//! [`ExternalPlant::new`].

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};
use teleop_bridge::{wire, Counters, Handled, Phase, PlantLink};
use teleop_core::{PlantState, Vector};
use teleop_rt::{Histogram, LatencySummary};
use teleop_scenario::ExternalPlantSpec;

/// The bridge's configuration of `spec` for a robot with `names` at `period_ns`.
pub fn link_config(spec: &ExternalPlantSpec, names: Vec<String>, period_ns: u64) -> teleop_bridge::LinkConfig {
    let mut cfg = teleop_bridge::LinkConfig::for_period(names, period_ns);
    if let Some(d) = spec.reply_deadline_ns {
        cfg.reply_deadline_ns = d;
    }
    cfg.hold_limit = spec.hold_limit;
    cfg
}

/// What the tick takes from the plant at its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Taken<const N: usize> {
    /// The state of this tick (measured, or held).
    pub state: PlantState<N>,
    /// The acceleration the controller's update sees: the measured velocities differenced over
    /// the ticks since the previous fresh state (0 while held).
    pub qdd: Vector<N>,
    /// The state arrived for this tick.
    pub fresh: bool,
    /// The bridge is lost: the node is safe.
    pub lost: bool,
    /// This tick made the bridge lost (`Some(true)`) or brought it back (`Some(false)`).
    pub changed: Option<bool>,
}

/// The tick's side of an external plant.
#[derive(Debug)]
pub struct ExternalPlant<const N: usize> {
    address: SocketAddr,
    link: PlantLink<N>,
    dt: f64,
    /// The velocity and tick of the last fresh state.
    last_fresh: Option<([f64; N], u64)>,
    /// When the awaited `servo_jf` was sent (the node's clock, ns).
    sent_ns: u64,
    /// Reply arrival minus command send, of every reply used.
    round_trip: Histogram,
    tx: [u8; wire::MAX_LEN],
    tx_len: usize,
    encode_errors: u64,
    send_errors: u64,
}

impl<const N: usize> ExternalPlant<N> {
    /// The tick's side of a bridge the plant has welcomed (its phase is running), at `address`,
    /// ticking every `dt` s.
    pub fn new(link: PlantLink<N>, address: SocketAddr, dt: f64) -> Self {
        ExternalPlant {
            address,
            link,
            dt,
            last_fresh: None,
            sent_ns: 0,
            round_trip: Histogram::new(),
            tx: [0; wire::MAX_LEN],
            tx_len: 0,
            encode_errors: 0,
            send_errors: 0,
        }
    }

    /// A datagram from the plant that arrived at `at_ns` (the node's clock).
    pub fn handle(&mut self, at_ns: u64, bytes: &[u8]) -> Handled {
        let h = self.link.handle(at_ns, bytes);
        if h == Handled::Reply {
            self.round_trip.record(at_ns.saturating_sub(self.sent_ns));
        }
        h
    }

    /// At the start of tick `tick`: the state to use. `None` before a welcome (the shell starts
    /// ticking only after one).
    pub fn settle(&mut self, tick: u64, now_ns: u64) -> Option<Taken<N>> {
        let was_lost = self.link.phase() == Phase::Lost;
        let s = self.link.settle(now_ns)?;
        let q = Vector::<N>::from_column_slice(&s.state.position);
        let qd = Vector::<N>::from_column_slice(&s.state.velocity);
        let mut qdd = Vector::<N>::zeros();
        if s.fresh {
            if let Some((last, at)) = self.last_fresh {
                let elapsed = tick.saturating_sub(at).max(1) as f64 * self.dt;
                for i in 0..N {
                    qdd[i] = (s.state.velocity[i] - last[i]) / elapsed;
                }
            }
            self.last_fresh = Some((s.state.velocity, tick));
        }
        let changed = (s.lost != was_lost).then_some(s.lost);
        Some(Taken { state: PlantState { q, qd, phi: 0.0, phid: 0.0 }, qdd, fresh: s.fresh, lost: s.lost, changed })
    }

    /// The `servo_jf` of tick `tick`, sent at `now_ns`, with the torque `tau` (applied over the
    /// coming period); [`ExternalPlant::datagram`] then holds it.
    pub fn command(&mut self, tick: u64, now_ns: u64, tau: &Vector<N>) {
        let mut effort = [0.0; N];
        effort.copy_from_slice(tau.as_slice());
        match self.link.command(tick, now_ns, &effort, &mut self.tx) {
            Ok(len) => {
                self.tx_len = len;
                self.sent_ns = now_ns;
            }
            // A torque that is not finite cannot be encoded (the saturation makes every applied
            // torque finite: counted, never expected).
            Err(_) => {
                self.tx_len = 0;
                self.encode_errors += 1;
            }
        }
    }

    /// The datagram of the last [`ExternalPlant::command`], to send to the plant (empty if it
    /// could not be encoded).
    pub fn datagram(&self) -> &[u8] {
        &self.tx[..self.tx_len]
    }

    /// Whether the datagram of the last [`ExternalPlant::command`] left (false: the socket
    /// refused it, the plant's port closed).
    pub fn record_send(&mut self, delivered: bool) {
        if !delivered {
            self.send_errors += 1;
        }
    }

    /// The bye at the end of a run.
    pub fn bye(&mut self, now_ns: u64) -> &[u8] {
        let len = self.link.bye(now_ns, &mut self.tx).unwrap_or(0);
        &self.tx[..len]
    }

    pub fn link(&self) -> &PlantLink<N> {
        &self.link
    }

    /// The summary's part (allocates: after the run). `queue_dropped` is the shell's receiver
    /// thread's count: 0 here, set by the shell.
    pub fn summary(&self) -> PlantSummary {
        PlantSummary {
            kind: "external".into(),
            address: self.address.to_string(),
            counters: *self.link.counters(),
            round_trip_us: self.round_trip.summary(),
            final_phase: match self.link.phase() {
                Phase::Lost => "lost",
                Phase::Refused => "refused",
                Phase::Connecting => "connecting",
                Phase::Running => "running",
            }
            .into(),
            queue_dropped: 0,
            send_errors: self.send_errors,
            encode_errors: self.encode_errors,
        }
    }
}

/// `summary.json`'s `plant` of a node with an external plant (PLANT-BRIDGE.md, "Counters").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantSummary {
    /// `external`.
    pub kind: String,
    pub address: String,
    #[serde(flatten)]
    pub counters: Counters,
    /// From sending a `servo_jf` to its reply's arrival, of every reply used (us).
    pub round_trip_us: LatencySummary,
    /// `running` or `lost` at the end of the run.
    pub final_phase: String,
    /// Datagrams from the plant dropped before the tick saw them (its queue was full: a plant
    /// that floods the node).
    pub queue_dropped: u64,
    /// `servo_jf` the socket refused to send (the plant's port closed: ICMP).
    pub send_errors: u64,
    /// Commands that could not be encoded (a torque that is not finite; never expected).
    pub encode_errors: u64,
}

/// One datagram from the plant as the receiver thread read it, with its arrival time.
#[derive(Debug, Clone, Copy)]
pub struct PlantDatagram {
    /// When it was read (the node's clock, ns).
    pub at_ns: u64,
    pub len: usize,
    pub bytes: [u8; wire::MAX_LEN],
}

/// How many datagrams from the plant wait for the tick at most (more: dropped, counted).
pub const PLANT_QUEUE: usize = 64;

/// The receiver thread of the bridge socket: it reads every datagram from the plant as it
/// arrives, stamps it, and queues it for the tick (which judges it: [`ExternalPlant::handle`]).
/// The socket is connected to the plant, so the kernel drops datagrams from anyone else.
#[derive(Debug)]
pub struct PlantReceiver {
    socket: std::net::UdpSocket,
    queue: crossbeam_channel::Sender<PlantDatagram>,
    dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
    buf: PlantDatagram,
}

impl PlantReceiver {
    /// The receiver on `socket` (a handle of the bridge socket), queueing into `queue`, counting
    /// into `dropped` what finds it full.
    pub fn new(
        socket: std::net::UdpSocket,
        queue: crossbeam_channel::Sender<PlantDatagram>,
        dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
    ) -> Self {
        PlantReceiver { socket, queue, dropped, buf: PlantDatagram { at_ns: 0, len: 0, bytes: [0; wire::MAX_LEN] } }
    }

    /// Read one datagram, if one waits, and queue it, stamped `now_ns()`. False when there was
    /// none to read.
    pub fn receive_one(&mut self, now_ns: impl FnOnce() -> u64) -> bool {
        match self.socket.recv(&mut self.buf.bytes) {
            Ok(len) => {
                self.buf.at_ns = now_ns();
                self.buf.len = len;
                if self.queue.try_send(self.buf).is_err() {
                    self.dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                true
            }
            // A timeout, or an ICMP error of an earlier send (the plant is not there): nothing.
            Err(_) => false,
        }
    }

    /// Drop what waits in the socket (the answers to the hellos that kept the session alive
    /// before the first tick). The socket is non-blocking ([`crate::node::PlantIo::new`]).
    pub fn discard_queued(&mut self) {
        while self.socket.recv(&mut self.buf.bytes).is_ok() {}
    }

    /// The thread's loop until `stop`, at the instants of `clock`. The socket is non-blocking
    /// (the tick's handle made it so, for both): between datagrams the thread waits in `poll`,
    /// at most [`crate::link::RECEIVE_TIMEOUT`] before it looks at `stop` again.
    pub fn run(mut self, clock: &impl teleop_rt::Clock, stop: &std::sync::atomic::AtomicBool) {
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            if !self.receive_one(|| clock.now_ns()) {
                teleop_rt::udp::wait_readable(&self.socket, crate::link::RECEIVE_TIMEOUT);
            }
        }
    }
}

#[cfg(test)]
mod tests;
