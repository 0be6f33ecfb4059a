//! The simulation's columns, declared once: `samples.csv`'s header and rows, the MCAP
//! recording's channels (`teleop sim --mcap`, the nodes' channel names) and their description.
//!
//! | columns | unit | what |
//! | --- | --- | --- |
//! | `t` | s | the tick's time `k dt` |
//! | `qm1..`, `qs1..` | rad | joint angles, master and slave |
//! | `dqm1..`, `dqs1..` | rad/s | joint velocities |
//! | `taum1..`, `taus1..` | Nm | applied torques (saturated) |
//! | `taubarm1..`, `taubars1..` | 1 | the controller's generalized torque, before the actuator |
//! | `em1..`, `es1..` | rad | each side's error `q - q_l(t - T)` |
//! | `phi` | rad | the payload pendulum's angle on the slave |
//! | `wm1`, `wm2`, `ws1`, `ws2` | 1 | the paper's adaptive estimates (0 for other controllers) |
//! | `delay_m_s`, `delay_s_s` | s | `T_m(t)`, `T_s(t)` |
//! | `<name>m`, `<name>s` | | the controller's own columns ([`teleop_scenario::ControllerColumn`]) |

use teleop_core::TickRecord;
use teleop_record::mcap::{LayoutError, RowLayout};
use teleop_record::Columns;
use teleop_scenario::{Configured, RobotKind, Scenario, Sides, WithRobot};

/// What one row of `samples.csv` is read from: both sides' records of the tick and the delays.
#[derive(Debug, Clone, Copy)]
pub struct SimRow<const N: usize> {
    pub master: TickRecord<N>,
    pub slave: TickRecord<N>,
    pub delay_m_s: f64,
    pub delay_s_s: f64,
}

/// The simulation's columns for a robot of `N` joints and `controller`.
pub fn columns<const N: usize>(s: &Scenario, controller: &Configured) -> Columns<SimRow<N>> {
    let mut c = Columns::<SimRow<N>>::new();
    let mut channels = Vec::new();
    for role in ["master", "slave"] {
        let joints = c.channel(&format!("/{role}/joints"), "teleop.Joints");
        let torque = c.channel(&format!("/{role}/torque"), "teleop.Torque");
        let estimate = c.channel(&format!("/{role}/estimate"), "teleop.Estimate");
        channels.push((joints, torque, estimate));
    }
    let delay = c.channel("/delay", "teleop.Delay");
    let [(jm, tm, xm), (js, ts, xs)] = [channels[0], channels[1]];
    c.column("t", "s", "time of the tick, k dt", None, |v, _| v.master.t);
    c.per_joint("q", "m", N, "rad", "master joint angle", Some((jm, "q")), |v, j| v.master.state.q[j]);
    c.per_joint("q", "s", N, "rad", "slave joint angle", Some((js, "q")), |v, j| v.slave.state.q[j]);
    c.per_joint("dq", "m", N, "rad/s", "master joint velocity", Some((jm, "dq")), |v, j| v.master.state.qd[j]);
    c.per_joint("dq", "s", N, "rad/s", "slave joint velocity", Some((js, "dq")), |v, j| v.slave.state.qd[j]);
    c.per_joint("tau", "m", N, "Nm", "master applied torque", Some((tm, "tau")), |v, j| v.master.command.tau[j]);
    c.per_joint("tau", "s", N, "Nm", "slave applied torque", Some((ts, "tau")), |v, j| v.slave.command.tau[j]);
    c.per_joint("taubar", "m", N, "1", "master generalized torque", Some((tm, "taubar")), |v, j| {
        v.master.command.taubar[j]
    });
    c.per_joint("taubar", "s", N, "1", "slave generalized torque", Some((ts, "taubar")), |v, j| {
        v.slave.command.taubar[j]
    });
    for ch in [tm, ts] {
        c.constant(ch, "tau_max", s.tau_max_nm).constant(ch, "tau_min", -s.tau_max_nm);
    }
    c.per_joint("e", "m", N, "rad", "master error q_m - q_s(t - T_s)", Some((jm, "e")), |v, j| v.master.error[j]);
    c.per_joint("e", "s", N, "rad", "slave error q_s - q_m(t - T_m)", Some((js, "e")), |v, j| v.slave.error[j]);
    c.column("phi", "rad", "payload pendulum angle (slave)", Some((xs, "phi")), |v, _| v.slave.state.phi);
    c.column("wm1", "1", "master estimate w1", Some((xm, "w1")), |v, _| v.master.diagnostics.w1);
    c.column("wm2", "1", "master estimate w2", Some((xm, "w2")), |v, _| v.master.diagnostics.w2);
    c.column("ws1", "1", "slave estimate w1", Some((xs, "w1")), |v, _| v.slave.diagnostics.w1);
    c.column("ws2", "1", "slave estimate w2", Some((xs, "w2")), |v, _| v.slave.diagnostics.w2);
    c.column("delay_m_s", "s", "T_m(t), master to slave", Some((delay, "m2s_s")), |v, _| v.delay_m_s);
    c.column("delay_s_s", "s", "T_s(t), slave to master", Some((delay, "s2m_s")), |v, _| v.delay_s_s);
    for (k, col) in controller.entry.columns().iter().enumerate() {
        let m = format!("master {}", col.about);
        c.indexed(
            format!("{}m", col.name),
            col.unit,
            m,
            Some((xm, col.name)),
            |v, k| v.master.diagnostics.columns[k],
            k,
        );
        let s = format!("slave {}", col.about);
        c.indexed(
            format!("{}s", col.name),
            col.unit,
            s,
            Some((xs, col.name)),
            |v, k| v.slave.diagnostics.columns[k],
            k,
        );
    }
    c
}

/// The `samples.csv` header of a scenario run with `controller`.
pub fn header_for(s: &Scenario, controller: &Configured) -> Vec<String> {
    struct Header<'a>(&'a Configured);
    impl WithRobot for Header<'_> {
        type Output = Vec<String>;
        fn with<const N: usize, R: RobotKind<N>>(self, s: &Scenario, _: &Sides<N, R>) -> Vec<String> {
            columns::<N>(s, self.0).header()
        }
    }
    s.dispatch(Header(controller))
}

/// The recording's layout of a scenario run with `controller` (one message per tick on each
/// channel, at the simulated time).
pub fn layout_for(s: &Scenario, controller: &Configured) -> Result<RowLayout, LayoutError> {
    struct Layout<'a>(&'a Configured);
    impl WithRobot for Layout<'_> {
        type Output = Result<RowLayout, LayoutError>;
        fn with<const N: usize, R: RobotKind<N>>(self, s: &Scenario, _: &Sides<N, R>) -> Self::Output {
            columns::<N>(s, self.0).layout("t", 1)
        }
    }
    s.dispatch(Layout(controller))
}
