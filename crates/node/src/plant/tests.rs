//! A node with an external plant on a fake clock (PLANT-BRIDGE.md, "Timing"): each tick uses the
//! reply to the previous command and sends the torque it applied; a missing reply holds the last
//! state, more than `hold_limit` in a row make the node safe and a reply in time brings it back
//! through the watchdog's recovery; late replies are counted and not used; an implausible state
//! latches the node safe. A slave of the shipped `comparison` scenario with short link
//! thresholds, its master's datagrams arriving every tick, its plant a scripted fake.

use std::net::SocketAddr;
use std::path::Path;

use teleop_bridge::wire::{self, Header, Kind as PlantKind, Message};
use teleop_bridge::{LinkConfig as BridgeConfig, PlantLink};
use teleop_core::{Phantom, SideName};
use teleop_rt::TickSlot;
use teleop_scenario::{Scenario, Setup};
use teleop_wire::{encode, Kind, StateMessage, MAX_DATAGRAM};

use super::ExternalPlant;
use crate::tick::{CoreConfig, Event, NodeCore, TickOut};
use crate::watchdog::LinkState;

const PERIOD_NS: u64 = 2_000_000;
const DT: f64 = 0.002;
const SLAVE_SESSION: u64 = 0x00bb;
const MASTER_SESSION: u64 = 0x00aa;
const BRIDGE_SESSION: u32 = 0x5151;
const HOLD_LIMIT: u32 = 5;
const LINK: &str = "[link]\nhold_after_ms = 10.0\nsafe_after_ms = 20.0\nrecover_ms = 10.0\nstartup_grace_ms = 20.0\n";
const RECOVER: u64 = 5;

fn peer() -> SocketAddr {
    "127.0.0.1:47100".parse().expect("an address")
}

fn scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
    let text = std::fs::read_to_string(&path).expect("reads");
    let cut = text.find("[link]").expect("a [link] table");
    Scenario::from_toml(&format!("{}{LINK}", &text[..cut]), &path).expect("valid")
}

/// The fake plant's state answering command `k` (the state at `t_{k+1}`).
fn plant_state(k: u64) -> ([f64; 3], [f64; 3]) {
    let t = (k + 1) as f64 * DT;
    ([0.1 + 0.05 * t.sin(), 0.1, -0.1 + 0.01 * t], [0.05 * t.cos(), 0.0, 0.01])
}

struct Slave {
    core: NodeCore<3, Phantom>,
    tx: [u8; MAX_DATAGRAM],
    k: u64,
}

impl Slave {
    /// A slave whose plant welcomed it with the state `plant_state` gives for the tick before 0.
    fn new() -> Slave {
        let s = scenario();
        let Setup::Phantom(sides) = &s.setup else { panic!("a PHANToM scenario") };
        let config =
            CoreConfig { role: SideName::Slave, session_id: SLAVE_SESSION, peer: peer(), accept_from: None, key: None };
        let (core, endpoint) = NodeCore::new(&s, sides, s.require_controller("paper").expect("paper"), config);
        let mut cfg = BridgeConfig::for_period(s.joint_names.clone(), PERIOD_NS);
        cfg.hold_limit = HOLD_LIMIT;
        let mut link = PlantLink::<3>::new(cfg, BRIDGE_SESSION).expect("valid");
        let mut buf = [0u8; wire::MAX_LEN];
        assert_eq!(link.poll_hello(0, &mut buf).expect("encodes").map(|n| n > 0), Some(true));
        let (q, qd) = plant_state(u64::MAX); // any state: the welcome's
        let header = Header { kind: PlantKind::Welcome, joints: 3, session: BRIDGE_SESSION, seq: 0, time_ns: 0 };
        let n = wire::encode_welcome(&mut buf, header, PERIOD_NS, &["j1", "j2", "j3"], &q, &qd, &[0.0; 3])
            .expect("encodes");
        assert_eq!(link.handle(1_000, &buf[..n]), teleop_bridge::Handled::Welcomed);
        let core = core.inline(endpoint).with_external_plant(ExternalPlant::new(link, peer(), DT));
        Slave { core, tx: [0; MAX_DATAGRAM], k: 0 }
    }

