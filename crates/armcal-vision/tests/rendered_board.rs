//! The board on rendered 640×480 frames (noise and lens distortion on): camera calibration from 20 views,
//! and `camera_from_base` accuracy over a spread of board poses.

use armcal_vision::CameraModel;
use armcal_vision::board::roi::board_region;
use armcal_vision::board::{
    BoardDetection, BoardSpec, CornerRefiner, MIN_BOARD_CORNERS, detect_board, detect_corners,
    detect_corners_in_whole_frame, render_board,
};
use armcal_vision::camcal::{CamcalOptions, calibrate_camera, views_from_images};
use image::GrayImage;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Intrinsics must come back within this, pixels (the acceptance).
const INTRINSICS_TOLERANCE_PX: f64 = 0.5;
/// Calibrated reprojection RMS at most this multiple of the true camera's RMS on the same corners.
const RMS_RATIO: f64 = 1.2;
/// `camera_from_base` translation and rotation error limits (the acceptance).
const W_TRANSLATION_M: f64 = 0.5e-3;
const W_ROTATION_DEG: f64 = 0.1;
/// Sensor noise of the rendered frames, grey levels.
const NOISE_SIGMA: f64 = 2.0;

fn camera() -> CameraModel {
    let mut c = CameraModel::manus_default();
    c.dist = [-0.12, 0.06, 0.0008, -0.0005, 0.0];
    c
}

fn board() -> Result<BoardSpec, armcal_vision::VisionError> {
    BoardSpec::from_toml_str(
        "squares_x = 8\nsquares_y = 6\nsquare_length_m = 0.03\nmarker_length_m = 0.022\ndictionary = \"DICT_4X4_50\"\n[base_from_board]\nxyz_mm = [60.0, -120.0, 0.0]\nrpy_deg = [180.0, 0.0, 0.0]\n",
        std::path::Path::new("test-board.toml"),
    )
}

/// A board pose in front of the camera: 0.35–0.7 m away, tilted up to ±35°, anywhere in the middle of the image.
fn pose(rng: &mut ChaCha8Rng, spec: &BoardSpec) -> Isometry3<f64> {
    let (w, h) = spec.size_m();
    let z = rng.random_range(0.35..0.7);
    let centre = Vector3::new(
        rng.random_range(-0.06..0.06),
        rng.random_range(-0.04..0.04),
        z,
    );
    let tilt = UnitQuaternion::from_euler_angles(
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.4..0.4),
    );
    // Board frame at its corner: put the board's centre at `centre`.
    let to_centre = tilt * Vector3::new(w / 2.0, h / 2.0, 0.0);
    Isometry3::from_parts(Translation3::from(centre - to_centre), tilt)
}

fn noisy(
    mut img: GrayImage,
    rng: &mut ChaCha8Rng,
) -> Result<GrayImage, Box<dyn std::error::Error>> {
    let n = Normal::new(0.0, NOISE_SIGMA)?;
    for p in img.pixels_mut() {
        p.0[0] = (f64::from(p.0[0]) + n.sample(rng))
            .round()
            .clamp(0.0, 255.0) as u8;
    }
    Ok(img)
}

fn views(
    n: usize,
    seed: u64,
) -> Result<(Vec<GrayImage>, Vec<Isometry3<f64>>), Box<dyn std::error::Error>> {
    let spec = board()?;
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut imgs, mut poses) = (Vec::new(), Vec::new());
    while imgs.len() < n {
        let p = pose(&mut rng, &spec);
        let img = render_board(&spec, &cam, &p, 3, 0.55)?;
        imgs.push(noisy(img, &mut rng)?);
        poses.push(p);
    }
    Ok((imgs, poses))
}

