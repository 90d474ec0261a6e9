//! The simulated camera that renders frames: for each joint state the true arm carries the sphere
//! pattern, the renderer draws the table board, the pattern and the arm body as the webcam would see
//! them (noise, defocus, lens distortion), and the vision stage measures the tool from that image
//! alone (`M = W⁻¹·G`). Frames the vision rejects are rejected with its reason.

use armcal_kinematics::{Kinematics, Model, Tool};
use armcal_sim::render::{self, BoardTexture, Capsule, RenderSettings, Scene};
use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::measure::{FrameResult, process_frame};
use armcal_vision::pattern::PatternSpec;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::MeasureOutcome;
use crate::error::PipelineError;

/// Radius of the simulated arm links (a 3D-printed hobby arm), metres.
const LINK_RADIUS_M: f64 = 0.012;
/// Sphere images must stay this many sphere radii inside the image and apart from each other.
const VISIBILITY_MARGIN_RADII: f64 = 3.0;
/// Sphere centres must be at least this high above the table, metres.
const MIN_SPHERE_HEIGHT_M: f64 = 0.03;
/// Sight lines must clear a link by this many sphere radii (the nominal model is a few mm off).
const OCCLUSION_MARGIN: f64 = 1.0;
/// How far behind a sphere the sight line is kept clear, metres.
const SIGHT_BEYOND_M: f64 = 0.5;
/// Standard deviations of the predicted tool position added to the image and table margins.
pub const UNCERTAINTY_SIGMAS: f64 = 2.5;
/// Samples per segment in the distance between two segments.
const SEGMENT_SAMPLES: usize = 32;
/// Range of pattern distances the detector is specified for, metres.
const PATTERN_RANGE_M: (f64, f64) = (0.3, 0.9);

/// The bench: camera, its pose, the table board and the pattern.
#[derive(Debug, Clone)]
pub struct RenderedBench {
    /// Intrinsics (the Manus webcam with some distortion).
    pub camera: CameraModel,
    /// Camera pose in the world (= robot base) frame.
    pub world_from_camera: Isometry3<f64>,
    /// The table board; its `base_from_board` puts it on the table.
    pub board: BoardSpec,
    /// The sphere pattern on the flange.
    pub pattern: PatternSpec,
    /// Noise, blur and supersampling of the renderer.
    pub settings: RenderSettings,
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

impl RenderedBench {
    /// A webcam 0.6 m from the arm looking down at the workspace, a ChArUco board beside the base.
    pub fn default_bench() -> Result<Self, PipelineError> {
        let mut camera = CameraModel::manus_default();
        camera.dist = [-0.12, 0.06, 0.0008, -0.0005, 0.0];
        let board = BoardSpec::from_toml_str(
            "squares_x = 8\nsquares_y = 6\nsquare_length_m = 0.03\nmarker_length_m = 0.022\ndictionary = \"DICT_4X4_50\"\n[base_from_board]\nxyz_mm = [60.0, -120.0, 0.0]\nrpy_deg = [180.0, 0.0, 0.0]\n",
            std::path::Path::new("default bench board"),
        )
        .map_err(PipelineError::from)?;
        Ok(RenderedBench {
            camera,
            world_from_camera: look_at(
                Point3::new(0.15, -0.55, 0.45),
                Point3::new(0.15, -0.05, 0.08),
            ),
            board,
            pattern: PatternSpec::default(),
            settings: RenderSettings {
                noise_sigma: 2.0,
                defocus_sigma_px: 0.5,
                ..RenderSettings::default()
            },
        })
    }

    /// The flange pose of a model at `q` (the frame after the last row).
    fn world_from_flange(
        &self,
        k: &Kinematics,
        q: &[f64],
    ) -> Result<Isometry3<f64>, PipelineError> {
        let frames = k.frames(q)?;
        let n = k.model().rows.len();
        frames
            .get(n)
            .copied()
            .ok_or_else(|| PipelineError::InvalidInput {
                reason: "model has no flange frame".into(),
            })
    }

