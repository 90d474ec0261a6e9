//! The armcal model file (TOML) and import of the Manus platform's YAML model.
//!
//! ## The armcal TOML format (`format = "armcal-model/1"`)
//! Units are in the key names. Lengths are written in millimetres (`a_mm`, `x_mm`), angles in degrees
//! (`alpha_deg`, `roll_deg`); the reader also takes SI keys (`a_m`, `alpha_rad`). The file round-trips
//! exactly: where no decimal value in mm or degrees converts back to the stored f64 bit for bit, the
//! writer uses the SI key for that one value. A file:
//! ```toml
//! format = "armcal-model/1"
//! name = "manus"
//! [base]                 # world_from_base: Tx·Ty·Tz·Rz(yaw)·Ry(pitch)·Rx(roll)
//! x_mm = 0.0             # … y_mm, z_mm, roll_deg, pitch_deg, yaw_deg
//! [tool]                 # a tool point (x, y, z); with roll/pitch/yaw keys it is a tool frame
//! x_mm = 0.0
//! [[rows]]
//! type = "dh"            # "dh" (standard), "mdh" (modified, Craig) or "rigid" (x…yaw keys)
//! a_mm = 0.0
//! d_mm = 100.0
//! alpha_deg = 90.0
//! theta_deg = 0.0        # joint zero offset for a revolute row
//! # beta_deg = 0.0       # optional Hayati β: Ry(β) after Rx(α) (dh: last, mdh: before Tx(a))
//! joint = { name = "q1", kind = "revolute", gain = 1.0, min_deg = -180.0, max_deg = 180.0 }
//! ```

use std::path::Path;

use toml::{Table, Value};

use crate::error::KinError;
use crate::model::{
    DhConvention, DhRow, Joint, JointKind, Model, Pose6, PoseField, Row, RowGeometry, Tool,
};

/// The format tag written into every model file.
pub const FORMAT_TAG: &str = "armcal-model/1";
/// How many ulps around the scaled value the writer searches for an exact decimal in mm or degrees.
const EXACT_SEARCH_ULPS: usize = 4;

#[derive(Clone, Copy)]
pub(crate) enum Unit {
    Length,
    Angle,
    /// Compliance: degrees per N·m in files (`_deg_per_nm`), radians per N·m inside (`_rad_per_nm`).
    Compliance,
    /// Kilograms (`_kg`).
    Mass,
    /// Acceleration, m/s² (`_m_per_s2`).
    Acceleration,
}

impl Unit {
    fn edge_suffix(self) -> &'static str {
        match self {
            Unit::Length => "_mm",
            Unit::Angle => "_deg",
            Unit::Compliance => "_deg_per_nm",
            Unit::Mass => "_kg",
            Unit::Acceleration => "_m_per_s2",
        }
    }
    fn si_suffix(self) -> &'static str {
        match self {
            Unit::Length => "_m",
            Unit::Angle => "_rad",
            Unit::Compliance => "_rad_per_nm",
            Unit::Mass => "_kg",
            Unit::Acceleration => "_m_per_s2",
        }
    }
    fn edge_to_si(self, v: f64) -> f64 {
        match self {
            Unit::Length => v / 1000.0,
            Unit::Angle | Unit::Compliance => v.to_radians(),
            Unit::Mass | Unit::Acceleration => v,
        }
    }
    /// The largest magnitude a value of this unit may have in a model file (SI units).
    fn max_abs_si(self) -> f64 {
        match self {
            Unit::Length => crate::model::MAX_LENGTH_M,
            Unit::Angle => crate::model::MAX_ANGLE_RAD,
            // A joint that turns a radian under one newton-metre is no joint.
            Unit::Compliance => 1.0,
            Unit::Mass => 1000.0,
            Unit::Acceleration => 100.0,
        }
    }
    fn si_to_edge(self, v: f64) -> f64 {
        match self {
            Unit::Length => v * 1000.0,
            Unit::Angle | Unit::Compliance => v.to_degrees(),
            Unit::Mass | Unit::Acceleration => v,
        }
    }
    /// A value in edge units that reads back as exactly `si`, if there is one near.
    fn exact_edge(self, si: f64) -> Option<f64> {
        let y0 = self.si_to_edge(si);
        let (mut up, mut down) = (y0, y0);
        for _ in 0..=EXACT_SEARCH_ULPS {
            for y in [up, down] {
                if self.edge_to_si(y).to_bits() == si.to_bits() {
                    return Some(y);
                }
            }
            up = up.next_up();
            down = down.next_down();
        }
        None
    }
}

