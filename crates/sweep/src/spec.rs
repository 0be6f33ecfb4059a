//! The sweep file (TOML, `configs/sweeps/*.toml`) and its expansion into points.
//!
//! ```toml
//! name = "delay-bound"
//! base = "../comparison.toml"          # the base scenario, relative to this file
//! samples = [0]                        # optional: point ids that also write samples.csv
//!
//! [set]                                # optional: changes applied to every point
//! duration_s = 20.0
//!
//! [diverged]                           # optional: the diverged rule's thresholds
//! max_sync_error_rad = 1.0
//! at_stops_fraction = 0.05
//!
//! [[axis]]
//! path = "controller"
//! values = ["paper", "baseline"]
//!
//! [[axis]]                             # two axes in one zip group move together
//! name = "delay_bound_s"
//! path = "delays.master_to_slave.amplitude_s"
//! from = 0.0
//! to = 1.5
//! steps = 16                           # scale = "linear" (default) or "log"
//! zip = "delay"
//!
//! [[axis]]
//! path = "delays.slave_to_master.amplitude_s"
//! from = 0.0
//! to = 1.5
//! steps = 16
//! zip = "delay"
//! ```
//!
//! The points are the product of the dimensions (an axis on its own, or a zip group), in file
//! order, the last dimension varying fastest; point ids count from 0 in that order.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use teleop_scenario::Registry;
use toml::{Table, Value};

use crate::diverged::Thresholds;
use crate::path::FieldPath;
use crate::{results, Fnv, SweepError};

/// The most points one sweep may have (split a larger one into several files).
pub const MAX_POINTS: usize = 100_000_000;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    name: String,
    #[serde(default)]
    description: String,
    base: String,
    #[serde(default)]
    set: Table,
    #[serde(default)]
    diverged: Thresholds,
    #[serde(default)]
    samples: Vec<usize>,
    #[serde(default)]
    axis: Vec<RawAxis>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxis {
    path: String,
    name: Option<String>,
    values: Option<Vec<Value>>,
    from: Option<Value>,
    to: Option<Value>,
    steps: Option<i64>,
    scale: Option<String>,
    zip: Option<String>,
}

/// How an axis's values were given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// An explicit list.
    List,
    /// `from`, `to`, `steps`, evenly spaced.
    Linear,
    /// `from`, `to`, `steps`, evenly spaced in the logarithm.
    Log,
}

impl Scale {
    pub fn as_str(self) -> &'static str {
        match self {
            Scale::List => "list",
            Scale::Linear => "linear",
            Scale::Log => "log",
        }
    }

    pub fn parse(s: &str) -> Option<Scale> {
        match s {
            "list" => Some(Scale::List),
            "linear" => Some(Scale::Linear),
            "log" => Some(Scale::Log),
            _ => None,
        }
    }
}

/// One axis: a scenario field and the values it takes.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Its column in `results.csv` (`name`, or the path).
    pub column: String,
    pub path: FieldPath,
    /// In the base field's type.
    pub values: Vec<Value>,
    pub scale: Scale,
    pub zip: Option<String>,
}

impl Axis {
    /// The controller axis has no column of its own: `results.csv`'s `controller` column is it.
    pub fn is_controller(&self) -> bool {
        self.path.as_str() == "controller"
    }
}

/// One dimension of the product: a lone axis or a zip group (axes indices into
/// [`Sweep::axes`]).
#[derive(Debug, Clone)]
pub struct Dim {
    pub axes: Vec<usize>,
    pub len: usize,
}

/// A parsed and checked sweep file.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub file: PathBuf,
    pub name: String,
    pub description: String,
    pub base_path: PathBuf,
    /// The base scenario as a TOML table, `[set]` applied.
    pub base: Table,
    pub axes: Vec<Axis>,
    pub dims: Vec<Dim>,
    pub thresholds: Thresholds,
    pub samples: Vec<usize>,
    /// Stable across runs, shards and machines: base (after `[set]`), axes, thresholds.
    pub fingerprint: String,
    points: usize,
    /// The dimension of each axis.
    dim_of: Vec<usize>,
    /// The controllers a point may name (the executable's).
    pub registry: Registry,
}

impl Sweep {
    /// Read and check a sweep file (not yet its points as scenarios: see
    /// [`crate::runner::validate_points`]).
    pub fn load(file: &Path) -> Result<Sweep, SweepError> {
        Sweep::load_with(file, &Registry::builtin())
    }

