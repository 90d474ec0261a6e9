//! One place opens a rig, simulated or real: [`Rig::open`] returns the arm behind the safety layer
//! ([`Limited`]), what sees the tool ([`Sensor`]: a camera — a webcam, replayed frames or the
//! simulator's [`SimCamera`] — or the simulator's camera-less noise model), the vision setup, the stop
//! flag and, for a simulation, the truth. Capture and grasping take a [`Rig`] and run the same code
//! whatever it is.
//!
//! The measurement path: [`Sensor::measure_tool`] grabs a frame and runs the vision stage on it
//! (`process_frame_with_chroma`: board → W, spheres → G, `M = W⁻¹·G`); the noise model skips the frame and reports
//! the true tool position with the bench's camera noise. Either gives a [`MeasureOutcome`], which the
//! capture stage turns into a durable record.

use std::path::PathBuf;
use std::time::Duration;

use armcal_drivers::rig::RigFile;
use armcal_hw::body::KinematicsBody;
use armcal_hw::{
    Arm, Camera, Frame, GripperArm, JointLimit, JointLimits, Limited, OnFault, SafetyConfig,
    StopFlag, Workspace,
};
use armcal_kinematics::{ApproachTracker, Model};
use armcal_sim::rig::SimRig;
use armcal_sim::{Bench, NoiseSensor, SimArm, SimCamera, Table, Tolerances, ToolReading, TrueArm};
use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::decode::ChromaSampling;
use armcal_vision::measure::{FrameResult, process_frame_with_chroma};
use armcal_vision::pattern::PatternSpec;
use image::RgbImage;
use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::capture::{MeasureOutcome, RejectReason};
use crate::error::PipelineError;

mod saving;

use saving::SavingCamera;
pub use saving::count_frames;

/// Half-size of the box round the base the arm's body must stay in, metres (beyond the reach of every
/// arm armcal has a bench for, a UR5's 0.85 m and its 1 m high upright pose included: the table and
/// the joint limits are the real bounds).
pub const WORKSPACE_HALF_M: f64 = 2.0;
/// Clearance of the arm's body (joints and gripper centre, by the calibrated model) above the table
/// while grasping, metres: the 20 mm cube's centre is 10 mm up.
pub const GRASP_BODY_MARGIN_M: f64 = 0.005;
/// Distance kept from the joint limits while grasping, radians (1°, over twice a hobby servo's
/// 0.4° dead band): grasps far out and low need the joints near their limits.
pub const GRASP_JOINT_MARGIN_RAD: f64 = 0.0175;
/// Rendered frames of a simulated rig get noise seeds from `seed × this + frame number`.
const FRAME_SEED_FACTOR: u64 = 1_000_003;

/// What the vision stage needs to measure a frame.
#[derive(Debug, Clone)]
pub struct VisionSetup {
    /// The webcam's intrinsics.
    pub camera: CameraModel,
    /// The table board (its pose gives W).
    pub board: BoardSpec,
    /// The sphere pattern on the tool.
    pub pattern: PatternSpec,
}

impl VisionSetup {
    /// The vision files a rig file names. `image_size` (width, height in pixels) is the camera's
    /// image size for an intrinsics file that does not give one (Manus's `calibration.xml`); a size
    /// in the file wins.
    pub fn load(
        files: &armcal_drivers::rig::VisionFiles,
        image_size: Option<(u32, u32)>,
    ) -> Result<Self, PipelineError> {
        Ok(Self {
            camera: armcal_vision::intrinsics::load_intrinsics(&files.intrinsics, image_size)?,
            board: BoardSpec::load(&files.board)?,
            pattern: PatternSpec::load(&files.pattern)?,
        })
    }

    /// What a bench's camera sees.
    pub fn of_bench(bench: &Bench) -> Self {
        Self {
            camera: bench.camera.clone(),
            board: bench.board.clone(),
            pattern: bench.pattern.clone(),
        }
    }
}

/// Where the simulated arm's true model comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum SimTruthSource {
    /// The nominal model perturbed within `tolerances` (seeded), the tool at the pattern's tool point.
    Perturbed {
        /// Seed of the perturbation.
        seed: u64,
        /// Build tolerances.
        tolerances: Tolerances,
    },
    /// This model, as it is (e.g. a `truth.toml` of an earlier simulation).
    Model(Model),
}

