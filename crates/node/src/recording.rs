//! What a node records (`--mcap`) and serves live (`--live`): its `samples.csv` rows as
//! channels (one message per tick each), and the log thread's events, rate-limited. All of it
//! runs on the sample writer's and the log thread's side of their bounded queues; the tick
//! hands over the same row as without a recording.
//!
//! Channels of a node whose role is `R` (`master` or `slave`), each message with the tick's
//! time `t` (s) and stamped with it on the session clock:
//!
//! | topic | fields |
//! | --- | --- |
//! | `/R/joints` | `q`, `dq` (rad, rad/s), `e` (the side's error) |
//! | `/R/remote` | `q`, `dq` of the remote sample used (`wave`, the incoming wave, on a wave node), `timestamp_s` (its send time), `age_s`, `fresh` |
//! | `/R/torque` | `tau` (saturated, applied), `taubar` (commanded before saturation), `tau_max`, `tau_min` (`+-tau_M`) |
//! | `/R/estimate` | `w1`, `w2` (the adaptive estimates), `phi` (the slave's filter state) |
//! | `/R/timing` | `lateness_us`, `skipped` |
//! | `/R/link` | `state` (watchdog state code), `state_name` |
//! | `/R/events` | link transitions, rejections by reason, overruns, the peer's session ... |

use std::collections::HashMap;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use teleop_core::SideName;
use teleop_live::Session;
use teleop_record::mcap::{entries, ChannelDef, EventRecord, EventSender, Recorder, RowLayout, RowRecording};

use crate::node::{Event, NodeOptions};

/// Each per-tick channel reaches the live view at about this rate.
pub const LIVE_HZ: f64 = 100.0;
/// At most one event of a kind (and reason) per this interval reaches the recording.
pub const EVENT_INTERVAL: Duration = Duration::from_millis(100);

/// The live view's decimation of a per-tick channel at `rate_hz`.
pub fn live_every(rate_hz: f64) -> u32 {
    (rate_hz / LIVE_HZ).round().max(1.0) as u32
}

/// The event channel of a node.
pub fn event_channel(role: SideName) -> ChannelDef {
    let int = json!({ "type": "integer" });
    let text = json!({ "type": "string" });
    let props = json!({
        "kind": { "type": "string", "enum": ["link", "rejected", "unexpected_tag", "overrun", "own_state_implausible",
                                             "peer_session", "first_sample", "plant_failure"] },
        "tick": int, "from": text, "to": text, "reason": text, "total": int,
        "skipped": int, "lateness_us": int, "joint": int, "field": text,
        "value": { "type": ["number", "null"] }, "session": text, "suppressed": int,
    });
    let mut c = ChannelDef::object(&format!("/{}/events", role.as_str()), "teleop.NodeEvent", props, 1);
    c.metadata.insert(teleop_record::mcap::PER_KEY.into(), "event".into());
    c
}

/// A node's recording, while it runs.
#[derive(Debug)]
pub struct NodeRecording {
    pub session: Session,
    /// The writer thread's tap (None: nothing recorded).
    pub tap: Option<RowRecording>,
    /// The log thread's end (None: nothing recorded).
    pub events: Option<EventTap>,
}

/// Open what the options ask for a node run (`--mcap`, `--live`), with the row channels of
/// `layout` (from the node's columns, [`crate::columns`]).
pub fn open(opts: &NodeOptions, layout: RowLayout, session_id: u64) -> std::io::Result<NodeRecording> {
    let s = &opts.scenario;
    let args = &opts.recording;
    let mut channels = layout.defs();
    let event_ch = channels.len();
    channels.push(event_channel(opts.role));
    let name = format!("teleop {} ({})", opts.role.as_str(), s.name);
    let (session, recorder) = Session::open(args, &name, &channels)?;
    let Some(mut recorder) = recorder else {
        return Ok(NodeRecording { session, tap: None, events: None });
    };
    recorder.metadata(
        "run",
        entries([
            ("role", opts.role.as_str().to_string()),
            ("scenario", s.name.clone()),
            ("controller", opts.controller.clone()),
            ("rate_hz", s.rate_hz.to_string()),
            ("duration_s", s.duration_s.to_string()),
            ("tau_max_nm", s.tau_max_nm.to_string()),
            ("session_id", format!("{session_id:016x}")),
            ("clock", "session: ns since the run's shared t = 0 (--start-at-unix-ms)".to_string()),
        ]),
    );
    if let Ok(text) = std::fs::read(&s.source) {
        recorder.attach("scenario.toml", "application/toml", 0, &text);
    }
    let (tap, tx) = RowRecording::new(recorder, layout, 1024);
    let period_ns = s.period_us * 1000;
    Ok(NodeRecording { session, tap: Some(tap), events: Some(EventTap::new(tx, event_ch, period_ns)) })
}

