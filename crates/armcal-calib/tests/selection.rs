//! The model chosen from the data on simulated arms with real-arm physics (gravity compliance, servo
//! scale, non-linearity and backlash: `Tolerances::seed_like_physics`) and on arms with geometric errors
//! only.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use armcal_calib::*;
use armcal_kinematics::{Dataset, Kinematics, Model, builtin, model_from_toml, model_to_toml};
use armcal_sim::{SimConfig, Tolerances, simulate_robot};

/// With physics, the default (terms chosen from the data) must come within this fraction of the noise floor
/// on the test set (the acceptance: 10 %).
const PHYSICS_FLOOR_FRACTION: f64 = 0.10;
/// … and this close to the noise-free truth, mm.
const PHYSICS_TRUTH_MM: f64 = 0.5;
/// The seed's method (geometry only) on the same arms stays in the seed's range after calibration, mm
/// (the seed's real arms: 3.6–5.3 mm; the band is wider by the spread of simulated arms).
const PAPER_RANGE_MM: std::ops::Range<f64> = 2.8..6.0;
/// The backlash the default finds on a joint that moves the tool point is within this of the true one,
/// radians (hobby servos: 0.1–0.3° each way).
const BACKLASH_RAD: f64 = 0.05 * std::f64::consts::PI / 180.0;
/// On geometric arms the default may differ from the geometric calibration by at most this, mm.
const GEOMETRIC_SAME_MM: f64 = 1e-9;

fn mean_mm(model: &Model, data: &Dataset) -> f64 {
    evaluate(&Kinematics::new(model).unwrap(), data)
        .unwrap()
        .mean_mm
}

fn selecting(nominal: &Model, train: &Dataset, test: &Dataset) -> Calibration {
    calibrate_selecting(
        nominal,
        train,
        Some(test),
        &CalibOptions::default(),
        &SelectOptions::default(),
    )
    .unwrap()
}

#[test]
fn with_real_arm_physics_the_default_frees_scale_compliance_and_backlash_and_reaches_the_floor() {
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        tolerances: Tolerances::seed_like_physics(),
        ..SimConfig::default()
    };
    for arm in 0..2 {
        let r = simulate_robot(&nominal, &cfg, 20 + arm).unwrap();
        let floor = mean_mm(&r.truth, &r.test);
        let paper = calibrate(
            &nominal,
            &r.train,
            Some(&r.test),
            &CalibOptions {
                method: Method::Paper,
                ..CalibOptions::default()
            },
        )
        .unwrap();
        let geo = calibrate(&nominal, &r.train, Some(&r.test), &CalibOptions::default()).unwrap();
        let sel = selecting(&nominal, &r.train, &r.test);
        let s = sel.selection.as_ref().unwrap();
        let after = sel.test.unwrap().after.mean_mm;
        let truth = mean_mm(&sel.model, &r.test_truth);
        println!(
            "arm {arm}: uncalibrated {:.2} mm, seed's method {:.2}, lm geometry only {:.3} (vs truth {:.3}), default {after:.3} (vs truth {truth:.3}), floor {floor:.3}",
            sel.test.unwrap().before.mean_mm,
            paper.test.unwrap().after.mean_mm,
            geo.test.unwrap().after.mean_mm,
            mean_mm(&geo.model, &r.test_truth),
        );
        for line in s.decisions.iter().map(|d| &d.summary).chain(&s.notes) {
            println!("  {line}");
        }
        assert!(
            PAPER_RANGE_MM.contains(&paper.test.unwrap().after.mean_mm),
            "arm {arm}"
        );
        assert!(s.freed().contains(&Term::Gains), "arm {arm}: {s:?}");
        assert!(s.freed().contains(&Term::Compliance), "arm {arm}: {s:?}");
        assert!(s.notes.iter().any(|n| n.contains("scale is off by")));
        assert!(s.notes.iter().any(|n| n.contains("°/N·m")));
        assert!(s.freed().contains(&Term::Backlash), "arm {arm}: {s:?}");
        assert!(s.notes.iter().any(|n| n.contains("backlash of")));
        // The backlash found is the arm's, joint by joint (the joints that move the tool point).
        for (row, (c, t)) in sel.model.rows.iter().zip(&r.truth.rows).enumerate().take(4) {
            let (c, t) = (c.terms.backlash.unwrap(), t.terms.backlash.unwrap());
            assert!(
                (c - t).abs() < BACKLASH_RAD,
                "arm {arm} row {row}: {:.3}° vs true {:.3}°",
                c.to_degrees(),
                t.to_degrees()
            );
        }
        assert!(
            after <= floor * (1.0 + PHYSICS_FLOOR_FRACTION),
            "arm {arm}: {after} vs floor {floor}"
        );
        assert!(truth <= PHYSICS_TRUTH_MM, "arm {arm}: {truth}");
        // The chosen model, compliance and masses included, survives its file.
        let back =
            model_from_toml(&model_to_toml(&sel.model), std::path::Path::new("m.toml")).unwrap();
        assert!((mean_mm(&back, &r.test) - after).abs() < 1e-6);
    }
}

