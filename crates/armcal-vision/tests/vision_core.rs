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
use std::path::PathBuf;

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

#[test]
fn exact_round_trip_planar_and_non_planar_with_distortion() -> TestResult {
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for trial in 0..100 {
        let planar = trial % 2 == 0;
        let truth = random_pose(&mut rng, 1.0);
        let pts = object(&mut rng, 4 + trial % 12, planar);
        let px = project_all(&cam, &truth, &pts, 0.0, &mut rng)?;
        let sol = solve_pnp(&cam, &pts, &px, None)?;
        let (dt, dr) = pose_error(&sol.camera_from_object, &truth);
        assert!(
            dt < 1e-8 && dr < 1e-8,
            "trial {trial} planar={planar}: dt={dt:e} m dr={dr:e} rad"
        );
        assert!(sol.rms_px < 1e-6, "trial {trial}: rms {}", sol.rms_px);
    }
    Ok(())
}

#[test]
fn noisy_round_trip_covariance_is_consistent() -> TestResult {
    // Mean Mahalanobis distance² of the pose error must be near 6 if the covariance is right.
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let noise_px = 0.5;
    let (mut sum_d2, trials) = (0.0, 300);
    for trial in 0..trials {
        let truth = random_pose(&mut rng, 0.8);
        let pts = object(&mut rng, 30, trial % 2 == 0);
        let px = project_all(&cam, &truth, &pts, noise_px, &mut rng)?;
        let sol = solve_pnp(&cam, &pts, &px, None)?;
        let est = &sol.camera_from_object;
        let dt = est.translation.vector - truth.translation.vector;
        let dw = (est.rotation * truth.rotation.inverse()).scaled_axis();
        let e = Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z);
        let info = sol.covariance.try_inverse().ok_or("singular covariance")?;
        sum_d2 += (e.transpose() * info * e)[(0, 0)];
        assert!(
            (sol.rms_px - noise_px * 2f64.sqrt()).abs() < 0.35,
            "rms {}",
            sol.rms_px
        );
        assert!(
            dt.norm() < 0.01,
            "trial {trial}: translation error {} m",
            dt.norm()
        );
    }
    let mean_d2 = sum_d2 / f64::from(trials);
    assert!(
        (4.5..8.0).contains(&mean_d2),
        "mean Mahalanobis² {mean_d2}, expected ≈ 6"
    );
    Ok(())
}

#[test]
fn p3p_contains_the_true_pose_and_a_fourth_point_ranks_it_first() -> TestResult {
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut max_count = 0;
    for trial in 0..200 {
        let truth = random_pose(&mut rng, 1.2);
        let pts = object(&mut rng, 4, false);
        let px = project_all(&cam, &truth, &pts, 0.0, &mut rng)?;
        let three = p3p(&cam, &pts[..3], &px[..3])?;
        max_count = max_count.max(three.len());
        assert!(three.len() <= 4);
        let found = three.iter().any(|c| {
            let (dt, dr) = pose_error(&c.camera_from_object, &truth);
            dt < 1e-6 && dr < 1e-6
        });
        let errs: Vec<(f64, f64)> = three
            .iter()
            .map(|c| pose_error(&c.camera_from_object, &truth))
            .collect();
        assert!(
            found,
            "trial {trial}: true pose not among {} candidates: {errs:?}",
            three.len()
        );
        let four = p3p(&cam, &pts, &px)?;
        let best = four.first().ok_or("no candidate")?;
        let (dt, dr) = pose_error(&best.camera_from_object, &truth);
        assert!(
            dt < 1e-6 && dr < 1e-6,
            "trial {trial}: best of four is not the truth"
        );
        assert!(best.check_error_px.is_some_and(|e| e < 1e-4));
    }
    assert!(
        max_count >= 2,
        "never more than one P3P solution: suspicious"
    );
    Ok(())
}

const SMALL: &str = "squares_x = 7\nsquares_y = 5\nsquare_length_m = 0.03\nmarker_length_m = 0.022\n\
    dictionary = \"DICT_4X4_50\"\n[base_from_board]\nxyz_mm = [150.0, -100.0, 5.0]\nrpy_deg = [180.0, 0.0, 90.0]\n";

fn small() -> Result<BoardSpec, VisionError> {
    BoardSpec::from_toml_str(SMALL, &PathBuf::from("small.toml"))
}

