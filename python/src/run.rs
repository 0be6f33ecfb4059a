//! `teleop.simulate`, `teleop.check_gains` and `teleop.Run`: the simulation of `teleop sim`, its
//! rows handed to a columnar sink (one float64 array per column, filled as the run goes, no CSV
//! in between) while the interpreter is released.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyImportError, PyKeyError, PyRuntimeError, PyTypeError, PyUserWarning};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use teleop_core::gains::GainReport;
use teleop_record::{write_json, CsvWriter};
use teleop_scenario::{Configured, ControllerDef as _, RobotKind, Scenario as Inner, Sides, WithRobot};
use teleop_sim::{RowSink, Summary};

use crate::controller::{has_raised, raise, PyControllers, Raised, UNCHECKED};
use crate::convert::{io_error, scenario_error, to_py};
use crate::scenario::Scenario;
use crate::{SimulationError, UnprovenGainsError};

/// Rows between two looks at Python's signal handlers (Ctrl-C) during a simulation.
const SIGNAL_CHECK_ROWS: u64 = 4096;

/// The rows of a run as columns, filled as they are produced.
struct Columnar {
    cols: Vec<Vec<f64>>,
    raised: Raised,
    rows: u64,
}

impl RowSink for Columnar {
    fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        if has_raised(&self.raised) {
            return Err(std::io::Error::other("a Python controller raised"));
        }
        self.rows += 1;
        if self.rows.is_multiple_of(SIGNAL_CHECK_ROWS) {
            if let Err(e) = Python::attach(|py| py.check_signals()) {
                raise(&self.raised, e);
                return Err(std::io::Error::other("interrupted"));
            }
        }
        for (c, v) in self.cols.iter_mut().zip(values) {
            c.push(*v);
        }
        Ok(())
    }
}

/// The units of a simulation's columns, from the scenario in its summary (`config`, its relative
/// paths anchored at the summary's `scenario_file`): `None` when that scenario no longer builds
/// here (a robot file moved, a controller this package lacks).
pub fn units_of(summary: &Summary) -> Option<Vec<(String, String)>> {
    let registry = crate::scenario::registry();
    let s = Inner::from_document(&summary.config, Path::new(&summary.scenario_file), &registry).ok()?;
    let entry = registry.get(&summary.controller)?.clone();
    // Only the entry's columns are read: no controller is built from these gains.
    let configured = Configured { entry, gains: Arc::new(()) };
    Some(describe(&s, &configured))
}

/// The name and unit of each column of a scenario's rows with `controller`.
fn describe(s: &Inner, controller: &Configured) -> Vec<(String, String)> {
    struct Describe<'a>(&'a Configured);
    impl WithRobot for Describe<'_> {
        type Output = Vec<(String, String)>;
        fn with<const N: usize, R: RobotKind<N>>(self, s: &Inner, _: &Sides<N, R>) -> Self::Output {
            teleop_sim::columns::<N>(s, self.0)
                .describe()
                .into_iter()
                .map(|(name, unit, _)| (name.to_string(), unit.to_string()))
                .collect()
        }
    }
    s.dispatch(Describe(controller))
}

/// What `controller=` names: a registered controller, or Python objects.
enum Choice {
    Registered(String),
    Python { master: Py<PyAny>, slave: Py<PyAny> },
}

fn is_controller_object(o: &Bound<'_, PyAny>) -> PyResult<bool> {
    Ok(o.hasattr("command")? && o.getattr("command")?.is_callable())
}

