//! A node's whole per-tick behaviour as one sans-I/O state machine, after quinn-proto's
//! `Connection`. Its link's receiving half, the [`Endpoint`] that [`NodeCore::new`] returns
//! beside it, judges every datagram ([`Endpoint::handle`], each with the time it was read); once
//! per deadline [`NodeCore::tick`] takes what the endpoint has heard since the last tick (a
//! [`Heard`] snapshot, nothing else) and gives the datagram to send, the row to record and the
//! events to log ([`TickOut`]). No socket, no clock, no queue: [`crate::node`] is the thin shell
//! that runs the endpoint on a receiver thread and the tick on the real-time one, and the tests
//! drive both with made-up datagrams and times ([`NodeCore::handle`] and
//! [`NodeCore::tick_inline`] join them on one thread).
//!
//! One tick, in this order:
//!
//! 1. coast the plant over deadlines skipped since the last tick, holding the last torque (as an
//!    amplifier would; no burst of catch-up control ticks);
//! 2. what was heard since the last tick: the newest remote sample; with a wave exchange its
//!    sender's claim of the energy sent through it credits the channel (after a new peer session,
//!    the claims start again);
//! 3. the node's own state against the plausibility bounds: outside them, safe for the rest of
//!    the run (the latch);
//! 4. the watchdog on whether a fresh sample arrived: control, hold (the last sample), safe
//!    (damping only), or the recovery's ramp back;
//! 5. the side's step ([`Side::step`]: the order shared with the simulation);
//! 6. the datagram of what the side sends, stamped with the tick's clock reading;
//! 7. the metrics and the row.
//!
//! Nothing here allocates, blocks, formats or reads a clock.

use std::net::SocketAddr;

use teleop_core::controller::actuate;
use teleop_core::{Accumulator, Drive, ExchangeKind, Remote, Side, SideName, TorqueStats, Vector};
use teleop_record::{Columns, Row};
use teleop_rt::{Histogram, TickSlot};
use teleop_scenario::{Configured, RobotKind, Runner, Scenario, Sides};
use teleop_wire::{Key, Kind};

use crate::columns::{columns, NodeRow};
use crate::endpoint::{Endpoint, Heard, LinkConfig, Outbox, Received, Reject, Transmit};
use crate::plant::ExternalPlant;
use crate::plausible::{Bounds, StateField};
use crate::summary::{OwnStateImplausible, TickSummary, TrackingError, WaveChannel};
use crate::watchdog::{Action, Thresholds, Transition, Watchdog};

/// The datagram kind a side sends: its state, or with a wave exchange its wave (PROTOCOL.md,
/// "Wave kinds").
pub fn wire_kind(role: SideName, exchange: ExchangeKind) -> Kind {
    match (role, exchange) {
        (SideName::Master, ExchangeKind::State) => Kind::MasterState,
        (SideName::Slave, ExchangeKind::State) => Kind::SlaveState,
        (SideName::Master, ExchangeKind::Wave) => Kind::MasterWave,
        (SideName::Slave, ExchangeKind::Wave) => Kind::SlaveWave,
    }
}

/// What a tick tells the log thread (Copy: the tick never formats a string).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    Overrun {
        tick: u64,
        skipped: u64,
        lateness_us: u64,
    },
    Rejected {
        reason: Reject,
        total: u64,
    },
    /// A tagged datagram reached this keyless node (`unexpected_tag`, counted `total` so far).
    UnexpectedTag {
        total: u64,
    },
    /// The node's own state left the plausibility bounds: safe for the rest of the run.
    OwnStateImplausible {
        tick: u64,
        joint: usize,
        field: StateField,
        value: f64,
    },
    PeerSession {
        id: u64,
    },
    FirstSample {
        tick: u64,
    },
    PlantFailure {
        tick: u64,
    },
    /// The external plant missed more than `hold_limit` replies in a row: the node is safe.
    PlantLost {
        tick: u64,
    },
    /// A reply in time again after [`Event::PlantLost`].
    PlantBack {
        tick: u64,
    },
    Link(Transition),
}

/// Most events one tick can raise (one of each kind, two link transitions).
pub const MAX_EVENTS: usize = 11;

