//! A node's columns, declared once: its `samples.csv` header and rows, and the channels of its
//! MCAP recording and live view (`crate::recording`).
//!
//! Columns of a node of role `R` (own letter `x`, the other side's `y`: `m` and `s`):
//!
//! | columns | unit | what | channel |
//! | --- | --- | --- | --- |
//! | `t` | s | the tick's time `k dt` on the session clock | every message's `t` |
//! | `qx1..`, `dqx1..` | rad, rad/s | own joint angles and velocities (as measured) | `/R/joints` `q`, `dq` |
//! | `taux1..`, `taubarx1..` | Nm, 1 | applied torque; the generalized torque before the actuator | `/R/torque` |
//! | `ex1..` | rad | the error `q - q_y(t - T)` | `/R/joints` `e` |
//! | `wx1`, `wx2` | 1 | the paper's adaptive estimates (0 for other controllers) | `/R/estimate` |
//! | `qy1..`, `dqy1..` | rad, rad/s | the remote sample in use; `wavey1..` (sqrt(W)) for a wave exchange | `/R/remote` |
//! | `remote_timestamp_s` | s | its send time on the sender's clock (NaN before any) | `/R/remote` `timestamp_s` |
//! | `lateness_us`, `skipped` | us, 1 | the tick's lateness, deadlines skipped before it | `/R/timing` |
//! | `fresh` | 1 | 1 when a new remote sample arrived in the tick | `/R/remote` |
//! | `state` | 1 | the watchdog's state (0 tracking, 1 hold, 2 safe, 3 recovering) | `/R/link` |
//! | `phi` | rad | the payload's angle (slave only) | `/R/estimate` |
//! | `<name>x` | | the controller's own columns | `/R/estimate` |

use teleop_core::{ExchangeKind, SideName, TickRecord};
use teleop_record::Columns;
use teleop_scenario::Configured;

use crate::watchdog::LinkState;

/// What one row is read from.
#[derive(Debug, Clone, Copy)]
pub struct NodeRow<const N: usize> {
    pub record: TickRecord<N>,
    pub remote_timestamp_s: f64,
    pub lateness_us: f64,
    pub skipped: f64,
    pub fresh: f64,
    pub state: f64,
}

/// The letters of the own side and the remote one in column names.
pub fn letters(role: SideName) -> (&'static str, &'static str) {
    match role {
        SideName::Master => ("m", "s"),
        SideName::Slave => ("s", "m"),
    }
}

/// The columns of a node of `role` with `N` joints running `controller` (which exchanges
/// `exchange`), `tau_max` its actuators' bound.
pub fn columns<const N: usize>(
    role: SideName,
    exchange: ExchangeKind,
    controller: &Configured,
    tau_max: f64,
) -> Columns<NodeRow<N>> {
    let (me, other) = letters(role);
    let r = role.as_str();
    let mut c = Columns::<NodeRow<N>>::new();
    let joints = c.channel(&format!("/{r}/joints"), "teleop.Joints");
    let remote = c.channel(&format!("/{r}/remote"), "teleop.RemoteSample");
    let torque = c.channel(&format!("/{r}/torque"), "teleop.Torque");
    let estimate = c.channel(&format!("/{r}/estimate"), "teleop.Estimate");
    let timing = c.channel(&format!("/{r}/timing"), "teleop.Timing");
    let link = c.channel(&format!("/{r}/link"), "teleop.LinkState");
    c.column("t", "s", "time of the tick, k dt, on the session clock", None, |v, _| v.record.t);
    c.per_joint("q", me, N, "rad", "joint angle", Some((joints, "q")), |v, j| v.record.state.q[j]);
    c.per_joint("dq", me, N, "rad/s", "joint velocity", Some((joints, "dq")), |v, j| v.record.state.qd[j]);
    c.per_joint("tau", me, N, "Nm", "applied torque", Some((torque, "tau")), |v, j| v.record.command.tau[j]);
    c.per_joint("taubar", me, N, "1", "generalized torque", Some((torque, "taubar")), |v, j| {
        v.record.command.taubar[j]
    });
    c.constant(torque, "tau_max", tau_max).constant(torque, "tau_min", -tau_max);
    c.per_joint("e", me, N, "rad", "error q - q_l(t - T)", Some((joints, "e")), |v, j| v.record.error[j]);
    c.column(format!("w{me}1"), "1", "estimate w1", Some((estimate, "w1")), |v, _| v.record.diagnostics.w1);
    c.column(format!("w{me}2"), "1", "estimate w2", Some((estimate, "w2")), |v, _| v.record.diagnostics.w2);
    c.per_joint("q", other, N, "rad", "remote joint angle in use", Some((remote, "q")), |v, j| v.record.remote.q[j]);
    match exchange {
        ExchangeKind::State => {
            c.per_joint("dq", other, N, "rad/s", "remote joint velocity in use", Some((remote, "dq")), |v, j| {
                v.record.remote.qd[j]
            })
        }
        ExchangeKind::Wave => {
            c.per_joint("wave", other, N, "sqrt(W)", "incoming wave in use", Some((remote, "wave")), |v, j| {
                v.record.remote.qd[j]
            })
        }
    };
    c.column(
        "remote_timestamp_s",
        "s",
        "send time of the remote sample in use (sender clock)",
        Some((remote, "timestamp_s")),
        |v, _| v.remote_timestamp_s,
    );
    c.difference(remote, "age_s", "t", "remote_timestamp_s");
    c.column("lateness_us", "us", "the tick's lateness", Some((timing, "lateness_us")), |v, _| v.lateness_us);
    c.column("skipped", "1", "deadlines skipped before the tick", Some((timing, "skipped")), |v, _| v.skipped);
    c.column("fresh", "1", "a new remote sample arrived in the tick", Some((remote, "fresh")), |v, _| v.fresh);
    c.column(
        "state",
        "1",
        "watchdog state: 0 tracking, 1 hold, 2 safe, 3 recovering",
        Some((link, "state")),
        |v, _| v.state,
    );
    let names: Vec<&'static str> = LinkState::ALL.iter().map(|s| s.as_str()).collect();
    c.label(link, "state_name", "state", &names);
    if role == SideName::Slave {
        c.column("phi", "rad", "payload pendulum angle", Some((estimate, "phi")), |v, _| v.record.state.phi);
    }
    for (k, col) in controller.entry.columns().iter().enumerate() {
        c.indexed(
            format!("{}{me}", col.name),
            col.unit,
            col.about,
            Some((estimate, col.name)),
            |v, k| v.record.diagnostics.columns[k],
            k,
        );
    }
    c
}
