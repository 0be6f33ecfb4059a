//! The example controller of docs/ADD-A-CONTROLLER.md (plain PD on the delayed remote state, no
//! delay compensation), registered from outside the toolkit's crates and run by name through
//! `teleop_sim`, as a negative control. What it does, measured (the numbers are printed; the
//! guide quotes them):
//!
//! - with the paper's physical gains (`K = 2` Nm/rad, `D = 0.08` Nm s/rad, its defaults) it does
//!   *not* go unstable in this model: the smooth saturation `P`, friction and the hand keep it
//!   bounded, inside the joint range, with errors near the paper's controller's;
//! - stiffened for the zero-delay case (`K = 16`, `D = 0.005`: a few mrad RMS without delay) it
//!   falls into a sustained, saturated oscillation at the paper's delays.

use std::path::{Path, PathBuf};

use teleop_example_controller::registry;
use teleop_scenario::Scenario;
use teleop_sim::{simulate, Summary};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{name}.toml"))
}

/// A shipped scenario with its `[plain-pd]` table, and optionally both delays replaced (given in
/// the scenario files' delay syntax).
fn scenario(name: &str, gains: Option<(f64, f64)>, delay: Option<&str>) -> Scenario {
    let text = std::fs::read_to_string(config(name)).expect("read");
    let mut replaced = 0;
    let mut text: String = text
        .lines()
        .map(|l| {
            for key in ["master_to_slave =", "slave_to_master ="] {
                if let (Some(d), true) = (delay, l.starts_with(key)) {
                    replaced += 1;
                    return format!("{key} {d}\n");
                }
            }
            format!("{l}\n")
        })
        .collect();
    assert_eq!(replaced, if delay.is_some() { 2 } else { 0 }, "{name}: delay lines");
    if let Some((k, d)) = gains {
        text.push_str(&format!("\n[plain-pd]\nk_nm_per_rad = {k:?}\nd_nms_per_rad = {d:?}\n"));
    }
    Scenario::from_toml_with(&text, &config(name), &registry()).expect("valid")
}

const ZERO: &str = r#"{ kind = "constant", delay_s = 0.0 }"#;

fn run(s: &Scenario) -> Summary {
    simulate(s, "plain-pd").expect("the example registry has plain-pd").summary
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

fn saturated(s: &Summary) -> f64 {
    s.saturated_fraction.master.max(s.saturated_fraction.slave)
}

fn show(what: &str, s: &Summary) {
    eprintln!(
        "plain PD, {what}: RMS sync error 2nd half {:.4?} rad, max {:.3} rad, saturated {:.1} % (the more saturated side), at stops {:.1} %",
        s.rms_sync_error_rad,
        max(&s.max_sync_error_rad),
        100.0 * saturated(s),
        100.0 * s.at_stops_fraction.master.max(s.at_stops_fraction.slave)
    );
}

/// Registered from outside: every scenario has it (its default table), it is built by name, and
/// its gain check proves nothing.
#[test]
fn the_registered_controller_is_known_by_name_with_its_defaults_and_column() {
    let s = Scenario::load_with(&config("comparison"), &registry()).expect("loads");
    assert_eq!(s.controller_names(), ["paper", "baseline", "pd", "wave", "plain-pd"]);
    assert!(!s.check_gains("plain-pd").expect("has it").proven());
    assert_eq!(s.document["plain-pd"]["k_nm_per_rad"].as_float(), Some(2.0), "the defaults are echoed");
    let c = s.require_controller("plain-pd").expect("has it");
    let header = teleop_sim::header_for(&s, c);
    assert_eq!(&header[header.len() - 2..], ["springm", "springs"]);
    // Without the example's entry, the toolkit does not know the table.
    let text = std::fs::read_to_string(config("comparison")).expect("read") + "\n[plain-pd]\nk_nm_per_rad = 1.0\nd_nms_per_rad = 0.1\n";
    let e = Scenario::from_toml(&text, &config("comparison")).expect_err("unknown table");
    assert!(e.to_string().contains("plain-pd"), "{e}");
}

/// The paper's physical gains at the paper's delays: bounded, inside the joint range.
#[test]
fn paper_gains_stay_bounded_at_the_papers_delays() {
    for name in ["comparison", "free-motion"] {
        let s = scenario(name, None, None);
        let o = run(&s);
        show(&format!("K 2, D 0.08, {name}, paper's delays"), &o);
        assert_eq!((o.ticks, o.failure.as_deref()), (s.ticks(), None), "{name}");
        assert_eq!((o.at_stops_fraction.master, o.at_stops_fraction.slave), (0.0, 0.0), "{name}: {o:?}");
        assert!(max(&o.rms_sync_error_rad) < 0.1, "{name}: {:?}", o.rms_sync_error_rad);
    }
}

/// Stiff PD: tracks without delay, oscillates in saturation at the paper's delays.
#[test]
fn stiff_pd_oscillates_at_the_papers_delays() {
    let stiff = Some((16.0, 0.005));
    let zero = run(&scenario("free-motion", stiff, Some(ZERO)));
    show("K 16, D 0.005, free-motion, no delay", &zero);
    assert!(max(&zero.rms_sync_error_rad) < 0.01, "{:?}", zero.rms_sync_error_rad);
    assert!(saturated(&zero) < 0.05, "{}", saturated(&zero));
    let delayed = run(&scenario("free-motion", stiff, None));
    show("K 16, D 0.005, free-motion, paper's delays", &delayed);
    let comparison = run(&scenario("comparison", stiff, None));
    show("K 16, D 0.005, comparison, paper's delays", &comparison);
    for (name, o) in [("free-motion", &delayed), ("comparison", &comparison)] {
        assert!(saturated(o) > 0.5, "{name}: {}", saturated(o));
        assert!(max(&o.rms_sync_error_rad) > 3.0 * max(&zero.rms_sync_error_rad), "{name}: {:?}", o.rms_sync_error_rad);
    }
}
