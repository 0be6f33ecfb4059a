//! The MCAP recording (and the feed of the live view): channels of JSON messages with a JSON
//! Schema each, so that Foxglove, Lichtblick, the `mcap` CLI or any MCAP reader can plot fields
//! by name; timestamps on the session clock (ns since the run's shared t = 0).
//!
//! Nothing here runs on a real-time thread: a [`Recorder`] lives in the sample writer's thread
//! (behind the same bounded row queue as `samples.csv`, see [`crate::rows::spawn_tapped`]) or
//! in the proxy's packet-log thread. A [`RowLayout`] says which columns of a `samples.csv` row
//! make which channel's message, so a channel's values are the row's values, to the bit.
//!
//! The live view is a [`LiveSink`] that the recorder hands every `live_every`-th message of a
//! channel; the sink must not block (the live server queues, bounded, and drops).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// The MCAP profile field (no ROS conventions: plain JSON channels).
pub const PROFILE: &str = "";
/// The message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// The schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Channel metadata key holding, as JSON, which `samples.csv` columns each field of a row
/// channel was taken from (readers and the tests check values against the CSV with it).
pub const COLUMNS_KEY: &str = "teleop.columns";
/// Channel metadata key: "tick" for a channel with one message per tick.
pub const PER_KEY: &str = "teleop.per";

/// One channel: its topic, JSON Schema, metadata, and how much of it the live view gets.
#[derive(Debug, Clone)]
pub struct ChannelDef {
    pub topic: String,
    pub schema_name: String,
    /// A JSON Schema (draft 2020-12 subset: object, number, integer, string, array).
    pub schema: Value,
    pub metadata: BTreeMap<String, String>,
    /// The live view gets every `live_every`-th message (1: all of them).
    pub live_every: u32,
}

impl ChannelDef {
    /// A channel whose messages are objects with these properties (`name -> JSON Schema`).
    pub fn object(topic: &str, schema_name: &str, properties: Value, live_every: u32) -> ChannelDef {
        ChannelDef {
            topic: topic.to_string(),
            schema_name: schema_name.to_string(),
            schema: json!({ "type": "object", "title": schema_name, "properties": properties }),
            metadata: BTreeMap::new(),
            live_every: live_every.max(1),
        }
    }

    /// The schema as text (what MCAP and the live protocol carry).
    pub fn schema_text(&self) -> String {
        self.schema.to_string()
    }
}

/// What the live view is handed: the message of `channel` (an index into the recorder's
/// channels) at `log_time_ns`. Must not block.
pub trait LiveSink: Send {
    fn publish(&mut self, channel: usize, log_time_ns: u64, payload: &[u8]);
}

/// Counts of a recording (in the runs' `summary.json` under `recording`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordingSummary {
    /// The MCAP file, if one was written.
    pub mcap: Option<PathBuf>,
    /// Messages written to it (all channels).
    pub mcap_messages: u64,
    /// Messages handed to the live view (after decimation).
    pub live_messages: u64,
    /// Event messages lost because the queue to the writer was full.
    pub dropped_events: u64,
    /// The first error writing the MCAP file (the recording stopped there; `samples.csv` went on).
    pub error: Option<String>,
    /// The live server's counts, if it ran.
    pub live: Option<LiveSummary>,
}

/// The live server's counts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LiveSummary {
    pub addr: String,
    /// Clients that completed the WebSocket handshake.
    pub clients: u64,
    /// Messages offered to the server (after decimation).
    pub offered: u64,
    /// Dropped because the server's input queue was full (the server thread fell behind).
    pub dropped_input: u64,
    /// Binary message frames sent to clients (one per subscribed client per message).
    pub sent: u64,
    /// Dropped, oldest first, because a client's queue was full (a slow or stuck client).
    pub dropped_slow_client: u64,
}

#[derive(Debug)]
struct ChannelState {
    mcap_id: u16,
    sequence: u32,
    live_every: u32,
    count: u64,
}

