//! The sensor model (MODEL.md section 1.6): encoder quantization, the filtered finite
//! differences, seeded noise, and a side that uses it.

use std::f64::consts::{PI, TAU};

use teleop_core::sensor::{low_pass_factor, quantize, Sensor, SensorConfig};
use teleop_core::Vector;

const DT: f64 = 0.002;

fn config(counts: f64, noise: f64, fv: f64, fa: f64, seed: u64) -> SensorConfig<1> {
    SensorConfig {
        counts_per_rev: [counts],
        noise_std_rad: [noise],
        velocity_cutoff_hz: fv,
        acceleration_cutoff_hz: fa,
        seed,
    }
}

fn v1(x: f64) -> Vector<1> {
    Vector::<1>::new(x)
}

#[test]
fn quantization_rounds_to_the_nearest_count() {
    let counts = 45_000.0;
    let step = TAU / counts;
    for k in -2000..2000 {
        let q = k as f64 * 1.234e-5 + 0.0731;
        let m = quantize(q, counts);
        let n = m / step;
        assert!((n - n.round()).abs() < 1e-9, "{q}: {m} is not a whole count");
        assert!((m - q).abs() <= 0.5 * step + 1e-15, "{q}: error {} > half a step", (m - q).abs());
    }
    // 0 counts: not quantized.
    assert_eq!(quantize(0.123456789, 0.0), 0.123456789);
    // A slow ramp moves the reading one count at a time, never more.
    let mut s = Sensor::new(config(counts, 0.0, 30.0, 10.0, 0), DT, &v1(0.0), &v1(0.0));
    let mut last = s.q()[0];
    let mut moves = 0;
    for k in 1..5000 {
        s.measure(&v1(k as f64 * 1e-6)); // 0.5 mrad/s: 1e-6 rad per tick, a step is 1.4e-4 rad
        let d = s.q()[0] - last;
        assert!(d.abs() < 1e-12 || (d - step).abs() < 1e-12, "tick {k}: jumped {d}");
        moves += usize::from(d > 0.0);
        last = s.q()[0];
    }
    // 5e-3 rad covered: 35 or 36 counts.
    assert!((35..=36).contains(&moves), "{moves} counts");
}

#[test]
fn velocity_filter_is_first_order_with_the_stated_cutoff() {
    // A ramp at 0.3 rad/s from rest, no quantization: the raw difference is 0.3 from the first
    // tick, so the estimate is 0.3 (1 - (1 - a)^n) exactly.
    let (fv, v) = (30.0, 0.3);
    let a = low_pass_factor(fv, DT);
    assert!((a - (1.0 - (-2.0 * PI * 30.0 * DT).exp())).abs() < 1e-15);
    let mut s = Sensor::new(config(0.0, 0.0, fv, 10.0, 0), DT, &v1(0.0), &v1(0.0));
    for n in 1..200 {
        s.measure(&v1(v * n as f64 * DT));
        let want = v * (1.0 - (1.0 - a).powi(n));
        assert!((s.qd()[0] - want).abs() < 1e-9, "tick {n}: {} vs {want}", s.qd()[0]);
    }
    // Time constant 1 / (2 pi 30) = 5.3 ms: 63 % after 2.65 ticks, > 99 % after 15.
    let mut s = Sensor::new(config(0.0, 0.0, fv, 10.0, 0), DT, &v1(0.0), &v1(0.0));
    for n in 1..=15 {
        s.measure(&v1(v * n as f64 * DT));
    }
    assert!(s.qd()[0] > 0.99 * v);
}

/// Steady-state gain of the velocity estimate for `q = sin(2 pi f t)`: the measured amplitude
/// over the true `2 pi f`, after the transient.
fn velocity_gain(f: f64, fv: f64) -> f64 {
    let w = TAU * f;
    let mut s = Sensor::new(config(0.0, 0.0, fv, 10.0, 0), DT, &v1(0.0), &v1(w));
    let mut peak: f64 = 0.0;
    let n = (20.0 / DT) as usize;
    for k in 1..n {
        s.measure(&v1((w * k as f64 * DT).sin()));
        if k > n / 2 {
            peak = peak.max(s.qd()[0].abs());
        }
    }
    peak / w
}