/// A simulated rig.
#[derive(Debug, Clone)]
pub struct SimRigSpec {
    /// The nominal model (what the arm was built to).
    pub nominal: Model,
    /// The bench.
    pub bench: Bench,
    /// The true arm.
    pub truth: SimTruthSource,
    /// Where the arm rests at the start (default: the bench's rest pose, else the middle of the joint
    /// ranges).
    pub start: Option<Vec<f64>>,
    /// Seed of the servos (dead band, dropped packets) and of the camera noise.
    pub seed: u64,
    /// Render each frame and measure it with the vision stage; otherwise the camera-less noise model.
    pub render: bool,
    /// Real time each noise-model reading takes (to give a capture a duration; keep it to milliseconds).
    pub frame_delay: Duration,
}

impl SimRigSpec {
    /// A rendering rig of `nominal` on `bench` whose true arm is perturbed with the default
    /// tolerances from `seed`.
    pub fn new(nominal: &Model, bench: Bench, seed: u64) -> Self {
        Self {
            nominal: nominal.clone(),
            bench,
            truth: SimTruthSource::Perturbed {
                seed,
                tolerances: Tolerances::default(),
            },
            start: None,
            seed,
            render: true,
            frame_delay: Duration::ZERO,
        }
    }
}

/// Which rig to open.
#[derive(Debug, Clone)]
pub enum RigSpec {
    /// The simulated rig.
    Sim(Box<SimRigSpec>),
    /// A real rig described by a rig file (see [`armcal_drivers::rig`]).
    File(PathBuf),
}

/// How the opened arm is guarded, and what is kept.
#[derive(Debug, Clone)]
pub struct RigOptions {
    /// The model whose body the safety layer keeps clear of the table (and whose joint limits it uses).
    pub body: Model,
    /// How far above the table the body stays, metres.
    pub body_margin_m: f64,
    /// How far from the joint limits the targets stay, radians.
    pub joint_margin_rad: f64,
    /// Keep every grabbed frame in this folder as `frameNNNNNN.jpg` (the file a webcam sent) or
    /// `.png` (numbered on from those there).
    pub save_frames: Option<PathBuf>,
    /// What the safety layer does with the arm after a fault or a stop.
    pub on_fault: OnFault,
}

impl RigOptions {
    /// For a capture: the nominal body kept [`SafetyConfig::DEFAULT_BODY_MARGIN_M`] above the table.
    pub fn capture(nominal: &Model) -> Self {
        Self {
            body: nominal.clone(),
            body_margin_m: SafetyConfig::DEFAULT_BODY_MARGIN_M,
            joint_margin_rad: SafetyConfig::DEFAULT_JOINT_MARGIN_RAD,
            save_frames: None,
            on_fault: OnFault::Hold,
        }
    }

    /// For grasping: the gripper must come down to the cube, so the calibrated body (accurate
    /// enough for it) is kept only [`GRASP_BODY_MARGIN_M`] above the table, and the joints
    /// [`GRASP_JOINT_MARGIN_RAD`] from their limits.
    pub fn grasp(calibrated: &Model) -> Self {
        Self {
            body: calibrated.clone(),
            body_margin_m: GRASP_BODY_MARGIN_M,
            joint_margin_rad: GRASP_JOINT_MARGIN_RAD,
            save_frames: None,
            on_fault: OnFault::Hold,
        }
    }
}

/// What a simulation knows that a real rig does not.
#[derive(Debug, Clone)]
pub struct SimTruth {
    /// The bench.
    pub bench: Bench,
    /// The true arm (its model and where it really is).
    pub arm: TrueArm,
    /// The objects on the table.
    pub table: Table,
}

impl SimTruth {
    /// The true model.
    pub fn model(&self) -> &Model {
        self.arm.model()
    }
}

/// A measuring device that reports the tool position itself, without frames for the vision stage
/// (a laser tracker, a motion-capture system, or a test's stand-in).
pub trait Tracker: Send {
    /// One measurement of the tool, the arm having settled with its joints read back as `q_read`.
    fn measure_tool(&mut self, q_read: &[f64]) -> Result<MeasureOutcome, PipelineError>;
}