    /// The visibility check of a nominal model built within `tolerances`, its joints within the
    /// servo dead band `deadband_rad` (see [`VisibilityCheck`]).
    pub fn visibility_check(
        &self,
        nominal: &Model,
        tolerances: &armcal_sim::Tolerances,
        deadband_rad: f64,
    ) -> Result<VisibilityCheck, PipelineError> {
        let model = self.true_model_with_pattern_tool(nominal);
        let kinematics = Kinematics::new(&model)?;
        let param_std = kinematics
            .param_ids()
            .iter()
            .map(|&id| tolerances.half_range(&model, id) / 3f64.sqrt())
            .collect();
        Ok(VisibilityCheck {
            kinematics,
            param_std,
            joint_std: deadband_rad / 3f64.sqrt(),
        })
    }

    /// Whether the pattern is predicted well visible at `q` for the arm as it may be built: the
    /// checks of [`Self::visibility_failure`] with the image and table margins grown by
    /// [`UNCERTAINTY_SIGMAS`] times the predicted tool position's standard deviation.
    pub fn predicted_visible_with(
        &self,
        check: &VisibilityCheck,
        q: &[f64],
    ) -> Result<bool, PipelineError> {
        // Most candidates fail without any margin: no Jacobian for them.
        if self.visibility_failure(&check.kinematics, q)?.is_some() {
            return Ok(false);
        }
        let j = check.kinematics.jacobians(q)?;
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        for (k, s) in check.param_std.iter().enumerate() {
            let c = j.d_position_d_params.column(k);
            cov += c * c.transpose() * (s * s);
        }
        for k in 0..j.d_position_d_joints.ncols() {
            let c = j.d_position_d_joints.column(k);
            cov += c * c.transpose() * (check.joint_std * check.joint_std);
        }
        let sigma_m = cov.symmetric_eigenvalues().max().max(0.0).sqrt();
        let tool_in_camera =
            self.world_from_camera.inverse() * j.world_from_tool.translation.vector;
        let sigma_px = self.camera.fx * sigma_m / tool_in_camera.z.max(PATTERN_RANGE_M.0);
        Ok(self
            .visibility_failure_with_margins(
                &check.kinematics,
                q,
                UNCERTAINTY_SIGMAS * sigma_px,
                UNCERTAINTY_SIGMAS * sigma_m,
            )?
            .is_none())
    }

    /// Whether the nominal model predicts the pattern well visible at `q` (all spheres in the image with a
    /// margin, apart from each other, above the table, at a usable distance).
    pub fn predicted_visible(
        &self,
        nominal: &Kinematics,
        q: &[f64],
    ) -> Result<bool, PipelineError> {
        Ok(self.visibility_failure(nominal, q)?.is_none())
    }

    /// Why the model predicts the pattern not well visible at `q`, or `None` when it is.
    pub fn visibility_failure(
        &self,
        nominal: &Kinematics,
        q: &[f64],
    ) -> Result<Option<VisibilityFailure>, PipelineError> {
        self.visibility_failure_with_margins(nominal, q, 0.0, 0.0)
    }

    /// [`Self::visibility_failure`] with the image-border margin grown by `extra_px` and the table
    /// clearance by `extra_m`.
    fn visibility_failure_with_margins(
        &self,
        nominal: &Kinematics,
        q: &[f64],
        extra_px: f64,
        extra_m: f64,
    ) -> Result<Option<VisibilityFailure>, PipelineError> {
        let wfp = self.world_from_flange(nominal, q)? * self.pattern.flange_from_pattern();
        let cfw = self.world_from_camera.inverse();
        let r = self.pattern.radius();
        let mut px = Vec::new();
        for c in self.pattern.centres() {
            let w = wfp * c;
            let in_cam = cfw * w;
            if w.z < MIN_SPHERE_HEIGHT_M + extra_m {
                return Ok(Some(VisibilityFailure::NearTable));
            }
            if in_cam.z < PATTERN_RANGE_M.0 || in_cam.z > PATTERN_RANGE_M.1 {
                return Ok(Some(VisibilityFailure::OutOfRange));
            }
            let Some(p) = self.camera.project(&in_cam) else {
                return Ok(Some(VisibilityFailure::OutsideImage));
            };
            let r_px = self.camera.fx * r / in_cam.z;
            if !self
                .camera
                .contains(&p, VISIBILITY_MARGIN_RADII * r_px + extra_px)
            {
                return Ok(Some(VisibilityFailure::OutsideImage));
            }
            if px.iter().any(|(o, ro): &(nalgebra::Point2<f64>, f64)| {
                (p - o).norm() < VISIBILITY_MARGIN_RADII * r_px.max(*ro)
            }) {
                return Ok(Some(VisibilityFailure::SpheresOverlap));
            }
            px.push((p, r_px));
        }
        // Not hidden by the arm: the sight line to each sphere keeps clear of every link.
        let eye = Point3::from(self.world_from_camera.translation.vector);
        let links = self.links(nominal, q)?;
        for c in self.pattern.centres() {
            let s = wfp * c;
            // A link in front hides the sphere; one just behind it touches its outline in the image, and the
            // detector no longer sees a clean sphere either: keep the whole sight line clear, and beyond.
            let beyond = s + (s - eye).normalize() * SIGHT_BEYOND_M;
            for (a, b) in &links {
                if segment_distance(&eye, &beyond, a, b)
                    < LINK_RADIUS_M + r * (1.0 + OCCLUSION_MARGIN)
                {
                    return Ok(Some(VisibilityFailure::HiddenByArm));
                }
            }
        }
        Ok(None)
    }

