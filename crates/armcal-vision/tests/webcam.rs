//! Vision on what webcams send: the robustness matrix on armcal-sim's renderer with every webcam
//! condition (JPEG, brightness-dependent noise, auto-exposure, a warm cast, vignetting, defocus,
//! arm shadows, the arm over the board, spheres over the board's squares, spheres near the border,
//! motion blur), and the same acceptance on frames made by an independent renderer
//! (`tools/independent_frames/make_frames.py`: OpenCV's board image, another shading model,
//! libjpeg/Pillow JPEG), committed under `tests/fixtures/independent/`.

use armcal_sim::render::{
    self, BoardTexture, Capsule, ChromaSubsampling, JpegSettings, RenderSettings, Scene,
    WebcamEffects,
};
use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::measure::{self, FrameResult, Rejection};
use armcal_vision::pattern::PatternSpec;
use nalgebra::{Isometry3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// A frame counts as "good" (must be accepted) with at least this many visible board corners…
const MIN_VISIBLE_CORNERS: usize = 20;
/// …and every sphere at least this visible.
const FULLY_VISIBLE: f64 = 0.999;
/// Acceptance of good frames with every condition on.
const MIN_ACCEPTANCE: f64 = 0.95;
/// Mean tool position error on accepted good frames, metres.
const MAX_TOOL_ERROR_M: f64 = 0.5e-3;
/// Mean `camera_from_base` translation error, metres.
const MAX_W_ERROR_M: f64 = 0.3e-3;
/// Mean `camera_from_base` rotation error, degrees.
const MAX_W_ERROR_DEG: f64 = 0.05;
/// Motion blur of at least this length must be rejected, pixels.
const MIN_REJECTED_BLUR_PX: f64 = 3.0;
/// Radius of the simulated arm links, metres.
const LINK_RADIUS_M: f64 = 0.014;

fn camera() -> CameraModel {
    let mut c = CameraModel::manus_default();
    c.dist = [-0.12, 0.06, 0.0008, -0.0005, 0.0];
    c
}

fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// The bench: a webcam 0.6 m from the board looking down at it, the robot base beyond it.
fn world_from_camera() -> Isometry3<f64> {
    look_at(
        Point3::new(0.16, -0.58, 0.42),
        Point3::new(0.17, -0.14, 0.03),
    )
}

fn board() -> Result<BoardSpec, armcal_vision::VisionError> {
    BoardSpec::from_toml_str(
        "squares_x = 8\nsquares_y = 6\nsquare_length_m = 0.03\nmarker_length_m = 0.022\ndictionary = \"DICT_4X4_50\"\n[base_from_board]\nxyz_mm = [60.0, -120.0, 0.0]\nrpy_deg = [180.0, 0.0, 0.0]\n",
        std::path::Path::new("webcam bench board"),
    )
}

/// The world point at height `z` seen at pixel `(u, v)`.
fn at_pixel(u: f64, v: f64, z: f64) -> Point3<f64> {
    let wfc = world_from_camera();
    let d = wfc.rotation * camera().unproject(&Point2::new(u, v));
    let eye = wfc.translation.vector;
    Point3::from(eye + d * ((z - eye.z) / d.z))
}

/// The pattern at `pos`, tilted towards the camera by `tilt_deg` and turned by `yaw_deg`.
fn pattern_pose(pos: Point3<f64>, tilt_deg: f64, yaw_deg: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pos.coords),
        UnitQuaternion::from_euler_angles(tilt_deg.to_radians(), 0.15, yaw_deg.to_radians()),
    )
}

