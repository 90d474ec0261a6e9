//! Seeded end-to-end calibration tests on simulated arms and on the real UR5 laser-tracker data.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use std::path::Path;

use armcal_calib::*;
use armcal_kinematics::{
    Dataset, DhConvention, DhField, DhRow, Joint, Kinematics, Measurement, Model, ParamId, Pose6,
    Row, RowGeometry, Tool, builtin, read_dataset,
};
use armcal_sim::measure::{measure_states, sample_states};
use armcal_sim::{SimConfig, Tolerances, perturb, simulate_robot};
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;

/// `lm` must reach the noise floor on the test set (mean distance) within this fraction.
const LM_FLOOR_FRACTION: f64 = 0.05;
/// `lm` against the noise-free truth, mm.
const LM_TRUTH_MM: f64 = 0.3;
/// The seed's method must come within this much of the floor in 200 steps, mm.
const PAPER_FLOOR_MARGIN_MM: f64 = 1.0;
/// With gain errors and outliers, robust `lm` with gains free against the noise-free truth, mm.
const HARD_TRUTH_MM: f64 = 0.5;
/// With priors, the calibrated joint-1 axis (the identifiable part of the base pose) against the truth,
/// mm at the base: far below the base's 20 mm offset (a prior on the base pulled it 0.63 mm off).
const PRIOR_BASE_AXIS_MM: f64 = 0.3;
/// The same axis' direction, degrees: far below the 5° offset (a prior on the base left 0.10°).
const PRIOR_BASE_AXIS_DEG: f64 = 0.06;
/// With priors that hold the arm's own tolerances, the model against the noise-free truth may be this
/// fraction worse than without priors (a prior on the base and tool made it twice as bad).
const PRIOR_VS_FREE_FRACTION: f64 = 0.1;
/// A modified-DH arm's 1° axis tilts, as recovered by their Hayati β (degrees).
const BETA_RECOVERY_DEG: f64 = 0.25;
/// UR5: test mean after calibration, mm (the target; the thesis' hybrid method got 0.155 mm).
const UR5_TEST_MEAN_MM: f64 = 0.12;

fn manus() -> Model {
    builtin("manus").unwrap()
}

fn floor_and_truth(truth: &Model, cal: &Model, test: &Dataset, test_truth: &Dataset) -> (f64, f64) {
    let floor = evaluate(&Kinematics::new(truth).unwrap(), test)
        .unwrap()
        .mean_mm;
    let vs_truth = evaluate(&Kinematics::new(cal).unwrap(), test_truth)
        .unwrap()
        .mean_mm;
    (floor, vs_truth)
}

#[test]
fn lm_and_paper_on_four_simulated_manus_arms() {
    let cfg = SimConfig::default();
    for arm in 0..4 {
        let r = simulate_robot(&manus(), &cfg, arm).unwrap();
        let lm = calibrate(&manus(), &r.train, Some(&r.test), &CalibOptions::default()).unwrap();
        let (floor, truth) = floor_and_truth(&r.truth, &lm.model, &r.test, &r.test_truth);
        let test = lm.test.unwrap();
        println!(
            "arm {}: uncalibrated {:.2} mm, lm test {:.3} mm, floor {:.3} mm, vs truth {:.3} mm ({:?}, {} it)",
            arm + 1,
            test.before.mean_mm,
            test.after.mean_mm,
            floor,
            truth,
            lm.solver.termination,
            lm.solver.iterations
        );
        assert!((5.0..40.0).contains(&test.before.mean_mm));
        assert!(
            test.after.mean_mm <= floor * (1.0 + LM_FLOOR_FRACTION),
            "arm {arm}"
        );
        assert!(truth <= LM_TRUTH_MM, "arm {arm}: {truth}");
        assert!(lm.solver.termination.converged());

        let opts = CalibOptions {
            method: Method::Paper,
            ..CalibOptions::default()
        };
        let paper = calibrate(&manus(), &r.train, Some(&r.test), &opts).unwrap();
        let after = paper.test.unwrap().after.mean_mm;
        assert_eq!(paper.curve.len(), 201);
        println!(
            "arm {}: paper test {:.3} mm after 200 steps (floor {:.3})",
            arm + 1,
            after,
            floor
        );
        assert!(after <= floor + PAPER_FLOOR_MARGIN_MM, "arm {arm}: {after}");
        // The curve falls: the last step is far below the first on train and test.
        let (first, last) = (paper.curve[0], paper.curve[200]);
        assert!(last.train_mean_mm < 0.5 * first.train_mean_mm);
        assert!(last.test_mean_mm.unwrap() < 0.5 * first.test_mean_mm.unwrap());
    }
}

