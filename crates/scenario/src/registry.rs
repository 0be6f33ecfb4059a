//! The controller registry: one list of the controllers an executable knows, from which come the
//! `--controller` values, the scenario tables, the gain checks, `teleop compare`'s set and the
//! controllers' own recorded columns.
//!
//! A controller is registered by implementing [`ControllerDef`] (its name, its scenario table
//! and how that table is checked, how a side's controller is built from it, its gain check, its
//! columns) and adding it to a [`Registry`] ([`Registry::builtin`] for the toolkit's own,
//! [`Registry::with`] for one from another crate). A scenario file then has a table named after
//! each controller it runs (`[paper]`, `[pd]`, ...); it needs tables only for those.
//!
//! The trait is generic over the robot (`build` and `check` are generic in the joint count and
//! the model), so the registry keeps each controller behind the object-safe [`Entry`], whose
//! methods are those generic ones instantiated for every robot model a scenario can name
//! ([`RobotKind`] picks the right one for a model).

use std::any::Any;
use std::fmt::Debug;
use std::marker::PhantomData;
use std::path::Path;
use std::sync::Arc;

use serde::de::DeserializeOwned;
use teleop_core::controller::AnyController;
use teleop_core::gains::GainReport;
use teleop_core::{Chain, DelayProfile, Phantom, PlanarArm, Robot, SideName, Vector};
use toml::de::DeValue;
use toml::Spanned;

use crate::validate::Checker;
use crate::{line_col, ConfigError, Scenario, SideSpec, Sides};

/// Where a side runs: the in-process simulation (which knows the delay profiles exactly) or a
/// networked node (which sees only sender timestamps).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runner {
    Simulation,
    Node,
}

/// A column a controller adds to the recorded rows: its value is the controller's
/// [`teleop_core::controller::Diagnostics::columns`] entry of the same position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerColumn {
    /// The column's stem; the rows name it with the side's letter (`<name>m`, `<name>s`).
    pub name: &'static str,
    pub unit: &'static str,
    /// What it is, in a few words.
    pub about: &'static str,
}

/// A controller as the executables know it.
///
/// Everything a controller needs from a scenario comes from its own table (`[NAME]`), checked
/// once by [`ControllerDef::parse`] into [`ControllerDef::Gains`]; `build` makes one side's
/// controller from them, `check` the gain report `teleop check-gains` prints and `teleop sim`
/// requires to be proven (unless `--allow-unproven-gains`).
pub trait ControllerDef: Send + Sync + 'static {
    /// The checked contents of the controller's table.
    type Gains: Debug + Send + Sync + 'static;
    /// The name: `--controller NAME`, the table `[NAME]`, the run directory of `teleop compare`.
    const NAME: &'static str;
    /// The name in tables and plot legends.
    const LABEL: &'static str;
    /// One line for `--help`.
    const ABOUT: &'static str;
    /// Columns the controller adds to the recorded rows (at most
    /// [`teleop_core::controller::CONTROLLER_COLUMNS`]).
    const COLUMNS: &'static [ControllerColumn] = &[];
    /// The table used when a scenario has none (TOML text; it is echoed into summaries as if the
    /// scenario had it). `None`: a scenario without the table does not have the controller.
    const DEFAULT_TABLE: Option<&'static str> = None;

    /// Check the controller's table.
    fn parse(table: &Table<'_>) -> Result<Self::Gains, ConfigError>;

    /// One side's controller, ready to tick.
    fn build<const N: usize, R: RobotKind<N>>(gains: &Self::Gains, ctx: &SideContext<'_, N, R>) -> AnyController<N, R>;

    /// The gain conditions of the scenario for this controller.
    fn check<const N: usize, R: RobotKind<N>>(gains: &Self::Gains, ctx: &CheckContext<'_, N, R>) -> GainReport;
}

/// What [`ControllerDef::build`] is given: the scenario, its sides, which side, and where it runs.
#[derive(Debug, Clone, Copy)]
pub struct SideContext<'a, const N: usize, R> {
    pub scenario: &'a Scenario,
    pub sides: &'a Sides<N, R>,
    pub side: SideName,
    pub runner: Runner,
}

impl<const N: usize, R> SideContext<'_, N, R> {
    pub fn robot(&self) -> &R {
        &self.sides.robot
    }

    /// This side's specification (plant, initial state, sensors).
    pub fn spec(&self) -> &SideSpec<N> {
        self.sides.spec(self.side)
    }

    /// `tau_M` per joint (Nm).
    pub fn tau_max(&self) -> Vector<N> {
        self.scenario.tau_max_vector()
    }

    /// The tick period (s).
    pub fn period_s(&self) -> f64 {
        self.scenario.period_s()
    }

    /// The profile of the direction this side receives.
    pub fn incoming_delay(&self) -> &DelayProfile {
        self.scenario.incoming_delay(self.side)
    }
}

