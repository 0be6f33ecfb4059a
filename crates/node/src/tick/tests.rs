//! The node core on a fake clock: every watchdog transition at its exact tick, the safe
//! torque and the recovery's blend to the bit, skipped deadlines, the plausibility latch, and both
//! exchanges (state and wave) on the wire. A master of the shipped `comparison` scenario (the
//! paper's controller unless a test says otherwise) with short link thresholds, fed datagrams a
//! slave would send.

use std::net::SocketAddr;
use std::path::Path;

use teleop_core::controller::actuate;
use teleop_core::saturation::smooth;
use teleop_core::{Phantom, Vector};
use teleop_rt::TickSlot;
use teleop_scenario::{Scenario, Setup};
use teleop_wire::{decode, encode, Kind, StateMessage, MAX_DATAGRAM};

use super::*;
use crate::watchdog::LinkState;

const PERIOD_NS: u64 = 2_000_000;
const DT: f64 = 0.002;
const MASTER_SESSION: u64 = 0x00aa;
const SLAVE_SESSION: u64 = 0x00bb;
/// The link thresholds of the tests (ticks at 500 Hz): hold after 5, safe after 10, recover over
/// 5, startup grace 10.
const LINK: &str = "[link]\nhold_after_ms = 10.0\nsafe_after_ms = 20.0\nrecover_ms = 10.0\nstartup_grace_ms = 20.0\n";
const HOLD: u64 = 5;
const SAFE: u64 = 10;
const RECOVER: u64 = 5;
const GRACE: u64 = 10;

fn peer() -> SocketAddr {
    "127.0.0.1:47200".parse().expect("an address")
}

/// `comparison` with the tests' link thresholds and `extra` TOML appended.
fn scenario(extra: &str) -> Scenario {
    with_link(LINK, extra)
}

/// `comparison` with the `[link]` table `link` and `extra` appended.
fn with_link(link: &str, extra: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
    let text = std::fs::read_to_string(&path).expect("reads");
    let cut = text.find("[link]").expect("the scenario has a [link] table");
    Scenario::from_toml(&format!("{}{link}{extra}", &text[..cut]), &path).expect("valid")
}

/// A master core of `s` running `controller`, keyless.
struct Master {
    core: NodeCore<3, Phantom>,
    tx: [u8; MAX_DATAGRAM],
    /// The next tick.
    k: u64,
    /// Each tick's output, in order.
    outs: Vec<TickOut>,
}

impl Master {
    fn new(s: &Scenario, controller: &str) -> Master {
        let Setup::Phantom(sides) = &s.setup else { panic!("a PHANToM scenario") };
        let config = CoreConfig {
            role: SideName::Master,
            session_id: MASTER_SESSION,
            peer: peer(),
            accept_from: None,
            key: None,
        };
        let c = s.require_controller(controller).expect("the scenario has it");
        let (core, endpoint) = NodeCore::new(s, sides, c, config);
        Master { core: core.inline(endpoint), tx: [0; MAX_DATAGRAM], k: 0, outs: Vec::new() }
    }

    /// A slave datagram of `kind` with sequence `seq`, sent at tick `seq`, handled now (a wave
    /// kind claims `E_sent` 0).
    fn receive(&mut self, kind: Kind, seq: u64, q: [f64; 3], second: [f64; 3]) -> Result<Received, Reject> {
        self.receive_claiming(kind, seq, q, second, [0.0; 3])
    }

    /// As [`Master::receive`], a wave kind claiming `E_sent` = `energy`.
    fn receive_claiming(
        &mut self,
        kind: Kind,
        seq: u64,
        q: [f64; 3],
        second: [f64; 3],
        energy: [f64; 3],
    ) -> Result<Received, Reject> {
        let msg = StateMessage::new(kind, SLAVE_SESSION, seq, seq * PERIOD_NS, &q, &second)
            .expect("a valid message")
            .echoing(MASTER_SESSION, 0)
            .with_energy(&energy)
            .expect("3 joints");
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode(&msg, &mut buf).expect("fits");
        self.core.handle(self.k * PERIOD_NS + 500, peer(), &buf[..n])
    }

