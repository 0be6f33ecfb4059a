//! `[wave]`: wave variables with the delay-rate gain and the energy guard (one table for both
//! sides), and the scheme's passivity report (docs/CONTROLLERS.md section 2).

use serde::{Deserialize, Serialize};
use teleop_core::controller::AnyController;
use teleop_core::gains::{check_wave, GainReport, InertiaBound};
use teleop_core::wave::{wave_bound, DelayGain, WaveController, WaveGains};

use crate::registry::{CheckContext, ControllerDef, RobotKind, Runner, SideContext, Table};
use crate::ConfigError;

/// How the wave receiver scales incoming waves for the delay's rate, as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RawDelayGain {
    /// The analytic rate of the scenario's profile (simulation). The networked nodes, which do
    /// not share the proxy's clock, estimate the rate instead.
    Profile,
    /// The rate estimated from the sender timestamps of the samples in use.
    Estimated,
    /// `f = 1`.
    Off,
}

impl RawDelayGain {
    fn mode(self) -> DelayGain {
        match self {
            RawDelayGain::Profile => DelayGain::Profile,
            RawDelayGain::Estimated => DelayGain::Estimated,
            RawDelayGain::Off => DelayGain::Off,
        }
    }
}

/// `[wave]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawWave {
    /// Wave impedance `b` (Nm s/rad), the same on both sides.
    pub impedance_nms_per_rad: f64,
    /// Master local damping `B_ml` (Nm s/rad).
    pub master_damping_nms_per_rad: f64,
    /// The slave's PD element: `K_l` (Nm/rad), `B_l` (Nm s/rad).
    pub slave_stiffness_nm_per_rad: f64,
    pub slave_damping_nms_per_rad: f64,
    /// Drift correction `lambda` (1/s); 0 keeps the scheme passive (and drifting).
    pub drift_lambda_per_s: f64,
    /// The delay-rate gain `f` and its upper bound.
    pub delay_gain: RawDelayGain,
    pub f_max: f64,
    /// The discrete-time energy guard.
    pub energy_guard: bool,
}

/// The registry's entry of wave variables.
#[derive(Debug)]
pub struct Wave;

impl Wave {
    /// The gains a side uses where it runs: a node cannot use the profile's analytic rate (that
    /// needs the proxy's clock) and estimates it from sender timestamps instead.
    pub fn gains_for(g: &WaveGains, runner: Runner) -> WaveGains {
        let mut g = *g;
        if runner == Runner::Node && g.delay_gain == DelayGain::Profile {
            g.delay_gain = DelayGain::Estimated;
        }
        g
    }
}

impl ControllerDef for Wave {
    type Gains = WaveGains;
    const NAME: &'static str = "wave";
    const LABEL: &'static str = "wave";
    const ABOUT: &'static str = "Wave variables with the delay-rate gain and the energy guard: `[wave]`";

    fn parse(table: &Table<'_>) -> Result<WaveGains, ConfigError> {
        let raw: RawWave = table.deserialize()?;
        let v = table.check();
        let positive = |field: &str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(x)
            } else {
                v.fail(field, format!("must be a finite number > 0 (got {x})"))
            }
        };
        let at_least = |field: &str, x: f64, low: f64| {
            if x.is_finite() && x >= low {
                Ok(x)
            } else {
                v.fail(field, format!("must be a finite number >= {low} (got {x})"))
            }
        };
        Ok(WaveGains {
            b: positive("impedance_nms_per_rad", raw.impedance_nms_per_rad)?,
            b_ml: at_least("master_damping_nms_per_rad", raw.master_damping_nms_per_rad, 0.0)?,
            k_l: at_least("slave_stiffness_nm_per_rad", raw.slave_stiffness_nm_per_rad, 0.0)?,
            b_l: at_least("slave_damping_nms_per_rad", raw.slave_damping_nms_per_rad, 0.0)?,
            lambda: at_least("drift_lambda_per_s", raw.drift_lambda_per_s, 0.0)?,
            f_max: at_least("f_max", raw.f_max, 1.0)?,
            guard: raw.energy_guard,
            delay_gain: raw.delay_gain.mode(),
        })
    }

    fn build<const N: usize, R: RobotKind<N>>(g: &WaveGains, ctx: &SideContext<'_, N, R>) -> AnyController<N, R> {
        let gains = Wave::gains_for(g, ctx.runner);
        let incoming = ctx.incoming_delay().clone();
        let bound = wave_bound(gains.b, ctx.scenario.plausibility.max_speed_rad_s, ctx.scenario.tau_max_nm);
        AnyController::Wave(
            WaveController::new(ctx.side, gains, ctx.tau_max(), ctx.robot().clone(), incoming).with_wave_bound(bound),
        )
    }

    fn check<const N: usize, R: RobotKind<N>>(g: &WaveGains, ctx: &CheckContext<'_, N, R>) -> GainReport {
        let s = ctx.scenario;
        let inertia_m = InertiaBound::of(ctx.robot(), ctx.hand_mass());
        let inertia_s = InertiaBound::of(ctx.robot(), None);
        GainReport::Wave(check_wave(
            g,
            &s.delay_master_to_slave,
            &s.delay_slave_to_master,
            s.period_s(),
            inertia_m,
            inertia_s,
        ))
    }
}
