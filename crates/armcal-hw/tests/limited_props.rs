//! Property test: whatever targets, stops and driver failures come, no command outside the joint limits
//! (the model's and the arm's own ranges), below the table, outside the workspace or faster than the top
//! speed reaches the arm; and the arm's own ranges narrow the limits.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::{Arc, Mutex};
use std::time::Duration;

use armcal_hw::{
    Arm, ArmCommand, BodyModel, FakeArm, FakeBody, HwError, JointLimit, JointLimits, Limited,
    SafetyConfig, StopFlag, Workspace,
};
use nalgebra::Point3;
use proptest::prelude::*;

const BODY: FakeBody = FakeBody {
    shoulder_height_m: 0.1,
    upper_arm_m: 0.12,
    forearm_m: 0.12,
};
const RANGES: [(f64, f64, f64); 3] = [(-2.5, 2.5, 1.5), (-0.3, 2.8, 1.0), (-2.5, 2.5, 2.0)];
/// What the arm's own servos allow (narrower than the model on some sides, wider on others).
const SERVO_RANGES: [(f64, f64); 3] = [(-2.0, 2.7), (-0.5, 2.4), (-2.6, 1.9)];
const TABLE_Z_M: f64 = 0.0;
const START: [f64; 3] = [0.0, 1.2, -0.5];
/// Float slack when comparing a step with the speed bound.
const EPS: f64 = 1e-9;

fn workspace() -> Workspace {
    Workspace {
        min_m: Point3::new(-0.3, -0.2, -0.05),
        max_m: Point3::new(0.3, 0.3, 0.5),
    }
}

/// Independent check of one command, written from the spec rather than with `Limited`'s code.
fn violation(q: &[f64], cfg: &SafetyConfig) -> Option<String> {
    for (j, ((&v, &(lo, hi, _)), &(s_lo, s_hi))) in
        q.iter().zip(&RANGES).zip(&SERVO_RANGES).enumerate()
    {
        if !(v >= lo + cfg.joint_margin_rad && v <= hi - cfg.joint_margin_rad) {
            return Some(format!("joint {j} = {v} outside limits"));
        }
        if !(v >= s_lo + cfg.joint_margin_rad && v <= s_hi - cfg.joint_margin_rad) {
            return Some(format!("joint {j} = {v} outside the servo's range"));
        }
    }
    let ws = workspace();
    for p in BODY.body_points(q).unwrap() {
        if p.z < TABLE_Z_M + cfg.body_margin_m {
            return Some(format!("point {p:?} below table"));
        }
        for i in 0..3 {
            if p[i] < ws.min_m[i] + cfg.body_margin_m || p[i] > ws.max_m[i] - cfg.body_margin_m {
                return Some(format!("point {p:?} outside workspace"));
            }
        }
    }
    None
}

/// Targets anywhere (mostly refused), non-finite ones, plausible ones (mostly accepted) and low ones.
fn target() -> impl Strategy<Value = Vec<f64>> {
    let anywhere = prop_oneof![
        10 => -3.5..3.5f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
    ];
    prop_oneof![
        proptest::collection::vec(anywhere, 3),
        (-1.0..1.0f64, 0.3..2.0f64, -1.2..0.8f64).prop_map(|(a, b, c)| vec![a, b, c]),
        // Low poses, near and below the table.
        (-1.0..1.0f64, -0.25..0.4f64, -2.4..-0.3f64).prop_map(|(a, b, c)| vec![a, b, c]),
    ]
}