    /// A slave state datagram of the current tick (a still slave at `q`).
    fn state_from_slave(&mut self, q: [f64; 3]) {
        let seq = self.k;
        assert!(self.receive(Kind::SlaveState, seq, q, [0.0; 3]).is_ok());
    }

    /// The next tick, after `skipped` missed deadlines; its output.
    fn tick_skipping(&mut self, skipped: u64) -> TickOut {
        self.k += skipped;
        let slot = TickSlot { index: self.k, deadline_ns: self.k * PERIOD_NS, lateness_ns: 1_000, skipped };
        let out = self.core.tick_inline(slot, self.k * PERIOD_NS + 1_000, &mut self.tx);
        if let Some(t) = out.transmit {
            assert_eq!(t.destination, peer());
            self.core.record_send(true);
        }
        self.k += 1;
        self.outs.push(out);
        out
    }

    fn tick(&mut self) -> TickOut {
        self.tick_skipping(0)
    }

    /// The value of column `name` in a tick's row.
    fn col(&self, out: &TickOut, name: &str) -> f64 {
        let i = self.core.columns().header().iter().position(|h| h == name).unwrap_or_else(|| panic!("no {name}"));
        out.row.expect("a row").values()[i]
    }

    fn cols(&self, out: &TickOut, stem: &str) -> Vector<3> {
        Vector::<3>::from_fn(|j, _| self.col(out, &format!("{stem}{}", j + 1)))
    }

    fn state(&self) -> LinkState {
        self.core.watchdog().state()
    }

    /// The link transitions a tick reported.
    fn transitions(out: &TickOut) -> Vec<(LinkState, LinkState)> {
        out.events
            .iter()
            .filter_map(|e| match e {
                Event::Link(t) => Some((t.from, t.to)),
                _ => None,
            })
            .collect()
    }
}

/// The safe state's torque for a measured velocity: `clip(P(-B qdot / tau_M))`, `B` the
/// scenario's `[link] safe_damping_nms_per_rad` (0.08 by default), `tau_M = 0.2`.
fn safe_torque(dq: &Vector<3>) -> Vector<3> {
    actuate(&(-dq * 0.08), &Vector::repeat(0.2)).tau
}

#[test]
fn a_silent_peer_is_tracked_through_the_startup_grace_then_the_node_goes_safe() {
    let s = scenario("");
    let mut m = Master::new(&s, "paper");
    for k in 0..GRACE {
        let out = m.tick();
        assert_eq!(m.state(), LinkState::Tracking, "tick {k}");
        assert!(Master::transitions(&out).is_empty(), "tick {k}");
        assert_eq!(m.col(&out, "fresh"), 0.0);
        assert!(m.col(&out, "remote_timestamp_s").is_nan(), "no sample yet: NaN");
        // The slave's initial state stands in for it.
        assert_eq!(m.cols(&out, "qs"), Vector::<3>::new(0.1, 0.1, -0.1));
    }
    let out = m.tick();
    assert_eq!(Master::transitions(&out), [(LinkState::Tracking, LinkState::Safe)], "at the end of the grace");
    assert_eq!(m.col(&out, "state"), LinkState::Safe as u8 as f64);
    for _ in 0..20 {
        let out = m.tick();
        assert_eq!(m.state(), LinkState::Safe);
        assert_eq!(m.cols(&out, "taum"), safe_torque(&m.cols(&out, "dqm")), "damping only, to the bit");
        assert!(out.transmit.is_some(), "a safe node still sends its state");
    }
    let summary = m.core.summary(None, 0, 0);
    assert_eq!((summary.link.states.safe.entries, summary.final_link_state), (1, LinkState::Safe));
    assert_eq!(summary.ticks, m.k);
}

