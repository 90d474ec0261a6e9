//! Sphere detection, pattern pose and frame verdicts on rendered frames (armcal-sim's renderer).
//!
//! Scenes: 640×480, lens distortion, sensor noise and slight defocus on; the pattern 0.4–0.8 m from
//! the camera, turned towards it by up to ±30°.

use armcal_sim::render::{
    self, Ball, BoardTexture, Capsule, Light, RenderSettings, RenderedFrame, Scene,
};
use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::measure::{self, FrameResult, Rejection};
use armcal_vision::pattern::PatternSpec;
use armcal_vision::spheres::{self, PatternResult};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Required RMS error of the bias-corrected sphere centres, pixels.
const MAX_CENTRE_RMS_PX: f64 = 0.1;
/// Required RMS error of the measured tool position, metres.
const MAX_TOOL_RMS_M: f64 = 1e-3;

fn camera() -> CameraModel {
    let mut c = CameraModel::manus_default();
    c.dist = [-0.12, 0.06, 0.0008, -0.0005, 0.0];
    c
}

/// The camera 0.55 m above the table, looking down at about 50°, as `world_from_camera`.
fn world_from_camera() -> Isometry3<f64> {
    let eye = Point3::new(0.2, -0.35, 0.55);
    let target = Point3::new(0.2, 0.15, 0.0);
    // OpenCV camera axes: z forward, x right, y down.
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rot = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// The table board: ChArUco 8×6, 30 mm squares, lying face up on the table in front of the camera.
fn board_spec() -> Result<BoardSpec, armcal_vision::VisionError> {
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
    BoardSpec::from_toml_str(text, std::path::Path::new("test-board.toml"))
}

/// Indoor light: mostly diffuse (ambient-heavy) with a directional part and a highlight.
fn soft_light() -> Light {
    Light {
        ambient: 0.6,
        diffuse: 0.4,
        ..Light::default()
    }
}

/// A random pattern pose in the camera frame with the spheres well inside the image, separated,
/// and above the table. `None` if the draw failed these checks.
fn random_pattern_pose(rng: &mut ChaCha8Rng, pattern: &PatternSpec) -> Option<Isometry3<f64>> {
    let cam = camera();
    let z = rng.random_range(0.4..0.8);
    let u = rng.random_range(100.0..540.0);
    let v = rng.random_range(80.0..400.0);
    let ray = cam.unproject(&nalgebra::Point2::new(u, v));
    let centre = ray * (z / ray.z);
    // Pattern z towards the camera, tilted and spun.
    let towards = -centre.normalize();
    let base = UnitQuaternion::rotation_between(&Vector3::z(), &towards)?;
    let tilt = UnitQuaternion::from_euler_angles(
        rng.random_range(-0.5..0.5),
        rng.random_range(-0.5..0.5),
        0.0,
    );
    let spin = UnitQuaternion::from_axis_angle(
        &Vector3::z_axis(),
        rng.random_range(0.0..std::f64::consts::TAU),
    );
    let camera_from_pattern = Isometry3::from_parts(Translation3::from(centre), base * tilt * spin);
    let world_from_pattern = world_from_camera() * camera_from_pattern;
    let r_px = cam.fx * pattern.radius() / 0.4;
    let px: Vec<_> = pattern
        .centres()
        .iter()
        .map(|c| cam.project(&(camera_from_pattern * c)))
        .collect();
    for (i, p) in px.iter().enumerate() {
        let p = (*p)?;
        if !cam.contains(&p, 3.0 * r_px) || (world_from_pattern * pattern.centres()[i]).z < 0.05 {
            return None;
        }
        for q in px.iter().skip(i + 1) {
            if (p - (*q)?).norm() < 3.0 * r_px {
                return None;
            }
        }
    }
    Some(camera_from_pattern)
}

fn settings() -> RenderSettings {
    RenderSettings {
        noise_sigma: 2.0,
        defocus_sigma_px: 0.5,
        ..RenderSettings::default()
    }
}

/// Renders the default pattern at `camera_from_pattern` with the ChArUco board, soft light and
/// `settings`; `edit` changes the scene first.
fn render_with(
    camera_from_pattern: &Isometry3<f64>,
    settings: &RenderSettings,
    edit: impl FnOnce(&mut Scene),
    seed: u64,
) -> Result<RenderedFrame, Box<dyn std::error::Error>> {
    let pattern = PatternSpec::default();
    let wfc = world_from_camera();
    let spec = board_spec()?;
    let base_from_board = spec.base_from_board;
    let mut scene = Scene::new(
        &pattern,
        wfc * camera_from_pattern,
        base_from_board,
        BoardTexture::Charuco(spec),
    );
    scene.light = soft_light();
    edit(&mut scene);
    Ok(render::render(
        &camera(),
        &wfc.inverse(),
        &scene,
        settings,
        seed,
    )?)
}

fn render_pose(
    camera_from_pattern: &Isometry3<f64>,
    edit: impl FnOnce(&mut Scene),
    seed: u64,
) -> Result<RenderedFrame, Box<dyn std::error::Error>> {
    render_with(camera_from_pattern, &settings(), edit, seed)
}

fn poses(n: usize, seed: u64) -> Vec<Isometry3<f64>> {
    let pattern = PatternSpec::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    while out.len() < n {
        if let Some(p) = random_pattern_pose(&mut rng, &pattern) {
            out.push(p);
        }
    }
    out
}

#[test]
fn sphere_centres_are_sub_tenth_pixel_after_bias_correction() -> TestResult {
    let (rms, rms_naive, max_naive, n) = centre_errors(12, soft_light())?;
    println!(
        "sphere centre error over {n} spheres: bias-corrected RMS {rms:.4} px; \
         ellipse centre (no correction) RMS {rms_naive:.4} px, max {max_naive:.4} px"
    );
    assert!(rms <= MAX_CENTRE_RMS_PX, "centre RMS {rms} px");
    Ok(())
}

#[test]
fn tool_position_is_within_a_millimetre_rms() -> TestResult {
    let pattern = PatternSpec::default();
    let spec = board_spec()?;
    let cam = camera();
    let (mut sq, mut sq_g, mut n, mut max_err) = (0.0, 0.0, 0usize, 0.0f64);
    let (mut sq_rot, mut sigma_sum) = (0.0, 0.0);
    for (k, pose) in poses(16, 23).iter().enumerate() {
        let frame = render_pose(pose, |_| {}, 100 + k as u64)?;
        let result = measure::process_frame(&frame.image, &cam, &spec, &pattern, None)?;
        let FrameResult::Accepted(m) = result else {
            return Err(format!("frame {k} rejected: {result:?}").into());
        };
        let world_from_pattern = world_from_camera() * frame.truth.camera_from_pattern;
        let pattern_from_tool = pattern.flange_from_pattern().inverse();
        let truth = world_from_pattern * pattern_from_tool * pattern.tool_point_in_flange();
        let e = (m.tool.tool_in_base - truth).norm();
        sq += e * e;
        max_err = max_err.max(e);
        // The pattern's share: the tool point from G alone, with the true board pose.
        let g_only = world_from_camera() * m.pattern.camera_from_pattern * pattern_from_tool;
        sq_g += (g_only * pattern.tool_point_in_flange() - truth).norm_squared();
        let truth_rot = frame.truth.camera_from_pattern.rotation;
        sq_rot += m
            .pattern
            .camera_from_pattern
            .rotation
            .angle_to(&truth_rot)
            .powi(2);
        sigma_sum += m.tool.tool_covariance.trace().sqrt();
        n += 1;
    }
    let rms = (sq / n as f64).sqrt();
    println!(
        "tool position error over {n} frames (board detected): RMS {:.3} mm, max {:.3} mm; \
         with the true board pose RMS {:.3} mm; pattern rotation RMS {:.4}°; mean predicted σ {:.3} mm",
        rms * 1e3,
        max_err * 1e3,
        (sq_g / n as f64).sqrt() * 1e3,
        (sq_rot / n as f64).sqrt().to_degrees(),
        sigma_sum / n as f64 * 1e3
    );
    assert!(rms <= MAX_TOOL_RMS_M, "tool RMS {rms} m");
    Ok(())
}

fn reject_reason(frame: &RenderedFrame) -> Result<Option<Rejection>, Box<dyn std::error::Error>> {
    let pattern = PatternSpec::default();
    Ok(
        match measure::process_frame(&frame.image, &camera(), &board_spec()?, &pattern, None)? {
            FrameResult::Rejected(r) => Some(r),
            FrameResult::Accepted(_) => None,
        },
    )
}

#[test]
fn black_frame_is_rejected_as_black() -> TestResult {
    let s = RenderSettings {
        exposure: 0.0,
        ..settings()
    };
    let frame = render_with(&poses(1, 5)[0], &s, |_| {}, 1)?;
    let r = reject_reason(&frame)?;
    assert!(matches!(r, Some(Rejection::ImageBlack { .. })), "{r:?}");
    Ok(())
}

#[test]
fn saturated_frame_is_rejected_as_saturated() -> TestResult {
    let s = RenderSettings {
        exposure: 6.0,
        ..settings()
    };
    let frame = render_with(&poses(1, 5)[0], &s, |_| {}, 1)?;
    let r = reject_reason(&frame)?;
    assert!(matches!(r, Some(Rejection::ImageSaturated { .. })), "{r:?}");
    Ok(())
}

#[test]
fn arm_body_hiding_half_the_spheres_is_rejected_as_missing_spheres() -> TestResult {
    let pose = poses(1, 7)[0];
    let pattern = PatternSpec::default();
    let wfc = world_from_camera();
    let eye = wfc.translation.vector;
    // A thick link just in front of spheres 0, 1 and 3, across the line of sight.
    let centres: Vec<Point3<f64>> = pattern.centres().iter().map(|c| wfc * pose * c).collect();
    let front = |c: &Point3<f64>| c + (eye - c.coords).normalize() * 0.12;
    let (a, b, d) = (front(&centres[0]), front(&centres[1]), front(&centres[3]));
    let grey = render::scene::ARM_GREY;
    let frame = render_pose(
        &pose,
        |s| {
            for (p, q) in [(a, b), (a, d)] {
                s.capsules.push(Capsule {
                    a: p,
                    b: q,
                    radius: 0.02,
                    albedo: grey,
                });
            }
        },
        3,
    )?;
    let hidden = frame
        .truth
        .spheres
        .iter()
        .filter(|s| s.visible_fraction < 0.5)
        .count();
    assert!(
        hidden >= 2,
        "the arm should hide two spheres or more: {:?}",
        frame.truth.spheres
    );
    let r = reject_reason(&frame)?;
    let expected = Some(Rejection::MissingSpheres {
        found: 5 - hidden,
        expected: 5,
    });
    assert!(
        matches!(r, Some(Rejection::MissingSpheres { found, expected: 5 }) if found <= 5 - hidden),
        "{r:?} vs {expected:?}"
    );
    Ok(())
}

#[test]
fn a_second_orange_ball_is_rejected_as_an_extra_blob() -> TestResult {
    let pose = poses(1, 9)[0];
    let ball = Ball {
        centre: Point3::new(0.05, 0.25, 0.02),
        radius: 0.02,
        albedo: render::scene::ORANGE,
    };
    let frame = render_pose(&pose, |s| s.distractors.push(ball), 4)?;
    let r = reject_reason(&frame)?;
    assert!(
        matches!(
            r,
            Some(Rejection::ExtraBlobs {
                found: 6,
                expected: 5
            })
        ),
        "{r:?}"
    );
    Ok(())
}

#[test]
fn no_board_is_rejected_as_board_not_found() -> TestResult {
    let frame = render_pose(&poses(1, 13)[0], |s| s.board = BoardTexture::None, 5)?;
    let r = reject_reason(&frame)?;
    assert!(matches!(r, Some(Rejection::BoardNotFound { .. })), "{r:?}");
    Ok(())
}

#[test]
fn motion_blurred_frame_is_rejected_as_blurred() -> TestResult {
    let s = RenderSettings {
        motion_blur_px: [9.0, 4.0],
        ..settings()
    };
    let frame = render_with(&poses(1, 17)[0], &s, |_| {}, 1)?;
    let r = reject_reason(&frame)?;
    assert!(matches!(r, Some(Rejection::MotionBlur { .. })), "{r:?}");
    Ok(())
}

#[test]
fn corrupt_file_is_rejected_as_corrupt() -> TestResult {
    let dir = std::env::temp_dir().join(format!("armcal-spheres-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("frame.png");
    // A PNG signature followed by garbage, as left by an interrupted write.
    std::fs::write(&path, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR garbage")?;
    let pattern = PatternSpec::default();
    let r = measure::process_frame_file(&path, &camera(), &board_spec()?, &pattern, None)?;
    assert!(
        matches!(r, FrameResult::Rejected(Rejection::CorruptFile { .. })),
        "{r:?}"
    );
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

#[test]
fn correspondence_is_unique_with_a_clear_ratio() -> TestResult {
    let pattern = PatternSpec::default();
    for (k, pose) in poses(4, 31).iter().enumerate() {
        let frame = render_pose(pose, |_| {}, 40 + k as u64)?;
        let result = spheres::detect_pattern(&frame.image, &camera(), &pattern, None);
        let PatternResult::Found(p) = result else {
            return Err(format!("frame {k}: {result:?}").into());
        };
        assert!(p.ambiguity_ratio >= spheres::MIN_AMBIGUITY_RATIO && !p.decided_by_hint);
        let truth = frame.truth.camera_from_pattern.translation.vector;
        let err = p.camera_from_pattern.translation.vector - truth;
        assert!(err.norm() < 2e-3, "frame {k}: translation error {err:?}");
    }
    Ok(())
}

/// Bias-corrected and naive centre errors (RMS, max of naive) over rendered frames.
fn centre_errors(
    n_frames: usize,
    light: Light,
) -> Result<(f64, f64, f64, usize), Box<dyn std::error::Error>> {
    let pattern = PatternSpec::default();
    let cam = camera();
    let (mut sq, mut sq_naive, mut max_naive, mut n) = (0.0, 0.0, 0.0f64, 0usize);
    for (k, pose) in poses(n_frames, 11).iter().enumerate() {
        let frame = render_pose(pose, |s| s.light = light, k as u64)?;
        let det = spheres::detect_spheres(&frame.image, &cam, &pattern);
        assert_eq!(
            det.spheres.len(),
            pattern.sphere_count(),
            "frame {k}: {:?}",
            det.defects
        );
        for s in &frame.truth.spheres {
            let truth = s.centre_px.ok_or("behind camera")?;
            let dist = |o: &spheres::SphereObservation| (o.centre_px - truth).norm();
            let obs = det
                .spheres
                .iter()
                .min_by(|a, b| dist(a).total_cmp(&dist(b)))
                .ok_or("none")?;
            let e_naive = (obs.ellipse_centre_px - truth).norm();
            sq += dist(obs).powi(2);
            sq_naive += e_naive * e_naive;
            max_naive = max_naive.max(e_naive);
            n += 1;
        }
    }
    Ok((
        (sq / n as f64).sqrt(),
        (sq_naive / n as f64).sqrt(),
        max_naive,
        n,
    ))
}

#[test]
fn sphere_centres_are_sub_tenth_pixel_under_harsh_directional_light() -> TestResult {
    // Ambient 0.35, diffuse 0.65: the limb is dark on the side away from the light.
    let (rms, rms_naive, max_naive, n) = centre_errors(6, Light::default())?;
    println!(
        "harsh light, {n} spheres: bias-corrected RMS {rms:.4} px; ellipse centre RMS {rms_naive:.4} px, \
         max {max_naive:.4} px"
    );
    assert!(rms <= MAX_CENTRE_RMS_PX, "centre RMS {rms} px");
    Ok(())
}

#[test]
fn pattern_pose_agrees_with_vision_core_pnp_on_the_same_centres() -> TestResult {
    let pattern = PatternSpec::default();
    let frame = render_pose(&poses(1, 41)[0], |_| {}, 9)?;
    let result = spheres::detect_pattern(&frame.image, &camera(), &pattern, None);
    let PatternResult::Found(p) = result else {
        return Err(format!("{result:?}").into());
    };
    let image_px: Vec<_> = p.spheres.iter().map(|s| s.centre_px).collect();
    let pnp = armcal_vision::pnp::solve_pnp(&camera(), &pattern.centres(), &image_px, None)?;
    let dt = (pnp.camera_from_object.translation.vector - p.camera_from_pattern.translation.vector)
        .norm();
    let dr = pnp
        .camera_from_object
        .rotation
        .angle_to(&p.camera_from_pattern.rotation);
    assert!(
        dt < 1e-6 && dr < 1e-6,
        "translation differs by {dt} m, rotation by {dr} rad"
    );
    let rel = (pnp.covariance - p.covariance).norm() / pnp.covariance.norm();
    println!(
        "PnP cross-check: Δt {dt:.2e} m, Δr {dr:.2e} rad, covariance relative difference {rel:.3}"
    );
    Ok(())
}

/// The frame of [`touching_spheres_are_rejected_as_merged`]: a second ball of the same size beside
/// sphere 2, overlapping it in the image, 3 cm behind.
fn touching_spheres_frame() -> Result<RenderedFrame, Box<dyn std::error::Error>> {
    let pose = poses(1, 19)[0];
    let pattern = PatternSpec::default();
    let wfc = world_from_camera();
    let c = wfc * pose * pattern.centres()[2];
    let eye = wfc.translation.vector;
    let view = (c.coords - eye).normalize();
    let side = view.cross(&Vector3::z()).normalize();
    let centre = c + side * (1.3 * pattern.radius()) + view * 0.03;
    let ball = Ball {
        centre,
        radius: pattern.radius(),
        albedo: render::scene::ORANGE,
    };
    render_pose(&pose, |s| s.distractors.push(ball), 6)
}

#[test]
fn touching_spheres_are_rejected_as_merged() -> TestResult {
    let frame = touching_spheres_frame()?;
    let r = reject_reason(&frame)?;
    assert!(matches!(r, Some(Rejection::MergedSpheres { .. })), "{r:?}");
    Ok(())
}

#[test]
fn touching_spheres_in_a_jpeg_with_block_averaged_chroma_are_rejected_as_merged() -> TestResult {
    // The area of a subsampled frame's blob is judged against a sphere widened by the chroma's
    // reach: two spheres are still far more than one.
    use jpeg_encoder::{ChromaSubsamplingMethod, ColorType, Encoder, SamplingFactor};
    let frame = touching_spheres_frame()?;
    let mut bytes = Vec::new();
    let mut encoder = Encoder::new(&mut bytes, 85);
    encoder.set_sampling_factor(SamplingFactor::R_4_2_0);
    encoder.set_chroma_subsampling_method(ChromaSubsamplingMethod::Average);
    encoder.encode(
        frame.image.as_raw(),
        u16::try_from(frame.image.width())?,
        u16::try_from(frame.image.height())?,
        ColorType::Rgb,
    )?;
    let (image, chroma) =
        measure::decode_frame_with_chroma(&bytes).map_err(|r| format!("{r:?}"))?;
    let r = match measure::process_frame_with_chroma(
        &image,
        chroma,
        &camera(),
        &board_spec()?,
        &PatternSpec::default(),
        None,
    )? {
        FrameResult::Rejected(r) => Some(r),
        FrameResult::Accepted(_) => None,
    };
    assert!(matches!(r, Some(Rejection::MergedSpheres { .. })), "{r:?}");
    Ok(())
}
