//! The LeRobot export carries the calibration: simulated SO-101 arms (joint zeros ±3.5°, lengths
//! ±2 mm, angles ±1°, the simulator's default tolerances) are calibrated, exported to a LeRobot
//! calibration JSON, and the test set is read through that file with LeRobot's own tick ↔ degree
//! arithmetic, reimplemented here from its source (huggingface/lerobot):
//! - `src/lerobot/motors/motors_bus.py`, `MotorsBus._normalize`, `MotorNormMode.DEGREES`:
//!   `degrees = (Present_Position − mid)·360/max_res`, `mid = (range_min + range_max)/2`,
//!   `max_res = model_resolution_table["sts3215"] − 1 = 4095`; `_unnormalize` is its inverse;
//! - `src/lerobot/motors/feetech/feetech.py`, `FeetechMotorsBus._get_half_turn_homings`:
//!   `Present_Position = Actual_Position − Homing_Offset`.
//!
//! The servo's actual position is what the file cannot change: the test set's joint values are the
//! degrees LeRobot gives through the base file, so `Actual = q·4095/360 + mid_base + H_base` (exact,
//! not rounded to a tick: only the file's integer offsets quantise), and the exported file reads
//! `(Actual − H_new − mid_new)·360/4095` degrees, which the nominal model's FK turns into a tool
//! position.
//!
//! The first arm's exported file is a golden fixture (`fixtures/lerobot/so101_sim_arm1.json`) that
//! LeRobot's own code loaded (`tools/lerobot/load_calibration.py`: `Robot._load_calibration`, and
//! `MotorsBus._normalize` on a few positions, recorded in `fixtures/lerobot/lerobot_loaded.json`).
//! Rewrite both with `ARMCAL_WRITE_FIXTURES=1 cargo test -p armcal-pipeline --test lerobot_export`,
//! then `bash tools/lerobot/setup.sh && tools/lerobot/.venv/bin/python tools/lerobot/load_calibration.py
//! crates/armcal-pipeline/tests/fixtures/lerobot/so101_sim_arm1.json --json
//! crates/armcal-pipeline/tests/fixtures/lerobot/lerobot_loaded.json`.
//!
//! The acceptance compares with the *joint-zero level*: the nominal model with each joint's true zero
//! correction (the true arm's θ minus the nominal θ on every revolute joint row), i.e. what a perfect
//! joint-zero calibration could give. The test error through the exported file must fall by at least
//! [`MIN_SHARE_OF_JOINT_ZERO_LEVEL`] of the fall that level reaches.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use armcal_calib::{CalibOptions, calibrate, evaluate};
use armcal_drivers::export::lerobot::{lerobot_calibration, lerobot_from_json, lerobot_to_json};
use armcal_kinematics::{Dataset, Kinematics, Model, RowGeometry, builtin};
use armcal_pipeline::export::{lerobot_export, lerobot_summary};
use armcal_sim::{Bench, SimConfig, simulate_robot};

/// Simulated arms.
const ARMS: u64 = 3;
/// The brief's acceptance: the exported file keeps at least 80 % of the joint-zero level's fall.
const MIN_SHARE_OF_JOINT_ZERO_LEVEL: f64 = 0.8;
/// STS3215 resolution − 1 (`max_res` in `_normalize`).
const MAX_RES: f64 = 4095.0;

/// One motor of a LeRobot file, read with serde_json alone (not armcal's reader).
struct Motor {
    homing_offset: f64,
    range_min: f64,
    range_max: f64,
}

fn motor(file: &serde_json::Value, name: &str) -> Motor {
    let m = &file[name];
    let int = |k: &str| m[k].as_i64().unwrap_or_else(|| panic!("{name}.{k}")) as f64;
    Motor {
        homing_offset: int("homing_offset"),
        range_min: int("range_min"),
        range_max: int("range_max"),
    }
}

/// `_unnormalize` (DEGREES) without its `int()`, then `Actual = Present + Homing_Offset`.
fn actual_from_degrees(deg: f64, m: &Motor) -> f64 {
    let mid = (m.range_min + m.range_max) / 2.0;
    deg * MAX_RES / 360.0 + mid + m.homing_offset
}

/// `Present = Actual − Homing_Offset`, then `_normalize` (DEGREES).
fn degrees_from_actual(actual: f64, m: &Motor) -> f64 {
    let present = actual - m.homing_offset;
    let mid = (m.range_min + m.range_max) / 2.0;
    (present - mid) * 360.0 / MAX_RES
}