#[test]
fn robust_lm_with_gains_survives_gain_errors_and_outliers() {
    let mut cfg = SimConfig {
        tolerances: Tolerances {
            gain: 0.01,
            ..Tolerances::default()
        },
        ..SimConfig::default()
    };
    cfg.bench.noise.outlier_fraction = 0.03;
    for arm in 0..2 {
        let r = simulate_robot(&manus(), &cfg, 10 + arm).unwrap();
        assert!(r.train_outliers.iter().filter(|&&o| o).count() >= 5);
        let opts = CalibOptions {
            free_gains: true,
            ..CalibOptions::default()
        };
        let cal = calibrate(&manus(), &r.train, Some(&r.test), &opts).unwrap();
        let (_, truth) = floor_and_truth(&r.truth, &cal.model, &r.test, &r.test_truth);
        let plain = calibrate(
            &manus(),
            &r.train,
            Some(&r.test),
            &CalibOptions {
                loss: LossKind::Squared,
                ..opts.clone()
            },
        )
        .unwrap();
        let (_, truth_plain) = floor_and_truth(&r.truth, &plain.model, &r.test, &r.test_truth);
        println!(
            "arm {}: robust vs truth {truth:.3} mm, plain least squares {truth_plain:.3} mm",
            arm + 1
        );
        assert!(truth <= HARD_TRUTH_MM, "{truth}");
        assert!(truth < truth_plain);
    }
}