fn choice(s: &Inner, controller: Option<&Bound<'_, PyAny>>) -> PyResult<Choice> {
    let Some(c) = controller else {
        return Ok(Choice::Registered(s.controller.clone()));
    };
    if c.is_none() {
        return Ok(Choice::Registered(s.controller.clone()));
    }
    if let Ok(name) = c.cast::<PyString>() {
        return Ok(Choice::Registered(name.to_string()));
    }
    if let Ok(d) = c.cast::<PyDict>() {
        let mut keys: Vec<String> = d.keys().iter().map(|k| k.to_string()).collect();
        keys.sort();
        if keys != ["master", "slave"] {
            return Err(PyTypeError::new_err(format!(
                "controller={{...}} takes exactly the keys \"master\" and \"slave\" (got {keys:?})"
            )));
        }
        let side = |k: &str| -> PyResult<Py<PyAny>> {
            let o = d.get_item(k)?.ok_or_else(|| PyKeyError::new_err(k.to_string()))?;
            if !is_controller_object(&o)? {
                return Err(PyTypeError::new_err(format!(
                    "controller[{k:?}] must be an object with a command(obs) method (a registered controller runs on both sides: pass its name)"
                )));
            }
            Ok(o.unbind())
        };
        return Ok(Choice::Python { master: side("master")?, slave: side("slave")? });
    }
    if is_controller_object(c)? {
        let o = c.clone().unbind();
        return Ok(Choice::Python { master: o.clone_ref(c.py()), slave: o });
    }
    Err(PyTypeError::new_err(
        "controller must be None, a registered controller's name (teleop.controllers()), an object with a command(obs) method, or {\"master\": obj, \"slave\": obj}",
    ))
}

/// The controller of a run, its gain report, and the run's error slot.
fn configure(
    py: Python<'_>,
    s: &Inner,
    controller: Option<&Bound<'_, PyAny>>,
) -> PyResult<(Configured, GainReport, Raised, bool)> {
    let raised: Raised = Arc::new(Mutex::new(None));
    s.require_builtin_plants().map_err(|e| scenario_error(py, &e))?;
    match choice(s, controller)? {
        Choice::Registered(name) => {
            let configured = s.require_controller(&name).map_err(|e| scenario_error(py, &e))?.clone();
            let report = s.check_gains(&name).map_err(|e| scenario_error(py, &e))?;
            Ok((configured, report, raised, false))
        }
        Choice::Python { master, slave } => {
            let entry = s
                .registry
                .get(crate::controller::PythonDef::NAME)
                .ok_or_else(|| PyRuntimeError::new_err("this scenario's registry has no Python controller entry"))?
                .clone();
            // Once per object before the run (one object may run both sides).
            let same = master.bind(py).is(slave.bind(py));
            for o in if same { vec![&master] } else { vec![&master, &slave] } {
                let o = o.bind(py);
                if o.hasattr("reset")? {
                    o.call_method0("reset")?;
                }
            }
            let gains = PyControllers { master, slave, raised: raised.clone() };
            let report = GainReport::Unchecked { reason: UNCHECKED.into() };
            Ok((Configured { entry, gains: Arc::new(gains) }, report, raised, true))
        }
    }
}

/// Run a scenario in-process, exactly as `teleop sim` does, and keep its samples as arrays.
///
/// `scenario`: a `teleop.Scenario` or the path of a scenario file. `controller`: `None` (the
/// scenario's own), a registered controller's name (`"paper"`, `"baseline"`, `"pd"`, `"wave"`),
/// an object with `command(obs)` (it runs both sides: `obs.side` says which), or
/// `{"master": a, "slave": b}`. `duration` (s) and `rate_hz` override the scenario's, as
/// `--duration` and `--rate-hz` do.
///
/// A registered controller whose gain conditions do not hold raises `teleop.UnprovenGainsError`
/// unless `allow_unproven_gains=True` (then a `UserWarning`), as `teleop sim` refuses without
/// `--allow-unproven-gains`; a controller written in Python has no condition to check and runs
/// (its summary says `gains_proven: false`). An exception inside a Python controller stops the run
/// and propagates with its traceback. A numerical failure of the plant raises
/// `teleop.SimulationError`, whose `run` holds the samples up to it.
#[pyfunction]
#[pyo3(signature = (scenario, controller=None, duration=None, rate_hz=None, allow_unproven_gains=false))]
pub fn simulate(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    controller: Option<&Bound<'_, PyAny>>,
    duration: Option<f64>,
    rate_hz: Option<f64>,
    allow_unproven_gains: bool,
) -> PyResult<Run> {
    let mut s = (*Scenario::from_arg(py, scenario)?.inner).clone();
    if let Some(d) = duration {
        s.set_duration(d).map_err(|e| scenario_error(py, &e))?;
    }
    if let Some(r) = rate_hz {
        s.set_rate_hz(r).map_err(|e| scenario_error(py, &e))?;
    }
    let (configured, report, raised, python) = configure(py, &s, controller)?;
    if !python && !report.proven() {
        let failures = report.failures();
        let text = format!(
            "{}: the {} controller's gains are not proven stable:\n  {}",
            s.source.display(),
            configured.name(),
            failures.join("\n  ")
        );
        if !allow_unproven_gains {
            let err = UnprovenGainsError::new_err(format!(
                "{text}\n(teleop.check_gains(...) has all numbers; pass allow_unproven_gains=True to run anyway)"
            ));
            err.value(py).setattr("failures", failures)?;
            return Err(err);
        }
        PyErr::warn(py, &py.get_type::<PyUserWarning>(), &std::ffi::CString::new(text).unwrap_or_default(), 1)?;
    }
    let described = describe(&s, &configured);
    let ticks = s.ticks() as usize;
    let mut sink = Columnar {
        cols: (0..described.len()).map(|_| Vec::with_capacity(ticks)).collect(),
        raised: raised.clone(),
        rows: 0,
    };
    let result = py.detach(|| teleop_sim::simulate_into(&s, &configured, &report, &mut sink));
    drop(configured);
    if let Some(e) = raised.lock().unwrap_or_else(|p| p.into_inner()).take() {
        return Err(e);
    }
    let summary = result.map_err(|e| PyRuntimeError::new_err(format!("the simulation stopped: {e}")))?;
    let failure = summary.failure.clone();
    let run = Run::new(py, described, sink.cols, SummaryKind::Simulation(Box::new(summary)))?;
    if let Some(f) = failure {
        let err = SimulationError::new_err(format!("{}: {f}", s.source.display()));
        err.value(py).setattr("run", Py::new(py, run)?)?;
        return Err(err);
    }
    Ok(run)
}

