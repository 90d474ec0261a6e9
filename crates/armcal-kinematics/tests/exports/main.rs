//! Integration tests of the exports: inverse kinematics and URDF (the Manus and LeRobot servo files
//! are exported, and tested, in armcal-drivers).

// Test helpers outside `#[test]` functions unwrap too (clippy.toml only covers the tests themselves).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod urdf;
mod urdf_named;

use urdf::random_model;

use armcal_kinematics::ik::{IkOptions, IkTarget, solve_ik};
use armcal_kinematics::{Kinematics, Model, builtin};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Targets per model in the IK success tests.
const IK_TARGETS: usize = 200;
/// The success rate the IK must reach.
const IK_MIN_SUCCESS: f64 = 0.98;
/// FK(IK(target)) must be this close to the target.
const IK_POSITION_TOLERANCE_M: f64 = 1e-6;
/// …and its orientation this close.
const IK_ANGLE_TOLERANCE_RAD: f64 = 1e-6;

fn random_q(rng: &mut ChaCha8Rng, model: &Model) -> Vec<f64> {
    model
        .joint_limits()
        .iter()
        .map(|&(lo, hi)| rng.random_range(lo..=hi))
        .collect()
}

fn within_limits(model: &Model, q: &[f64]) -> bool {
    model
        .joint_limits()
        .iter()
        .zip(q)
        .all(|(&(lo, hi), &v)| lo <= v && v <= hi)
}

/// A joint state of the Manus arm whose tool z axis points straight down: q4 (the last of the three
/// parallel pitch joints) is set so that the approach turns about its axis onto −z.
fn manus_down_q(rng: &mut ChaCha8Rng, kin: &Kinematics) -> Option<Vec<f64>> {
    let model = kin.model();
    let mut q = random_q(rng, model);
    q[3] = 0.0;
    let frames = kin.frames(&q).ok()?;
    // frames[0] is after the base, frames[i + 1] after row i: row 3 (q4) turns about frames[3].z.
    let axis = frames[3].rotation * Vector3::z();
    let z0 = frames[frames.len() - 1].rotation * Vector3::z();
    let down = -Vector3::z();
    let phi = axis.dot(&z0.cross(&down)).atan2(z0.dot(&down));
    q[3] = phi;
    let z = kin.tool_pose(&q).ok()?.rotation * Vector3::z();
    (within_limits(model, &q) && z.dot(&down) > 1.0 - 1e-12).then_some(q)
}

struct IkStats {
    successes: usize,
    worst_position_m: f64,
    worst_angle_rad: f64,
    iterations: usize,
}

/// Solves every target from the zero seed (clamped into the limits) and checks FK(IK) itself.
fn run_ik(
    name: &str,
    make: &mut dyn FnMut(&mut ChaCha8Rng, &Kinematics) -> Option<IkTarget>,
) -> IkStats {
    let model = builtin(name).unwrap();
    let kin = Kinematics::new(&model).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let opts = IkOptions::default();
    let seed = vec![0.0; model.n_joints()];
    let mut stats = IkStats {
        successes: 0,
        worst_position_m: 0.0,
        worst_angle_rad: 0.0,
        iterations: 0,
    };
    let mut made = 0;
    while made < IK_TARGETS {
        let Some(target) = make(&mut rng, &kin) else {
            continue;
        };
        made += 1;
        let sol = solve_ik(&kin, &target, &seed, &opts).unwrap();
        assert!(
            within_limits(&model, &sol.q),
            "{name}: limits violated by {:?}",
            sol.q
        );
        stats.iterations += sol.iterations;
        // Check the answer independently of the solver's own figures.
        let pose = kin.tool_pose(&sol.q).unwrap();
        let (p_err, a_err) = match target {
            IkTarget::Position(p) => ((pose.translation.vector - p.coords).norm(), 0.0),
            IkTarget::PositionApproach { position, approach } => {
                let z = pose.rotation * Vector3::z();
                (
                    (pose.translation.vector - position.coords).norm(),
                    z.angle(&approach),
                )
            }
            IkTarget::Pose(t) => (
                (pose.translation.vector - t.translation.vector).norm(),
                pose.rotation.angle_to(&t.rotation),
            ),
        };
        if sol.converged() {
            assert!(
                p_err <= IK_POSITION_TOLERANCE_M && a_err <= IK_ANGLE_TOLERANCE_RAD,
                "{name}: converged but FK(IK) is off by {p_err} m, {a_err} rad"
            );
            stats.successes += 1;
            stats.worst_position_m = stats.worst_position_m.max(p_err);
            stats.worst_angle_rad = stats.worst_angle_rad.max(a_err);
        }
    }
    println!(
        "{name}: {}/{IK_TARGETS} converged, worst {:.2e} m {:.2e} rad, {:.1} evaluations per target",
        stats.successes,
        stats.worst_position_m,
        stats.worst_angle_rad,
        stats.iterations as f64 / IK_TARGETS as f64
    );
    assert!(stats.successes as f64 >= IK_MIN_SUCCESS * IK_TARGETS as f64);
    stats
}

