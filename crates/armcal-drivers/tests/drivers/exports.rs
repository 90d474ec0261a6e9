//! The LeRobot calibration export (moved here from armcal-kinematics with its tests): round trips
//! through the file, what the format cannot hold, and golden files of its output; the calibrated
//! models the Manus tests share.

use armcal_kinematics::{Kinematics, Model, builtin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_q(rng: &mut ChaCha8Rng, model: &Model) -> Vec<f64> {
    model
        .joint_limits()
        .iter()
        .map(|&(lo, hi)| rng.random_range(lo..=hi))
        .collect()
}

/// The largest position and angle difference of the tool between two models over random joint states.
pub(super) fn max_fk_difference(
    a: &Model,
    b: &Model,
    rng: &mut ChaCha8Rng,
    states: usize,
) -> (f64, f64) {
    let (ka, kb) = (Kinematics::new(a).unwrap(), Kinematics::new(b).unwrap());
    assert_eq!(a.n_joints(), b.n_joints());
    let (mut dp, mut da) = (0.0_f64, 0.0_f64);
    for _ in 0..states {
        let q = random_q(rng, a);
        let (pa, pb) = (ka.tool_pose(&q).unwrap(), kb.tool_pose(&q).unwrap());
        dp = dp.max((pa.translation.vector - pb.translation.vector).norm());
        da = da.max(pa.rotation.angle_to(&pb.rotation));
    }
    (dp, da)
}

/// `m` with the base and tool of a calibration and the name of a calibrated `model`.
pub(super) fn with_calibrated_frames(mut m: Model, model: &Model) -> Model {
    use armcal_kinematics::{Pose6, Tool};
    m.world_from_base = Pose6 {
        x: 0.4,
        y: -0.1,
        z: 0.02,
        roll: 0.01,
        pitch: -0.03,
        yaw: 2.0,
    };
    m.tool = Tool::Point([0.001, -0.002, 0.035]);
    m.name = format!("{} calibrated", model.name);
    m
}

fn fixture_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/exports")
}

// ---------------------------------------------------------------------------------------------
// Calibrated-looking models (shared with the Manus tests)

/// Export → read → apply → FK must equal the calibrated FK to this (m).
const EXPORT_ROUND_TRIP_TOLERANCE_M: f64 = 1e-9;

/// The Manus arm with every DH number, every gain, the base and the tool moved.
pub(super) fn perturbed(model: &Model, rng: &mut ChaCha8Rng, gains: bool) -> Model {
    use armcal_kinematics::RowGeometry;
    let mut m = model.clone();
    for row in &mut m.rows {
        if let RowGeometry::Dh(dh) = &mut row.geometry {
            dh.a += rng.random_range(-0.003..0.003);
            dh.d += rng.random_range(-0.003..0.003);
            dh.alpha += rng.random_range(-0.02..0.02);
            dh.theta += rng.random_range(-0.05..0.05);
        }
        if let (Some(j), true) = (&mut row.joint, gains) {
            j.gain = rng.random_range(0.97..1.03);
        }
    }
    with_calibrated_frames(m, model)
}

// ---------------------------------------------------------------------------------------------
// LeRobot calibration JSON