/// The test set as LeRobot reads it with `new` after the arm was measured through `base`.
fn read_through(test: &Dataset, joints: &[String], base: &str, new: &str) -> Dataset {
    let base: serde_json::Value = serde_json::from_str(base).unwrap();
    let new: serde_json::Value = serde_json::from_str(new).unwrap();
    let mut out = test.clone();
    for m in &mut out.measurements {
        for (q, name) in m.q.iter_mut().zip(joints) {
            let actual = actual_from_degrees(q.to_degrees(), &motor(&base, name));
            *q = degrees_from_actual(actual, &motor(&new, name)).to_radians();
        }
    }
    out
}

/// The nominal model with the true arm's joint zeros.
fn with_true_zeros(nominal: &Model, truth: &Model) -> Model {
    let mut m = nominal.clone();
    for (row, t) in m.rows.iter_mut().zip(&truth.rows) {
        if let (Some(_), RowGeometry::Dh(dh), RowGeometry::Dh(tdh)) =
            (&row.joint, &mut row.geometry, &t.geometry)
        {
            dh.theta = tdh.theta;
        }
    }
    m
}

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/lerobot")
        .join(name)
}

fn mean_mm(model: &Model, data: &Dataset) -> f64 {
    evaluate(&Kinematics::new(model).unwrap(), data)
        .unwrap()
        .mean_mm
}

#[test]
fn the_lerobot_file_carries_the_joint_zero_calibration_read_with_lerobots_arithmetic() {
    let nominal = builtin("so101").unwrap();
    let joints: Vec<String> = nominal.joints().map(|j| j.name.clone()).collect();
    let base_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../armcal-drivers/tests/fixtures/exports/so101_lerobot_calibration.json");
    let base_text = std::fs::read_to_string(&base_path).unwrap();
    let base = lerobot_from_json(&base_text, &base_path).unwrap();
    let cfg = SimConfig {
        n_train: 300,
        n_test: 300,
        bench: Bench::for_model(&nominal),
        seed: 10,
        ..SimConfig::default()
    };
    println!(
        "arm | nominal | through the exported file | full model | true joint-zero level | θ-only export (old) | share of the joint-zero level (mm, test mean)"
    );
    for arm in 0..ARMS {
        let robot = simulate_robot(&nominal, &cfg, arm).unwrap();
        let cal = calibrate(
            &nominal,
            &robot.train,
            Some(&robot.test),
            &CalibOptions::default(),
        )
        .unwrap();
        let states: Vec<Vec<f64>> = robot
            .train
            .measurements
            .iter()
            .map(|m| m.q.clone())
            .collect();
        let report =
            lerobot_export(&nominal, &cal.model, &base, &states, Some(&robot.test)).unwrap();
        let new_text = lerobot_to_json(&report.export.calibration);
        // The gripper is no joint of the model: its entry passes through as it was.
        let (b, n): (serde_json::Value, serde_json::Value) = (
            serde_json::from_str(&base_text).unwrap(),
            serde_json::from_str(&new_text).unwrap(),
        );
        assert_eq!(b["gripper"], n["gripper"]);
        if arm == 0 {
            let golden = fixture("so101_sim_arm1.json");
            if std::env::var_os("ARMCAL_WRITE_FIXTURES").is_some() {
                std::fs::write(&golden, &new_text).unwrap();
            }
            assert_eq!(
                std::fs::read_to_string(&golden).unwrap(),
                new_text,
                "the export changed: rewrite the fixture and re-run tools/lerobot/load_calibration.py"
            );
        }
        let through_file = read_through(&robot.test, &joints, &base_text, &new_text);
        let exported = mean_mm(&nominal, &through_file);
        let nominal_mm = mean_mm(&nominal, &robot.test);
        let full = mean_mm(&cal.model, &robot.test);
        let zero_level = mean_mm(&with_true_zeros(&nominal, &robot.truth), &robot.test);
        // What the export did before the refit: the calibrated model's own θ corrections.
        let old = lerobot_calibration(&nominal, &cal.model, &base).unwrap();
        let old_mm = mean_mm(
            &nominal,
            &read_through(
                &robot.test,
                &joints,
                &base_text,
                &lerobot_to_json(&old.calibration),
            ),
        );
        let share = (nominal_mm - exported) / (nominal_mm - zero_level);
        println!(
            "{} | {nominal_mm:.2} | {exported:.2} | {full:.2} | {zero_level:.2} | {old_mm:.2} | {:.0} %",
            arm + 1,
            100.0 * share
        );
        for line in lerobot_summary(&report) {
            println!("    {line}");
        }
        // The library's own figure (its model of the file) is the reimplemented arithmetic's.
        let lib = report.on_test.unwrap();
        assert!(
            (lib.exported.mean_mm - exported).abs() < 1e-6,
            "library {} mm vs LeRobot's arithmetic {exported} mm",
            lib.exported.mean_mm
        );
        assert!((lib.nominal.mean_mm - nominal_mm).abs() < 1e-9);
        assert!(
            nominal_mm - zero_level > 1.0,
            "arm {arm}: the joint zeros must matter for the test to mean anything"
        );
        assert!(
            share >= MIN_SHARE_OF_JOINT_ZERO_LEVEL,
            "arm {}: through the exported file {exported:.2} mm keeps {:.0} % of the joint-zero level's fall ({nominal_mm:.2} → {zero_level:.2} mm)",
            arm + 1,
            100.0 * share
        );
    }
}