pub(crate) fn put(t: &mut Table, key: &str, unit: Unit, si: f64) {
    match unit.exact_edge(si) {
        Some(y) => t.insert(format!("{key}{}", unit.edge_suffix()), Value::Float(y)),
        None => t.insert(format!("{key}{}", unit.si_suffix()), Value::Float(si)),
    };
}

fn pose_unit(f: PoseField) -> Unit {
    if f.is_angle() {
        Unit::Angle
    } else {
        Unit::Length
    }
}

fn put_pose(t: &mut Table, p: &Pose6, fields: &[PoseField]) {
    for &f in fields {
        put(t, f.name(), pose_unit(f), p.get(f));
    }
}

pub(crate) fn tool_table(tool: &Tool) -> Table {
    let mut t = Table::new();
    match tool {
        Tool::Point(p) => {
            for (i, k) in ["x", "y", "z"].iter().enumerate() {
                put(&mut t, k, Unit::Length, p[i]);
            }
        }
        Tool::Frame(p) => put_pose(&mut t, p, &PoseField::ALL),
    }
    t
}

pub(crate) fn rows_values(rows_in: &[Row]) -> Vec<Value> {
    let mut rows = Vec::new();
    for r in rows_in {
        let mut t = Table::new();
        match &r.geometry {
            RowGeometry::Dh(dh) => {
                let ty = match dh.convention {
                    DhConvention::Standard => "dh",
                    DhConvention::Modified => "mdh",
                };
                t.insert("type".into(), Value::String(ty.into()));
                put(&mut t, "a", Unit::Length, dh.a);
                put(&mut t, "d", Unit::Length, dh.d);
                put(&mut t, "alpha", Unit::Angle, dh.alpha);
                put(&mut t, "theta", Unit::Angle, dh.theta);
                if let Some(b) = dh.beta {
                    put(&mut t, "beta", Unit::Angle, b);
                }
            }
            RowGeometry::Rigid(p) => {
                t.insert("type".into(), Value::String("rigid".into()));
                put_pose(&mut t, p, &PoseField::ALL);
            }
        }
        if let Some(j) = &r.joint {
            let mut jt = Table::new();
            jt.insert("name".into(), Value::String(j.name.clone()));
            let (kind, unit) = match j.kind {
                JointKind::Revolute => ("revolute", Unit::Angle),
                JointKind::Prismatic => ("prismatic", Unit::Length),
            };
            jt.insert("kind".into(), Value::String(kind.into()));
            jt.insert("gain".into(), Value::Float(j.gain));
            put(&mut jt, "min", unit, j.lower);
            put(&mut jt, "max", unit, j.upper);
            t.insert("joint".into(), Value::Table(jt));
        }
        crate::model_file_terms::write_row_terms(&mut t, r);
        rows.push(Value::Table(t));
    }
    rows
}

/// Writes a model as armcal TOML text.
pub fn model_to_toml(model: &Model) -> String {
    let mut root = Table::new();
    root.insert("format".into(), Value::String(FORMAT_TAG.into()));
    root.insert("name".into(), Value::String(model.name.clone()));
    let mut base = Table::new();
    put_pose(&mut base, &model.world_from_base, &PoseField::ALL);
    root.insert("base".into(), Value::Table(base));
    root.insert("tool".into(), Value::Table(tool_table(&model.tool)));
    root.insert("rows".into(), Value::Array(rows_values(&model.rows)));
    crate::model_file_terms::write_tree(&mut root, model);
    let header = "# armcal model. Lengths in mm (*_mm) or m (*_m), angles in degrees (*_deg) or radians (*_rad).\n";
    format!("{header}{}", toml::to_string(&root).unwrap_or_default())
}

pub(crate) struct Reader<'a> {
    pub(crate) path: &'a Path,
}