fn lerobot_fixture() -> (String, armcal_drivers::export::lerobot::LerobotCalibration) {
    // A calibration laid out as LeRobot writes it; the numbers are an example, not a real arm's.
    let path = fixture_dir().join("so101_lerobot_calibration.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let cal = armcal_drivers::export::lerobot::lerobot_from_json(&text, &path).unwrap();
    (text, cal)
}

#[test]
fn lerobot_calibration_reads_and_writes_back_byte_identical() {
    let (text, cal) = lerobot_fixture();
    assert_eq!(cal.motors.len(), 6);
    assert_eq!(cal.motors[5].0, "gripper");
    assert_eq!(cal.motor("shoulder_pan").unwrap().homing_offset, -1474);
    assert_eq!(armcal_drivers::export::lerobot::lerobot_to_json(&cal), text);
}

fn with_theta_offsets(model: &Model, offsets: &[f64]) -> Model {
    let mut m = model.clone();
    let mut k = 0;
    for row in &mut m.rows {
        if let (Some(_), armcal_kinematics::RowGeometry::Dh(dh)) = (&row.joint, &mut row.geometry) {
            dh.theta += offsets[k];
            k += 1;
        }
    }
    m
}

#[test]
fn lerobot_homing_offsets_carry_whole_tick_zero_corrections_exactly() {
    use armcal_drivers::export::lerobot::*;
    let nominal = builtin("so101").unwrap();
    let (_, existing) = lerobot_fixture();
    let ticks = [3.0, -7.0, 12.0, -1.0, 25.0];
    let offsets: Vec<f64> = ticks.iter().map(|t| t * LEROBOT_RAD_PER_TICK).collect();
    let calibrated = with_theta_offsets(&nominal, &offsets);
    let export = lerobot_calibration(&nominal, &calibrated, &existing).unwrap();
    assert!(export.not_exported.is_empty(), "{:?}", export.not_exported);
    // Δθ = +3 ticks lowers the homing offset by 3 (Present_Position = Actual − Homing_Offset).
    let h = |c: &LerobotCalibration, n: &str| c.motor(n).unwrap().homing_offset;
    assert_eq!(h(&export.calibration, "shoulder_pan"), -1474 - 3);
    assert_eq!(h(&export.calibration, "gripper"), h(&existing, "gripper"));
    let text = lerobot_to_json(&export.calibration);
    let back = lerobot_from_json(&text, std::path::Path::new("new.json")).unwrap();
    let applied = apply_lerobot_calibration(&nominal, &existing, &back).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (dp, _) = max_fk_difference(&calibrated, &applied, &mut rng, 200);
    println!("LeRobot round trip (whole ticks): worst {dp:.2e} m");
    assert!(dp <= EXPORT_ROUND_TRIP_TOLERANCE_M, "{dp}");
}

#[test]
fn lerobot_reports_the_sub_tick_residual_and_what_it_cannot_export() {
    use armcal_drivers::export::lerobot::*;
    let nominal = builtin("so101").unwrap();
    let (_, existing) = lerobot_fixture();
    let offsets = [0.0123, -0.0456, 0.0031, 0.02, -0.0077];
    let mut calibrated = with_theta_offsets(&nominal, &offsets);
    let export = lerobot_calibration(&nominal, &calibrated, &existing).unwrap();
    assert!(export.not_exported.is_empty());
    for (_, r) in &export.residual_rad {
        assert!(r.abs() <= 0.5 * LEROBOT_RAD_PER_TICK + 1e-15, "{r}");
    }
    // The applied model plus the reported residuals is the calibrated model.
    let applied = apply_lerobot_calibration(&nominal, &existing, &export.calibration).unwrap();
    let residuals: Vec<f64> = export.residual_rad.iter().map(|(_, r)| *r).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (dp, _) = max_fk_difference(
        &calibrated,
        &with_theta_offsets(&applied, &residuals),
        &mut rng,
        100,
    );
    assert!(dp <= EXPORT_ROUND_TRIP_TOLERANCE_M, "{dp}");
    let (dp_quantised, _) = max_fk_difference(&calibrated, &applied, &mut rng, 100);
    println!("LeRobot: sub-tick residual costs at most {dp_quantised:.2e} m over 100 states");
    calibrated.tool = armcal_kinematics::Tool::Point([0.0, 0.0, -0.1]);
    calibrated.rows[1].joint.as_mut().unwrap().gain = 1.02;
    let export = lerobot_calibration(&nominal, &calibrated, &existing).unwrap();
    assert_eq!(
        export.not_exported,
        vec!["row2.gain", "tool.x", "tool.y", "tool.z"]
    );
}

// ---------------------------------------------------------------------------------------------
// Golden files: the exports' output, byte for byte, as they wrote it before they moved here

/// A calibrated-looking model without random numbers (so the golden files never depend on an RNG).
pub(super) fn smoothly_perturbed(model: &Model, k: f64, gains: bool) -> Model {
    use armcal_kinematics::RowGeometry;
    let mut m = model.clone();
    for (i, row) in m.rows.iter_mut().enumerate() {
        let s = (i as f64 + 1.0) * k;
        if let RowGeometry::Dh(dh) = &mut row.geometry {
            dh.a += 0.003 * s.sin();
            dh.d += 0.002 * (1.3 * s).cos();
            dh.alpha += 0.02 * (0.7 * s).sin();
            dh.theta += 0.05 * (1.9 * s).cos();
        }
        if let (Some(j), true) = (&mut row.joint, gains) {
            j.gain = 1.0 + 0.03 * (2.3 * s).sin();
        }
    }
    with_calibrated_frames(m, model)
}

const GOLDEN_CASES: [(f64, bool); 3] = [(0.37, true), (1.1, false), (2.9, true)];

fn golden(name: &str) -> String {
    std::fs::read_to_string(fixture_dir().join(format!("golden_{name}"))).unwrap()
}

#[test]
fn lerobot_export_output_and_residuals_are_identical_to_the_golden_files() {
    use armcal_drivers::export::lerobot::*;
    let so101 = builtin("so101").unwrap();
    let (_, existing) = lerobot_fixture();
    for (k, gains) in GOLDEN_CASES {
        let e =
            lerobot_calibration(&so101, &smoothly_perturbed(&so101, k, gains), &existing).unwrap();
        let mut text = lerobot_to_json(&e.calibration);
        for (j, r) in &e.residual_rad {
            text += &format!("# residual {j} {r:e}\n");
        }
        text += &format!("# not exported {}\n", e.not_exported.join(", "));
        assert_eq!(
            text,
            golden(&format!("lerobot_{k}_{gains}.txt")),
            "{k} {gains}"
        );
    }
}
