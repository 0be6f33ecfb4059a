//! A serial arm from its URDF: the moving joints between a base link and a tip link, as a
//! [`Chain`] of the core's generic rigid-body dynamics.
//!
//! The file is parsed by `urdf-rs`. What the dynamics cannot model is refused with an error that
//! names the file, the element and the reason: a moving joint that branches off between the base
//! and the tip (or hangs below the tip), floating, planar and spherical joints, mimic joints, a
//! moving link without `<inertial>`, a revolute or prismatic joint without a usable `<limit>`,
//! and more moving joints than [`MAX_CHAIN_JOINTS`]. Fixed joints are merged: their child links'
//! inertials into the moving body they hang from, their origins into the next joint's origin or
//! the tip. `<visual>` and `<collision>` (meshes) are ignored.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use teleop_core::chain::{Chain, ChainJoint, Inertial, JointKind};
use teleop_core::math::Vector3;

/// The most moving joints a chain may have (`teleop robot`, the core; a scenario's robot has one
/// of `crate::SCENARIO_CHAIN_JOINTS`).
pub const MAX_CHAIN_JOINTS: usize = 7;

/// A URDF the dynamics cannot model, or cannot read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {element}: {reason}", file.display())]
pub struct UrdfError {
    pub file: PathBuf,
    /// The element at fault, e.g. `joint "panda_joint3"`, or the file as a whole.
    pub element: String,
    pub reason: String,
}

/// A chain of any supported joint count.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // built once per loaded file
pub enum AnyChain {
    J1(Chain<1>),
    J2(Chain<2>),
    J3(Chain<3>),
    J4(Chain<4>),
    J5(Chain<5>),
    J6(Chain<6>),
    J7(Chain<7>),
}

/// Run `$body` with `$c` bound to the chain of an [`AnyChain`], whatever its joint count.
#[macro_export]
macro_rules! with_chain {
    ($any:expr, $c:ident => $body:expr) => {
        match $any {
            $crate::urdf::AnyChain::J1($c) => $body,
            $crate::urdf::AnyChain::J2($c) => $body,
            $crate::urdf::AnyChain::J3($c) => $body,
            $crate::urdf::AnyChain::J4($c) => $body,
            $crate::urdf::AnyChain::J5($c) => $body,
            $crate::urdf::AnyChain::J6($c) => $body,
            $crate::urdf::AnyChain::J7($c) => $body,
        }
    };
}

/// One moving joint as the URDF describes it, for listings.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    pub name: String,
    /// `revolute`, `continuous` or `prismatic`.
    pub kind: &'static str,
    /// The link it moves.
    pub child: String,
    /// The joint's data as the chain holds it (axis, limits, effort, damping, the merged body).
    pub joint: ChainJoint,
}

/// The chain between `base` and `tip` of a URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfChain {
    pub file: PathBuf,
    /// The `<robot name>`.
    pub robot: String,
    pub base: String,
    pub tip: String,
    /// The moving joints, base to tip.
    pub joints: Vec<JointInfo>,
    /// Every fixed joint merged away, in file order (for listings).
    pub fixed: Vec<String>,
    /// The mass that moves (the merged bodies of the moving joints), kg.
    pub moving_mass: f64,
    pub chain: AnyChain,
    /// What the file has that can be modelled but is physically doubtful (an inertia that breaks
    /// the triangle inequality of its principal moments), one line each.
    pub warnings: Vec<String>,
}

impl UrdfChain {
    /// The moving joints' names, base to tip.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }
}

/// Read `file` and build the chain from `base` (default: the root link) to `tip` (default: the
/// one leaf, when the tree has exactly one), with gravity `gravity` m/s^2 along the base frame's
/// `-z`.
pub fn load(file: &Path, base: Option<&str>, tip: Option<&str>, gravity: f64) -> Result<UrdfChain, UrdfError> {
    let text = std::fs::read_to_string(file).map_err(|e| err(file, "the file", format!("cannot read it: {e}")))?;
    from_str(&text, file, base, tip, gravity)
}

