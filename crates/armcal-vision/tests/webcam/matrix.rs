//! The robustness matrix on armcal-sim's renderer, every webcam condition.

use super::*;
use armcal_vision::decode::ChromaSampling;

pub(super) fn camera() -> CameraModel {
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
pub(super) fn world_from_camera() -> Isometry3<f64> {
    look_at(
        Point3::new(0.16, -0.58, 0.42),
        Point3::new(0.17, -0.14, 0.03),
    )
}

pub(super) fn board() -> Result<BoardSpec, armcal_vision::VisionError> {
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
pub(super) enum Placement {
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
pub(super) fn poses(placement: Placement) -> Vec<Isometry3<f64>> {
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

pub(super) fn base_settings() -> RenderSettings {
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

/// Whether a sphere's whole outline lies inside the image: the renderer's `visible_fraction`
/// counts only the pixels inside the image, so a sphere cut by the border is "fully visible" there.
fn outline_inside_image(cam: &CameraModel, s: &render::SphereTruth, radius_m: f64) -> bool {
    let Some(c) = s.centre_px else {
        return false;
    };
    let d = s.centre_in_camera.coords.norm();
    // Image radius of the sphere's outline, with room for its elongation off axis.
    let r_px = OUTLINE_MARGIN
        * cam.fx.max(cam.fy)
        * (radius_m / (d * d - radius_m * radius_m).max(1e-12).sqrt());
    let (w, h) = (
        f64::from(cam.width_px) - 1.0,
        f64::from(cam.height_px) - 1.0,
    );
    c.x - r_px >= 0.0 && c.y - r_px >= 0.0 && c.x + r_px <= w && c.y + r_px <= h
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
    let (image, chroma) = match &frame.encoded {
        Some(bytes) => measure::decode_frame_with_chroma(bytes).map_err(|r| format!("{r:?}"))?,
        None => (frame.image.clone(), ChromaSampling::Full),
    };
    let good = frame.truth.board_corners.len() >= MIN_VISIBLE_CORNERS
        && frame.truth.spheres.iter().all(|s| {
            s.visible_fraction >= FULLY_VISIBLE
                && s.area_px > 0.0
                && outline_inside_image(&cam, s, pattern.radius())
        });
    let result = measure::process_frame_with_chroma(&image, chroma, &cam, spec, pattern, None)?;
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

pub(super) fn scene_for(
    spec: &BoardSpec,
    pattern: &PatternSpec,
    world_from_pattern: Isometry3<f64>,
) -> Scene {
    let mut scene = Scene::new(
        pattern,
        world_from_pattern,
        spec.base_from_board,
        BoardTexture::Charuco(spec.clone()),
    );
    scene.capsules = arm(&world_from_pattern);
    scene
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
        eprintln!("{}", tally.line(cond.name));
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