    /// The arm's link segments (joint origins in the world) of a model at `q`.
    fn links(
        &self,
        k: &Kinematics,
        q: &[f64],
    ) -> Result<Vec<(Point3<f64>, Point3<f64>)>, PipelineError> {
        let frames = k.frames(q)?;
        let n = k.model().rows.len().min(frames.len().saturating_sub(1));
        Ok(frames[..=n]
            .windows(2)
            .map(|w| {
                (
                    Point3::from(w[0].translation.vector),
                    Point3::from(w[1].translation.vector),
                )
            })
            .filter(|(a, b)| (b - a).norm() > 1e-6)
            .collect())
    }

    /// The true model the bench measures: the pattern's tool point on the true flange.
    pub fn true_model_with_pattern_tool(&self, truth: &Model) -> Model {
        let mut t = truth.clone();
        let p = self.pattern.tool_point_in_flange();
        t.tool = Tool::Point([p.x, p.y, p.z]);
        t
    }

    /// Renders the frame of an arm at `q`.
    pub fn render(
        &self,
        arm: &Kinematics,
        q: &[f64],
        seed: u64,
    ) -> Result<render::RenderedFrame, PipelineError> {
        self.render_with_boxes(arm, q, seed, &[])
    }

    /// Renders the frame of an arm at `q` with boxes on the table (e.g. the grasping cube).
    pub fn render_with_boxes(
        &self,
        arm: &Kinematics,
        q: &[f64],
        seed: u64,
        boxes: &[render::Cuboid],
    ) -> Result<render::RenderedFrame, PipelineError> {
        let wff = self.world_from_flange(arm, q)?;
        let mut scene = Scene::new(
            &self.pattern,
            wff * self.pattern.flange_from_pattern(),
            self.board.base_from_board,
            BoardTexture::Charuco(self.board.clone()),
        );
        for (a, b) in self.links(arm, q)? {
            scene.capsules.push(Capsule {
                a,
                b,
                radius: LINK_RADIUS_M,
                albedo: render::scene::ARM_GREY,
            });
        }
        scene.boxes.extend_from_slice(boxes);
        Ok(render::render(
            &self.camera,
            &self.world_from_camera.inverse(),
            &scene,
            &self.settings,
            seed,
        )?)
    }

    /// Renders the frame of an arm at `q` into a PNG file.
    pub fn render_to_file(
        &self,
        arm: &Kinematics,
        q: &[f64],
        seed: u64,
        path: &std::path::Path,
    ) -> Result<(), PipelineError> {
        let frame = self.render(arm, q, seed)?;
        frame
            .image
            .save(path)
            .map_err(|e| PipelineError::InvalidInput {
                reason: format!("{}: {e}", path.display()),
            })
    }

    /// Writes what `armcal detect` needs to process this bench's frames into `dir`: `camera.yaml`
    /// (OpenCV), `board.toml` and `pattern.toml`.
    pub fn write_setup_files(&self, dir: &std::path::Path) -> Result<(), PipelineError> {
        let io = |path: std::path::PathBuf| {
            move |e: std::io::Error| PipelineError::InvalidInput {
                reason: format!("{}: {e}", path.display()),
            }
        };
        std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
        armcal_vision::intrinsics::save_intrinsics(
            &dir.join("camera.yaml"),
            &self.camera,
            armcal_vision::intrinsics::IntrinsicsFormat::OpenCvYaml,
        )?;
        let board = dir.join("board.toml");
        std::fs::write(&board, self.board.to_toml()?).map_err(io(board.clone()))?;
        let pattern = dir.join("pattern.toml");
        std::fs::write(&pattern, self.pattern.to_toml_string()?).map_err(io(pattern.clone()))?;
        Ok(())
    }