/// What sees the tool (and the cube).
pub enum Sensor {
    /// A camera: each measurement is a frame through the vision stage.
    Camera(Box<dyn Camera>),
    /// The simulator's camera-less stand-in: the true positions plus the bench's camera noise.
    NoiseModel(Box<NoiseSensor>),
    /// A device that measures the tool itself (it does not see the cube).
    Tracker(Box<dyn Tracker>),
}

/// An open rig (see the module docs).
pub struct Rig {
    /// The arm behind the safety layer.
    pub arm: Limited<Box<dyn GripperArm + Send>>,
    /// What sees the tool.
    pub sensor: Sensor,
    /// What the vision stage needs.
    pub vision: VisionSetup,
    /// The stop flag the arm checks (give a clone to the Ctrl-C handler).
    pub stop: StopFlag,
    /// Where the arm was found when the rig was opened.
    pub home: Vec<f64>,
    /// For a simulation, the truth.
    pub truth: Option<SimTruth>,
    /// The direction from which each joint approached its last commanded target (for backlash),
    /// followed over the moves a capture commands.
    pub approach: ApproachTracker,
}

/// A moment in a rig's time ([`Rig::now`]).
#[derive(Debug, Clone, Copy)]
pub enum RigInstant {
    /// On the simulated clock.
    Simulated(Duration),
    /// On the wall clock (hardware).
    Wall(std::time::Instant),
}

impl Rig {
    /// A start in the rig's time, for [`Rig::time_since`].
    pub fn now(&self) -> RigInstant {
        match &self.truth {
            Some(t) => RigInstant::Simulated(t.arm.clock().now()),
            None => RigInstant::Wall(std::time::Instant::now()),
        }
    }

    /// The rig's time since `start`: the simulated clock (moves at the rig's speed and acceleration
    /// limits, settling, pauses) for a simulated rig, the wall clock otherwise.
    pub fn time_since(&self, start: RigInstant) -> Duration {
        match (&self.truth, start) {
            (Some(t), RigInstant::Simulated(s)) => t.arm.clock().now().saturating_sub(s),
            (_, RigInstant::Wall(w)) => w.elapsed(),
            (None, RigInstant::Simulated(_)) => Duration::ZERO,
        }
    }

    /// Waits `d`: on the simulated clock for a simulated rig, for real otherwise.
    pub fn pause(&self, d: Duration) {
        match &self.truth {
            Some(t) => t.arm.clock().advance(d),
            None => std::thread::sleep(d),
        }
    }

    /// A rig of an arm opened elsewhere (a bus armcal has no rig file for, an emulator), guarded as
    /// `options` say at `max_speed_rad_s`, measured by `sensor`.
    pub fn from_parts(
        arm: Box<dyn GripperArm + Send>,
        max_speed_rad_s: f64,
        sensor: Sensor,
        vision: VisionSetup,
        options: &RigOptions,
    ) -> Result<Self, PipelineError> {
        let stop = StopFlag::new();
        let arm = guard(options, arm, max_speed_rad_s, &stop)?;
        Self::assemble(arm, sensor, vision, stop, None)
    }

    /// Opens the rig `spec`, guarded as `options` say.
    pub fn open(spec: &RigSpec, options: &RigOptions) -> Result<Self, PipelineError> {
        let stop = StopFlag::new();
        let mut saved = 0;
        if let Some(dir) = &options.save_frames {
            saved = count_frames(dir)?;
        }
        let (arm, sensor, vision, truth) = match spec {
            RigSpec::File(path) => {
                let file = RigFile::load(path)?;
                let n = options.body.n_joints();
                if file.joints.len() != n {
                    return Err(PipelineError::InvalidInput {
                        reason: format!(
                            "{}{}: {} joints (servos), but the model {} has {n} joints q1..q{n}",
                            path.display(),
                            file.servo_table
                                .as_ref()
                                .map_or_else(String::new, |t| format!(
                                    " (servo table {})",
                                    t.display()
                                )),
                            file.joints.len(),
                            options.body.name
                        ),
                    });
                }
                // The webcam's requested size stands in for an intrinsics file without one.
                let size = (file.camera.width_px, file.camera.height_px);
                let vision = VisionSetup::load(&file.vision, Some(size))?;
                let arm = guard(options, file.open_arm()?, file.max_speed_rad_s, &stop)?;
                (arm, Sensor::Camera(file.open_camera()?), vision, None)
            }
            RigSpec::Sim(s) => open_sim(s, options, saved, &stop)?,
        };
        let sensor = match (sensor, &options.save_frames) {
            (Sensor::Camera(camera), Some(dir)) => Sensor::Camera(Box::new(SavingCamera {
                inner: camera,
                dir: dir.clone(),
                saved,
            })),
            (s, _) => s,
        };
        Self::assemble(arm, sensor, vision, stop, truth)
    }

