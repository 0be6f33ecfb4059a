//! What the proxy records (`--mcap`) and serves live (`--live`): one message per datagram
//! released, per direction, on the packet-log thread (behind the same bounded queue as
//! `packets.csv`; the release thread hands over the same entry as without a recording).
//!
//! Channels `/proxy/m2s` and `/proxy/s2m`, stamped with the release instant on the session
//! clock: `seq`, `arrival_s`, `t_send_s`, `scheduled_release_s`, `actual_release_s`,
//! `applied_delay_s` (`actual - t_send`), `profile_delay_s` (`T(actual)`, the profile's delay),
//! `release_error_us` (`actual - scheduled`): the columns of `packets.csv`.

use serde_json::json;
use teleop_record::mcap::{ChannelDef, JsonMessage, Recorder};

use crate::forward::{Direction, PacketLog, PacketValue, PACKET_COLUMNS};

/// The live view gets every this-many-th datagram of a direction (500 Hz nodes: 100 Hz).
pub const LIVE_EVERY: u32 = 5;

/// The proxy's channels, indexed by [`Direction`] (`MasterToSlave` first): every column of
/// [`PACKET_COLUMNS`] but the direction, after `t` (the release instant, s).
pub fn channels() -> Vec<ChannelDef> {
    let mut props = serde_json::Map::new();
    props.insert("t".into(), json!({ "type": "number" }));
    for c in &PACKET_COLUMNS {
        let kind = match c.value {
            PacketValue::Direction => continue,
            PacketValue::Sequence => "integer",
            PacketValue::Seconds(_) | PacketValue::Micros(_) => "number",
        };
        props.insert(c.name.into(), json!({ "type": kind }));
    }
    Direction::BOTH
        .iter()
        .map(|d| {
            let topic = format!("/proxy/{}", d.as_str());
            let mut c = ChannelDef::object(&topic, "teleop.ProxyDatagram", props.clone().into(), LIVE_EVERY);
            c.metadata.insert(teleop_record::mcap::PER_KEY.into(), "datagram".into());
            c
        })
        .collect()
}

/// Record one released datagram on its direction's channel.
pub fn log(rec: &mut Recorder, msg: &mut JsonMessage, e: &PacketLog) {
    msg.begin().number("t", e.actual_ns as f64 * 1e-9);
    for c in &PACKET_COLUMNS {
        match c.value {
            PacketValue::Direction => {}
            PacketValue::Sequence => {
                msg.integer(c.name, e.seq as i64);
            }
            PacketValue::Seconds(f) => {
                msg.number(c.name, f(e) as f64 * 1e-9);
            }
            PacketValue::Micros(f) => {
                msg.number(c.name, f(e) as f64 / 1000.0);
            }
        }
    }
    rec.log(e.direction as usize, e.actual_ns, msg.end());
}
