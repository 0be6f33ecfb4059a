//! The simulation's side of P+d and wave variables: the wave scheme's look-up-then-send
//! order (docs/CONTROLLERS.md 2.6, 2.10-5), its energy accounts tick by tick, and P+d and wave on
//! every PHANToM scenario.

use std::path::{Path, PathBuf};

use teleop_core::{Phantom, TickRecord, Vector};
use teleop_scenario::{Scenario, Setup};
use teleop_sim::{simulate, Pair};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{name}.toml"))
}

/// `free-motion` with both delays zero (and 2 s).
fn zero_delay() -> Scenario {
    let text = std::fs::read_to_string(config("free-motion")).expect("read");
    let zero = r#"{ kind = "constant", delay_s = 0.0 }"#;
    let text: String = text
        .lines()
        .map(|l| {
            if l.starts_with("master_to_slave =") {
                format!("master_to_slave = {zero}\n")
            } else if l.starts_with("slave_to_master =") {
                format!("slave_to_master = {zero}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let mut s = Scenario::from_toml(&text, &config("free-motion")).expect("valid");
    s.set_duration(2.0).expect("duration");
    s
}

fn pair(s: &Scenario, name: &str) -> Pair<3, Phantom> {
    let Setup::Phantom(sides) = &s.setup else { panic!("a PHANToM scenario") };
    Pair::new(s, sides, s.require_controller(name).expect("the scenario has the controller"))
}

/// With `T = 0`, a wave side's sample at tick `k` is the other's of tick `k - 1` (its position
/// and its outgoing wave): no algebraic loop; before any, the other's initial position and a zero
/// wave. The state controllers keep MODEL.md's order: at `T = 0` they use the other's tick-`k`
/// state.
#[test]
fn wave_looks_up_before_it_sends_and_state_controllers_do_not() {
    let s = zero_delay();
    let mut p = pair(&s, "wave");
    let mut prev: Option<(TickRecord<3>, TickRecord<3>)> = None;
    for k in 0..s.ticks() {
        let (m, sl) = p.step().map(|(m, s)| (m.record, s.record)).expect("plant");
        match prev {
            None => {
                assert_eq!(sl.remote.q, Vector::<3>::zeros(), "the master's initial position");
                assert_eq!(sl.remote.qd, Vector::<3>::zeros(), "a zero wave before any sample");
                assert_eq!(m.remote.q, Vector::<3>::from([0.1, 0.1, -0.1]), "the slave's initial position");
            }
            Some((pm, ps)) => {
                assert_eq!(sl.remote.q, pm.state.q, "tick {k}: the master's position of tick k - 1");
                assert_eq!(m.remote.q, ps.state.q, "tick {k}: the slave's position of tick k - 1");
            }
        }
        // The second field is a wave, not the velocity (the robots move from tick 1 on).
        if let Some((pm, _)) = prev.filter(|_| k > 10) {
            assert_ne!(sl.remote.qd, pm.state.qd, "tick {k}");
        }
        prev = Some((m, sl));
    }
    let mut p = pair(&s, "pd");
    for k in 0..50 {
        let (m, sl) = p.step().map(|(m, s)| (m.record, s.record)).expect("plant");
        assert_eq!(sl.remote.q, m.state.q, "tick {k}: pd at T = 0 uses the master's state of this tick");
        assert_eq!(sl.remote.qd, m.state.qd, "tick {k}");
    }
}

/// The energy guard at every tick, on the paper's delays: each receiver's `E_recv` is at most
/// the sender's `E_sent` per joint, and the reservoir never goes negative; the credits are the
/// sender's exact cumulative energy, so the reservoir is what was sent but not yet used.
#[test]
fn wave_energy_accounts_every_tick() {
    let s = Scenario::load(&config("comparison")).expect("loads");
    let mut p = pair(&s, "wave");
    let mut least = f64::INFINITY;
    for _ in 0..s.ticks() {
        p.step().expect("plant");
        let em = p.master.channel_energy().expect("wave accounts");
        let es = p.slave.channel_energy().expect("wave accounts");
        for i in 0..3 {
            least = least.min(es.sent[i] - em.received[i]).min(em.sent[i] - es.received[i]);
            assert!(em.reservoir[i] >= 0.0 && es.reservoir[i] >= 0.0, "{em:?} {es:?}");
        }
    }
    assert!(least >= 0.0, "least E_sent - E_recv {least:e}");
    let em = p.master.channel_energy().expect("accounts");
    assert!(em.received.min() > 1e-4, "the channel carried energy: {em:?}");
}

/// P+d and wave run every PHANToM scenario to the end within the actuator bound, with bounded
/// tracking (the sync error's RMS below 0.25 rad on every joint; the figures are in the README).
#[test]
fn pd_and_wave_on_every_phantom_scenario() {
    for name in ["comparison", "comparison-nopayload", "free-motion", "obstacle"] {
        let s = Scenario::load(&config(name)).expect("loads");
        assert_eq!(s.controller_names(), ["paper", "baseline", "pd", "wave"]);
        for kind in ["pd", "wave"] {
            let run = simulate(&s, kind).expect("the scenario has the controller").summary;
            assert_eq!(run.failure, None, "{name} {kind:?}");
            assert!(run.gains_proven, "{name} {kind:?}");
            assert!(run.rms_sync_error_rad.iter().all(|e| *e < 0.25), "{name} {kind:?}: {:?}", run.rms_sync_error_rad);
            for tau in run.max_abs_torque_nm.master.iter().chain(&run.max_abs_torque_nm.slave) {
                assert!(*tau <= s.tau_max_nm, "{name} {kind:?}: {tau}");
            }
        }
    }
    let planar = Scenario::load(&config("planar-free-motion")).expect("loads");
    assert_eq!(planar.controller_names(), ["paper", "baseline"]);
    assert!(planar.require_controller("wave").is_err());
}