/// The gain conditions of a scenario for a controller (`teleop check-gains`): a dict with
/// `controller`, `proven` (bool), the conditions with their numbers (`paper`, `baseline` per
/// side, or `conditions`), `not_checked` (why, for a controller without a check) and `failures`
/// (one line per condition that does not hold). `controller` as in `simulate`.
#[pyfunction]
#[pyo3(signature = (scenario, controller=None))]
pub fn check_gains<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    controller: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let s = Scenario::from_arg(py, scenario)?;
    let (configured, report, _, _) = configure(py, &s.inner, controller)?;
    let check = teleop_sim::gains::GainCheck::of(configured.name(), &report);
    let d = to_py(py, &check)?;
    d.set_item("failures", report.failures())?;
    Ok(d)
}

/// Which summary a run holds.
#[derive(Debug)]
pub enum SummaryKind {
    /// A simulation's (typed: `save` writes it as `teleop sim` does).
    Simulation(Box<Summary>),
    /// A node's or another run's, as read (JSON).
    Other(serde_json::Value),
}

/// A run's samples and summary.
///
/// `samples`: a dict from each `samples.csv` column name to a 1-D float64 array, in the file's
/// order (`columns`; `units` gives each column's unit). `summary`: a dict equal to what
/// `summary.json` holds. `run["qm1"]` is `run.samples["qm1"]`; `len(run)` is the number of rows.
/// A node's run read from its directory (`teleop.read_run`) has no units (`units` maps each
/// column to `""`) and cannot be saved; a simulation's can.
#[pyclass(frozen, module = "teleop")]
#[derive(Debug)]
pub struct Run {
    names: Vec<String>,
    units: Vec<String>,
    arrays: Vec<Py<PyArray1<f64>>>,
    samples: Py<PyDict>,
    summary_dict: Py<PyAny>,
    summary: SummaryKind,
    rows: usize,
}

impl Run {
    /// A run from its columns (`(name, unit)` each) and values.
    pub fn new(
        py: Python<'_>,
        described: Vec<(String, String)>,
        cols: Vec<Vec<f64>>,
        summary: SummaryKind,
    ) -> PyResult<Run> {
        let rows = cols.first().map_or(0, Vec::len);
        let samples = PyDict::new(py);
        let mut arrays = Vec::with_capacity(cols.len());
        for ((name, _), col) in described.iter().zip(cols) {
            let a = PyArray1::from_vec(py, col);
            samples.set_item(name, &a)?;
            arrays.push(a.unbind());
        }
        let summary_dict = match &summary {
            SummaryKind::Simulation(s) => to_py(py, s.as_ref())?,
            SummaryKind::Other(v) => crate::convert::json_to_py(py, v)?,
        }
        .unbind();
        let (names, units) = described.into_iter().unzip();
        Ok(Run { names, units, arrays, samples: samples.unbind(), summary_dict, summary, rows })
    }

