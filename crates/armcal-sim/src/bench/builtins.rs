//! The built-in benches, one per built-in arm (`manus`, `so101`, `ur5`) (chosen by the model's name, [`Bench::for_model`]): the
//! camera placed to see the arm's workspace, the table board in front of the base, the sphere pattern
//! mounted on the arm's tip. Each is also what a user's own bench file for that arm starts from
//! (`Bench::builtin(name)?.to_toml()`).

use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::pattern::{PatternSpec, PoseMmDeg};
use nalgebra::Point3;

use super::{ArmBody, Bench, GraspSetup, GripperAxis, NoiseModel, ServoModel, ViewLimits, look_at};
use crate::render::RenderSettings;

/// The 8 × 6 ChArUco board of 30 mm squares both hobby benches print, placed by `base_from_board`.
fn hobby_board(base_from_board: PoseMmDeg) -> BoardSpec {
    board_8x6(0.03, 0.022, base_from_board)
}

/// An 8 × 6 ChArUco board (DICT_4X4_50) of `square_m` squares and `marker_m` markers.
fn board_8x6(square_m: f64, marker_m: f64, base_from_board: PoseMmDeg) -> BoardSpec {
    BoardSpec {
        squares_x: 8,
        squares_y: 6,
        square_length_m: square_m,
        marker_length_m: marker_m,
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
        grasp: GraspSetup::default(),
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

/// Where the SO-101 bench's board lies, mm in the base frame: the corner of its first square (the
/// board's x along the base's x, its y towards the camera, −y). The 240 × 180 mm board then spans
/// x 100…340 mm and y −40…−220 mm, wholly inside the webcam's image with every square a few pixels
/// clear of its lower edge. At y = −120 mm, as before, two of its five rows of corners lay below the
/// image: only 21 of its 35 corners were seen, all near one edge where the distortion is largest, and
/// the board pose W (the same board in every frame) came out biased, moving every measurement of a
/// session alike by about 0.12 mm at the tool (0.01 mm with the whole board seen), which the
/// calibration takes into the base and so into its error against the truth (over 8 seeds at 40
/// rendered poses: 0.29 mm before, 0.24 mm after).
pub const SO101_BOARD_CORNER_MM: [f64; 3] = [100.0, -40.0, 0.0];

/// The SO-101 bench. The arm works in front of its base (+x, reach about 0.4 m): the webcam stands
/// to its right (−y) at table height plus 0.45 m, aimed at the middle of the workspace; the 8 × 6
/// board lies on the table in front of the base on the camera's side, wholly in the image
/// ([`SO101_BOARD_CORNER_MM`]); the default pattern is mounted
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
            xyz_mm: SO101_BOARD_CORNER_MM,
            rpy_deg: [180.0, 0.0, 0.0],
        }),
        pattern,
    );
    bench.view.min_tool_height_m = SO101_MIN_TOOL_HEIGHT_M;
    bench.home_rad = Some(radians(&SO101_HOME_DEG));
    bench.grasp = GraspSetup {
        places_radius_m: SO101_PLACES_RADIUS_M,
        places_half_angle_rad: 60f64.to_radians(),
        gripper_axis: GripperAxis::MinusZ,
        park_rad: Some(radians(&SO101_PARK_DEG)),
    };
    bench
}

/// Degrees to radians.
fn radians(deg: &[f64]) -> Vec<f64> {
    deg.iter().map(|d| d.to_radians()).collect()
}

/// The SO-101's cube places, metres from the base's z axis: it grasps pointing straight down out to
/// about 0.30 m (the gripper tip 0.1 m below the wrist); nearer than 0.14 m the wrist meets the base.
pub const SO101_PLACES_RADIUS_M: (f64, f64) = (0.14, 0.26);

/// Where the SO-101 waits while the camera looks for the cube, degrees: the rest pose turned 100° to
/// the left (+y; the URDF's pan turns the other way), away from the camera (which stands to the right)
/// and out of the places' sector in front.
pub const SO101_PARK_DEG: [f64; 5] = [-100.0, -90.0, 0.0, 90.0, 0.0];

/// The UR5's rest pose on its bench, degrees: turned to face +x (the workspace in front of the
/// camera), the upper arm up, the forearm level, the tool flange pointing down 0.40 m above the table
/// and 0.49 m in front of the base.
pub const UR5_HOME_DEG: [f64; 6] = [180.0, -90.0, 90.0, -90.0, -90.0, 0.0];