/// The events of one tick, in the order they happened; fixed capacity, no allocation.
#[derive(Debug, Clone, Copy, Default)]
pub struct Events {
    items: [Option<Event>; MAX_EVENTS],
    len: usize,
}

impl Events {
    fn push(&mut self, e: Event) {
        if let Some(slot) = self.items.get_mut(self.len) {
            *slot = Some(e);
            self.len += 1;
        }
    }

    pub fn iter(&self) -> impl Iterator<Item = Event> + '_ {
        self.items[..self.len].iter().flatten().copied()
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// What one tick produced.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickOut {
    /// The datagram to send: the first `len` bytes of the buffer given to [`NodeCore::tick`].
    /// Report the socket's verdict with [`NodeCore::record_send`].
    pub transmit: Option<Transmit>,
    /// The tick's `samples.csv` row (`None` when the tick did not run: the plant failed).
    pub row: Option<Row>,
    pub events: Events,
}

/// How a node is set up beyond its scenario and controller: its role and its link.
#[derive(Debug, Clone)]
pub struct CoreConfig {
    pub role: SideName,
    /// This run's session id; never 0 (0 is the echo of a node that has heard no one).
    pub session_id: u64,
    /// Where to send (the proxy or the peer node).
    pub peer: SocketAddr,
    /// Accept datagrams only from this address; `None` accepts any sender.
    pub accept_from: Option<SocketAddr>,
    /// Authenticate what is sent, require it of what is received.
    pub key: Option<Key>,
}

/// One node's tick, pure: its side, its link's sending half, the watchdog, the plausibility
/// latch, the metrics and the row's columns. (The receiving half is the [`Endpoint`] beside it.)
#[derive(Debug)]
pub struct NodeCore<const N: usize, R> {
    role: SideName,
    side: Side<N, R>,
    outbox: Outbox,
    /// For [`NodeCore::handle`] and [`NodeCore::tick_inline`] (the tests): the receiving half
    /// on the same thread.
    inline: Option<Endpoint<N>>,
    /// The last [`Heard`] taken (the remote sample stays the newest until a fresh one).
    heard: Heard<N>,
    watchdog: Watchdog,
    bounds: Bounds<N>,
    columns: Columns<NodeRow<N>>,
    dt: f64,
    half_tick: u64,
    safe_damping: f64,
    tau_max: Vector<N>,
    last_tau: Vector<N>,
    /// One entry per executed tick (its count is the tick count).
    lateness: Histogram,
    overruns: u64,
    errors: Accumulator,
    torques: TorqueStats,
    first_sample_logged: bool,
    failed: bool,
    own_implausible: Option<OwnStateImplausible>,
    /// The plant in another process, if the node has one (else the side's built-in model).
    plant: Option<ExternalPlant<N>>,
}

impl<const N: usize, R: RobotKind<N>> NodeCore<N, R> {
    /// The node of `config.role` in `scenario` (whose typed sides are `sides`) running
    /// `controller`, and its link's receiving half. The endpoint goes to a receiver thread (or
    /// stays on the tick's with [`NodeCore::inline`]).
    pub fn new(
        scenario: &Scenario,
        sides: &Sides<N, R>,
        controller: &Configured,
        config: CoreConfig,
    ) -> (Self, Endpoint<N>) {
        let s = scenario;
        let role = config.role;
        let side = s.side_for(sides, role, controller, Runner::Node);
        let exchange = side.exchange();
        let initial_remote = exchange.placeholder(&sides.spec(role.other()).initial);
        let bounds = Bounds { q: s.plausible_ranges(sides), qd_max: s.plausibility.max_speed_rad_s };
        let link = LinkConfig {
            own_kind: wire_kind(role, exchange),
            session_id: config.session_id,
            peer: config.peer,
            accept_from: config.accept_from,
            key: config.key,
            period_ns: s.period_us * 1000,
            wave_bound: side.wave_bound().unwrap_or(f64::INFINITY),
        };
        let endpoint = Endpoint::new(link, initial_remote, bounds);
        let heard = endpoint.snapshot();
        let core = NodeCore {
            role,
            outbox: Outbox::new(endpoint.config()),
            inline: None,
            heard,
            columns: columns::<N>(role, exchange, controller, s.tau_max_nm),
            side,
            watchdog: Watchdog::new(Thresholds::from_ms(
                s.link.hold_after_ms,
                s.link.safe_after_ms,
                s.link.recover_ms,
                s.link.startup_grace_ms,
                s.period_s(),
            )),
            bounds,
            dt: s.period_s(),
            half_tick: s.ticks() / 2,
            safe_damping: s.link.safe_damping_nms_per_rad,
            tau_max: s.tau_max_vector(),
            last_tau: Vector::<N>::zeros(),
            lateness: Histogram::new(),
            overruns: 0,
            errors: Accumulator::new(N),
            torques: TorqueStats::new(&s.tau_max_per_joint_nm),
            first_sample_logged: false,
            failed: false,
            own_implausible: None,
            plant: None,
        };
        (core, endpoint)
    }