/// Writes messages to an MCAP file and/or hands them to a live sink.
pub struct Recorder {
    mcap: Option<(mcap::Writer<BufWriter<File>>, PathBuf)>,
    live: Option<Box<dyn LiveSink>>,
    channels: Vec<ChannelState>,
    summary: RecordingSummary,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("channels", &self.channels).field("summary", &self.summary).finish()
    }
}

fn io_err(e: mcap::McapError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

impl Recorder {
    /// Create the MCAP file at `mcap` (if given) with `channels` (their schemas first); the
    /// live sink, if given, gets the decimated messages.
    pub fn new(
        mcap: Option<&Path>,
        live: Option<Box<dyn LiveSink>>,
        channels: &[ChannelDef],
    ) -> std::io::Result<Recorder> {
        let mut writer = match mcap {
            Some(path) => {
                let file = BufWriter::with_capacity(1 << 16, File::create(path)?);
                let w = mcap::WriteOptions::new()
                    .compression(Some(mcap::Compression::Zstd))
                    // Compress on this (the writer's) thread: the crate's default is a pool of
                    // zstd worker threads (one per core, 130 MB of address space that a
                    // real-time process's mlockall would then lock, and CPU beside the tick).
                    .compression_threads(0)
                    .profile(PROFILE)
                    .library(concat!("teleop ", env!("CARGO_PKG_VERSION")))
                    .create(file)
                    .map_err(io_err)?;
                Some((w, path.to_path_buf()))
            }
            None => None,
        };
        let mut states = Vec::with_capacity(channels.len());
        for c in channels {
            let mcap_id = match &mut writer {
                Some((w, _)) => {
                    let schema =
                        w.add_schema(&c.schema_name, SCHEMA_ENCODING, c.schema_text().as_bytes()).map_err(io_err)?;
                    w.add_channel(schema, &c.topic, MESSAGE_ENCODING, &c.metadata).map_err(io_err)?
                }
                None => 0,
            };
            states.push(ChannelState { mcap_id, sequence: 0, live_every: c.live_every, count: 0 });
        }
        let summary = RecordingSummary { mcap: writer.as_ref().map(|(_, p)| p.clone()), ..Default::default() };
        Ok(Recorder { mcap: writer, live, channels: states, summary })
    }

    /// Record one message of channel `ch`. An MCAP write error stops the MCAP recording (kept
    /// in the summary); the live view goes on.
    pub fn log(&mut self, ch: usize, log_time_ns: u64, payload: &[u8]) {
        let Some(c) = self.channels.get_mut(ch) else { return };
        if let Some((w, _)) = &mut self.mcap {
            let header = mcap::records::MessageHeader {
                channel_id: c.mcap_id,
                sequence: c.sequence,
                log_time: log_time_ns,
                publish_time: log_time_ns,
            };
            match w.write_to_known_channel(&header, payload) {
                Ok(()) => self.summary.mcap_messages += 1,
                Err(e) => {
                    self.summary.error = Some(e.to_string());
                    self.mcap = None;
                }
            }
        }
        c.sequence = c.sequence.wrapping_add(1);
        if let Some(live) = &mut self.live {
            if c.count % c.live_every as u64 == 0 {
                live.publish(ch, log_time_ns, payload);
                self.summary.live_messages += 1;
            }
        }
        c.count += 1;
    }

    /// A metadata record (for example the run's settings).
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) {
        if let Some((w, _)) = &mut self.mcap {
            if let Err(e) = w.write_metadata(&mcap::records::Metadata { name: name.to_string(), metadata: entries }) {
                self.summary.error.get_or_insert(e.to_string());
            }
        }
    }

    /// An attachment (for example the scenario file, or `summary.json`).
    pub fn attach(&mut self, name: &str, media_type: &str, log_time_ns: u64, data: &[u8]) {
        if let Some((w, _)) = &mut self.mcap {
            let a = mcap::Attachment {
                log_time: log_time_ns,
                create_time: log_time_ns,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data: std::borrow::Cow::Borrowed(data),
            };
            if let Err(e) = w.attach(&a) {
                self.summary.error.get_or_insert(e.to_string());
            }
        }
    }

    /// Counts so far.
    pub fn summary(&self) -> &RecordingSummary {
        &self.summary
    }

    pub fn summary_mut(&mut self) -> &mut RecordingSummary {
        &mut self.summary
    }

    /// Write the MCAP summary and footer and close the file; the counts.
    pub fn finish(mut self) -> std::io::Result<RecordingSummary> {
        self.live = None;
        if let Some((mut w, _)) = self.mcap.take() {
            w.finish().map_err(io_err)?;
            let mut inner = w.into_inner();
            std::io::Write::flush(&mut inner)?;
        }
        match &self.summary.error {
            Some(e) => Err(std::io::Error::other(format!("MCAP recording failed: {e}"))),
            None => Ok(self.summary),
        }
    }
}

