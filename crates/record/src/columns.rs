//! A run kind's columns, declared once: each column's name, unit, meaning, how its value is read
//! from the run's tick (a plain function of a tick view `V`) and where the recording puts it
//! (a channel and a field). From the one table come the CSV header ([`Columns::header`]), each
//! tick's row ([`Columns::fill`]), the MCAP layout and the live view's channels
//! ([`Columns::layout`]), and the description of the columns ([`Columns::describe`]).
//!
//! Reading a row is one call of a function pointer per column: nothing is allocated, formatted
//! or looked up by name in a tick.

use crate::mcap::{LayoutError, RowLayout};
use crate::rows::Row;

/// How a column's value is read from a tick view: `read(view, index)`, `index` the column's
/// joint (0-based) or slot, unused by scalar columns.
pub type Read<V> = fn(&V, usize) -> f64;

/// A channel of the recording (`/master/joints`), with its schema's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelId(usize);

/// One column of the table.
#[derive(Debug, Clone)]
pub struct Column<V> {
    /// The CSV header name.
    pub name: String,
    pub unit: &'static str,
    /// What the value is.
    pub about: String,
    read: Read<V>,
    index: usize,
    /// The recording's channel and field (the columns of one field form an array).
    place: Option<(ChannelId, &'static str)>,
    /// One of a per-joint group: an array field in the recording, even for one joint.
    array: bool,
}

/// A recording field that is not a column: a constant of the run, a difference of two columns,
/// or the name of an integer code.
#[derive(Debug, Clone)]
enum Derived {
    Const(f64),
    Difference(String, String),
    Label(String, Vec<&'static str>),
}

#[derive(Debug, Clone)]
enum Entry<V> {
    Column(Column<V>),
    Derived { channel: ChannelId, field: &'static str, source: Derived },
}

/// The columns of one run kind (the simulation's pair, a node, the proxy's packet log).
#[derive(Debug, Clone)]
pub struct Columns<V> {
    entries: Vec<Entry<V>>,
    channels: Vec<(String, &'static str)>,
}

impl<V> Default for Columns<V> {
    fn default() -> Self {
        Columns { entries: Vec::new(), channels: Vec::new() }
    }
}

impl<V> Columns<V> {
    pub fn new() -> Self {
        Self::default()
    }

    /// Declare a recording channel (`topic`, schema `schema`); channels are written in the order
    /// they are declared.
    pub fn channel(&mut self, topic: &str, schema: &'static str) -> ChannelId {
        self.channels.push((topic.to_string(), schema));
        ChannelId(self.channels.len() - 1)
    }

