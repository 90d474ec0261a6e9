//! URDF export and import.
//!
//! ## Export ([`model_to_urdf`])
//! A URDF joint is `origin · motion(q)`: a fixed transform, then a rotation about (or translation
//! along) the joint axis, here always `z`. A row of the model is a product of elementary motions
//! (standard DH `Tz(d)·Rz(θ₀ + q)·Tx(a)·Rx(α)[·Ry(β)]`, modified DH `Rx(α)[·Ry(β)]·Tx(a)·Rz(θ₀ + q)·Tz(d)`,
//! rigid `Tx·Ty·Tz·Rz·Ry·Rx`). The exporter walks the whole chain and splits it at the joint motions:
//! `Rz(θ₀ + q) = Rz(θ₀)·Rz(q)` (and `Tz(d₀ + q) = Tz(d₀)·Tz(q)` for a prismatic row), so every fixed factor
//! up to and including `Rz(θ₀)` joins the current URDF joint's `origin`, and every fixed factor after
//! the motion (standard DH: `Tx(a)·Rx(α)·Ry(β)` of this row and `Tz(d)·Rz(θ₀)` of the next; modified DH:
//! `Tz(d)` of this row and `Rx(α)·Ry(β)·Tx(a)·Rz(θ₀)` of the next; rows without a joint) joins the *next*
//! joint's `origin`. Links are `world`, `base_link`, `link_1` … `link_n`, `tool0`; the base is the fixed
//! joint `base_joint` (`world` → `base_link`, origin `world_from_base`), the tool the fixed joint
//! `tool0_joint` (origin = the rest of the chain · the tool point or frame; for a tool *point* the `tool0`
//! frame has the flange orientation). No `<calibration>` tags; `effort` and `velocity` are
//! [`crate::urdf_source::DEFAULT_EFFORT`] and [`crate::urdf_source::DEFAULT_VELOCITY_RAD_S`]. A model
//! that came from a URDF is exported in that URDF's terms with [`crate::urdf_source::model_to_urdf_from`]:
//! its link, tip and robot names, its limits, and its tip frame's rotation. URDF has no joint gain: a model with a gain ≠ 1 (beyond [`URDF_GAIN_TOLERANCE`]) is refused
//! with [`KinError::Unsupported`] rather than exported with a different meaning of `q` (`<mimic>` cannot
//! scale a joint by itself). Numbers are written in the shortest form that reads back bit for bit, so the
//! same model always gives the same text.
//!
//! ## Import ([`model_from_urdf`])
//! The serial chain from the root link to a tip link (default `tool0`, else the only leaf). Each
//! revolute, continuous or prismatic joint becomes a rigid row (its `origin`, times the rotation that
//! turns `z` onto its `axis`) and a DH row with a = d = α = θ = 0 carrying the joint; the inverse
//! axis rotation and fixed joints fold into the next rigid row or the tool. A first fixed joint out of
//! a root named `world` becomes `world_from_base`. The rest of the chain after the last joint becomes
//! the tool: a [`Tool::Point`] when it does not rotate, else a [`Tool::Frame`] (a chain without moving
//! joints becomes one rigid row). Continuous joints get
//! the limits ±π. Floating, planar and mimic joints in the chain are refused.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::error::KinError;
use crate::model::{DhConvention, DhRow, Joint, JointKind, Model, Pose6, Row, RowGeometry, Tool};
pub use crate::urdf_source::UrdfNames;

/// A joint gain this close to 1 is exported as 1: over ±2π it moves the joint by under 1e-11 rad.
pub const URDF_GAIN_TOLERANCE: f64 = 1e-12;
/// Limits given to a continuous joint: every angle has an equivalent in [−π, π].
pub const CONTINUOUS_LIMIT_RAD: f64 = std::f64::consts::PI;
/// Numbers smaller than this (or huge) are written in exponent form to keep lines short.
const PLAIN_NUMBER_MIN: f64 = 1e-5;
/// …and from this size on.
const PLAIN_NUMBER_MAX: f64 = 1e15;

