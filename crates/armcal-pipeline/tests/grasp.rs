//! The seed's Table 2 on four simulated seed-like arms: the cube found in rendered frames, grasps
//! planned with the nominal and the lm-calibrated model, carried out by the grasping loop on the
//! simulated rig, judged by the camera and the true arm.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use armcal_calib::{CalibOptions, calibrate};
use armcal_kinematics::builtin;
use armcal_pipeline::PipelineError;
use armcal_pipeline::grasp::{GraspConfig, park_pose, run_grasp};
use armcal_pipeline::rig::{Rig, RigOptions, RigSpec, SimRigSpec, SimTruthSource};
use armcal_sim::{SimConfig, Tolerances, simulate_robot};

/// Arms in the table (the seed's four).
const ARMS: u64 = 4;
/// Calibrated successes out of 100 every arm must reach (the brief's acceptance).
const MIN_CALIBRATED_SUCCESSES: usize = 99;
/// The nominal model must fail at least this many more grasps than the calibrated one on every arm.
const MIN_NOMINAL_SHORTFALL: usize = 20;
/// Mean horizontal error of the cube position found in the rendered frames, mm.
const MAX_CUBE_ERROR_MM: f64 = 1.0;

#[test]
fn calibrated_models_grasp_the_rendered_cube_and_nominal_ones_miss() {
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        n_train: 500,
        n_test: 10,
        tolerances: Tolerances::seed_like(),
        seed: 1,
        ..SimConfig::default()
    };
    for arm in 0..ARMS {
        let robot = simulate_robot(&nominal, &cfg, arm).unwrap();
        let cal = calibrate(&nominal, &robot.train, None, &CalibOptions::default()).unwrap();
        let spec = SimRigSpec {
            truth: SimTruthSource::Model(robot.truth.clone()),
            start: Some(park_pose(&nominal)),
            ..SimRigSpec::new(&nominal, cfg.bench.clone(), arm)
        };
        let mut rig = Rig::open(
            &RigSpec::Sim(Box::new(spec)),
            &RigOptions::grasp(&cal.model),
        )
        .unwrap();
        let g = run_grasp(
            &mut rig,
            &nominal,
            &cal.model,
            arm as usize + 1,
            &GraspConfig::default(),
            &mut |_| true,
            &mut |_| {},
        )
        .unwrap();
        println!(
            "arm {}: nominal {}/{}, calibrated {}/{}; cube not seen {}, cube error {:?} mm",
            g.arm,
            g.nominal_successes,
            g.attempts,
            g.calibrated_successes,
            g.attempts,
            g.cube_not_seen,
            g.cube_error_mm
        );
        assert_eq!(g.attempts, 100);
        assert_eq!(g.cube_not_seen, 0);
        assert!(g.cube_error_mm.unwrap() <= MAX_CUBE_ERROR_MM, "{g:?}");
        assert!(g.calibrated_successes >= MIN_CALIBRATED_SUCCESSES, "{g:?}");
        assert!(
            g.nominal_successes + MIN_NOMINAL_SHORTFALL <= g.calibrated_successes,
            "{g:?}"
        );
    }
}

/// A calibrated model that plans no top grasp anywhere (here: its joints held near zero) made the
/// experiment end at once with 0 of 0 placements and no frames, which the next step mistook for a
/// missing camera; it is an error that says which model reached no place.
#[test]
fn a_calibrated_model_without_any_top_grasp_is_an_error_not_an_empty_table() {
    let nominal = builtin("manus").unwrap();
    let mut stiff = nominal.clone();
    for j in stiff.rows.iter_mut().filter_map(|r| r.joint.as_mut()) {
        (j.lower, j.upper) = (-0.01, 0.01);
    }
    let bench = armcal_sim::Bench::builtin("manus").unwrap();
    let spec = SimRigSpec {
        truth: SimTruthSource::Model(nominal.clone()),
        start: Some(park_pose(&nominal)),
        render: false,
        ..SimRigSpec::new(&nominal, bench, 1)
    };
    let mut rig = Rig::open(&RigSpec::Sim(Box::new(spec)), &RigOptions::grasp(&nominal)).unwrap();
    let cfg = GraspConfig {
        attempts: 2,
        ..GraspConfig::default()
    };
    let err = run_grasp(
        &mut rig,
        &nominal,
        &stiff,
        1,
        &cfg,
        &mut |_| true,
        &mut |_| {},
    )
    .unwrap_err();
    match &err {
        PipelineError::NoGraspPlaces {
            candidates,
            nominal,
            ..
        } => {
            assert_eq!(*candidates, 200, "{err}");
            assert!(*nominal > 0, "{err}");
        }
        other => panic!("{other}"),
    }
}
