//! Scenario files (`configs/*.toml`): parsed raw with unknown fields rejected and every choice a
//! typed enum ([`RawScenario`]), then validated into a [`Scenario`] in which every number is explicit and
//! checked and both sides are typed by the robot's joint count ([`Setup`], [`Sides`]). A problem
//! is reported as one [`ConfigError`] naming the file, the field and the reason.
//!
//! What a scenario describes is built here too ([`Scenario::dispatch`], [`Scenario::side_for`]),
//! so the simulation and the nodes run the same sides; and delay profiles given as flags use the
//! same grammar and checks as the files ([`DelaySpec`]).

mod build;
mod controllers;
mod delay;
mod plant;
mod raw;
pub mod registry;
mod sensor;
pub mod urdf;
mod validate;

pub use build::WithRobot;
pub use controllers::{
    Baseline, Paper, PaperSides, Pd, PdSpec, RawBaseline, RawDelayGain, RawPaper, RawPaperGains, RawPd, RawPdGains,
    RawWave, Wave,
};
pub use delay::{DelaySpec, DelaySpecError};
pub use plant::{ExternalPlantSpec, PlantSource, RawPlant};
pub use raw::*;
pub use registry::{
    CheckContext, Configured, ControllerColumn, ControllerDef, Registry, RobotKind, Runner, SideContext, Table,
    TableCheck,
};
pub use sensor::RawSensor;
pub use validate::{LinkSpec, PlausibilitySpec, Scenario, Setup, SideSpec, Sides};

use std::fmt;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// A scenario file could not be used: which file, which field, why.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: PathBuf,
    /// Dotted path of the field, e.g. `master.impedance.mass_kg`; `(file)` or `(syntax)` when the
    /// problem is not one field's.
    pub field: String,
    pub reason: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: field `{}`: {}", self.file.display(), self.field, self.reason)
    }
}

impl std::error::Error for ConfigError {}

impl Scenario {
    /// Read and validate a scenario file with the toolkit's controllers.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        Scenario::load_with(path, &Registry::builtin())
    }

    /// Read and validate a scenario file; its controller tables are those of `registry`.
    pub fn load_with(path: &Path, registry: &Registry) -> Result<Scenario, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            field: "(file)".into(),
            reason: format!("cannot read: {e}"),
        })?;
        Scenario::from_toml_with(&text, path, registry)
    }

    /// Validate scenario text with the toolkit's controllers; `path` names it in errors and
    /// anchors relative trace files.
    pub fn from_toml(text: &str, path: &Path) -> Result<Scenario, ConfigError> {
        Scenario::from_toml_with(text, path, &Registry::builtin())
    }

    /// Validate scenario text; its controller tables are those of `registry`.
    pub fn from_toml_with(text: &str, path: &Path, registry: &Registry) -> Result<Scenario, ConfigError> {
        let parsed = parse(text, path, registry)?;
        validate::validate(parsed, path, registry)
    }

    /// Validate a scenario given as a table (a summary's `config`, a sweep point), as if it were
    /// the text of the file at `path`.
    pub fn from_document(doc: &toml::Table, path: &Path, registry: &Registry) -> Result<Scenario, ConfigError> {
        let text = toml::to_string(doc).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            field: "(document)".into(),
            reason: format!("cannot be written as TOML: {e}"),
        })?;
        Scenario::from_toml_with(&text, path, registry)
    }
}

/// A scenario file read: the fields of the schema, each controller table the registry names (with
/// its span in `text`), and the whole document for the echo in summaries.
pub(crate) struct Parsed<'a> {
    pub raw: RawScenario,
    pub tables: Vec<(&'static str, Spanned<DeValue<'a>>)>,
    pub document: toml::Table,
    pub text: &'a str,
}

/// Parse TOML text into the raw schema, naming the offending field on error; the controller
/// tables (`[paper]`, `[pd]`, ... whatever `registry` names) are set apart for their entries.
pub(crate) fn parse<'a>(text: &'a str, path: &Path, registry: &Registry) -> Result<Parsed<'a>, ConfigError> {
    let err = |field: String, reason: String| ConfigError { file: path.to_path_buf(), field, reason };
    let syntax = |e: toml::de::Error| err("(syntax)".into(), describe_toml_error(text, &e));
    let root = DeTable::parse(text).map_err(syntax)?;
    let span = root.span();
    let mut rest = DeTable::default();
    let mut tables = Vec::new();
    for (key, value) in root.into_inner() {
        match registry.get(key.get_ref()) {
            Some(entry) => tables.push((entry.name(), value)),
            None => {
                rest.insert(key, value);
            }
        }
    }
    let de = toml::de::Deserializer::from(Spanned::new(span, rest));
    let raw = serde_path_to_error::deserialize::<_, RawScenario>(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        let mut reason = inner.message().to_string();
        // The path already ends with an unknown field's own key.
        let field = if field == "." || field.is_empty() { "(top level)".into() } else { field };
        if reason.starts_with("unknown field") && !field.contains('.') {
            reason = format!("{reason}, or a controller's gains table: {}", registry.names().join(", "));
        }
        if let Some((line, col)) = inner.span().map(|s| line_col(text, s.start)) {
            reason = format!("{reason} (line {line}, column {col})");
        }
        err(field, reason)
    })?;
    let document: toml::Table = toml::from_str(text).map_err(syntax)?;
    Ok(Parsed { raw, tables, document, text })
}

/// Parse TOML text into the raw schema (the controller tables of the toolkit's registry set
/// apart), naming the offending field on error.
pub fn parse_raw(text: &str, path: &Path) -> Result<RawScenario, ConfigError> {
    parse(text, path, &Registry::builtin()).map(|p| p.raw)
}

fn describe_toml_error(text: &str, e: &toml::de::Error) -> String {
    match e.span() {
        Some(span) => {
            let (line, col) = line_col(text, span.start);
            format!("malformed TOML at line {line}, column {col}: {}", e.message())
        }
        None => format!("malformed TOML: {}", e.message()),
    }
}

pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|i| before.len() - i).unwrap_or(before.len() + 1);
    (line, col)
}