#[test]
fn ik_manus_position_and_down_approach() {
    run_ik("manus", &mut |rng, kin| {
        let q = manus_down_q(rng, kin)?;
        let p = kin.tool_position(&q).ok()?;
        Some(IkTarget::PositionApproach {
            position: p,
            approach: -Vector3::z(),
        })
    });
}

#[test]
fn ik_so101_full_pose() {
    run_ik("so101", &mut |rng, kin| {
        let q = random_q(rng, kin.model());
        Some(IkTarget::Pose(kin.tool_pose(&q).ok()?))
    });
}

#[test]
fn ik_so101_position_only() {
    run_ik("so101", &mut |rng, kin| {
        let q = random_q(rng, kin.model());
        Some(IkTarget::Position(kin.tool_position(&q).ok()?))
    });
}

#[test]
fn ik_ur5_full_pose() {
    run_ik("ur5", &mut |rng, kin| {
        let q = random_q(rng, kin.model());
        Some(IkTarget::Pose(kin.tool_pose(&q).ok()?))
    });
}

#[test]
fn ik_unreachable_target_is_a_result_with_the_best_residual() {
    let model = builtin("manus").unwrap();
    let kin = Kinematics::new(&model).unwrap();
    let far = nalgebra::Point3::new(2.0, 0.0, 0.0);
    let sol = solve_ik(
        &kin,
        &IkTarget::Position(far),
        &[0.0, 1.0, 0.0, 0.0, 0.0],
        &IkOptions::default(),
    )
    .unwrap();
    assert!(!sol.converged());
    // The arm reaches at most 0.1 + 0.108 + 0.112 + 0.02 + 0.08 m from the origin.
    assert!(
        sol.position_error_m > 2.0 - 0.45,
        "{}",
        sol.position_error_m
    );
    assert!(within_limits(&model, &sol.q));
}

#[test]
fn ik_rejects_a_wrong_seed_length_and_a_zero_approach() {
    let kin = Kinematics::new(&builtin("ur5").unwrap()).unwrap();
    let p = nalgebra::Point3::new(0.3, 0.1, 0.2);
    assert!(
        solve_ik(
            &kin,
            &IkTarget::Position(p),
            &[0.0; 5],
            &IkOptions::default()
        )
        .is_err()
    );
    let t = IkTarget::PositionApproach {
        position: p,
        approach: Vector3::zeros(),
    };
    assert!(solve_ik(&kin, &t, &[0.0; 6], &IkOptions::default()).is_err());
}

// ---------------------------------------------------------------------------------------------
// URDF

/// The Manus arm with every DH number, every gain, the base and the tool moved.
fn perturbed(model: &Model, rng: &mut ChaCha8Rng, gains: bool) -> Model {
    use armcal_kinematics::{Pose6, RowGeometry, Tool};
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

#[test]
fn ik_works_on_calibrated_and_random_models() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let opts = IkOptions::default();
    let manus = builtin("manus").unwrap();
    let mut models: Vec<Model> = (0..20).map(|_| perturbed(&manus, &mut rng, true)).collect();
    models.extend((0..40).map(|_| random_model(&mut rng)));
    let (mut ok, mut total) = (0, 0);
    for model in &models {
        let kin = Kinematics::new(model).unwrap();
        let seed = vec![0.0; model.n_joints()];
        for _ in 0..10 {
            let q = random_q(&mut rng, model);
            let pose = kin.tool_pose(&q).unwrap();
            let target = if model.n_joints() >= 6 {
                IkTarget::Pose(pose)
            } else {
                IkTarget::Position(pose.translation.vector.into())
            };
            let sol = solve_ik(&kin, &target, &seed, &opts).unwrap();
            assert!(within_limits(model, &sol.q));
            total += 1;
            ok += usize::from(sol.converged());
        }
    }
    println!("IK on calibrated and random models: {ok}/{total} converged");
    assert!(ok as f64 >= IK_MIN_SUCCESS * total as f64);
}
