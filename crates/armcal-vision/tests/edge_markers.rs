//! Markers along the board's edge on frames rendered as the SO-101 bench's webcam sees a hand-held
//! board (the views of the SO-101 walkthrough): how many of the corners whose two markers are fully
//! in the image the `BothMarkers` rule keeps. Before the outer squares' markers were read there,
//! it kept 108 of 360 (7x5 board) and 141 of 525 (default board); with them 314 and 329. The rest
//! are corners calib-targets does not label, or markers its cell decoder does not read, on the
//! steeply tilted views.

use armcal_vision::CameraModel;
use armcal_vision::board::{
    BoardSpec, CornerOptions, CornerRefiner, CornerRule, DEFAULT_BOARD_TOML, detect_corners,
    detect_corners_in_whole_frame, detect_corners_opts, render_board,
};
use image::GrayImage;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Views rendered (as the walkthrough).
const VIEWS: usize = 15;
/// Grey around the board.
const BACKGROUND: f64 = 0.55;
/// A marker counts as visible when its corners are at least this far inside the image, pixels.
const VISIBLE_MARGIN_PX: f64 = 2.0;

/// The SO-101 bench's webcam.
fn webcam() -> Result<CameraModel, armcal_sim::SimError> {
    Ok(armcal_sim::Bench::builtin("so101")?.camera)
}

/// View `k`'s board pose: 0.45–0.65 m away, tilted up to about 30° each way, spread over the image.
fn pose(k: usize, spec: &BoardSpec) -> Isometry3<f64> {
    let (w, h) = spec.size_m();
    let t = k as f64;
    let z = 0.45 + 0.1 * (k % 3) as f64;
    let centre = Vector3::new(0.07 * (1.3 * t).sin(), 0.045 * (0.9 * t + 1.0).cos(), z);
    let tilt = UnitQuaternion::from_euler_angles(
        0.5 * (0.7 * t + 0.3).sin(),
        0.5 * (1.1 * t).cos(),
        0.25 * (0.5 * t).sin(),
    );
    let to_centre = tilt * Vector3::new(w / 2.0, h / 2.0, 0.0);
    Isometry3::from_parts(Translation3::from(centre - to_centre), tilt)
}

fn board_7x5() -> Result<BoardSpec, armcal_vision::VisionError> {
    BoardSpec::from_toml_str(
        "squares_x = 7\nsquares_y = 5\nsquare_length_m = 0.03\nmarker_length_m = 0.022\ndictionary = \"DICT_4X4_50\"\n[base_from_board]\nxyz_mm = [0.0, 0.0, 0.0]\nrpy_deg = [180.0, 0.0, 0.0]\n",
        std::path::Path::new("7x5.toml"),
    )
}

fn default_board() -> Result<BoardSpec, armcal_vision::VisionError> {
    BoardSpec::from_toml_str(DEFAULT_BOARD_TOML, std::path::Path::new("default.toml"))
}

/// Whether marker square `(i, j)` projects fully inside the image.
fn marker_visible(
    spec: &BoardSpec,
    cam: &CameraModel,
    pose: &Isometry3<f64>,
    i: u32,
    j: u32,
) -> bool {
    let s = spec.square_length_m;
    let m = spec.marker_length_m;
    let gap = 0.5 * (s - m);
    let (x0, y0) = (f64::from(i) * s + gap, f64::from(j) * s + gap);
    [(0.0, 0.0), (m, 0.0), (0.0, m), (m, m)]
        .iter()
        .all(|(dx, dy)| {
            cam.project(&(pose * Point3::new(x0 + dx, y0 + dy, 0.0)))
                .is_some_and(|p| cam.contains(&p, VISIBLE_MARGIN_PX))
        })
}

