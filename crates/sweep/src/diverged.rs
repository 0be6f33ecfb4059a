//! The diverged rule. A point is diverged when any of these holds (all that hold are recorded,
//! `; `-separated, in `diverged_reason`):
//!
//! 1. the simulation stopped on a non-finite state (the summary's `failure`), or a metric is not
//!    finite;
//! 2. either arm was at or beyond one of its joint limits in more than `at_stops_fraction` of the
//!    ticks (held at its stops);
//! 3. the sync error `|q_m - q_s|` of some joint exceeded `max_sync_error_rad` in the second half
//!    of the run (tracking lost).
//!
//! A diverged point is a result like any other: the sweep goes on.

use serde::{Deserialize, Serialize};

use crate::results::Metrics;

/// Default bound on the second-half max sync error (rad): a third of the PHANToM's smallest joint
/// range (2.5 rad), far beyond any tracking the paper reports (0.1-0.4 rad).
pub const DEFAULT_MAX_SYNC_ERROR_RAD: f64 = 1.0;
/// Default bound on the share of ticks at the stops.
pub const DEFAULT_AT_STOPS_FRACTION: f64 = 0.05;

/// Why [`Thresholds`] are unusable ([`Thresholds::check`]).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ThresholdError {
    /// `max_sync_error_rad` is not a finite number above 0.
    #[error("max_sync_error_rad must be a number > 0 (got {got})")]
    MaxSyncError {
        /// The value given.
        got: f64,
    },
    /// `at_stops_fraction` is outside `[0, 1)` (or NaN).
    #[error("at_stops_fraction must be in [0, 1) (got {got})")]
    AtStopsFraction {
        /// The value given.
        got: f64,
    },
}

/// The thresholds of the rule (the sweep file's `[diverged]` table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Thresholds {
    pub max_sync_error_rad: f64,
    pub at_stops_fraction: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds { max_sync_error_rad: DEFAULT_MAX_SYNC_ERROR_RAD, at_stops_fraction: DEFAULT_AT_STOPS_FRACTION }
    }
}

impl Thresholds {
    /// Why the thresholds are unusable, if they are.
    pub fn check(&self) -> Result<(), ThresholdError> {
        if !(self.max_sync_error_rad.is_finite() && self.max_sync_error_rad > 0.0) {
            return Err(ThresholdError::MaxSyncError { got: self.max_sync_error_rad });
        }
        if !(0.0..1.0).contains(&self.at_stops_fraction) {
            return Err(ThresholdError::AtStopsFraction { got: self.at_stops_fraction });
        }
        Ok(())
    }

    pub(crate) fn fingerprint(&self) -> String {
        format!("{:?} {:?}", self.max_sync_error_rad.to_bits(), self.at_stops_fraction.to_bits())
    }

    /// The reasons a point diverged, `None` if it did not.
    pub fn verdict(&self, m: &Metrics) -> Option<String> {
        let mut why = Vec::new();
        if let Some(f) = &m.failure {
            why.push(format!("non-finite state: {f}"));
        } else if !m.all_finite() {
            why.push("non-finite metric".to_string());
        }
        for (side, share) in [("master", m.at_stops_fraction_master), ("slave", m.at_stops_fraction_slave)] {
            if share > self.at_stops_fraction {
                why.push(format!(
                    "{side} at its stops in {:.1} % of ticks (> {} %)",
                    100.0 * share,
                    100.0 * self.at_stops_fraction
                ));
            }
        }
        if let Some((j, e)) = m
            .max_sync_error_rad
            .iter()
            .enumerate()
            .filter(|(_, e)| e.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))
            .filter(|(_, e)| **e > self.max_sync_error_rad)
        {
            why.push(format!("sync error {e:.3} rad on joint {} (> {} rad)", j + 1, self.max_sync_error_rad));
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics() -> Metrics {
        Metrics {
            controller: "paper".into(),
            gains_proven: true,
            theta_master: Some((0.0, 5.5)),
            theta_slave: Some((0.0, 5.5)),
            rms_sync_error_rad: vec![0.01, 0.02],
            max_sync_error_rad: vec![0.05, 0.08],
            rms_error_master_rad: vec![0.01, 0.02],
            rms_error_slave_rad: vec![0.01, 0.02],
            max_abs_torque_master_nm: vec![0.1, 0.1],
            max_abs_torque_slave_nm: vec![0.1, 0.1],
            saturated_fraction_master: 0.0,
            saturated_fraction_slave: 0.0,
            at_stops_fraction_master: 0.0,
            at_stops_fraction_slave: 0.0,
            ticks: 100,
            failure: None,
            sim_wall_s: 0.01,
        }
    }

    #[test]
    fn each_rule_and_their_combination() {
        let t = Thresholds::default();
        assert_eq!(t.verdict(&metrics()), None);

        let mut m = metrics();
        m.failure = Some("plant state became non-finite at t = 1.2 s".into());
        assert!(t.verdict(&m).unwrap().starts_with("non-finite state: plant"));

        let mut m = metrics();
        m.rms_sync_error_rad[0] = f64::NAN;
        assert_eq!(t.verdict(&m).as_deref(), Some("non-finite metric"));

        let mut m = metrics();
        m.at_stops_fraction_slave = 0.5;
        m.max_sync_error_rad[1] = 1.5;
        let v = t.verdict(&m).unwrap();
        assert_eq!(v, "slave at its stops in 50.0 % of ticks (> 5 %); sync error 1.500 rad on joint 2 (> 1 rad)");

        let mut m = metrics();
        m.at_stops_fraction_master = t.at_stops_fraction;
        m.max_sync_error_rad[0] = t.max_sync_error_rad;
        assert_eq!(t.verdict(&m), None, "the bounds themselves are not beyond");
    }

    #[test]
    fn thresholds_are_checked() {
        let e = Thresholds { max_sync_error_rad: 0.0, ..Default::default() }.check().unwrap_err();
        assert_eq!(e, ThresholdError::MaxSyncError { got: 0.0 });
        assert_eq!(e.to_string(), "max_sync_error_rad must be a number > 0 (got 0)");
        let e = Thresholds { max_sync_error_rad: f64::INFINITY, ..Default::default() }.check();
        assert!(matches!(e, Err(ThresholdError::MaxSyncError { got }) if got.is_infinite()), "{e:?}");
        let e = Thresholds { at_stops_fraction: 1.0, ..Default::default() }.check().unwrap_err();
        assert_eq!(e, ThresholdError::AtStopsFraction { got: 1.0 });
        assert_eq!(e.to_string(), "at_stops_fraction must be in [0, 1) (got 1)");
        let e = Thresholds { at_stops_fraction: f64::NAN, ..Default::default() }.check();
        assert!(matches!(e, Err(ThresholdError::AtStopsFraction { got }) if got.is_nan()), "{e:?}");
        assert!(Thresholds::default().check().is_ok());
    }
}
