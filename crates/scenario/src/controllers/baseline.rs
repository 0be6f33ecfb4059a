//! `[baseline]`: the baseline of reference [34], reconstructed (docs/MODEL.md section 5), and its
//! design rule `gamma_i + Kp <= tau_M`.

use serde::{Deserialize, Serialize};
use teleop_core::controller::{AnyController, BaselineController, BaselineGains};
use teleop_core::gains::{check_baseline, GainReport};

use crate::registry::{CheckContext, ControllerDef, RobotKind, SideContext, Table};
use crate::ConfigError;

/// `[baseline]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawBaseline {
    pub kp_nm: f64,
    pub lambda_per_rad: f64,
    pub damping_nms_per_rad: f64,
}

/// The registry's entry of [34].
#[derive(Debug)]
pub struct Baseline;

impl ControllerDef for Baseline {
    type Gains = BaselineGains;
    const NAME: &'static str = "baseline";
    const LABEL: &'static str = "baseline [34]";
    const ABOUT: &'static str = "The baseline of reference [34], reconstructed: `[baseline]`";

    fn parse(table: &Table<'_>) -> Result<BaselineGains, ConfigError> {
        let raw: RawBaseline = table.deserialize()?;
        let v = table.check();
        Ok(BaselineGains {
            kp: v.positive("kp_nm", raw.kp_nm)?,
            lambda: v.positive("lambda_per_rad", raw.lambda_per_rad)?,
            damping: v.non_negative("damping_nms_per_rad", raw.damping_nms_per_rad)?,
        })
    }

    fn build<const N: usize, R: RobotKind<N>>(g: &BaselineGains, ctx: &SideContext<'_, N, R>) -> AnyController<N, R> {
        AnyController::Baseline(BaselineController::new(*g, ctx.tau_max(), ctx.robot().clone()))
    }

    fn check<const N: usize, R: RobotKind<N>>(g: &BaselineGains, ctx: &CheckContext<'_, N, R>) -> GainReport {
        let gamma = ctx.robot().max_gravity_torque();
        let side = |name| check_baseline(name, g, &ctx.scenario.tau_max_per_joint_nm, gamma.as_slice());
        GainReport::Baseline([side("master"), side("slave")])
    }
}