/// Tracking, hold (the last sample kept), safe, recovering (reset, then the ramp), tracking: each
/// at its exact tick, the safe torque and the blend reproduced bit for bit.
#[test]
fn every_watchdog_transition_at_its_tick_with_the_blend_to_the_bit() {
    let s = scenario("");
    let mut m = Master::new(&s, "paper");
    let q_s = [0.05, 0.02, -0.03];
    for _ in 0..30 {
        m.state_from_slave(q_s);
        let out = m.tick();
        assert_eq!((m.state(), m.col(&out, "fresh")), (LinkState::Tracking, 1.0));
        assert_eq!(m.col(&out, "remote_timestamp_s"), (m.k - 1) as f64 * PERIOD_NS as f64 * 1e-9);
    }
    // The peer falls silent after tick 29: ticks 30.. have no fresh sample.
    let last_fresh = m.k - 1;
    let mut seen = Vec::new();
    while m.state() != LinkState::Safe {
        let out = m.tick();
        assert_eq!(m.cols(&out, "qs"), Vector::<3>::from(q_s), "the last sample is held");
        assert_eq!(m.col(&out, "fresh"), 0.0);
        for t in Master::transitions(&out) {
            seen.push((m.k - 1 - last_fresh, t));
        }
    }
    assert_eq!(
        seen,
        [(HOLD + 1, (LinkState::Tracking, LinkState::Hold)), (SAFE + 1, (LinkState::Hold, LinkState::Safe))],
        "silent ticks at each transition"
    );
    for _ in 0..7 {
        let out = m.tick();
        assert_eq!(m.cols(&out, "taum"), safe_torque(&m.cols(&out, "dqm")));
    }
    // The estimates are frozen while safe (the controller is not updated).
    let w_safe = m.col(m.outs.last().expect("a tick"), "wm1");
    assert_eq!(m.col(&m.outs[m.outs.len() - 3], "wm1"), w_safe);

    // The peer is back: recovering, the controller reset, the torque ramped from safe.
    m.state_from_slave(q_s);
    let out = m.tick();
    assert_eq!(Master::transitions(&out), [(LinkState::Safe, LinkState::Recovering)]);
    assert_eq!((m.col(&out, "wm1"), m.col(&out, "wm2")), (0.1, 0.1), "the estimates start again");
    assert_eq!(m.cols(&out, "taum"), safe_torque(&m.cols(&out, "dqm")), "alpha 0: the safe torque exactly");
    for done in 1..RECOVER {
        m.state_from_slave(q_s);
        let out = m.tick();
        assert_eq!(m.state(), LinkState::Recovering);
        let a = done as f64 / RECOVER as f64;
        let (taubar, safe) = (m.cols(&out, "taubarm"), safe_torque(&m.cols(&out, "dqm")));
        let blend = Vector::<3>::from_fn(|i, _| smooth(taubar[i], 0.2) * a + safe[i] * (1.0 - a));
        assert_eq!(m.cols(&out, "taum"), blend, "alpha {a}");
    }
    m.state_from_slave(q_s);
    let out = m.tick();
    assert_eq!(Master::transitions(&out), [(LinkState::Recovering, LinkState::Tracking)]);
    let taubar = m.cols(&out, "taubarm");
    assert_eq!(m.cols(&out, "taum"), taubar.map(|x| smooth(x, 0.2)), "the controller's torque alone");
    let link = m.core.summary(None, 0, 0).link;
    assert_eq!((link.transitions, link.states.recovering.ticks), (4, RECOVER));
}

/// A fresh sample during hold goes straight back to tracking; silence during a recovery longer
/// than the hold threshold goes back to hold and safe.
#[test]
fn hold_back_to_tracking_and_a_recovery_interrupted() {
    let long_recovery = LINK.replace("recover_ms = 10.0", "recover_ms = 40.0");
    let s = with_link(&long_recovery, "");
    let mut m = Master::new(&s, "paper");
    m.state_from_slave([0.0; 3]);
    m.tick();
    for _ in 0..=HOLD {
        m.tick();
    }
    assert_eq!(m.state(), LinkState::Hold);
    m.state_from_slave([0.0; 3]);
    let out = m.tick();
    assert_eq!(Master::transitions(&out), [(LinkState::Hold, LinkState::Tracking)]);
    while m.state() != LinkState::Safe {
        m.tick();
    }
    m.state_from_slave([0.0; 3]);
    m.tick();
    assert_eq!(m.state(), LinkState::Recovering);
    let mut to = Vec::new();
    for _ in 0..=SAFE {
        to.extend(Master::transitions(&m.tick()).into_iter().map(|(_, to)| to));
    }
    assert_eq!(to, [LinkState::Hold, LinkState::Safe], "a silent recovery holds, then goes safe");
}