/// What [`ControllerDef::check`] is given: the scenario and its sides.
#[derive(Debug, Clone, Copy)]
pub struct CheckContext<'a, const N: usize, R> {
    pub scenario: &'a Scenario,
    pub sides: &'a Sides<N, R>,
}

impl<const N: usize, R> CheckContext<'_, N, R> {
    pub fn robot(&self) -> &R {
        &self.sides.robot
    }

    /// `tau_M` per joint (Nm).
    pub fn tau_max(&self) -> Vector<N> {
        self.scenario.tau_max_vector()
    }

    /// The mass of the operator's hand on the master (kg), if the scenario has one.
    pub fn hand_mass(&self) -> Option<f64> {
        self.sides.master.plant.impedance.map(|i| i.mass_kg)
    }
}

/// A controller's table as the scenario file has it, with what its checks need to know.
#[derive(Debug)]
pub struct Table<'a> {
    /// The table's name (the controller's).
    pub name: &'static str,
    pub(crate) value: Spanned<DeValue<'a>>,
    pub(crate) text: &'a str,
    pub(crate) file: &'a Path,
    /// The robot's joint count.
    pub joints: usize,
    /// The tick period (s).
    pub period_s: f64,
    /// The largest `tau_M` (Nm).
    pub tau_max_nm: f64,
}

impl<'a> Table<'a> {
    /// Read the table into its raw schema (use `#[serde(deny_unknown_fields)]`); errors name the
    /// dotted field (`pd.master.k_nm_per_rad`) and its line.
    pub fn deserialize<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        let de = toml::de::ValueDeserializer::from(self.value.clone());
        serde_path_to_error::deserialize::<_, T>(de).map_err(|e| {
            let inner_path = e.path().to_string();
            let inner = e.into_inner();
            let field = if inner_path == "." || inner_path.is_empty() {
                self.name.to_string()
            } else {
                format!("{}.{inner_path}", self.name)
            };
            let mut reason = inner.message().to_string();
            if let Some((line, col)) = inner.span().map(|s| line_col(self.text, s.start)) {
                reason = format!("{reason} (line {line}, column {col})");
            }
            self.error(&field, reason)
        })
    }

    /// The value checks of scenario files (finite, positive, ...), with field names relative to
    /// this table: `check().positive("kp_nm", x)` fails as field `baseline.kp_nm`.
    pub fn check(&self) -> TableCheck<'_> {
        TableCheck { checker: Checker { file: self.file }, prefix: self.name }
    }

    /// An error about `field` (a full dotted path).
    pub fn error(&self, field: &str, reason: impl Into<String>) -> ConfigError {
        ConfigError { file: self.file.to_path_buf(), field: field.to_string(), reason: reason.into() }
    }
}

/// Value checks of a controller's table, with field names relative to it.
#[derive(Debug)]
pub struct TableCheck<'a> {
    checker: Checker<'a>,
    prefix: &'static str,
}

impl TableCheck<'_> {
    fn path(&self, field: &str) -> String {
        format!("{}.{field}", self.prefix)
    }

    /// `x` must be finite.
    pub fn finite(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        self.checker.finite(&self.path(field), x)
    }

    /// `x` must be finite and `> 0`.
    pub fn positive(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        self.checker.positive(&self.path(field), x)
    }

    /// `x` must be finite and `>= 0`.
    pub fn non_negative(&self, field: &str, x: f64) -> Result<f64, ConfigError> {
        self.checker.non_negative(&self.path(field), x)
    }

    /// `x` must be finite and `>= low`.
    pub fn at_least(&self, field: &str, x: f64, low: f64) -> Result<f64, ConfigError> {
        self.checker.finite(&self.path(field), x)?;
        if x >= low {
            Ok(x)
        } else {
            self.fail(field, format!("must be >= {low} (got {x})"))
        }
    }

    /// One entry per joint, each finite and `> 0`.
    pub fn positive_per_joint(&self, field: &str, v: &[f64], joints: usize) -> Result<Vec<f64>, ConfigError> {
        if v.len() != joints {
            return self.fail(field, format!("must have {joints} entries, one per joint (got {})", v.len()));
        }
        for (i, &x) in v.iter().enumerate() {
            self.positive(&format!("{field}[{i}]"), x)?;
        }
        Ok(v.to_vec())
    }

    /// An error about `field` of this table.
    pub fn fail<T>(&self, field: &str, reason: impl Into<String>) -> Result<T, ConfigError> {
        self.checker.fail(&self.path(field), reason)
    }
}

