//! The MCAP recording and the live view, checked from outside: the recordings are
//! read with the Python `mcap` package (`tests/py/check_mcap.py`; `.ci/run` installs it) and the
//! live server is read by a Foxglove WebSocket client written against the published protocol
//! with Python's standard library (`tests/py/live_client.py`), neither of them the project's code.

use std::net::TcpListener;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

use crate::util::figures::assert_networked_run;
use crate::util::proc::{node_args, SLAVE};
use crate::util::{
    config, path_str, root, serial, spawn_proxy, start_in, teleop, NodeSummary, Ports, Proc, Samples, Trio, MASTER,
};

/// Run a script of `tests/py` with `args`; its standard output (it must exit 0).
fn python(script: &str, args: &[String]) -> String {
    let out = Command::new("python3")
        .arg(root().join("tests/py").join(script))
        .args(args)
        .current_dir(root())
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{script} {args:?} failed ({}):\n{stdout}\n{}\n(the checks need the Python `mcap` package: python3 -m pip install mcap)",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// `check_mcap.py`'s counts for `mcap` against `--csv` or `--packets` `against`.
fn check(mcap: &Path, flag: &str, against: &Path) -> Value {
    check_args(&["--mcap".into(), path_str(mcap), flag.into(), path_str(against)])
}

/// `check_mcap.py`'s counts with `args` (only `--mcap`: the schema checks alone).
fn check_args(args: &[String]) -> Value {
    let out = python("check_mcap.py", args);
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("check_mcap output {out:?}: {e}"))
}

fn count(v: &Value, topic: &str) -> u64 {
    v["channels"][topic].as_u64().unwrap_or_else(|| panic!("no channel {topic} in {v}"))
}

#[test]
fn a_simulation_recording_has_one_message_per_tick_equal_to_samples_csv_which_it_leaves_unchanged() {
    // (`teleop` takes the shared guard itself: a second read lock of this thread could wait
    // behind a real-time test's waiting write lock.)
    let dir = tempfile::tempdir().expect("temp dir");
    let (plain, recorded) = (dir.path().join("plain"), dir.path().join("recorded"));
    let scenario = path_str(&config("comparison"));
    let mcap = recorded.join("sim.mcap");
    teleop(["sim", &scenario, "--duration", "1.5", "--no-plots", "--out", &path_str(&plain)]).expect_code(0);
    teleop([
        "sim",
        &scenario,
        "--duration",
        "1.5",
        "--no-plots",
        "--out",
        &path_str(&recorded),
        "--mcap",
        &path_str(&mcap),
    ])
    .expect_code(0);
    let a = std::fs::read(plain.join("samples.csv")).expect("samples");
    let b = std::fs::read(recorded.join("samples.csv")).expect("samples");
    assert!(a == b, "samples.csv differs with --mcap");
    let v = check(&mcap, "--csv", &recorded.join("samples.csv"));
    let rows = Samples::read(&recorded).len() as u64;
    assert_eq!(rows, 750);
    for topic in [
        "/master/joints",
        "/master/torque",
        "/master/estimate",
        "/slave/joints",
        "/slave/torque",
        "/slave/estimate",
        "/delay",
    ] {
        assert_eq!(count(&v, topic), rows, "{topic}: {v}");
    }
    assert_eq!(v["per_tick"], 7, "{v}");
    assert_eq!(v["attachments"], serde_json::json!(["scenario.toml", "summary.json"]), "{v}");
    // An unwritable recording is a clear error, not a panic.
    let bad = teleop([
        "sim",
        &scenario,
        "--duration",
        "0.1",
        "--no-plots",
        "--out",
        &path_str(&plain),
        "--mcap",
        "/nonexistent/dir/x.mcap",
    ]);
    bad.expect_code(2).no_panic();
}

/// A free TCP port on 127.0.0.1 (bound, then released).
fn free_tcp() -> String {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").to_string()
}

/// The three processes of `Trio::start` with flags of their own.
fn start(scenario: &Path, out: &Path, duration: f64, master: &[&str], slave: &[&str], proxy: &[&str]) -> Trio {
    let ports = Ports::free();
    let start_ms = start_in(600);
    let proxy = spawn_proxy(scenario, &ports, &out.join("proxy"), Some(start_ms), proxy, "proxy.log");
    let node = |name, exe, bind, peer, cpu, extra: &[&str]| {
        let args = node_args(scenario, bind, peer, &out.join(name), duration, start_ms, cpu, extra);
        Proc::spawn(name, exe, &args, &out.join(format!("{name}.log")))
    };
    let slave = node("slave", SLAVE, ports.slave, ports.proxy_s, 1, slave);
    let master = node("master", MASTER, ports.master, ports.proxy_m, 0, master);
    Trio { start_ms, proxy, slave, master }
}