    fn write_samples(&self, py: Python<'_>, path: &Path) -> PyResult<()> {
        let cols: Vec<_> = self.arrays.iter().map(|a| a.bind(py).readonly()).collect();
        let slices: Vec<&[f64]> = cols
            .iter()
            .map(|c| c.as_slice())
            .collect::<Result<_, _>>()
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let mut csv = CsvWriter::create(path, &self.names).map_err(|e| io_error(path, &e))?;
        let mut row = vec![0.0; slices.len()];
        for k in 0..self.rows {
            for (v, c) in row.iter_mut().zip(&slices) {
                *v = c[k];
            }
            csv.row(&row).map_err(|e| io_error(path, &e))?;
        }
        csv.finish().map_err(|e| io_error(path, &e))
    }
}

#[pymethods]
impl Run {
    /// Each column's values, by name (a dict of 1-D float64 arrays).
    #[getter]
    fn samples(&self, py: Python<'_>) -> Py<PyDict> {
        self.samples.clone_ref(py)
    }

    /// What `summary.json` holds, as a dict.
    #[getter]
    fn summary(&self, py: Python<'_>) -> Py<PyAny> {
        self.summary_dict.clone_ref(py)
    }

    /// The column names, in `samples.csv`'s order.
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.names.clone()
    }

    /// Each column's unit (`s`, `rad`, `rad/s`, `Nm`, `1`, ...), by name.
    #[getter]
    fn units<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (n, u) in self.names.iter().zip(&self.units) {
            d.set_item(n, u)?;
        }
        Ok(d)
    }

    fn __len__(&self) -> usize {
        self.rows
    }

    fn __getitem__(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyArray1<f64>>> {
        match self.names.iter().position(|n| n == name) {
            Some(i) => Ok(self.arrays[i].clone_ref(py)),
            None => Err(PyKeyError::new_err(format!("no column {name:?} (columns: {})", self.names.join(", ")))),
        }
    }

    fn __contains__(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    /// The samples as a `pandas.DataFrame` (pandas is optional: `pip install pandas`).
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pd = py
            .import("pandas")
            .map_err(|e| PyImportError::new_err(format!("Run.to_pandas needs pandas (pip install pandas): {e}")))?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("columns", PyList::new(py, &self.names)?)?;
        pd.call_method("DataFrame", (self.samples.bind(py),), Some(&kwargs))
    }

    /// Write the files `teleop sim` writes into `dir` (created): `samples.csv` (byte-identical
    /// to `teleop sim`'s for the same scenario and controller), `summary.json` and, with
    /// `plots=True`, `positions.png` and `torques.png`. Returns the paths written.
    #[pyo3(signature = (dir, plots=true))]
    fn save(&self, py: Python<'_>, dir: PathBuf, plots: bool) -> PyResult<Vec<PathBuf>> {
        let SummaryKind::Simulation(summary) = &self.summary else {
            return Err(PyTypeError::new_err(
                "only a simulation's run can be saved (this one was read from a run directory)",
            ));
        };
        std::fs::create_dir_all(&dir).map_err(|e| io_error(&dir, &e))?;
        let samples = dir.join("samples.csv");
        self.write_samples(py, &samples)?;
        let json = dir.join("summary.json");
        write_json(&json, summary.as_ref()).map_err(|e| io_error(&json, &e))?;
        let mut written = vec![samples, json];
        if plots {
            let figs = py
                .detach(|| teleop_plot::plot_run(&dir))
                .map_err(|e| PyRuntimeError::new_err(format!("plotting {}: {e}", dir.display())))?;
            written.extend(figs);
        }
        Ok(written)
    }

    fn __repr__(&self) -> String {
        let name = match &self.summary {
            SummaryKind::Simulation(s) => format!("{:?}, {}", s.scenario, s.controller),
            SummaryKind::Other(v) => v.get("scenario").map(|s| s.to_string()).unwrap_or_default(),
        };
        format!("Run({name}, {} rows x {} columns)", self.rows, self.names.len())
    }
}