    /// Renders the frame of the true arm at `q` and measures the tool from it.
    pub fn measure(
        &self,
        truth: &Kinematics,
        q: &[f64],
        seed: u64,
    ) -> Result<MeasureOutcome, PipelineError> {
        self.measure_saving(truth, q, seed, None)
    }

    /// [`Self::measure`], also writing the rendered frame to `save` (PNG) when given.
    pub fn measure_saving(
        &self,
        truth: &Kinematics,
        q: &[f64],
        seed: u64,
        save: Option<&std::path::Path>,
    ) -> Result<MeasureOutcome, PipelineError> {
        let frame = self.render(truth, q, seed)?;
        if let Some(path) = save {
            frame
                .image
                .save(path)
                .map_err(|e| PipelineError::InvalidInput {
                    reason: format!("{}: {e}", path.display()),
                })?;
        }
        Ok(outcome_of(process_frame(
            &frame.image,
            &self.camera,
            &self.board,
            &self.pattern,
            None,
        )?))
    }
}

/// A nominal model with the uncertainty of the arm it stands for: the visibility check of
/// [`RenderedBench::predicted_visible_with`] (the margin for the model's uncertainty).
#[derive(Debug, Clone)]
pub struct VisibilityCheck {
    /// The nominal model, its tool at the pattern's tool point.
    kinematics: Kinematics,
    /// Standard deviation of each parameter (model order), from the build tolerances.
    param_std: Vec<f64>,
    /// Standard deviation of each joint (the servo dead band).
    joint_std: f64,
}

/// Why a pose is predicted not to give a clean view of the pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VisibilityFailure {
    /// A sphere is too close to the table.
    NearTable,
    /// The pattern is nearer or further than the detector's range.
    OutOfRange,
    /// A sphere is outside the image or too close to its edge.
    OutsideImage,
    /// Two spheres' images are too close (one may hide the other).
    SpheresOverlap,
    /// An arm link is near the sight line to a sphere.
    HiddenByArm,
}

/// The simulated webcam of a capture on the simulated rig: each call renders the frame of the true
/// arm `truth` (its tool at the pattern, see [`RenderedBench::true_model_with_pattern_tool`]) where
/// the rig really is (`probe`, not the encoder reading the capture passes in) and measures it.
/// With `save_dir`, every frame is also kept there as `frameNNNNNN.png`, numbered on from the
/// frames already in it (so a resumed session loses none); frame seeds start at `seed`.
pub fn rendered_measurement(
    bench: RenderedBench,
    truth: &Model,
    probe: armcal_sim::rig::RigProbe,
    seed: u64,
    save_dir: Option<std::path::PathBuf>,
) -> Result<impl FnMut(&[f64]) -> Result<MeasureOutcome, PipelineError> + use<>, PipelineError> {
    let kt = Kinematics::new(truth)?;
    let mut saved = match &save_dir {
        Some(dir) => count_frames(dir)?,
        None => 0,
    };
    let mut frame = seed.wrapping_add(saved as u64);
    Ok(move |_q_read: &[f64]| {
        frame = frame.wrapping_add(1);
        let q = probe.true_joints();
        match &save_dir {
            Some(dir) => {
                saved += 1;
                let path = dir.join(format!("frame{saved:06}.png"));
                bench.measure_saving(&kt, &q, frame, Some(&path))
            }
            None => bench.measure(&kt, &q, frame),
        }
    })
}

/// A capture's measurement from the vision stage's verdict on a frame.
pub fn outcome_of(result: FrameResult) -> MeasureOutcome {
    match result {
        FrameResult::Accepted(m) => MeasureOutcome::Accepted {
            position_m: m.tool.tool_in_base,
            covariance: Some(m.tool.tool_covariance),
            quality: Some(m.pattern.rms_px),
        },
        FrameResult::Rejected(r) => MeasureOutcome::Rejected {
            reason: format!("{r:?}"),
        },
    }
}