/// Skipped deadlines: counted, reported, and the plant coasts over them with the last torque
/// held, exactly as stepping it by hand does.
#[test]
fn skipped_deadlines_coast_the_plant_with_the_last_torque() {
    let s = scenario("");
    let mut m = Master::new(&s, "paper");
    for _ in 0..20 {
        m.state_from_slave([0.0; 3]);
        m.tick();
    }
    let held = m.cols(m.outs.last().expect("a tick"), "taum");
    let mut plant = m.core.side().plant.clone();
    for j in 0..3 {
        plant.step((m.k + j) as f64 * DT, &held, DT).expect("steps");
    }
    m.state_from_slave([0.0; 3]);
    let out = m.tick_skipping(3);
    assert_eq!(m.col(&out, "t"), (m.k - 1) as f64 * DT, "the row of the tick after the gap");
    assert_eq!(m.col(&out, "skipped"), 3.0);
    assert_eq!(m.cols(&out, "qm"), plant.state.q, "coasted with the held torque");
    assert_eq!(m.cols(&out, "dqm"), plant.state.qd);
    let overrun = out.events.iter().find(|e| matches!(e, Event::Overrun { .. }));
    assert_eq!(overrun, Some(Event::Overrun { tick: m.k - 1, skipped: 3, lateness_us: 1 }));
    let summary = m.core.summary(None, 0, 0);
    assert_eq!((summary.overruns, summary.ticks), (3, 21), "skipped deadlines are not ticks");
}

/// The node's own state outside the plausibility bounds: safe at once and for the rest of the
/// run, whatever the peer sends.
#[test]
fn the_plausibility_latch_holds_the_node_safe_for_good() {
    // The operator's torque moves the master faster than 0.01 rad/s within a few ticks.
    let s = scenario("[plausibility]\nmax_speed_rad_s = 0.01\n");
    let mut m = Master::new(&s, "paper");
    let mut latched_at = None;
    for _ in 0..200 {
        m.state_from_slave([0.0; 3]);
        let out = m.tick();
        if let Some(Event::OwnStateImplausible { tick, joint, .. }) =
            out.events.iter().find(|e| matches!(e, Event::OwnStateImplausible { .. }))
        {
            assert!(latched_at.is_none(), "reported once");
            assert!(m.cols(&out, "dqm")[joint - 1].abs() > 0.01);
            assert_eq!(Master::transitions(&out), [(LinkState::Tracking, LinkState::Safe)]);
            latched_at = Some(tick);
        }
        if latched_at.is_some() {
            assert_eq!(m.state(), LinkState::Safe, "fresh samples do not bring it back");
            assert_eq!(m.cols(&out, "taum"), safe_torque(&m.cols(&out, "dqm")));
        }
    }
    let tick = latched_at.expect("the bound is crossed");
    let summary = m.core.summary(None, 0, 0);
    let own = summary.own_state_implausible.expect("recorded");
    assert_eq!((own.tick, own.t_s), (tick, tick as f64 * DT));
    assert_eq!(summary.link.states.safe.entries, 1);
}

/// A state exchange: the datagram of each tick is the measured state at the start of the tick,
/// stamped with the tick's clock reading, one sequence number per tick; the other family is
/// refused.
#[test]
fn a_state_node_sends_its_measured_state_and_refuses_waves() {
    let s = scenario("");
    let mut m = Master::new(&s, "paper");
    assert!(matches!(m.receive(Kind::SlaveWave, 0, [0.0; 3], [0.0; 3]), Err(Reject::Kind)));
    for k in 0..5 {
        m.state_from_slave([0.0; 3]);
        let out = m.tick();
        let t = out.transmit.expect("a datagram");
        let msg = decode(&m.tx[..t.len]).expect("decodes");
        assert_eq!((msg.kind, msg.sequence, msg.timestamp_ns), (Kind::MasterState, k, k * PERIOD_NS + 1_000));
        assert_eq!(msg.echo_session, SLAVE_SESSION);
        assert_eq!(msg.q(), m.cols(&out, "qm").as_slice());
        assert_eq!(msg.qd(), m.cols(&out, "dqm").as_slice());
    }
    assert_eq!(m.core.endpoint().expect("inline").rejections().kind, 1);
    assert!(m.core.side().channel_energy().is_none());
}