#[test]
fn svg_is_true_scale_and_marks_the_base() -> TestResult {
    let svg = board_svg(&small()?)?;
    assert!(svg.starts_with("<svg") && svg.contains("mm\"") && svg.contains("robot base"));
    // 7×5 board: 17 black squares + 17 marker squares.
    assert!(svg.matches("<rect").count() > 17 + 17 * 12);
    Ok(())
}

#[test]
fn rendered_board_is_detected_at_the_true_pose_even_half_hidden() -> TestResult {
    let spec = small()?;
    let camera = CameraModel::manus_default();
    let camera_from_board = Isometry3::from_parts(
        Translation3::new(-0.1, -0.06, 0.45),
        UnitQuaternion::from_euler_angles(0.35, -0.2, 0.1),
    );
    let mut img = render_board(&spec, &camera, &camera_from_board, 3, 1.0)?;
    let corners = detect_corners(&spec, &img)?.map_err(|r| format!("{r:?}"))?;
    assert!(
        corners.ids.len() >= 20,
        "found {} of 24 corners",
        corners.ids.len()
    );
    let mut bias = nalgebra::Vector2::zeros();
    let mut rms = 0.0;
    for (p, obj) in corners.image_px.iter().zip(&corners.object_points) {
        let truth = camera.project(&(camera_from_board * obj)).ok_or("behind")?;
        let e = p - truth;
        assert!(e.norm() < 0.3, "corner error {e:?}");
        rms += e.norm_squared() / corners.ids.len() as f64;
        bias += e / corners.ids.len() as f64;
    }
    assert!(
        bias.norm() < 0.05,
        "systematic offset {bias:?}: pixel convention"
    );
    assert!(rms.sqrt() < 0.15, "corner RMS {} px", rms.sqrt());
    let BoardDetection::Found(pose) = board_pose_from_corners(&spec, &camera, corners) else {
        return Err("no pose".into());
    };
    let dt =
        (pose.camera_from_board.translation.vector - camera_from_board.translation.vector).norm();
    assert!(dt < 1e-3, "translation error {dt} m");
    let expected_base = camera_from_board * spec.base_from_board.inverse();
    assert!(
        (pose.camera_from_base.translation.vector - expected_base.translation.vector).norm() < 2e-3
    );
    // An "arm" hides the right half of the image: still a pose from the rest.
    for (u, _, px) in img.enumerate_pixels_mut() {
        if u > 330 {
            px.0 = [60];
        }
    }
    match detect_board(&spec, &camera, &img)? {
        BoardDetection::Found(pose) => {
            assert!(pose.n_corners >= MIN_BOARD_CORNERS && pose.n_corners < 24)
        }
        BoardDetection::Rejected(r) => {
            return Err(format!("half-hidden board rejected: {r:?}").into());
        }
    }
    // Nothing to see: a rejection, not an error.
    let blank = GrayImage::from_pixel(640, 480, image::Luma([128]));
    assert!(matches!(
        detect_board(&spec, &camera, &blank)?,
        BoardDetection::Rejected(_)
    ));
    Ok(())
}

#[test]
fn toml_round_trip_and_errors_name_the_key() -> TestResult {
    let spec = small()?;
    assert!(
        (spec.base_from_board.translation.vector - Vector3::new(0.15, -0.1, 0.005)).norm() < 1e-12
    );
    let again = BoardSpec::from_toml_str(&spec.to_toml()?, &PathBuf::from("again.toml"))?;
    assert_eq!(again.squares_x, 7);
    assert!(
        again
            .base_from_board
            .rotation
            .angle_to(&spec.base_from_board.rotation)
            < 1e-9
    );
    let bad_dict = SMALL.replace("DICT_4X4_50", "DICT_9X9_7");
    let err = BoardSpec::from_toml_str(&bad_dict, &PathBuf::from("b.toml"))
        .err()
        .ok_or("must fail")?;
    assert!(
        err.to_string().contains("b.toml") && err.to_string().contains("dictionary"),
        "{err}"
    );
    let typo = SMALL.replace("squares_y", "squares_yy");
    let err = BoardSpec::from_toml_str(&typo, &PathBuf::from("t.toml"))
        .err()
        .ok_or("must fail")?;
    assert!(
        err.to_string().contains("t.toml") && err.to_string().contains("line"),
        "{err}"
    );
    let too_big = SMALL.replace("marker_length_m = 0.022", "marker_length_m = 0.04");
    assert!(BoardSpec::from_toml_str(&too_big, &PathBuf::from("m.toml")).is_err());
    Ok(())
}