#[test]
fn the_arm_s_own_ranges_narrow_the_limits_and_refuse_before_any_step() {
    // The model allows ±2 rad; the servo of q2 only 0.5…1.3 rad (its tick range).
    let l = JointLimit {
        min_rad: -2.0,
        max_rad: 2.0,
        max_speed_rad_s: 1.0,
    };
    let guard = |arm: FakeArm| {
        Limited::new(
            arm,
            JointLimits::new(vec![l; 3]).unwrap(),
            Box::new(BODY),
            SafetyConfig::new(TABLE_Z_M, workspace()),
            StopFlag::new(),
        )
        .map(|a| a.with_sleeper(|_| {}))
    };
    let arm = FakeArm::new(vec![0.0, 1.0, 0.0]).with_joint_ranges(vec![
        (-3.0, 3.0),
        (0.5, 1.3),
        (-3.0, 3.0),
    ]);
    let mut a = guard(arm).unwrap();
    let q2 = a.limits().joints()[1];
    assert_eq!((q2.min_rad, q2.max_rad), (0.5, 1.3));
    let r = a.move_to(&[0.0, 1.3, 0.0]);
    assert!(
        matches!(r, Err(HwError::OutsideLimits { joint: 1, .. })),
        "{r:?}"
    );
    // The message numbers the joint as the user does.
    let text = r.unwrap_err().to_string();
    assert!(text.starts_with("q2 target"), "{text}");
    assert!(a.inner().commands().is_empty(), "nothing sent");
    a.move_to(&[0.0, 1.2, 0.0]).unwrap();
    // Ranges that do not overlap the model's limits are refused when wrapping.
    let off =
        FakeArm::new(vec![0.0; 3]).with_joint_ranges(vec![(-3.0, 3.0), (2.5, 3.0), (-3.0, 3.0)]);
    let e = guard(off).err().unwrap().to_string();
    assert!(e.contains("q2") && e.contains("do not overlap"), "{e}");
}

#[test]
fn the_independent_check_catches_a_bad_command() {
    // Guards against a vacuous property: the raw arm accepts a command the check flags.
    let cfg = SafetyConfig::new(TABLE_Z_M, workspace());
    let mut raw = FakeArm::new(START.to_vec());
    raw.move_to(&[0.0, -1.0, 0.0]).unwrap();
    assert!(violation(raw.move_targets()[0], &cfg).is_some());
    assert!(violation(&START, &cfg).is_none());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1024, ..ProptestConfig::default() })]

    #[test]
    fn no_unsafe_command_reaches_the_arm(
        targets in proptest::collection::vec(target(), 1..8),
        fail_move in proptest::option::of(0usize..400),
        stop_after_sleeps in proptest::option::of(0usize..400),
    ) {
        let cfg = SafetyConfig::new(TABLE_Z_M, workspace());
        let limits = JointLimits::new(
            RANGES.iter().map(|&(min_rad, max_rad, max_speed_rad_s)| JointLimit { min_rad, max_rad, max_speed_rad_s }).collect(),
        ).unwrap();
        let mut arm = FakeArm::new(START.to_vec()).with_joint_ranges(SERVO_RANGES.to_vec());
        if let Some(n) = fail_move { arm.fail_move_on_call(n); }
        let stop = StopFlag::new();
        let s2 = stop.clone();
        let sleeps = Arc::new(Mutex::new(0usize));
        let sleeps2 = Arc::clone(&sleeps);
        let mut limited = Limited::new(arm, limits, Box::new(BODY), cfg, stop).unwrap()
            .with_sleeper(move |d: Duration| {
                assert_eq!(d, cfg.step_period);
                let mut n = sleeps2.lock().unwrap();
                *n += 1;
                if Some(*n) == stop_after_sleeps { s2.request_stop(); }
            });

        for t in &targets {
            let before = limited.inner().commands().len();
            let result = limited.move_to(t);
            let cmds = &limited.inner().commands()[before..];
            match &result {
                Ok(()) => {
                    // Liveness: an accepted target is reached exactly.
                    prop_assert_eq!(limited.inner().position(), t.as_slice());
                    prop_assert!(violation(t, &cfg).is_none());
                }
                Err(HwError::OutsideLimits { .. } | HwError::NotFinite { .. }
                    | HwError::BelowTable { .. } | HwError::OutsideWorkspace { .. }) => {
                    // A refusal sends nothing.
                    prop_assert!(cmds.is_empty(), "refused move sent {:?}", cmds);
                }
                Err(HwError::Stopped | HwError::Injected { .. }) => {
                    prop_assert_eq!(cmds.last(), Some(&ArmCommand::Hold));
                }
                Err(e) => prop_assert!(false, "unexpected error {e}"),
            }
            if matches!(result, Err(HwError::Stopped)) { break; }
        }

        // Safety: every command that reached the arm is inside the limits and the workspace,
        // and no step is faster than the joint's top speed.
        let mut prev = START.to_vec();
        for q in limited.inner().move_targets() {
            prop_assert!(violation(q, &cfg).is_none(), "{:?}: {:?}", q, violation(q, &cfg));
            for (j, &(_, _, speed)) in RANGES.iter().enumerate() {
                let step = (q[j] - prev[j]).abs();
                prop_assert!(step <= speed * cfg.step_period.as_secs_f64() + EPS, "joint {} step {}", j, step);
            }
            prev = q.to_vec();
        }
    }
}