/// A wave exchange: the channel's credit is the sender's claim (`E_sent`) of the newest fresh
/// datagram, the remote columns hold the incoming wave, the node sends `(q, outgoing wave)` of
/// kind 3 with its own `E_sent`, and a zero wave while safe; state datagrams are refused.
#[test]
fn a_wave_node_credits_the_senders_claim_and_sends_a_zero_wave_while_safe() {
    let s = scenario("");
    let mut m = Master::new(&s, "wave");
    assert_eq!(m.core.columns().header().iter().filter(|h| h.starts_with("waves")).count(), 3);
    let w = [0.03, -0.02, 0.01];
    let mut credit = Vector::<3>::zeros();
    for k in 0..40u64 {
        credit += Vector::<3>::from(w).map(|x| 0.5 * x * x * DT);
        let claim: [f64; 3] = credit.into();
        assert!(m.receive_claiming(Kind::SlaveWave, k, [0.0; 3], w, claim).is_ok());
        // A duplicate is not fresh: its claim is not taken, however large.
        let _ = m.receive_claiming(Kind::SlaveWave, k, [0.0; 3], w, [1e-3; 3]);
        let out = m.tick();
        assert_eq!(m.cols(&out, "waves"), Vector::<3>::from(w));
        let msg = decode(&m.tx[..out.transmit.expect("a datagram").len]).expect("decodes");
        assert_eq!(msg.kind, Kind::MasterWave);
        let own = m.core.side().channel_energy().expect("a wave channel").sent;
        assert_eq!(msg.energy(), own.as_slice(), "tick {k}: the datagram claims this side's E_sent");
        if k > 2 {
            assert!(msg.qd().iter().any(|x| *x != 0.0), "tick {k}: a tracking wave node sends its wave");
        }
    }
    assert!(matches!(m.receive(Kind::SlaveState, 40, [0.0; 3], [0.0; 3]), Err(Reject::Kind)));
    let channel = m.core.side().channel().wave().expect("a wave channel");
    assert_eq!(channel.receiver().credited(), credit, "the newest fresh claim is the credit");
    assert!(channel.receiver().received().iter().zip(credit.iter()).all(|(r, c)| r <= c), "E_recv <= credit");
    while m.state() != LinkState::Safe {
        m.tick();
    }
    let sent = m.core.side().channel_energy().expect("a wave channel").sent;
    for _ in 0..5 {
        let out = m.tick();
        let msg = decode(&m.tx[..out.transmit.expect("a datagram").len]).expect("decodes");
        assert_eq!(msg.qd(), [0.0; 3], "a safe wave node sends a zero wave");
        assert_eq!(msg.q(), m.cols(&out, "qm").as_slice());
    }
    assert_eq!(m.core.side().channel_energy().expect("a wave channel").sent, sent, "a zero wave sends no energy");
}

/// A keyless node hearing a keyed peer: every datagram refused as `unexpected_tag`, reported as
/// such and as the tick's last rejection; a new peer session is reported once.
#[test]
fn rejections_and_sessions_are_reported_as_events() {
    let s = scenario("");
    let mut m = Master::new(&s, "paper");
    let msg = StateMessage::new(Kind::SlaveState, SLAVE_SESSION, 0, 0, &[0.0; 3], &[0.0; 3])
        .expect("valid")
        .echoing(MASTER_SESSION, 0);
    let mut buf = [0u8; MAX_DATAGRAM];
    let n = teleop_wire::encode_authenticated(&msg, &teleop_wire::Key::new([1; 32]), &mut buf).expect("fits");
    assert_eq!(m.core.handle(0, peer(), &buf[..n]), Err(Reject::UnexpectedTag));
    let out = m.tick();
    let events: Vec<Event> = out.events.iter().collect();
    assert!(events.contains(&Event::UnexpectedTag { total: 1 }), "{events:?}");
    assert!(events.contains(&Event::Rejected { reason: Reject::UnexpectedTag, total: 1 }), "{events:?}");
    m.state_from_slave([0.0; 3]);
    let out = m.tick();
    let events: Vec<Event> = out.events.iter().collect();
    assert!(events.contains(&Event::PeerSession { id: SLAVE_SESSION }), "{events:?}");
    assert!(events.contains(&Event::FirstSample { tick: 1 }), "{events:?}");
    m.state_from_slave([0.0; 3]);
    assert!(m.tick().events.is_empty(), "nothing new to report");
}

