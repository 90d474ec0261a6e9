//! The bench file: TOML with the unit in every key name (millimetres, degrees, seconds, pixels); the
//! sections without a camera or a board are the bench's own types (see [`super::units`]).

use std::path::Path;

use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::pattern::PatternSpec;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::{ArmBody, Bench, GraspSetup, NoiseModel, ServoModel, ViewLimits, look_at};
use crate::error::SimError;
use crate::render::RenderSettings;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BenchFile {
    name: String,
    /// The arm's rest pose, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    home_deg: Option<Vec<f64>>,
    camera: CameraFile,
    /// A board file's keys (parsed by [`BoardSpec::from_toml_str`]).
    board: toml::Table,
    pattern: PatternSpec,
    #[serde(default)]
    arm: ArmBody,
    #[serde(default)]
    servos: ServoModel,
    #[serde(default)]
    noise: NoiseModel,
    #[serde(default)]
    view: ViewLimits,
    #[serde(default)]
    render: RenderSettings,
    #[serde(default)]
    grasp: GraspSetup,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    eye_mm: [f64; 3],
    look_at_mm: [f64; 3],
    intrinsics: CameraModel,
}

fn point_mm(p: [f64; 3]) -> Point3<f64> {
    Point3::from(p.map(|v| v / 1000.0))
}

fn mm_of(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z].map(|v| v * 1000.0)
}

/// Largest magnitude of any number in a bench file (a million millimetres, pixels or counts).
const MAX_ABS_NUMBER: f64 = 1.0e6;
/// Keys (by a part of their name) whose values are probabilities or fractions: 0 to 1.
const FRACTION_KEYS: [&str; 2] = ["probability", "fraction"];
/// Keys (by a part of their name) whose values are sizes, noise levels, rates or counts: never negative.
const NON_NEGATIVE_KEYS: [&str; 11] = [
    "sigma",
    "radius",
    "deadband",
    "blur",
    "noise",
    "exposure",
    "range",
    "half_angle",
    "encoder",
    "speed",
    "settle",
];

/// Every number of the file finite and in range, named by its key path when not.
fn check_numbers(t: &toml::Table, at: &str) -> Result<(), String> {
    for (k, v) in t {
        let key = if at.is_empty() {
            k.clone()
        } else {
            format!("{at}.{k}")
        };
        let mut values = Vec::new();
        let mut stack = vec![v];
        while let Some(v) = stack.pop() {
            match v {
                toml::Value::Float(f) => values.push(*f),
                toml::Value::Integer(i) => values.push(*i as f64),
                toml::Value::Array(a) => stack.extend(a.iter()),
                toml::Value::Table(sub) => check_numbers(sub, &key)?,
                _ => {}
            }
        }
        let lo = if FRACTION_KEYS
            .iter()
            .chain(&NON_NEGATIVE_KEYS)
            .any(|p| k.contains(p))
        {
            0.0
        } else {
            -MAX_ABS_NUMBER
        };
        let hi = if FRACTION_KEYS.iter().any(|p| k.contains(p)) {
            1.0
        } else {
            MAX_ABS_NUMBER
        };
        if let Some(x) = values.iter().find(|x| !(lo..=hi).contains(*x)) {
            return Err(format!("{key} = {x} is out of range ({lo} to {hi})"));
        }
    }
    Ok(())
}

pub(super) fn from_toml_str(text: &str, path: &Path) -> Result<Bench, SimError> {
    let bad = |message: String| SimError::BenchFile {
        path: path.to_path_buf(),
        message,
    };
    let table: toml::Table = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
    check_numbers(&table, "").map_err(bad)?;
    let f: BenchFile = table.try_into().map_err(|e| bad(e.to_string()))?;
    let board_text = toml::to_string(&f.board).map_err(|e| bad(format!("[board]: {e}")))?;
    let board =
        BoardSpec::from_toml_str(&board_text, path).map_err(|e| bad(format!("[board]: {e}")))?;
    f.pattern
        .validate()
        .map_err(|e| bad(format!("[pattern]: {e}")))?;
    f.camera
        .intrinsics
        .validate()
        .map_err(|e| bad(format!("[camera.intrinsics]: {e}")))?;
    let eye = point_mm(f.camera.eye_mm);
    let look_at_m = point_mm(f.camera.look_at_mm);
    let axis = look_at_m - eye;
    if !(axis.norm() > 1e-6 && axis.normalize().z.abs() < 1.0 - 1e-9) {
        return Err(bad(
            "[camera]: look_at_mm must differ from eye_mm, and the camera must not look straight up or down"
                .into(),
        ));
    }
    if !(f.servos.max_speed_rad_s.is_finite() && f.servos.max_speed_rad_s > 0.0) {
        return Err(bad("[servos]: max_speed_rad_s must be positive".into()));
    }
    f.grasp.validate().map_err(bad)?;
    Ok(Bench {
        name: f.name,
        camera: f.camera.intrinsics,
        world_from_camera: look_at(eye, look_at_m),
        look_at_m,
        board,
        pattern: f.pattern,
        arm: f.arm,
        servos: f.servos,
        noise: f.noise,
        view: f.view,
        render: f.render,
        home_rad: f
            .home_deg
            .map(|h| h.iter().map(|d| d.to_radians()).collect()),
        grasp: f.grasp,
    })
}

pub(super) fn to_toml(b: &Bench) -> Result<String, SimError> {
    let err = |message: String| SimError::BenchFile {
        path: "<bench>".into(),
        message,
    };
    let board: toml::Table = toml::from_str(&b.board.to_toml()?).map_err(|e| err(e.to_string()))?;
    let f = BenchFile {
        name: b.name.clone(),
        home_deg: b
            .home_rad
            .as_ref()
            .map(|h| h.iter().map(|r| r.to_degrees()).collect()),
        camera: CameraFile {
            eye_mm: mm_of(&b.camera_position()),
            look_at_mm: mm_of(&b.look_at_m),
            intrinsics: b.camera.clone(),
        },
        board,
        pattern: b.pattern.clone(),
        arm: b.arm,
        servos: b.servos,
        noise: b.noise,
        view: b.view,
        render: b.render,
        grasp: b.grasp.clone(),
    };
    toml::to_string(&f).map_err(|e| err(e.to_string()))
}