impl Reader<'_> {
    pub(crate) fn err(&self, message: String) -> KinError {
        KinError::ModelFile {
            path: self.path.to_path_buf(),
            message,
        }
    }

    pub(crate) fn num(&self, v: &Value, at: &str) -> Result<f64, KinError> {
        let x = match v {
            Value::Float(f) => *f,
            Value::Integer(i) => *i as f64,
            other => {
                return Err(self.err(format!(
                    "{at}: expected a number, found {}",
                    other.type_str()
                )));
            }
        };
        if !x.is_finite() {
            return Err(self.err(format!("{at}: {x} is not a finite number")));
        }
        Ok(x)
    }

    /// Reads `key_mm`/`key_m` (or `_deg`/`_rad`); `None` if neither is present.
    pub(crate) fn opt_unit(
        &self,
        t: &Table,
        key: &str,
        unit: Unit,
        at: &str,
    ) -> Result<Option<f64>, KinError> {
        let edge = format!("{key}{}", unit.edge_suffix());
        let si = format!("{key}{}", unit.si_suffix());
        let (key, v) = match (t.get(&edge), t.get(&si)) {
            (Some(_), Some(_)) if edge != si => {
                return Err(self.err(format!("{at}: both {edge} and {si} given")));
            }
            (Some(v), _) => {
                let x = unit.edge_to_si(self.num(v, &format!("{at}.{edge}"))?);
                (edge, x)
            }
            (None, Some(v)) => {
                let x = self.num(v, &format!("{at}.{si}"))?;
                (si, x)
            }
            (None, None) => return Ok(None),
        };
        if v.abs() > unit.max_abs_si() {
            let max = unit.si_to_edge(unit.max_abs_si());
            return Err(self.err(format!(
                "{at}.{key}: {} is out of range (at most ±{max} {})",
                unit.si_to_edge(v),
                &unit.edge_suffix()[1..]
            )));
        }
        Ok(Some(v))
    }

    pub(crate) fn unit(
        &self,
        t: &Table,
        key: &str,
        unit: Unit,
        at: &str,
        default: Option<f64>,
    ) -> Result<f64, KinError> {
        match (self.opt_unit(t, key, unit, at)?, default) {
            (Some(v), _) => Ok(v),
            (None, Some(d)) => Ok(d),
            (None, None) => Err(self.err(format!("{at}: missing {key}{}", unit.edge_suffix()))),
        }
    }

    pub(crate) fn check_keys(&self, t: &Table, allowed: &[&str], at: &str) -> Result<(), KinError> {
        for k in t.keys() {
            if !allowed.contains(&k.as_str()) {
                return Err(self.err(format!(
                    "{at}: unknown key '{k}' (allowed: {})",
                    allowed.join(", ")
                )));
            }
        }
        Ok(())
    }

    pub(crate) fn pose(&self, t: &Table, at: &str) -> Result<Pose6, KinError> {
        let mut p = Pose6::IDENTITY;
        for f in PoseField::ALL {
            p.set(f, self.unit(t, f.name(), pose_unit(f), at, Some(0.0))?);
        }
        Ok(p)
    }
}

pub(crate) fn unit_keys(keys: &[&str], unit: Unit) -> Vec<String> {
    keys.iter()
        .flat_map(|k| {
            [
                format!("{k}{}", unit.edge_suffix()),
                format!("{k}{}", unit.si_suffix()),
            ]
        })
        .collect()
}

fn pose_keys() -> Vec<String> {
    let mut k = unit_keys(&["x", "y", "z"], Unit::Length);
    k.extend(unit_keys(&["roll", "pitch", "yaw"], Unit::Angle));
    k
}

/// Parses armcal TOML text; `path` names the source in errors.
pub fn model_from_toml(text: &str, path: &Path) -> Result<Model, KinError> {
    let r = Reader { path };
    let root: Table = text
        .parse()
        .map_err(|e: toml::de::Error| r.err(e.to_string()))?;
    let pk = pose_keys();
    let pose_allowed: Vec<&str> = pk.iter().map(String::as_str).collect();
    r.check_keys(
        &root,
        &[
            "format", "name", "base", "tool", "rows", "branches", "statics",
        ],
        "top level",
    )?;
    if let Some(f) = root.get("format") {
        if f.as_str() != Some(FORMAT_TAG) {
            return Err(r.err(format!("format: expected \"{FORMAT_TAG}\", found {f}")));
        }
    }
    let name = root
        .get("name")
        .and_then(Value::as_str)
        .unwrap_or("model")
        .to_string();
    let empty = Table::new();
    let base_t = match root.get("base") {
        Some(Value::Table(t)) => t,
        Some(_) => return Err(r.err("base: expected a table".into())),
        None => &empty,
    };
    r.check_keys(base_t, &pose_allowed, "base")?;
    let world_from_base = r.pose(base_t, "base")?;
    let tool = read_tool(&r, root.get("tool"), "tool")?;
    let rows_v = match root.get("rows") {
        Some(Value::Array(a)) => a,
        _ => return Err(r.err("rows: missing array of tables [[rows]]".into())),
    };
    let rows = read_rows(&r, rows_v, 0, "rows")?;
    let (branches, statics) = crate::model_file_terms::read_tree(&r, &root)?;
    let model = Model {
        name,
        rows,
        world_from_base,
        tool,
        branches,
        statics,
    };
    model.validate().map_err(|e| r.err(e.to_string()))?;
    Ok(model)
}

