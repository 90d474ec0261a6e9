//! A kinematic tree with a coupled joint, calibrated end to end: a simulated two-arm torso (three torso
//! joints and a fourth coupled to them, `q4 = −(q2 + q3)`, as on DLR's Agile Justin; a right arm as the
//! main chain, a left arm as a branch), each joint state measuring both hands' points.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use armcal_calib::*;
use armcal_kinematics::{
    Branch, Coupling, Dataset, DhConvention, DhRow, Joint, JointKind, JointSampler, Kinematics,
    Measurement, Model, Pose6, Row, RowGeometry, Statics, Tool,
};
use armcal_sim::{Tolerances, perturb};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The calibrated model's mean test distance may exceed the noise floor (the truth's on the same noisy
/// test points) by at most this fraction: the issue's acceptance.
const FLOOR_FRACTION: f64 = 0.10;
/// Against the noise-free truth, mm: far below the 2 mm / 1° / 3.5° errors put in.
const TRUTH_MM: f64 = 0.4;
/// Measurement noise per axis, metres (a motion-capture marker).
const NOISE_M: f64 = 0.5e-3;
/// Joint states measured (each gives both hands' points).
const TRAIN_STATES: usize = 250;
const TEST_STATES: usize = 150;

fn dh(a: f64, d: f64, alpha: f64, theta: f64, joint: Option<Joint>) -> Row {
    Row::new(
        RowGeometry::Dh(DhRow {
            convention: DhConvention::Standard,
            a,
            d,
            alpha,
            theta,
            beta: None,
        }),
        joint,
    )
}

/// The nominal torso: yaw, two pitches and the coupled pitch that keeps the chest upright, then a
/// three-joint arm on each side.
fn torso() -> Model {
    use std::f64::consts::FRAC_PI_2 as H;
    let j = |name: &str| Some(Joint::revolute(name, -1.5, 1.5));
    let mut coupled = dh(0.0, 0.0, -H, 0.0, None);
    coupled.coupling = Some(Coupling {
        kind: JointKind::Revolute,
        terms: vec![(1, -1.0), (2, -1.0)],
    });
    let torso_rows = vec![
        dh(0.0, 0.3, H, 0.0, j("t1")),
        dh(0.25, 0.0, 0.0, 0.0, j("t2")),
        dh(0.25, 0.0, 0.0, 0.0, j("t3")),
        coupled,
    ];
    let arm = |side: f64, p: &str| {
        vec![
            dh(0.0, side * 0.2, H, 0.0, j(&format!("{p}1"))),
            dh(0.3, 0.0, 0.0, 0.0, j(&format!("{p}2"))),
            dh(0.25, 0.0, 0.0, 0.0, j(&format!("{p}3"))),
        ]
    };
    let from_row = torso_rows.len();
    let mut rows = torso_rows;
    rows.extend(arm(1.0, "r"));
    Model {
        name: "torso".into(),
        rows,
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Point([0.05, 0.0, 0.02]),
        branches: vec![Branch {
            name: "left".into(),
            from_row,
            rows: arm(-1.0, "l"),
            tool: Tool::Point([0.05, 0.0, -0.02]),
        }],
        statics: Statics::default(),
    }
}

/// A standard normal sample (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// `states` random joint states of `truth`, each measuring both tools with noise `NOISE_M` (or none).
fn measure(truth: &Model, states: usize, noisy: bool, rng: &mut ChaCha8Rng) -> Dataset {
    let k = Kinematics::new(truth).unwrap();
    let sampler = JointSampler::new(truth);
    let mut d = Dataset::default();
    for _ in 0..states {
        let q = sampler.sample(rng);
        for tool in 0..k.n_tools() {
            let p = k.tool_position_of(&q, None, tool).unwrap();
            let n = Vector3::from_fn(|_, _| if noisy { NOISE_M * normal(rng) } else { 0.0 });
            let mut m = Measurement::position(q.clone(), p + n);
            m.tool = tool;
            d.measurements.push(m);
        }
    }
    d
}

#[test]
fn a_two_arm_torso_with_a_coupled_joint_calibrates_to_the_noise_floor() {
    let nominal = torso();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let truth = perturb(&nominal, &Tolerances::default(), &mut rng).unwrap();
    let train = measure(&truth, TRAIN_STATES, true, &mut rng);
    let mut test_rng = ChaCha8Rng::seed_from_u64(8);
    let test = measure(&truth, TEST_STATES, true, &mut test_rng);
    let mut test_rng = ChaCha8Rng::seed_from_u64(8);
    let test_truth = measure(&truth, TEST_STATES, false, &mut test_rng);
    assert_eq!(train.n_tools_measured(), 2);

    let cal = calibrate_selecting(
        &nominal,
        &train,
        Some(&test),
        &CalibOptions::default(),
        &SelectOptions::default(),
    )
    .unwrap();
    let floor = evaluate(&Kinematics::new(&truth).unwrap(), &test)
        .unwrap()
        .mean_mm;
    let k_cal = Kinematics::new(&cal.model).unwrap();
    let vs_truth = evaluate(&k_cal, &test_truth).unwrap().mean_mm;
    let before = evaluate(&Kinematics::new(&nominal).unwrap(), &test)
        .unwrap()
        .mean_mm;
    let after = cal.test.as_ref().unwrap().after.mean_mm;
    // Each hand on its own: a branch the fit left alone would show here.
    let per_tool = |k: &Kinematics, tool: usize| {
        let d = Dataset {
            measurements: test_truth
                .measurements
                .iter()
                .filter(|m| m.tool == tool)
                .cloned()
                .collect(),
        };
        evaluate(k, &d).unwrap().mean_mm
    };
    println!(
        "torso: uncalibrated {before:.2} mm, calibrated {after:.3} mm, floor {floor:.3} mm, vs truth \
         {vs_truth:.3} mm (right {:.3}, left {:.3}); freed {:?}",
        per_tool(&k_cal, 0),
        per_tool(&k_cal, 1),
        cal.selection.as_ref().map(|s| s.freed())
    );
    assert!(
        before > 10.0 * floor,
        "the errors put in are too small to test"
    );
    assert!(
        after <= floor * (1.0 + FLOOR_FRACTION),
        "calibrated {after:.3} mm vs floor {floor:.3} mm"
    );
    assert!(per_tool(&k_cal, 0) < TRUTH_MM && per_tool(&k_cal, 1) < TRUTH_MM);
}

#[test]
fn a_measurement_of_a_tool_the_model_does_not_have_is_refused_by_number() {
    let nominal = torso();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut train = measure(&nominal, 40, true, &mut rng);
    train.measurements[5].tool = 2;
    let err = calibrate(&nominal, &train, None, &CalibOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("measurement 6") && msg.contains("tool 2"),
        "{msg}"
    );
}
