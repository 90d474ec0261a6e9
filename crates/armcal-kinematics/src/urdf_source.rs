//! The URDF a model came from, for an export in the robot's own terms ([`model_to_urdf_from`]):
//! its link names, its joints' `effort` and `velocity` limits, the name of its tip link and joint,
//! and the tip frame's rotation (a position model keeps only the tip point).

use std::collections::HashMap;
use std::path::Path;

use nalgebra::UnitQuaternion;

use crate::error::KinError;
use crate::model::{Model, Pose6, Tool};
use crate::urdf::{model_from_urdf, model_to_urdf_named};

/// `effort` (N·m or N) written for a joint whose source URDF gives none.
pub const DEFAULT_EFFORT: f64 = 10.0;
/// `velocity` (rad/s or m/s) written for a joint whose source URDF gives none.
pub const DEFAULT_VELOCITY_RAD_S: f64 = 3.0;

/// The names and limits a URDF export writes.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfNames {
    /// `<robot name>`.
    pub robot: String,
    /// The link after `world` (the base).
    pub base_link: String,
    /// The child link of each joint, in chain order.
    pub links: Vec<String>,
    /// The tip link.
    pub tip_link: String,
    /// The fixed joint to the tip link.
    pub tip_joint: String,
    /// `effort` of each joint (N·m or N).
    pub efforts: Vec<f64>,
    /// `velocity` of each joint (rad/s or m/s).
    pub velocities: Vec<f64>,
}

impl UrdfNames {
    /// armcal's own names: `base_link`, `link_1` … `link_n`, `tool0` by `tool0_joint`, and the
    /// default limits.
    pub fn generic(model: &Model) -> Self {
        let n = model.n_joints();
        Self {
            robot: model.name.clone(),
            base_link: "base_link".into(),
            links: (1..=n).map(|k| format!("link_{k}")).collect(),
            tip_link: "tool0".into(),
            tip_joint: "tool0_joint".into(),
            efforts: vec![DEFAULT_EFFORT; n],
            velocities: vec![DEFAULT_VELOCITY_RAD_S; n],
        }
    }

    /// One link and limit per joint of `model`, every link name different and none `world`.
    pub(crate) fn check(&self, model: &Model) -> Result<(), KinError> {
        let bad = |reason: String| KinError::Unsupported {
            operation: "URDF export".into(),
            reason,
        };
        let n = model.n_joints();
        if self.links.len() != n || self.efforts.len() != n || self.velocities.len() != n {
            return Err(bad(format!(
                "{n} joints but {} link names",
                self.links.len()
            )));
        }
        let mut all: Vec<&str> = vec!["world", &self.base_link, &self.tip_link];
        for l in &self.links {
            if l.is_empty() || all.contains(&l.as_str()) {
                return Err(bad(format!("link name '{l}' is empty or repeated")));
            }
            all.push(l);
        }
        if self.base_link == self.tip_link || self.base_link == "world" || self.tip_link == "world"
        {
            return Err(bad("the base and tip links need names of their own".into()));
        }
        Ok(())
    }
}

/// What the export takes from the source URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfSource {
    /// The names to write.
    pub names: UrdfNames,
    /// The tip frame's rotation in the flange frame (identity when the tip does not rotate).
    pub tip_rotation: UnitQuaternion<f64>,
}

