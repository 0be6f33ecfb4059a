//! The typed form of a controller's gain report in `summary.json` (`gain_check`): every
//! condition with its numbers and the verdict. The checks themselves are the controllers'
//! (`teleop_scenario::ControllerDef::check`, the report `teleop_core::gains::GainReport`).

use serde::{Deserialize, Serialize};

use teleop_core::gains::{Condition, GainReport};

impl GainCheck {
    /// The summary of `report`, the gain check of the controller named `controller`.
    pub fn of(controller: &str, report: &GainReport) -> GainCheck {
        let cond = |c: &Condition| ConditionSummary {
            condition: c.name.to_string(),
            lhs: c.lhs,
            relation: c.relation.to_string(),
            rhs: c.rhs,
            holds: c.holds,
        };
        let (paper, baseline) = match report {
            GainReport::Paper(r) => (
                r.iter()
                    .map(|r| PaperCheck {
                        side: r.side.to_string(),
                        theta_interval: r.theta_interval.map(|(a, b)| [a, b]),
                        conditions: r.conditions.iter().map(cond).collect(),
                    })
                    .collect(),
                vec![],
            ),
            GainReport::Baseline(sides) => (
                vec![],
                sides
                    .iter()
                    .map(|s| BaselineCheck {
                        side: s.side.to_string(),
                        conditions: s.conditions.iter().map(cond).collect(),
                    })
                    .collect(),
            ),
            _ => (vec![], vec![]),
        };
        GainCheck {
            controller: controller.to_string(),
            proven: report.proven(),
            paper,
            baseline,
            conditions: report.flat_conditions().iter().map(cond).collect(),
            not_checked: match report {
                GainReport::Unchecked { reason } => Some(reason.clone()),
                _ => None,
            },
        }
    }
}

/// `summary.json`'s `gain_check`: every condition with its numbers and the verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GainCheck {
    pub controller: String,
    pub proven: bool,
    pub paper: Vec<PaperCheck>,
    pub baseline: Vec<BaselineCheck>,
    /// P+d's, the wave scheme's or another controller's checked inequalities (empty for the
    /// paper's and [34]'s, which are per side).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub conditions: Vec<ConditionSummary>,
    /// Why the controller's gains are not checked (a controller without a stability argument).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub not_checked: Option<String>,
}

/// Theorem 4.1 on one side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperCheck {
    pub side: String,
    /// The feasible `theta` interval `(lo, hi)`; `None` when empty (not proven).
    pub theta_interval: Option<[f64; 2]>,
    pub conditions: Vec<ConditionSummary>,
}

/// [34]'s rule on one side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineCheck {
    pub side: String,
    pub conditions: Vec<ConditionSummary>,
}

/// One condition `lhs relation rhs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionSummary {
    pub condition: String,
    pub lhs: f64,
    pub relation: String,
    pub rhs: f64,
    pub holds: bool,
}