/// The networked run of `tests/network.rs` with every process recording and the master serving
/// a live view to two clients: one that subscribes for 3 s of the run and leaves, one that never
/// reads. The run keeps the figures `tests/network.rs` holds it to; each recording equals its
/// CSV; the joined file holds all three on one clock; the live client got the decimated stream.
#[test]
fn a_networked_run_records_every_process_and_serves_live_without_changing_its_figures() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let duration = 6.0;
    let live = free_tcp();
    let rec = |part: &str| path_str(&out.join(part).join("recording.mcap"));
    let (m, s, p) = (rec("master"), rec("slave"), rec("proxy"));
    let mut trio = start(&scenario, out, duration, &["--mcap", &m, "--live", &live], &["--mcap", &s], &["--mcap", &p]);
    // Both clients connect during the run (the reader from ~2 s of session time for 3 s).
    let stuck = {
        let live = live.clone();
        std::thread::spawn(move || {
            python("live_client.py", &["--addr".into(), live, "--stuck".into(), "--seconds".into(), "8".into()])
        })
    };
    std::thread::sleep(std::time::Duration::from_millis(600 + 2000));
    let got = out.join("live.json");
    python(
        "live_client.py",
        &[
            "--addr".into(),
            live.clone(),
            "--topics".into(),
            "/master/joints,/master/torque".into(),
            "--seconds".into(),
            "3".into(),
            "--out".into(),
            path_str(&got),
        ],
    );
    stuck.join().expect("stuck client thread");
    trio.finish(30);

    // The run's figures are those of a run without a recording or a viewer.
    let figures = assert_networked_run(&scenario, out, duration, 500.0);
    println!("recorded and live: {figures}");

    // Every recording against its CSV (schemas, one message per tick, values, times).
    let mut per_topic = serde_json::Map::new();
    for part in ["master", "slave"] {
        let v = check(&out.join(part).join("recording.mcap"), "--csv", &out.join(part).join("samples.csv"));
        let rows = Samples::read(&out.join(part)).len() as u64;
        for ch in ["joints", "remote", "torque", "estimate", "timing", "link"] {
            assert_eq!(count(&v, &format!("/{part}/{ch}")), rows, "{part}: {v}");
        }
        assert!(count(&v, &format!("/{part}/events")) >= 1, "{part}: the link's transitions: {v}");
        per_topic.extend(v["channels"].as_object().cloned().unwrap_or_default());
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(part).join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["recording"]["error"], Value::Null, "{part}: {summary}");
        assert_eq!(summary["recording"]["dropped_events"], 0, "{part}");
    }
    let v = check(&out.join("proxy/recording.mcap"), "--packets", &out.join("proxy/packets.csv"));
    assert!(count(&v, "/proxy/m2s") > 0 && count(&v, "/proxy/s2m") > 0, "{v}");
    per_topic.extend(v["channels"].as_object().cloned().unwrap_or_default());

    // One timeline: the joined file holds every message of the three.
    teleop(["merge-mcap", &path_str(out)]).expect_code(0);
    let merged = out.join("run.mcap");
    let v = check_args(&["--mcap".into(), path_str(&merged)]);
    assert_eq!(v["channels"], Value::Object(per_topic), "the joined file's channels and counts");

    // The live client: the decimated stream (every 5th tick of 500 Hz: 100 Hz of session time),
    // with the recording's values.
    let got: Value = serde_json::from_str(&std::fs::read_to_string(&got).unwrap()).unwrap();
    let samples = Samples::read(&out.join("master"));
    let t = samples.column("t");
    let q1 = samples.column("qm1");
    for topic in ["/master/joints", "/master/torque"] {
        let msgs = got["messages"][topic].as_array().cloned().unwrap_or_default();
        let stamps: Vec<u64> = msgs.iter().map(|m| m[0].as_u64().expect("timestamp")).collect();
        assert!(stamps.len() >= 50, "{topic}: {} messages in 3 s", stamps.len());
        // Never faster than the decimated rate: consecutive messages >= 5 ticks (10 ms) apart;
        // at the decimated rate over the span, less what a stalled server dropped (<= 10 %).
        assert!(stamps.windows(2).all(|w| w[1] >= w[0] + 10_000_000), "{topic}: {stamps:?}");
        let span_s = (stamps[stamps.len() - 1] - stamps[0]) as f64 * 1e-9;
        let rate = (stamps.len() - 1) as f64 / span_s;
        assert!((90.0..=100.5).contains(&rate), "{topic}: {rate} Hz of session time over {span_s} s");
        if topic == "/master/joints" {
            for m in &msgs {
                let k = t
                    .iter()
                    .position(|x| (x * 1e9).round() as u64 == m[0].as_u64().unwrap())
                    .expect("a row at the message's t");
                assert_eq!(m[1]["q"][0].as_f64(), Some(q1[k]), "live value at t = {}", t[k]);
            }
        }
    }
    let ms = NodeSummary::of_run(&out.join("master"));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("master/summary.json")).unwrap()).unwrap();
    let l = &summary["recording"]["live"];
    assert_eq!(l["clients"], 2, "{l}");
    assert!(l["sent"].as_u64().unwrap_or(0) >= 100, "{l}");
    // Decimation: the server was offered about a fifth of the recorded messages.
    let offered = l["offered"].as_u64().unwrap_or(0) as f64;
    let recorded = summary["recording"]["mcap_messages"].as_u64().unwrap_or(0) as f64;
    assert!((offered - recorded / 5.0).abs() <= 0.01 * recorded, "offered {offered} of {recorded}\n{ms}");
}