/// Where the UR5 waits while the camera looks for the cube, degrees: the rest pose turned half a turn,
/// behind the base as the camera sees it.
pub const UR5_PARK_DEG: [f64; 6] = [0.0, -90.0, 90.0, -90.0, -90.0, 0.0];

/// Lowest tool height the UR5 bench plans for, metres: its straight joint moves are long (0.85 m
/// reach), so the margin for the tool dipping between two poses is larger than the hobby arms'; the
/// planner keeps every joint origin this high, so it must stay below the shoulder's 0.089 m.
pub const UR5_MIN_TOOL_HEIGHT_M: f64 = 0.08;

/// The UR5's tool point in its flange frame, mm: the built-in model's (a 31 mm mount on `tool0`).
pub const UR5_TOOL_IN_FLANGE_MM: [f64; 3] = [0.0, 0.0, 31.0];

/// Height of the UR5's pattern plate above its tool flange, mm: an 80 mm stand-off keeps the spheres
/// clear of the wrist (drawn 35 mm thick) as the camera sees them.
const UR5_PATTERN_ON_FLANGE_MM: f64 = 80.0;

/// The UR5 bench, everything scaled to an arm of 0.85 m reach. A 1280 × 960 camera with twice the
/// hobby webcam's focal length (the same field of view) 1.45 m from the workspace in front of the base
/// (+x), so a millimetre there covers about as many pixels as on the hobby benches at 0.6 m; an 8 × 6
/// board of 60 mm squares (480 × 360 mm) on the table between the camera and the arm; the pattern
/// spread twice as wide with 30 mm spheres, 80 mm above the tool flange, its tool point the model's;
/// links drawn 35 mm thick; servos of an industrial arm (0.005° dead band, 19-bit encoders). The arm rests at
/// [`UR5_HOME_DEG`].
pub(super) fn ur5() -> Bench {
    let base = PatternSpec::default();
    let pattern = PatternSpec {
        sphere_diameter_mm: 1.5 * base.sphere_diameter_mm,
        centres_mm: base.centres_mm.iter().map(|c| c.map(|v| 2.0 * v)).collect(),
        flange_from_pattern: PoseMmDeg {
            xyz_mm: [0.0, 0.0, UR5_PATTERN_ON_FLANGE_MM],
            rpy_deg: [0.0, 0.0, 0.0],
        },
        tool_point_in_flange_mm: UR5_TOOL_IN_FLANGE_MM,
        ..base
    };
    let webcam = hobby_webcam();
    let camera = CameraModel {
        width_px: 2 * webcam.width_px,
        height_px: 2 * webcam.height_px,
        fx: 2.0 * webcam.fx,
        fy: 2.0 * webcam.fy,
        cx: 2.0 * webcam.cx + 0.5,
        cy: 2.0 * webcam.cy + 0.5,
        dist: webcam.dist,
    };
    let look_at_m = Point3::new(0.45, -0.15, 0.05);
    let mut bench = hobby_bench(
        "ur5",
        Point3::new(0.45, -1.30, 1.10),
        look_at_m,
        board_8x6(
            0.06,
            0.044,
            PoseMmDeg {
                xyz_mm: [210.0, -350.0, 0.0],
                rpy_deg: [180.0, 0.0, 0.0],
            },
        ),
        pattern,
    );
    bench.camera = camera;
    bench.arm.link_radius_m = 0.035;
    bench.servos = ServoModel {
        deadband_rad: 0.005f64.to_radians(),
        encoder_resolution_rad: std::f64::consts::TAU / 524_288.0,
        move_failure_probability: 0.0,
        max_speed_rad_s: 1.0,
        ..ServoModel::default()
    };
    bench.view = ViewLimits {
        half_angle_rad: 30f64.to_radians(),
        max_range_m: 2.5,
        min_tool_height_m: UR5_MIN_TOOL_HEIGHT_M,
    };
    bench.home_rad = Some(radians(&UR5_HOME_DEG));
    bench.grasp = GraspSetup {
        places_radius_m: (0.35, 0.65),
        places_half_angle_rad: 45f64.to_radians(),
        gripper_axis: GripperAxis::PlusZ,
        park_rad: Some(radians(&UR5_PARK_DEG)),
    };
    bench
}
