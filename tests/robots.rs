//! Robots from URDF, checked from outside: `teleop robot` against Pinocchio (an independent
//! implementation, PyPI `pin`; `.ci/run` installs it) on every URDF under `robots/`, and the
//! command's flags as a user types them.

use std::process::Command;

use serde_json::Value;

use crate::util::{guard, root, teleop};

/// Every `robots/*.urdf` agrees with Pinocchio on every key of `teleop robot --json`, at 100
/// random states each, to 1e-10 relative (1e-12 absolute near zero).
#[test]
fn every_shipped_urdf_agrees_with_pinocchio() {
    let _cores = guard::shared();
    let out = Command::new("python3")
        .arg(root().join("tests/pinocchio/compare.py"))
        .args(["--teleop", env!("CARGO_BIN_EXE_teleop"), "--states", "100"])
        .current_dir(root())
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "compare.py failed ({}):\n{stdout}\n{}\n(the check needs the Python packages `pin` and `numpy`: python3 -m pip install pin numpy)",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("all keys within tolerance"), "{stdout}");
    let mut urdfs: Vec<String> = std::fs::read_dir(root().join("robots"))
        .expect("robots/")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".urdf"))
        .collect();
    urdfs.sort();
    assert!(urdfs.len() >= 3, "{urdfs:?}");
    for u in &urdfs {
        let header = format!("({}", format_args!("robots/{u}"));
        assert!(stdout.contains(&header), "{u} is not compared with Pinocchio:\n{stdout}");
        let block = &stdout[stdout.find(&header).expect("found")..];
        for key in ["joints", "mass_matrix", "gravity", "coriolis", "qdd", "tip_position", "jacobian"] {
            assert!(
                block.lines().any(|l| l.trim_start().starts_with(key) && l.contains(" ok")),
                "{u}: {key}:\n{block}"
            );
        }
    }
}

#[test]
fn teleop_robot_prints_one_json_object_and_refuses_a_wrong_count() {
    let urdf = root().join("robots/planar-2link.urdf");
    let urdf = urdf.to_str().expect("utf-8");
    for args in [vec!["robot", urdf, "--q=-0.5,0.2", "--json"], vec!["robot", urdf, "--q", "-0.5,0.2", "--json"]] {
        let run = teleop(&args);
        run.expect_code(0);
        let v: Value = serde_json::from_str(run.stdout.trim()).expect("one JSON object");
        let mut keys: Vec<&str> = v.as_object().expect("an object").keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["coriolis", "gravity", "jacobian", "joints", "mass_matrix", "qdd", "tip_position"]);
        // The tip of the hanging planar arm at q = (-0.5, 0.2): l1 sin q1 + l2 sin(q1 + q2) along x.
        let x = v["tip_position"][0].as_f64().expect("a number");
        let want = 0.2 * (-0.5f64).sin() + 0.15 * (-0.3f64).sin();
        assert!((x - want).abs() < 1e-15, "{x} vs {want}");
        assert_eq!(v["jacobian"].as_array().expect("rows").len(), 6);
        assert_eq!(v["mass_matrix"].as_array().expect("rows").len(), 2);
    }
    let run = teleop(["robot", urdf, "--q=1,2,3", "--json"]);
    run.expect_code(2);
    assert!(run.stderr.contains("--q: expected 2 values (one per joint), got 3"), "{}", run.stderr);
    let run = teleop(["robot", urdf, "--tau=1,x"]);
    run.expect_code(2);
    assert!(run.stderr.contains("--tau: value 2 (\"x\") is not a finite number"), "{}", run.stderr);
    let run = teleop(["robot", urdf, "--tip", "hand"]);
    run.expect_code(2);
    assert!(run.stderr.contains("link \"hand\": no such link"), "{}", run.stderr);
}

#[test]
fn teleop_robot_lists_the_chain() {
    let run = teleop(["robot", root().join("robots/ur5e.urdf").to_str().expect("utf-8"), "--tip", "tool0"]);
    run.expect_code(0);
    let out = &run.stdout;
    assert!(out.contains("chain \"base_link\" -> \"tool0\", 6 moving joints"), "{out}");
    for j in
        ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    {
        assert!(out.contains(j), "{j}: {out}");
    }
    assert!(out.contains("moving mass: 17.7000 kg"), "{out}");
}