/// A JSON object written into a reused buffer: numbers in shortest round-trip decimal (the
/// same digits as `samples.csv`), non-finite numbers as `null`.
#[derive(Default)]
pub struct JsonMessage {
    buf: Vec<u8>,
    fields: usize,
    ryu: ryu::Buffer,
}

impl std::fmt::Debug for JsonMessage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JsonMessage").field("len", &self.buf.len()).finish_non_exhaustive()
    }
}

impl JsonMessage {
    pub fn new() -> JsonMessage {
        JsonMessage { buf: Vec::with_capacity(512), fields: 0, ryu: ryu::Buffer::new() }
    }

    /// Start a new object (clears the previous one).
    pub fn begin(&mut self) -> &mut Self {
        self.buf.clear();
        self.buf.push(b'{');
        self.fields = 0;
        self
    }

    fn key(&mut self, key: &str) {
        if self.fields > 0 {
            self.buf.push(b',');
        }
        self.fields += 1;
        // Keys are the program's own identifiers, but escape anyway.
        let _ = serde_json::to_writer(&mut self.buf, key);
        self.buf.push(b':');
    }

    fn put_number(&mut self, x: f64) {
        if x.is_finite() {
            self.buf.extend_from_slice(self.ryu.format_finite(x).as_bytes());
        } else {
            self.buf.extend_from_slice(b"null");
        }
    }

    pub fn number(&mut self, key: &str, x: f64) -> &mut Self {
        self.key(key);
        self.put_number(x);
        self
    }

    pub fn numbers(&mut self, key: &str, xs: impl IntoIterator<Item = f64>) -> &mut Self {
        self.key(key);
        self.buf.push(b'[');
        for (i, x) in xs.into_iter().enumerate() {
            if i > 0 {
                self.buf.push(b',');
            }
            self.put_number(x);
        }
        self.buf.push(b']');
        self
    }

    pub fn integer(&mut self, key: &str, x: i64) -> &mut Self {
        self.key(key);
        self.buf.extend_from_slice(x.to_string().as_bytes());
        self
    }

    pub fn text(&mut self, key: &str, s: &str) -> &mut Self {
        self.key(key);
        let _ = serde_json::to_writer(&mut self.buf, s);
        self
    }

    /// Close the object; its bytes.
    pub fn end(&mut self) -> &[u8] {
        self.buf.push(b'}');
        &self.buf
    }
}

/// Where a field of a row channel comes from.
#[derive(Debug, Clone)]
enum Source {
    Column(usize),
    Columns(Vec<usize>),
    /// `row[a] - row[b]`.
    Difference(usize, usize),
    /// A constant of the run (for example `tau_M`, to plot beside the torques).
    Const(f64),
    /// The name of the integer code in a column (`labels[code]`).
    Label(usize, Vec<String>),
}

