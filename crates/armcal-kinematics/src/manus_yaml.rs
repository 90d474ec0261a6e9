//! Import of the Manus platform's YAML manipulator model (`res/models/manipulator*.yaml`).
//!
//! `joints: [{type: rotation|translation|fixed|gripper, dh: {theta, alpha, d, a}, min, max, safe}]`, also
//! with the flat keys `dh_theta, dh_alpha, dh_d, dh_a, dh_min, dh_max, dh_safe`; millimetres and degrees;
//! standard DH. The gripper is not part of the kinematic chain and is skipped.

use std::path::Path;

use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::Marker;
use yaml_rust2::{Yaml, YamlLoader};

use crate::error::KinError;
use crate::model::{DhConvention, DhRow, Joint, JointKind, Model, Pose6, Row, RowGeometry, Tool};

fn err(path: &Path, message: String) -> KinError {
    KinError::ModelFile {
        path: path.to_path_buf(),
        message,
    }
}

fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Real(s) => s.parse().ok(),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Looks up `dh.<key>` or the flat `dh_<key>` of a joint entry.
fn dh_value(entry: &Yaml, key: &str, path: &Path, at: &str) -> Result<Option<f64>, KinError> {
    let nested = &entry["dh"][key];
    let flat = &entry[format!("dh_{key}").as_str()];
    let found = if !nested.is_badvalue() { nested } else { flat };
    if found.is_badvalue() || found.is_null() {
        return Ok(None);
    }
    match number(found) {
        Some(v) if v.is_finite() => Ok(Some(v)),
        _ => Err(err(
            path,
            format!("{at}: dh {key} is not a number: {found:?}"),
        )),
    }
}

/// The joint limit `min`/`max` (or `dh_min`/`dh_max`).
fn limit(entry: &Yaml, key: &str, path: &Path, at: &str) -> Result<Option<f64>, KinError> {
    let plain = &entry[key];
    let flat = &entry[format!("dh_{key}").as_str()];
    let found = if !plain.is_badvalue() { plain } else { flat };
    if found.is_badvalue() || found.is_null() {
        return Ok(None);
    }
    match number(found) {
        Some(v) if v.is_finite() && v.to_radians().abs() <= crate::model::MAX_ANGLE_RAD => {
            Ok(Some(v))
        }
        Some(v) => Err(err(
            path,
            format!(
                "{at}: {key} = {v} is out of range (at most ±{}°)",
                crate::model::MAX_ANGLE_RAD.to_degrees()
            ),
        )),
        None => Err(err(path, format!("{at}: {key} is not a number: {found:?}"))),
    }
}

/// Most YAML nodes a model file may expand to (aliases counted as often as they are used): a
/// Manus model has a few hundred; a ~700-byte "billion laughs" expands to 10⁹.
const MAX_YAML_NODES: usize = 100_000;
/// Deepest nesting of YAML collections in a model file (a Manus model needs three).
const MAX_YAML_DEPTH: usize = 32;

/// Counts the nodes a YAML text expands to and its nesting, without building it.
#[derive(Default)]
struct YamlSize {
    nodes: usize,
    /// Open collections: anchor id and the node count at their start.
    open: Vec<(usize, usize)>,
    anchored: std::collections::HashMap<usize, usize>,
    error: Option<(String, usize)>,
}