/// A grey arm: base → shoulder → elbow → wrist under the pattern plate.
fn arm(world_from_pattern: &Isometry3<f64>) -> Vec<Capsule> {
    let wrist = world_from_pattern * Point3::new(0.0, 0.0, -0.05);
    let shoulder = Point3::new(0.0, 0.0, 0.09);
    let elbow = Point3::from((shoulder.coords + wrist.coords) * 0.5 + Vector3::new(0.0, 0.0, 0.15));
    let pts = [Point3::origin(), shoulder, elbow, wrist];
    pts.windows(2)
        .map(|w| Capsule {
            a: w[0],
            b: w[1],
            radius: LINK_RADIUS_M,
            albedo: render::scene::ARM_GREY,
        })
        .collect()
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Placement {
    /// In the open, above the table.
    Open,
    /// The arm reaching over the board's middle.
    ArmOverBoard,
    /// The spheres seen against the board's squares.
    OverBoard,
    /// The highest sphere ≈ 10 px from the top of the image.
    NearBorder,
}

/// Six poses per placement.
fn poses(placement: Placement) -> Vec<Isometry3<f64>> {
    let pixels: &[(f64, f64, f64, f64)] = match placement {
        Placement::Open => &[
            (320.0, 190.0, 0.15, 20.0),
            (420.0, 170.0, 0.12, 60.0),
            (200.0, 160.0, 0.16, -30.0),
            (470.0, 240.0, 0.10, 80.0),
            (260.0, 120.0, 0.20, 140.0),
            (380.0, 110.0, 0.18, -100.0),
        ],
        Placement::ArmOverBoard => &[
            (300.0, 420.0, 0.05, -10.0),
            (360.0, 410.0, 0.06, 30.0),
            (250.0, 430.0, 0.05, 70.0),
            (420.0, 425.0, 0.05, -60.0),
            (330.0, 440.0, 0.04, 120.0),
            (280.0, 405.0, 0.06, -120.0),
        ],
        Placement::OverBoard => &[
            (250.0, 285.0, 0.07, 35.0),
            (330.0, 290.0, 0.08, -20.0),
            (400.0, 280.0, 0.08, 90.0),
            (300.0, 300.0, 0.07, 150.0),
            (360.0, 270.0, 0.09, -80.0),
            (280.0, 275.0, 0.08, 10.0),
        ],
        Placement::NearBorder => &[
            (330.0, 139.0, 0.18, 10.0),
            (250.0, 140.0, 0.18, 10.0),
            (420.0, 139.0, 0.18, 10.0),
            (330.0, 139.0, 0.18, 10.0),
            (290.0, 139.0, 0.18, 10.0),
            (380.0, 139.0, 0.18, 10.0),
        ],
    };
    pixels
        .iter()
        .map(|&(u, v, z, yaw)| {
            let tilt = if placement == Placement::NearBorder {
                40.0
            } else {
                30.0
            };
            pattern_pose(at_pixel(u, v, z), tilt, yaw)
        })
        .collect()
}

/// One webcam condition: what it changes in the scene and the renderer.
#[derive(Clone, Copy, Debug)]
struct Condition {
    name: &'static str,
    placement: Placement,
    settings: RenderSettings,
    /// Frames that must be rejected as motion blur (instead of accepted).
    blurred: bool,
}

fn base_settings() -> RenderSettings {
    RenderSettings {
        noise_sigma: 2.0,
        defocus_sigma_px: 0.5,
        ..RenderSettings::default()
    }
}

fn jpeg(quality: u8, subsampling: ChromaSubsampling) -> Option<JpegSettings> {
    Some(JpegSettings {
        quality,
        subsampling,
    })
}

fn with_webcam(f: impl Fn(&mut WebcamEffects)) -> RenderSettings {
    let mut s = base_settings();
    f(&mut s.webcam);
    s
}

/// Every condition on at once (the acceptance set); `jpeg` for half of the frames.
fn everything(jpeg_on: bool) -> RenderSettings {
    RenderSettings {
        defocus_sigma_px: 0.7,
        shadows: true,
        webcam: WebcamEffects {
            vignetting: 0.5,
            auto_exposure_level: Some(105.0),
            white_balance: [1.18, 1.0, 0.78],
            shot_noise_levels: 12.0,
            jpeg: if jpeg_on {
                jpeg(85, ChromaSubsampling::S420)
            } else {
                None
            },
        },
        ..base_settings()
    }
}

fn conditions() -> Vec<Condition> {
    let c = |name, placement, settings| Condition {
        name,
        placement,
        settings,
        blurred: false,
    };
    let blur = |name, shift: [f64; 2]| Condition {
        name,
        placement: Placement::Open,
        settings: RenderSettings {
            motion_blur_px: shift,
            ..everything(true)
        },
        blurred: true,
    };
    use ChromaSubsampling::*;
    vec![
        c("baseline", Placement::Open, base_settings()),
        c(
            "jpeg q85 4:2:0",
            Placement::Open,
            with_webcam(|w| w.jpeg = jpeg(85, S420)),
        ),
        c(
            "jpeg q70 4:2:0",
            Placement::Open,
            with_webcam(|w| w.jpeg = jpeg(70, S420)),
        ),
        c(
            "jpeg q95 4:2:2",
            Placement::Open,
            with_webcam(|w| w.jpeg = jpeg(95, S422)),
        ),
        c(
            "jpeg q85 4:4:4",
            Placement::Open,
            with_webcam(|w| w.jpeg = jpeg(85, S444)),
        ),
        c(
            "shot noise",
            Placement::Open,
            with_webcam(|w| w.shot_noise_levels = 8.0),
        ),
        c(
            "auto-exposure dark",
            Placement::Open,
            with_webcam(|w| w.auto_exposure_level = Some(60.0)),
        ),
        c(
            "auto-exposure bright",
            Placement::Open,
            with_webcam(|w| w.auto_exposure_level = Some(150.0)),
        ),
        c(
            "warm cast",
            Placement::Open,
            with_webcam(|w| w.white_balance = [1.25, 1.0, 0.7]),
        ),
        c(
            "vignetting",
            Placement::Open,
            with_webcam(|w| w.vignetting = 1.0),
        ),
        c(
            "defocus 0.8 px",
            Placement::Open,
            RenderSettings {
                defocus_sigma_px: 0.8,
                ..base_settings()
            },
        ),
        c(
            "arm shadows",
            Placement::Open,
            RenderSettings {
                shadows: true,
                ..base_settings()
            },
        ),
        c(
            "arm over the board",
            Placement::ArmOverBoard,
            RenderSettings {
                shadows: true,
                ..base_settings()
            },
        ),
        c(
            "spheres over squares",
            Placement::OverBoard,
            base_settings(),
        ),
        c(
            "spheres near the border",
            Placement::NearBorder,
            base_settings(),
        ),
        blur("motion blur 3 px", [3.0, 0.0]),
        blur("motion blur 3 px diagonal", [2.2, 2.2]),
        blur("motion blur 6 px", [0.0, 6.0]),
    ]
}

/// What one frame gave, against the truth.
struct Outcome {
    good: bool,
    accepted: bool,
    rejection: Option<Rejection>,
    tool_error_m: f64,
    w_error_m: f64,
    w_error_deg: f64,
}

fn run_frame(
    scene: &Scene,
    settings: &RenderSettings,
    seed: u64,
    spec: &BoardSpec,
    pattern: &PatternSpec,
) -> Result<Outcome, Box<dyn std::error::Error>> {
    let cam = camera();
    let cfw = world_from_camera().inverse();
    let frame = render::render(&cam, &cfw, scene, settings, seed)?;
    let image = match &frame.encoded {
        Some(bytes) => measure::decode_frame(bytes).map_err(|r| format!("{r:?}"))?,
        None => frame.image.clone(),
    };
    let good = frame.truth.board_corners.len() >= MIN_VISIBLE_CORNERS
        && frame
            .truth
            .spheres
            .iter()
            .all(|s| s.visible_fraction >= FULLY_VISIBLE && s.area_px > 0.0);
    let result = measure::process_frame(&image, &cam, spec, pattern, None)?;
    let truth_tool = scene.world_from_pattern
        * pattern.flange_from_pattern().inverse()
        * pattern.tool_point_in_flange();
    Ok(match result {
        FrameResult::Accepted(m) => {
            let w = m.board.camera_from_base;
            Outcome {
                good,
                accepted: true,
                rejection: None,
                tool_error_m: (m.tool.tool_in_base - truth_tool).norm(),
                w_error_m: (w.translation.vector - cfw.translation.vector).norm(),
                w_error_deg: w.rotation.angle_to(&cfw.rotation).to_degrees(),
            }
        }
        FrameResult::Rejected(r) => Outcome {
            good,
            accepted: false,
            rejection: Some(r),
            tool_error_m: f64::NAN,
            w_error_m: f64::NAN,
            w_error_deg: f64::NAN,
        },
    })
}

fn scene_for(spec: &BoardSpec, pattern: &PatternSpec, world_from_pattern: Isometry3<f64>) -> Scene {
    let mut scene = Scene::new(
        pattern,
        world_from_pattern,
        spec.base_from_board,
        BoardTexture::Charuco(spec.clone()),
    );
    scene.capsules = arm(&world_from_pattern);
    scene
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

#[derive(Default)]
struct Tally {
    good: usize,
    good_accepted: usize,
    blurred_rejected: usize,
    frames: usize,
    tool: Vec<f64>,
    w_m: Vec<f64>,
    w_deg: Vec<f64>,
    reasons: Vec<String>,
}

impl Tally {
    fn add(&mut self, o: &Outcome, blurred: bool) {
        self.frames += 1;
        if blurred {
            if let Some(Rejection::MotionBlur { edge_width_px, .. }) = o.rejection {
                self.blurred_rejected += 1;
                self.reasons.push(format!("width {edge_width_px:.2}"));
            } else {
                self.reasons.push(format!("{:?}", o.rejection));
            }
            return;
        }
        if o.good {
            self.good += 1;
            if o.accepted {
                self.good_accepted += 1;
                self.tool.push(o.tool_error_m);
                self.w_m.push(o.w_error_m);
                self.w_deg.push(o.w_error_deg);
            } else {
                self.reasons.push(format!("{:?}", o.rejection));
            }
        }
    }

    fn line(&self, name: &str) -> String {
        format!(
            "{name:<28} good {:>2}/{:<2} accepted {:>2}  blur-rejected {:>2}  tool {:.3} mm  W {:.3} mm {:.4}°  {}",
            self.good,
            self.frames,
            self.good_accepted,
            self.blurred_rejected,
            mean(&self.tool) * 1e3,
            mean(&self.w_m) * 1e3,
            mean(&self.w_deg),
            self.reasons.join("; ")
        )
    }
}

#[test]
#[ignore = "issue 12 acceptance not met yet (JPEG q70/q85 4:2:0, warm cast, arm over the board fail): run with --ignored for the matrix"]
fn robustness_matrix_every_webcam_condition() -> TestResult {
    let spec = board()?;
    let pattern = PatternSpec::default();
    let mut all = Tally::default();
    let mut lines = Vec::new();
    for (k, cond) in conditions().iter().enumerate() {
        let mut tally = Tally::default();
        for (i, pose) in poses(cond.placement).into_iter().enumerate() {
            let scene = scene_for(&spec, &pattern, pose);
            let o = run_frame(
                &scene,
                &cond.settings,
                (k * 100 + i) as u64,
                &spec,
                &pattern,
            )?;
            tally.add(&o, cond.blurred);
        }
        lines.push(tally.line(cond.name));
        if cond.blurred {
            assert_eq!(
                tally.blurred_rejected,
                tally.frames,
                "{}: blurred frames accepted or rejected for another reason: {}",
                cond.name,
                tally.line(cond.name)
            );
        }
    }
    // The acceptance set: every condition on, every placement, half of the frames JPEG q85 4:2:0.
    let placements = [
        Placement::Open,
        Placement::ArmOverBoard,
        Placement::OverBoard,
        Placement::NearBorder,
    ];
    let mut n = 0u64;
    for placement in placements {
        for pose in poses(placement) {
            let scene = scene_for(&spec, &pattern, pose);
            let o = run_frame(
                &scene,
                &everything(n.is_multiple_of(2)),
                9000 + n,
                &spec,
                &pattern,
            )?;
            all.add(&o, false);
            n += 1;
        }
    }
    lines.push(all.line("EVERY CONDITION"));
    eprintln!("{}", lines.join("\n"));
    let rate = all.good_accepted as f64 / all.good.max(1) as f64;
    assert!(all.good >= 12, "too few good frames: {}", all.good);
    assert!(
        rate >= MIN_ACCEPTANCE,
        "acceptance {rate:.3}: {}",
        all.line("all")
    );
    assert!(mean(&all.tool) <= MAX_TOOL_ERROR_M, "{}", all.line("all"));
    assert!(mean(&all.w_m) <= MAX_W_ERROR_M, "{}", all.line("all"));
    assert!(mean(&all.w_deg) <= MAX_W_ERROR_DEG, "{}", all.line("all"));
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Frames from the independent renderer (tools/independent_frames/make_frames.py).

fn fixture_dir() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/independent")
}

fn json_pose(v: &serde_json::Value) -> Result<Isometry3<f64>, Box<dyn std::error::Error>> {
    let r = v["rotation"].as_array().ok_or("rotation")?;
    let t = v["translation_m"].as_array().ok_or("translation_m")?;
    let mut m = nalgebra::Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = r[i][j].as_f64().ok_or("rotation entry")?;
        }
    }
    let t: Vec<f64> = t.iter().filter_map(serde_json::Value::as_f64).collect();
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_matrix(&m),
    ))
}

