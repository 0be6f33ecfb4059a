//! `[paper]`: the adaptive switched controller of the paper, (11)-(19), with its gains per side
//! (`[paper.master]`, `[paper.slave]`) and the conditions (20) of Theorem 4.1.

use serde::{Deserialize, Serialize};
use teleop_core::controller::{AnyController, PaperController, PaperGains};
use teleop_core::gains::{check_paper, GainReport};
use teleop_core::SideName;

use crate::registry::{CheckContext, ControllerDef, RobotKind, SideContext, Table, TableCheck};
use crate::ConfigError;

/// `[paper.master]` and `[paper.slave]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPaper {
    pub master: RawPaperGains,
    pub slave: RawPaperGains,
}

/// One side's gains as written (docs/MODEL.md section 4.1).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPaperGains {
    pub k1: f64,
    pub k2: f64,
    /// `K3 = [k3[0] I, k3[1] I, k3[2] I, k3[3] I]`.
    pub k3: [f64; 4],
    pub p1: f64,
    pub p2: f64,
    pub eps: f64,
    pub psi11: f64,
    pub psi12: f64,
    pub psi21: f64,
    pub psi22: f64,
    pub w1_init: f64,
    pub w2_init: f64,
}

/// The paper's gains of both sides, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperSides {
    pub master: PaperGains,
    pub slave: PaperGains,
}

impl PaperSides {
    pub fn side(&self, side: SideName) -> &PaperGains {
        match side {
            SideName::Master => &self.master,
            SideName::Slave => &self.slave,
        }
    }
}

/// The registry's entry of the paper's controller.
#[derive(Debug)]
pub struct Paper;

impl ControllerDef for Paper {
    type Gains = PaperSides;
    const NAME: &'static str = "paper";
    const LABEL: &'static str = "paper";
    const ABOUT: &'static str =
        "The adaptive switched controller of the paper, (11)-(19): `[paper.master]`, `[paper.slave]`";

    fn parse(table: &Table<'_>) -> Result<PaperSides, ConfigError> {
        let raw: RawPaper = table.deserialize()?;
        let v = table.check();
        Ok(PaperSides {
            master: gains(&v, "master", &raw.master, table.period_s)?,
            slave: gains(&v, "slave", &raw.slave, table.period_s)?,
        })
    }

    fn build<const N: usize, R: RobotKind<N>>(g: &PaperSides, ctx: &SideContext<'_, N, R>) -> AnyController<N, R> {
        AnyController::Paper(PaperController::new(*g.side(ctx.side), ctx.tau_max()))
    }

    /// Each side's `P2` must cover the rate of the delay on what it *receives*.
    fn check<const N: usize, R: RobotKind<N>>(g: &PaperSides, ctx: &CheckContext<'_, N, R>) -> GainReport {
        let s = ctx.scenario;
        let dt = s.period_s();
        GainReport::Paper([
            check_paper("master", &g.master, s.tau_max_nm, s.delay_slave_to_master.max_rate(), dt),
            check_paper("slave", &g.slave, s.tau_max_nm, s.delay_master_to_slave.max_rate(), dt),
        ])
    }
}

fn gains(v: &TableCheck<'_>, side: &str, g: &RawPaperGains, dt: f64) -> Result<PaperGains, ConfigError> {
    let f = |k: &str| format!("{side}.{k}");
    let mut k3 = [0.0; 4];
    for (i, &x) in g.k3.iter().enumerate() {
        k3[i] = v.non_negative(&format!("{side}.k3[{i}]"), x)?;
    }
    let out = PaperGains {
        k1: v.positive(&f("k1"), g.k1)?,
        k2: v.positive(&f("k2"), g.k2)?,
        k3,
        p1: v.positive(&f("p1"), g.p1)?,
        p2: v.positive(&f("p2"), g.p2)?,
        eps: v.positive(&f("eps"), g.eps)?,
        psi11: v.positive(&f("psi11"), g.psi11)?,
        psi12: v.positive(&f("psi12"), g.psi12)?,
        psi21: v.positive(&f("psi21"), g.psi21)?,
        psi22: v.positive(&f("psi22"), g.psi22)?,
        w1_init: v.positive(&f("w1_init"), g.w1_init)?,
        w2_init: v.positive(&f("w2_init"), g.w2_init)?,
    };
    // The explicit Euler update w += dt (-psi w + ...) stays positive only if psi dt < 1.
    if out.psi11 * dt >= 1.0 {
        return v.fail(&f("psi11"), format!("psi11 * dt must be < 1 to keep w1 > 0 (got {} * {dt})", out.psi11));
    }
    if out.psi21 * dt >= 1.0 {
        return v.fail(&f("psi21"), format!("psi21 * dt must be < 1 to keep w2 > 0 (got {} * {dt})", out.psi21));
    }
    Ok(out)
}