/// Reads the source URDF of a model: the chain from its root to `tip_link` (as
/// [`model_from_urdf`] walks it). `path` names the file in errors.
pub fn urdf_source(
    text: &str,
    tip_link: Option<&str>,
    path: &Path,
) -> Result<UrdfSource, KinError> {
    let err = |message: String| KinError::ModelFile {
        path: path.to_path_buf(),
        message,
    };
    let model = model_from_urdf(text, tip_link, path)?;
    let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("XML: {e}")))?;
    let robot = doc.root_element();
    let mut by_name: HashMap<&str, (&str, &str, Option<f64>, Option<f64>)> = HashMap::new();
    let mut by_child: HashMap<&str, (&str, &str)> = HashMap::new();
    for j in robot
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "joint")
    {
        let el = |tag: &str| {
            j.children()
                .find(|c| c.is_element() && c.tag_name().name() == tag)
        };
        let link = |tag: &str| el(tag).and_then(|c| c.attribute("link")).unwrap_or("");
        let limit = |key: &str| {
            el("limit")
                .and_then(|l| l.attribute(key))
                .and_then(|v| v.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        let name = j.attribute("name").unwrap_or("");
        by_name.insert(
            name,
            (
                link("parent"),
                link("child"),
                limit("effort"),
                limit("velocity"),
            ),
        );
        by_child.insert(link("child"), (name, link("parent")));
    }
    let tip = match tip_link {
        Some(t) => t.to_string(),
        None => {
            // The leaf model_from_urdf chose: the child of the chain's last joint walked down.
            let last = model
                .joints()
                .last()
                .and_then(|j| by_name.get(j.name.as_str()))
                .map(|(_, c, _, _)| *c)
                .unwrap_or("tool0");
            let mut link = last;
            while let Some((child, _)) = by_name
                .values()
                .find(|(p, _, _, _)| *p == link)
                .map(|(_, c, _, _)| (*c, ()))
            {
                link = child;
            }
            link.to_string()
        }
    };
    let tip_joint = by_child
        .get(tip.as_str())
        .map_or("tool0_joint", |(n, _)| n)
        .to_string();
    let mut links = Vec::new();
    let mut efforts = Vec::new();
    let mut velocities = Vec::new();
    for j in model.joints() {
        let (_, child, e, v) = by_name
            .get(j.name.as_str())
            .ok_or_else(|| err(format!("no joint '{}'", j.name)))?;
        links.push((*child).to_string());
        efforts.push(e.unwrap_or(DEFAULT_EFFORT));
        velocities.push(v.unwrap_or(DEFAULT_VELOCITY_RAD_S));
    }
    // The root of the chain (after `world` and its fixed joint, which become the base pose).
    let first = model
        .joints()
        .next()
        .and_then(|j| by_name.get(j.name.as_str()))
        .map_or("base_link", |(p, _, _, _)| *p);
    let mut root = first;
    while let Some((_, parent)) = by_child.get(root) {
        if *parent == "world" {
            break;
        }
        root = parent;
    }
    let tip_rotation = match model.tool {
        Tool::Frame(p) => p.to_isometry().rotation,
        Tool::Point(_) => UnitQuaternion::identity(),
    };
    Ok(UrdfSource {
        names: UrdfNames {
            robot: robot.attribute("name").unwrap_or("robot").to_string(),
            base_link: root.to_string(),
            links,
            tip_link: tip,
            tip_joint,
            efforts,
            velocities,
        },
        tip_rotation,
    })
}

/// [`crate::model_to_urdf`] in the terms of the URDF the model came from: its robot, link and tip
/// names, its `effort`/`velocity` limits, and the tip frame with its rotation (a tool point takes
/// the source's tip rotation). The model's joints must be the source chain's, by name and order.
pub fn model_to_urdf_from(model: &Model, source: &UrdfSource) -> Result<String, KinError> {
    model_to_urdf_named(&with_source_tip(model, source), &source.names)
}

/// `model` with a tool point turned into the tool frame of the source URDF's tip: the point's
/// position, the source tip's rotation (a tool frame is kept as it is).
pub fn with_source_tip(model: &Model, source: &UrdfSource) -> Model {
    let mut m = model.clone();
    if let Tool::Point(p) = m.tool {
        let mut pose = Pose6::from_isometry(&nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(p[0], p[1], p[2]),
            source.tip_rotation,
        ));
        // The position exactly as the model has it (no round trip through the isometry).
        (pose.x, pose.y, pose.z) = (p[0], p[1], p[2]);
        m.tool = Tool::Frame(pose);
    }
    m
}
