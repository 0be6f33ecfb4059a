//! Tracking metrics (MODEL.md section 7): sync error `q_m - q_s` and the delayed errors `e_m`,
//! `e_s` as RMS and max per joint over the second half of the run; largest `|tau|` per joint;
//! share of ticks with `|tau| > 0.95 tau_M` on any joint. Accumulated online: the cost and the
//! memory do not grow with the run's length.

/// RMS and max of a per-joint signal.
#[derive(Debug, Clone, Default)]
pub struct Accumulator {
    sum_sq: Vec<f64>,
    max_abs: Vec<f64>,
    count: u64,
}

impl Accumulator {
    pub fn new(joints: usize) -> Self {
        Accumulator { sum_sq: vec![0.0; joints], max_abs: vec![0.0; joints], count: 0 }
    }

    pub fn add(&mut self, x: impl IntoIterator<Item = f64>) {
        for (i, v) in x.into_iter().enumerate() {
            self.sum_sq[i] += v * v;
            self.max_abs[i] = self.max_abs[i].max(v.abs());
        }
        self.count += 1;
    }

    pub fn rms(&self) -> Vec<f64> {
        self.sum_sq.iter().map(|s| if self.count == 0 { 0.0 } else { (s / self.count as f64).sqrt() }).collect()
    }

    pub fn max(&self) -> Vec<f64> {
        self.max_abs.clone()
    }

    pub fn count(&self) -> u64 {
        self.count
    }
}

/// Largest `|tau|` per joint and the share of ticks near saturation.
#[derive(Debug, Clone)]
pub struct TorqueStats {
    max_abs: Vec<f64>,
    saturated: u64,
    count: u64,
    /// `0.95 tau_M` per joint.
    threshold: Vec<f64>,
}

impl TorqueStats {
    /// Statistics for joints whose actuators saturate at `tau_max` (one entry per joint).
    pub fn new(tau_max: &[f64]) -> Self {
        let threshold = tau_max.iter().map(|m| 0.95 * m).collect();
        TorqueStats { max_abs: vec![0.0; tau_max.len()], saturated: 0, count: 0, threshold }
    }

    pub fn add(&mut self, tau: impl IntoIterator<Item = f64>) {
        let mut sat = false;
        for (i, v) in tau.into_iter().enumerate() {
            self.max_abs[i] = self.max_abs[i].max(v.abs());
            sat |= v.abs() > self.threshold[i];
        }
        self.saturated += sat as u64;
        self.count += 1;
    }

    pub fn max_abs(&self) -> Vec<f64> {
        self.max_abs.clone()
    }

    pub fn saturated_fraction(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.saturated as f64 / self.count as f64
        }
    }
}