    /// This core driving `plant`, a plant in another process the shell has connected (welcomed),
    /// instead of the side's built-in model: each tick takes the plant's state and sends it the
    /// torque ([`NodeCore::plant_datagram`]).
    pub fn with_external_plant(mut self, plant: ExternalPlant<N>) -> Self {
        self.plant = Some(plant);
        self
    }

    /// A datagram from the external plant, arrived at `at_ns` (`None` without one).
    pub fn plant_handle(&mut self, at_ns: u64, bytes: &[u8]) -> Option<teleop_bridge::Handled> {
        self.plant.as_mut().map(|p| p.handle(at_ns, bytes))
    }

    /// The `servo_jf` of the last tick, to send to the external plant (`None` without one).
    pub fn plant_datagram(&self) -> Option<&[u8]> {
        self.plant.as_ref().map(|p| p.datagram()).filter(|d| !d.is_empty())
    }

    /// Whether the last [`NodeCore::plant_datagram`] left (a no-op without an external plant).
    pub fn record_plant_send(&mut self, delivered: bool) {
        if let Some(p) = &mut self.plant {
            p.record_send(delivered);
        }
    }

    /// The external plant, if any.
    pub fn external_plant(&self) -> Option<&ExternalPlant<N>> {
        self.plant.as_ref()
    }

    /// The external plant, if any, for its bye.
    pub fn external_plant_mut(&mut self) -> Option<&mut ExternalPlant<N>> {
        self.plant.as_mut()
    }

    /// This core with its endpoint on the same thread ([`NodeCore::handle`],
    /// [`NodeCore::tick_inline`]): for tests, which drive one node with datagrams and ticks in
    /// turn.
    pub fn inline(mut self, endpoint: Endpoint<N>) -> Self {
        self.inline = Some(endpoint);
        self
    }

    /// With the endpoint [`NodeCore::inline`]: one datagram, read at `now_ns` from `from`.
    ///
    /// # Panics
    /// Without an inline endpoint (a programming error of the caller).
    pub fn handle(&mut self, now_ns: u64, from: SocketAddr, bytes: &[u8]) -> Result<Received, Reject> {
        self.inline.as_mut().expect("NodeCore::handle needs NodeCore::inline").handle(now_ns, from, bytes)
    }

    /// With the endpoint [`NodeCore::inline`]: [`NodeCore::tick`] on what it heard since the
    /// last tick.
    ///
    /// # Panics
    /// Without an inline endpoint (a programming error of the caller).
    pub fn tick_inline(&mut self, slot: TickSlot, now_ns: u64, tx: &mut [u8]) -> TickOut {
        let heard = self.inline.as_mut().expect("NodeCore::tick_inline needs NodeCore::inline").take_heard();
        self.tick(slot, now_ns, heard, tx)
    }

    /// The inline endpoint, if any.
    pub fn endpoint(&self) -> Option<&Endpoint<N>> {
        self.inline.as_ref()
    }