/// As [`load`], from the text of a URDF (`file` names it in errors).
pub fn from_str(
    text: &str,
    file: &Path,
    base: Option<&str>,
    tip: Option<&str>,
    gravity: f64,
) -> Result<UrdfChain, UrdfError> {
    let with_inertial = links_with_inertial(text).map_err(|e| err(file, "the file", format!("not valid XML: {e}")))?;
    let robot =
        urdf_rs::read_from_string(text).map_err(|e| err(file, "the file", format!("not a readable URDF: {e}")))?;
    Builder { file, robot: &robot, with_inertial, warnings: Default::default() }.build(base, tip, gravity)
}

fn err(file: &Path, element: impl Into<String>, reason: impl Into<String>) -> UrdfError {
    UrdfError { file: file.to_path_buf(), element: element.into(), reason: reason.into() }
}

/// The names of the `<link>` elements that have an `<inertial>` child (`urdf-rs` gives a link
/// without one a zero inertial, so its absence is read here).
fn links_with_inertial(text: &str) -> Result<HashSet<String>, String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    let mut out = HashSet::new();
    // Depth 0 is outside `<robot>`; a link's children are at depth 2.
    let mut depth = 0usize;
    let mut link: Option<String> = None;
    let name_of = |e: &quick_xml::events::BytesStart<'_>| {
        e.try_get_attribute("name")
            .ok()
            .flatten()
            .map(|a| String::from_utf8_lossy(&a.value).into_owned())
            .unwrap_or_default()
    };
    loop {
        match reader.read_event().map_err(|e| format!("at byte {}: {e}", reader.buffer_position()))? {
            Event::Start(e) => {
                if depth == 1 && e.local_name().as_ref() == b"link" {
                    link = Some(name_of(&e));
                } else if depth == 2 && e.local_name().as_ref() == b"inertial" {
                    out.extend(link.clone());
                }
                depth += 1;
            }
            Event::Empty(e) if depth == 2 && e.local_name().as_ref() == b"inertial" => out.extend(link.clone()),
            Event::End(_) => {
                depth = depth.saturating_sub(1);
                if depth <= 1 {
                    link = None;
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    Ok(out)
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    // URDF's rpy: fixed axes x, y, z in that order, i.e. R = Rz(yaw) Ry(pitch) Rx(roll).
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(r, pi, ya));
    Isometry3::from_parts(Translation3::new(x, y, z), rot)
}

/// Names of the fields interned for `Chain::name` (a `&'static str`): one leak per distinct
/// robot name in a process, however many scenarios load it.
static NAMES: Mutex<Vec<&'static str>> = Mutex::new(Vec::new());

fn intern(name: &str) -> &'static str {
    let mut names = NAMES.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(n) = names.iter().find(|n| **n == name) {
        return n;
    }
    let leaked: &'static str = Box::leak(name.to_owned().into_boxed_str());
    names.push(leaked);
    leaked
}

struct Builder<'a> {
    file: &'a Path,
    robot: &'a urdf_rs::Robot,
    with_inertial: HashSet<String>,
    warnings: std::cell::RefCell<Vec<String>>,
}

