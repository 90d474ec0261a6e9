//! What the walkthrough's webcam would have seen: board views for the camera calibration, written as
//! a raw YUYV stream like `armcal camera record` makes, so that `armcal camera grab --replay` takes
//! them through the webcam's own decoding.

use std::path::Path;

use armcal_vision::CameraModel;
use armcal_vision::board::{BoardSpec, render_board};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Board views the test grabs (the walkthrough asks for 15–20).
pub const VIEWS: usize = 15;
/// Grey level around the printed board (the table, the hand holding it).
const BACKGROUND: f64 = 0.55;
/// Samples per pixel side of the board renderer.
const SUPERSAMPLE: u32 = 2;

/// The SO-101 bench's webcam (the simulated rig renders the arm with it too).
pub fn webcam() -> CameraModel {
    armcal_sim::Bench::builtin("so101")
        .expect("the built-in SO-101 bench")
        .camera
}

/// View `k`'s board pose, as the walkthrough asks for them: 0.45–0.65 m away, tilted up to about
/// 30° each way, turned a little, spread over the image.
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

/// Writes [`VIEWS`] rendered views of `board` as a YUYV stream (`stream.toml`, `frameNNNNNN.raw`)
/// into `dir`.
pub fn write_board_stream(board: &Path, dir: &Path) {
    let spec = BoardSpec::load(board).unwrap();
    let camera = webcam();
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        dir.join("stream.toml"),
        format!(
            "format = \"yuyv\"\nwidth_px = {}\nheight_px = {}\n",
            camera.width_px, camera.height_px
        ),
    )
    .unwrap();
    for k in 0..VIEWS {
        let img = render_board(&spec, &camera, &pose(k, &spec), SUPERSAMPLE, BACKGROUND).unwrap();
        // YUYV 4:2:2 of a grey image: Y in BT.601's studio range, no colour.
        let mut raw = Vec::with_capacity(img.len() * 2);
        for p in img.pixels() {
            let y = 16.0 + f64::from(p.0[0]) * 219.0 / 255.0;
            raw.push(y.round() as u8);
            raw.push(128);
        }
        std::fs::write(dir.join(format!("frame{k:06}.raw")), raw).unwrap();
    }
}
