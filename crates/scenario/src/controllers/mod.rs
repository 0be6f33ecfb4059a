//! The toolkit's controllers as the registry knows them: each one's scenario table, its checks,
//! how a side's controller is built from it, and its gain check. One file per controller; the
//! list below is the one place that registers them.

mod baseline;
mod paper;
mod pd;
mod wave;

pub use baseline::{Baseline, RawBaseline};
pub use paper::{Paper, PaperSides, RawPaper, RawPaperGains};
pub use pd::{Pd, PdSpec, RawPd, RawPdGains};
pub use wave::{RawDelayGain, RawWave, Wave};

use crate::Registry;

/// The paper's controller, [34], P+d and wave variables, in the order `teleop compare` runs them.
pub(crate) fn builtin() -> Registry {
    Registry::empty().with::<Paper>().with::<Baseline>().with::<Pd>().with::<Wave>()
}