    /// The tick at `slot`, read at `now_ns` (the datagram's timestamp), on what the endpoint has
    /// `heard` since the last tick; the datagram to send is encoded into `tx` (at least
    /// [`teleop_wire::MAX_DATAGRAM`] bytes).
    pub fn tick(&mut self, slot: TickSlot, now_ns: u64, heard: Heard<N>, tx: &mut [u8]) -> TickOut {
        let mut out = TickOut::default();
        if self.failed {
            return out;
        }
        let t = slot.index as f64 * self.dt;
        if slot.skipped > 0 {
            self.overruns += slot.skipped;
            out.events.push(Event::Overrun {
                tick: slot.index,
                skipped: slot.skipped,
                lateness_us: slot.lateness_ns / 1000,
            });
            // An external plant holds the last torque itself (a simulator in lock-step waits).
            for j in (0..slot.skipped).filter(|_| self.plant.is_none()) {
                let tj = (slot.index - slot.skipped + j) as f64 * self.dt;
                if self.side.coast(tj, &self.last_tau).is_err() {
                    self.fail(slot.index, &mut out);
                    return out;
                }
            }
        }
        let poll = heard.poll;
        self.heard = heard;
        if let Some(id) = poll.new_session {
            out.events.push(Event::PeerSession { id });
            self.side.new_sender_session();
        }
        if let (true, Some(seq), Some(e)) = (poll.fresh, heard.remote_sequence, heard.remote_energy) {
            self.side.credit_through(seq, &e);
        }
        if let Some(reason) = poll.last_reject {
            out.events.push(Event::Rejected { reason, total: heard.rejected_total });
        }
        if poll.rejected.contains(Reject::UnexpectedTag) {
            out.events.push(Event::UnexpectedTag { total: heard.unexpected_tag_total });
        }
        if poll.fresh && !self.first_sample_logged {
            self.first_sample_logged = true;
            out.events.push(Event::FirstSample { tick: slot.index });
        }
        // An external plant's state for this tick (the reply to the last command, or held).
        let mut plant_lost = false;
        let mut measured_qdd = Vector::<N>::zeros();
        if let Some(p) = &mut self.plant {
            match p.settle(slot.index, now_ns) {
                Some(taken) => {
                    self.side.measured(taken.state);
                    measured_qdd = taken.qdd;
                    plant_lost = taken.lost;
                    match taken.changed {
                        Some(true) => out.events.push(Event::PlantLost { tick: slot.index }),
                        Some(false) => out.events.push(Event::PlantBack { tick: slot.index }),
                        None => {}
                    }
                }
                // Not welcomed (the shell starts ticking only after a welcome): no state to use.
                None => plant_lost = true,
            }
        }
        let own = self.side.sample();
        if self.own_implausible.is_none() {
            if let Err(v) = self.bounds.check(own.q.as_slice(), own.qd.as_slice()) {
                let joint = v.joint + 1;
                self.own_implausible = Some(OwnStateImplausible {
                    tick: slot.index,
                    t_s: t,
                    joint,
                    field: v.field,
                    value: v.value.is_finite().then_some(v.value),
                });
                out.events.push(Event::OwnStateImplausible { tick: slot.index, joint, field: v.field, value: v.value });
                if let Some(c) = self.watchdog.latch_safe(slot.index) {
                    out.events.push(Event::Link(c));
                }
            }
        }
        let (action, change) = if plant_lost {
            self.watchdog.step_safe(slot.index, poll.fresh)
        } else {
            self.watchdog.step(slot.index, poll.fresh)
        };
        if let Some(c) = change {
            out.events.push(Event::Link(c));
        }
        let safe = || actuate(&(-own.qd * self.safe_damping), &self.tau_max);
        let drive = match action {
            Action::Control => Drive::Control,
            Action::Safe => Drive::Safe(safe()),
            Action::ResetAndBlend(alpha) => Drive::Recover { alpha, reset: true, safe: safe() },
            Action::Blend(alpha) => Drive::Recover { alpha, reset: false, safe: safe() },
        };
        // The send time of the sample in use, for a wave exchange's estimated rate gain (sender
        // clock, s).
        let send_time = heard.remote_timestamp_ns.map(|ns| ns as f64 * 1e-9);
        let remote = Remote::new(heard.remote, send_time);
        let step = match &mut self.plant {
            Some(p) => {
                let step = self.side.step_measured(t, &remote, drive, &measured_qdd);
                p.command(slot.index, now_ns, &step.record.command.tau);
                step
            }
            None => match self.side.step(t, &remote, drive) {
                Ok(s) => s,
                Err(_) => {
                    self.fail(slot.index, &mut out);
                    return out;
                }
            },
        };
        out.transmit = self.outbox.transmit(&step.sent, step.sent_energy.as_ref(), now_ns, &heard, tx);
        let record = step.record;
        self.last_tau = record.command.tau;
        self.lateness.record(slot.lateness_ns);
        if slot.index >= self.half_tick {
            self.errors.add(record.error.iter().copied());
        }
        self.torques.add(record.command.tau.iter().copied());
        let view = NodeRow {
            record,
            remote_timestamp_s: send_time.unwrap_or(f64::NAN),
            lateness_us: slot.lateness_ns as f64 / 1000.0,
            skipped: slot.skipped as f64,
            fresh: if poll.fresh { 1.0 } else { 0.0 },
            state: self.watchdog.state() as u8 as f64,
        };
        let mut row = Row::default();
        self.columns.fill(&view, &mut row);
        out.row = Some(row);
        out
    }

