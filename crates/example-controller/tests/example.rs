//! The example controller of docs/ADD-A-CONTROLLER.md (plain PD on the delayed remote state, no
//! delay compensation), registered from outside the toolkit's crates: run by name through
//! `teleop_sim` as a negative control, and through its executable `teleop-example` (the whole
//! `teleop` command line with it), in `sim`, `compare` and a networked master/slave pair.
//!
//! What it does, measured (the numbers are printed; the guide quotes them):
//!
//! - with the paper's physical gains (`K = 2` Nm/rad, `D = 0.08` Nm s/rad, its defaults) it does
//!   *not* go unstable in this model: the smooth saturation `P`, friction and the hand keep it
//!   bounded, inside the joint range, with errors near the paper's controller's;
//! - stiffened for the zero-delay case (`K = 16`, `D = 0.005`: a few mrad RMS without delay) it
//!   falls into a sustained, saturated oscillation at the paper's delays.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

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
    let text = std::fs::read_to_string(config("comparison")).expect("read")
        + "\n[plain-pd]\nk_nm_per_rad = 1.0\nd_nms_per_rad = 0.1\n";
    let e = Scenario::from_toml(&text, &config("comparison")).expect_err("unknown table");
    assert!(e.to_string().contains("plain-pd"), "{e}");
}

/// The paper's physical gains at the paper's delays: bounded, inside the joint range.
#[test]
fn paper_gains_stay_bounded_at_the_papers_delays() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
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
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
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

// ---------------------------------------------------------------------------------------------
// The executable: the whole `teleop` command line with the example registered.

const EXE: &str = env!("CARGO_BIN_EXE_teleop-example");

/// The networked pair keeps both cores busy at 500 Hz: it runs alone among this binary's tests.
static ALONE: Mutex<()> = Mutex::new(());

fn example(args: &[&str]) -> Output {
    Command::new(EXE).args(args).output().expect("teleop-example runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("JSON")
}

fn header(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("samples.csv")).expect("samples.csv");
    text.lines().next().expect("a header").split(',').map(String::from).collect()
}

#[test]
fn the_example_controller_runs_sim_compare_and_a_networked_pair() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().expect("temp dir");
    let comparison = config("comparison");
    let cfg = comparison.to_str().expect("a UTF-8 path");
    let out = |name: &str| dir.path().join(name).to_str().expect("UTF-8").to_string();

    let o = example(&["controllers"]);
    assert!(o.status.success() && text(&o).contains("plain-pd"), "{}", text(&o));
    let o = example(&["sim", "--help"]);
    assert!(text(&o).contains("plain-pd"), "--controller lists it: {}", text(&o));

    // sim: refused without --allow-unproven-gains (its check proves nothing), then run.
    let o =
        example(&["sim", cfg, "--controller", "plain-pd", "--duration", "1", "--no-plots", "--out", &out("refused")]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("plain PD has no delay-dependent gain condition"), "{}", text(&o));
    let o = example(&[
        "sim",
        cfg,
        "--controller",
        "plain-pd",
        "--duration",
        "1",
        "--no-plots",
        "--allow-unproven-gains",
        "--out",
        &out("sim"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&dir.path().join("sim"));
    assert_eq!((s["controller"].as_str(), s["ticks"].as_u64()), (Some("plain-pd"), Some(500)));
    assert_eq!(s["config"]["plain-pd"]["k_nm_per_rad"], 2.0, "its default table is echoed");
    let h = header(&dir.path().join("sim"));
    assert_eq!(&h[h.len() - 2..], ["springm", "springs"], "its own column, both sides");

    // compare: every controller the scenario has, the example's included.
    let o = example(&["compare", cfg, "--duration", "1", "--no-plots", "--allow-unproven-gains", "--out", &out("cmp")]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("plain PD"), "its label in the table: {}", text(&o));
    let cmp = summary_file(&dir.path().join("cmp/comparison.json"));
    let names: Vec<&str> = cmp.as_object().expect("a map").keys().map(String::as_str).collect();
    assert_eq!(names.len(), 5, "{names:?}");
    assert!(names.contains(&"plain-pd"), "{names:?}");

    // A networked pair, connected directly on loopback, each side a process of teleop-example.
    let free = config("free-motion");
    let (m, s) = (free_port(), free_port());
    let start = SystemTime::now().duration_since(UNIX_EPOCH).expect("clock").as_millis() as u64 + 700;
    let node = |role: &str, bind: u16, peer: u16, cpu: &str| {
        Command::new(EXE)
            .args([role, free.to_str().expect("UTF-8"), "--controller", "plain-pd"])
            .args(["--bind", &format!("127.0.0.1:{bind}"), "--peer", &format!("127.0.0.1:{peer}")])
            .args(["--out", &out(&format!("net/{role}")), "--duration", "2", "--rt", "off", "--cpu", cpu])
            .args(["--start-at-unix-ms", &start.to_string()])
            .spawn()
            .expect("a node starts")
    };
    let mut master = node("master", m, s, "0");
    let mut slave = node("slave", s, m, "1");
    for (role, child) in [("master", &mut master), ("slave", &mut slave)] {
        let status = wait(child, Duration::from_secs(30));
        assert!(status.success(), "{role} exited with {status}");
    }
    for (role, letter) in [("master", "m"), ("slave", "s")] {
        let run = dir.path().join("net").join(role);
        let s = summary(&run);
        assert_eq!(s["controller"].as_str(), Some("plain-pd"), "{role}");
        let (ticks, overruns) = (s["ticks"].as_u64().expect("ticks"), s["overruns"].as_u64().expect("overruns"));
        // Every deadline of the 2 s is executed or counted as missed.
        assert!((ticks + overruns).abs_diff(1000) <= 2, "{role}: {ticks} + {overruns}");
        let received = s["packets"]["received"].as_u64().expect("received");
        assert!(received >= 900, "{role}: received {received} of about 1000");
        assert_eq!(s["final_link_state"].as_str(), Some("tracking"), "{role}");
        assert!(header(&run).contains(&format!("spring{letter}")), "{role}: its column");
    }
}

fn summary_file(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("reads")).expect("JSON")
}

/// Wait for `child` at most `limit`; killed and reported past it.
fn wait(child: &mut std::process::Child, limit: Duration) -> std::process::ExitStatus {
    let until = std::time::Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        if std::time::Instant::now() > until {
            let _ = child.kill();
            panic!("a node did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