pub(crate) fn read_tool(r: &Reader, v: Option<&Value>, at: &str) -> Result<Tool, KinError> {
    let pk = pose_keys();
    let pose_allowed: Vec<&str> = pk.iter().map(String::as_str).collect();
    Ok(match v {
        Some(Value::Table(t)) => {
            r.check_keys(t, &pose_allowed, at)?;
            let is_frame = t
                .keys()
                .any(|k| k.starts_with("roll") || k.starts_with("pitch") || k.starts_with("yaw"));
            if is_frame {
                Tool::Frame(r.pose(t, at)?)
            } else {
                let mut p = [0.0; 3];
                for (i, k) in ["x", "y", "z"].iter().enumerate() {
                    p[i] = r.unit(t, k, Unit::Length, at, Some(0.0))?;
                }
                Tool::Point(p)
            }
        }
        Some(_) => return Err(r.err(format!("{at}: expected a table"))),
        None => Tool::Point([0.0; 3]),
    })
}

/// Reads an array of row tables; `first_row` numbers them in messages (0 for the main chain).
pub(crate) fn read_rows(
    r: &Reader,
    rows_v: &[Value],
    first_row: usize,
    list: &str,
) -> Result<Vec<Row>, KinError> {
    let pk = pose_keys();
    let pose_allowed: Vec<&str> = pk.iter().map(String::as_str).collect();
    let mut dh_keys = unit_keys(&["a", "d"], Unit::Length);
    dh_keys.extend(unit_keys(&["alpha", "theta", "beta"], Unit::Angle));
    dh_keys.extend(["type".to_string(), "joint".to_string()]);
    dh_keys.extend(crate::model_file_terms::term_keys());
    let dh_allowed: Vec<&str> = dh_keys.iter().map(String::as_str).collect();
    let mut rigid_allowed = pose_allowed.clone();
    let term_keys = crate::model_file_terms::term_keys();
    rigid_allowed.extend(term_keys.iter().map(String::as_str));
    rigid_allowed.push("type");
    let mut rows = Vec::new();
    for (i, v) in rows_v.iter().enumerate() {
        let at = format!("{list}[{}] (row {})", i, first_row + i + 1);
        let Value::Table(t) = v else {
            return Err(r.err(format!("{at}: expected a table")));
        };
        let ty = t.get("type").and_then(Value::as_str).unwrap_or("dh");
        let geometry = match ty {
            "dh" | "mdh" => {
                r.check_keys(t, &dh_allowed, &at)?;
                let convention = if ty == "dh" {
                    DhConvention::Standard
                } else {
                    DhConvention::Modified
                };
                RowGeometry::Dh(DhRow {
                    convention,
                    a: r.unit(t, "a", Unit::Length, &at, Some(0.0))?,
                    d: r.unit(t, "d", Unit::Length, &at, Some(0.0))?,
                    alpha: r.unit(t, "alpha", Unit::Angle, &at, Some(0.0))?,
                    theta: r.unit(t, "theta", Unit::Angle, &at, Some(0.0))?,
                    beta: r.opt_unit(t, "beta", Unit::Angle, &at)?,
                })
            }
            "rigid" => {
                r.check_keys(t, &rigid_allowed, &at)?;
                RowGeometry::Rigid(r.pose(t, &at)?)
            }
            other => {
                return Err(r.err(format!(
                    "{at}.type: unknown row type '{other}' (dh, mdh, rigid)"
                )));
            }
        };
        let joint = match t.get("joint") {
            None => None,
            Some(Value::Table(jt)) => Some(read_joint(r, jt, &format!("{at}.joint"))?),
            Some(_) => return Err(r.err(format!("{at}.joint: expected a table"))),
        };
        let mut row = Row::new(geometry, joint);
        (row.coupling, row.terms) = crate::model_file_terms::read_row_terms(r, t, &at)?;
        rows.push(row);
    }
    Ok(rows)
}

