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
    let (mut sum_d2, mut sum_dt2, mut sum_dw2, trials) = (0.0, 0.0, 0.0, 300);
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
        sum_dt2 += dt.norm_squared();
        sum_dw2 += dw.norm_squared();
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
    eprintln!(
        "PnP, 30 points, {noise_px} px noise: rms translation error {:.3} mm, rotation {:.4} deg, mean Mahalanobis² {mean_d2:.2}",
        (sum_dt2 / f64::from(trials)).sqrt() * 1e3,
        (sum_dw2 / f64::from(trials)).sqrt().to_degrees()
    );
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
    eprintln!(
        "rendered board: {} corners, PnP rms {:.3} px, translation error {:.3} mm",
        pose.n_corners,
        pose.rms_px,
        dt * 1e3
    );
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

fn synthetic_views(
    cam: &CameraModel,
    n_views: usize,
    noise_px: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<armcal_vision::camcal::CalibrationView>, Box<dyn std::error::Error>> {
    let grid: Vec<Point3<f64>> = (0..9)
        .flat_map(|j| (0..12).map(move |i| Point3::new(i as f64 * 0.02, j as f64 * 0.02, 0.0)))
        .collect();
    let centre = Vector3::new(0.11, 0.08, 0.0);
    let mut views = Vec::new();
    while views.len() < n_views {
        let tilt = UnitQuaternion::from_euler_angles(
            rng.random_range(-0.6..0.6),
            rng.random_range(-0.6..0.6),
            rng.random_range(-3.0..3.0),
        );
        let t = Vector3::new(
            rng.random_range(-0.08..0.08),
            rng.random_range(-0.06..0.06),
            rng.random_range(0.45..0.8),
        );
        // Rotate the board about its centre, then place the centre at t.
        let pose = Isometry3::from_parts(Translation3::from(t - tilt * centre), tilt);
        let px = project_all(cam, &pose, &grid, noise_px, rng)?;
        if px.iter().all(|p| cam.contains(p, 0.0)) {
            views.push(armcal_vision::camcal::CalibrationView {
                object_points: grid.clone(),
                image_px: px,
            });
        }
    }
    Ok(views)
}

#[test]
fn camcal_recovers_a_known_camera_from_synthetic_views() -> TestResult {
    use armcal_vision::camcal::{CamcalOptions, calibrate_camera};
    let mut truth = CameraModel::pinhole(1280, 1024, 1510.0, 1495.0, 652.0, 498.0);
    truth.dist = [-0.21, 0.12, 0.0012, -0.0007, -0.03];
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // 0.05 px: the corner RMS measured on the rendered board with the saddle-point refiner.
    let views = synthetic_views(&truth, 25, 0.05, &mut rng)?;
    let cal = calibrate_camera(&views, 1280, 1024, &CamcalOptions::default())?;
    let c = &cal.camera;
    let pairs = [
        (c.fx, truth.fx),
        (c.fy, truth.fy),
        (c.cx, truth.cx),
        (c.cy, truth.cy),
    ];
    for (k, (got, want)) in pairs.into_iter().enumerate() {
        let (err, sigma) = (got - want, cal.intrinsics_std[k]);
        assert!(
            err.abs() < 0.5,
            "param {k}: {got} vs {want} (start {:?})",
            cal.initial_fx_fy_cx_cy
        );
        assert!(
            err.abs() < 3.0 * sigma,
            "param {k}: error {err} > 3σ = {}",
            3.0 * sigma
        );
    }
    assert!(cal.used.iter().all(|u| *u));
    assert!(
        (cal.rms_px - 0.05 * 2f64.sqrt()).abs() < 0.015,
        "rms {}",
        cal.rms_px
    );
    // The model over the image area the views cover, not the coefficients: pixel → normalised ray.
    let mut worst = 0.0_f64;
    for px in views.iter().flat_map(|v| v.image_px.iter()) {
        let (a, b) = (truth.pixel_to_normalized(px), c.pixel_to_normalized(px));
        worst = worst.max((a - b).norm() * truth.fx);
    }
    assert!(worst < 1.0, "undistortion differs by {worst} px");
    assert!(
        cal.intrinsics_std[0] > 0.0 && cal.intrinsics_std[0] < 0.5,
        "σ(fx) {}",
        cal.intrinsics_std[0]
    );
    // Too few views is an error, not a guess.
    assert!(calibrate_camera(&views[..2], 1280, 1024, &CamcalOptions::default()).is_err());
    Ok(())
}

fn photo_board() -> BoardSpec {
    BoardSpec {
        squares_x: 20,
        squares_y: 20,
        square_length_m: 0.004,
        marker_length_m: 0.0032,
        dictionary: "DICT_4X4_1000".into(),
        legacy: false,
        base_from_board: Isometry3::identity(),
    }
}

fn read_json(name: &str) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    Ok(serde_json::from_str(&std::fs::read_to_string(fixture(
        name,
    ))?)?)
}