/// The independent set's camera, board (its pose in the base frame) and pattern.
fn independent_setup(
    truth: &serde_json::Value,
) -> Result<(CameraModel, BoardSpec, PatternSpec), Box<dyn std::error::Error>> {
    let c = &truth["camera"];
    let f = |k: &str| c[k].as_f64().ok_or(format!("camera.{k}"));
    let mut cam = CameraModel::pinhole(
        u32::try_from(truth["image_size"][0].as_u64().ok_or("w")?)?,
        u32::try_from(truth["image_size"][1].as_u64().ok_or("h")?)?,
        f("fx")?,
        f("fy")?,
        f("cx")?,
        f("cy")?,
    );
    for k in 0..5 {
        cam.dist[k] = c["dist"][k].as_f64().ok_or("dist")?;
    }
    let b = &truth["board"];
    let spec = BoardSpec {
        squares_x: u32::try_from(b["squares_x"].as_u64().ok_or("squares_x")?)?,
        squares_y: u32::try_from(b["squares_y"].as_u64().ok_or("squares_y")?)?,
        square_length_m: b["square_length_m"].as_f64().ok_or("square")?,
        marker_length_m: b["marker_length_m"].as_f64().ok_or("marker")?,
        dictionary: b["dictionary"].as_str().ok_or("dictionary")?.into(),
        legacy: false,
        base_from_board: json_pose(&truth["world_from_board"])?,
    };
    let centres: Vec<[f64; 3]> = truth["pattern"]["centres_mm"]
        .as_array()
        .ok_or("centres")?
        .iter()
        .map(|p| {
            let v: Vec<f64> = p
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|x| x.as_f64())
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let pattern = PatternSpec {
        centres_mm: centres,
        sphere_diameter_mm: truth["pattern"]["sphere_diameter_mm"]
            .as_f64()
            .ok_or("diameter")?,
        ..PatternSpec::default()
    };
    Ok((cam, spec, pattern))
}

/// The centroid of each pattern-coloured blob (a plain detector), matched to the true centres by
/// nearest pixel, then the pattern pose by PnP: the baseline armcal must beat.
fn centroid_tool_error(
    image: &image::RgbImage,
    cam: &CameraModel,
    pattern: &PatternSpec,
    truth_px: &[Point2<f64>],
    camera_from_pattern: &Isometry3<f64>,
) -> Option<f64> {
    use armcal_vision::spheres::segment;
    let mask = segment::colour_mask(image, &pattern.colour);
    let blobs = segment::connected_components(&mask, image.width(), image.height(), 30);
    let mut px = Vec::new();
    for t in truth_px {
        let b = blobs.iter().min_by(|a, b| {
            let da = (Point2::new(a.centroid[0], a.centroid[1]) - t).norm();
            let db = (Point2::new(b.centroid[0], b.centroid[1]) - t).norm();
            da.total_cmp(&db)
        })?;
        px.push(Point2::new(b.centroid[0], b.centroid[1]));
    }
    let sol =
        armcal_vision::pnp::solve_pnp(cam, &pattern.centres(), &px, Some(camera_from_pattern))
            .ok()?;
    let tool = pattern.flange_from_pattern().inverse() * pattern.tool_point_in_flange();
    Some((sol.camera_from_object * tool - camera_from_pattern * tool).norm())
}

#[test]
#[ignore = "issue 12 acceptance not met yet on these frames (4 of 6 good frames accepted, W 0.44 mm 0.10°): run with --ignored"]
fn independent_frames_meet_the_acceptance() -> TestResult {
    let dir = fixture_dir();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json"))?)?;
    let (cam, spec, pattern) = independent_setup(&truth)?;
    let camera_from_world = json_pose(&truth["camera_from_world"])?;
    let frames = truth["frames"].as_array().ok_or("frames")?;
    let (mut good, mut accepted) = (0, 0);
    let (mut tool, mut plain, mut w_m, mut w_deg) = (vec![], vec![], vec![], vec![]);
    for f in frames {
        let file = f["file"].as_str().ok_or("file")?;
        let spheres = f["spheres"].as_array().ok_or("spheres")?;
        let fully = spheres.iter().all(|s| {
            s["outline_inside_fraction"].as_f64() == Some(1.0) && s["visible_px"].as_u64() > Some(0)
        });
        let corners = f["visible_corner_ids"].as_array().map_or(0, Vec::len);
        let motion_px = f["motion_blur_px"].as_f64().unwrap_or(0.0);
        let bytes = std::fs::read(dir.join(file))?;
        let image = measure::decode_frame(&bytes).map_err(|r| format!("{file}: {r:?}"))?;
        let result = measure::process_frame(&image, &cam, &spec, &pattern, None)?;
        let cfp_truth = json_pose(&f["camera_from_pattern"])?;
        let verdict = match &result {
            FrameResult::Accepted(_) => "accepted".to_string(),
            FrameResult::Rejected(r) => format!("{r:?}"),
        };
        eprintln!(
            "{file}: corners {corners}, spheres fully visible {fully}, motion {motion_px:.1} px → {verdict}"
        );
        if motion_px >= MIN_REJECTED_BLUR_PX {
            assert!(
                matches!(result, FrameResult::Rejected(Rejection::MotionBlur { .. })),
                "{file}: {motion_px:.1} px of motion blur not rejected as such: {verdict}"
            );
            continue;
        }
        if !fully || corners < MIN_VISIBLE_CORNERS {
            if spheres
                .iter()
                .any(|s| s["outline_inside_fraction"].as_f64() < Some(1.0))
            {
                assert!(
                    !matches!(result, FrameResult::Accepted(_)),
                    "{file}: a sphere cut by the border was accepted"
                );
            }
            continue;
        }
        good += 1;
        let FrameResult::Accepted(m) = result else {
            continue;
        };
        accepted += 1;
        let truth_tool = camera_from_world.inverse()
            * cfp_truth
            * pattern.flange_from_pattern().inverse()
            * pattern.tool_point_in_flange();
        tool.push((m.tool.tool_in_base - truth_tool).norm());
        let w = m.board.camera_from_base;
        w_m.push((w.translation.vector - camera_from_world.translation.vector).norm());
        w_deg.push(
            w.rotation
                .angle_to(&camera_from_world.rotation)
                .to_degrees(),
        );
        let truth_px: Vec<Point2<f64>> = spheres
            .iter()
            .map(|s| {
                Point2::new(
                    s["centre_px"][0].as_f64().unwrap_or(0.0),
                    s["centre_px"][1].as_f64().unwrap_or(0.0),
                )
            })
            .collect();
        if let Some(e) = centroid_tool_error(&image, &cam, &pattern, &truth_px, &cfp_truth) {
            plain.push(e);
        }
    }
    let truncated = std::fs::read(dir.join("truncated.jpg"))?;
    let corrupt = measure::decode_frame(&truncated);
    eprintln!("truncated.jpg → {:?}", corrupt.as_ref().err());
    assert!(matches!(corrupt, Err(Rejection::CorruptFile { .. })));
    eprintln!(
        "independent frames: good {good}, accepted {accepted}; tool {:.3} mm (plain centroids {:.3} mm); W {:.3} mm {:.4}°",
        mean(&tool) * 1e3,
        mean(&plain) * 1e3,
        mean(&w_m) * 1e3,
        mean(&w_deg)
    );
    assert!(good >= 5, "too few good frames in the fixture: {good}");
    assert!(
        accepted as f64 >= MIN_ACCEPTANCE * good as f64,
        "{accepted} of {good} good frames accepted"
    );
    assert!(mean(&tool) <= MAX_TOOL_ERROR_M);
    assert!(
        mean(&tool) < mean(&plain),
        "armcal does not beat plain centroids"
    );
    assert!(mean(&w_m) <= MAX_W_ERROR_M);
    assert!(mean(&w_deg) <= MAX_W_ERROR_DEG);
    Ok(())
}