impl MarkedEventReceiver for YamlSize {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        if self.error.is_some() {
            return;
        }
        match ev {
            Event::Scalar(_, _, anchor, _) => {
                self.nodes += 1;
                if anchor > 0 {
                    self.anchored.insert(anchor, 1);
                }
            }
            Event::SequenceStart(anchor, _) | Event::MappingStart(anchor, _) => {
                self.nodes += 1;
                self.open.push((anchor, self.nodes));
                if self.open.len() > MAX_YAML_DEPTH {
                    self.error = Some((
                        format!("nested deeper than {MAX_YAML_DEPTH} levels"),
                        mark.line(),
                    ));
                }
            }
            Event::SequenceEnd | Event::MappingEnd => {
                if let Some((anchor, start)) = self.open.pop()
                    && anchor > 0
                {
                    self.anchored.insert(anchor, self.nodes + 1 - start);
                }
            }
            Event::Alias(id) => {
                self.nodes = self
                    .nodes
                    .saturating_add(self.anchored.get(&id).copied().unwrap_or(1));
            }
            _ => {}
        }
        if self.nodes > MAX_YAML_NODES && self.error.is_none() {
            self.error = Some((
                format!("expands to more than {MAX_YAML_NODES} nodes (aliases included)"),
                mark.line(),
            ));
        }
    }
}

/// Refuses YAML that would expand to a huge document (more than 100 000 nodes, aliases counted as
/// often as they are used) or nest deeper than 32 levels, before it is loaded; the error names
/// `path` and the line.
pub fn check_yaml_size(text: &str, path: &Path) -> Result<(), KinError> {
    let mut size = YamlSize::default();
    let parsed = Parser::new_from_str(text).load(&mut size, true);
    if let Some((reason, line)) = size.error {
        return Err(err(path, format!("line {line}: YAML {reason}")));
    }
    parsed.map_err(|e| err(path, format!("YAML: {e}")))
}

/// Parses a Manus YAML model; `path` names the source in errors.
pub fn model_from_manus_yaml(text: &str, path: &Path) -> Result<Model, KinError> {
    check_yaml_size(text, path)?;
    let docs = YamlLoader::load_from_str(text).map_err(|e| err(path, format!("YAML: {e}")))?;
    let doc = docs
        .first()
        .ok_or_else(|| err(path, "empty YAML document".into()))?;
    let joints = doc["joints"]
        .as_vec()
        .ok_or_else(|| err(path, "missing list 'joints'".into()))?;
    let name = doc["name"].as_str().unwrap_or("manus").to_string();
    let mut rows = Vec::new();
    let mut n_joint = 0;
    for (i, entry) in joints.iter().enumerate() {
        let at = format!("joints[{i}]");
        let ty = entry["type"]
            .as_str()
            .ok_or_else(|| err(path, format!("{at}: missing 'type'")))?;
        let kind = match ty {
            "rotation" => Some(JointKind::Revolute),
            "translation" => Some(JointKind::Prismatic),
            "fixed" => None,
            "gripper" => continue,
            other => {
                return Err(err(
                    path,
                    format!("{at}.type: unknown '{other}' (rotation, translation, fixed, gripper)"),
                ));
            }
        };
        let get = |k: &str| dh_value(entry, k, path, &at).map(|v| v.unwrap_or(0.0));
        let geometry = RowGeometry::Dh(DhRow {
            convention: DhConvention::Standard,
            a: get("a")? / 1000.0,
            d: get("d")? / 1000.0,
            alpha: get("alpha")?.to_radians(),
            theta: get("theta")?.to_radians(),
            beta: None,
        });
        let joint = match kind {
            None => None,
            Some(kind) => {
                n_joint += 1;
                let to_si = |v: f64| {
                    if kind == JointKind::Revolute {
                        v.to_radians()
                    } else {
                        v / 1000.0
                    }
                };
                let lo = limit(entry, "min", path, &at)?
                    .ok_or_else(|| err(path, format!("{at}: missing 'min'")))?;
                let hi = limit(entry, "max", path, &at)?
                    .ok_or_else(|| err(path, format!("{at}: missing 'max'")))?;
                Some(Joint {
                    name: format!("q{n_joint}"),
                    kind,
                    gain: 1.0,
                    lower: to_si(lo),
                    upper: to_si(hi),
                })
            }
        };
        rows.push(Row::new(geometry, joint));
    }
    let model = Model {
        name,
        rows,
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Point([0.0; 3]),
        branches: Vec::new(),
        statics: Default::default(),
    };
    model.validate().map_err(|e| err(path, e.to_string()))?;
    Ok(model)
}