#[test]
fn velocity_gain_at_the_cutoff_is_that_of_the_discrete_filter() {
    // The backward difference times the discrete low-pass, |H(e^{jwT})| at w = 2 pi f:
    // |1 - e^{-jwT}| / T * a / |1 - (1 - a) e^{-jwT}| / w.
    let expected = |f: f64, fv: f64| {
        let (w, a) = (TAU * f, low_pass_factor(fv, DT));
        let wt = w * DT;
        let diff = ((1.0 - wt.cos()).powi(2) + wt.sin().powi(2)).sqrt() / DT;
        let lp = a / ((1.0 - (1.0 - a) * wt.cos()).powi(2) + ((1.0 - a) * wt.sin()).powi(2)).sqrt();
        diff * lp / w
    };
    for (f, fv) in [(30.0, 30.0), (1.0, 30.0), (5.0, 5.0), (60.0, 30.0)] {
        let (got, want) = (velocity_gain(f, fv), expected(f, fv));
        assert!((got - want).abs() < 2e-3, "f = {f} Hz, cutoff {fv} Hz: gain {got} vs {want}");
    }
    // At the cut-off the gain is near 1/sqrt 2 (the sampled filter's is within a few %).
    let g = velocity_gain(30.0, 30.0);
    assert!((g - 0.5f64.sqrt()).abs() < 0.03, "{g}");
    // Well below it, near 1.
    assert!((velocity_gain(1.0, 30.0) - 1.0).abs() < 0.01);
}

#[test]
fn acceleration_converges_to_a_constant_acceleration() {
    let alpha = 2.0;
    let mut s = Sensor::new(config(0.0, 0.0, 30.0, 10.0, 0), DT, &v1(0.0), &v1(0.0));
    for n in 1..2000 {
        let t = n as f64 * DT;
        s.measure(&v1(0.5 * alpha * t * t));
    }
    assert!((s.qdd()[0] - alpha).abs() < 1e-6, "{}", s.qdd()[0]);
    // The velocity lags the true alpha t by the filter's time constant (plus half a tick).
    let t = 1999.0 * DT;
    let lag = (alpha * t - s.qd()[0]) / alpha;
    let tau = 1.0 / (TAU * 30.0);
    assert!((lag - tau).abs() < 0.6 * DT, "lag {lag} s vs tau {tau} s");
}

