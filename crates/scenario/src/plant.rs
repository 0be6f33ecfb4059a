//! Where a side's plant runs: the built-in model, or a process that serves the plant bridge
//! (PLANT-BRIDGE.md). The table `[slave.plant]` (or `[master.plant]`):
//!
//! ```toml
//! [slave.plant]
//! kind = "external"              # or "builtin" (the default, as without the table)
//! address = "127.0.0.1:9870"     # the plant's UDP address
//! reply_deadline_ms = 1.6        # optional: 80 % of the period
//! hold_limit = 50                # optional: ticks held before the plant is lost
//! connect_timeout_s = 10.0       # optional: how long the node says hello
//! ```
//!
//! Only the nodes run an external plant; `teleop sim` refuses a scenario that names one.

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};

use crate::validate::Checker;
use crate::ConfigError;

/// `[master.plant]` / `[slave.plant]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlant {
    pub kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub address: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reply_deadline_ms: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_limit: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connect_timeout_s: Option<f64>,
}

/// Where a side's plant runs.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum PlantSource {
    /// The built-in model (docs/MODEL.md), integrated by the side's runner.
    #[default]
    Builtin,
    /// A process that serves the plant bridge.
    External(ExternalPlantSpec),
}

impl PlantSource {
    pub fn is_external(&self) -> bool {
        matches!(self, PlantSource::External(_))
    }

    /// `--plant builtin` or `--plant external:HOST:PORT` (the defaults of the table for the
    /// rest).
    pub fn parse_flag(text: &str) -> Result<PlantSource, String> {
        if text == "builtin" {
            return Ok(PlantSource::Builtin);
        }
        let Some(addr) = text.strip_prefix("external:") else {
            return Err(format!("{text:?}: want `builtin` or `external:HOST:PORT`"));
        };
        let address = addr.parse::<SocketAddr>().map_err(|e| format!("{addr:?} is not HOST:PORT ({e})"))?;
        Ok(PlantSource::External(ExternalPlantSpec::at(address)))
    }
}

/// An external plant's address and the bridge's timing (PLANT-BRIDGE.md, "Timing").
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalPlantSpec {
    pub address: SocketAddr,
    /// How long after a `servo_jf` its reply may arrive and still be used (ns); `None`: 80 % of
    /// the period.
    pub reply_deadline_ns: Option<u64>,
    /// Consecutive ticks held (no reply in time) after which the plant is lost: the node goes
    /// safe.
    pub hold_limit: u32,
    /// How long the node says hello before it gives up (s).
    pub connect_timeout_s: f64,
}

impl ExternalPlantSpec {
    /// The defaults: replies within 80 % of the period, lost after 50 ticks held, 10 s to connect.
    pub fn at(address: SocketAddr) -> Self {
        ExternalPlantSpec { address, reply_deadline_ns: None, hold_limit: 50, connect_timeout_s: 10.0 }
    }
}

/// The table of side `side` checked (fields named `side.plant.*`), at a tick period of
/// `period_us`.
pub(crate) fn validate(
    v: &Checker,
    side: &str,
    raw: Option<&RawPlant>,
    period_us: u64,
) -> Result<PlantSource, ConfigError> {
    let Some(p) = raw else { return Ok(PlantSource::Builtin) };
    let f = |k: &str| format!("{side}.plant.{k}");
    match p.kind.as_str() {
        "builtin" => {
            let extra = [
                ("address", p.address.is_some()),
                ("reply_deadline_ms", p.reply_deadline_ms.is_some()),
                ("hold_limit", p.hold_limit.is_some()),
                ("connect_timeout_s", p.connect_timeout_s.is_some()),
            ];
            match extra.iter().find(|(_, set)| *set) {
                Some((k, _)) => v.fail(&f(k), "applies only to kind = \"external\""),
                None => Ok(PlantSource::Builtin),
            }
        }
        "external" => {
            let Some(text) = &p.address else { return v.fail(&f("address"), "kind = \"external\" needs one") };
            let address = text
                .parse::<SocketAddr>()
                .or_else(|e| v.fail(&f("address"), format!("{text:?} is not HOST:PORT ({e})")))?;
            let mut spec = ExternalPlantSpec::at(address);
            if let Some(ms) = p.reply_deadline_ms {
                let ms = v.positive(&f("reply_deadline_ms"), ms)?;
                let ns = (ms * 1e6).round() as u64;
                if ns >= period_us * 1000 {
                    return v.fail(
                        &f("reply_deadline_ms"),
                        format!("{ms} ms is not shorter than the tick period ({} ms)", period_us as f64 / 1000.0),
                    );
                }
                spec.reply_deadline_ns = Some(ns);
            }
            if let Some(h) = p.hold_limit {
                if h == 0 {
                    return v.fail(&f("hold_limit"), "must be at least 1 tick");
                }
                spec.hold_limit = h;
            }
            if let Some(s) = p.connect_timeout_s {
                spec.connect_timeout_s = v.positive(&f("connect_timeout_s"), s)?;
            }
            Ok(PlantSource::External(spec))
        }
        other => v.fail(&f("kind"), format!("{other:?}: want \"builtin\" or \"external\"")),
    }
}