/// `xyz rpy` of an isometry, `R = Rz(yaw)·Ry(pitch)·Rx(roll)`, accurate also near pitch = ±π/2:
/// yaw first, then pitch and roll from `Rz(−yaw)·R`, whose second row does not depend on the pitch.
pub fn pose6_from_isometry(iso: &Isometry3<f64>) -> Pose6 {
    let r = iso.rotation.to_rotation_matrix().into_inner();
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let (sy, cy) = yaw.sin_cos();
    let m00 = cy * r[(0, 0)] + sy * r[(1, 0)];
    let m11 = -sy * r[(0, 1)] + cy * r[(1, 1)];
    let m12 = -sy * r[(0, 2)] + cy * r[(1, 2)];
    let pitch = (-r[(2, 0)]).atan2(m00);
    let roll = (-m12).atan2(m11);
    let t = iso.translation.vector;
    Pose6::from_xyz_rpy([t.x, t.y, t.z], [roll, pitch, yaw])
}

/// A fixed transform being collected; `exact` keeps a rigid row's own numbers while it is alone.
#[derive(Clone, Copy)]
struct Pending {
    iso: Isometry3<f64>,
    identity: bool,
    exact: Option<Pose6>,
}

impl Pending {
    fn new() -> Self {
        Pending {
            iso: Isometry3::identity(),
            identity: true,
            exact: Some(Pose6::IDENTITY),
        }
    }

    fn push_pose(&mut self, p: &Pose6) {
        if *p == Pose6::IDENTITY {
            return;
        }
        self.iso *= p.to_isometry();
        self.exact = if self.identity { Some(*p) } else { None };
        self.identity = false;
    }

    fn push(&mut self, t: Isometry3<f64>) {
        if t == Isometry3::identity() {
            return;
        }
        self.iso *= t;
        self.identity = false;
        self.exact = None;
    }

    fn pose(&self) -> Pose6 {
        self.exact.unwrap_or_else(|| pose6_from_isometry(&self.iso))
    }
}

/// An elementary motion of a row: translation along or rotation about axis 0 (x), 1 (y) or 2 (z).
#[derive(Clone, Copy)]
enum Elem {
    T(usize, f64),
    R(usize, f64),
}

impl Pending {
    /// Appends an elementary motion, keeping the numbers exact while they still fit one [`Pose6`]
    /// (`Tx·Ty·Tz·Rz·Ry·Rx`: translations before any rotation, then yaw, pitch, roll in that order).
    fn push_elem(&mut self, e: Elem) {
        let (v, iso) = match e {
            Elem::T(k, v) => {
                let mut t = Vector3::zeros();
                t[k] = v;
                (v, Isometry3::translation(t.x, t.y, t.z))
            }
            Elem::R(k, v) => {
                let mut w = Vector3::zeros();
                w[k] = v;
                (
                    v,
                    Isometry3::from_parts(
                        Translation3::identity(),
                        UnitQuaternion::from_scaled_axis(w),
                    ),
                )
            }
        };
        if v == 0.0 {
            return;
        }
        self.iso *= iso;
        self.identity = false;
        if let Some(p) = &mut self.exact {
            let rotated = p.roll != 0.0 || p.pitch != 0.0 || p.yaw != 0.0;
            let fits = match e {
                Elem::T(..) => !rotated,
                Elem::R(2, _) => p.pitch == 0.0 && p.roll == 0.0,
                Elem::R(1, _) => p.roll == 0.0,
                Elem::R(..) => true,
            };
            if fits {
                match e {
                    Elem::T(0, v) => p.x += v,
                    Elem::T(1, v) => p.y += v,
                    Elem::T(_, v) => p.z += v,
                    Elem::R(0, v) => p.roll += v,
                    Elem::R(1, v) => p.pitch += v,
                    Elem::R(_, v) => p.yaw += v,
                }
            } else {
                self.exact = None;
            }
        }
    }
}

fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() < PLAIN_NUMBER_MIN || v.abs() >= PLAIN_NUMBER_MAX {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

fn unsupported(reason: String) -> KinError {
    KinError::Unsupported {
        operation: "URDF export".into(),
        reason,
    }
}

fn write_origin(out: &mut String, p: &Pose6) {
    let _ = writeln!(
        out,
        "    <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
        num(p.x),
        num(p.y),
        num(p.z),
        num(p.roll),
        num(p.pitch),
        num(p.yaw)
    );
}

fn write_fixed(out: &mut String, name: &str, parent: &str, child: &str, p: &Pose6) {
    let _ = writeln!(out, "  <link name=\"{child}\"/>");
    let _ = writeln!(out, "  <joint name=\"{name}\" type=\"fixed\">");
    let _ = writeln!(out, "    <parent link=\"{parent}\"/>");
    let _ = writeln!(out, "    <child link=\"{child}\"/>");
    write_origin(out, p);
    let _ = writeln!(out, "  </joint>");
}

/// The model as URDF text (see the module docs for the layout). Refuses gains ≠ 1 and duplicate or
/// reserved joint names.
pub fn model_to_urdf(model: &Model) -> Result<String, KinError> {
    model_to_urdf_named(model, &UrdfNames::generic(model))
}

/// [`model_to_urdf`] with the robot, link and tip names and the joint limits of `names` (see
/// [`crate::urdf_source`] for those of the URDF a model came from).
pub fn model_to_urdf_named(model: &Model, names: &UrdfNames) -> Result<String, KinError> {
    model.validate()?;
    names.check(model)?;
    if let Some(what) = model.tree_structure() {
        return Err(unsupported(format!(
            "this serial-chain URDF export cannot hold {what}"
        )));
    }
    let mut used: Vec<&str> = vec!["base_joint", names.tip_joint.as_str()];
    for j in model.joints() {
        if (j.gain - 1.0).abs() > URDF_GAIN_TOLERANCE {
            return Err(unsupported(format!(
                "joint {} has gain {}; URDF has no joint gain (fix the gain to 1 in calibration, or export \
                 to a servo format that carries it)",
                j.name, j.gain
            )));
        }
        if j.name.is_empty() || used.contains(&j.name.as_str()) {
            return Err(unsupported(format!(
                "joint name '{}' is empty, repeated or reserved",
                j.name
            )));
        }
        used.push(&j.name);
    }
    let mut out = String::new();
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        out,
        "<!-- Exported by armcal: joint axes are z, joint zero offsets are in the origins. -->"
    );
    let _ = writeln!(out, "<robot name=\"{}\">", xml_escape(&names.robot));
    let _ = writeln!(out, "  <link name=\"world\"/>");
    write_fixed(
        &mut out,
        "base_joint",
        "world",
        &xml_escape(&names.base_link),
        &model.world_from_base,
    );
    let mut pending = Pending::new();
    let mut parent = xml_escape(&names.base_link);
    let mut k = 0;
    for row in &model.rows {
        let (before, after): (Vec<Elem>, Vec<Elem>) = match &row.geometry {
            RowGeometry::Rigid(p) => {
                pending.push_pose(p);
                continue;
            }
            RowGeometry::Dh(dh) => {
                let ry = Elem::R(1, dh.beta.unwrap_or(0.0));
                let prismatic = row.joint.as_ref().map(|j| j.kind) == Some(JointKind::Prismatic);
                let (tz, rz) = (Elem::T(2, dh.d), Elem::R(2, dh.theta));
                let (tx, rx) = (Elem::T(0, dh.a), Elem::R(0, dh.alpha));
                match (dh.convention, prismatic) {
                    (DhConvention::Standard, false) => (vec![tz, rz], vec![tx, rx, ry]),
                    (DhConvention::Standard, true) => (vec![tz], vec![rz, tx, rx, ry]),
                    (DhConvention::Modified, false) => (vec![rx, ry, tx, rz], vec![tz]),
                    (DhConvention::Modified, true) => (vec![rx, ry, tx, rz, tz], vec![]),
                }
            }
        };
        for e in before {
            pending.push_elem(e);
        }
        if let Some(j) = &row.joint {
            k += 1;
            let child = xml_escape(&names.links[k - 1]);
            let kind = match j.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
            };
            let _ = writeln!(out, "  <link name=\"{child}\"/>");
            let _ = writeln!(
                out,
                "  <joint name=\"{}\" type=\"{kind}\">",
                xml_escape(&j.name)
            );
            let _ = writeln!(out, "    <parent link=\"{parent}\"/>");
            let _ = writeln!(out, "    <child link=\"{child}\"/>");
            write_origin(&mut out, &pending.pose());
            let _ = writeln!(out, "    <axis xyz=\"0 0 1\"/>");
            let _ = writeln!(
                out,
                "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
                num(j.lower),
                num(j.upper),
                num(names.efforts[k - 1]),
                num(names.velocities[k - 1])
            );
            let _ = writeln!(out, "  </joint>");
            parent = child;
            pending = Pending::new();
        }
        for e in after {
            pending.push_elem(e);
        }
    }
    match &model.tool {
        Tool::Point(p) => (0..3).for_each(|k| pending.push_elem(Elem::T(k, p[k]))),
        Tool::Frame(p) => pending.push_pose(p),
    }
    write_fixed(
        &mut out,
        &xml_escape(&names.tip_joint),
        &parent,
        &xml_escape(&names.tip_link),
        &pending.pose(),
    );
    let _ = writeln!(out, "</robot>");
    Ok(out)
}

