//! The Manus export: the files load with Manus's own reading rules (the C++ check under
//! `tools/manus_check`, compiled against yaml-cpp, wrote `fixtures/manus/manus_check.json`) and give
//! the calibrated model's forward kinematics.
//!
//! Regenerate the fixtures: `ARMCAL_REGENERATE_MANUS=1 cargo test -p armcal-drivers --test drivers
//! manus` (writes the exported files and the tick readings), then `tools/manus_check/run.sh`.

use std::path::{Path, PathBuf};

use armcal_drivers::ServoJoint;
use armcal_drivers::export::manus::*;
use armcal_drivers::export::manus_rows::ManusRow;
use armcal_kinematics::{DhConvention, Kinematics, Model, RowGeometry, builtin};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Manus's forward kinematics from its files must be the calibrated model's within this (mm): the
/// acceptance figure; what is left is Manus's float32 numbers.
const MANUS_FK_TOLERANCE_MM: f64 = 0.01;
/// armcal's own reimplementation of Manus's chain (f64) must agree with the model to this (m).
const EXACT_TOLERANCE_M: f64 = 1e-9;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/manus")
}

fn servos() -> Vec<ServoJoint> {
    let path = dir().join("servos.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    armcal_drivers::openservo::servo_table_from_manus_yaml(&text, &path).unwrap()
}

/// A calibration as `armcal calibrate` leaves it on the Manus arm: every DH number, the gains, a
/// Hayati β on the parallel rows 2 and 3, the base and an off-axis tool point.
fn calibrated() -> Model {
    let nominal = builtin("manus").unwrap();
    let mut m = super::exports::smoothly_perturbed(&nominal, 0.37, true);
    for (row, beta) in [(1, 0.004), (2, -0.0025)] {
        let RowGeometry::Dh(dh) = &mut m.rows[row].geometry else {
            panic!("row {row}")
        };
        dh.beta = Some(beta);
    }
    super::exports::with_calibrated_frames(m, &nominal)
}

/// Tick readings over the servos' ranges, deterministic.
fn readings(servos: &[ServoJoint], n: usize) -> Vec<Vec<i32>> {
    (0..n)
        .map(|i| {
            servos
                .iter()
                .enumerate()
                .map(|(j, s)| {
                    let f = ((i as f64 + 0.5) / n as f64 + 0.29 * j as f64).fract();
                    let (lo, hi) = (f64::from(s.map.min_ticks), f64::from(s.map.max_ticks));
                    (lo + f * (hi - lo)).round() as i32
                })
                .collect()
        })
        .collect()
}

#[test]
fn manus_export_files_are_the_committed_ones() {
    let files = manus_export(&builtin("manus").unwrap(), &calibrated(), &servos()).unwrap();
    let model = manus_model_to_yaml(&files);
    let motors = manus_servos_to_yaml(&files);
    let ticks: String = readings(&servos(), 40)
        .iter()
        .map(|r| {
            let cells: Vec<String> = r.iter().map(i32::to_string).collect();
            cells.join(",") + "\n"
        })
        .collect();
    let outputs = [
        ("manipulator.yaml", model),
        ("manipulator_servos.yaml", motors),
        ("ticks.csv", ticks),
    ];
    for (name, text) in outputs {
        let path = dir().join(name);
        if std::env::var_os("ARMCAL_REGENERATE_MANUS").is_some() {
            std::fs::write(&path, &text).unwrap();
        }
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            text,
            "{name} differs from the export: see this file's docs to regenerate"
        );
    }
}

#[test]
fn manus_own_reader_logic_reads_the_files_and_gives_the_calibrated_fk() {
    let check: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir().join("manus_check.json")).unwrap())
            .unwrap();
    // What the C++ reader read is what armcal's reader of the committed files reads.
    let path = dir().join("manipulator.yaml");
    let (name, rows) =
        manus_model_from_yaml(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    assert_eq!(check["name"], name.as_str());
    let read = check["rows"].as_array().unwrap();
    assert_eq!(read.len(), rows.len());
    let close = |a: f64, b: &serde_json::Value, what: &str| {
        let b = b.as_f64().unwrap();
        assert!(
            (a - b).abs() <= 1e-6 * (1.0 + a.abs()),
            "{what}: {a} vs {b}"
        );
    };
    for (i, (r, c)) in rows.iter().zip(read).enumerate() {
        let (ty, theta, alpha, d, a) = match *r {
            ManusRow::Rotation {
                alpha, d, a, safe, ..
            } => ("rotation", safe, alpha, d, a),
            ManusRow::Translation {
                theta,
                alpha,
                a,
                safe,
                ..
            } => ("translation", theta, alpha, safe, a),
            ManusRow::Fixed { theta, alpha, d, a } => ("fixed", theta, alpha, d, a),
            ManusRow::Gripper { grip, .. } => ("gripper", 0.0, 0.0, grip, 0.0),
        };
        assert_eq!(c["type"], ty, "row {i}");
        close(theta, &c["theta"], &format!("row {i} theta"));
        close(alpha, &c["alpha"], &format!("row {i} alpha"));
        // Manus keeps lengths in the file's millimetres.
        close(d * 1000.0, &c["d"], &format!("row {i} d"));
        close(a * 1000.0, &c["a"], &format!("row {i} a"));
    }
    let spath = dir().join("manipulator_servos.yaml");
    let motors = manus_motors_from_yaml(&std::fs::read_to_string(&spath).unwrap(), &spath).unwrap();
    for (m, c) in motors.iter().zip(check["motors"].as_array().unwrap()) {
        assert_eq!(c["id"], i64::from(m.id));
        assert_eq!(c["center"], i64::from(m.center));
        assert_eq!(
            (c["min"].clone(), c["max"].clone()),
            (m.min.into(), m.max.into())
        );
        close(m.factor, &c["factor"], "factor");
    }
    // Manus's forward kinematics against the calibrated model at the same tick readings.
    let servos = servos();
    let k = Kinematics::new(&calibrated()).unwrap();
    let fk = check["fk_mm"].as_array().unwrap();
    let ticks = check["ticks"].as_array().unwrap();
    assert!(fk.len() >= 40 && fk.len() == ticks.len());
    let mut worst = 0.0_f64;
    for (t, p) in ticks.iter().zip(fk) {
        let t: Vec<f64> = t
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let q = joint_values(&servos[..servos.len() - 1], &t);
        let want = k.tool_position(&q).unwrap() * 1000.0;
        let got: Vec<f64> = p
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let d = ((got[0] - want.x).powi(2) + (got[1] - want.y).powi(2) + (got[2] - want.z).powi(2))
            .sqrt();
        worst = worst.max(d);
    }
    println!(
        "Manus reader (yaml-cpp, float) vs armcal: worst {worst:.2e} mm over {} readings",
        fk.len()
    );
    assert!(worst <= MANUS_FK_TOLERANCE_MM, "{worst} mm");
}