#[test]
fn camera_calibration_from_20_rendered_views() -> TestResult {
    let spec = board()?;
    let truth = camera();
    let (imgs, poses) = views(20, 11)?;
    let (views, _) = views_from_images(&spec, &imgs)?;
    // The rendering noise as the true camera sees it: RMS of the detected corners against their true projections.
    let (mut sq, mut n) = (0.0, 0usize);
    for (v, p) in views.iter().zip(&poses) {
        for (o, px) in v.object_points.iter().zip(&v.image_px) {
            if let Some(t) = truth.project(&(p * o)) {
                sq += (t - px).norm_squared();
                n += 1;
            }
        }
    }
    let floor = (sq / n.max(1) as f64).sqrt();
    let opts = CamcalOptions {
        fix_k3: true,
        ..CamcalOptions::default()
    };
    let cal = calibrate_camera(&views, 640, 480, &opts)?;
    let c = &cal.camera;
    let errs = [
        c.fx - truth.fx,
        c.fy - truth.fy,
        c.cx - truth.cx,
        c.cy - truth.cy,
    ];
    println!(
        "20 rendered views ({} used, {n} corners): fx {:+.3} fy {:+.3} cx {:+.3} cy {:+.3} px off; RMS {:.4} px vs {:.4} px for the true camera",
        cal.used.iter().filter(|&&u| u).count(),
        errs[0],
        errs[1],
        errs[2],
        errs[3],
        cal.rms_px,
        floor
    );
    assert!(
        errs.iter().all(|e| e.abs() <= INTRINSICS_TOLERANCE_PX),
        "{errs:?}"
    );
    assert!(cal.rms_px <= RMS_RATIO * floor, "{} vs {floor}", cal.rms_px);
    Ok(())
}

#[test]
fn camera_from_base_is_accurate_over_many_board_poses() -> TestResult {
    let spec = board()?;
    let cam = camera();
    let (imgs, poses) = views(20, 29)?;
    let base_from_board = spec.base_from_board;
    let (mut worst_t, mut worst_r, mut sq_t) = (0.0f64, 0.0f64, 0.0);
    for (img, camera_from_board) in imgs.iter().zip(&poses) {
        let BoardDetection::Found(found) = detect_board(&spec, &cam, img)? else {
            return Err("board not found in a rendered view".into());
        };
        let truth = camera_from_board * base_from_board.inverse();
        let e = truth.inverse() * found.camera_from_base;
        let t = e.translation.vector.norm();
        worst_t = worst_t.max(t);
        worst_r = worst_r.max(e.rotation.angle().to_degrees());
        sq_t += t * t;
    }
    println!(
        "camera_from_base over 20 rendered poses: translation RMS {:.3} mm, max {:.3} mm; rotation max {:.4}°",
        (sq_t / 20.0).sqrt() * 1e3,
        worst_t * 1e3,
        worst_r
    );
    assert!(worst_t <= W_TRANSLATION_M && worst_r <= W_ROTATION_DEG);
    Ok(())
}

/// Searching the board's region of the frame finds exactly the corners the whole-frame search finds,
/// on boards far and near, with bright specks (specular highlights) elsewhere in the frame.
#[test]
fn the_region_search_finds_the_same_corners_as_the_whole_frame() -> TestResult {
    let spec = board()?;
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let (mut cropped, mut compared) = (0, 0);
    for k in 0..12 {
        let mut p = pose(&mut rng, &spec);
        // Push every other board further away, so it fills only part of the frame.
        if k % 2 == 0 {
            p.translation.vector.z += 0.25;
        }
        let mut img = noisy(render_board(&spec, &cam, &p, 2, 0.55)?, &mut rng)?;
        for _ in 0..4 {
            let (cx, cy) = (rng.random_range(10..620u32), rng.random_range(10..460u32));
            for y in cy..cy + 4 {
                for x in cx..cx + 4 {
                    img.put_pixel(x, y, image::Luma([255]));
                }
            }
        }
        let whole = detect_corners_in_whole_frame(&spec, &img, CornerRefiner::default())?;
        let region = detect_corners(&spec, &img)?;
        let (Ok(whole), Ok(region)) = (whole, region) else {
            continue;
        };
        if whole.ids.len() < MIN_BOARD_CORNERS {
            continue;
        }
        compared += 1;
        if board_region(&img).is_some() {
            cropped += 1;
        }
        assert_eq!(whole.ids, region.ids, "view {k}");
        for (a, b) in whole.image_px.iter().zip(&region.image_px) {
            assert!((a - b).norm() < 1e-3, "view {k}: {a} vs {b}");
        }
    }
    println!("{compared} views compared, {cropped} searched in a region");
    assert!(
        compared >= 10 && cropped >= 5,
        "{compared} compared, {cropped} cropped"
    );
    Ok(())
}
