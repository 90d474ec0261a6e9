//! The grasping experiment on a real rig: the user puts the cube on the table, the camera finds it
//! (board → W, the cube's colour on the table plane), and each model in turn plans a top grasp,
//! opens the gripper above the cube, descends, closes, lifts and parks; the camera then looks
//! again: a cube no longer at its place was picked up. The cube is put back where it was for the
//! next model, so both models try the same placement.

use std::time::Duration;

use armcal_hw::{Arm, Camera, Grip, Gripper, Limited};
use armcal_kinematics::{Kinematics, Model};
use image::RgbImage;
use nalgebra::{Point3, Vector3};

use super::{GraspOutcome, plan, plan_from};
use crate::capture::camera::VisionSetup;
use crate::error::PipelineError;

/// Settings of the real experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct RealGraspConfig {
    /// Height of the approach point above the cube's centre, metres.
    pub approach_height_m: f64,
    /// A cube seen within this of where it was has not been picked up, metres.
    pub moved_threshold_m: f64,
    /// Joints within this of the target count as settled, radians.
    pub settle_tolerance_rad: f64,
    /// Longest wait for the arm to settle.
    pub settle_timeout: Duration,
    /// Time the gripper servo needs to open or close.
    pub grip_time: Duration,
}

impl Default for RealGraspConfig {
    fn default() -> Self {
        Self {
            approach_height_m: 0.05,
            moved_threshold_m: 0.01,
            settle_tolerance_rad: crate::capture::CaptureConfig::DEFAULT_SETTLE_TOLERANCE_RAD,
            settle_timeout: crate::capture::CaptureConfig::DEFAULT_SETTLE_TIMEOUT,
            grip_time: Duration::from_millis(800),
        }
    }
}

/// How one attempt ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// The cube left its place with the gripper.
    Grasped,
    /// The cube is still where it was.
    Missed,
    /// The model found no top grasp for the cube's place.
    NoPlan,
    /// The camera did not find the cube (or the board), and why.
    CubeNotSeen(String),
    /// The safety layer refused a move of the attempt, and why (the arm went back to park).
    Refused(String),
}

/// One attempt of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct Attempt {
    /// Placement number (0-based).
    pub placement: usize,
    /// 0 for the nominal model, 1 for the calibrated one.
    pub model: usize,
    /// Where the camera saw the cube, base frame.
    pub cube_in_base: Option<Point3<f64>>,
    /// The outcome.
    pub verdict: Verdict,
}

/// Where the camera sees the cube now, or why it does not.
fn see_cube(
    camera: &mut dyn Camera,
    vision: &VisionSetup,
) -> Result<Result<Point3<f64>, String>, PipelineError> {
    let frame = camera.grab()?;
    let (w, h) = (frame.width(), frame.height());
    let Some(image) = RgbImage::from_raw(w, h, frame.into_rgb()) else {
        return Ok(Err(format!(
            "a {w}×{h} frame with the wrong number of bytes"
        )));
    };
    super::locate_cube(&image, &vision.camera, &vision.board)
}

fn go<A: Arm>(
    arm: &mut Limited<A>,
    q: &[f64],
    cfg: &RealGraspConfig,
) -> Result<Result<(), String>, PipelineError> {
    let first = match arm.move_to(q) {
        Ok(()) => None,
        Err(e) if crate::capture::is_refusal(&e) => Some(e),
        Err(e) => return Err(e.into()),
    };
    if let Some(refused) = first {
        let mut waypoint = arm.read_joints()?;
        if let (Some(w), Some(&q0)) = (waypoint.first_mut(), q.first()) {
            *w = q0;
        }
        for target in [&waypoint[..], q] {
            match arm.move_to(target) {
                Ok(()) => {}
                Err(e) if crate::capture::is_refusal(&e) => {
                    return Ok(Err(format!(
                        "refused by the safety layer: {refused}; via a turn first: {e}"
                    )));
                }
                Err(e) => return Err(e.into()),
            }
        }
    }
    arm.wait_settled(q, cfg.settle_tolerance_rad, cfg.settle_timeout)?;
    Ok(Ok(()))
}

fn grip<A: Arm + Gripper>(
    arm: &mut Limited<A>,
    g: Grip,
    cfg: &RealGraspConfig,
) -> Result<(), PipelineError> {
    arm.grip(g)?;
    std::thread::sleep(cfg.grip_time);
    Ok(())
}

