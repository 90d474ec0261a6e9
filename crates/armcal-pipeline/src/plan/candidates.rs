//! Step 1 of the plan: seeded random joint states inside the joint limits (less a margin) where every
//! body point of the nominal model is clear of the table, the tool is inside the camera's view cone
//! and in range, if a pattern normal is given, the pattern faces the camera, and, if a rest pose is
//! given, a straight joint move from it keeps the body clear of the table.

use armcal_kinematics::{JointSampler, Kinematics};
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::PipelineError;
use crate::plan::PlanConfig;

/// Attempts per wanted candidate before the workspace is declared too small.
const MAX_ATTEMPTS_PER_CANDIDATE: usize = 500;
/// Points checked along the straight joint move from the rest pose (`reach_from`): at most about 6° of
/// joint motion apart on a 180° move, where a hobby arm's tip moves under 3 cm.
const REACH_PATH_SAMPLES: usize = 32;

/// Whether the straight joint move from `from` to `q` keeps every body point of the nominal model
/// [`PlanConfig::DEFAULT_CLEARANCE_M`] above the table.
fn reachable(
    k: &Kinematics,
    from: &[f64],
    q: &[f64],
    cfg: &PlanConfig,
) -> Result<bool, PipelineError> {
    if from.len() != q.len() {
        return Err(PipelineError::InvalidInput {
            reason: format!(
                "the rest pose has {} joint values, the model {}",
                from.len(),
                q.len()
            ),
        });
    }
    let min_z = cfg.table_z_m + PlanConfig::DEFAULT_CLEARANCE_M;
    for i in 0..=REACH_PATH_SAMPLES {
        let t = i as f64 / REACH_PATH_SAMPLES as f64;
        let on_path: Vec<f64> = from.iter().zip(q).map(|(a, b)| a + (b - a) * t).collect();
        if k.frames(&on_path)?
            .iter()
            .skip(1)
            .any(|f| f.translation.vector.z < min_z)
        {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Whether `q` passes the candidate checks on the nominal kinematics.
fn acceptable(k: &Kinematics, q: &[f64], cfg: &PlanConfig) -> Result<bool, PipelineError> {
    let frames = k.frames(q)?;
    let min_z = cfg.table_z_m + cfg.clearance_m;
    if frames
        .iter()
        .skip(1)
        .any(|f| f.translation.vector.z < min_z)
    {
        return Ok(false);
    }
    let Some(tool) = frames.last() else {
        return Ok(false);
    };
    let p = Point3::from(tool.translation.vector);
    if !cfg.view.contains(&p) {
        return Ok(false);
    }
    if let Some(n) = cfg.pattern_normal_in_tool {
        let n_world = tool.rotation * Vector3::from(n);
        let to_cam = Point3::from(cfg.view.camera_position_m) - p;
        let cos = n_world.dot(&to_cam) / (n_world.norm() * to_cam.norm()).max(f64::MIN_POSITIVE);
        if cos < cfg.max_pattern_tilt_rad.cos() {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Seeded random joint states that pass the candidate checks.
pub fn candidates(k: &Kinematics, cfg: &PlanConfig) -> Result<Vec<Vec<f64>>, PipelineError> {
    candidates_with(k, cfg, &|_| true)
}

/// A further test a candidate must pass (e.g. a renderer's prediction that no sphere is hidden).
pub type PoseFilter<'a> = &'a dyn Fn(&[f64]) -> bool;

/// [`candidates`] that also pass `filter`.
pub fn candidates_with(
    k: &Kinematics,
    cfg: &PlanConfig,
    filter: PoseFilter,
) -> Result<Vec<Vec<f64>>, PipelineError> {
    let sampler = JointSampler::with_margin(k.model(), cfg.joint_margin_rad);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut out = Vec::with_capacity(cfg.n_candidates);
    let max_attempts = MAX_ATTEMPTS_PER_CANDIDATE * (cfg.n_candidates + 1);
    let mut attempts = 0;
    while out.len() < cfg.n_candidates {
        attempts += 1;
        if attempts > max_attempts {
            // Fewer candidates than asked for still make a plan if there are more than the poses wanted.
            if out.len() >= 2 * cfg.max_poses.max(1) {
                return Ok(out);
            }
            return Err(PipelineError::InvalidInput {
                reason: format!(
                    "only {} of {} candidate poses are clear of the table and in the camera's view",
                    out.len(),
                    cfg.n_candidates
                ),
            });
        }
        let q = sampler.sample(&mut rng);
        // The rest-pose move last: it is the dearest check and the others reject most candidates.
        if acceptable(k, &q, cfg)?
            && filter(&q)
            && match &cfg.reach_from {
                Some(from) => reachable(k, from, &q, cfg)?,
                None => true,
            }
        {
            out.push(q);
        }
    }
    Ok(out)
}