#[derive(Debug, Clone)]
struct RowField {
    name: String,
    source: Source,
}

#[derive(Debug, Clone)]
struct RowChannel {
    def: ChannelDef,
    fields: Vec<RowField>,
}

/// Which columns of a `samples.csv` row make which channel's message: one message per row on
/// each channel, at the row's time column (s) on the session clock.
#[derive(Debug, Clone)]
pub struct RowLayout {
    header: Vec<String>,
    time_col: usize,
    channels: Vec<RowChannel>,
}

/// A recording layout that does not fit its columns.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// A field names a column the header does not have.
    #[error("recording layout: no column {0:?} in the samples header")]
    UnknownColumn(String),
    /// A channel has a column field and a derived field of the same name.
    #[error("recording layout: field {0:?} twice in one channel")]
    DuplicateField(&'static str),
}

impl From<LayoutError> for std::io::Error {
    fn from(e: LayoutError) -> Self {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, e)
    }
}

impl RowLayout {
    /// A layout over `header` with time column `time` (seconds).
    pub fn new(header: &[String], time: &str) -> Result<RowLayout, LayoutError> {
        let mut l = RowLayout { header: header.to_vec(), time_col: 0, channels: Vec::new() };
        l.time_col = l.col(time)?;
        Ok(l)
    }

    fn col(&self, name: &str) -> Result<usize, LayoutError> {
        self.header.iter().position(|h| h == name).ok_or_else(|| LayoutError::UnknownColumn(name.to_string()))
    }

    /// Start a channel (the fields that follow belong to it); every channel gets the row's time
    /// as field `t` first.
    pub fn channel(mut self, topic: &str, schema_name: &str, live_every: u32) -> Self {
        let mut def = ChannelDef::object(topic, schema_name, json!({}), live_every);
        def.metadata.insert(PER_KEY.into(), "tick".into());
        let t = RowField { name: "t".into(), source: Source::Column(self.time_col) };
        self.channels.push(RowChannel { def, fields: vec![t] });
        self
    }

    fn push(mut self, name: &str, source: Source) -> Self {
        if let Some(c) = self.channels.last_mut() {
            c.fields.push(RowField { name: name.to_string(), source });
        }
        self
    }

    /// A number field from one column.
    pub fn column(self, name: &str, col: &str) -> Result<Self, LayoutError> {
        let c = self.col(col)?;
        Ok(self.push(name, Source::Column(c)))
    }

    /// An array field from several columns (joint 1 first).
    pub fn columns<S: AsRef<str>>(self, name: &str, cols: impl IntoIterator<Item = S>) -> Result<Self, LayoutError> {
        let cs = cols.into_iter().map(|c| self.col(c.as_ref())).collect::<Result<Vec<_>, _>>()?;
        Ok(self.push(name, Source::Columns(cs)))
    }

    /// A number field `row[a] - row[b]`.
    pub fn difference(self, name: &str, a: &str, b: &str) -> Result<Self, LayoutError> {
        let (a, b) = (self.col(a)?, self.col(b)?);
        Ok(self.push(name, Source::Difference(a, b)))
    }

    /// A constant number field.
    pub fn constant(self, name: &str, value: f64) -> Self {
        self.push(name, Source::Const(value))
    }

    /// A text field: the name of the integer code in column `col`.
    pub fn label(self, name: &str, col: &str, labels: &[&str]) -> Result<Self, LayoutError> {
        let c = self.col(col)?;
        Ok(self.push(name, Source::Label(c, labels.iter().map(|s| s.to_string()).collect())))
    }