/// OpenCV's corners of one photo: id → pixel.
fn opencv_corners(
    json: &serde_json::Value,
    image: &str,
) -> Result<std::collections::HashMap<u32, Point2<f64>>, Box<dyn std::error::Error>> {
    let views = json["views"].as_array().ok_or("views")?;
    let view = views
        .iter()
        .find(|v| v["image"] == image)
        .ok_or("image not in fixture")?;
    let ids = view["ids"].as_array().ok_or("ids")?;
    let px = view["corners_px"].as_array().ok_or("corners_px")?;
    let mut out = std::collections::HashMap::new();
    for (id, p) in ids.iter().zip(px) {
        let id = u32::try_from(id.as_u64().ok_or("id")?)?;
        out.insert(
            id,
            Point2::new(p[0].as_f64().ok_or("x")?, p[1].as_f64().ok_or("y")?),
        );
    }
    Ok(out)
}

/// Mean offset, RMS difference and count of the corners both detectors found.
fn compare_corners(
    ours: &armcal_vision::board::BoardCorners,
    theirs: &std::collections::HashMap<u32, Point2<f64>>,
) -> (nalgebra::Vector2<f64>, f64, usize) {
    let diffs: Vec<nalgebra::Vector2<f64>> = ours
        .ids
        .iter()
        .zip(&ours.image_px)
        .filter_map(|(id, p)| theirs.get(id).map(|q| p - q))
        .collect();
    let n = diffs.len().max(1) as f64;
    let mean = diffs.iter().sum::<nalgebra::Vector2<f64>>() / n;
    let rms = (diffs.iter().map(|d| d.norm_squared()).sum::<f64>() / n).sqrt();
    (mean, rms, diffs.len())
}

#[test]
fn photo_corners_agree_with_opencv() -> TestResult {
    use armcal_vision::board::{CornerRefiner, detect_corners_with};
    let json = read_json("opencv/charuco_corners.json")?;
    let spec = photo_board();
    for image in ["cal01.jpg", "cal12.jpg"] {
        let gray = image::open(fixture(&format!("photos/{image}")))?.to_luma8();
        let theirs = opencv_corners(&json, image)?;
        for refiner in [CornerRefiner::SaddlePoint, CornerRefiner::CenterOfMass] {
            let ours = detect_corners_with(&spec, &gray, refiner)?
                .map_err(|r| format!("{image}: {r:?}"))?;
            let (mean, rms, common) = compare_corners(&ours, &theirs);
            eprintln!(
                "{image} {refiner:?}: ours {} opencv {} common {common}, mean offset ({:+.3}, {:+.3}) px, rms diff {rms:.3} px",
                ours.ids.len(),
                theirs.len(),
                mean.x,
                mean.y
            );
            assert!(
                common * 10 >= theirs.len() * 8,
                "{image}: only {common} of OpenCV's {} corners",
                theirs.len()
            );
            assert!(
                mean.norm() < 0.15,
                "{image} {refiner:?}: systematic offset {mean:?} (pixel convention)"
            );
            assert!(rms < 0.5, "{image} {refiner:?}: rms difference {rms} px");
        }
    }
    Ok(())
}

fn views_from_opencv(
    json: &serde_json::Value,
    spec: &BoardSpec,
) -> Result<(Vec<String>, Vec<armcal_vision::camcal::CalibrationView>), Box<dyn std::error::Error>>
{
    let mut names = Vec::new();
    let mut views = Vec::new();
    for v in json["views"].as_array().ok_or("views")? {
        let image = v["image"].as_str().ok_or("image")?;
        let corners = opencv_corners(json, image)?;
        let mut ids: Vec<u32> = corners.keys().copied().collect();
        ids.sort_unstable();
        let object_points = ids
            .iter()
            .map(|id| spec.corner_position(*id).ok_or("id"))
            .collect::<Result<_, _>>()?;
        let image_px = ids.iter().map(|id| corners[id]).collect();
        names.push(image.to_string());
        views.push(armcal_vision::camcal::CalibrationView {
            object_points,
            image_px,
        });
    }
    Ok((names, views))
}