fn read_joint(r: &Reader, jt: &Table, at: &str) -> Result<Joint, KinError> {
    let kind = match jt.get("kind").and_then(Value::as_str).unwrap_or("revolute") {
        "revolute" => JointKind::Revolute,
        "prismatic" => JointKind::Prismatic,
        other => {
            return Err(r.err(format!(
                "{at}.kind: unknown joint kind '{other}' (revolute, prismatic)"
            )));
        }
    };
    let unit = if kind == JointKind::Revolute {
        Unit::Angle
    } else {
        Unit::Length
    };
    let mut allowed_s = unit_keys(&["min", "max"], unit);
    allowed_s.extend(["name".into(), "kind".into(), "gain".into()]);
    let allowed: Vec<&str> = allowed_s.iter().map(String::as_str).collect();
    r.check_keys(jt, &allowed, at)?;
    let gain = match jt.get("gain") {
        Some(v) => r.num(v, &format!("{at}.gain"))?,
        None => 1.0,
    };
    if !(crate::model::GAIN_RANGE.contains(&gain.abs())) {
        return Err(r.err(format!(
            "{at}.gain: {gain} is out of range (magnitude {:?})",
            crate::model::GAIN_RANGE
        )));
    }
    let (lower, upper) = (
        r.unit(jt, "min", unit, at, None)?,
        r.unit(jt, "max", unit, at, None)?,
    );
    if lower > upper {
        return Err(r.err(format!(
            "{at}: min{s} is above max{s}",
            s = unit.edge_suffix()
        )));
    }
    Ok(Joint {
        name: jt
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or("q")
            .to_string(),
        kind,
        gain,
        lower,
        upper,
    })
}

/// Reads a model file: armcal TOML (`.toml`), a Manus YAML model (`.yaml`, `.yml`) or a URDF (`.urdf`,
/// the chain from the root to `tool0` or the only leaf link).
pub fn load_model_file(path: &Path) -> Result<Model, KinError> {
    load_model_file_to_tip(path, None)
}

/// [`load_model_file`] with the tip link of a URDF named (`None`: `tool0`, else the only leaf); a
/// tip for another kind of file is an error.
pub fn load_model_file_to_tip(path: &Path, tip_link: Option<&str>) -> Result<Model, KinError> {
    let text = std::fs::read_to_string(path).map_err(|source| KinError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("urdf") => crate::urdf::model_from_urdf(&text, tip_link, path),
        _ if tip_link.is_some() => Err(KinError::ModelFile {
            path: path.to_path_buf(),
            message: "a tip link can only be chosen for a URDF (.urdf) model".into(),
        }),
        Some("yaml") | Some("yml") => crate::manus_yaml::model_from_manus_yaml(&text, path),
        _ => model_from_toml(&text, path),
    }
}

/// A built-in model by name, or a model file by path.
pub fn load_model(name_or_path: &str) -> Result<Model, KinError> {
    load_model_to_tip(name_or_path, None)
}

/// [`load_model`] with the tip link of a URDF named (see [`load_model_file_to_tip`]); a tip for a
/// built-in model is an error.
pub fn load_model_to_tip(name_or_path: &str, tip_link: Option<&str>) -> Result<Model, KinError> {
    let p = Path::new(name_or_path);
    if p.exists() || name_or_path.contains('/') || name_or_path.contains('.') {
        load_model_file_to_tip(p, tip_link)
    } else if let Some(tip) = tip_link {
        Err(KinError::InvalidModel {
            reason: format!(
                "the built-in model {name_or_path} has its own tool; a tip link ({tip}) is for URDF files"
            ),
        })
    } else {
        crate::builtin::builtin(name_or_path)
    }
}

/// Writes a model as armcal TOML.
pub fn save_model(model: &Model, path: &Path) -> Result<(), KinError> {
    std::fs::write(path, model_to_toml(model)).map_err(|source| KinError::Io {
        path: path.to_path_buf(),
        source,
    })
}
