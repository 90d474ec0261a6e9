//! One frame's sphere detection and pattern pose (640×480, rendered once outside the timing).

use armcal_sim::render::{self, BoardTexture, RenderSettings, Scene};
use armcal_vision::CameraModel;
use armcal_vision::pattern::PatternSpec;
use armcal_vision::spheres;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn main() {
    divan::main();
}

/// A 640×480 frame with the pattern 0.55 m in front of the camera, turned towards it.
fn frame() -> Option<(CameraModel, image::RgbImage)> {
    let mut camera = CameraModel::manus_default();
    camera.dist = [-0.12, 0.06, 0.0008, -0.0005, 0.0];
    let pattern = PatternSpec::default();
    let towards = -Vector3::new(0.03, -0.02, 0.55).normalize();
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &towards)?
        * UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7);
    let camera_from_pattern = Isometry3::from_parts(Translation3::new(0.03, -0.02, 0.55), rot);
    let camera_from_world = Isometry3::translation(-0.1, -0.1, 0.7)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let world_from_pattern = camera_from_world.inverse() * camera_from_pattern;
    let board = BoardTexture::Checker {
        cols: 9,
        rows: 7,
        square: 0.03,
    };
    let scene = Scene::new(&pattern, world_from_pattern, Isometry3::identity(), board);
    let frame = render::render(
        &camera,
        &camera_from_world,
        &scene,
        &RenderSettings::default(),
        1,
    )
    .ok()?;
    Some((camera, frame.image))
}

#[divan::bench]
fn detect_spheres_and_pose(bencher: divan::Bencher) {
    let pattern = PatternSpec::default();
    let Some((camera, image)) = frame() else {
        return;
    };
    bencher
        .bench_local(|| spheres::detect_pattern(divan::black_box(&image), &camera, &pattern, None));
}

#[divan::bench]
fn render_frame(bencher: divan::Bencher) {
    bencher.bench_local(frame);
}
