//! Capture on a real rig: any [`Arm`] behind the safety layer, and a measurement from any [`Camera`]
//! through the vision stage (board → W, spheres → G, `M = W⁻¹·G`). The hardware itself (servo buses,
//! webcams) is opened by the binary; this module knows only the traits.

use std::path::PathBuf;

use armcal_hw::body::KinematicsBody;
use armcal_hw::{Arm, Camera, JointLimit, JointLimits, Limited, SafetyConfig, StopFlag, Workspace};
use armcal_kinematics::Model;
use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::measure::process_frame;
use armcal_vision::pattern::PatternSpec;
use image::RgbImage;
use nalgebra::Point3;

use super::MeasureOutcome;
use crate::error::PipelineError;

/// Half-size of the box round the base the arm's body must stay in, metres (beyond any hobby arm's
/// reach: the table and the joint limits are the real bounds).
pub const WORKSPACE_HALF_M: f64 = 1.0;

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

/// `arm` behind [`Limited`]: the nominal model's joint limits at `max_speed_rad_s`, its body kept
/// [`SafetyConfig::DEFAULT_BODY_MARGIN_M`] above the table (z = 0 in the base frame) and inside the
/// workspace box, `stop` checked every step.
pub fn guarded_arm<A: Arm>(
    nominal: &Model,
    arm: A,
    max_speed_rad_s: f64,
    stop: StopFlag,
) -> Result<Limited<A>, PipelineError> {
    guarded_arm_with_margin(
        nominal,
        arm,
        max_speed_rad_s,
        stop,
        SafetyConfig::DEFAULT_BODY_MARGIN_M,
    )
}

/// [`guarded_arm`] with the body (by `model`, whose joint limits are used) kept `body_margin_m`
/// from the table and the workspace walls: grasping needs the gripper near the table, with a model
/// accurate enough for it (a calibrated one).
pub fn guarded_arm_with_margin<A: Arm>(
    model: &Model,
    arm: A,
    max_speed_rad_s: f64,
    stop: StopFlag,
    body_margin_m: f64,
) -> Result<Limited<A>, PipelineError> {
    let nominal = model;
    let limits = JointLimits::new(
        nominal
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
    config.body_margin_m = body_margin_m;
    Ok(Limited::new(
        arm,
        limits,
        Box::new(KinematicsBody::new(nominal)?),
        config,
        stop,
    )?)
}

/// The measurement of a capture with a real camera: grab a frame, measure it; a frame the vision
/// stage rejects is a rejected measurement with its reason. With `save_dir`, every frame is also
/// kept there as `frameNNNNNN.png`, numbered on from the frames already in it.
pub fn camera_measurement(
    mut camera: Box<dyn Camera>,
    vision: VisionSetup,
    save_dir: Option<PathBuf>,
) -> Result<impl FnMut(&[f64]) -> Result<MeasureOutcome, PipelineError>, PipelineError> {
    let mut saved = match &save_dir {
        Some(dir) => super::rendered::count_frames(dir)?,
        None => 0,
    };
    Ok(move |_q_read: &[f64]| {
        let frame = camera.grab()?;
        let (w, h) = (frame.width(), frame.height());
        let Some(image) = RgbImage::from_raw(w, h, frame.into_rgb()) else {
            return Ok(MeasureOutcome::Rejected {
                reason: format!("camera gave a {w}×{h} frame with the wrong number of bytes"),
            });
        };
        if let Some(dir) = &save_dir {
            saved += 1;
            let path = dir.join(format!("frame{saved:06}.png"));
            image.save(&path).map_err(|e| PipelineError::InvalidInput {
                reason: format!("{}: {e}", path.display()),
            })?;
        }
        Ok(super::rendered::outcome_of(process_frame(
            &image,
            &vision.camera,
            &vision.board,
            &vision.pattern,
            None,
        )?))
    })
}
