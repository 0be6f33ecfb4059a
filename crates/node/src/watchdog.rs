//! The link watchdog: on the time since the last fresh remote sample, `tracking`, then `hold`
//! (keep the last remote sample), then `safe` (damping only through the saturation, filter and
//! estimates frozen), and back through `recovering` (filter reset, torque ramp from the safe
//! torque to the controller's over `recover_ms`) when fresh samples return.
//!
//! Pure and clocked by tick indices, so it is unit-tested without sockets; it allocates nothing.

use serde::{Deserialize, Serialize};

use crate::summary::{LinkSummary, PerState, StateSummary, TransitionRecord};

/// The link state of a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkState {
    Tracking = 0,
    Hold = 1,
    Safe = 2,
    Recovering = 3,
}

impl LinkState {
    pub const ALL: [LinkState; 4] = [LinkState::Tracking, LinkState::Hold, LinkState::Safe, LinkState::Recovering];

    pub fn as_str(self) -> &'static str {
        match self {
            LinkState::Tracking => "tracking",
            LinkState::Hold => "hold",
            LinkState::Safe => "safe",
            LinkState::Recovering => "recovering",
        }
    }
}

/// What the tick should do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Run the controller on the (possibly held) remote sample.
    Control,
    /// Damping only; the controller's state is left untouched.
    Safe,
    /// Reset the controller's filter and estimates, then blend (alpha 0).
    ResetAndBlend(f64),
    /// Blend controller torque with the safe torque: `alpha` of the controller's.
    Blend(f64),
}

/// A state change, for the log and the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    pub tick: u64,
    pub from: LinkState,
    pub to: LinkState,
}

/// Thresholds in ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Thresholds {
    pub hold_after: u64,
    pub safe_after: u64,
    pub recover: u64,
    pub startup_grace: u64,
}

impl Thresholds {
    /// From milliseconds at a tick period.
    pub fn from_ms(hold_ms: f64, safe_ms: f64, recover_ms: f64, grace_ms: f64, period_s: f64) -> Self {
        let ticks = |ms: f64| (ms * 1e-3 / period_s).round().max(0.0) as u64;
        Thresholds {
            hold_after: ticks(hold_ms),
            safe_after: ticks(safe_ms),
            recover: ticks(recover_ms),
            startup_grace: ticks(grace_ms),
        }
    }
}

/// Most transitions kept for the summary (the count of all is kept apart).
pub const KEPT_TRANSITIONS: usize = 64;

/// The watchdog.
#[derive(Debug, Clone)]
pub struct Watchdog {
    th: Thresholds,
    state: LinkState,
    last_fresh: Option<u64>,
    recover_started: u64,
    ticks_in: [u64; 4],
    entries: [u64; 4],
    kept: [Option<Transition>; KEPT_TRANSITIONS],
    transitions: u64,
    /// Safe for good ([`Watchdog::latch_safe`]).
    latched: bool,
}

impl Watchdog {
    pub fn new(th: Thresholds) -> Self {
        Watchdog {
            th,
            state: LinkState::Tracking,
            last_fresh: None,
            recover_started: 0,
            ticks_in: [0; 4],
            entries: [1, 0, 0, 0],
            kept: [None; KEPT_TRANSITIONS],
            transitions: 0,
            latched: false,
        }
    }

    pub fn state(&self) -> LinkState {
        self.state
    }

    fn go(&mut self, tick: u64, to: LinkState) -> Option<Transition> {
        let t = Transition { tick, from: self.state, to };
        self.state = to;
        self.entries[to as usize] += 1;
        if (self.transitions as usize) < KEPT_TRANSITIONS {
            self.kept[self.transitions as usize] = Some(t);
        }
        self.transitions += 1;
        Some(t)
    }

    /// Go safe at `tick` and stay there for the rest of the run, whatever arrives (the node's
    /// own state cannot be trusted: `own_state_implausible`). The transition, unless already safe.
    pub fn latch_safe(&mut self, tick: u64) -> Option<Transition> {
        self.latched = true;
        (self.state != LinkState::Safe).then(|| self.go(tick, LinkState::Safe)).flatten()
    }

    /// Whether [`Watchdog::latch_safe`] was called.
    pub fn latched(&self) -> bool {
        self.latched
    }

