//! Integration tests of the vision core: PnP round trips, board rendering → detection → pose.

use armcal_vision::board::{
    BoardDetection, BoardSpec, MIN_BOARD_CORNERS, board_intensity_at, board_pose_from_corners,
    board_svg, detect_board, detect_corners, render_board,
};
use armcal_vision::pnp::{p3p, solve_pnp};
use armcal_vision::{CameraModel, VisionError};
use image::GrayImage;
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::path::{Path, PathBuf};

mod board;
mod camcal;
mod photos;
mod pnp;
mod ros_yaml;
mod sheet;

type TestResult = Result<(), Box<dyn std::error::Error>>;

fn camera() -> CameraModel {
    let mut cam = CameraModel::manus_default();
    cam.dist = [-0.12, 0.05, 0.001, -0.0008, -0.01];
    cam
}

fn random_pose(rng: &mut ChaCha8Rng, max_angle: f64) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let angle = rng.random_range(0.0..max_angle);
    let yaw = UnitQuaternion::from_scaled_axis(Vector3::z() * rng.random_range(-3.0..3.0));
    let rot = UnitQuaternion::from_scaled_axis(axis.normalize() * angle) * yaw;
    let t = Vector3::new(
        rng.random_range(-0.08..0.08),
        rng.random_range(-0.06..0.06),
        rng.random_range(0.4..0.9),
    );
    Isometry3::from_parts(Translation3::from(t), rot)
}

fn object(rng: &mut ChaCha8Rng, n: usize, planar: bool) -> Vec<Point3<f64>> {
    (0..n)
        .map(|_| {
            let z = if planar {
                0.0
            } else {
                rng.random_range(-0.08..0.08)
            };
            Point3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), z)
        })
        .collect()
}

fn project_all(
    cam: &CameraModel,
    pose: &Isometry3<f64>,
    pts: &[Point3<f64>],
    noise_px: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Point2<f64>>, Box<dyn std::error::Error>> {
    let normal = Normal::new(0.0, noise_px.max(1e-300))?;
    pts.iter()
        .map(|p| {
            let uv = cam.project(&(pose * p)).ok_or("test point behind camera")?;
            let (dx, dy) = if noise_px > 0.0 {
                (normal.sample(rng), normal.sample(rng))
            } else {
                (0.0, 0.0)
            };
            Ok(Point2::new(uv.x + dx, uv.y + dy))
        })
        .collect()
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

const SMALL: &str = "squares_x = 7\nsquares_y = 5\nsquare_length_m = 0.03\nmarker_length_m = 0.022\n\
    dictionary = \"DICT_4X4_50\"\n[base_from_board]\nxyz_mm = [150.0, -100.0, 5.0]\nrpy_deg = [180.0, 0.0, 90.0]\n";

fn small() -> Result<BoardSpec, VisionError> {
    BoardSpec::from_toml_str(SMALL, &PathBuf::from("small.toml"))
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}