#[test]
fn noise_is_seeded_gaussian_and_reproducible() {
    let run = |seed| {
        let mut s = Sensor::new(config(0.0, 1e-4, 30.0, 10.0, seed), DT, &v1(0.0), &v1(0.0));
        let mut out = Vec::new();
        for _ in 0..20_000 {
            s.measure(&v1(0.25));
            out.push(s.q()[0] - 0.25);
        }
        out
    };
    let (a, b, c) = (run(7), run(7), run(8));
    assert_eq!(a, b, "same seed, same draws");
    assert_ne!(a, c, "another seed, other draws");
    let n = a.len() as f64;
    let mean = a.iter().sum::<f64>() / n;
    let sd = (a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    // 20 000 draws: the standard error of the mean is 7e-7, of the sd 0.5 %.
    assert!(mean.abs() < 4e-6, "mean {mean}");
    assert!((sd / 1e-4 - 1.0).abs() < 0.03, "sd {sd}");
    // Without noise nothing is drawn: the seed does not matter.
    let quiet = |seed| {
        let mut s = Sensor::new(config(45_000.0, 0.0, 30.0, 10.0, seed), DT, &v1(0.0), &v1(0.0));
        (0..100)
            .map(|k| {
                s.measure(&v1(k as f64 * 1e-4));
                s.qd()[0]
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(quiet(1), quiet(2));
}

#[test]
fn a_resting_sensor_reads_the_initial_state() {
    let q0 = Vector::<3>::new(0.1, 0.1, -0.1);
    let cfg = SensorConfig {
        counts_per_rev: [45_000.0, 45_000.0, 36_000.0],
        noise_std_rad: [0.0; 3],
        velocity_cutoff_hz: 30.0,
        acceleration_cutoff_hz: 10.0,
        seed: 0,
    };
    let mut s = Sensor::new(cfg, DT, &q0, &Vector::<3>::zeros());
    for _ in 0..100 {
        s.measure(&q0);
    }
    assert_eq!(s.qd(), Vector::<3>::zeros());
    assert_eq!(s.qdd(), Vector::<3>::zeros());
    for i in 0..3 {
        assert!((s.q()[i] - q0[i]).abs() <= 0.5 * TAU / cfg.counts_per_rev[i]);
    }
}

#[test]
fn a_stopped_filter_reaches_zero_without_subnormals() {
    // Started at 1 rad/s and held still: the estimates decay geometrically and are flushed to 0
    // below FLUSH_BELOW instead of passing through subnormal numbers.
    let mut s = Sensor::new(config(0.0, 0.0, 30.0, 10.0, 0), DT, &v1(0.2), &v1(1.0));
    for k in 0..5000 {
        s.measure(&v1(0.2));
        for x in [s.qd()[0], s.qdd()[0]] {
            assert!(x == 0.0 || x.abs() >= teleop_core::sensor::FLUSH_BELOW, "tick {k}: {x:e}");
            assert!(!x.is_subnormal(), "tick {k}: {x:e}");
        }
    }
    assert_eq!((s.qd()[0], s.qdd()[0]), (0.0, 0.0));
}

use super::common;

use teleop_core::{AnyController, JointSample, PaperController, PaperGains, Phantom};

/// The master of `comparison-nopayload` driven for 2 s, with or without a coarse encoder.
fn run_master(sensor: Option<SensorConfig<3>>) -> Vec<(teleop_core::TickRecord<3>, JointSample<3>)> {
    let ctrl =
        AnyController::Paper(PaperController::new(PaperGains::MASTER, teleop_core::Vector::repeat(common::TAU_M)));
    let mut side = common::side(Phantom::default(), common::comparison_master_config(), Vector::<3>::zeros(), ctrl);
    if let Some(cfg) = sensor {
        side = side.with_sensor(cfg);
    }
    let remote = JointSample { q: Vector::<3>::new(0.1, 0.1, -0.1), qd: Vector::<3>::zeros() };
    (0..1000)
        .map(|k| {
            let sent = side.sample();
            let r = side
                .step(k as f64 * common::DT, &teleop_core::Remote::new(remote, None), teleop_core::Drive::Control)
                .map(|s| s.record)
                .expect("tick");
            (r, sent)
        })
        .collect()
}

#[test]
fn a_side_with_sensors_controls_on_what_they_read() {
    let coarse = SensorConfig {
        counts_per_rev: [2000.0; 3],
        noise_std_rad: [0.0; 3],
        velocity_cutoff_hz: 30.0,
        acceleration_cutoff_hz: 10.0,
        seed: 0,
    };
    let step = TAU / 2000.0;
    let (perfect, measured) = (run_master(None), run_master(Some(coarse)));
    let mut differs = false;
    for (k, ((rp, sp), (rm, sm))) in perfect.iter().zip(&measured).enumerate() {
        // Perfect sensors: what is sent and controlled on is the plant's state.
        assert_eq!((sp.q, sp.qd), (rp.state.q, rp.state.qd), "tick {k}");
        assert_eq!(rp.error, rp.state.q - Vector::<3>::new(0.1, 0.1, -0.1));
        // With the encoder: the sent angles are whole counts within half a count of the truth, and
        // the controller's error is formed from them.
        for i in 0..3 {
            let c = sm.q[i] / step;
            assert!((c - c.round()).abs() < 1e-9, "tick {k} joint {i}: {} not a count", sm.q[i]);
            assert!((sm.q[i] - rm.state.q[i]).abs() <= 0.5 * step + 1e-12, "tick {k} joint {i}");
        }
        assert_eq!(rm.error, sm.q - Vector::<3>::new(0.1, 0.1, -0.1), "tick {k}");
        differs |= rm.command.tau != rp.command.tau;
    }
    assert!(differs, "a 2000-count encoder must change some torque");
}
