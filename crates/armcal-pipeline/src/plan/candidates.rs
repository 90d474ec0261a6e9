//! Step 1 of the plan: seeded random joint states inside the joint limits (less a margin) where every
//! body point of the nominal model is clear of the table, the tool is inside the camera's view cone
//! and in range, and, if a pattern normal is given, the pattern faces the camera.

use armcal_kinematics::{JointSampler, Kinematics};
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::PipelineError;
use crate::plan::PlanConfig;

/// Attempts per wanted candidate before the workspace is declared too small.
const MAX_ATTEMPTS_PER_CANDIDATE: usize = 500;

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
        if acceptable(k, &q, cfg)? && filter(&q) {
            out.push(q);
        }
    }
    Ok(out)
}