    fn fail(&mut self, tick: u64, out: &mut TickOut) {
        self.failed = true;
        out.events.push(Event::PlantFailure { tick });
    }

    /// Whether the datagram of the last tick left (peer unreachable, buffer full: a send error).
    pub fn record_send(&mut self, delivered: bool) {
        self.outbox.record_send(delivered);
    }

    /// The plant failed numerically: the node stops.
    pub fn failed(&self) -> bool {
        self.failed
    }

    pub fn role(&self) -> SideName {
        self.role
    }

    pub fn side(&self) -> &Side<N, R> {
        &self.side
    }

    /// The link's sending half.
    pub fn outbox(&self) -> &Outbox {
        &self.outbox
    }

    /// The last snapshot of the receiving half the tick took.
    pub fn heard(&self) -> &Heard<N> {
        &self.heard
    }

    pub fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    /// The row's columns (the `samples.csv` header, the recording's layout).
    pub fn columns(&self) -> &Columns<NodeRow<N>> {
        &self.columns
    }

    /// Deadlines skipped so far.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// The lateness of every executed tick.
    pub fn lateness(&self) -> &Histogram {
        &self.lateness
    }

    /// The summary's tracking and timing part, with the receiving half's counters (`endpoint`,
    /// or the inline one if `None`) and the shell's counts of rows and events its queues dropped
    /// (allocates: call it after the run).
    ///
    /// # Panics
    /// With neither an `endpoint` nor an inline one.
    pub fn summary(&self, endpoint: Option<&Endpoint<N>>, dropped_rows: u64, dropped_log_events: u64) -> TickSummary {
        let endpoint = endpoint.or(self.inline.as_ref()).expect("NodeCore::summary needs the endpoint");
        TickSummary {
            ticks: self.lateness.count(),
            tick_lateness_us: self.lateness.summary(),
            overruns: self.overruns,
            packets: endpoint.packet_summary(&self.outbox),
            success_rate_last_100: endpoint.success_rate_last_100(),
            tracking_error: TrackingError::new(self.role, self.errors.rms(), self.errors.max()),
            max_abs_torque_nm: self.torques.max_abs(),
            saturated_fraction: self.torques.saturated_fraction(),
            dropped_rows,
            dropped_log_events,
            plant_failed: self.failed,
            own_state_implausible: self.own_implausible,
            link: self.watchdog.summary(self.dt),
            final_link_state: self.watchdog.state(),
            wave_channel: self.side.channel_energy().map(|e| WaveChannel {
                e_sent_j: e.sent.as_slice().to_vec(),
                peer_e_sent_j: e.credited.as_slice().to_vec(),
                e_recv_j: e.received.as_slice().to_vec(),
                reservoir_j: e.reservoir.as_slice().to_vec(),
                wave_bound: self.side.wave_bound().filter(|b| b.is_finite()),
            }),
            plant: self.plant.as_ref().map(|p| p.summary()),
        }
    }
}

#[cfg(test)]
mod tests;
