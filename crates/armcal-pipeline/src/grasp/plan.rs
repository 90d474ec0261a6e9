//! Planning the grasps: the set places, the top grasp at a target by inverse kinematics, and the
//! grasp solved again for the directions from which the arm will approach it (backlash).

use armcal_kinematics::{ApproachTracker, IkOptions, IkTarget, Kinematics, Model, solve_ik};
use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{CUBE_SIZE_M, GRASP_APPROACH_TOLERANCE_RAD, GRASP_POSITION_TOLERANCE_M, GraspConfig};
use crate::error::PipelineError;

/// A set place must also be reachable this much further from the base, metres (several times the
/// camera's cube error, so that a sighting a little off the place still has a top grasp).
const PLACE_REACH_SPARE_M: f64 = 0.003;

/// The set places: a deterministic spread over the sector, each one where both models plan a top
/// grasp inside the safety layer's limits (a place no model can reach tests neither). Finding none
/// is an error that says which model reached none.
pub(super) fn places(
    models: &[Kinematics; 2],
    cfg: &GraspConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Point3<f64>>, PipelineError> {
    let mut out = Vec::with_capacity(cfg.attempts);
    let (mut tries, mut nominal) = (0, 0);
    while out.len() < cfg.attempts && tries < 100 * cfg.attempts.max(1) {
        tries += 1;
        let r = rng.random_range(cfg.radius_m.0..=cfg.radius_m.1);
        let a = rng.random_range(-cfg.half_angle_rad..=cfg.half_angle_rad);
        let c = Point3::new(r * a.cos(), r * a.sin(), CUBE_SIZE_M / 2.0);
        // Reachable also a little further out, where the camera's error may put the cube.
        let out_c = c + Vector3::new(a.cos(), a.sin(), 0.0) * PLACE_REACH_SPARE_M;
        let (mut by_nominal, mut by_both) = (true, true);
        for target in [c, out_c] {
            let seed = plan(&models[0], &target, cfg)?;
            by_nominal &= seed.is_some();
            by_both &= match seed {
                Some(seed) => plan_near(
                    &models[1],
                    &target,
                    &[&seed, &middle_of_limits(&models[1])],
                    cfg,
                )?
                .is_some(),
                None => false,
            };
        }
        nominal += usize::from(by_nominal);
        if by_both {
            out.push(c);
        }
    }
    if out.is_empty() {
        return Err(PipelineError::NoGraspPlaces {
            candidates: tries,
            nominal,
            tilt_deg: GRASP_APPROACH_TOLERANCE_RAD.to_degrees(),
        });
    }
    Ok(out)
}

/// The middle of every joint range.
pub(super) fn middle_of_limits(k: &Kinematics) -> Vec<f64> {
    k.model()
        .joint_limits()
        .iter()
        .map(|(lo, hi)| 0.5 * (lo + hi))
        .collect()
}

pub(crate) fn plan(
    k: &Kinematics,
    target: &Point3<f64>,
    cfg: &GraspConfig,
) -> Result<Option<Vec<f64>>, PipelineError> {
    plan_from(k, target, &middle_of_limits(k), cfg)
}

/// A top grasp at `target` from the first of `seeds` that gives one.
pub(super) fn plan_near(
    k: &Kinematics,
    target: &Point3<f64>,
    seeds: &[&[f64]],
    cfg: &GraspConfig,
) -> Result<Option<Vec<f64>>, PipelineError> {
    for seed in seeds {
        if let Some(q) = plan_from(k, target, seed, cfg)? {
            return Ok(Some(q));
        }
    }
    Ok(None)
}

/// Plans a top grasp starting the IK from `seed` (the calibrated plan starts from the nominal one, as a
/// controller refining its nominal plan would).
pub(crate) fn plan_from(
    k: &Kinematics,
    target: &Point3<f64>,
    seed: &[f64],
    cfg: &GraspConfig,
) -> Result<Option<Vec<f64>>, PipelineError> {
    top_grasp_ik(k, target, seed, None, cfg)
}

/// A top grasp at `target` by inverse kinematics from `seed`, for a model evaluated with the joints'
/// approach directions `dirs` (backlash); `None` when it does not converge.
fn top_grasp_ik(
    k: &Kinematics,
    target: &Point3<f64>,
    seed: &[f64],
    dirs: Option<Vec<f64>>,
    cfg: &GraspConfig,
) -> Result<Option<Vec<f64>>, PipelineError> {
    let t = IkTarget::PositionApproach {
        position: *target,
        approach: cfg.approach(),
    };
    let opts = IkOptions {
        position_tolerance_m: GRASP_POSITION_TOLERANCE_M,
        angle_tolerance_rad: GRASP_APPROACH_TOLERANCE_RAD,
        dirs,
        ..IkOptions::default()
    };
    let sol = solve_ik(k, &t, seed, &opts)?;
    Ok(if sol.converged() { Some(sol.q) } else { None })
}

/// The grasp `q_grasp` solved again for where a model with backlash says the arm will really be when
/// it comes down from `q_above`, having come there from `park` (the same moves the attempt makes);
/// `q_grasp` itself when the model has no backlash or the refined plan does not converge.
pub(super) fn for_the_approach(
    k: &Kinematics,
    target: &Point3<f64>,
    park: &[f64],
    q_above: &[f64],
    q_grasp: Vec<f64>,
    cfg: &GraspConfig,
) -> Result<Vec<f64>, PipelineError> {
    if !k.model().rows.iter().any(|r| r.terms.backlash.is_some()) {
        return Ok(q_grasp);
    }
    let mut approach = ApproachTracker::new(Some(park.to_vec()));
    approach.move_to(q_above);
    let dirs = approach.move_to(&q_grasp);
    Ok(top_grasp_ik(k, target, &q_grasp, Some(dirs), cfg)?.unwrap_or(q_grasp))
}

/// Grasps are planned this much further inside the joint limits than the safety layer's margin
/// (the servos' dead band and encoder rounding then cannot push a target over it), radians.
pub(super) const PLAN_LIMIT_SLACK_RAD: f64 = 0.01;

/// `model` with every joint range shrunk by `margin_rad` at both ends (ranges narrower than that
/// are kept).
pub(super) fn inside_limits(model: &Model, margin_rad: f64) -> Model {
    let mut m = model.clone();
    for j in m.rows.iter_mut().filter_map(|r| r.joint.as_mut()) {
        if j.upper - j.lower > 2.0 * margin_rad {
            j.lower += margin_rad;
            j.upper -= margin_rad;
        }
    }
    m
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_grasp_is_solved_for_where_backlash_puts_the_arm() {
        let mut model = armcal_kinematics::builtin("manus").unwrap();
        for r in model.add_backlash() {
            model.rows[r].terms.backlash = Some(-0.3f64.to_radians());
        }
        let k = Kinematics::new(&model).unwrap();
        let cfg = GraspConfig::default();
        let cube = Point3::new(0.15, 0.05, CUBE_SIZE_M / 2.0);
        let q_grasp = plan(&k, &cube, &cfg).unwrap().unwrap();
        let above = cube + Vector3::z() * cfg.approach_height_m;
        let q_above = plan_near(&k, &above, &[&q_grasp], &cfg).unwrap().unwrap();
        let park = vec![2.0, 1.5, 0.0, 0.0, 0.0];
        let refined = for_the_approach(&k, &cube, &park, &q_above, q_grasp.clone(), &cfg).unwrap();
        // Where the arm really is at each plan, coming down from above after the park pose.
        let at = |q: &[f64]| {
            let mut t = ApproachTracker::new(Some(park.clone()));
            t.move_to(&q_above);
            let dirs = t.move_to(q);
            k.tool_position_at(q, Some(&dirs)).unwrap()
        };
        let (plain, solved) = ((at(&q_grasp) - cube).norm(), (at(&refined) - cube).norm());
        assert!(plain > 0.5e-3, "the play moves the plain plan: {plain}");
        assert!(solved < GRASP_POSITION_TOLERANCE_M * 2.0, "{solved}");
        // Without backlash the plan is left as it is.
        let k0 = Kinematics::new(&armcal_kinematics::builtin("manus").unwrap()).unwrap();
        let q0 = plan(&k0, &cube, &cfg).unwrap().unwrap();
        assert_eq!(
            for_the_approach(&k0, &cube, &park, &q_above, q0.clone(), &cfg).unwrap(),
            q0
        );
    }
}