#[test]
fn camcal_on_opencv_corners_matches_cv_calibrate_camera() -> TestResult {
    use armcal_vision::camcal::{CamcalOptions, calibrate_camera};
    let corners = read_json("opencv/charuco_corners.json")?;
    let reference = read_json("opencv/charuco_calibration.json")?;
    let (names, views) = views_from_opencv(&corners, &photo_board())?;
    let options = CamcalOptions {
        reject_outlier_views: false,
        reject_outlier_points: false,
        ..CamcalOptions::default()
    };
    let cal = calibrate_camera(&views, 1280, 1024, &options)?;
    let cv = &reference["calibrations"]["k1k2p1p2k3"];
    let num = |k: &str| cv[k].as_f64().ok_or(format!("fixture: {k}"));
    let used: Vec<&String> = names
        .iter()
        .zip(&cal.used)
        .filter(|(_, u)| **u)
        .map(|(n, _)| n)
        .collect();
    let cv_views: Vec<&str> = reference["views"]
        .as_array()
        .ok_or("views")?
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert_eq!(used, cv_views, "the same views must be used as by OpenCV");
    let c = &cal.camera;
    eprintln!(
        "ours: rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2} dist {:?}\nopencv: rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2}",
        cal.rms_px,
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.dist,
        num("rms_px")?,
        num("fx")?,
        num("fy")?,
        num("cx")?,
        num("cy")?
    );
    assert!(
        (cal.rms_px - num("rms_px")?).abs() < 0.005 * num("rms_px")?,
        "rms {} vs OpenCV {}",
        cal.rms_px,
        num("rms_px")?
    );
    // The two models over the image: normalised rays of a pixel grid, in pixels (× fx).
    let grid = reference["grid_px"].as_array().ok_or("grid_px")?;
    let und = cv["undistorted_normalized"]
        .as_array()
        .ok_or("undistorted_normalized")?;
    let mut worst = 0.0_f64;
    for (g, u) in grid.iter().zip(und) {
        let px = Point2::new(g[0].as_f64().ok_or("g")?, g[1].as_f64().ok_or("g")?);
        let theirs = Point2::new(u[0].as_f64().ok_or("u")?, u[1].as_f64().ok_or("u")?);
        worst = worst.max((c.pixel_to_normalized(&px) - theirs).norm() * c.fx);
    }
    eprintln!("undistortion over the image: worst difference {worst:.3} px");
    assert!(
        worst < 1.0,
        "undistortion differs from OpenCV's by {worst} px"
    );
    for (k, key) in ["fx", "fy", "cx", "cy"].iter().enumerate() {
        let diff = [c.fx, c.fy, c.cx, c.cy][k] - num(key)?;
        assert!(diff.abs() < 0.1, "{key}: ours − OpenCV = {diff}");
    }
    Ok(())
}

/// Largest difference (pixels, × fx) between a model's normalised rays and OpenCV's on the reference grid,
/// over all grid points and over those within `COVERED_PX` of a corner used in the calibration.
fn undistortion_difference(
    camera: &CameraModel,
    reference: &serde_json::Value,
    label: &str,
    corners: &[Point2<f64>],
) -> Result<(f64, f64), Box<dyn std::error::Error>> {
    const COVERED_PX: f64 = 40.0;
    let grid = reference["grid_px"].as_array().ok_or("grid_px")?;
    let und = reference["calibrations"][label]["undistorted_normalized"]
        .as_array()
        .ok_or("undistorted")?;
    let (mut all, mut covered) = (0.0_f64, 0.0_f64);
    for (g, u) in grid.iter().zip(und) {
        let px = Point2::new(g[0].as_f64().ok_or("g")?, g[1].as_f64().ok_or("g")?);
        let theirs = Point2::new(u[0].as_f64().ok_or("u")?, u[1].as_f64().ok_or("u")?);
        let d = (camera.pixel_to_normalized(&px) - theirs).norm() * camera.fx;
        all = all.max(d);
        if corners.iter().any(|c| (c - px).norm() < COVERED_PX) {
            covered = covered.max(d);
        }
    }
    Ok((all, covered))
}

