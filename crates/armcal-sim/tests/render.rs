//! Integration tests of the renderer: ground truth geometry, visibility, anti-aliasing, noise
//! seeding and a detectable ChArUco board (the time per frame is `cargo bench -p armcal-sim`).

use armcal_sim::render::{self, BoardTexture, Capsule, RenderSettings, Scene};
use armcal_vision::CameraModel;
use armcal_vision::board::{self, BoardDetection, BoardSpec};
use armcal_vision::pattern::PatternSpec;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// A camera 0.55 m above the table looking down obliquely, as `camera_from_world`.
fn camera_from_world() -> Isometry3<f64> {
    let eye = Point3::new(0.2, -0.35, 0.55);
    let z = (Point3::new(0.2, 0.15, 0.0) - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rot = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
    .inverse()
}

fn camera() -> CameraModel {
    let mut camera = CameraModel::manus_default();
    camera.dist = [-0.08, 0.03, 0.0005, -0.0004, 0.0];
    camera
}

/// The pattern 0.5 m in front of the camera, turned towards it, over a checkerboard.
fn scene() -> Scene {
    let pattern = PatternSpec::default();
    let world_from_camera = camera_from_world().inverse();
    let centre = Vector3::new(0.02, -0.03, 0.5);
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-centre).unwrap_or_default()
        * UnitQuaternion::from_euler_angles(0.2, -0.1, 0.5);
    let world_from_pattern =
        world_from_camera * Isometry3::from_parts(Translation3::from(centre), rot);
    let board = BoardTexture::Checker {
        cols: 9,
        rows: 7,
        square: 0.03,
    };
    Scene::new(
        &pattern,
        world_from_pattern,
        Isometry3::translation(0.05, 0.15, 0.0),
        board,
    )
}

#[test]
fn ground_truth_centres_project_inside_and_spheres_are_visible() -> TestResult {
    let camera = camera();
    let frame = render::render(
        &camera,
        &camera_from_world(),
        &scene(),
        &RenderSettings::default(),
        1,
    )?;
    if let Ok(path) = std::env::var("ARMCAL_SAVE_RENDER") {
        frame.image.save(path)?;
    }
    for s in &frame.truth.spheres {
        let px = s.centre_px.ok_or("behind the camera")?;
        assert!(camera.contains(&px, 20.0), "{px:?}");
        assert!(s.visible_fraction > 0.99, "{s:?}");
        let pixel = frame
            .image
            .get_pixel(px.x.round() as u32, px.y.round() as u32)
            .0;
        assert!(
            pixel[0] > 100 && pixel[2] < 80,
            "centre pixel not orange: {pixel:?}"
        );
    }
    Ok(())
}

#[test]
fn arm_body_hides_spheres_in_the_ground_truth() -> TestResult {
    let mut scene = scene();
    let c0 = scene.world_from_pattern * scene.sphere_centres[0];
    let eye = camera_from_world().inverse().translation.vector;
    let front = c0 + (eye - c0.coords).normalize() * 0.08;
    scene.capsules.push(Capsule {
        a: front - Vector3::new(0.0, 0.0, 0.1),
        b: front + Vector3::new(0.0, 0.0, 0.1),
        radius: 0.02,
        albedo: render::scene::ARM_GREY,
    });
    let frame = render::render(
        &camera(),
        &camera_from_world(),
        &scene,
        &RenderSettings::default(),
        1,
    )?;
    assert!(
        frame.truth.spheres[0].visible_fraction < 0.5,
        "{:?}",
        frame.truth.spheres[0]
    );
    Ok(())
}

/// Pixels around sphere 0 whose red-minus-blue lies strictly between the background's (< 20) and
/// the darkest sphere shading's (> 70): only partial coverage makes such values.
fn mixed_edge_pixels(supersample: usize) -> Result<usize, Box<dyn std::error::Error>> {
    let settings = RenderSettings {
        noise_sigma: 0.0,
        supersample,
        ..RenderSettings::default()
    };
    let frame = render::render(&camera(), &camera_from_world(), &scene(), &settings, 1)?;
    let c = frame.truth.spheres[0]
        .centre_px
        .ok_or("behind the camera")?;
    let (cx, cy) = (c.x.round() as u32, c.y.round() as u32);
    let mut mixed = 0;
    for y in cy - 6..=cy + 6 {
        for x in cx - 25..=cx + 25 {
            let p = frame.image.get_pixel(x, y).0;
            let rb = i32::from(p[0]) - i32::from(p[2]);
            if rb > 20 && rb < 70 {
                mixed += 1;
            }
        }
    }
    Ok(mixed)
}

#[test]
fn sphere_edges_are_anti_aliased() -> TestResult {
    let (with, without) = (mixed_edge_pixels(4)?, mixed_edge_pixels(1)?);
    assert!(
        with >= 6 && without <= 1,
        "mixed edge pixels: {with} with 4x4 supersampling, {without} without"
    );
    Ok(())
}

#[test]
fn same_seed_same_image_other_seed_other_noise() -> TestResult {
    let (camera, cfw, scene) = (camera(), camera_from_world(), scene());
    let s = RenderSettings::default();
    let a = render::render(&camera, &cfw, &scene, &s, 7)?.image;
    let b = render::render(&camera, &cfw, &scene, &s, 7)?.image;
    let c = render::render(&camera, &cfw, &scene, &s, 8)?.image;
    assert_eq!(a, b);
    assert_ne!(a, c);
    Ok(())
}

#[test]
fn rendered_charuco_board_is_detected_at_its_true_pose() -> TestResult {
    let text = r#"
        squares_x = 8
        squares_y = 6
        square_length_m = 0.03
        marker_length_m = 0.022
        dictionary = "DICT_4X4_50"
        [base_from_board]
        xyz_mm = [80.0, 300.0, 0.0]
        rpy_deg = [180.0, 0.0, 0.0]
    "#;
    let spec = BoardSpec::from_toml_str(text, std::path::Path::new("board.toml"))?;
    let mut scene = scene();
    scene.world_from_board = spec.base_from_board;
    scene.board = BoardTexture::Charuco(spec.clone());
    let camera = camera();
    let frame = render::render(
        &camera,
        &camera_from_world(),
        &scene,
        &RenderSettings::default(),
        3,
    )?;
    let gray = image::imageops::grayscale(&frame.image);
    let BoardDetection::Found(pose) = board::detect_board(&spec, &camera, &gray)? else {
        return Err("board not found".into());
    };
    let err = (pose.camera_from_board.translation.vector
        - frame.truth.camera_from_board.translation.vector)
        .norm();
    println!(
        "board translation error {:.3} mm, {} corners",
        err * 1e3,
        pose.n_corners
    );
    assert!(err < 3e-3, "board translation error {err} m");
    Ok(())
}