/// Writes [`model_to_urdf`] to a file.
pub fn save_urdf(model: &Model, path: &Path) -> Result<(), KinError> {
    let text = model_to_urdf(model)?;
    std::fs::write(path, text).map_err(|source| KinError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A parsed URDF joint.
struct UrdfJoint<'a> {
    name: &'a str,
    kind: &'a str,
    parent: &'a str,
    origin: Pose6,
    axis: Vector3<f64>,
    limits: Option<(f64, f64)>,
    mimic: bool,
}

fn child_el<'a, 'i>(n: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

fn numbers<const N: usize>(text: Option<&str>, default: [f64; N]) -> Option<[f64; N]> {
    let Some(text) = text else {
        return Some(default);
    };
    let mut out = [0.0; N];
    let mut it = text.split_whitespace();
    for v in &mut out {
        *v = it.next()?.parse().ok().filter(|x: &f64| x.is_finite())?;
    }
    it.next().is_none().then_some(out)
}

/// Parses a URDF's serial chain from its root to `tip_link` (default: `tool0`, else the only leaf);
/// `path` names the source in errors.
pub fn model_from_urdf(text: &str, tip_link: Option<&str>, path: &Path) -> Result<Model, KinError> {
    let err = |message: String| KinError::ModelFile {
        path: path.to_path_buf(),
        message,
    };
    let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("XML: {e}")))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(err("the root element is not <robot>".into()));
    }
    let mut by_child: HashMap<&str, UrdfJoint<'_>> = HashMap::new();
    let mut parents: Vec<&str> = Vec::new();
    for j in robot
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "joint")
    {
        let name = j.attribute("name").unwrap_or("");
        let at = |what: &str| err(format!("joint '{name}': {what}"));
        let kind = j.attribute("type").ok_or_else(|| at("no type"))?;
        let link = |tag: &str| {
            child_el(j, tag)
                .and_then(|c| c.attribute("link"))
                .ok_or_else(|| at(&format!("no <{tag} link=…>")))
        };
        let (parent, child) = (link("parent")?, link("child")?);
        let origin = child_el(j, "origin");
        let xyz = numbers(origin.and_then(|o| o.attribute("xyz")), [0.0; 3])
            .ok_or_else(|| at("origin xyz is not three numbers"))?;
        let rpy = numbers(origin.and_then(|o| o.attribute("rpy")), [0.0; 3])
            .ok_or_else(|| at("origin rpy is not three numbers"))?;
        // URDF's default axis is x.
        let axis = numbers(
            child_el(j, "axis").and_then(|a| a.attribute("xyz")),
            [1.0, 0.0, 0.0],
        )
        .ok_or_else(|| at("axis xyz is not three numbers"))?;
        let limit = child_el(j, "limit");
        let bound = |key: &str| -> Result<f64, KinError> {
            numbers::<1>(limit.and_then(|l| l.attribute(key)), [0.0])
                .map(|[v]| v)
                .ok_or_else(|| at(&format!("limit {key} is not a number")))
        };
        let limits = match limit {
            Some(_) => Some((bound("lower")?, bound("upper")?)),
            None => None,
        };
        parents.push(parent);
        let joint = UrdfJoint {
            name,
            kind,
            parent,
            origin: Pose6::from_xyz_rpy(xyz, rpy),
            axis: Vector3::from(axis),
            limits,
            mimic: child_el(j, "mimic").is_some(),
        };
        if by_child.insert(child, joint).is_some() {
            return Err(err(format!("link '{child}' is the child of two joints")));
        }
    }
    let links: Vec<&str> = robot
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "link")
        .filter_map(|l| l.attribute("name"))
        .collect();
    let tip = match tip_link {
        Some(t) => t,
        None if links.contains(&"tool0") => "tool0",
        None => {
            let leaves: Vec<&str> = links
                .iter()
                .copied()
                .filter(|l| !parents.contains(l))
                .collect();
            match leaves.as_slice() {
                [one] => *one,
                _ => {
                    return Err(err(format!(
                        "name the tip link (armcal's --tip <link>): the leaves are {}",
                        leaves.join(", ")
                    )));
                }
            }
        }
    };
    if !links.contains(&tip) {
        return Err(err(format!("no link '{tip}'")));
    }
    let mut chain = Vec::new();
    let mut link = tip;
    while let Some(j) = by_child.get(link) {
        if chain.len() > by_child.len() {
            return Err(err("the joints form a loop".into()));
        }
        chain.push(j);
        link = j.parent;
    }
    chain.reverse();
    let root = link;
    let mut world_from_base = Pose6::IDENTITY;
    let mut joints = chain.as_slice();
    if let [first, rest @ ..] = joints {
        if root == "world" && first.kind == "fixed" {
            world_from_base = first.origin;
            joints = rest;
        }
    }
    let mut rows = Vec::new();
    let mut pending = Pending::new();
    for j in joints {
        let at = |what: &str| err(format!("joint '{}': {what}", j.name));
        let kind = match j.kind {
            "fixed" => {
                pending.push_pose(&j.origin);
                continue;
            }
            "revolute" | "continuous" => JointKind::Revolute,
            "prismatic" => JointKind::Prismatic,
            other => return Err(at(&format!("type '{other}' is not supported in a chain"))),
        };
        if j.mimic {
            return Err(at("mimic joints are not supported in the chain"));
        }
        let (lower, upper) = match (j.kind, j.limits) {
            ("continuous", _) => (-CONTINUOUS_LIMIT_RAD, CONTINUOUS_LIMIT_RAD),
            (_, Some(l)) => l,
            (_, None) => return Err(at("no <limit>")),
        };
        let axis = nalgebra::Unit::try_new(j.axis, f64::EPSILON).ok_or_else(|| at("zero axis"))?;
        let align = if axis.into_inner() == Vector3::z() {
            UnitQuaternion::identity()
        } else {
            UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            })
        };
        pending.push_pose(&j.origin);
        pending.push(Isometry3::from_parts(Translation3::identity(), align));
        rows.push(Row {
            geometry: RowGeometry::Rigid(pending.pose()),
            joint: None,
            coupling: None,
            terms: Default::default(),
        });
        rows.push(Row {
            geometry: RowGeometry::Dh(DhRow {
                convention: DhConvention::Standard,
                a: 0.0,
                d: 0.0,
                alpha: 0.0,
                theta: 0.0,
                beta: None,
            }),
            joint: Some(Joint {
                name: j.name.to_string(),
                kind,
                gain: 1.0,
                lower,
                upper,
            }),
            coupling: None,
            terms: Default::default(),
        });
        pending = Pending::new();
        pending.push(Isometry3::from_parts(
            Translation3::identity(),
            align.inverse(),
        ));
    }
    if rows.is_empty() {
        // No moving joint: the whole chain is one rigid row (a model needs one).
        rows.push(Row {
            geometry: RowGeometry::Rigid(pending.pose()),
            joint: None,
            coupling: None,
            terms: Default::default(),
        });
        pending = Pending::new();
    }
    let tool = if pending.iso.rotation == UnitQuaternion::identity() {
        let t = pending.iso.translation.vector;
        Tool::Point([t.x, t.y, t.z])
    } else {
        Tool::Frame(pending.pose())
    };
    let model = Model {
        name: robot.attribute("name").unwrap_or("urdf").to_string(),
        rows,
        world_from_base,
        tool,
        branches: Vec::new(),
        statics: Default::default(),
    };
    model.validate().map_err(|e| err(e.to_string()))?;
    Ok(model)
}

/// Reads a URDF file with [`model_from_urdf`].
pub fn load_urdf(path: &Path, tip_link: Option<&str>) -> Result<Model, KinError> {
    let text = std::fs::read_to_string(path).map_err(|source| KinError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    model_from_urdf(&text, tip_link, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_extraction_is_accurate_at_and_near_gimbal_lock() {
        let half = std::f64::consts::FRAC_PI_2;
        let mut worst = 0.0_f64;
        for pitch in [half, -half, half - 1e-7, -half + 1e-9, 0.3, -2.9, 3.0] {
            for (roll, yaw) in [(0.0, 0.0), (0.7, -1.2), (-3.0, 2.5), (1e-9, 3.1)] {
                let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
                let iso = Isometry3::from_parts(Translation3::new(0.1, 0.2, 0.3), q);
                let back = pose6_from_isometry(&iso).to_isometry();
                worst = worst.max(back.rotation.angle_to(&q));
            }
        }
        assert!(worst < 1e-14, "{worst}");
    }
}
