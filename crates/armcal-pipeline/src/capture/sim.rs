//! Capture on the simulated rig: a measurement closure from the true kinematics and camera noise, and
//! the whole setup (true robot, [`SimRig`] behind [`Limited`], measurement) from one seed.

use std::time::Duration;

use armcal_hw::{Limited, StopFlag};
use armcal_kinematics::{Kinematics, Model};
use armcal_sim::measure::camera_covariance;
use armcal_sim::rig::{RigConfig, RigProbe, SimRig, camera_noise};
use armcal_sim::{NoiseModel, Tolerances, perturb};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::MeasureOutcome;
use crate::error::PipelineError;
use crate::plan::ViewCone;

/// Top joint speed of the simulated servos: 1.5 rad/s, a hobby servo under load.
pub const SIM_MAX_SPEED_RAD_S: f64 = 1.5;

/// Settings of the simulated measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimCameraConfig {
    /// Camera position and noise (its dead band is the rig's business and is not used here).
    pub noise: NoiseModel,
    /// The camera's view: a tool outside it is rejected as not visible (the margin is ignored).
    pub view: ViewCone,
    /// Probability that a frame is rejected as "pattern not detected".
    pub reject_probability: f64,
    /// Real time one frame takes (keep it to milliseconds).
    pub frame_delay: Duration,
    /// Seed of the noise.
    pub seed: u64,
}

/// A measurement closure for the simulated rig: the true tool position at the rig's true joint values
/// plus camera noise, with the camera covariance; frames rejected when the tool leaves the view and at
/// random. A stand-in for rendering a frame and measuring it, until the vision stage lands.
pub fn sim_measurement(
    truth: Kinematics,
    probe: RigProbe,
    cfg: SimCameraConfig,
) -> impl FnMut(&[f64]) -> Result<MeasureOutcome, PipelineError> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let view = ViewCone {
        margin_rad: 0.0,
        ..cfg.view
    };
    move |_q_read: &[f64]| {
        if !cfg.frame_delay.is_zero() {
            std::thread::sleep(cfg.frame_delay);
        }
        let p = truth.tool_position(&probe.true_joints())?;
        if !view.contains(&p) {
            return Ok(MeasureOutcome::Rejected {
                reason: "tool not in the camera's view".into(),
            });
        }
        if cfg.reject_probability > 0.0 && rng.random_bool(cfg.reject_probability.clamp(0.0, 1.0)) {
            return Ok(MeasureOutcome::Rejected {
                reason: "pattern not detected (simulated)".into(),
            });
        }
        let position_m = p + camera_noise(&p, &cfg.noise, &mut rng);
        Ok(MeasureOutcome::Accepted {
            position_m,
            covariance: Some(camera_covariance(&p, &cfg.noise)),
            quality: None,
        })
    }
}

/// Settings of a simulated capture setup.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimSetupConfig {
    /// Seed of the true robot (perturbed from the nominal within `tolerances`).
    pub robot_seed: u64,
    /// Manufacturing tolerances of the true robot.
    pub tolerances: Tolerances,
    /// The servos.
    pub rig: RigConfig,
    /// The camera.
    pub camera: SimCameraConfig,
    /// Where the arm rests at the start (inside the limits, clear of the table).
    pub start: Vec<f64>,
}

/// A simulated rig ready for [`super::run_capture`].
pub struct SimSetup {
    /// The rig behind the safety layer (nominal body model, table at z = 0, the stop flag below).
    pub arm: Limited<SimRig>,
    /// The measurement closure.
    pub measure: Box<dyn FnMut(&[f64]) -> Result<MeasureOutcome, PipelineError>>,
    /// The true robot.
    pub truth: Model,
    /// The stop flag `arm` checks.
    pub stop: StopFlag,
    /// The rig's true joint values (what a simulated camera sees).
    pub probe: RigProbe,
}