#[test]
#[ignore = "needs the shared photos: ARMCAL_CHARUCO_PHOTOS, by default ../shared/data/charuco-photos/images from the repository root"]
fn calibrate_the_shared_photos_and_compare_with_opencv() -> TestResult {
    use armcal_vision::board::detect_corners;
    use armcal_vision::camcal::{CalibrationView, CamcalOptions, calibrate_camera};
    // Relative paths are taken from the repository root.
    let repo_root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = repo_root.join(
        std::env::var("ARMCAL_CHARUCO_PHOTOS")
            .unwrap_or_else(|_| "../shared/data/charuco-photos/images".into()),
    );
    let reference = read_json("opencv/charuco_calibration.json")?;
    let cv_corners = read_json("opencv/charuco_corners.json")?;
    let spec = photo_board();
    let mut views = Vec::new();
    for i in 1..=22 {
        let name = format!("cal{i:02}.jpg");
        let gray = image::open(PathBuf::from(&dir).join(&name))?.to_luma8();
        match detect_corners(&spec, &gray)? {
            Ok(c) => {
                let (mean, rms, common) = compare_corners(&c, &opencv_corners(&cv_corners, &name)?);
                eprintln!(
                    "{name}: {} corners, {common} shared with OpenCV: offset ({:+.3}, {:+.3}), rms diff {rms:.3} px",
                    c.ids.len(),
                    mean.x,
                    mean.y
                );
                views.push(CalibrationView {
                    object_points: c.object_points,
                    image_px: c.image_px,
                });
            }
            Err(r) => {
                eprintln!("{name}: rejected: {r:?}");
                views.push(CalibrationView {
                    object_points: vec![],
                    image_px: vec![],
                });
            }
        }
    }
    for (fix_k3, label) in [(false, "clean_k1k2p1p2k3"), (true, "clean_fix_k3")] {
        let cal = calibrate_camera(
            &views,
            1280,
            1024,
            &CamcalOptions {
                fix_k3,
                ..CamcalOptions::default()
            },
        )?;
        let c = &cal.camera;
        let used_px: Vec<Point2<f64>> = views
            .iter()
            .zip(&cal.used)
            .filter(|(_, u)| **u)
            .flat_map(|(v, _)| v.image_px.clone())
            .collect();
        let (all, covered) = undistortion_difference(c, &reference, label, &used_px)?;
        let cv = &reference["calibrations"][label];
        let f = |k: &str| cv[k].as_f64().unwrap_or(f64::NAN);
        let per_view: Vec<String> = cal
            .per_view_rms_px
            .iter()
            .map(|r| r.map_or("-".into(), |r| format!("{r:.2}")))
            .collect();
        eprintln!(
            "fix_k3={fix_k3}: views {}/22, rms {:.4} px, per view {per_view:?}\n  ours   fx {:.2} fy {:.2} cx {:.2} cy {:.2} dist {:.4?}\n  σ {:.3?}\n  OpenCV {label}: rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2} dist {:.4?}\n  undistortion difference: {covered:.2} px where corners were seen, {all:.2} px over the whole image",
            cal.used.iter().filter(|u| **u).count(),
            cal.rms_px,
            c.fx,
            c.fy,
            c.cx,
            c.cy,
            c.dist,
            cal.intrinsics_std,
            f("rms_px"),
            f("fx"),
            f("fy"),
            f("cx"),
            f("cy"),
            cv["dist"]
        );
        let mut theirs = c.clone();
        (theirs.fx, theirs.fy, theirs.cx, theirs.cy) = (f("fx"), f("fy"), f("cx"), f("cy"));
        for (k, d) in theirs.dist.iter_mut().enumerate() {
            *d = cv["dist"][k].as_f64().ok_or("dist")?;
        }
        let aligned = aligned_ray_difference(c, &theirs, &used_px);
        let cross = cross_reprojection_rms(&theirs, &views, &cal.used)?;
        eprintln!(
            "  after the best rotation between the two ray bundles: max {:.3} px, rms {:.3} px over the seen corners; OpenCV's model on our corners (poses refitted): rms {cross:.4} px vs ours {:.4}",
            aligned.0, aligned.1, cal.rms_px
        );
        assert!(cal.rms_px < 1.5, "rms {}", cal.rms_px);
        assert!(
            cross < cal.rms_px * 1.2,
            "OpenCV's model fits our corners much worse: {cross}"
        );
    }
    // Same experiment with only the corners OpenCV also found.
    let mut restricted = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let theirs = opencv_corners(&cv_corners, &format!("cal{:02}.jpg", i + 1))?;
        let keep: Vec<usize> = (0..v.image_px.len())
            .filter(|&k| theirs.values().any(|q| (q - v.image_px[k]).norm() < 3.0))
            .collect();
        restricted.push(CalibrationView {
            object_points: keep.iter().map(|&k| v.object_points[k]).collect(),
            image_px: keep.iter().map(|&k| v.image_px[k]).collect(),
        });
    }
    let cal = calibrate_camera(&restricted, 1280, 1024, &CamcalOptions::default())?;
    let c = &cal.camera;
    eprintln!(
        "our corners at OpenCV's ids only: views {}, rms {:.4}, fx {:.2} fy {:.2} cx {:.2} cy {:.2}",
        cal.used.iter().filter(|u| **u).count(),
        cal.rms_px,
        c.fx,
        c.fy,
        c.cx,
        c.cy
    );
    Ok(())
}