    /// The master's state datagram of this tick (the link stays fresh).
    fn hear_the_master(&mut self) {
        let msg =
            StateMessage::new(Kind::MasterState, MASTER_SESSION, self.k, self.k * PERIOD_NS, &[0.0; 3], &[0.0; 3])
                .expect("valid")
                .echoing(SLAVE_SESSION, 0);
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode(&msg, &mut buf).expect("fits");
        let _ = self.core.handle(self.k * PERIOD_NS + 300, peer(), &buf[..n]);
    }

    /// The plant's reply to the command of the last tick, arriving `after_ns` after that tick.
    fn reply(&mut self, after_ns: u64) -> teleop_bridge::Handled {
        let k = self.k - 1;
        let (q, qd) = plant_state(k);
        let header = Header { kind: PlantKind::MeasuredJs, joints: 3, session: BRIDGE_SESSION, seq: k, time_ns: k };
        let mut buf = [0u8; wire::MAX_LEN];
        let n = wire::encode_measured_js(&mut buf, header, &q, &qd, &[0.0; 3]).expect("encodes");
        self.core.plant_handle(k * PERIOD_NS + 1_000 + after_ns, &buf[..n]).expect("an external plant")
    }

    fn tick(&mut self) -> TickOut {
        self.hear_the_master();
        let slot = TickSlot { index: self.k, deadline_ns: self.k * PERIOD_NS, lateness_ns: 1_000, skipped: 0 };
        let out = self.core.tick_inline(slot, self.k * PERIOD_NS + 1_000, &mut self.tx);
        self.k += 1;
        out
    }

    fn col(&self, out: &TickOut, name: &str) -> f64 {
        let i = self.core.columns().header().iter().position(|h| h == name).unwrap_or_else(|| panic!("no {name}"));
        out.row.expect("a row").values()[i]
    }

    fn q(&self, out: &TickOut) -> [f64; 3] {
        std::array::from_fn(|j| self.col(out, &format!("qs{}", j + 1)))
    }

    /// The `servo_jf` the last tick produced: its seq and effort.
    fn command(&self) -> (u64, [f64; 3]) {
        let d = self.core.plant_datagram().expect("a command");
        match wire::decode(d).expect("decodes") {
            Message::ServoJf { header, effort } => {
                let mut e = [0.0; 3];
                effort.copy_to(&mut e);
                (header.seq, e)
            }
            other => panic!("not a servo_jf: {other:?}"),
        }
    }

    fn counters(&self) -> teleop_bridge::Counters {
        *self.core.external_plant().expect("external").link().counters()
    }
}

fn plant_events(out: &TickOut) -> Vec<Event> {
    out.events.iter().filter(|e| matches!(e, Event::PlantLost { .. } | Event::PlantBack { .. })).collect()
}

#[test]
fn each_tick_uses_the_reply_to_the_last_command_and_sends_the_torque_it_applies() {
    let mut n = Slave::new();
    let first = n.tick();
    let (welcome_q, _) = plant_state(u64::MAX);
    assert_eq!(n.q(&first), welcome_q, "the first tick runs on the welcome's state");
    for k in 1..200u64 {
        assert_eq!(n.reply(400_000), teleop_bridge::Handled::Reply);
        let out = n.tick();
        assert_eq!(n.q(&out), plant_state(k - 1).0, "tick {k} uses the reply to command {}", k - 1);
        let (seq, effort) = n.command();
        assert_eq!(seq, k, "the command of tick {k}");
        let tau: [f64; 3] = std::array::from_fn(|j| n.col(&out, &format!("taus{}", j + 1)));
        assert_eq!(effort, tau, "tick {k}: the command is the applied torque, to the bit");
        assert!(plant_events(&out).is_empty());
    }
    let c = n.counters();
    assert_eq!((c.commands_sent, c.replies, c.missing, c.late, c.losses), (200, 199, 0, 0, 0));
    assert_eq!(n.core.watchdog().state(), LinkState::Tracking);
    let summary = n.core.summary(None, 0, 0);
    let plant = summary.plant.expect("an external plant's summary");
    assert_eq!(plant.round_trip_us.count, 199);
    assert_eq!(plant.round_trip_us.p50, 400.0, "reply 400 us after the command");
}