/// Corner ids whose two touching markers are fully visible.
fn expected_corners(spec: &BoardSpec, cam: &CameraModel, pose: &Isometry3<f64>) -> Vec<u32> {
    let inner_x = spec.squares_x - 1;
    (0..inner_x * (spec.squares_y - 1))
        .filter(|id| {
            let (i, j) = (id % inner_x, id / inner_x);
            [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
                .into_iter()
                .filter(|&(x, y)| spec.marker_id_at(x, y).is_some())
                .all(|(x, y)| marker_visible(spec, cam, pose, x, y))
        })
        .collect()
}

struct Counts {
    found: usize,
    expected: usize,
    kept: usize,
    missing: usize,
}

fn count(spec: &BoardSpec, label: &str) -> Result<Counts, Box<dyn std::error::Error>> {
    let cam = webcam()?;
    let mut c = Counts {
        found: 0,
        expected: 0,
        kept: 0,
        missing: 0,
    };
    for k in 0..VIEWS {
        let p = pose(k, spec);
        let img: GrayImage = render_board(spec, &cam, &p, 2, BACKGROUND)?;
        if let Ok(dir) = std::env::var("ARMCAL_SAVE_EDGE_FRAMES") {
            img.save(format!("{dir}/{label}_{k:02}.png"))?;
        }
        let expected = expected_corners(spec, &cam, &p);
        let opts = CornerOptions {
            rule: CornerRule::BothMarkers,
            ..CornerOptions::default()
        };
        let all = CornerOptions {
            rule: CornerRule::AllLabelled,
            ..CornerOptions::default()
        };
        let kept = match detect_corners_opts(spec, &img, opts)? {
            Ok(corners) => corners.ids,
            Err(_) => Vec::new(),
        };
        let labelled = match detect_corners_opts(spec, &img, all)? {
            Ok(corners) => corners.ids.len(),
            Err(_) => 0,
        };
        let missing = expected.iter().filter(|id| !kept.contains(id)).count();
        println!(
            "{label} view {k:2}: {} corners expected, {} kept (both markers), {labelled} labelled, {missing} missing",
            expected.len(),
            kept.len()
        );
        c.found += usize::from(!kept.is_empty());
        c.expected += expected.len();
        c.kept += kept.iter().filter(|id| expected.contains(id)).count();
        c.missing += missing;
    }
    println!(
        "{label}: board found on {}/{VIEWS} views; both-markers keeps {}/{} expected corners ({} missing)",
        c.found, c.kept, c.expected, c.missing
    );
    Ok(c)
}

/// Least share of the expected corners the 7x5 board keeps (measured 0.87; 0.30 before the outer
/// markers were read).
const MIN_KEPT_7X5: f64 = 0.85;
/// Least share of the expected corners the default board keeps (measured 0.63; 0.27 before).
const MIN_KEPT_DEFAULT: f64 = 0.6;
/// Views of the default board on which calib-targets labels no corner at all (view 1).
const DEFAULT_VIEWS_NOT_FOUND: usize = 1;

fn kept_share(c: &Counts) -> f64 {
    c.kept as f64 / c.expected.max(1) as f64
}

#[test]
fn the_default_board_is_found_and_keeps_the_corners_of_its_edge_markers() -> TestResult {
    let c = count(&default_board()?, "default")?;
    assert!(
        c.found + DEFAULT_VIEWS_NOT_FOUND >= VIEWS,
        "found on {} views",
        c.found
    );
    assert!(
        kept_share(&c) >= MIN_KEPT_DEFAULT,
        "kept {}/{}",
        c.kept,
        c.expected
    );
    Ok(())
}

#[test]
fn a_7x5_board_keeps_the_corners_of_its_edge_markers() -> TestResult {
    let c = count(&board_7x5()?, "7x5")?;
    assert_eq!(c.found, VIEWS);
    assert!(
        kept_share(&c) >= MIN_KEPT_7X5,
        "kept {}/{}",
        c.kept,
        c.expected
    );
    Ok(())
}

/// A frame of the SO-101 walkthrough's simulated capture (`fixtures/so101_bench`): the 7x5 board on
/// the table about 0.7 m from the 640x480 webcam, some 22 px a square, fully in view.
fn far_board_frame() -> Result<GrayImage, Box<dyn std::error::Error>> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/so101_bench/table_board_far.png");
    Ok(image::open(path)?.to_luma8())
}

/// Corners of the 7x5 board the far frame must give (all 24 inner corners are in view).
const FAR_BOARD_MIN_CORNERS: usize = 20;

#[test]
fn a_board_too_small_for_the_frames_own_scale_is_found_in_it_upscaled() -> TestResult {
    let spec = board_7x5()?;
    let img = far_board_frame()?;
    // calib-targets' chessboard stage misses the board at the frame's own scale ...
    assert!(
        detect_corners_in_whole_frame(&spec, &img, CornerRefiner::default())?.is_err(),
        "found at the frame's own scale: the fixture no longer shows the case"
    );
    // ... and the detection finds it in the frame upscaled, with the corners' ids confirmed by
    // their markers.
    let corners = detect_corners(&spec, &img)?.map_err(|r| format!("{r:?}"))?;
    assert!(
        corners.ids.len() >= FAR_BOARD_MIN_CORNERS,
        "{} corners",
        corners.ids.len()
    );
    Ok(())
}