    /// The rig of its parts, at home where the arm is now.
    fn assemble(
        mut arm: Limited<Box<dyn GripperArm + Send>>,
        sensor: Sensor,
        vision: VisionSetup,
        stop: StopFlag,
        truth: Option<SimTruth>,
    ) -> Result<Self, PipelineError> {
        let home = arm.read_joints()?;
        Ok(Self {
            arm,
            sensor,
            vision,
            stop,
            approach: ApproachTracker::new(Some(home.clone())),
            home,
            truth,
        })
    }
}

fn open_sim(
    s: &SimRigSpec,
    options: &RigOptions,
    saved: usize,
    stop: &StopFlag,
) -> Result<
    (
        Limited<Box<dyn GripperArm + Send>>,
        Sensor,
        VisionSetup,
        Option<SimTruth>,
    ),
    PipelineError,
> {
    let model = match &s.truth {
        SimTruthSource::Perturbed { seed, tolerances } => {
            let mut rng = ChaCha8Rng::seed_from_u64(*seed);
            s.bench
                .with_pattern_tool(&armcal_sim::perturb(&s.nominal, tolerances, &mut rng)?)
        }
        SimTruthSource::Model(m) => m.clone(),
    };
    let start = s
        .start
        .clone()
        .or_else(|| s.bench.home_rad.clone())
        .unwrap_or_else(|| {
            s.nominal
                .joint_limits()
                .iter()
                .map(|(lo, hi)| 0.5 * (lo + hi))
                .collect()
        });
    if start.len() != s.nominal.n_joints() {
        return Err(PipelineError::InvalidInput {
            reason: format!(
                "the simulated arm's start (bench `{}`) has {} joint values, the model {}",
                s.bench.name,
                start.len(),
                s.nominal.n_joints()
            ),
        });
    }
    let servos = SimRig::new(start, s.bench.servos, s.seed);
    let true_arm = TrueArm::new(&model, servos.probe())?;
    let table = Table::default();
    let sim_arm = SimArm::new(servos, true_arm.clone(), table.clone());
    let sleeper = sim_arm.sleeper();
    let arm = guard(
        options,
        Box::new(sim_arm),
        s.bench.servos.max_speed_rad_s,
        stop,
    )?
    .with_sleeper(sleeper);
    let sensor = if s.render {
        let first_seed = s
            .seed
            .wrapping_mul(FRAME_SEED_FACTOR)
            .wrapping_add(saved as u64);
        Sensor::Camera(Box::new(SimCamera::new(
            s.bench.clone(),
            true_arm.clone(),
            table.clone(),
            first_seed,
        )))
    } else {
        Sensor::NoiseModel(Box::new(NoiseSensor::new(
            s.bench.clone(),
            true_arm.clone(),
            table.clone(),
            s.seed.wrapping_add(1),
            s.frame_delay,
        )))
    };
    let truth = SimTruth {
        bench: s.bench.clone(),
        arm: true_arm,
        table,
    };
    Ok((arm, sensor, VisionSetup::of_bench(&s.bench), Some(truth)))
}

