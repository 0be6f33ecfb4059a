//! Reading a run directory: `samples.csv` (hand-parsed) and `summary.json`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::PlotError;

/// Saturation level used when `summary.json` is absent or has no usable
/// `tau_max_nm`.
pub const DEFAULT_TAU_MAX_NM: f64 = 0.2;

/// Column prefixes of the per-joint signals this crate draws.
pub(crate) const MASTER_POS: &str = "qm";
pub(crate) const SLAVE_POS: &str = "qs";
pub(crate) const MASTER_TAU: &str = "taum";
pub(crate) const SLAVE_TAU: &str = "taus";

/// All columns of one `samples.csv`, stored column-wise.
#[derive(Debug)]
pub(crate) struct Samples {
    pub(crate) path: PathBuf,
    names: Vec<String>,
    cols: Vec<Vec<f64>>,
    by_name: HashMap<String, usize>,
}

impl Samples {
    /// Reads and parses `path`.
    pub(crate) fn read(path: &Path) -> Result<Self, PlotError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| PlotError::Io { path: path.to_path_buf(), source })?;
        Self::parse(path, &text)
    }

    /// Parses CSV text; `path` is used only for error messages.
    pub(crate) fn parse(path: &Path, text: &str) -> Result<Self, PlotError> {
        let malformed =
            |line: usize, reason: String| PlotError::MalformedCsv { path: path.to_path_buf(), line, reason };

        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
        let (header_line, header) = loop {
            match lines.next() {
                None => return Err(PlotError::EmptyCsv(path.to_path_buf())),
                Some((_, l)) if l.trim().is_empty() => continue,
                Some((n, l)) => break (n, l.trim_start_matches('\u{feff}')),
            }
        };

        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        let mut by_name = HashMap::with_capacity(names.len());
        for (i, name) in names.iter().enumerate() {
            if name.is_empty() {
                return Err(malformed(header_line, format!("header field {} is empty", i + 1)));
            }
            if by_name.insert(name.clone(), i).is_some() {
                return Err(malformed(header_line, format!("duplicate column name '{name}'")));
            }
        }
        if !by_name.contains_key("t") {
            return Err(PlotError::MissingColumn { path: path.to_path_buf(), column: "t".to_string() });
        }

        let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
        for (line_no, line) in lines {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let mut count = 0usize;
            for (i, field) in line.split(',').enumerate() {
                count += 1;
                if i >= names.len() {
                    continue;
                }
                let field = field.trim();
                let v: f64 = field
                    .parse()
                    .map_err(|_| malformed(line_no, format!("column '{}': '{}' is not a number", names[i], field)))?;
                cols[i].push(v);
            }
            if count != names.len() {
                return Err(malformed(line_no, format!("expected {} fields, found {}", names.len(), count)));
            }
        }
        if cols[0].is_empty() {
            return Err(PlotError::NoSamples(path.to_path_buf()));
        }

        Ok(Self { path: path.to_path_buf(), names, cols, by_name })
    }

    /// The time column `t`.
    pub(crate) fn time(&self) -> &[f64] {
        // `t` is checked to exist in `parse`.
        self.column("t").unwrap_or(&[])
    }

    pub(crate) fn column(&self, name: &str) -> Option<&[f64]> {
        self.by_name.get(name).map(|&i| self.cols[i].as_slice())
    }

    /// Column `{prefix}{joint}` (joint is 1-based), e.g. `qm2`.
    pub(crate) fn joint(&self, prefix: &str, joint: usize) -> Option<&[f64]> {
        self.column(&format!("{prefix}{joint}"))
    }

    /// Highest joint index `k` for which some column `{prefix}{k}` exists,
    /// over all given prefixes (0 if none).
    pub(crate) fn joint_count(&self, prefixes: &[&str]) -> usize {
        self.names
            .iter()
            .filter_map(|name| prefixes.iter().filter_map(|p| joint_index(name, p)).max())
            .max()
            .unwrap_or(0)
    }

    /// True if any column `{prefix}{k}` exists.
    pub(crate) fn has_any(&self, prefix: &str) -> bool {
        self.joint_count(&[prefix]) > 0
    }
}

/// `joint_index("qm12", "qm") == Some(12)`; `None` for `qmx`, `qm`, `qm0`.
fn joint_index(name: &str, prefix: &str) -> Option<usize> {
    let rest = name.strip_prefix(prefix)?;
    if rest.is_empty() || !rest.bytes().all(|b| b.is_ascii_digit()) || rest.starts_with('0') {
        return None;
    }
    rest.parse().ok()
}

/// What `summary.json` tells the figures.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RunMeta {
    pub(crate) tau_max: f64,
    pub(crate) scenario: Option<String>,
    pub(crate) controller: Option<String>,
}

