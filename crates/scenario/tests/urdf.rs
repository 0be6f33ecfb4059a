//! URDF loading: what a serial chain cannot model is refused with the file, the element and the
//! reason; fixed joints are merged without changing the dynamics.

use std::path::Path;

use teleop_core::math::Vector;
use teleop_scenario::urdf::{self, AnyChain, UrdfError};

fn link(name: &str, mass: f64) -> String {
    format!(
        r#"<link name="{name}"><inertial><origin xyz="0.01 0.02 0.1" rpy="0.1 0.2 0.3"/><mass value="{mass}"/><inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0.002" izz="0.015"/></inertial></link>"#
    )
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0.05 0.3" rpy="0 0.4 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="3"/>{extra}</joint>"#
    )
}

fn robot(body: &str) -> String {
    format!(r#"<?xml version="1.0"?><robot name="test">{body}</robot>"#)
}

/// A serial arm of `n` revolute joints: base, l1 .. ln.
fn arm(n: usize) -> String {
    let mut body = r#"<link name="base"/>"#.to_string();
    for i in 1..=n {
        body += &link(&format!("l{i}"), 1.0 + i as f64 * 0.1);
        let parent = if i == 1 { "base".to_string() } else { format!("l{}", i - 1) };
        body += &joint(&format!("j{i}"), "revolute", &parent, &format!("l{i}"), "");
    }
    robot(&body)
}

fn load(text: &str, base: Option<&str>, tip: Option<&str>) -> Result<urdf::UrdfChain, UrdfError> {
    urdf::from_str(text, Path::new("arm.urdf"), base, tip, 9.81)
}

#[track_caller]
fn refused(text: &str, tip: Option<&str>, element: &str, reason_has: &str) {
    let e = load(text, None, tip).expect_err("refused");
    assert_eq!(e.file, Path::new("arm.urdf"));
    assert_eq!(e.element, element, "{e}");
    assert!(e.reason.contains(reason_has), "{e}");
    assert!(e.to_string().starts_with("arm.urdf: "), "{e}");
}

#[test]
fn a_serial_arm_loads_with_its_joints_in_chain_order() {
    for n in 1..=7 {
        let c = load(&arm(n), None, None).expect("loads");
        assert_eq!(c.joints.len(), n);
        assert_eq!((c.base.as_str(), c.tip.as_str()), ("base", format!("l{n}").as_str()));
        let names: Vec<String> = (1..=n).map(|i| format!("j{i}")).collect();
        assert_eq!(c.joint_names(), names);
        let total: f64 = (1..=n).map(|i| 1.0 + i as f64 * 0.1).sum();
        assert!((c.moving_mass - total).abs() < 1e-12);
    }
}

#[test]
fn what_a_chain_cannot_model_is_refused_naming_the_element() {
    // A moving joint branching off the chain.
    let mut branch = arm(3);
    branch = branch
        .replace("</robot>", &format!("{}{}</robot>", link("side", 0.5), joint("jside", "revolute", "l1", "side", "")));
    refused(&branch, Some("l3"), "joint \"jside\"", "cannot branch");
    // A moving joint below the tip.
    refused(&arm(3), Some("l2"), "joint \"j3\"", "below the tip link");
    // Floating and planar joints.
    refused(
        &arm(2).replace(r#"name="j2" type="revolute""#, r#"name="j2" type="floating""#),
        None,
        "joint \"j2\"",
        "floating",
    );
    refused(
        &arm(2).replace(r#"name="j1" type="revolute""#, r#"name="j1" type="planar""#),
        None,
        "joint \"j1\"",
        "planar",
    );
    // A moving link without an inertial.
    let bare = arm(2).replace(&link("l2", 1.2), r#"<link name="l2"/>"#);
    refused(&bare, None, "link \"l2\"", "no <inertial>");
    // A mimic joint.
    let mimic = arm(2).replace(
        r#"<limit lower="-2" upper="2" effort="10" velocity="3"/></joint><link name="l2""#,
        r#"<limit lower="-2" upper="2" effort="10" velocity="3"/><mimic joint="j1"/></joint><link name="l2""#,
    );
    assert_ne!(mimic, arm(2), "the mimic was inserted");
    refused(&mimic, None, "joint \"j1\"", "mimic");
    // Too many joints.
    refused(&arm(8), None, "link \"l8\"", "8 moving joints");
    // A revolute joint without limits.
    let unlimited = arm(2).replace(
        r#"<limit lower="-2" upper="2" effort="10" velocity="3"/></joint><link name="l2""#,
        r#"</joint><link name="l2""#,
    );
    assert_ne!(unlimited, arm(2));
    refused(&unlimited, None, "joint \"j1\"", "<limit lower upper>");
    // Unknown links, a tip not below the base, an unphysical inertia, not XML at all.
    refused(&arm(2), Some("hand"), "link \"hand\"", "no such link");
    let e = load(&arm(3), Some("l2"), Some("l1")).expect_err("refused");
    assert_eq!(e.element, "link \"l1\"");
    assert!(e.reason.contains("not below the base link \"l2\""), "{e}");
    refused(&arm(2).replace(r#"ixx="0.02""#, r#"ixx="-0.02""#), None, "link \"l1\"", "negative principal moment");
    // An inertia no rigid body has is modelled, with a warning naming the link.
    let odd = load(&arm(2).replace(r#"izz="0.015""#, r#"izz="0.9""#), None, None).expect("modelled");
    assert_eq!(odd.warnings.len(), 2, "{:?}", odd.warnings);
    assert!(odd.warnings[0].starts_with("link \"l1\": <inertia> breaks the triangle inequality"), "{:?}", odd.warnings);
    assert!(load(&arm(2), None, None).expect("loads").warnings.is_empty());
    refused("<robot name=\"x\"><link name=\"a\">", None, "the file", "not");
    let e = urdf::load(Path::new("/nonexistent/arm.urdf"), None, None, 9.81).expect_err("refused");
    assert!(e.reason.contains("cannot read"), "{e}");
}

#[test]
fn fixed_joints_merge_into_the_moving_body_without_changing_the_dynamics() {
    // l1 split in two by a fixed joint (the second half carrying part of the mass) against one
    // link holding both inertials; and a fixed sensor frame off the chain; and a fixed tip.
    let mut split = r#"<link name="base"/>"#.to_string();
    split += &link("l1", 1.0);
    split += &joint("j1", "revolute", "base", "l1", "");
    split += &link("l1b", 0.4);
    split += &joint("fix", "fixed", "l1", "l1b", "");
    split += &link("sensor", 0.1);
    split += &joint("fix_sensor", "fixed", "l1", "sensor", "");
    split += &link("l2", 0.7);
    split += &joint("j2", "revolute", "l1b", "l2", "");
    split += r#"<link name="flange"/>"#;
    split += &joint("fix_tip", "fixed", "l2", "flange", "");
    let c = load(&robot(&split), None, Some("flange")).expect("loads");
    assert_eq!(c.joint_names(), ["j1", "j2"]);
    assert_eq!(c.fixed.len(), 3, "{:?}", c.fixed);
    assert!((c.moving_mass - 2.2).abs() < 1e-12);
    let AnyChain::J2(chain) = c.chain else { panic!("two joints") };
    // The moving bodies: j1 carries l1, l1b and the sensor (1.5 kg), j2 carries l2.
    assert!((chain.joints[0].body.mass - 1.5).abs() < 1e-12);
    assert!((chain.joints[1].body.mass - 0.7).abs() < 1e-12);
    // The fixed joint's origin is composed into j2's: j2 sits two joint offsets from l1's frame.
    let once = chain.joints[0].origin;
    let twice = chain.joints[1].origin;
    assert!((twice.translation.vector - (once * once).translation.vector).norm() < 1e-12);
    // And the tip is at l2's frame (the fixed tip joint's offset).
    assert!((chain.tip.translation.vector - once.translation.vector).norm() < 1e-12);
    // Dropping the sensor changes j1's body by exactly the sensor's mass.
    let without = robot(&split.replace(&link("sensor", 0.1), r#"<link name="sensor"/>"#));
    let AnyChain::J2(lighter) = load(&without, None, Some("flange")).expect("loads").chain else { panic!() };
    assert!((chain.joints[0].body.mass - lighter.joints[0].body.mass - 0.1).abs() < 1e-12);
    let q = Vector::<2>::new(0.3, -0.7);
    assert_ne!(chain.gravity_torque(&q), lighter.gravity_torque(&q));
}