/// Finish a node's recording after the run: stop the live server, put the counts in
/// `summary` (through `fill`), attach `summary.json`, close the file.
pub fn finish(
    session: Session,
    tap: Option<RowRecording>,
    summary_json: impl FnOnce(Option<teleop_record::mcap::RecordingSummary>) -> std::io::Result<Vec<u8>>,
) -> std::io::Result<()> {
    let mut recorder: Option<Recorder> = tap.map(RowRecording::into_recorder);
    let counts = session.close(recorder.as_mut());
    let json = summary_json(counts)?;
    if let Some(mut r) = recorder {
        r.attach("summary.json", "application/json", 0, &json);
        r.finish()?;
    }
    Ok(())
}

/// The log thread's end of the event channel: each event as JSON, rate-limited per kind and
/// reason (what is held back is counted in the next one's `suppressed`).
#[derive(Debug)]
pub struct EventTap {
    tx: EventSender,
    channel: usize,
    period_ns: u64,
    last: HashMap<&'static str, (Instant, u64)>,
}

impl EventTap {
    fn new(tx: EventSender, channel: usize, period_ns: u64) -> EventTap {
        EventTap { tx, channel, period_ns, last: HashMap::new() }
    }

    /// True when an event of `key` may go now; otherwise counts it as suppressed.
    fn due(&mut self, key: &'static str) -> Option<u64> {
        let now = Instant::now();
        match self.last.get_mut(key) {
            Some((t, suppressed)) if now.duration_since(*t) < EVENT_INTERVAL => {
                *suppressed += 1;
                None
            }
            Some((t, suppressed)) => {
                *t = now;
                Some(std::mem::take(suppressed))
            }
            None => {
                self.last.insert(key, (now, 0));
                Some(0)
            }
        }
    }

    /// Record `e` (unless rate-limited).
    pub fn note(&mut self, e: &Event) {
        let (tick, mut v, key): (Option<u64>, Value, Option<&'static str>) = match *e {
            Event::Overrun { tick, skipped, lateness_us } => (
                Some(tick),
                json!({ "kind": "overrun", "skipped": skipped, "lateness_us": lateness_us }),
                Some("overrun"),
            ),
            Event::Rejected { reason, total } => {
                (None, json!({ "kind": "rejected", "reason": reason.as_str(), "total": total }), Some(reason.as_str()))
            }
            Event::UnexpectedTag { total } => {
                (None, json!({ "kind": "unexpected_tag", "total": total }), Some("unexpected_tag"))
            }
            Event::OwnStateImplausible { tick, joint, field, value } => (
                Some(tick),
                json!({ "kind": "own_state_implausible", "joint": joint, "field": field.as_str(),
                        "value": value.is_finite().then_some(value) }),
                None,
            ),
            Event::PeerSession { id } => {
                (None, json!({ "kind": "peer_session", "session": format!("{id:016x}") }), None)
            }
            Event::FirstSample { tick } => (Some(tick), json!({ "kind": "first_sample" }), None),
            Event::PlantFailure { tick } => (Some(tick), json!({ "kind": "plant_failure" }), None),
            Event::PlantLost { tick } => (Some(tick), json!({ "kind": "plant_lost" }), None),
            Event::PlantBack { tick } => (Some(tick), json!({ "kind": "plant_back" }), None),
            Event::Link(t) => {
                (Some(t.tick), json!({ "kind": "link", "from": t.from.as_str(), "to": t.to.as_str() }), None)
            }
        };
        if let Some(key) = key {
            match self.due(key) {
                Some(suppressed) => v["suppressed"] = suppressed.into(),
                None => return,
            }
        }
        if let Some(tick) = tick {
            v["tick"] = tick.into();
        }
        self.tx.send(EventRecord {
            channel: self.channel,
            time_ns: tick.map(|k| k * self.period_ns),
            payload: v.to_string().into_bytes(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use teleop_core::ExchangeKind;

    /// Every node's columns have a layout: both roles, state and wave exchanges; the remote
    /// channel names what the row holds (`dq`, or the incoming `wave`).
    #[test]
    fn every_node_header_has_a_layout() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
        let s = teleop_scenario::Scenario::load(&path).expect("the shipped scenario loads");
        for role in [SideName::Master, SideName::Slave] {
            for (name, exchange) in [("paper", ExchangeKind::State), ("wave", ExchangeKind::Wave)] {
                let controller = s.require_controller(name).expect("has it");
                let cols = crate::columns::columns::<3>(role, exchange, controller, 0.2);
                let l = cols.layout("t", live_every(500.0)).unwrap_or_else(|e| panic!("{role:?} {name}: {e}"));
                let defs = l.defs();
                let remote = defs.iter().find(|d| d.topic.ends_with("/remote")).expect("a remote channel");
                let props = &remote.schema["properties"];
                let (has, lacks) = if exchange == ExchangeKind::Wave { ("wave", "dq") } else { ("dq", "wave") };
                assert!(props.get(has).is_some(), "{role:?} {name}: no {has} in {props}");
                assert!(props.get(lacks).is_none(), "{role:?} {name}: {lacks} in {props}");
                let topics: Vec<&str> = defs.iter().map(|d| d.topic.rsplit('/').next().unwrap_or("")).collect();
                assert_eq!(topics, ["joints", "remote", "torque", "estimate", "timing", "link"]);
            }
        }
    }
}