/// A flood of datagrams that fail authentication, interleaved with the slave's genuine ones at
/// random places, through the receiving half on its own (as the receiver thread runs it: each
/// datagram judged, then published into the slot the tick takes): every forged datagram is
/// counted `bad_tag`, every genuine one is taken and used at the next tick, none is lost, and the
/// link tracks throughout.
#[test]
fn a_flood_interleaved_with_the_peers_datagrams_costs_the_link_nothing() {
    use crate::link::HeardSlot;
    let s = scenario("");
    let Setup::Phantom(sides) = &s.setup else { panic!("a PHANToM scenario") };
    let key = teleop_wire::Key::new([7; 32]);
    let config = CoreConfig {
        role: SideName::Master,
        session_id: MASTER_SESSION,
        peer: peer(),
        accept_from: None,
        key: Some(key.clone()),
    };
    let (mut core, mut endpoint) = NodeCore::new(&s, sides, s.require_controller("paper").expect("has it"), config);
    let slot = HeardSlot::new(endpoint.snapshot());
    let forger = teleop_wire::Key::new([8; 32]);
    let (ticks, per_tick) = (300u64, 40u64);
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut buf = [0u8; MAX_DATAGRAM];
    let mut tx = [0u8; MAX_DATAGRAM];
    let mut forged_seq = 1_000_000u64;
    for k in 0..ticks {
        // The slave's sample of tick k, at a random place among the tick's forged datagrams.
        let q = [0.001 * k as f64, -0.0005 * k as f64, 0.002];
        let genuine_at = next() % (per_tick + 1);
        for i in 0..=per_tick {
            let now = k * PERIOD_NS + 10_000 + i * (PERIOD_NS - 20_000) / (per_tick + 1);
            let (msg, key, expect) = if i == genuine_at {
                (StateMessage::new(Kind::SlaveState, SLAVE_SESSION, k, k * PERIOD_NS, &q, &[0.0; 3]), &key, true)
            } else {
                // Well-formed, from the slave's address, naming the slave's session, the current
                // echo and a newer sequence number: only the tag is wrong.
                forged_seq += 1;
                let f = [f64::from(next() as u16) * 1e-5; 3];
                (
                    StateMessage::new(Kind::SlaveState, SLAVE_SESSION, forged_seq, k * PERIOD_NS, &f, &[0.0; 3]),
                    &forger,
                    false,
                )
            };
            // The slave echoes the master's session and its current challenge.
            let msg = msg.expect("valid").echoing(MASTER_SESSION, endpoint.challenge());
            let n = teleop_wire::encode_authenticated(&msg, key, &mut buf).expect("fits");
            let r = endpoint.handle(now, peer(), &buf[..n]);
            if expect {
                assert!(r.is_ok(), "tick {k}: the slave's datagram refused: {r:?}");
            } else {
                assert_eq!(r, Err(Reject::BadTag), "tick {k}, datagram {i}");
            }
            slot.publish(endpoint.take_heard());
        }
        let heard = slot.try_take().expect("no receiver holds the slot");
        let tick = k + 1;
        let slot_at = TickSlot { index: tick, deadline_ns: tick * PERIOD_NS, lateness_ns: 1_000, skipped: 0 };
        let out = core.tick(slot_at, tick * PERIOD_NS + 1_000, heard, &mut tx);
        assert!(out.transmit.is_some(), "tick {tick} sends");
        core.record_send(true);
        assert_eq!(core.watchdog().state(), LinkState::Tracking, "tick {tick}");
        let cols = core.columns().header();
        let row = out.row.expect("a row");
        for (j, qj) in q.iter().enumerate() {
            let i = cols.iter().position(|h| *h == format!("qs{}", j + 1)).expect("a column");
            assert_eq!(row.values()[i], *qj, "tick {tick}: the slave's newest sample is the one in use");
        }
    }
    assert_eq!(endpoint.rejections().get(Reject::BadTag), ticks * per_tick);
    assert_eq!(endpoint.rejections().total(), ticks * per_tick, "nothing else refused");
    let counts = endpoint.counts();
    assert_eq!((counts.received, counts.lost), (ticks, 0));
}