#[test]
fn on_geometric_arms_the_default_frees_nothing_and_is_the_geometric_calibration() {
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        tolerances: Tolerances::seed_like(),
        ..SimConfig::default()
    };
    for arm in 0..2 {
        let r = simulate_robot(&nominal, &cfg, 20 + arm).unwrap();
        let geo = calibrate(&nominal, &r.train, Some(&r.test), &CalibOptions::default()).unwrap();
        let sel = selecting(&nominal, &r.train, &r.test);
        let s = sel.selection.as_ref().unwrap();
        assert!(s.freed().is_empty(), "arm {arm}: {s:?}");
        assert_eq!(s.decisions.len(), Term::ALL.len());
        assert!(
            (sel.test.unwrap().after.mean_mm - geo.test.unwrap().after.mean_mm).abs()
                <= GEOMETRIC_SAME_MM
        );
    }
}

#[test]
fn forced_terms_and_too_few_measurements_are_said_not_decided() {
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        n_train: 30,
        n_test: 30,
        tolerances: Tolerances::seed_like_physics(),
        ..SimConfig::default()
    };
    let r = simulate_robot(&nominal, &cfg, 3).unwrap();
    let sel = selecting(&nominal, &r.train, &r.test);
    let s = sel.selection.unwrap();
    assert!(s.freed().is_empty());
    assert!(
        s.notes.iter().any(|n| n.contains("too few")),
        "{:?}",
        s.notes
    );
    let forced = calibrate_selecting(
        &nominal,
        &r.train,
        None,
        &CalibOptions::default(),
        &SelectOptions {
            forced_on: vec![Term::Gains],
            forced_off: vec![Term::Compliance, Term::Nonlinear],
            ..SelectOptions::default()
        },
    )
    .unwrap();
    let s = forced.selection.unwrap();
    assert_eq!(s.freed(), vec![Term::Gains]);
    assert!(s.decisions.iter().all(|d| d.forced));
    assert!(
        forced
            .params
            .iter()
            .any(|p| p.name.ends_with(".gain") && p.estimated)
    );
}

#[test]
fn terms_kept_off_as_asked_are_reported_with_what_freeing_them_would_do() {
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        n_train: 200,
        n_test: 50,
        tolerances: Tolerances::seed_like_physics(),
        ..SimConfig::default()
    };
    let r = simulate_robot(&nominal, &cfg, 21).unwrap();
    let geometry_only = calibrate_selecting(
        &nominal,
        &r.train,
        Some(&r.test),
        &CalibOptions::default(),
        &SelectOptions {
            forced_off: Term::ALL.to_vec(),
            ..SelectOptions::default()
        },
    )
    .unwrap();
    let s = geometry_only.selection.unwrap();
    assert!(s.freed().is_empty());
    let gains = s.decisions.iter().find(|d| d.term == Term::Gains).unwrap();
    let (a, b) = gains.held_out_mm.expect("gains were evaluated");
    assert!(b < a, "{gains:?}");
    assert!(
        gains.summary.contains("freeing it would"),
        "{}",
        gains.summary
    );
}

#[test]
fn backlash_is_not_tried_without_approach_directions_and_its_error_shows_instead() {
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        tolerances: Tolerances::seed_like_physics(),
        ..SimConfig::default()
    };
    let r = simulate_robot(&nominal, &cfg, 20).unwrap();
    let strip = |d: &Dataset| {
        let mut d = d.clone();
        for m in &mut d.measurements {
            m.dirs = None;
        }
        d
    };
    let (train, test) = (strip(&r.train), strip(&r.test));
    let without = selecting(&nominal, &train, &test);
    let s = without.selection.as_ref().unwrap();
    let backlash = s
        .decisions
        .iter()
        .find(|d| d.term == Term::Backlash)
        .unwrap();
    assert!(!backlash.freed, "{s:?}");
    assert!(
        backlash.summary.contains("not tried"),
        "{}",
        backlash.summary
    );
    assert!(
        backlash.summary.contains("dir1..dirN"),
        "{}",
        backlash.summary
    );
    // With the directions, the same arm's test error is lower: the backlash was real.
    let with = selecting(&nominal, &r.train, &r.test);
    let (a, b) = (
        without.test.unwrap().after.mean_mm,
        with.test.unwrap().after.mean_mm,
    );
    println!("without approach directions {a:.3} mm, with {b:.3} mm");
    assert!(b < a, "{b} vs {a}");
}

#[test]
fn with_few_measurements_of_geometric_arms_the_default_frees_nothing() {
    // 60 training measurements (a short capture): a fall of the held-out error within the scatter of
    // so few measurements is no reason to free a term the arm does not have.
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        n_train: 60,
        n_test: 200,
        tolerances: Tolerances::seed_like(),
        ..SimConfig::default()
    };
    let mut freed = Vec::new();
    for arm in 0..4 {
        let r = simulate_robot(&nominal, &cfg, 40 + arm).unwrap();
        let sel = selecting(&nominal, &r.train, &r.test);
        let s = sel.selection.as_ref().unwrap();
        for d in &s.decisions {
            println!("arm {arm}: {}", d.summary);
        }
        freed.extend(s.freed());
    }
    assert!(freed.is_empty(), "{freed:?}");
}