/// Creates `dir` if needed and counts the PNG frames already in it (a resumed session numbers on).
pub fn count_frames(dir: &std::path::Path) -> Result<usize, PipelineError> {
    let io = |e: std::io::Error| PipelineError::InvalidInput {
        reason: format!("{}: {e}", dir.display()),
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    Ok(std::fs::read_dir(dir)
        .map_err(io)?
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png"))
        })
        .count())
}

/// What a rendered capture gathered.
#[derive(Debug, Clone)]
pub struct RenderedCapture {
    /// Accepted measurements (commanded joints, measured tool position with covariance).
    pub data: armcal_kinematics::Dataset,
    /// Frames rendered.
    pub frames: usize,
    /// Rejections by reason (the reason's variant name) and count.
    pub rejections: Vec<(String, usize)>,
}

/// Random joint states within the limits whose pattern the nominal model predicts visible; the true arm
/// (with its servo dead band) goes there, each frame is rendered and measured.
pub fn capture_rendered(
    bench: &RenderedBench,
    nominal: &Model,
    truth: &Model,
    n_poses: usize,
    deadband_rad: f64,
    seed: u64,
) -> Result<RenderedCapture, PipelineError> {
    use rand::{Rng, SeedableRng};
    let kn = Kinematics::new(nominal)?;
    let kt = Kinematics::new(truth)?;
    let limits = nominal.joint_limits();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut poses = Vec::with_capacity(n_poses);
    let mut tries = 0;
    while poses.len() < n_poses && tries < 1000 * n_poses.max(1) {
        tries += 1;
        let q: Vec<f64> = limits
            .iter()
            .map(|&(lo, hi)| {
                if hi > lo {
                    rng.random_range(lo..=hi)
                } else {
                    lo
                }
            })
            .collect();
        if bench.predicted_visible(&kn, &q)? {
            poses.push(q);
        }
    }
    capture_rendered_poses(bench, &kt, &poses, deadband_rad, seed)
}

/// The true arm (with its servo dead band) goes to each of `poses`; each frame is rendered and measured,
/// and paired with the joints the encoders read back there (4096 counts per turn).
pub fn capture_rendered_poses(
    bench: &RenderedBench,
    truth: &Kinematics,
    poses: &[Vec<f64>],
    deadband_rad: f64,
    seed: u64,
) -> Result<RenderedCapture, PipelineError> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5a5a);
    let mut data = armcal_kinematics::Dataset::default();
    let mut rejections: Vec<(String, usize)> = Vec::new();
    let mut frames = 0;
    for q in poses {
        let reached: Vec<f64> = q
            .iter()
            .map(|v| v + rng.random_range(-deadband_rad..=deadband_rad))
            .collect();
        frames += 1;
        let frame_seed = seed.wrapping_mul(1000).wrapping_add(frames as u64);
        // What the servos' encoders read back (as `armcal capture --joints read` records).
        let step = armcal_sim::rig::RigConfig::DEFAULT_ENCODER_RESOLUTION_RAD;
        let read: Vec<f64> = reached.iter().map(|v| (v / step).round() * step).collect();
        match bench.measure(truth, &reached, frame_seed)? {
            MeasureOutcome::Accepted {
                position_m,
                covariance,
                ..
            } => {
                let mut m = armcal_kinematics::Measurement::position(read, position_m);
                m.covariance = covariance;
                data.measurements.push(m);
            }
            MeasureOutcome::Rejected { reason } => {
                let key = reason
                    .split([' ', '{', '('])
                    .next()
                    .unwrap_or("?")
                    .to_string();
                match rejections.iter_mut().find(|(k, _)| *k == key) {
                    Some((_, n)) => *n += 1,
                    None => rejections.push((key, 1)),
                }
            }
        }
    }
    Ok(RenderedCapture {
        data,
        frames,
        rejections,
    })
}

/// Distance between segments `p0–p1` and `q0–q1` (sampled along the first, exact to the second).
fn segment_distance(p0: &Point3<f64>, p1: &Point3<f64>, q0: &Point3<f64>, q1: &Point3<f64>) -> f64 {
    let d = q1 - q0;
    let len2 = d.norm_squared().max(f64::MIN_POSITIVE);
    (0..=SEGMENT_SAMPLES)
        .map(|i| {
            let p = p0 + (p1 - p0) * (i as f64 / SEGMENT_SAMPLES as f64);
            let t = ((p - q0).dot(&d) / len2).clamp(0.0, 1.0);
            (p - (q0 + d * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}