    /// The channels' definitions, with their schemas and the [`COLUMNS_KEY`] metadata.
    pub fn defs(&self) -> Vec<ChannelDef> {
        self.channels
            .iter()
            .map(|c| {
                let mut props = serde_json::Map::new();
                let mut columns = serde_json::Map::new();
                for f in &c.fields {
                    let number = json!({ "type": ["number", "null"] });
                    let (schema, origin) = match &f.source {
                        Source::Column(i) => (number, json!(self.header[*i])),
                        Source::Columns(cs) => (
                            json!({ "type": "array", "items": number }),
                            json!(cs.iter().map(|i| &self.header[*i]).collect::<Vec<_>>()),
                        ),
                        Source::Difference(a, b) => (number, json!({ "minus": [self.header[*a], self.header[*b]] })),
                        Source::Const(v) => (number, json!({ "const": v })),
                        Source::Label(i, _) => (json!({ "type": "string" }), json!({ "label_of": self.header[*i] })),
                    };
                    props.insert(f.name.clone(), schema);
                    columns.insert(f.name.clone(), origin);
                }
                let mut def = c.def.clone();
                def.schema = json!({ "type": "object", "title": def.schema_name, "properties": props });
                def.metadata.insert(COLUMNS_KEY.into(), Value::Object(columns).to_string());
                def
            })
            .collect()
    }

    pub fn len(&self) -> usize {
        self.channels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// The row's time on the session clock (ns).
    pub fn time_ns(&self, row: &[f64]) -> u64 {
        row.get(self.time_col).map_or(0, |t| (t * 1e9).round().max(0.0) as u64)
    }

    /// Log `row` on this layout's channels, which are the recorder's `first..first + len()`.
    pub fn log(&self, rec: &mut Recorder, first: usize, row: &[f64], msg: &mut JsonMessage) {
        let t_ns = self.time_ns(row);
        let at = |i: usize| row.get(i).copied().unwrap_or(f64::NAN);
        for (k, c) in self.channels.iter().enumerate() {
            msg.begin();
            for f in &c.fields {
                match &f.source {
                    Source::Column(i) => msg.number(&f.name, at(*i)),
                    Source::Columns(cs) => msg.numbers(&f.name, cs.iter().map(|i| at(*i))),
                    Source::Difference(a, b) => msg.number(&f.name, at(*a) - at(*b)),
                    Source::Const(v) => msg.number(&f.name, *v),
                    Source::Label(i, labels) => {
                        let code = at(*i);
                        let name = (code >= 0.0).then(|| labels.get(code as usize)).flatten();
                        msg.text(&f.name, name.map_or("unknown", |s| s.as_str()))
                    }
                };
            }
            rec.log(first + k, t_ns, msg.end());
        }
    }
}

/// An event for the recording, from a non-real-time thread (the nodes' log thread): its
/// channel, its time on the session clock if known (else the time of the last row recorded),
/// and its JSON message.
#[derive(Debug, Clone)]
pub struct EventRecord {
    pub channel: usize,
    pub time_ns: Option<u64>,
    pub payload: Vec<u8>,
}

/// The sending end of the event queue (bounded; a full queue drops and counts).
#[derive(Debug, Clone)]
pub struct EventSender {
    tx: Sender<EventRecord>,
    dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl EventSender {
    pub fn send(&self, e: EventRecord) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send(e) {
            self.dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }
}

/// A recording fed by `samples.csv` rows (a [`crate::rows::RowTap`]) and by events: the row
/// layout's channels first, then the event channels.
#[derive(Debug)]
pub struct RowRecording {
    recorder: Recorder,
    layout: RowLayout,
    msg: JsonMessage,
    events: Receiver<EventRecord>,
    dropped_events: std::sync::Arc<std::sync::atomic::AtomicU64>,
    last_ns: u64,
    /// Log every row up to this many (0: all).
    pub max_rows: u64,
}

impl RowRecording {
    /// `recorder` must have been made with `layout.defs()` followed by the event channels.
    /// Events queue up to `event_capacity`.
    pub fn new(recorder: Recorder, layout: RowLayout, event_capacity: usize) -> (RowRecording, EventSender) {
        let (tx, rx) = crossbeam_channel::bounded(event_capacity);
        let dropped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let r = RowRecording {
            recorder,
            layout,
            msg: JsonMessage::new(),
            events: rx,
            dropped_events: dropped.clone(),
            last_ns: 0,
            max_rows: 0,
        };
        (r, EventSender { tx, dropped })
    }

