//! The built-in benches, one per built-in arm (chosen by the model's name, [`Bench::for_model`]): the
//! camera placed to see the arm's workspace, the table board in front of the base, the sphere pattern
//! mounted on the arm's tip. Each is also what a user's own bench file for that arm starts from
//! (`Bench::builtin(name)?.to_toml()`).

use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::pattern::{PatternSpec, PoseMmDeg};
use nalgebra::Point3;

use super::{ArmBody, Bench, NoiseModel, ServoModel, ViewLimits, look_at};
use crate::render::RenderSettings;

/// The 8 × 6 ChArUco board of 30 mm squares both hobby benches print, placed by `base_from_board`.
fn hobby_board(base_from_board: PoseMmDeg) -> BoardSpec {
    BoardSpec {
        squares_x: 8,
        squares_y: 6,
        square_length_m: 0.03,
        marker_length_m: 0.022,
        dictionary: "DICT_4X4_50".into(),
        legacy: false,
        base_from_board: base_from_board.to_isometry(),
    }
}

/// The Manus webcam's intrinsics with some distortion.
fn hobby_webcam() -> CameraModel {
    let mut camera = CameraModel::manus_default();
    camera.dist = [-0.12, 0.06, 0.0008, -0.0005, 0.0];
    camera
}

/// A bench around `camera`, `eye` and `look_at_m` with the hobby servos, noise and renderer.
fn hobby_bench(
    name: &str,
    eye: Point3<f64>,
    look_at_m: Point3<f64>,
    board: BoardSpec,
    pattern: PatternSpec,
) -> Bench {
    Bench {
        name: name.into(),
        camera: hobby_webcam(),
        world_from_camera: look_at(eye, look_at_m),
        look_at_m,
        board,
        pattern,
        arm: ArmBody::default(),
        servos: ServoModel::default(),
        noise: NoiseModel::default(),
        view: ViewLimits::default(),
        render: RenderSettings {
            noise_sigma: 2.0,
            defocus_sigma_px: 0.5,
            ..RenderSettings::default()
        },
        home_rad: None,
    }
}

/// The Manus bench: a webcam 0.6 m from the arm looking down at the workspace, the 8 × 6 board beside
/// the base (towards the camera), the default pattern 30 mm above the flange.
pub(super) fn manus() -> Bench {
    hobby_bench(
        "manus",
        Point3::new(0.15, -0.55, 0.45),
        Point3::new(0.15, -0.05, 0.08),
        hobby_board(PoseMmDeg {
            xyz_mm: [60.0, -120.0, 0.0],
            rpy_deg: [180.0, 0.0, 0.0],
        }),
        PatternSpec::default(),
    )
}

/// Lowest tool height the SO-101 bench plans for, metres: a straight joint move between two poses near
/// the table can take the gripper tip centimetres lower than either end, and the safety layer keeps it
/// 2 cm above the table.
pub const SO101_MIN_TOOL_HEIGHT_M: f64 = 0.06;

/// The SO-101's rest pose on its bench, degrees: the upper arm raised and the wrist folded (the tip
/// 0.11 m in front of the base and 0.27 m above the table). From here a straight joint move reaches nearly every
/// pose the camera sees without the tip coming near the table; from the middle of the joint ranges
/// (the arm stretched out level) many would sweep the tip through the table.
pub const SO101_HOME_DEG: [f64; 5] = [0.0, -90.0, 0.0, 90.0, 0.0];

/// The SO-101's gripper frame (`gripper_frame_link`) in its flange (`gripper_link`) frame, mm: the
/// built-in model's tool point.
pub const SO101_TIP_IN_FLANGE_MM: [f64; 3] = [-7.9, -0.218121, -98.1274];

/// The SO-101 bench. The arm works in front of its base (+x, reach about 0.4 m): the webcam stands
/// to its right (−y) at table height plus 0.45 m, aimed at the middle of the workspace; the 8 × 6
/// board lies on the table in front of the base on the camera's side; the default pattern is mounted
/// on the gripper tip, its plate across the gripper's axis and its spheres pointing away from the
/// gripper, and the tool point is the gripper frame (the model's tool point). The arm rests at
/// [`SO101_HOME_DEG`]; poses are planned with the tool at least [`SO101_MIN_TOOL_HEIGHT_M`] high.
pub(super) fn so101() -> Bench {
    let [x, y, z] = SO101_TIP_IN_FLANGE_MM;
    let pattern = PatternSpec {
        flange_from_pattern: PoseMmDeg {
            xyz_mm: [x, y, z],
            rpy_deg: [0.0, 180.0, 0.0],
        },
        tool_point_in_flange_mm: SO101_TIP_IN_FLANGE_MM,
        ..PatternSpec::default()
    };
    let mut bench = hobby_bench(
        "so101",
        Point3::new(0.20, -0.60, 0.45),
        Point3::new(0.20, 0.0, 0.10),
        hobby_board(PoseMmDeg {
            xyz_mm: [100.0, -120.0, 0.0],
            rpy_deg: [180.0, 0.0, 0.0],
        }),
        pattern,
    );
    bench.view.min_tool_height_m = SO101_MIN_TOOL_HEIGHT_M;
    bench.home_rad = Some(SO101_HOME_DEG.iter().map(|d| d.to_radians()).collect());
    bench
}