#[test]
fn lerobot_loads_the_exported_file_and_reads_its_degrees_as_armcal_does() {
    use armcal_drivers::export::lerobot_home::{SO_FOLLOWER, lerobot_calibration_path};
    use armcal_drivers::rig::{RigFile, lerobot::*};
    let text = std::fs::read_to_string(fixture("so101_sim_arm1.json")).unwrap();
    let exported: serde_json::Value = serde_json::from_str(&text).unwrap();
    let loaded: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("lerobot_loaded.json")).unwrap())
            .unwrap();
    println!(
        "LeRobot {} loaded it with {}",
        loaded["lerobot_version"], loaded["loader"]
    );
    assert_eq!(loaded["ok"], true, "{}", loaded["problems"]);
    let names: Vec<&String> = exported.as_object().unwrap().keys().collect();
    let loaded_names: Vec<&String> = loaded["motors"].as_object().unwrap().keys().collect();
    assert_eq!(names, loaded_names);
    for name in &names {
        for f in [
            "id",
            "drive_mode",
            "homing_offset",
            "range_min",
            "range_max",
        ] {
            assert_eq!(exported[name][f], loaded["motors"][name][f], "{name}.{f}");
        }
    }
    // LeRobot's own `_normalize` (DEGREES) against the reimplementation above and against the rig
    // that `armcal rig from-lerobot` makes from the same file.
    let nominal = builtin("so101").unwrap();
    let joints: Vec<String> = nominal.joints().map(|j| j.name.clone()).collect();
    let cal = lerobot_from_json(&text, std::path::Path::new("so101_sim_arm1.json")).unwrap();
    let rig = rig_from_lerobot(&cal, &joints, "/dev/ttyACM0").unwrap();
    let mut checked = 0;
    for (j, name) in joints.iter().enumerate() {
        let m = motor(&exported, name);
        let l = &loaded["motors"][name];
        let present = l["present_position"].as_array().unwrap();
        let degrees = l["degrees"].as_array().unwrap();
        for (p, d) in present.iter().zip(degrees) {
            let (p, d) = (p.as_i64().unwrap(), d.as_f64().unwrap());
            let ours = degrees_from_actual(p as f64 + m.homing_offset, &m);
            let rig_deg = rig.joints[j].map.rad_from_ticks(p as i32).to_degrees();
            assert!(
                (ours - d).abs() < 1e-9,
                "{name} at {p}: {ours} vs LeRobot {d}"
            );
            assert!(
                (rig_deg - d).abs() < 1e-9,
                "{name} at {p}: rig {rig_deg} vs LeRobot {d}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 5 * joints.len());
    let g = rig.gripper.unwrap();
    assert_eq!(i64::from(g.closed_ticks), exported["gripper"]["range_min"]);
    // The rig file reads back.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    std::fs::write(&path, rig_to_toml(&rig).unwrap()).unwrap();
    let back = RigFile::load(&path).unwrap();
    assert_eq!(back.joints, rig.joints);
    // LeRobot's path for the id, under the HF_LEROBOT_CALIBRATION the script set.
    let paths = &loaded["paths"];
    assert_eq!(paths["so_follower_name"], SO_FOLLOWER);
    let root = paths["HF_LEROBOT_CALIBRATION"]
        .as_str()
        .unwrap()
        .to_string();
    let env = |k: &str| (k == "HF_LEROBOT_CALIBRATION").then(|| root.clone());
    let ours =
        lerobot_calibration_path(&env, SO_FOLLOWER, loaded["robot_id"].as_str().unwrap()).unwrap();
    assert_eq!(
        ours.to_str().unwrap(),
        paths["calibration_fpath"].as_str().unwrap()
    );
}