impl Builder<'_> {
    fn fail<T>(&self, element: impl Into<String>, reason: impl Into<String>) -> Result<T, UrdfError> {
        Err(err(self.file, element, reason))
    }

    fn build(&self, base: Option<&str>, tip: Option<&str>, gravity: f64) -> Result<UrdfChain, UrdfError> {
        let robot = self.robot;
        if robot.links.is_empty() {
            return self.fail("the file", "no <link> elements");
        }
        let links: HashMap<&str, &urdf_rs::Link> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        // Each link's parent joint, and each link's child joints in file order.
        let mut parent: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            let element = format!("joint {:?}", j.name);
            for l in [&j.parent.link, &j.child.link] {
                if !links.contains_key(l.as_str()) {
                    return self.fail(element, format!("names link {l:?}, which the file does not define"));
                }
            }
            if let Some(other) = parent.insert(j.child.link.as_str(), j) {
                return self.fail(
                    element,
                    format!("link {:?} already has the parent joint {:?} (not a tree)", j.child.link, other.name),
                );
            }
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        let roots: Vec<&str> =
            robot.links.iter().map(|l| l.name.as_str()).filter(|l| !parent.contains_key(l)).collect();
        let base = match base {
            Some(b) if links.contains_key(b) => b,
            Some(b) => {
                return self.fail(format!("link {b:?}"), format!("no such link (links: {})", names(&robot.links)))
            }
            None => match roots.as_slice() {
                [r] => *r,
                _ => {
                    return self
                        .fail("the file", format!("{} root links ({}): not a tree", roots.len(), roots.join(", ")))
                }
            },
        };
        let tip = match tip {
            Some(t) if links.contains_key(t) => t,
            Some(t) => {
                return self.fail(format!("link {t:?}"), format!("no such link (links: {})", names(&robot.links)))
            }
            None => {
                let leaves: Vec<&str> = robot
                    .links
                    .iter()
                    .map(|l| l.name.as_str())
                    .filter(|l| !children.contains_key(l) && self.below(l, base, &parent))
                    .collect();
                match leaves.as_slice() {
                    [l] => *l,
                    _ => {
                        return self.fail(
                            format!("link {base:?}"),
                            format!("{} leaf links below it ({}): name the tip link", leaves.len(), leaves.join(", ")),
                        )
                    }
                }
            }
        };
        // The path, tip to base, then reversed.
        let mut path: Vec<&urdf_rs::Joint> = Vec::new();
        let mut at = tip;
        while at != base {
            match parent.get(at) {
                Some(j) => {
                    path.push(j);
                    at = j.parent.link.as_str();
                }
                None => return self.fail(format!("link {tip:?}"), format!("is not below the base link {base:?}")),
            }
        }
        path.reverse();
        let on_path: HashSet<&str> = path.iter().map(|j| j.name.as_str()).collect();
        for j in &robot.joints {
            let element = format!("joint {:?}", j.name);
            if j.mimic.is_some() && on_path.contains(j.name.as_str()) {
                return self.fail(
                    element,
                    "a mimic joint: its motion is tied to another joint's, which a serial chain cannot model",
                );
            }
        }
        // Moving joints.
        let moving: Vec<&urdf_rs::Joint> = path.iter().copied().filter(|j| is_moving(j)).collect();
        for j in &path {
            if let urdf_rs::JointType::Floating | urdf_rs::JointType::Planar | urdf_rs::JointType::Spherical =
                j.joint_type
            {
                return self.fail(
                    format!("joint {:?}", j.name),
                    format!(
                        "a {:?} joint: only revolute, continuous, prismatic and fixed joints can be modelled",
                        j.joint_type
                    )
                    .to_lowercase(),
                );
            }
        }
        if moving.is_empty() {
            return self.fail(format!("link {tip:?}"), format!("no moving joint between {base:?} and {tip:?}"));
        }
        if moving.len() > MAX_CHAIN_JOINTS {
            return self.fail(
                format!("link {tip:?}"),
                format!(
                    "{} moving joints between {base:?} and {tip:?}: at most {MAX_CHAIN_JOINTS} are supported",
                    moving.len()
                ),
            );
        }
        // Everything off the path hangs from a path link by fixed joints only (it is merged).
        let path_links: HashSet<&str> =
            std::iter::once(base).chain(path.iter().map(|j| j.child.link.as_str())).collect();
        for l in &path_links {
            for j in children.get(l).into_iter().flatten() {
                if !on_path.contains(j.name.as_str()) {
                    self.fixed_subtree(j, &children, if *l == tip { "below the tip link" } else { "off the chain" })?;
                }
            }
        }
        // Bodies: each moving joint's child link with its fixed attachments; fixed joints on the
        // path fold into the next moving joint's origin, or the tip.
        let mut joints: Vec<ChainJoint> = Vec::new();
        let mut moved: Vec<&urdf_rs::Joint> = Vec::new();
        let mut fixed: Vec<String> = Vec::new();
        let mut pending = Isometry3::identity(); // from the current body frame to the next joint
        for j in &path {
            let origin = pending * pose(&j.origin);
            if is_moving(j) {
                let joint = self.joint(j, origin)?;
                joints.push(joint);
                moved.push(j);
                pending = Isometry3::identity();
            } else {
                fixed.push(j.name.clone());
                pending = origin;
            }
            // The link this joint brings in, and its fixed attachments off the path, belong to
            // the newest moving body (at `pending` in its frame); links before the first moving
            // joint belong to the base and do not move.
            if let Some(body) = joints.last_mut() {
                let link = links[j.child.link.as_str()];
                let here = self.inertial(link, is_moving(j))?.transformed(&pending);
                body.body = body.body.combined(&here);
                for c in children.get(j.child.link.as_str()).into_iter().flatten() {
                    if !on_path.contains(c.name.as_str()) {
                        let attached = self.attached(c, &links, &children, &mut fixed)?.transformed(&pending);
                        body.body = body.body.combined(&attached);
                    }
                }
            }
        }
        // Listed once every body is complete.
        let infos: Vec<JointInfo> = moved
            .iter()
            .zip(&joints)
            .map(|(j, joint)| JointInfo {
                name: j.name.clone(),
                kind: kind_name(j),
                child: j.child.link.clone(),
                joint: *joint,
            })
            .collect();
        let moving_mass = joints.iter().map(|j| j.body.mass).sum();
        let name = intern(&robot.name);
        let g = Vector3::new(0.0, 0.0, -gravity);
        let chain = match joints.len() {
            1 => AnyChain::J1(Chain::new(name, arr(&joints), pending, g)),
            2 => AnyChain::J2(Chain::new(name, arr(&joints), pending, g)),
            3 => AnyChain::J3(Chain::new(name, arr(&joints), pending, g)),
            4 => AnyChain::J4(Chain::new(name, arr(&joints), pending, g)),
            5 => AnyChain::J5(Chain::new(name, arr(&joints), pending, g)),
            6 => AnyChain::J6(Chain::new(name, arr(&joints), pending, g)),
            _ => AnyChain::J7(Chain::new(name, arr(&joints), pending, g)),
        };
        Ok(UrdfChain {
            file: self.file.to_path_buf(),
            robot: robot.name.clone(),
            base: base.to_owned(),
            tip: tip.to_owned(),
            joints: infos,
            fixed,
            moving_mass,
            chain,
            warnings: self.warnings.take(),
        })
    }

    /// Whether `link` is `base` or below it.
    fn below(&self, link: &str, base: &str, parent: &HashMap<&str, &urdf_rs::Joint>) -> bool {
        let mut at = link;
        loop {
            if at == base {
                return true;
            }
            match parent.get(at) {
                Some(j) => at = j.parent.link.as_str(),
                None => return false,
            }
        }
    }

    /// Refuse a moving joint in the subtree of `j` (which is off the path).
    fn fixed_subtree(
        &self,
        j: &urdf_rs::Joint,
        children: &HashMap<&str, Vec<&urdf_rs::Joint>>,
        where_: &str,
    ) -> Result<(), UrdfError> {
        if j.joint_type != urdf_rs::JointType::Fixed {
            return self.fail(
                format!("joint {:?}", j.name),
                format!(
                    "a moving joint {where_} (on link {:?}): the chain from base to tip cannot branch; choose another base or tip link, or make the joint fixed",
                    j.parent.link
                ),
            );
        }
        for c in children.get(j.child.link.as_str()).into_iter().flatten() {
            self.fixed_subtree(c, children, where_)?;
        }
        Ok(())
    }

    /// The inertial of the subtree hung by the fixed joint `j`, in the frame of `j`'s parent link.
    fn attached(
        &self,
        j: &urdf_rs::Joint,
        links: &HashMap<&str, &urdf_rs::Link>,
        children: &HashMap<&str, Vec<&urdf_rs::Joint>>,
        fixed: &mut Vec<String>,
    ) -> Result<Inertial, UrdfError> {
        fixed.push(j.name.clone());
        let mut sum = self.inertial(links[j.child.link.as_str()], false)?;
        for c in children.get(j.child.link.as_str()).into_iter().flatten() {
            sum = sum.combined(&self.attached(c, links, children, fixed)?);
        }
        Ok(sum.transformed(&pose(&j.origin)))
    }

    /// A link's inertial in its own frame; `moving`: it is a moving joint's child, which needs one.
    fn inertial(&self, link: &urdf_rs::Link, moving: bool) -> Result<Inertial, UrdfError> {
        let element = format!("link {:?}", link.name);
        if !self.with_inertial.contains(&link.name) {
            if moving {
                return self.fail(
                    element,
                    "moved by a joint but has no <inertial>: the dynamics need its mass (give a small one if the link is virtual)",
                );
            }
            return Ok(Inertial::zero());
        }
        let i = &link.inertial;
        let m = i.mass.value;
        if !(m.is_finite() && m >= 0.0) {
            return self.fail(element, format!("<mass value> must be finite and >= 0 (got {m})"));
        }
        let t = &i.inertia;
        let local = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
        if local.iter().any(|x| !x.is_finite()) {
            return self.fail(element, "<inertia> has a value that is not finite");
        }
        let eig = local.symmetric_eigenvalues();
        let scale = eig.iter().fold(0.0f64, |a, e| a.max(e.abs()));
        let tol = 1e-12 * scale.max(1e-300);
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        if a < -tol || b < -tol || c < -tol {
            return self.fail(
                element,
                format!("<inertia> has a negative principal moment ({a:.6e}, {b:.6e}, {c:.6e}): not an inertia"),
            );
        }
        if a + b < c - tol || a + c < b - tol || b + c < a - tol {
            // Published arm models have such inertias (fitted, not computed from a body); the
            // mass matrix stays positive definite, so they are modelled as given.
            self.warnings.borrow_mut().push(format!(
                "{element}: <inertia> breaks the triangle inequality (principal moments {a:.6e}, {b:.6e}, {c:.6e}: \
                 no rigid body has these); used as given"
            ));
        }
        let origin = pose(&i.origin);
        let r = origin.rotation.to_rotation_matrix();
        Ok(Inertial { mass: m, com: origin.translation.vector, inertia: r.matrix() * local * r.matrix().transpose() })
    }

    fn joint(&self, j: &urdf_rs::Joint, origin: Isometry3<f64>) -> Result<ChainJoint, UrdfError> {
        let element = format!("joint {:?}", j.name);
        let axis = Vector3::from(j.axis.xyz.0);
        let norm = axis.norm();
        if !(norm.is_finite() && norm > 1e-9) {
            return self.fail(element, format!("<axis xyz> must be a non-zero vector (got {:?})", j.axis.xyz.0));
        }
        let l = &j.limit;
        let limits = match j.joint_type {
            urdf_rs::JointType::Continuous => [f64::NEG_INFINITY, f64::INFINITY],
            _ => {
                if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
                    return self.fail(
                        element,
                        format!(
                            "needs <limit lower upper> with lower < upper (got lower {}, upper {}; a missing <limit>                              reads as 0, 0)",
                            l.lower, l.upper
                        ),
                    );
                }
                [l.lower, l.upper]
            }
        };
        if !(l.effort.is_finite() && l.effort >= 0.0 && l.velocity.is_finite() && l.velocity >= 0.0) {
            return self.fail(element, "<limit effort velocity> must be finite and >= 0");
        }
        let (damping, friction) = j.dynamics.as_ref().map_or((0.0, 0.0), |d| (d.damping, d.friction));
        if !(damping.is_finite() && damping >= 0.0 && friction.is_finite() && friction >= 0.0) {
            return self.fail(element, "<dynamics damping friction> must be finite and >= 0");
        }
        Ok(ChainJoint {
            kind: if j.joint_type == urdf_rs::JointType::Prismatic {
                JointKind::Prismatic
            } else {
                JointKind::Revolute
            },
            origin,
            axis: axis / norm,
            body: Inertial::zero(),
            limits,
            effort: l.effort,
            velocity: l.velocity,
            damping,
            friction,
            armature: 0.0,
        })
    }
}

fn is_moving(j: &urdf_rs::Joint) -> bool {
    matches!(
        j.joint_type,
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous | urdf_rs::JointType::Prismatic
    )
}

fn kind_name(j: &urdf_rs::Joint) -> &'static str {
    match j.joint_type {
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        _ => "revolute",
    }
}

fn names(links: &[urdf_rs::Link]) -> String {
    links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", ")
}

fn arr<const N: usize>(joints: &[ChainJoint]) -> [ChainJoint; N] {
    std::array::from_fn(|i| joints[i])
}