    fn drain(&mut self) {
        while let Ok(e) = self.events.try_recv() {
            let t = e.time_ns.unwrap_or(self.last_ns);
            self.recorder.log(e.channel, t, &e.payload);
        }
    }

    /// Record what is still queued and hand back the recorder (to attach the summary and finish).
    pub fn into_recorder(mut self) -> Recorder {
        self.drain();
        self.recorder.summary.dropped_events = self.dropped_events.load(std::sync::atomic::Ordering::Relaxed);
        self.recorder
    }
}

impl crate::rows::RowTap for RowRecording {
    fn row(&mut self, values: &[f64]) {
        self.layout.log(&mut self.recorder, 0, values, &mut self.msg);
        self.last_ns = self.layout.time_ns(values);
        self.drain();
    }

    fn idle(&mut self) {
        self.drain();
    }
}

/// Run metadata for [`Recorder::metadata`] from `(key, value)` pairs.
pub fn entries<K: ToString, V: ToString>(pairs: impl IntoIterator<Item = (K, V)>) -> BTreeMap<String, String> {
    pairs.into_iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
}

/// What [`merge`] wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MergeSummary {
    /// Messages per input, in the order given.
    pub messages: Vec<u64>,
    pub attachments: u64,
    pub metadata: u64,
}

/// Join MCAP recordings of one run (the master's, the slave's, the proxy's: their channels have
/// distinct topics, their times share the session clock) into one file at `out`, messages in
/// time order. Each input's metadata and attachments are kept, named `<label>/<name>`. Each
/// input is read into memory whole (a recording is a few MB per minute).
pub fn merge(inputs: &[(String, PathBuf)], out: &Path) -> std::io::Result<MergeSummary> {
    let with_path = |p: &Path, e: mcap::McapError| std::io::Error::other(format!("{}: {e}", p.display()));
    let bytes = inputs
        .iter()
        .map(|(_, p)| std::fs::read(p).map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", p.display()))))
        .collect::<Result<Vec<_>, _>>()?;
    let file = BufWriter::with_capacity(1 << 16, File::create(out)?);
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile(PROFILE)
        .library(concat!("teleop ", env!("CARGO_PKG_VERSION"), " merge"))
        .create(file)
        .map_err(io_err)?;
    let mut summary = MergeSummary { messages: vec![0; inputs.len()], ..Default::default() };
    for ((label, path), b) in inputs.iter().zip(&bytes) {
        let Some(s) = mcap::Summary::read(b).map_err(|e| with_path(path, e))? else { continue };
        for m in &s.metadata_indexes {
            let mut md = mcap::read::metadata(b, m).map_err(|e| with_path(path, e))?;
            md.name = format!("{label}/{}", md.name);
            w.write_metadata(&md).map_err(io_err)?;
            summary.metadata += 1;
        }
        for a in &s.attachment_indexes {
            let mut att = mcap::read::attachment(b, a).map_err(|e| with_path(path, e))?;
            att.name = format!("{label}/{}", att.name);
            w.attach(&att).map_err(io_err)?;
            summary.attachments += 1;
        }
    }
    let mut streams = Vec::new();
    for ((_, path), b) in inputs.iter().zip(&bytes) {
        streams.push(mcap::MessageStream::new(b).map_err(|e| with_path(path, e))?.peekable());
    }
    let mut ids: std::collections::HashMap<(usize, u16), u16> = std::collections::HashMap::new();
    loop {
        // The input whose next message is the earliest (ties: the first input).
        let mut best: Option<(usize, u64)> = None;
        for (i, s) in streams.iter_mut().enumerate() {
            match s.peek() {
                Some(Ok(m)) if best.is_none_or(|(_, t)| m.log_time < t) => best = Some((i, m.log_time)),
                Some(Ok(_)) | None => {}
                Some(Err(_)) => {
                    let Some(Err(e)) = s.next() else { unreachable!("peeked an error") };
                    return Err(with_path(&inputs[i].1, e));
                }
            }
        }
        let Some((i, _)) = best else { break };
        let Some(Ok(m)) = streams[i].next() else { unreachable!("peeked a message") };
        // Channel (and schema) ids are each file's own: give each input's channels new ones.
        let id = match ids.get(&(i, m.channel.id)) {
            Some(id) => *id,
            None => {
                let c = &m.channel;
                let schema = match &c.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).map_err(io_err)?,
                    None => 0,
                };
                let id = w.add_channel(schema, &c.topic, &c.message_encoding, &c.metadata).map_err(io_err)?;
                ids.insert((i, c.id), id);
                id
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).map_err(io_err)?;
        summary.messages[i] += 1;
    }
    w.finish().map_err(io_err)?;
    std::io::Write::flush(&mut w.into_inner())?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Vec<String> {
        ["t", "q1", "q2", "ts", "state"].map(String::from).to_vec()
    }

    #[test]
    fn a_row_becomes_one_message_per_channel_with_the_rows_digits() {
        let layout = RowLayout::new(&header(), "t")
            .unwrap()
            .channel("/x/state", "x.State", 1)
            .columns("q", ["q1", "q2"])
            .unwrap()
            .difference("age_s", "t", "ts")
            .unwrap()
            .channel("/x/link", "x.Link", 5)
            .label("state", "state", &["tracking", "hold"])
            .unwrap()
            .constant("tau_max", 2.5);
        let defs = layout.defs();
        assert_eq!(defs.len(), 2);
        assert_eq!(defs[0].schema["properties"]["q"]["type"], "array");
        let cols: Value = serde_json::from_str(&defs[0].metadata[COLUMNS_KEY]).unwrap();
        assert_eq!(cols["q"], json!(["q1", "q2"]));
        struct Keep(std::sync::Arc<std::sync::Mutex<Vec<(usize, u64, String)>>>);
        impl LiveSink for Keep {
            fn publish(&mut self, channel: usize, t: u64, payload: &[u8]) {
                self.0.lock().unwrap().push((channel, t, String::from_utf8(payload.to_vec()).unwrap()));
            }
        }
        let kept = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let mut rec = Recorder::new(Some(&path), Some(Box::new(Keep(kept.clone()))), &defs).unwrap();
        let mut msg = JsonMessage::new();
        for k in 0..10 {
            let t = k as f64 * 0.002;
            layout.log(&mut rec, 0, &[t, 0.1 + t, f64::NAN, t - 0.0005, (k % 2) as f64], &mut msg);
        }
        let s = rec.finish().unwrap();
        assert_eq!(s.mcap_messages, 20);
        // Live: every message of channel 0, every 5th of channel 1.
        let kept = kept.lock().unwrap();
        assert_eq!(kept.iter().filter(|m| m.0 == 0).count(), 10);
        assert_eq!(kept.iter().filter(|m| m.0 == 1).count(), 2);
        let third: Value = serde_json::from_str(&kept[2].2).unwrap();
        assert_eq!(third["q"][0].as_f64(), Some(0.1 + 0.002));
        assert!(third["q"][1].is_null(), "NaN is null: {third}");
        assert_eq!(third["age_s"].as_f64(), Some(0.002 - (0.002 - 0.0005)));
        assert!(kept.iter().any(|m| m.2.contains(r#""state":"hold""#)), "{kept:?}");
        assert_eq!(kept[2].1, 2_000_000);
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(b"\x89MCAP0\r\n"));
        assert!(bytes.ends_with(b"\x89MCAP0\r\n"));
    }
}