    /// [`Sweep::load`], its points' controllers those of `registry`.
    pub fn load_with(file: &Path, registry: &Registry) -> Result<Sweep, SweepError> {
        let text = std::fs::read_to_string(file)
            .map_err(|e| SweepError::File { file: file.to_path_buf(), reason: format!("cannot read: {e}") })?;
        Sweep::from_toml_with(&text, file, registry)
    }

    /// Check sweep text; `file` names it in errors and anchors `base`.
    pub fn from_toml(text: &str, file: &Path) -> Result<Sweep, SweepError> {
        Sweep::from_toml_with(text, file, &Registry::builtin())
    }

    /// [`Sweep::from_toml`], its points' controllers those of `registry`.
    pub fn from_toml_with(text: &str, file: &Path, registry: &Registry) -> Result<Sweep, SweepError> {
        let fail = |reason: String| SweepError::File { file: file.to_path_buf(), reason };
        let raw: RawSweep = toml::from_str(text).map_err(|e| fail(e.to_string().trim_end().to_string()))?;
        if raw.name.trim().is_empty() {
            return Err(fail("`name` must not be empty".into()));
        }
        raw.diverged.check().map_err(|r| fail(format!("[diverged]: {r}")))?;
        let base_path = normalize(&file.parent().unwrap_or(Path::new("")).join(&raw.base));
        let base_text = std::fs::read_to_string(&base_path)
            .map_err(|e| fail(format!("base = {:?}: cannot read {}: {e}", raw.base, base_path.display())))?;
        let mut base: Table = toml::from_str(&base_text).map_err(|e| {
            fail(format!("base = {:?}: {} is not TOML: {}", raw.base, base_path.display(), e.to_string().trim_end()))
        })?;
        let axis_err = |axis: String, value: &Value, reason: String| SweepError::Axis {
            file: file.to_path_buf(),
            axis,
            value: value.to_string(),
            reason,
        };

        let mut seen_paths: Vec<String> = Vec::new();
        for (key, value) in &raw.set {
            let label = format!("[set] {key}");
            let path = FieldPath::parse(key).map_err(|r| axis_err(label.clone(), value, format!("bad path: {r}")))?;
            path.set(&mut base, value).map_err(|r| axis_err(label.clone(), value, r.to_string()))?;
            seen_paths.push(path.as_str().to_string());
        }

        let mut axes = Vec::new();
        for (i, a) in raw.axis.iter().enumerate() {
            let at = format!("[[axis]] number {} (path {:?})", i + 1, a.path);
            let path = FieldPath::parse(&a.path).map_err(|r| fail(format!("{at}: bad path: {r}")))?;
            if seen_paths.contains(&a.path) {
                return Err(fail(format!("{at}: the path is set twice (by [set] or another axis)")));
            }
            seen_paths.push(a.path.clone());
            let (values, scale) = axis_values(a).map_err(|r| fail(format!("{at}: {r}")))?;
            // Check each value against the base: the path exists, the type fits.
            let mut scratch = base.clone();
            let mut typed = Vec::with_capacity(values.len());
            for v in &values {
                path.set(&mut scratch, v).map_err(|r| axis_err(a.path.clone(), v, r.to_string()))?;
                typed.push(path.get(&scratch).cloned().unwrap_or_else(|| v.clone()));
            }
            let column = a.name.clone().unwrap_or_else(|| a.path.clone());
            let is_controller = a.path == "controller";
            if column.trim().is_empty() {
                return Err(fail(format!("{at}: `name` must not be empty")));
            }
            if is_controller && column != "controller" {
                return Err(fail(format!("{at}: the controller axis is the `controller` column; give it no name")));
            }
            if !is_controller && results::is_fixed_column(&column) {
                return Err(fail(format!(
                    "{at}: the column name {column:?} is one of results.csv's own columns; give the axis a `name`"
                )));
            }
            if axes.iter().any(|x: &Axis| x.column == column) {
                return Err(fail(format!("{at}: two axes have the column name {column:?}; give one a `name`")));
            }
            if let Some(z) = &a.zip {
                if z.trim().is_empty() {
                    return Err(fail(format!("{at}: `zip` must not be empty")));
                }
            }
            axes.push(Axis { column, path, values: typed, scale, zip: a.zip.clone() });
        }

        let mut dims: Vec<(Option<String>, Dim)> = Vec::new();
        for (i, a) in axes.iter().enumerate() {
            let group = a.zip.as_ref().and_then(|z| dims.iter_mut().find(|(g, _)| g.as_ref() == Some(z)));
            match group {
                Some((z, d)) => {
                    if d.len != a.values.len() {
                        let first = &axes[d.axes[0]];
                        return Err(fail(format!(
                            "zip group {:?}: axis `{}` has {} values but `{}` has {}; axes that move together need as many values",
                            z.as_deref().unwrap_or(""),
                            a.path,
                            a.values.len(),
                            first.path,
                            d.len
                        )));
                    }
                    d.axes.push(i);
                }
                None => dims.push((a.zip.clone(), Dim { axes: vec![i], len: a.values.len() })),
            }
        }
        let dims: Vec<Dim> = dims.into_iter().map(|(_, d)| d).collect();
        let mut dim_of = vec![0; axes.len()];
        for (d, dim) in dims.iter().enumerate() {
            for &a in &dim.axes {
                dim_of[a] = d;
            }
        }
        let points = dims
            .iter()
            .try_fold(1usize, |n, d| n.checked_mul(d.len))
            .filter(|&n| n <= MAX_POINTS)
            .ok_or_else(|| fail(format!("more than {MAX_POINTS} points: split the sweep into several files")))?;
        if let Some(&bad) = raw.samples.iter().find(|&&id| id >= points) {
            return Err(fail(format!(
                "samples: point {bad} does not exist (the sweep has {points} points, ids 0..{})",
                points - 1
            )));
        }

        let mut h = Fnv::new();
        h.add(b"teleop-sweep 1");
        h.add(toml::to_string(&base).unwrap_or_default().as_bytes());
        for a in &axes {
            h.add(a.column.as_bytes()).add(a.path.as_str().as_bytes()).add(a.zip.as_deref().unwrap_or("").as_bytes());
            for v in &a.values {
                h.add(v.to_string().as_bytes());
            }
        }
        h.add(raw.diverged.fingerprint().as_bytes());

        Ok(Sweep {
            file: file.to_path_buf(),
            name: raw.name,
            description: raw.description,
            base_path,
            base,
            axes,
            dims,
            thresholds: raw.diverged,
            samples: raw.samples,
            fingerprint: h.hex(),
            points,
            dim_of,
            registry: registry.clone(),
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points
    }

    pub fn is_empty(&self) -> bool {
        self.points == 0
    }

    /// The index into each dimension of point `id` (last dimension fastest).
    pub fn dim_indices(&self, id: usize) -> Vec<usize> {
        let mut rest = id;
        let mut idx = vec![0; self.dims.len()];
        for (d, dim) in self.dims.iter().enumerate().rev() {
            idx[d] = rest % dim.len;
            rest /= dim.len;
        }
        idx
    }

    /// Each axis's value at point `id`, in axis order.
    pub fn values(&self, id: usize) -> Vec<&Value> {
        let idx = self.dim_indices(id);
        self.axes.iter().zip(&self.dim_of).map(|(a, &d)| &a.values[idx[d]]).collect()
    }

    /// `path = value, ...` for messages.
    pub fn describe(&self, id: usize) -> String {
        let v = self.values(id);
        if v.is_empty() {
            return "the base scenario".into();
        }
        self.axes.iter().zip(v).map(|(a, v)| format!("{} = {v}", a.path)).collect::<Vec<_>>().join(", ")
    }

    /// The scenario text of point `id`: the base with every axis set.
    pub fn scenario_text(&self, id: usize) -> String {
        let mut t = self.base.clone();
        for (a, v) in self.axes.iter().zip(self.values(id)) {
            // Checked when the sweep was loaded.
            let _ = a.path.set(&mut t, v);
        }
        toml::to_string(&t).unwrap_or_default()
    }
}

/// `a/b/../c` as `a/c` (lexically: for messages; symbolic links are not followed).
fn normalize(p: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.components().next_back(), Some(Component::Normal(_))) => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// Why an `[[axis]]` table gives no usable values ([`axis_values`]). The `Display` text is the
/// reason alone (the caller names the axis).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum AxisError {
    /// `from` or `to` is not a finite number.
    #[error("`{key}` must be a finite number (got {value})")]
    NotFinite {
        /// The key: `from` or `to`.
        key: &'static str,
        /// The value given.
        value: Value,
    },
    /// Both `values` and a range (`from`, `to`, `steps`) are given.
    #[error("give either `values` or `from`, `to`, `steps`, not both")]
    ValuesAndRange,
    /// Neither `values` nor a range is given.
    #[error("give `values = [...]` or `from`, `to` and `steps`")]
    NoValues,
    /// `scale` with an explicit `values` list.
    #[error("`scale` applies to a range (`from`, `to`, `steps`), not to `values`")]
    ScaleWithValues,
    /// `values = []`.
    #[error("`values` must not be empty")]
    EmptyValues,
    /// A range that lacks one of `from`, `to`, `steps`.
    #[error("a range needs all of `from`, `to` and `steps`")]
    IncompleteRange,
    /// `steps` outside `1..=1000000`.
    #[error("`steps` must be in 1..=1000000 (got {steps})")]
    StepsOutOfRange {
        /// The number of steps given.
        steps: i64,
    },
    /// A `scale` other than `linear` or `log`.
    #[error("`scale` must be \"linear\" or \"log\" (got {scale:?})")]
    UnknownScale {
        /// The scale given.
        scale: String,
    },
    /// `steps = 1` with `from` and `to` different.
    #[error("`steps` = 1 needs `from` = `to` (got {from} and {to})")]
    OneStepNeedsEqualEnds {
        /// The range's start.
        from: f64,
        /// The range's end.
        to: f64,
    },
    /// A log range with an end at or below 0.
    #[error("a log range needs `from` and `to` > 0 (got {from} and {to})")]
    LogRangeNotPositive {
        /// The range's start.
        from: f64,
        /// The range's end.
        to: f64,
    },
}

fn number(v: &Value, key: &'static str) -> Result<f64, AxisError> {
    match v {
        Value::Float(f) if f.is_finite() => Ok(*f),
        Value::Integer(i) => Ok(*i as f64),
        other => Err(AxisError::NotFinite { key, value: other.clone() }),
    }
}

/// An axis's values and how they were given, or why not.
fn axis_values(a: &RawAxis) -> Result<(Vec<Value>, Scale), AxisError> {
    let range = a.from.is_some() || a.to.is_some() || a.steps.is_some();
    match (&a.values, range) {
        (Some(_), true) => Err(AxisError::ValuesAndRange),
        (None, false) => Err(AxisError::NoValues),
        (Some(v), false) => {
            if a.scale.is_some() {
                return Err(AxisError::ScaleWithValues);
            }
            if v.is_empty() {
                return Err(AxisError::EmptyValues);
            }
            Ok((v.clone(), Scale::List))
        }
        (None, true) => {
            let (Some(from), Some(to), Some(steps)) = (&a.from, &a.to, a.steps) else {
                return Err(AxisError::IncompleteRange);
            };
            let (from, to) = (number(from, "from")?, number(to, "to")?);
            if !(1..=1_000_000).contains(&steps) {
                return Err(AxisError::StepsOutOfRange { steps });
            }
            let steps = steps as usize;
            let scale = match a.scale.as_deref() {
                None | Some("linear") => Scale::Linear,
                Some("log") => Scale::Log,
                Some(other) => return Err(AxisError::UnknownScale { scale: other.to_string() }),
            };
            if steps == 1 && from != to {
                return Err(AxisError::OneStepNeedsEqualEnds { from, to });
            }
            if scale == Scale::Log && (from <= 0.0 || to <= 0.0) {
                return Err(AxisError::LogRangeNotPositive { from, to });
            }
            let at = |i: usize| -> f64 {
                if i == 0 {
                    return from;
                }
                if i + 1 == steps {
                    return to;
                }
                let n = (steps - 1) as f64;
                let v = match scale {
                    Scale::Log => (from.ln() + (to.ln() - from.ln()) * (i as f64 / n)).exp(),
                    _ => (from * (n - i as f64) + to * i as f64) / n,
                };
                // Snap to 15 significant digits, so that 1.2 / 24 is 0.05, not
                // 0.049999999999999996 (a relative change below 1e-15).
                format!("{v:.14e}").parse().unwrap_or(v)
            };
            Ok(((0..steps).map(|i| Value::Float(at(i))).collect(), scale))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_base(dir: &Path) {
        std::fs::write(
            dir.join("base.toml"),
            "name = \"b\"\nduration_s = 1.0\ncontroller = \"paper\"\nsubsteps = 4\n[gains]\nk2 = 10.0\np1 = 23.7\n[delay]\namp = 0.6\n",
        )
        .unwrap();
    }

    fn sweep(dir: &Path, body: &str) -> Result<Sweep, SweepError> {
        write_base(dir);
        Sweep::from_toml(&format!("name = \"s\"\nbase = \"base.toml\"\n{body}"), &dir.join("s.toml"))
    }

    fn floats(a: &Axis) -> Vec<f64> {
        a.values.iter().map(|v| v.as_float().unwrap()).collect()
    }

    #[test]
    fn product_with_last_axis_fastest() {
        let tmp = tempfile::tempdir().unwrap();
        let s = sweep(
            tmp.path(),
            "[[axis]]\npath = \"controller\"\nvalues = [\"paper\", \"baseline\"]\n\
             [[axis]]\npath = \"delay.amp\"\nfrom = 0\nto = 1\nsteps = 3\n",
        )
        .unwrap();
        assert_eq!(s.len(), 6);
        assert_eq!(floats(&s.axes[1]), [0.0, 0.5, 1.0]);
        let got: Vec<String> =
            (0..6).map(|i| s.values(i).iter().map(|v| v.to_string()).collect::<Vec<_>>().join(" ")).collect();
        assert_eq!(
            got,
            [
                "\"paper\" 0.0",
                "\"paper\" 0.5",
                "\"paper\" 1.0",
                "\"baseline\" 0.0",
                "\"baseline\" 0.5",
                "\"baseline\" 1.0"
            ]
        );
        let text = s.scenario_text(4);
        let t: Table = toml::from_str(&text).unwrap();
        assert_eq!(t["controller"].as_str(), Some("baseline"));
        assert_eq!(t["delay"]["amp"].as_float(), Some(0.5));
        assert_eq!(t["gains"]["k2"].as_float(), Some(10.0));
    }

    #[test]
    fn zip_groups_move_together() {
        let tmp = tempfile::tempdir().unwrap();
        let s = sweep(
            tmp.path(),
            "[[axis]]\npath = \"gains.k2\"\nvalues = [10, 20, 40]\nzip = \"g\"\n\
             [[axis]]\npath = \"delay.amp\"\nvalues = [0.1, 0.2]\n\
             [[axis]]\npath = \"gains.p1\"\nvalues = [20.0, 30.0, 50.0]\nzip = \"g\"\n",
        )
        .unwrap();
        assert_eq!(s.len(), 6);
        assert_eq!(s.dims.len(), 2);
        for id in 0..6 {
            let v = s.values(id);
            let k2 = v[0].as_float().unwrap();
            let p1 = v[2].as_float().unwrap();
            assert_eq!((k2, p1), [(10.0, 20.0), (20.0, 30.0), (40.0, 50.0)][id / 2]);
            assert_eq!(v[1].as_float().unwrap(), [0.1, 0.2][id % 2]);
        }
        let err = sweep(
            tmp.path(),
            "[[axis]]\npath = \"gains.k2\"\nvalues = [10, 20]\nzip = \"g\"\n[[axis]]\npath = \"gains.p1\"\nvalues = [1.0]\nzip = \"g\"\n",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("zip group \"g\"") && err.contains("has 1 values"), "{err}");
    }

    #[test]
    fn log_ranges_hit_their_ends() {
        let tmp = tempfile::tempdir().unwrap();
        let s = sweep(tmp.path(), "[[axis]]\npath = \"gains.k2\"\nfrom = 1\nto = 1000\nsteps = 4\nscale = \"log\"\n")
            .unwrap();
        let v = floats(&s.axes[0]);
        assert_eq!((v[0], v[3]), (1.0, 1000.0));
        assert!((v[1] - 10.0).abs() < 1e-9 && (v[2] - 100.0).abs() < 1e-9, "{v:?}");
        assert_eq!(s.axes[0].scale, Scale::Log);
    }

    #[test]
    fn bad_axes_name_the_axis_value_and_reason() {
        let tmp = tempfile::tempdir().unwrap();
        let cases = [
            (
                "[[axis]]\npath = \"gains.k9\"\nvalues = [1.0]\n",
                "axis `gains.k9`, value 1.0: the base scenario has no field `gains.k9`",
            ),
            ("[[axis]]\npath = \"controller\"\nvalues = [3]\n", "axis `controller`, value 3: expects a string"),
            ("[[axis]]\npath = \"gains.k2\"\nfrom = 1\nto = 2\n", "needs all of `from`, `to` and `steps`"),
            ("[[axis]]\npath = \"gains.k2\"\nfrom = 0\nto = 2\nsteps = 3\nscale = \"log\"\n", "log range needs"),
            ("[[axis]]\npath = \"gains.k2\"\nvalues = []\n", "must not be empty"),
            ("[[axis]]\npath = \"gains.k2\"\nvalues = [1.0]\nbogus = 1\n", "unknown field `bogus`"),
            ("[set]\n\"gains.nope\" = 2.0\n", "axis `[set] gains.nope`"),
            (
                "[[axis]]\npath = \"gains.k2\"\nname = \"diverged\"\nvalues = [1.0]\n",
                "one of results.csv's own columns",
            ),
            (
                "[[axis]]\npath = \"gains.k2\"\nvalues = [1.0]\n[[axis]]\npath = \"gains.k2\"\nvalues = [2.0]\n",
                "set twice",
            ),
            ("samples = [5]\n[[axis]]\npath = \"gains.k2\"\nvalues = [1.0]\n", "point 5 does not exist"),
        ];
        for (body, want) in cases {
            let err = sweep(tmp.path(), body).unwrap_err();
            assert!(err.is_bad_input());
            let msg = err.to_string();
            assert!(msg.contains(want), "{body:?}: {msg}");
        }
    }

    #[test]
    fn axis_values_say_why_not() {
        let raw = |body: &str| -> RawAxis { toml::from_str(&format!("path = \"x\"\n{body}")).unwrap() };
        let err = |body: &str| axis_values(&raw(body)).unwrap_err();
        assert_eq!(err("values = [1.0]\nfrom = 0"), AxisError::ValuesAndRange);
        assert_eq!(err(""), AxisError::NoValues);
        assert_eq!(err("values = [1.0]\nscale = \"log\""), AxisError::ScaleWithValues);
        assert_eq!(err("values = []"), AxisError::EmptyValues);
        assert_eq!(err("from = 0\nto = 1"), AxisError::IncompleteRange);
        assert_eq!(
            err("from = \"a\"\nto = 1\nsteps = 2"),
            AxisError::NotFinite { key: "from", value: Value::String("a".into()) }
        );
        assert!(matches!(err("from = 0\nto = nan\nsteps = 2"), AxisError::NotFinite { key: "to", .. }));
        assert_eq!(err("from = 0\nto = 1\nsteps = 0"), AxisError::StepsOutOfRange { steps: 0 });
        let e = err("from = 0\nto = 1\nsteps = 2\nscale = \"exp\"");
        assert_eq!(e, AxisError::UnknownScale { scale: "exp".into() });
        assert_eq!(e.to_string(), "`scale` must be \"linear\" or \"log\" (got \"exp\")");
        let e = err("from = 0\nto = 1\nsteps = 1");
        assert_eq!(e, AxisError::OneStepNeedsEqualEnds { from: 0.0, to: 1.0 });
        assert_eq!(e.to_string(), "`steps` = 1 needs `from` = `to` (got 0 and 1)");
        let e = err("from = 0\nto = 1\nsteps = 3\nscale = \"log\"");
        assert_eq!(e, AxisError::LogRangeNotPositive { from: 0.0, to: 1.0 });
        assert_eq!(e.to_string(), "a log range needs `from` and `to` > 0 (got 0 and 1)");
        assert_eq!(err("from = \"a\"\nto = 1\nsteps = 2").to_string(), "`from` must be a finite number (got \"a\")");
        assert_eq!(axis_values(&raw("from = 2\nto = 2\nsteps = 1")).unwrap(), (vec![Value::Float(2.0)], Scale::Linear));
    }

    #[test]
    fn fingerprint_follows_the_content() {
        let tmp = tempfile::tempdir().unwrap();
        let a = sweep(tmp.path(), "[[axis]]\npath = \"gains.k2\"\nvalues = [1.0, 2.0]\n").unwrap();
        let b =
            sweep(tmp.path(), "description = \"other words\"\n[[axis]]\npath = \"gains.k2\"\nvalues = [1.0, 2.0]\n")
                .unwrap();
        let c = sweep(tmp.path(), "[[axis]]\npath = \"gains.k2\"\nvalues = [1.0, 3.0]\n").unwrap();
        assert_eq!(a.fingerprint, b.fingerprint);
        assert_ne!(a.fingerprint, c.fingerprint);
    }

    #[test]
    fn no_axes_is_one_point() {
        let tmp = tempfile::tempdir().unwrap();
        let s = sweep(tmp.path(), "").unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s.describe(0), "the base scenario");
    }
}