/// Builds the true robot, the rig behind [`Limited`] (joint limits of the nominal model, the default
/// margins, speed-limited steps paced by the simulated clock) and the measurement closure.
pub fn sim_setup(nominal: &Model, cfg: &SimSetupConfig) -> Result<SimSetup, PipelineError> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.robot_seed);
    let truth = perturb(nominal, &cfg.tolerances, &mut rng)?;
    let stop = StopFlag::new();
    let rig = SimRig::new(cfg.start.clone(), cfg.rig);
    let probe = rig.probe();
    let sleeper = rig.sleeper();
    let arm = super::camera::guarded_arm(nominal, rig, SIM_MAX_SPEED_RAD_S, stop.clone())?
        .with_sleeper(sleeper);
    let measure = Box::new(sim_measurement(
        Kinematics::new(&truth)?,
        probe.clone(),
        cfg.camera,
    ));
    Ok(SimSetup {
        arm,
        measure,
        truth,
        stop,
        probe,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::capture::{CaptureConfig, CaptureEnd, run_capture};
    use crate::plan::{PlanConfig, plan_poses};
    use crate::session::Session;
    use armcal_hw::OnFault;
    use armcal_hw::body::KinematicsBody;

    fn setup_for(n: usize, failure: f64) -> (Model, Vec<Vec<f64>>, SimSetupConfig) {
        let nominal = armcal_kinematics::builtin("manus").unwrap();
        let noise = NoiseModel::default();
        let mut pc = PlanConfig::from_sim(&noise, &armcal_sim::Workspace::default());
        pc.n_candidates = 300;
        pc.max_poses = n;
        pc.min_relative_gain = 0.0;
        let plan = plan_poses(&nominal, &pc).unwrap();
        let cfg = SimSetupConfig {
            robot_seed: 3,
            tolerances: Tolerances::default(),
            rig: RigConfig {
                move_failure_probability: failure,
                ..RigConfig::default()
            },
            camera: SimCameraConfig {
                noise,
                view: pc.view,
                reject_probability: 0.1,
                frame_delay: Duration::ZERO,
                seed: 4,
            },
            start: vec![0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
        };
        (nominal, plan.poses, cfg)
    }

    #[test]
    fn failed_moves_are_rejected_records_and_the_capture_goes_on() {
        let (nominal, poses, cfg) = setup_for(5, 1.0);
        let mut s = sim_setup(&nominal, &cfg).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut session = Session::create(dir.path(), &poses).unwrap();
        let summary = run_capture(
            &mut s.arm,
            &mut *s.measure,
            &mut session,
            &CaptureConfig::default(),
            &s.stop,
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(
            (summary.end, summary.rejected, summary.accepted),
            (CaptureEnd::Completed, 5, 0)
        );
        for r in session.records() {
            assert!(
                r.reason.as_deref().unwrap_or("").starts_with("move failed"),
                "{r:?}"
            );
            assert!(r.q_read.is_none());
        }
        assert!(s.arm.inner().torque_on(), "held, not relaxed");
    }

    #[test]
    fn a_measurement_error_stops_the_capture_and_puts_the_arm_safe() {
        let (nominal, poses, cfg) = setup_for(4, 0.0);
        for (on_fault, torque_on) in [(OnFault::Hold, true), (OnFault::Relax, false)] {
            let mut s = sim_setup(&nominal, &cfg).unwrap();
            let mut safety = *s.arm.config();
            safety.on_fault = on_fault;
            let rig = SimRig::new(cfg.start.clone(), cfg.rig);
            let sleeper = rig.sleeper();
            let mut arm = Limited::new(
                rig,
                s.arm.limits().clone(),
                Box::new(KinematicsBody::new(&nominal).unwrap()),
                safety,
                s.stop.clone(),
            )
            .unwrap()
            .with_sleeper(sleeper);
            let dir = tempfile::tempdir().unwrap();
            let mut session = Session::create(dir.path(), &poses).unwrap();
            let mut calls = 0;
            let mut measure = |q: &[f64]| {
                calls += 1;
                if calls > 3 {
                    return Err(PipelineError::InvalidInput {
                        reason: "camera unplugged".into(),
                    });
                }
                (s.measure)(q)
            };
            let r = run_capture(
                &mut arm,
                &mut measure,
                &mut session,
                &CaptureConfig::default(),
                &s.stop,
                &mut |_| {},
            );
            assert!(
                matches!(r, Err(PipelineError::InvalidInput { .. })),
                "{r:?}"
            );
            assert_eq!(
                session.records().len(),
                1,
                "the pose measured before the error is kept"
            );
            assert_eq!(arm.inner().torque_on(), torque_on);
        }
    }

    #[test]
    fn a_small_plan_is_captured_and_exported() {
        let nominal = armcal_kinematics::builtin("manus").unwrap();
        let noise = NoiseModel::default();
        let mut pc = PlanConfig::from_sim(&noise, &armcal_sim::Workspace::default());
        pc.n_candidates = 300;
        pc.max_poses = 12;
        pc.min_relative_gain = 0.0;
        let plan = plan_poses(&nominal, &pc).unwrap();
        let cfg = SimSetupConfig {
            robot_seed: 3,
            tolerances: Tolerances::default(),
            rig: RigConfig::default(),
            camera: SimCameraConfig {
                noise,
                view: pc.view,
                reject_probability: 0.1,
                frame_delay: Duration::ZERO,
                seed: 4,
            },
            start: vec![0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
        };
        let mut s = sim_setup(&nominal, &cfg).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut session = Session::create(dir.path(), &plan.poses).unwrap();
        let ccfg = CaptureConfig {
            retreat: Some(cfg.start.clone()),
            ..CaptureConfig::default()
        };
        let mut seen = 0;
        let summary = run_capture(
            &mut s.arm,
            &mut *s.measure,
            &mut session,
            &ccfg,
            &s.stop,
            &mut |_| seen += 1,
        )
        .unwrap();
        assert_eq!(summary.end, CaptureEnd::Completed);
        assert_eq!(summary.accepted + summary.rejected, plan.poses.len());
        assert_eq!(seen, plan.poses.len());
        assert!(
            summary.accepted > plan.poses.len() / 2,
            "{summary:?} {:?}",
            session.records()
        );
        let n = session
            .export_dataset(&dir.path().join("dataset.csv"), true)
            .unwrap();
        assert_eq!(n, summary.accepted);
    }
}