fn repo(rel: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

#[test]
fn ur5_laser_tracker_real_data() {
    let ur5 = builtin("ur5").unwrap();
    let train = read_dataset(&repo("data/ur5-laser-tracker/ur5_grid.csv"), Some(6)).unwrap();
    let test = read_dataset(&repo("data/ur5-laser-tracker/ur5_random.csv"), Some(6)).unwrap();
    let opts = CalibOptions {
        position_sigma_m: 5e-5,
        ..CalibOptions::default()
    };
    let cal = calibrate(&ur5, &train, Some(&test), &opts).unwrap();
    let t = cal.test.unwrap();
    println!(
        "UR5: test {:.4} mm before, {:.4} mm after (max {:.4})",
        t.before.mean_mm, t.after.mean_mm, t.after.max_mm
    );
    assert!((t.before.mean_mm - 2.565).abs() < 0.01);
    assert!(t.after.mean_mm <= UR5_TEST_MEAN_MM);
    let text: Vec<&str> = cal
        .identifiability
        .as_ref()
        .unwrap()
        .findings
        .iter()
        .map(|f| f.message.as_str())
        .collect();
    assert!(
        text.iter()
            .any(|m| m.contains("row2.d and row3.d enter only as row2.d + row3.d")),
        "{text:?}"
    );
    assert!(
        text.iter().any(|m| m.contains("row1.theta and base.yaw")),
        "{text:?}"
    );
}

#[test]
fn unknown_world_frame_is_estimated() {
    let mut cfg = SimConfig::default();
    cfg.tolerances.base_length_m = 0.002;
    cfg.tolerances.base_angle_rad = 1f64.to_radians();
    let r = simulate_robot(&manus(), &cfg, 3).unwrap();
    // Move the whole world far away and turn it: a base guess of identity is useless.
    let world_from_old = nalgebra::Isometry3::new(
        nalgebra::Vector3::new(0.8, -0.3, 0.1),
        nalgebra::Vector3::new(0.1, -0.2, 2.0),
    );
    let moved = |d: &Dataset| Dataset {
        measurements: d
            .measurements
            .iter()
            .map(|m| Measurement {
                position: world_from_old * m.position,
                covariance: None,
                ..m.clone()
            })
            .collect(),
    };
    let (train, test) = (moved(&r.train), moved(&r.test));
    let opts = CalibOptions {
        world: WorldFrame::Unknown { guess: None },
        ..CalibOptions::default()
    };
    let cal = calibrate(&manus(), &train, Some(&test), &opts).unwrap();
    let t = cal.test.unwrap();
    println!(
        "unknown world: before {:.1} mm, after {:.3} mm",
        t.before.mean_mm, t.after.mean_mm
    );
    assert!(t.before.mean_mm > 300.0);
    assert!(t.after.mean_mm < 2.2);
}

#[test]
fn poses_and_priors_work() {
    // Full-pose measurements (noise-free orientation) on a model with a tool frame.
    let cfg = SimConfig::default();
    let r = simulate_robot(&manus(), &cfg, 5).unwrap();
    let k_true = Kinematics::new(&r.truth).unwrap();
    let mut train = r.train.clone();
    for m in &mut train.measurements {
        m.orientation = Some(k_true.tool_pose(&m.q).unwrap().rotation);
    }
    let cal = calibrate(&manus(), &train, Some(&r.test), &CalibOptions::default()).unwrap();
    assert!(cal.test.unwrap().after.mean_mm < 2.0);
    let prior = CalibOptions {
        priors: Some(Priors {
            length_m: 0.002,
            angle_rad: 0.02,
            gain: 0.01,
        }),
        ..CalibOptions::default()
    };
    let cal = calibrate(&manus(), &r.train, Some(&r.test), &prior).unwrap();
    assert!(cal.test.unwrap().after.mean_mm < 2.0);
    assert!(
        cal.params
            .iter()
            .filter(|p| p.estimated)
            .all(|p| p.std.is_some())
    );
    let unc = cal.workspace_uncertainty.unwrap();
    assert!(unc.mean_mm > 0.0 && unc.mean_mm < 1.0, "{unc:?}");
}

#[test]
fn bad_input_gives_clear_errors() {
    let m = manus();
    let one = |q: Vec<f64>| Measurement::position(q, Point3::new(0.3, 0.0, 0.1));
    // fewer measurements than identifiable parameters
    let r = simulate_robot(&m, &SimConfig::default(), 0).unwrap();
    let few = Dataset {
        measurements: r.train.measurements[..4].to_vec(),
    };
    let e = calibrate(&m, &few, None, &CalibOptions::default()).unwrap_err();
    assert!(matches!(e, CalibError::TooFewMeasurements { .. }), "{e}");
    // all identical poses
    let same = Dataset {
        measurements: vec![one(vec![0.1, 0.5, 0.2, 0.1, 0.0]); 50],
    };
    let e = calibrate(&m, &same, None, &CalibOptions::default()).unwrap_err();
    assert!(e.to_string().contains("same joint state"), "{e}");
    // joint-count mismatch
    let wrong = Dataset {
        measurements: vec![one(vec![0.1, 0.5, 0.2]); 50],
    };
    let e = calibrate(&m, &wrong, None, &CalibOptions::default()).unwrap_err();
    assert!(
        e.to_string().contains("5 joints") && e.to_string().contains("3"),
        "{e}"
    );
    // NaN row
    let mut nan = r.train.clone();
    nan.measurements[7].q[2] = f64::NAN;
    let e = calibrate(&m, &nan, None, &CalibOptions::default()).unwrap_err();
    assert!(e.to_string().contains("measurement 7"), "{e}");
    // empty
    let e = calibrate(&m, &Dataset::default(), None, &CalibOptions::default()).unwrap_err();
    assert!(matches!(e, CalibError::NoMeasurements { .. }));
    // unknown parameter to fix
    let e = calibrate(
        &m,
        &r.train,
        None,
        &CalibOptions {
            fix: vec!["row9.q".into()],
            ..CalibOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("row9.q"));
}

#[test]
fn random_starts_converge_to_the_floor() {
    // A short version of `cargo run --release -p armcal-calib --example convergence` (1000 starts).
    use rand::{Rng, SeedableRng};
    let r = simulate_robot(&manus(), &SimConfig::default(), 0).unwrap();
    let floor = evaluate(&Kinematics::new(&r.truth).unwrap(), &r.test)
        .unwrap()
        .mean_mm;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let mut ok = 0;
    let n = 20;
    for _ in 0..n {
        let start = armcal_calib::convergence::perturbed_start(
            &manus(),
            0.010,
            5f64.to_radians(),
            &mut rng,
        )
        .unwrap();
        let _ = rng.random::<u8>();
        let cal = calibrate(&start, &r.train, Some(&r.test), &CalibOptions::default()).unwrap();
        if cal.test.unwrap().after.mean_mm <= floor * (1.0 + LM_FLOOR_FRACTION) {
            ok += 1;
        }
    }
    println!("{ok}/{n} random starts reached the floor");
    assert!(ok >= n - 1);
}

/// The joint-1 axis of a model in the world: the base origin and its z direction. The base's own z
/// offset and yaw are confounded with row 1's d and θ, so only this line is comparable with the truth.
fn joint1_axis(m: &Model) -> (Point3<f64>, Vector3<f64>) {
    let w = m.world_from_base.to_isometry();
    (w * Point3::origin(), w * Vector3::z())
}

/// The distance (mm) and angle (degrees) of a model's joint-1 axis from the true one.
fn joint1_axis_error(m: &Model, truth: &Model) -> (f64, f64) {
    let (p_true, u_true) = joint1_axis(truth);
    let (p, u) = joint1_axis(m);
    (
        (p - p_true).cross(&u_true).norm() * 1000.0,
        u.angle(&u_true).to_degrees(),
    )
}

#[test]
fn priors_leave_the_base_and_tool_frames_free() {
    // A Manus arm within tight manufacturing tolerances, standing 20 mm and 5° (on every axis) away from
    // where its nominal base says, and holding its pattern 15 mm off the nominal tool point.
    let nominal = manus();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
    let deg = |v: f64| v.to_radians();
    let tolerances = Tolerances {
        length_m: 0.001,
        angle_rad: deg(0.5),
        joint_zero_rad: deg(0.5),
        ..Tolerances::default()
    };
    let mut truth = perturb(&nominal, &tolerances, &mut rng).unwrap();
    truth.world_from_base = Pose6 {
        x: 0.020,
        y: -0.020,
        z: 0.020,
        roll: deg(5.0),
        pitch: deg(-5.0),
        yaw: deg(5.0),
    };
    truth.tool = Tool::Point([0.015, -0.015, 0.015]);
    let cfg = SimConfig {
        n_train: 200,
        ..SimConfig::default()
    };
    let k_nominal = Kinematics::new(&nominal).unwrap();
    let k_true = Kinematics::new(&truth).unwrap();
    let train_q = sample_states(&k_nominal, cfg.n_train, &cfg.bench, &mut rng).unwrap();
    let test_q = sample_states(&k_nominal, cfg.n_test, &cfg.bench, &mut rng).unwrap();
    let (train, _, _) = measure_states(&k_true, &train_q, &cfg.bench, 0.0, &mut rng).unwrap();
    let (test, test_truth, _) =
        measure_states(&k_true, &test_q, &cfg.bench, 0.0, &mut rng).unwrap();
    let vs_truth = |m: &Model| {
        evaluate(&Kinematics::new(m).unwrap(), &test_truth)
            .unwrap()
            .mean_mm
    };
    // Priors that say exactly what the arm's tolerances are: 1 mm, 0.5°, 1 %.
    let opts = CalibOptions {
        priors: Some(Priors {
            length_m: tolerances.length_m,
            angle_rad: tolerances.angle_rad,
            gain: 0.01,
        }),
        ..CalibOptions::default()
    };
    let with = calibrate(&nominal, &train, Some(&test), &opts).unwrap();
    let without = calibrate(&nominal, &train, Some(&test), &CalibOptions::default()).unwrap();
    let (axis_mm, axis_deg) = joint1_axis_error(&with.model, &truth);
    let (free_mm, free_deg) = joint1_axis_error(&without.model, &truth);
    let (truth_with, truth_without) = (vs_truth(&with.model), vs_truth(&without.model));
    println!(
        "with priors: joint-1 axis {axis_mm:.3} mm, {axis_deg:.3}° off, {truth_with:.3} mm against \
         the noise-free truth; without: {free_mm:.3} mm, {free_deg:.3}°, {truth_without:.3} mm"
    );
    assert!(axis_mm < PRIOR_BASE_AXIS_MM, "{axis_mm} mm");
    assert!(axis_deg < PRIOR_BASE_AXIS_DEG, "{axis_deg}°");
    assert!(
        truth_with <= truth_without * (1.0 + PRIOR_VS_FREE_FRACTION),
        "{truth_with} mm with priors, {truth_without} mm without"
    );
}

/// A four-joint modified-DH (Craig) arm of the Manus' size: a base yaw, then shoulder, elbow and wrist
/// pitch about parallel axes.
fn modified_manus() -> Model {
    let mdh = |a: f64, d: f64, alpha_deg: f64| {
        RowGeometry::Dh(DhRow {
            convention: DhConvention::Modified,
            a,
            d,
            alpha: alpha_deg.to_radians(),
            theta: 0.0,
            beta: None,
        })
    };
    let rows = [
        mdh(0.0, 0.1, 0.0),
        mdh(0.0, 0.0, 90.0),
        mdh(0.108, 0.0, 0.0),
        mdh(0.112, 0.0, 0.0),
    ];
    Model {
        name: "modified".into(),
        rows: rows
            .into_iter()
            .enumerate()
            .map(|(i, g)| Row::new(g, Some(Joint::revolute(&format!("q{}", i + 1), -1.5, 1.5))))
            .collect(),
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Point([0.02, 0.0, 0.0]),
        branches: Vec::new(),
        statics: Default::default(),
    }
}

#[test]
fn modified_dh_arms_get_hayati_beta_on_parallel_axes_too() {
    // The true arm's parallel axes are tilted (β within the angle tolerance): only a β can say so.
    let nominal = modified_manus();
    let mut tilted = nominal.clone();
    assert_eq!(
        tilted.add_hayati_beta_where_parallel(5f64.to_radians()),
        vec![0, 2, 3]
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(43);
    let mut truth = perturb(&tilted, &Tolerances::default(), &mut rng).unwrap();
    // The elbow and wrist axes tilted by 1° about their rows' y axes.
    for (row, beta_deg) in [(2, 1.0f64), (3, -1.0)] {
        let id = ParamId::Dh {
            row,
            field: DhField::Beta,
        };
        truth.set(id, beta_deg.to_radians()).unwrap();
    }
    let cfg = SimConfig::default();
    let k_true = Kinematics::new(&truth).unwrap();
    let k_nominal = Kinematics::new(&nominal).unwrap();
    let train_q = sample_states(&k_nominal, cfg.n_train, &cfg.bench, &mut rng).unwrap();
    let test_q = sample_states(&k_nominal, cfg.n_test, &cfg.bench, &mut rng).unwrap();
    let (train, _, _) = measure_states(&k_true, &train_q, &cfg.bench, 0.0, &mut rng).unwrap();
    let (test, test_truth, _) =
        measure_states(&k_true, &test_q, &cfg.bench, 0.0, &mut rng).unwrap();
    let cal = calibrate(&nominal, &train, Some(&test), &CalibOptions::default()).unwrap();
    let plain = calibrate(
        &nominal,
        &train,
        Some(&test),
        &CalibOptions {
            hayati: false,
            ..CalibOptions::default()
        },
    )
    .unwrap();
    let (floor, vs_truth) = floor_and_truth(&truth, &cal.model, &test, &test_truth);
    let (_, plain_truth) = floor_and_truth(&truth, &plain.model, &test, &test_truth);
    let after = cal.test.as_ref().unwrap().after.mean_mm;
    println!(
        "modified DH: with β test {after:.3} mm (floor {floor:.3}), {vs_truth:.3} mm against the \
         truth; without β {plain_truth:.3} mm"
    );
    assert_eq!(cal.hayati_rows, vec![0, 2, 3]);
    assert!(
        after <= floor * (1.0 + LM_FLOOR_FRACTION),
        "{after} vs {floor}"
    );
    assert!(vs_truth <= LM_TRUTH_MM, "{vs_truth}");
    assert!(vs_truth < plain_truth, "{vs_truth} vs {plain_truth}");
    for (name, beta_deg) in [("row3.beta", 1.0), ("row4.beta", -1.0)] {
        let p = cal.params.iter().find(|p| p.name == name).unwrap();
        let err_deg = (p.calibrated.to_degrees() - beta_deg).abs();
        assert!(
            p.estimated && err_deg < BETA_RECOVERY_DEG,
            "{name}: {err_deg}°"
        );
    }
}