#[test]
fn manus_export_is_exact_for_random_calibrations() {
    let nominal = builtin("manus").unwrap();
    let servos = servos();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst = 0.0_f64;
    for i in 0..30 {
        let mut c = super::exports::perturbed(&nominal, &mut rng, true);
        if i % 2 == 0 {
            let RowGeometry::Dh(dh) = &mut c.rows[2].geometry else {
                panic!()
            };
            dh.beta = Some(0.003 * (i as f64 - 15.0) / 15.0);
        }
        if i % 3 == 0 {
            c.tool = armcal_kinematics::Tool::Frame(armcal_kinematics::Pose6::from_xyz_rpy(
                [0.01, -0.02, 0.05],
                [0.1, -0.2, 0.3],
            ));
        }
        let files = manus_export(&nominal, &c, &servos).unwrap();
        // The written files read back to the same rows.
        let text = manus_model_to_yaml(&files);
        let (_, rows) = manus_model_from_yaml(&text, Path::new("m.yaml")).unwrap();
        let back = ManusFiles {
            rows,
            ..files.clone()
        };
        worst = worst.max(max_fk_difference(&c, &back, &servos, 100).unwrap());
    }
    println!("Manus export (f64 chain): worst {worst:.2e} m");
    assert!(worst <= EXACT_TOLERANCE_M, "{worst} m");
}

#[test]
fn manus_whole_tick_corrections_go_into_the_centre_and_gains_into_the_factor() {
    let nominal = builtin("manus").unwrap();
    let servos = servos();
    let mut c = nominal.clone();
    let RowGeometry::Dh(dh) = &mut c.rows[0].geometry else {
        panic!()
    };
    dh.theta += 10.0 * 0.0009380807; // ten ticks of motor 17
    c.rows[2].joint.as_mut().unwrap().gain = 1.01;
    let files = manus_export(&nominal, &c, &servos).unwrap();
    assert_eq!(files.motors[0].center, 2264 - 10);
    assert!((files.motors[2].factor - 0.0009304994 * 1.01).abs() < 1e-15);
    assert_eq!(files.motors[5], ManusMotor::from_servo(&servos[5]).unwrap());
    // Whole ticks leave nothing below a tick: no extra fixed row, the gripper row last.
    assert_eq!(files.rows.len(), nominal.rows.len() + 1);
    assert!(matches!(files.rows.last(), Some(ManusRow::Gripper { .. })));
    let text = manus_servos_to_yaml(&files);
    assert!(
        text.contains("- {id: 17, min: 164, max: 3920, center: 2254, factor: 0.0009380807}"),
        "{text}"
    );
}

#[test]
fn manus_export_refuses_what_it_cannot_hold_and_names_the_alternative() {
    let nominal = builtin("manus").unwrap();
    let servos = servos();
    let mut mdh = nominal.clone();
    let RowGeometry::Dh(dh) = &mut mdh.rows[1].geometry else {
        panic!()
    };
    dh.convention = DhConvention::Modified;
    let e = manus_export(&mdh, &mdh, &servos).unwrap_err().to_string();
    assert!(
        e.contains("modified DH") && e.contains("--format urdf"),
        "{e}"
    );
    let e = manus_export(&nominal, &nominal, &servos[..5])
        .unwrap_err()
        .to_string();
    assert!(e.contains("gripper") && e.contains("5 motors"), "{e}");
    let bad = "motors:\n  - {id: 17, min: 164, max: 3920, center: 36.14, factor: 0.00094}\n";
    let e = manus_motors_from_yaml(bad, Path::new("s.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("center"), "{e}");
}