/// One attempt with `model`: park, find the cube, grasp, lift, park, look, put the cube back.
pub fn grasp_attempt<A: Arm + Gripper>(
    arm: &mut Limited<A>,
    camera: &mut dyn Camera,
    vision: &VisionSetup,
    model: &Kinematics,
    park: &[f64],
    cfg: &RealGraspConfig,
) -> Result<(Option<Point3<f64>>, Verdict), PipelineError> {
    if let Err(r) = go(arm, park, cfg)? {
        return Ok((None, Verdict::Refused(r)));
    }
    let cube = match see_cube(camera, vision)? {
        Ok(c) => c,
        Err(reason) => return Ok((None, Verdict::CubeNotSeen(reason))),
    };
    let Some(q_grasp) = plan(model, &cube)? else {
        return Ok((Some(cube), Verdict::NoPlan));
    };
    let above = cube + Vector3::z() * cfg.approach_height_m;
    let Some(q_above) = plan_from(model, &above, &q_grasp)? else {
        return Ok((Some(cube), Verdict::NoPlan));
    };
    for q in [&q_above, &q_grasp] {
        if let Err(e) = arm.check_target(q) {
            return Ok((
                Some(cube),
                Verdict::Refused(format!("refused by the safety layer: {e}")),
            ));
        }
    }
    grip(arm, Grip::Open, cfg)?;
    // Down and up; on a refused move, back to the park pose and report it.
    let step = |arm: &mut Limited<A>, q: &[f64]| -> Result<Result<(), String>, PipelineError> {
        let r = go(arm, q, cfg)?;
        if r.is_err() {
            let _ = go(arm, park, cfg)?;
        }
        Ok(r)
    };
    for q in [&q_above, &q_grasp] {
        if let Err(r) = step(arm, q)? {
            return Ok((Some(cube), Verdict::Refused(r)));
        }
    }
    grip(arm, Grip::Closed, cfg)?;
    for q in [&q_above[..], park] {
        if let Err(r) = step(arm, q)? {
            return Ok((Some(cube), Verdict::Refused(r)));
        }
    }
    let verdict = match see_cube(camera, vision)? {
        Ok(now) if (now - cube).xy().norm() <= cfg.moved_threshold_m => Verdict::Missed,
        _ => Verdict::Grasped,
    };
    // Put it back where it was (or open over the place if it was missed) for the next attempt.
    for q in [&q_above, &q_grasp] {
        if let Err(r) = step(arm, q)? {
            return Ok((Some(cube), Verdict::Refused(r)));
        }
    }
    grip(arm, Grip::Open, cfg)?;
    for q in [&q_above[..], park] {
        if let Err(r) = step(arm, q)? {
            return Ok((Some(cube), Verdict::Refused(r)));
        }
    }
    Ok((Some(cube), verdict))
}

/// Up to `placements` cube placements, each tried by the nominal and then the calibrated model.
/// `before` is called before each placement (e.g. to ask the user to move the cube) and ends the
/// experiment by returning `false`; `each` is told every attempt. The table row has no miss
/// distances (the true gripper position is unknown on a real rig): they are NaN.
#[allow(clippy::too_many_arguments)]
pub fn run_real_grasp<A: Arm + Gripper>(
    arm: &mut Limited<A>,
    camera: &mut dyn Camera,
    vision: &VisionSetup,
    nominal: &Model,
    calibrated: &Model,
    placements: usize,
    park: &[f64],
    cfg: &RealGraspConfig,
    before: &mut dyn FnMut(usize) -> bool,
    each: &mut dyn FnMut(&Attempt),
) -> Result<GraspOutcome, PipelineError> {
    let models = [Kinematics::new(nominal)?, Kinematics::new(calibrated)?];
    let (mut succ, mut tried, mut not_seen) = ([0usize; 2], 0usize, 0usize);
    for placement in 0..placements {
        if !before(placement) {
            break;
        }
        tried += 1;
        let mut seen = true;
        for (m, k) in models.iter().enumerate() {
            let (cube_in_base, verdict) = grasp_attempt(arm, camera, vision, k, park, cfg)?;
            if verdict == Verdict::Grasped {
                succ[m] += 1;
            }
            seen &= !matches!(verdict, Verdict::CubeNotSeen(_));
            each(&Attempt {
                placement,
                model: m,
                cube_in_base,
                verdict,
            });
        }
        not_seen += usize::from(!seen);
    }
    Ok(GraspOutcome {
        arm: 1,
        attempts: tried,
        nominal_successes: succ[0],
        calibrated_successes: succ[1],
        cube_not_seen: not_seen,
        cube_error_mm: f64::NAN,
        nominal_mean_miss_mm: f64::NAN,
        calibrated_mean_miss_mm: f64::NAN,
    })
}
