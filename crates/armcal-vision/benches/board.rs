//! Board detection + PnP on one rendered 640×480 frame (the table board as the webcam sees it).
#![allow(missing_docs)]

use std::path::Path;

use armcal_vision::CameraModel;
use armcal_vision::board::{BoardDetection, BoardSpec, detect_board, detect_corners, render_board};
use armcal_vision::pnp::solve_pnp;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

const BOARD: &str = "squares_x = 7\nsquares_y = 5\nsquare_length_m = 0.03\nmarker_length_m = 0.022\n\
    dictionary = \"DICT_4X4_50\"\n[base_from_board]\nxyz_mm = [150.0, -100.0, 0.0]\nrpy_deg = [180.0, 0.0, 90.0]\n";

fn main() {
    divan::main();
}

fn setup() -> (BoardSpec, CameraModel, image::GrayImage) {
    let Ok(spec) = BoardSpec::from_toml_str(BOARD, Path::new("bench.toml")) else {
        std::process::exit(2);
    };
    let camera = CameraModel::manus_default();
    let pose = Isometry3::from_parts(
        Translation3::new(-0.1, -0.06, 0.45),
        UnitQuaternion::from_euler_angles(0.35, -0.2, 0.1),
    );
    let Ok(img) = render_board(&spec, &camera, &pose, 3, 1.0) else {
        std::process::exit(2);
    };
    (spec, camera, img)
}

#[divan::bench(sample_count = 20)]
fn detect_board_and_pnp(bencher: divan::Bencher) {
    let (spec, camera, img) = setup();
    bencher.bench_local(|| {
        let found = matches!(
            detect_board(&spec, &camera, &img),
            Ok(BoardDetection::Found(_))
        );
        divan::black_box(found)
    });
}

#[divan::bench(sample_count = 20)]
fn detect_corners_only(bencher: divan::Bencher) {
    let (spec, _, img) = setup();
    bencher.bench_local(|| divan::black_box(detect_corners(&spec, &img).is_ok()));
}

#[divan::bench(sample_count = 200)]
fn pnp_only(bencher: divan::Bencher) {
    let (spec, camera, img) = setup();
    let Ok(Ok(corners)) = detect_corners(&spec, &img) else {
        std::process::exit(2);
    };
    bencher.bench_local(|| {
        divan::black_box(
            solve_pnp(&camera, &corners.object_points, &corners.image_px, None).is_ok(),
        )
    });
}