    /// Advance to tick `tick`, told whether a fresh remote sample arrived in it. Returns the
    /// action for this tick and the transition made, if any.
    pub fn step(&mut self, tick: u64, fresh: bool) -> (Action, Option<Transition>) {
        if fresh {
            self.last_fresh = Some(tick);
        }
        if self.latched {
            self.ticks_in[LinkState::Safe as usize] += 1;
            return (Action::Safe, None);
        }
        // Ticks without a fresh sample. Before the first one: none during the grace period,
        // straight to safe after it.
        let silent = match self.last_fresh {
            Some(t) => tick - t,
            None if tick < self.th.startup_grace => 0,
            None => self.th.safe_after + 1,
        };
        let mut change = None;
        let action = match self.state {
            LinkState::Tracking | LinkState::Recovering if silent > self.th.safe_after => {
                change = self.go(tick, LinkState::Safe);
                Action::Safe
            }
            LinkState::Tracking | LinkState::Recovering if silent > self.th.hold_after => {
                change = self.go(tick, LinkState::Hold);
                Action::Control
            }
            LinkState::Tracking => Action::Control,
            LinkState::Recovering => {
                let done = tick - self.recover_started;
                if done >= self.th.recover {
                    change = self.go(tick, LinkState::Tracking);
                    Action::Control
                } else {
                    Action::Blend(done as f64 / self.th.recover.max(1) as f64)
                }
            }
            LinkState::Hold if silent > self.th.safe_after => {
                change = self.go(tick, LinkState::Safe);
                Action::Safe
            }
            LinkState::Hold if fresh => {
                change = self.go(tick, LinkState::Tracking);
                Action::Control
            }
            LinkState::Hold => Action::Control,
            LinkState::Safe if fresh => {
                self.recover_started = tick;
                change = self.go(tick, LinkState::Recovering);
                if self.th.recover == 0 {
                    self.go(tick, LinkState::Tracking);
                }
                Action::ResetAndBlend(0.0)
            }
            LinkState::Safe => Action::Safe,
        };
        self.ticks_in[self.state as usize] += 1;
        (action, change)
    }

    /// Tick `tick` while something other than the link forbids control (the external plant is
    /// lost, PLANT-BRIDGE.md): safe for this tick, told whether a fresh remote sample arrived in
    /// it. Once such ticks end, [`Watchdog::step`] recovers on fresh samples as after a link
    /// loss. The transition to safe, if this tick made it.
    pub fn step_safe(&mut self, tick: u64, fresh: bool) -> (Action, Option<Transition>) {
        if fresh {
            self.last_fresh = Some(tick);
        }
        let change = if self.state == LinkState::Safe { None } else { self.go(tick, LinkState::Safe) };
        self.ticks_in[LinkState::Safe as usize] += 1;
        (Action::Safe, change)
    }