    /// One column.
    pub fn column(
        &mut self,
        name: impl Into<String>,
        unit: &'static str,
        about: impl Into<String>,
        place: Option<(ChannelId, &'static str)>,
        read: Read<V>,
    ) -> &mut Self {
        self.indexed(name, unit, about, place, read, 0)
    }

    /// One column read with `index` (a joint or a slot).
    pub fn indexed(
        &mut self,
        name: impl Into<String>,
        unit: &'static str,
        about: impl Into<String>,
        place: Option<(ChannelId, &'static str)>,
        read: Read<V>,
        index: usize,
    ) -> &mut Self {
        let column = Column { name: name.into(), unit, about: about.into(), read, index, place, array: false };
        assert!(
            self.len() < crate::MAX_COLUMNS,
            "column {:?}: more than {} columns do not fit a row (teleop_record::MAX_COLUMNS)",
            column.name,
            crate::MAX_COLUMNS
        );
        self.entries.push(Entry::Column(column));
        self
    }

    /// `n` columns `{stem}{side}{j}`, `j` = 1..=n, read with the joint index `j - 1`; in the
    /// recording, one array field.
    #[allow(clippy::too_many_arguments)]
    pub fn per_joint(
        &mut self,
        stem: &str,
        side: &str,
        n: usize,
        unit: &'static str,
        about: &str,
        place: Option<(ChannelId, &'static str)>,
        read: Read<V>,
    ) -> &mut Self {
        for j in 0..n {
            self.indexed(format!("{stem}{side}{}", j + 1), unit, format!("{about}, joint {}", j + 1), place, read, j);
            if let Some(Entry::Column(c)) = self.entries.last_mut() {
                c.array = true;
            }
        }
        self
    }

    /// A recording field holding a constant of the run.
    pub fn constant(&mut self, channel: ChannelId, field: &'static str, value: f64) -> &mut Self {
        self.entries.push(Entry::Derived { channel, field, source: Derived::Const(value) });
        self
    }

    /// A recording field `column a - column b`.
    pub fn difference(&mut self, channel: ChannelId, field: &'static str, a: &str, b: &str) -> &mut Self {
        let source = Derived::Difference(a.to_string(), b.to_string());
        self.entries.push(Entry::Derived { channel, field, source });
        self
    }

    /// A recording text field: `labels[code]` of the integer code in column `col`.
    pub fn label(&mut self, channel: ChannelId, field: &'static str, col: &str, labels: &[&'static str]) -> &mut Self {
        let source = Derived::Label(col.to_string(), labels.to_vec());
        self.entries.push(Entry::Derived { channel, field, source });
        self
    }

    fn columns(&self) -> impl Iterator<Item = &Column<V>> {
        self.entries.iter().filter_map(|e| match e {
            Entry::Column(c) => Some(c),
            Entry::Derived { .. } => None,
        })
    }

    /// The number of columns.
    pub fn len(&self) -> usize {
        self.columns().count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The CSV header.
    pub fn header(&self) -> Vec<String> {
        self.columns().map(|c| c.name.clone()).collect()
    }

    /// `(name, unit, about)` of every column, in order.
    pub fn describe(&self) -> Vec<(&str, &'static str, &str)> {
        self.columns().map(|c| (c.name.as_str(), c.unit, c.about.as_str())).collect()
    }

    /// The tick's row: every column read from `view`, in order. Allocates nothing.
    #[inline]
    pub fn fill(&self, view: &V, row: &mut Row) {
        for e in &self.entries {
            if let Entry::Column(c) = e {
                row.push((c.read)(view, c.index));
            }
        }
    }

    /// The recording's layout over these columns: one message per row on each channel, at the
    /// time column `time` (s); the live view gets every `live_every`-th.
    pub fn layout(&self, time: &str, live_every: u32) -> Result<RowLayout, LayoutError> {
        enum Field<'a> {
            Columns(Vec<&'a str>, bool),
            Derived(&'a Derived),
        }
        let mut per_channel: Vec<Vec<(&'static str, Field<'_>)>> = self.channels.iter().map(|_| Vec::new()).collect();
        for e in &self.entries {
            match e {
                Entry::Column(c) => {
                    let Some((ch, field)) = c.place else { continue };
                    let fields = &mut per_channel[ch.0];
                    match fields.iter_mut().find(|(f, _)| *f == field) {
                        Some((_, Field::Columns(cols, _))) => cols.push(&c.name),
                        Some((_, Field::Derived(_))) => return Err(LayoutError::DuplicateField(field)),
                        None => fields.push((field, Field::Columns(vec![&c.name], c.array))),
                    }
                }
                Entry::Derived { channel, field, source } => {
                    per_channel[channel.0].push((field, Field::Derived(source)))
                }
            }
        }
        let mut l = RowLayout::new(&self.header(), time)?;
        for ((topic, schema), fields) in self.channels.iter().zip(per_channel) {
            l = l.channel(topic, schema, live_every);
            for (field, source) in fields {
                l = match source {
                    Field::Columns(cols, false) if cols.len() == 1 => l.column(field, cols[0])?,
                    Field::Columns(cols, _) => l.columns(field, cols)?,
                    Field::Derived(Derived::Const(v)) => l.constant(field, *v),
                    Field::Derived(Derived::Difference(a, b)) => l.difference(field, a, b)?,
                    Field::Derived(Derived::Label(col, labels)) => l.label(field, col, labels)?,
                };
            }
        }
        Ok(l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct View {
        t: f64,
        q: [f64; 2],
        code: f64,
    }

    fn table() -> Columns<View> {
        let mut c = Columns::<View>::new();
        let joints = c.channel("/x/joints", "teleop.Joints");
        let link = c.channel("/x/link", "teleop.LinkState");
        c.column("t", "s", "time", None, |v, _| v.t);
        c.per_joint("q", "m", 2, "rad", "angle", Some((joints, "q")), |v, j| v.q[j]);
        c.constant(joints, "limit", 1.5);
        c.difference(joints, "spread", "qm2", "qm1");
        c.column("state", "", "code", Some((link, "state")), |v, _| v.code);
        c.label(link, "state_name", "state", &["zero", "one"]);
        c
    }

    #[test]
    fn header_row_and_description_come_from_one_table() {
        let c = table();
        assert_eq!(c.header(), ["t", "qm1", "qm2", "state"]);
        let mut row = Row::default();
        c.fill(&View { t: 0.5, q: [1.0, -2.0], code: 1.0 }, &mut row);
        assert_eq!(row.values(), [0.5, 1.0, -2.0, 1.0]);
        assert_eq!(c.describe()[2], ("qm2", "rad", "angle, joint 2"));
        assert_eq!(c.len(), 4);
    }

    #[test]
    fn the_layout_groups_columns_into_channels_and_fields() {
        let defs = table().layout("t", 5).expect("a layout").defs();
        let topics: Vec<&str> = defs.iter().map(|d| d.topic.as_str()).collect();
        assert_eq!(topics, ["/x/joints", "/x/link"]);
        let props = &defs[0].schema["properties"];
        assert_eq!(props["q"]["type"], "array", "per-joint columns are one array field");
        assert!(props["limit"].is_object() && props["spread"].is_object());
        assert_eq!(defs[1].schema["properties"]["state_name"]["type"], "string");
        assert_eq!(defs[0].live_every, 5);
    }

    #[test]
    fn a_derived_field_over_a_missing_column_is_refused() {
        let mut c = table();
        let ch = c.channel("/x/bad", "teleop.Bad");
        c.difference(ch, "d", "qm1", "nope");
        assert!(c.layout("t", 1).is_err());
    }
}