/// A robot model a scenario can name: the model's hook into the registry's entries, whose
/// generic `build` and `check` are instantiated once per model.
pub trait RobotKind<const N: usize>: Robot<N> + Clone + Send + Sync + Debug + 'static {
    /// `entry`'s controller for one side of this robot.
    fn build(entry: &dyn Entry, gains: &Gains, ctx: &SideContext<'_, N, Self>) -> AnyController<N, Self>;
    /// `entry`'s gain check on this robot.
    fn check(entry: &dyn Entry, gains: &Gains, ctx: &CheckContext<'_, N, Self>) -> GainReport;
}

impl RobotKind<3> for Phantom {
    fn build(entry: &dyn Entry, gains: &Gains, ctx: &SideContext<'_, 3, Self>) -> AnyController<3, Self> {
        entry.build_phantom(gains, ctx)
    }
    fn check(entry: &dyn Entry, gains: &Gains, ctx: &CheckContext<'_, 3, Self>) -> GainReport {
        entry.check_phantom(gains, ctx)
    }
}

impl RobotKind<2> for PlanarArm {
    fn build(entry: &dyn Entry, gains: &Gains, ctx: &SideContext<'_, 2, Self>) -> AnyController<2, Self> {
        entry.build_planar(gains, ctx)
    }
    fn check(entry: &dyn Entry, gains: &Gains, ctx: &CheckContext<'_, 2, Self>) -> GainReport {
        entry.check_planar(gains, ctx)
    }
}

/// The [`Entry`] methods and the [`RobotKind`] of a URDF chain of each joint count a scenario may
/// have (`crate::SCENARIO_CHAIN_JOINTS`): an object-safe trait needs one method per type.
macro_rules! chain_kinds {
    ($( $n:literal $build:ident $check:ident ),* $(,)?) => {
        $(
            impl RobotKind<$n> for Chain<$n> {
                fn build(entry: &dyn Entry, gains: &Gains, ctx: &SideContext<'_, $n, Self>) -> AnyController<$n, Self> {
                    entry.$build(gains, ctx)
                }
                fn check(entry: &dyn Entry, gains: &Gains, ctx: &CheckContext<'_, $n, Self>) -> GainReport {
                    entry.$check(gains, ctx)
                }
            }
        )*
        /// The chain entry points of [`Entry`], implemented for every registered definition.
        #[doc(hidden)]
        pub trait ChainEntry {
            $(
                fn $build(&self, gains: &Gains, ctx: &SideContext<'_, $n, Chain<$n>>) -> AnyController<$n, Chain<$n>>;
                fn $check(&self, gains: &Gains, ctx: &CheckContext<'_, $n, Chain<$n>>) -> GainReport;
            )*
        }
        impl<D: ControllerDef> ChainEntry for Registered<D> {
            $(
                fn $build(&self, gains: &Gains, ctx: &SideContext<'_, $n, Chain<$n>>) -> AnyController<$n, Chain<$n>> {
                    D::build(Self::gains(gains), ctx)
                }
                fn $check(&self, gains: &Gains, ctx: &CheckContext<'_, $n, Chain<$n>>) -> GainReport {
                    D::check(Self::gains(gains), ctx)
                }
            )*
        }
    };
}

chain_kinds!(2 build_chain2 check_chain2, 6 build_chain6 check_chain6, 7 build_chain7 check_chain7);

/// A controller's checked gains, as the registry keeps them (the [`ControllerDef::Gains`] of the
/// entry that made them).
pub type Gains = dyn Any + Send + Sync;

/// A registered controller, object-safe: [`ControllerDef`] with its generic methods
/// instantiated for every robot model ([`RobotKind`]). Implemented for every `ControllerDef`
/// through [`Registry::with`]; not meant to be implemented by hand.
pub trait Entry: ChainEntry + Send + Sync + Debug {
    fn name(&self) -> &'static str;
    fn label(&self) -> &'static str;
    fn about(&self) -> &'static str;
    fn columns(&self) -> &'static [ControllerColumn];
    fn default_table(&self) -> Option<&'static str>;
    fn parse(&self, table: &Table<'_>) -> Result<Arc<Gains>, ConfigError>;
    fn build_phantom(&self, gains: &Gains, ctx: &SideContext<'_, 3, Phantom>) -> AnyController<3, Phantom>;
    fn build_planar(&self, gains: &Gains, ctx: &SideContext<'_, 2, PlanarArm>) -> AnyController<2, PlanarArm>;
    fn check_phantom(&self, gains: &Gains, ctx: &CheckContext<'_, 3, Phantom>) -> GainReport;
    fn check_planar(&self, gains: &Gains, ctx: &CheckContext<'_, 2, PlanarArm>) -> GainReport;
}

/// The [`Entry`] of a [`ControllerDef`].
struct Registered<D>(PhantomData<fn() -> D>);

impl<D> Debug for Registered<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("Registered").field(&std::any::type_name::<D>()).finish()
    }
}

impl<D: ControllerDef> Registered<D> {
    /// The gains an entry made are its own type: the scenario keeps each table's gains beside the
    /// entry that parsed them, and nothing else makes them.
    fn gains(gains: &Gains) -> &D::Gains {
        gains.downcast_ref::<D::Gains>().expect("a controller's gains come from its own entry")
    }
}

impl<D: ControllerDef> Entry for Registered<D> {
    fn name(&self) -> &'static str {
        D::NAME
    }
    fn label(&self) -> &'static str {
        D::LABEL
    }
    fn about(&self) -> &'static str {
        D::ABOUT
    }
    fn columns(&self) -> &'static [ControllerColumn] {
        D::COLUMNS
    }
    fn default_table(&self) -> Option<&'static str> {
        D::DEFAULT_TABLE
    }
    fn parse(&self, table: &Table<'_>) -> Result<Arc<Gains>, ConfigError> {
        Ok(Arc::new(D::parse(table)?))
    }
    fn build_phantom(&self, gains: &Gains, ctx: &SideContext<'_, 3, Phantom>) -> AnyController<3, Phantom> {
        D::build(Self::gains(gains), ctx)
    }
    fn build_planar(&self, gains: &Gains, ctx: &SideContext<'_, 2, PlanarArm>) -> AnyController<2, PlanarArm> {
        D::build(Self::gains(gains), ctx)
    }
    fn check_phantom(&self, gains: &Gains, ctx: &CheckContext<'_, 3, Phantom>) -> GainReport {
        D::check(Self::gains(gains), ctx)
    }
    fn check_planar(&self, gains: &Gains, ctx: &CheckContext<'_, 2, PlanarArm>) -> GainReport {
        D::check(Self::gains(gains), ctx)
    }
}

/// The controllers an executable knows, in the order `teleop compare` runs them.
#[derive(Debug, Clone)]
pub struct Registry {
    entries: Arc<Vec<Arc<dyn Entry>>>,
}

impl Registry {
    /// No controller at all.
    pub fn empty() -> Registry {
        Registry { entries: Arc::new(Vec::new()) }
    }

    /// The toolkit's controllers: the paper's, [34], P+d, wave variables.
    pub fn builtin() -> Registry {
        crate::controllers::builtin()
    }

    /// This registry and `D` after it. A name already registered is replaced in place.
    pub fn with<D: ControllerDef>(self) -> Registry {
        let mut entries: Vec<Arc<dyn Entry>> = self.entries.as_ref().clone();
        let entry: Arc<dyn Entry> = Arc::new(Registered::<D>(PhantomData));
        match entries.iter().position(|e| e.name() == D::NAME) {
            Some(i) => entries[i] = entry,
            None => entries.push(entry),
        }
        Registry { entries: Arc::new(entries) }
    }

    /// Every entry, in order.
    pub fn entries(&self) -> impl Iterator<Item = &Arc<dyn Entry>> {
        self.entries.iter()
    }

    /// Every controller's name, in order.
    pub fn names(&self) -> Vec<&'static str> {
        self.entries.iter().map(|e| e.name()).collect()
    }

    /// The entry named `name`.
    pub fn get(&self, name: &str) -> Option<&Arc<dyn Entry>> {
        self.entries.iter().find(|e| e.name() == name)
    }
}

impl Default for Registry {
    fn default() -> Self {
        Registry::builtin()
    }
}

/// A controller a scenario has: its entry and the gains of its table.
#[derive(Debug, Clone)]
pub struct Configured {
    pub entry: Arc<dyn Entry>,
    pub gains: Arc<Gains>,
}

impl Configured {
    pub fn name(&self) -> &'static str {
        self.entry.name()
    }

    pub fn label(&self) -> &'static str {
        self.entry.label()
    }
}