#[test]
fn missing_replies_hold_then_the_node_goes_safe_and_a_reply_in_time_recovers() {
    let mut n = Slave::new();
    n.tick();
    for _ in 1..20 {
        n.reply(100_000);
        n.tick();
    }
    let held = plant_state(18).0;
    let mut lost_at = None;
    // Silent from command 19 on: ticks 20.. are held; the 6th missing in a row (tick 25) is lost.
    for k in 20..40u64 {
        let out = n.tick();
        assert_eq!(n.q(&out), held, "tick {k} holds the last state");
        if let [Event::PlantLost { tick }] = plant_events(&out)[..] {
            lost_at = Some(tick);
        }
        if k >= 25 {
            assert_eq!(n.core.watchdog().state(), LinkState::Safe, "tick {k}");
        } else {
            assert_eq!(n.core.watchdog().state(), LinkState::Tracking, "tick {k}");
        }
    }
    assert_eq!(lost_at, Some(20 + HOLD_LIMIT as u64));
    n.reply(100_000);
    let out = n.tick();
    assert_eq!(plant_events(&out), vec![Event::PlantBack { tick: 40 }]);
    assert_eq!(n.core.watchdog().state(), LinkState::Recovering);
    for _ in 0..RECOVER {
        n.reply(100_000);
        n.tick();
    }
    assert_eq!(n.core.watchdog().state(), LinkState::Tracking);
    let c = n.counters();
    assert_eq!((c.missing, c.losses, c.recoveries), (20, 1, 1));
    assert!(c.commands_sent - 1 <= c.replies + c.missing && c.replies + c.missing <= c.commands_sent);
}

#[test]
fn late_replies_are_counted_and_not_used_and_the_run_goes_on() {
    let mut n = Slave::new();
    n.tick();
    for k in 1..500u64 {
        // Every 10th reply comes at 90 % of the period, after the 80 % deadline.
        let late = k % 10 == 0;
        let h = n.reply(if late { 1_800_000 } else { 200_000 });
        assert_eq!(h == teleop_bridge::Handled::Dropped(teleop_bridge::Dropped::Late), late, "reply {k}");
        let out = n.tick();
        let want = if late { plant_state(k - 2).0 } else { plant_state(k - 1).0 };
        assert_eq!(n.q(&out), want, "tick {k}");
    }
    let c = n.counters();
    assert_eq!((c.late, c.missing, c.replies, c.losses), (49, 49, 450, 0));
    assert_eq!(n.core.watchdog().state(), LinkState::Tracking);
}

#[test]
fn an_implausible_plant_state_latches_the_node_safe() {
    let mut n = Slave::new();
    n.tick();
    n.reply(100_000);
    n.tick();
    // A reply 50 rad/s fast (the bound is 20).
    let k = n.k - 1;
    let header = Header { kind: PlantKind::MeasuredJs, joints: 3, session: BRIDGE_SESSION, seq: k, time_ns: k };
    let mut buf = [0u8; wire::MAX_LEN];
    let len =
        wire::encode_measured_js(&mut buf, header, &[0.1, 0.1, -0.1], &[0.0, 50.0, 0.0], &[0.0; 3]).expect("encodes");
    n.core.plant_handle(k * PERIOD_NS + 100_000, &buf[..len]);
    let out = n.tick();
    assert!(
        out.events.iter().any(|e| matches!(e, Event::OwnStateImplausible { joint: 2, .. })),
        "{:?}",
        out.events.iter().collect::<Vec<_>>()
    );
    assert_eq!(n.core.watchdog().state(), LinkState::Safe);
    assert!(n.core.watchdog().latched());
}
