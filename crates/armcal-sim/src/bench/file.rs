//! The bench file: TOML with the unit in every key name (millimetres, degrees, seconds, pixels).

use std::path::Path;
use std::time::Duration;

use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::pattern::PatternSpec;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::{ArmBody, Bench, NoiseModel, ServoModel, ViewLimits, look_at};
use crate::error::SimError;
use crate::render::RenderSettings;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BenchFile {
    name: String,
    camera: CameraFile,
    /// A board file's keys (parsed by [`BoardSpec::from_toml_str`]).
    board: toml::Table,
    pattern: PatternSpec,
    #[serde(default)]
    arm: ArmFile,
    #[serde(default)]
    servos: ServoFile,
    #[serde(default)]
    noise: NoiseFile,
    #[serde(default)]
    view: ViewFile,
    #[serde(default)]
    render: RenderFile,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    eye_mm: [f64; 3],
    look_at_mm: [f64; 3],
    intrinsics: CameraModel,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ArmFile {
    link_radius_mm: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ServoFile {
    deadband_deg: f64,
    settle_time_s: f64,
    encoder_counts_per_turn: f64,
    move_failure_probability: f64,
    max_speed_rad_s: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NoiseFile {
    sigma_across_mm: f64,
    sigma_along_mm: f64,
    outlier_fraction: f64,
    outlier_range_mm: [f64; 2],
    reject_probability: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ViewFile {
    half_angle_deg: f64,
    max_range_mm: f64,
    min_tool_height_mm: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderFile {
    supersample: usize,
    noise_sigma: f64,
    defocus_sigma_px: f64,
    motion_blur_px: [f64; 2],
    exposure: f64,
}

fn mm(v: f64) -> f64 {
    v / 1000.0
}

fn to_mm(v: f64) -> f64 {
    v * 1000.0
}

fn point_mm(p: [f64; 3]) -> Point3<f64> {
    Point3::new(mm(p[0]), mm(p[1]), mm(p[2]))
}

fn mm_of(p: &Point3<f64>) -> [f64; 3] {
    [to_mm(p.x), to_mm(p.y), to_mm(p.z)]
}

impl Default for ArmFile {
    fn default() -> Self {
        ArmFile::from(&ArmBody::default())
    }
}

impl From<&ArmBody> for ArmFile {
    fn from(a: &ArmBody) -> Self {
        Self {
            link_radius_mm: to_mm(a.link_radius_m),
        }
    }
}

impl Default for ServoFile {
    fn default() -> Self {
        ServoFile::from(&ServoModel::default())
    }
}

impl From<&ServoModel> for ServoFile {
    fn from(s: &ServoModel) -> Self {
        Self {
            deadband_deg: s.deadband_rad.to_degrees(),
            settle_time_s: s.settle_time.as_secs_f64(),
            encoder_counts_per_turn: std::f64::consts::TAU / s.encoder_resolution_rad,
            move_failure_probability: s.move_failure_probability,
            max_speed_rad_s: s.max_speed_rad_s,
        }
    }
}

impl Default for NoiseFile {
    fn default() -> Self {
        NoiseFile::from(&NoiseModel::default())
    }
}

impl From<&NoiseModel> for NoiseFile {
    fn from(n: &NoiseModel) -> Self {
        Self {
            sigma_across_mm: to_mm(n.sigma_across_m),
            sigma_along_mm: to_mm(n.sigma_along_m),
            outlier_fraction: n.outlier_fraction,
            outlier_range_mm: [to_mm(n.outlier_range_m.0), to_mm(n.outlier_range_m.1)],
            reject_probability: n.reject_probability,
        }
    }
}

impl Default for ViewFile {
    fn default() -> Self {
        ViewFile::from(&ViewLimits::default())
    }
}

impl From<&ViewLimits> for ViewFile {
    fn from(v: &ViewLimits) -> Self {
        Self {
            half_angle_deg: v.half_angle_rad.to_degrees(),
            max_range_mm: to_mm(v.max_range_m),
            min_tool_height_mm: to_mm(v.min_tool_height_m),
        }
    }
}

impl Default for RenderFile {
    fn default() -> Self {
        RenderFile::from(&RenderSettings::default())
    }
}

impl From<&RenderSettings> for RenderFile {
    fn from(r: &RenderSettings) -> Self {
        Self {
            supersample: r.supersample,
            noise_sigma: r.noise_sigma,
            defocus_sigma_px: r.defocus_sigma_px,
            motion_blur_px: r.motion_blur_px,
            exposure: r.exposure,
        }
    }
}

pub(super) fn from_toml_str(text: &str, path: &Path) -> Result<Bench, SimError> {
    let bad = |message: String| SimError::BenchFile {
        path: path.to_path_buf(),
        message,
    };
    let f: BenchFile = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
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
    let s = &f.servos;
    if !(s.encoder_counts_per_turn > 0.0 && s.max_speed_rad_s > 0.0 && s.settle_time_s >= 0.0) {
        return Err(bad(
            "[servos]: encoder_counts_per_turn and max_speed_rad_s must be positive, settle_time_s not negative"
                .into(),
        ));
    }
    Ok(Bench {
        name: f.name,
        camera: f.camera.intrinsics,
        world_from_camera: look_at(eye, look_at_m),
        look_at_m,
        board,
        pattern: f.pattern,
        arm: ArmBody {
            link_radius_m: mm(f.arm.link_radius_mm),
        },
        servos: ServoModel {
            deadband_rad: s.deadband_deg.to_radians(),
            settle_time: Duration::from_secs_f64(s.settle_time_s),
            encoder_resolution_rad: std::f64::consts::TAU / s.encoder_counts_per_turn,
            move_failure_probability: s.move_failure_probability,
            max_speed_rad_s: s.max_speed_rad_s,
        },
        noise: NoiseModel {
            sigma_across_m: mm(f.noise.sigma_across_mm),
            sigma_along_m: mm(f.noise.sigma_along_mm),
            outlier_fraction: f.noise.outlier_fraction,
            outlier_range_m: (
                mm(f.noise.outlier_range_mm[0]),
                mm(f.noise.outlier_range_mm[1]),
            ),
            reject_probability: f.noise.reject_probability,
        },
        view: ViewLimits {
            half_angle_rad: f.view.half_angle_deg.to_radians(),
            max_range_m: mm(f.view.max_range_mm),
            min_tool_height_m: mm(f.view.min_tool_height_mm),
        },
        render: RenderSettings {
            supersample: f.render.supersample,
            noise_sigma: f.render.noise_sigma,
            defocus_sigma_px: f.render.defocus_sigma_px,
            motion_blur_px: f.render.motion_blur_px,
            exposure: f.render.exposure,
        },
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
        camera: CameraFile {
            eye_mm: mm_of(&b.camera_position()),
            look_at_mm: mm_of(&b.look_at_m),
            intrinsics: b.camera.clone(),
        },
        board,
        pattern: b.pattern.clone(),
        arm: ArmFile::from(&b.arm),
        servos: ServoFile::from(&b.servos),
        noise: NoiseFile::from(&b.noise),
        view: ViewFile::from(&b.view),
        render: RenderFile::from(&b.render),
    };
    toml::to_string(&f).map_err(|e| err(e.to_string()))
}