    /// Counts and time per state and the first transitions, for `summary.json`.
    pub fn summary(&self, period_s: f64) -> LinkSummary {
        LinkSummary {
            states: PerState::from_fn(|s| StateSummary {
                ticks: self.ticks_in[s as usize],
                seconds: self.ticks_in[s as usize] as f64 * period_s,
                entries: self.entries[s as usize],
            }),
            transitions: self.transitions,
            first_transitions: self
                .kept
                .iter()
                .flatten()
                .map(|t| TransitionRecord { tick: t.tick, t_s: t.tick as f64 * period_s, from: t.from, to: t.to })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn th() -> Thresholds {
        Thresholds::from_ms(50.0, 200.0, 100.0, 1000.0, 0.002)
    }

    #[test]
    fn thresholds_in_ticks() {
        assert_eq!(th(), Thresholds { hold_after: 25, safe_after: 100, recover: 50, startup_grace: 500 });
    }

    #[test]
    fn tracking_hold_safe_recovering_tracking() {
        let mut w = Watchdog::new(th());
        let mut states = Vec::new();
        for k in 0..1000u64 {
            // Samples every tick except ticks 100..300 (a 400 ms outage).
            let fresh = !(100..300).contains(&k);
            let (action, change) = w.step(k, fresh);
            if let Some(c) = change {
                states.push((c.tick, c.to));
            }
            match w.state() {
                LinkState::Safe => assert_eq!(action, Action::Safe),
                LinkState::Recovering => assert!(matches!(action, Action::Blend(_) | Action::ResetAndBlend(_))),
                _ => assert_eq!(action, Action::Control),
            }
        }
        // Last fresh at 99: hold when silent > 25 (tick 125), safe when > 100 (tick 200),
        // recovering at the first fresh sample (300), tracking after 50 ticks (350).
        assert_eq!(
            states,
            vec![
                (125, LinkState::Hold),
                (200, LinkState::Safe),
                (300, LinkState::Recovering),
                (350, LinkState::Tracking)
            ]
        );
        let s = w.summary(0.002);
        assert_eq!(s.states.safe.ticks, 100);
        assert!((s.states.safe.seconds - 0.2).abs() < 1e-12);
        assert_eq!(s.states.hold.ticks, 75);
        assert_eq!((s.states.recovering.entries, s.states.tracking.entries), (1, 2));
        assert_eq!(s.transitions, 4);
        assert_eq!(s.first_transitions.len(), 4);
        let t = s.first_transitions[1];
        assert_eq!((t.tick, t.from, t.to), (200, LinkState::Hold, LinkState::Safe));
        assert!((t.t_s - 0.4).abs() < 1e-12);
    }

    #[test]
    fn a_short_gap_only_holds() {
        let mut w = Watchdog::new(th());
        let mut to = Vec::new();
        for k in 0..400u64 {
            let (_, c) = w.step(k, !(100..150).contains(&k));
            to.extend(c.map(|c| c.to));
        }
        assert_eq!(to, vec![LinkState::Hold, LinkState::Tracking]);
    }

    #[test]
    fn the_ramp_rises_from_zero_to_one() {
        let mut w = Watchdog::new(th());
        for k in 0..601u64 {
            w.step(k, k >= 600);
        }
        // Silent from the start: safe after the grace period, recovering at the first sample.
        assert_eq!(w.state(), LinkState::Recovering);
        let mut last = 0.0;
        for k in 601..700u64 {
            match w.step(k, true).0 {
                Action::Blend(a) => {
                    assert!(a >= last && a <= 1.0);
                    last = a;
                }
                Action::Control => break,
                other => panic!("unexpected {other:?}"),
            }
        }
        assert_eq!(w.state(), LinkState::Tracking);
    }

    #[test]
    fn safe_while_the_plant_is_lost_then_recovering() {
        let mut w = Watchdog::new(th());
        let mut to = Vec::new();
        for k in 0..400u64 {
            // The link stays fresh throughout; the plant is lost over ticks 100..150.
            let (action, c) = if (100..150).contains(&k) { w.step_safe(k, true) } else { w.step(k, true) };
            if (100..150).contains(&k) {
                assert_eq!(action, Action::Safe, "tick {k}");
            }
            to.extend(c.map(|c| (c.tick, c.to)));
        }
        assert_eq!(to, vec![(100, LinkState::Safe), (150, LinkState::Recovering), (200, LinkState::Tracking)]);
        let s = w.summary(0.002);
        assert_eq!((s.states.safe.ticks, s.states.safe.entries), (50, 1));
    }

    #[test]
    fn latched_safe_stays_safe() {
        let mut w = Watchdog::new(th());
        for k in 0..10 {
            w.step(k, true);
        }
        let t = w.latch_safe(10).expect("a transition");
        assert_eq!((t.tick, t.from, t.to), (10, LinkState::Tracking, LinkState::Safe));
        assert_eq!(w.latch_safe(11), None, "already safe");
        for k in 10..1000 {
            assert_eq!(w.step(k, true), (Action::Safe, None));
        }
        assert!(w.latched());
        let s = w.summary(0.002);
        assert_eq!((s.states.safe.ticks, s.states.safe.entries, s.transitions), (990, 1, 1));
        // From safe: no second transition.
        let mut w = Watchdog::new(th());
        for k in 0..700 {
            w.step(k, false);
        }
        assert_eq!(w.state(), LinkState::Safe);
        assert_eq!(w.latch_safe(700), None);
        assert_eq!(w.step(701, true).0, Action::Safe);
    }

    #[test]
    fn startup_grace_before_the_first_sample() {
        let mut w = Watchdog::new(th());
        for k in 0..500 {
            w.step(k, false);
        }
        assert_eq!(w.state(), LinkState::Tracking);
        let mut first_safe = None;
        for k in 500..700 {
            if let (_, Some(c)) = w.step(k, false) {
                if c.to == LinkState::Safe {
                    first_safe = Some(k);
                }
            }
        }
        assert_eq!(first_safe, Some(500));
    }
}