/// Max and RMS difference (pixels, × fx) of the rays of two models at the given pixels after the best rotation (Kabsch).
fn aligned_ray_difference(a: &CameraModel, b: &CameraModel, pixels: &[Point2<f64>]) -> (f64, f64) {
    let ra: Vec<Vector3<f64>> = pixels.iter().map(|p| a.unproject(p)).collect();
    let rb: Vec<Vector3<f64>> = pixels.iter().map(|p| b.unproject(p)).collect();
    let h = ra
        .iter()
        .zip(&rb)
        .fold(nalgebra::Matrix3::zeros(), |h, (x, y)| {
            h + y * x.transpose()
        });
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let mut fix = nalgebra::Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        fix[(2, 2)] = -1.0;
    }
    let r = u * fix * v_t;
    let d: Vec<f64> = ra
        .iter()
        .zip(&rb)
        .map(|(x, y)| (r * x - y).norm() * a.fx)
        .collect();
    let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len().max(1) as f64).sqrt();
    (d.iter().copied().fold(0.0, f64::max), rms)
}

/// RMS reprojection error of `camera` on the used views, each pose refitted by PnP.
fn cross_reprojection_rms(
    camera: &CameraModel,
    views: &[armcal_vision::camcal::CalibrationView],
    used: &[bool],
) -> Result<f64, Box<dyn std::error::Error>> {
    let (mut sq, mut n) = (0.0, 0);
    for (v, _) in views.iter().zip(used).filter(|(_, u)| **u) {
        let sol = solve_pnp(camera, &v.object_points, &v.image_px, None)?;
        sq += sol.rms_px * sol.rms_px * v.image_px.len() as f64;
        n += v.image_px.len();
    }
    Ok((sq / n.max(1) as f64).sqrt())
}

#[test]
fn board_layout_matches_opencv_generate_image() -> TestResult {
    // cv2.aruco.CharucoBoard(...).generateImage at 40 px per square, no margin (tools/opencv/charuco_reference.py).
    for (file, squares_y, legacy) in [
        ("board_7x5_4x4_50.png", 5, false),
        ("board_7x6_legacy.png", 6, true),
    ] {
        let spec = BoardSpec {
            squares_y,
            legacy,
            ..small()?
        };
        let layout = spec.layout()?;
        let img = image::open(fixture(&format!("opencv/{file}")))?.to_luma8();
        assert_eq!((img.width(), img.height()), (7 * 40, squares_y * 40));
        let px_m = spec.square_length_m / 40.0;
        let (mut interior, mut mismatches) = (0, 0);
        for v in 1..img.height() - 1 {
            for u in 1..img.width() - 1 {
                let value = img.get_pixel(u, v).0[0];
                // Pixels on an edge are rasterisation choices; compare the ones inside a uniform 3×3 patch.
                let uniform = (0..3)
                    .all(|dv| (0..3).all(|du| img.get_pixel(u + du - 1, v + dv - 1).0[0] == value));
                if !uniform {
                    continue;
                }
                interior += 1;
                let p = Point2::new((f64::from(u) + 0.5) * px_m, (f64::from(v) + 0.5) * px_m);
                let ours = layout.intensity_at(p).ok_or("inside the board")?;
                if (ours > 0.5) != (value > 127) {
                    mismatches += 1;
                }
            }
        }
        assert!(interior > 40_000, "{file}: only {interior} interior pixels");
        assert_eq!(
            mismatches, 0,
            "{file}: {mismatches} of {interior} interior pixels differ from OpenCV"
        );
    }
    Ok(())
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// PnP round trip over poses, point counts and planarity (distortion on, no noise).
    #[test]
    fn pnp_round_trip_property(
        rx in -1.0..1.0_f64, ry in -1.0..1.0_f64, rz in -3.1..3.1_f64,
        tx in -0.08..0.08_f64, ty in -0.06..0.06_f64, tz in 0.4..0.9_f64,
        n in 4_usize..20, planar: bool, seed: u64,
    ) {
        let cam = camera();
        let truth = Isometry3::from_parts(Translation3::new(tx, ty, tz), UnitQuaternion::from_euler_angles(rx, ry, rz));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pts = object(&mut rng, n, planar);
        let px = project_all(&cam, &truth, &pts, 0.0, &mut rng).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
        let sol = solve_pnp(&cam, &pts, &px, None).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
        let (dt, dr) = pose_error(&sol.camera_from_object, &truth);
        proptest::prop_assert!(dt < 1e-7 && dr < 1e-7, "dt {dt:e} dr {dr:e}");
    }
}

