//! Each built-in arm on its own built-in bench: plan, rendered capture on the simulated rig, and a
//! calibration checked against the true robot.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use armcal_calib::{CalibOptions, calibrate};
use armcal_kinematics::{Dataset, JointSampler, Kinematics, Measurement, builtin};
use armcal_pipeline::capture::{CaptureConfig, CaptureEnd, run_capture};
use armcal_pipeline::plan::{PlanConfig, plan_on_bench};
use armcal_pipeline::rig::{Rig, RigOptions, RigSpec, SimRigSpec};
use armcal_pipeline::session::Session;
use armcal_sim::{Bench, Tolerances};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Share of planned poses that must give a measurement (the acceptance).
const MIN_ACCEPTED_FRACTION: f64 = 0.95;
/// Poses of the SO-101 test: enough for the 35 identifiable parameters with room to spare, few enough
/// to render in a debug test.
const SO101_POSES: usize = 40;
/// Candidates the SO-101 test plans from (the CLI takes 2000; fewer keeps the test short).
const SO101_CANDIDATES: usize = 500;
/// Mean distance of the SO-101 calibrated from `SO101_POSES` rendered poses to the noise-free truth over
/// its whole joint range, mm (3× the 0.25 mm measured with these seeds; the uncalibrated arm is 15 mm off).
const SO101_VS_TRUTH_MM: f64 = 0.75;
/// Poses of the comparisons of the SO-101 with the Manus: the SO-101's default plan (`armcal plan
/// --model so101` stops at 40) and the Manus rendered-capture test's number.
const COMPARISON_POSES: [usize; 2] = [40, 100];
/// The SO-101's error vs truth may be at most this many times the Manus's, same number of poses (the
/// issue's acceptance).
const SO101_VS_MANUS_RATIO: f64 = 1.5;
/// Random joint states of the true robot the calibration is checked on.
const TRUTH_TEST_POINTS: usize = 200;

/// What one arm's plan, capture and calibration gave.
struct Figures {
    planned: usize,
    accepted: usize,
    before_mm: f64,
    after_mm: f64,
}

/// `armcal plan` + `armcal capture --rig sim` (rendered, joints read back) + `armcal calibrate` for a
/// built-in model on its own bench, the calibration compared with the true robot.
fn plan_capture_calibrate(model: &str, poses: usize, candidates: usize, seed: u64) -> Figures {
    let nominal = builtin(model).unwrap();
    let bench = Bench::for_model(&nominal);
    assert_eq!(bench.name, model, "the model's own bench");
    let mut pcfg = PlanConfig::for_bench(&bench);
    pcfg.max_poses = poses;
    pcfg.min_poses = poses;
    pcfg.min_relative_gain = 0.0;
    pcfg.n_candidates = candidates;
    pcfg.seed = seed;
    let plan = plan_on_bench(&nominal, &bench, &pcfg, Some(&Tolerances::default())).unwrap();
    let spec = SimRigSpec::new(&nominal, bench, seed + 10);
    let mut rig = Rig::open(
        &RigSpec::Sim(Box::new(spec)),
        &RigOptions::capture(&nominal),
    )
    .unwrap();
    let truth = rig.truth.as_ref().unwrap().model().clone();
    let dir = tempfile::tempdir().unwrap();
    let mut session = Session::create(dir.path(), &plan.poses).unwrap();
    let ccfg = CaptureConfig {
        retreat: Some(rig.home.clone()),
        ..CaptureConfig::default()
    };
    let summary = run_capture(&mut rig, &mut session, &ccfg, &mut |_| {}).unwrap();
    assert_eq!(summary.end, CaptureEnd::Completed);
    for r in session.records() {
        if let Some(why) = &r.reason {
            println!("{model} pose {}: {why}", r.index);
        }
    }
    let data = session.dataset(true);
    let kt = Kinematics::new(&truth).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let sampler = JointSampler::new(&nominal);
    let test_truth = Dataset {
        measurements: (0..TRUTH_TEST_POINTS)
            .map(|_| {
                let q = sampler.sample(&mut rng);
                let p = kt.tool_position(&q).unwrap();
                Measurement::position(q, p)
            })
            .collect(),
    };
    let cal = calibrate(&nominal, &data, Some(&test_truth), &CalibOptions::default()).unwrap();
    let t = cal.test.unwrap();
    let f = Figures {
        planned: plan.poses.len(),
        accepted: summary.accepted,
        before_mm: t.before.mean_mm,
        after_mm: t.after.mean_mm,
    };
    println!(
        "{model}: {} planned, {} accepted ({:.1} %); vs truth {:.3} mm before, {:.3} mm after calibration",
        f.planned,
        f.accepted,
        100.0 * f.accepted as f64 / f.planned as f64,
        f.before_mm,
        f.after_mm
    );
    f
}

#[test]
fn so101_plans_captures_and_calibrates_on_its_own_bench() {
    let f = plan_capture_calibrate("so101", SO101_POSES, SO101_CANDIDATES, 3);
    assert_eq!(f.planned, SO101_POSES);
    let accepted = f.accepted as f64 / f.planned as f64;
    assert!(accepted >= MIN_ACCEPTED_FRACTION, "{accepted:.3} accepted");
    assert!(f.after_mm <= SO101_VS_TRUTH_MM, "{:.3} mm", f.after_mm);
    assert!(f.after_mm < 0.1 * f.before_mm);
}

/// The acceptance in full: the SO-101 and the Manus with the same number of poses, each on its
/// own bench. About 10 minutes in a debug build: run with `--ignored`.
#[test]
#[ignore = "slow (renders 200 frames): cargo test -p armcal-pipeline --test benches -- --ignored"]
fn so101_error_vs_truth_is_within_1_5_times_the_manus_for_the_same_poses() {
    for poses in COMPARISON_POSES {
        let manus = plan_capture_calibrate("manus", poses, 4000, 3);
        let so101 = plan_capture_calibrate("so101", poses, 2000, 3);
        for f in [&manus, &so101] {
            let accepted = f.accepted as f64 / f.planned as f64;
            assert!(accepted >= MIN_ACCEPTED_FRACTION, "{accepted:.3} accepted");
        }
        println!(
            "{poses} poses: SO-101 {:.3} mm vs Manus {:.3} mm ({:.2}x)",
            so101.after_mm,
            manus.after_mm,
            so101.after_mm / manus.after_mm
        );
        assert!(
            so101.after_mm <= SO101_VS_MANUS_RATIO * manus.after_mm,
            "{poses} poses: SO-101 {:.3} mm vs Manus {:.3} mm",
            so101.after_mm,
            manus.after_mm
        );
    }
}