#[test]
fn marker_ids_match_calib_targets_layout() -> TestResult {
    for (sx, sy, dict) in [
        (7, 5, "DICT_4X4_50"),
        (20, 20, "DICT_4X4_1000"),
        (5, 8, "DICT_4X4_50"),
    ] {
        let spec = BoardSpec {
            squares_x: sx,
            squares_y: sy,
            dictionary: dict.into(),
            ..small()?
        };
        let dictionary = spec.resolved_dictionary()?;
        let theirs = calib_targets::charuco::CharucoBoard::new(
            calib_targets::charuco::CharucoBoardSpec::new(sy, sx, 1.0, 0.75, dictionary),
        )?;
        assert_eq!(spec.marker_count(), theirs.marker_count());
        for j in 0..sy {
            for i in 0..sx {
                let coord = calib_targets::core::Coord::new(i as i32, j as i32);
                assert_eq!(
                    spec.marker_id_at(i, j),
                    theirs.marker_id_at(coord),
                    "square ({i},{j}) of {sx}x{sy}"
                );
            }
        }
    }
    Ok(())
}

#[test]
fn intensity_layout() -> TestResult {
    let spec = small()?;
    let s = spec.square_length_m;
    let at = |x: f64, y: f64| board_intensity_at(&spec, Point2::new(x * s, y * s));
    assert_eq!(
        at(0.5, 0.5),
        Some(0.0),
        "top-left square is black (current layout)"
    );
    assert_eq!(
        at(1.02, 0.5),
        Some(1.0),
        "white margin of the marker square"
    );
    assert_eq!(at(1.5, 0.5 - 0.35), Some(0.0), "marker border is black");
    assert_eq!(at(-0.01, 0.5), None);
    assert_eq!(at(7.01, 0.5), None);
    let legacy = BoardSpec {
        squares_y: 6,
        legacy: true,
        ..spec.clone()
    };
    assert_eq!(
        board_intensity_at(&legacy, Point2::new(0.5 * s, 0.5 * s)).map(|v| v > 0.5),
        Some(true)
    );
    assert_eq!(legacy.marker_id_at(0, 0), Some(0));
    // Marker 0 of DICT_4X4_50 decodes from the drawn bits.
    let dict = spec.resolved_dictionary()?;
    let bits = dict.marker_size();
    let cell = spec.marker_length_m / (bits + 2) as f64;
    let origin = Point2::new(
        s + 0.5 * (s - spec.marker_length_m),
        0.5 * (s - spec.marker_length_m),
    );
    let mut code = 0_u64;
    for by in 0..bits {
        for bx in 0..bits {
            let p =
                origin + nalgebra::Vector2::new((bx as f64 + 1.5) * cell, (by as f64 + 1.5) * cell);
            if board_intensity_at(&spec, p) == Some(0.0) {
                code |= 1 << (by * bits + bx);
            }
        }
    }
    assert_eq!(code, dict.codes()[0]);
    Ok(())
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

#[test]
fn intrinsics_golden_files_written_by_opencv_and_ros_layout() -> TestResult {
    use armcal_vision::intrinsics::load_intrinsics;
    let expected: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fixture(
        "intrinsics/expected.json",
    ))?)?;
    let num = |k: &str| expected[k].as_f64().ok_or(format!("expected.json: {k}"));
    let files = [
        "opencv_snake.yml",
        "opencv_camel.yml",
        "opencv_snake.xml",
        "opencv_camel.xml",
        "ros_camera_info.yaml",
        "manus.yml",
    ];
    for name in files {
        let default_size = (name == "manus.yml").then_some((640, 480));
        let cam = load_intrinsics(&fixture(&format!("intrinsics/{name}")), default_size)?;
        assert_eq!((cam.width_px, cam.height_px), (640, 480), "{name}");
        for (got, key) in [
            (cam.fx, "fx"),
            (cam.fy, "fy"),
            (cam.cx, "cx"),
            (cam.cy, "cy"),
        ] {
            assert_eq!(got, num(key)?, "{name}: {key}");
        }
        for (i, got) in cam.dist.iter().enumerate() {
            assert_eq!(
                Some(*got),
                expected["dist"][i].as_f64(),
                "{name}: dist[{i}]"
            );
        }
    }
    let manus = fixture("intrinsics/manus.yml");
    let err = load_intrinsics(&manus, None)
        .err()
        .ok_or("manus.yml has no size")?;
    assert!(
        err.to_string().contains("manus.yml") && err.to_string().contains("image_width"),
        "{err}"
    );
    Ok(())
}