#[test]
fn a_wrong_corner_is_dropped_before_the_board_pose() -> TestResult {
    let spec = small()?;
    let camera = CameraModel::manus_default();
    let truth = Isometry3::from_parts(
        Translation3::new(-0.1, -0.06, 0.45),
        UnitQuaternion::from_euler_angles(0.35, -0.2, 0.1),
    );
    let img = render_board(&spec, &camera, &truth, 3, 1.0)?;
    let mut corners = detect_corners(&spec, &img)?.map_err(|r| format!("{r:?}"))?;
    let n = corners.ids.len();
    corners.image_px[3].x += 8.0; // e.g. the arm's edge taken for a corner
    let BoardDetection::Found(pose) = board_pose_from_corners(&spec, &camera, corners) else {
        return Err("no pose".into());
    };
    assert_eq!(
        pose.n_corners,
        n - 1,
        "the displaced corner must be dropped"
    );
    assert!(pose.rms_px < 0.15, "rms {}", pose.rms_px);
    let dt = (pose.camera_from_board.translation.vector - truth.translation.vector).norm();
    assert!(dt < 1e-3, "translation error {dt} m");
    Ok(())
}

#[test]
fn camera_from_base_covariance_matches_the_scatter() -> TestResult {
    // Noisy corners → many board poses: the Mahalanobis² of the camera_from_base error averages 6 only if the
    // PnP covariance and its propagation through board_from_base (a 0.18 m lever arm here) are right.
    use armcal_vision::board::BoardCorners;
    let spec = small()?;
    let camera = camera();
    let camera_from_board = Isometry3::from_parts(
        Translation3::new(-0.1, -0.06, 0.5),
        UnitQuaternion::from_euler_angles(0.4, -0.25, 0.3),
    );
    let truth = camera_from_board * spec.base_from_board.inverse();
    let ids: Vec<u32> = (0..24).collect();
    let object_points: Vec<Point3<f64>> = ids
        .iter()
        .map(|i| spec.corner_position(*i).ok_or("id"))
        .collect::<Result<_, _>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut sum_d2, trials) = (0.0, 300);
    for _ in 0..trials {
        let image_px = project_all(&camera, &camera_from_board, &object_points, 0.3, &mut rng)?;
        let corners = BoardCorners {
            ids: ids.clone(),
            image_px,
            object_points: object_points.clone(),
        };
        let BoardDetection::Found(pose) = board_pose_from_corners(&spec, &camera, corners) else {
            return Err("no pose".into());
        };
        let dt = pose.camera_from_base.translation.vector - truth.translation.vector;
        let dw = (pose.camera_from_base.rotation * truth.rotation.inverse()).scaled_axis();
        let e = Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z);
        let info = pose.covariance.try_inverse().ok_or("singular covariance")?;
        sum_d2 += (e.transpose() * info * e)[(0, 0)];
    }
    let mean = sum_d2 / f64::from(trials);
    assert!(
        (4.8..7.5).contains(&mean),
        "mean Mahalanobis² {mean}, expected ≈ 6"
    );
    Ok(())
}

#[test]
fn legacy_board_with_even_rows_cannot_be_detected_and_says_so() -> TestResult {
    let spec = BoardSpec {
        squares_y: 6,
        legacy: true,
        ..small()?
    };
    let img = GrayImage::from_pixel(64, 64, image::Luma([128]));
    let err = detect_corners(&spec, &img)
        .err()
        .ok_or("legacy even-row detection must be refused")?;
    assert!(
        matches!(err, VisionError::InvalidBoard { ref key, .. } if key == "legacy"),
        "{err}"
    );
    // Odd rows: the legacy layout equals the current one and is detected normally.
    let odd = BoardSpec {
        legacy: true,
        ..small()?
    };
    assert!(detect_corners(&odd, &img).is_ok());
    Ok(())
}