impl Default for RunMeta {
    fn default() -> Self {
        Self { tau_max: DEFAULT_TAU_MAX_NM, scenario: None, controller: None }
    }
}

impl RunMeta {
    /// Reads `dir/summary.json` if present. A missing file gives defaults;
    /// a file that is not valid JSON is an error; fields of the wrong type
    /// (or a non-positive `tau_max_nm`) are ignored.
    pub(crate) fn read(dir: &Path) -> Result<Self, PlotError> {
        let path = dir.join("summary.json");
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(source) => return Err(PlotError::Io { path, source }),
        };
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|source| PlotError::Summary { path, source })?;
        let string = |key: &str| {
            v.get(key).and_then(|x| x.as_str()).map(str::trim).filter(|s| !s.is_empty()).map(str::to_string)
        };
        let tau_max = v
            .get("tau_max_nm")
            .and_then(|x| x.as_f64())
            .filter(|x| x.is_finite() && *x > 0.0)
            .unwrap_or(DEFAULT_TAU_MAX_NM);
        Ok(Self { tau_max, scenario: string("scenario"), controller: string("controller") })
    }

    /// "scenario / controller", or whichever is known, or `None`.
    pub(crate) fn subtitle(&self) -> Option<String> {
        match (&self.scenario, &self.controller) {
            (Some(s), Some(c)) => Some(format!("{s} / {c}")),
            (Some(x), None) | (None, Some(x)) => Some(x.clone()),
            (None, None) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Samples, PlotError> {
        Samples::parse(Path::new("mem.csv"), text)
    }

    #[test]
    fn parses_columns_and_detects_joints() {
        let s = parse("t,qm1,qm2,qs1,qs2,taum1,em1,phi\n0,1,2,3,4,5,6,7\n0.002,1.5,2,3,4,5,6,7\n").unwrap();
        assert_eq!(s.time(), &[0.0, 0.002]);
        assert_eq!(s.joint(MASTER_POS, 1).unwrap(), &[1.0, 1.5]);
        assert_eq!(s.joint_count(&[MASTER_POS, SLAVE_POS]), 2);
        assert_eq!(s.joint_count(&[MASTER_TAU]), 1);
        assert!(!s.has_any(SLAVE_TAU));
        assert!(s.joint(SLAVE_TAU, 1).is_none());
    }

    #[test]
    fn tolerates_crlf_spaces_and_blank_lines() {
        let s = parse("t, qm1 ,qs1\r\n0, 1 ,2\r\n\r\n0.002,NaN,2\r\n").unwrap();
        assert_eq!(s.time().len(), 2);
        assert!(s.joint(MASTER_POS, 1).unwrap()[1].is_nan());
    }

    #[test]
    fn malformed_rows_name_the_line() {
        let cases = [
            ("t,qm1\n0,1\n0.002,abc\n", 3),
            ("t,qm1\n0,1\n0.002\n", 3),
            ("t,qm1\n0,1,2\n", 2),
            ("t,qm1\n0,\n", 2),
            ("t,t\n0,1\n", 1),
            ("t,,qm1\n0,1,2\n", 1),
        ];
        for (text, want) in cases {
            match parse(text) {
                Err(PlotError::MalformedCsv { line, .. }) => assert_eq!(line, want, "{text:?}"),
                other => panic!("{text:?}: expected MalformedCsv, got {other:?}"),
            }
        }
    }

    #[test]
    fn structural_errors() {
        assert!(matches!(parse(""), Err(PlotError::EmptyCsv(_))));
        assert!(matches!(parse("t,qm1\n"), Err(PlotError::NoSamples(_))));
        assert!(matches!(
            parse("time,qm1\n0,1\n"),
            Err(PlotError::MissingColumn { ref column, .. }) if column == "t"
        ));
    }

    #[test]
    fn joint_index_rules() {
        assert_eq!(joint_index("qm1", "qm"), Some(1));
        assert_eq!(joint_index("qm12", "qm"), Some(12));
        assert_eq!(joint_index("qm", "qm"), None);
        assert_eq!(joint_index("qm0", "qm"), None);
        assert_eq!(joint_index("qm+1", "qm"), None);
        assert_eq!(joint_index("qms1", "qm"), None);
        assert_eq!(joint_index("dqm1", "qm"), None);
    }

    #[test]
    fn subtitle_variants() {
        let mut m = RunMeta::default();
        assert_eq!(m.subtitle(), None);
        m.controller = Some("proposed".into());
        assert_eq!(m.subtitle().as_deref(), Some("proposed"));
        m.scenario = Some("fig3".into());
        assert_eq!(m.subtitle().as_deref(), Some("fig3 / proposed"));
    }
}
