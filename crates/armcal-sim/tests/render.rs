//! Integration tests of the renderer: geometry of the ground truth, anti-aliasing, noise, speed.

use armcal_sim::render::{self, BoardTexture, Capsule, RenderSettings, Scene};
use armcal_vision::CameraModel;
use armcal_vision::pattern::PatternSpec;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// A camera 0.6 m above the table looking down at it obliquely, and the pattern in front of it.
fn setup() -> (CameraModel, Isometry3<f64>, Scene) {
    let mut camera = CameraModel::manus_default();
    camera.dist = [-0.08, 0.03, 0.0005, -0.0004, 0.0];
    let world_from_camera = Isometry3::look_at_rh(
        &Point3::new(0.15, -0.45, 0.55),
        &Point3::new(0.15, 0.1, 0.0),
        &Vector3::z(),
    )
    .inverse();
    // look_at_rh gives a camera looking along −z with y up; turn it to OpenCV (z forward, y down).
    let world_from_camera = world_from_camera
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let camera_from_world = world_from_camera.inverse();
    let pattern = PatternSpec::default();
    let world_from_pattern = Isometry3::from_parts(
        Translation3::new(0.15, 0.05, 0.15),
        UnitQuaternion::from_euler_angles(-0.6, 0.0, 0.3),
    );
    let board = BoardTexture::Checker {
        cols: 9,
        rows: 7,
        square: 0.03,
    };
    let scene = Scene::new(
        &pattern,
        world_from_pattern,
        Isometry3::translation(0.02, 0.0, 0.0),
        board,
    );
    (camera, camera_from_world, scene)
}

#[test]
fn ground_truth_centres_project_inside_and_spheres_are_visible() {
    let (camera, camera_from_world, scene) = setup();
    let frame = render::render(
        &camera,
        &camera_from_world,
        &scene,
        &RenderSettings::default(),
        1,
    );
    let Ok(frame) = frame else {
        panic!("render failed: {frame:?}")
    };
    if let Ok(path) = std::env::var("ARMCAL_SAVE_RENDER") {
        let _ = frame.image.save(path);
    }
    for s in &frame.truth.spheres {
        let px = s.centre_px.unwrap_or_default();
        assert!(camera.contains(&px, 20.0), "{px:?}");
        assert!(s.visible_fraction > 0.99, "{s:?}");
        let pixel = frame
            .image
            .get_pixel(px.x.round() as u32, px.y.round() as u32)
            .0;
        assert!(
            pixel[0] > 100 && pixel[2] < 60,
            "centre pixel not orange: {pixel:?}"
        );
    }
}

#[test]
fn arm_body_hides_spheres_in_the_ground_truth() {
    let (camera, camera_from_world, mut scene) = setup();
    let c0 = scene.world_from_pattern * scene.sphere_centres[0];
    let towards_camera = (camera_from_world.inverse().translation.vector - c0.coords).normalize();
    let front = c0 + towards_camera * 0.08;
    scene.capsules.push(Capsule {
        a: front - Vector3::new(0.0, 0.0, 0.1),
        b: front + Vector3::new(0.0, 0.0, 0.1),
        radius: 0.02,
        albedo: render::scene::ARM_GREY,
    });
    let frame = render::render(
        &camera,
        &camera_from_world,
        &scene,
        &RenderSettings::default(),
        1,
    );
    let Ok(frame) = frame else {
        panic!("render failed")
    };
    assert!(
        frame.truth.spheres[0].visible_fraction < 0.5,
        "{:?}",
        frame.truth.spheres[0]
    );
}

#[test]
fn sphere_edges_are_anti_aliased() {
    let (camera, camera_from_world, scene) = setup();
    let settings = RenderSettings {
        noise_sigma: 0.0,
        ..RenderSettings::default()
    };
    let Ok(frame) = render::render(&camera, &camera_from_world, &scene, &settings, 1) else {
        panic!("render failed")
    };
    // Along a row through a sphere centre, intermediate red-minus-blue values appear at the edge.
    let s = &frame.truth.spheres[0];
    let c = s.centre_px.unwrap_or_default();
    let y = c.y.round() as u32;
    let mut intermediate = 0;
    for x in (c.x as u32).saturating_sub(30)..(c.x as u32 + 30) {
        let p = frame.image.get_pixel(x, y).0;
        let rb = i32::from(p[0]) - i32::from(p[2]);
        if rb > 20 && rb < 100 {
            intermediate += 1;
        }
    }
    assert!(intermediate >= 2, "no anti-aliased edge pixels");
}

#[test]
fn same_seed_same_image_other_seed_other_noise() {
    let (camera, camera_from_world, scene) = setup();
    let s = RenderSettings::default();
    let a = render::render(&camera, &camera_from_world, &scene, &s, 7).map(|f| f.image);
    let b = render::render(&camera, &camera_from_world, &scene, &s, 7).map(|f| f.image);
    let c = render::render(&camera, &camera_from_world, &scene, &s, 8).map(|f| f.image);
    let (Ok(a), Ok(b), Ok(c)) = (a, b, c) else {
        panic!("render failed")
    };
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn render_time_is_reported() {
    let (camera, camera_from_world, scene) = setup();
    let t = std::time::Instant::now();
    let frame = render::render(
        &camera,
        &camera_from_world,
        &scene,
        &RenderSettings::default(),
        1,
    );
    assert!(frame.is_ok());
    println!(
        "render 640x480: {:.1} ms (test profile)",
        t.elapsed().as_secs_f64() * 1e3
    );
}