/// `arm` behind [`Limited`]: the body model's joint limits at `max_speed_rad_s`, its body kept the
/// options' margin above the table (z = 0 in the base frame) and inside the workspace box, `stop`
/// checked every step.
fn guard(
    options: &RigOptions,
    arm: Box<dyn GripperArm + Send>,
    max_speed_rad_s: f64,
    stop: &StopFlag,
) -> Result<Limited<Box<dyn GripperArm + Send>>, PipelineError> {
    let limits = JointLimits::new(
        options
            .body
            .joint_limits()
            .into_iter()
            .map(|(min_rad, max_rad)| JointLimit {
                min_rad,
                max_rad,
                max_speed_rad_s,
            })
            .collect(),
    )?;
    let h = WORKSPACE_HALF_M;
    let workspace = Workspace {
        min_m: Point3::new(-h, -h, -h),
        max_m: Point3::new(h, h, h),
    };
    let mut config = SafetyConfig::new(0.0, workspace);
    config.body_margin_m = options.body_margin_m;
    config.joint_margin_rad = options.joint_margin_rad;
    config.on_fault = options.on_fault;
    Ok(Limited::new(
        arm,
        limits,
        Box::new(KinematicsBody::new(&options.body)?),
        config,
        stop.clone(),
    )?)
}

/// The RGB image of a frame, or why there is none.
fn image_of(frame: Frame) -> Result<RgbImage, String> {
    let (w, h) = (frame.width(), frame.height());
    RgbImage::from_raw(w, h, frame.into_rgb())
        .ok_or_else(|| format!("a {w}×{h} frame with the wrong number of bytes"))
}

impl Sensor {
    /// One measurement of the tool, the joints read back as `q_read`: grab a frame and measure it (or
    /// ask the noise model or the tracker).
    pub fn measure_tool(
        &mut self,
        vision: &VisionSetup,
        q_read: &[f64],
    ) -> Result<MeasureOutcome, PipelineError> {
        match self {
            Sensor::Tracker(t) => t.measure_tool(q_read),
            Sensor::Camera(camera) => {
                let frame = camera.grab()?;
                let (across, down) = frame.chroma_subsampling();
                let image = match image_of(frame) {
                    Ok(i) => i,
                    Err(message) => {
                        return Ok(MeasureOutcome::Rejected(RejectReason::BadFrame { message }));
                    }
                };
                Ok(MeasureOutcome::of_frame(process_frame_with_chroma(
                    &image,
                    ChromaSampling::from_factors(across, down),
                    &vision.camera,
                    &vision.board,
                    &vision.pattern,
                    None,
                )?))
            }
            Sensor::NoiseModel(n) => Ok(match n.read_tool()? {
                ToolReading::Seen {
                    position_m,
                    covariance,
                } => MeasureOutcome::Accepted {
                    position_m,
                    covariance: Some(covariance),
                    quality: None,
                },
                ToolReading::NotInView => MeasureOutcome::Rejected(RejectReason::NotInView),
                ToolReading::NotDetected => MeasureOutcome::Rejected(RejectReason::NotDetected),
            }),
        }
    }

    /// Where the cube lies on the table (the board gives W, the cube's colour is located on the
    /// table through it), or why it was not found.
    pub fn locate_cube(
        &mut self,
        vision: &VisionSetup,
    ) -> Result<Result<Point3<f64>, String>, PipelineError> {
        match self {
            Sensor::Camera(camera) => match image_of(camera.grab()?) {
                Ok(image) => crate::grasp::locate_cube(&image, &vision.camera, &vision.board),
                Err(why) => Ok(Err(why)),
            },
            Sensor::NoiseModel(n) => Ok(n
                .locate_cube()
                .ok_or_else(|| "no cube on the table".to_string())),
            Sensor::Tracker(_) => Ok(Err("a tracker does not see the cube".to_string())),
        }
    }
}

impl MeasureOutcome {
    /// A measurement from the vision stage's verdict on a frame.
    pub fn of_frame(result: FrameResult) -> Self {
        match result {
            FrameResult::Accepted(m) => MeasureOutcome::Accepted {
                position_m: m.tool.tool_in_base,
                covariance: Some(m.tool.tool_covariance),
                quality: Some(m.pattern.rms_px),
            },
            FrameResult::Rejected(rejection) => {
                MeasureOutcome::Rejected(RejectReason::Vision { rejection })
            }
        }
    }
}
