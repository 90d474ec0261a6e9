//! The `plan` stage: which joint states to capture, and in which order.
//!
//! 1. **Candidates**: seeded random joint states inside the joint limits (less a margin) where every body
//!    point of the nominal model is clear of the table, the tool is inside the camera's view cone (less a
//!    margin) and in range, if a pattern normal is given, the pattern faces the camera, and, if a rest
//!    pose is given (`reach_from`, from the bench), a straight joint move from it keeps the body clear.
//! 2. **Identifiable parameters**: calib's [`default_free`] set (on the model with Hayati β where calib adds
//!    them), reduced by [`armcal_calib::identify::analyse`] on the candidates.
//! 3. **Greedy selection**: each pose contributes `AᵢᵀAᵢ`, with `Aᵢ = Lᵢ·Jᵢ` its 3 × F position
//!    Jacobian over the identifiable parameters whitened by the expected measurement covariance
//!    (`LᵢᵀLᵢ = Σᵢ⁻¹`: anisotropic camera noise plus the servo dead band, `J_q J_qᵀ·band²/3`, which grows
//!    with reach). Poses are added one by one. D-optimal: each maximises `log det(Σ AᵀA + εI)`; the gain of
//!    candidate `i` is `log det(I₃ + Aᵢ M⁻¹ Aᵢᵀ)` (the matrix determinant lemma); the default. I-optimal:
//!    after a D-optimal warm-up, each minimises the mean predicted position variance over the candidates,
//!    `trace(Q·M⁻¹)` — what the error against the truth over the workspace measures; D-optimal designs
//!    crowd the workspace's edges, where the parameters are best determined but not the positions in
//!    between. `M` is re-factored by Cholesky after each rank-3 update. Selection stops at `max_poses`, or
//!    once the predicted mean position std over the candidates improves by less than `min_relative_gain`
//!    per pose. An I-optimal plan is then refined by exchanges (module `exchange`). D-optimal stays the
//!    default: I-optimality weighs only the tool's position, and on few, noisy poses it leaves what moves
//!    the tool's orientation more than its position poorly determined (24 I-optimal poses of an SO-101
//!    whose joint readings were about 1° off gave a wrist axis tilted 6°: the calibrated gripper could
//!    not point straight down anywhere; the D-optimal plan's could).
//! 4. **Order**: nearest neighbour then 2-opt on the largest joint difference (the time of a move when all
//!    joints have the same top speed).

use armcal_calib::calibrate::HAYATI_MAX_ANGLE_DEG;
use armcal_calib::{default_free, identify};
use armcal_kinematics::{Kinematics, Model, Scratch};
use nalgebra::{DMatrix, Matrix3, Point3};
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;

mod candidates;
mod exchange;
mod files;
mod tour;

pub use candidates::{PoseFilter, candidates, candidates_with};
pub use files::{check_poses, poses_to_csv, read_poses_csv, write_plan};
pub use tour::{joint_distance, order_poses, tour_length};

/// Regularisation of the information matrix (columns are normalised to unit mean information per pose):
/// small enough not to bias the choice once the parameters are determined, large enough to keep the first,
/// rank-deficient steps finite.
const INFO_REGULARISATION: f64 = 1e-6;
/// I-optimal selection starts after this many times the poses needed for full rank (F/3), chosen D-optimally:
/// before that the regularised covariance says nothing about the workspace.
const I_OPTIMAL_WARM_UP_FACTOR: usize = 2;

pub use armcal_sim::ViewCone;

/// Default margin kept from the view cone's edge: 3°, about 3 cm at 0.6 m, more than an uncalibrated
/// arm's error.
pub const DEFAULT_VIEW_MARGIN_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// Which figure the greedy selection improves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// Largest log det of the information matrix (the default).
    DOptimal,
    /// Smallest mean predicted position variance over the candidates (after a D-optimal warm-up, then
    /// refined by exchanges): the error against the truth over the workspace is this mean.
    IOptimal,
}

/// Settings of the planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanConfig {
    /// Random candidates to choose from.
    pub n_candidates: usize,
    /// Most poses in the plan.
    pub max_poses: usize,
    /// Fewest poses before the stopping rule may stop (0: the number of identifiable parameters).
    pub min_poses: usize,
    /// Stop once one more pose improves the predicted mean position std by less than this fraction.
    pub min_relative_gain: f64,
    /// Table plane height, metres.
    pub table_z_m: f64,
    /// Every body point stays this high above the table, metres.
    pub clearance_m: f64,
    /// Distance kept from the joint limits, radians.
    pub joint_margin_rad: f64,
    /// The camera's view.
    pub view: ViewCone,
    /// Normal of the measured pattern in the tool frame, if it must face the camera.
    pub pattern_normal_in_tool: Option<[f64; 3]>,
    /// Largest angle between the pattern normal and the direction to the camera, radians.
    pub max_pattern_tilt_rad: f64,
    /// Camera noise across the view ray (σ), metres.
    pub sigma_across_m: f64,
    /// Camera noise along the view ray (σ), metres.
    pub sigma_along_m: f64,
    /// Servo dead band (uniform ±), radians; adds `J_q J_qᵀ·band²/3` to the expected covariance.
    pub joint_deadband_rad: f64,
    /// Also plan for the joint gains.
    pub free_gains: bool,
    /// Add Hayati β on nearly parallel axes, as calib does by default.
    pub hayati: bool,
    /// Where the arm starts (the tour begins near it), if known.
    pub start: Option<Vec<f64>>,
    /// A rest pose from which every candidate must be reached by a straight joint move that keeps
    /// every body point [`PlanConfig::DEFAULT_CLEARANCE_M`] above the table (so a capture that retreats
    /// there can always go on), if required.
    #[serde(default)]
    pub reach_from: Option<Vec<f64>>,
    /// The selection criterion.
    pub criterion: Criterion,
    /// Seed of the candidates.
    pub seed: u64,
}

impl PlanConfig {
    /// Default candidates: 2000, enough that the greedy choice hardly improves with more.
    pub const DEFAULT_CANDIDATES: usize = 2000;
    /// Default stopping fraction: a pose that improves the predicted accuracy by under 1 % is not worth a capture.
    pub const DEFAULT_MIN_RELATIVE_GAIN: f64 = 0.01;
    /// Default tilt: beyond 60° the pattern's apparent size halves and detection becomes unreliable.
    pub const DEFAULT_MAX_PATTERN_TILT_RAD: f64 = 60.0 * std::f64::consts::PI / 180.0;
    /// Default clearance: 3 cm, 1 cm more than the safety layer's body margin so no planned pose is refused.
    pub const DEFAULT_CLEARANCE_M: f64 = 0.03;
    /// Default joint margin: 4°, a little more than the safety layer's 3° so no plan is refused.
    pub const DEFAULT_JOINT_MARGIN_RAD: f64 = 4.0 * std::f64::consts::PI / 180.0;

    /// Settings matching a bench's camera, view, noise, servos and rest pose (table at z = 0).
    pub fn for_bench(bench: &armcal_sim::Bench) -> Self {
        Self {
            n_candidates: Self::DEFAULT_CANDIDATES,
            max_poses: 50,
            min_poses: 0,
            min_relative_gain: Self::DEFAULT_MIN_RELATIVE_GAIN,
            table_z_m: 0.0,
            clearance_m: bench.view.min_tool_height_m.max(Self::DEFAULT_CLEARANCE_M),
            joint_margin_rad: Self::DEFAULT_JOINT_MARGIN_RAD,
            view: bench.view_cone(DEFAULT_VIEW_MARGIN_RAD),
            pattern_normal_in_tool: None,
            max_pattern_tilt_rad: Self::DEFAULT_MAX_PATTERN_TILT_RAD,
            sigma_across_m: bench.noise.sigma_across_m,
            sigma_along_m: bench.noise.sigma_along_m,
            joint_deadband_rad: bench.servos.deadband_rad,
            free_gains: false,
            hayati: true,
            start: bench.home_rad.clone(),
            reach_from: bench.home_rad.clone(),
            criterion: Criterion::DOptimal,
            seed: 1,
        }
    }
}

/// Why the selection stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// `max_poses` reached.
    MaxPoses,
    /// The last pose improved the prediction by less than `min_relative_gain`.
    SmallGain,
    /// Every candidate was chosen.
    OutOfCandidates,
}

/// The predicted figures after each added pose (in the order of selection).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SelectionStep {
    /// Poses chosen so far.
    pub n_poses: usize,
    /// log det of the regularised, column-normalised information matrix.
    pub log_det: f64,
    /// Predicted mean position std over the candidates, millimetres.
    pub mean_position_std_mm: f64,
}

/// What the planner found, for the JSON summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanSummary {
    /// The model planned for.
    pub model: String,
    /// Candidates that passed the checks.
    pub n_candidates: usize,
    /// Parameters planned for (identifiable on the candidates).
    pub identifiable: Vec<String>,
    /// Free parameters the candidates cannot identify.
    pub not_identifiable: Vec<String>,
    /// Poses in the plan.
    pub n_poses: usize,
    /// Why the selection stopped.
    pub stop_reason: StopReason,
    /// Predicted mean position std over the candidates after the last pose, millimetres.
    pub predicted_mean_position_std_mm: f64,
    /// Predicted std of each identifiable parameter (metres, radians or unitless), in `identifiable` order.
    pub predicted_param_std: Vec<f64>,
    /// Sum over the tour of the largest joint difference of each move, radians.
    pub joint_travel_rad: f64,
    /// The same for the poses in selection order, before the tour was optimised, radians.
    pub unordered_joint_travel_rad: f64,
    /// Figures after each pose.
    pub history: Vec<SelectionStep>,
    /// The settings.
    pub config: PlanConfig,
}

/// A plan: joint states in capture order, and the predicted figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Joint states, radians, in capture order.
    pub poses: Vec<Vec<f64>>,
    /// The predicted figures.
    pub summary: PlanSummary,
}

/// Expected measurement covariance at `p`: camera noise along and across the view ray, plus the dead band.
fn expected_covariance(
    p: &Point3<f64>,
    d_position_d_joints: &DMatrix<f64>,
    cfg: &PlanConfig,
) -> Matrix3<f64> {
    armcal_sim::measure::camera_covariance(
        p,
        &Point3::from(cfg.view.camera_position_m),
        cfg.sigma_along_m,
        cfg.sigma_across_m,
    ) + armcal_sim::measure::deadband_covariance(d_position_d_joints, cfg.joint_deadband_rad)
}

/// Per candidate: the whitened Jacobian `L·J` and the plain `J`, both 3 × F over `free`.
fn candidate_jacobians(
    k: &Kinematics,
    states: &[Vec<f64>],
    free: &[usize],
    cfg: &PlanConfig,
) -> Result<(Vec<DMatrix<f64>>, Vec<DMatrix<f64>>), PipelineError> {
    let mut scratch = Scratch::default();
    let mut jac = vec![0.0; 3 * k.n_params()];
    let mut jq = vec![0.0; 3 * k.n_joints()];
    let (mut white, mut plain) = (Vec::new(), Vec::new());
    for q in states {
        let p = k.position_and_jacobian_into(q, &mut scratch, &mut jac, Some(&mut jq))?;
        let jq = DMatrix::from_fn(3, k.n_joints(), |r, c| jq[3 * c + r]);
        let cov = expected_covariance(&p, &jq, cfg);
        let info = cov.try_inverse().unwrap_or_else(Matrix3::zeros);
        let l = match info.cholesky() {
            Some(ch) => ch.l().transpose(),
            None => Matrix3::zeros(),
        };
        let j = DMatrix::from_fn(3, free.len(), |r, c| jac[3 * free[c] + r]);
        let lm = DMatrix::from_fn(3, 3, |r, c| l[(r, c)]);
        white.push(&lm * &j);
        plain.push(j);
    }
    Ok((white, plain))
}

/// Mean over `probe` of √trace(B C Bᵀ), with `c` the (normalised) parameter covariance, in millimetres.
fn mean_position_std_mm(probe: &[DMatrix<f64>], c: &DMatrix<f64>) -> f64 {
    let sum: f64 = probe
        .iter()
        .map(|b| (b * c * b.transpose()).trace().max(0.0).sqrt())
        .sum();
    1000.0 * sum / probe.len().max(1) as f64
}

/// The candidates and the parameters to plan for.
struct Design {
    k: Kinematics,
    states: Vec<Vec<f64>>,
    free: Vec<usize>,
    kept: Vec<usize>,
}

fn design(nominal: &Model, cfg: &PlanConfig, filter: PoseFilter) -> Result<Design, PipelineError> {
    if cfg.n_candidates == 0 {
        return Err(PipelineError::InvalidInput {
            reason: "need at least one candidate".into(),
        });
    }
    let mut model = nominal.clone();
    if cfg.hayati {
        model.add_hayati_beta_where_parallel(HAYATI_MAX_ANGLE_DEG.to_radians());
    }
    let k = Kinematics::new(&model)?;
    let states = candidates_with(&k, cfg, filter)?;
    let free = default_free(&k, cfg.free_gains, false);
    let (white_all, _) = candidate_jacobians(&k, &states, &free, cfg)?;
    let mut jtj = DMatrix::zeros(free.len(), free.len());
    for a in &white_all {
        jtj += a.transpose() * a;
    }
    let kept = identify::analyse(&k, &free, &jtj).kept;
    if kept.is_empty() {
        return Err(PipelineError::InvalidInput {
            reason: "no parameter moves the tool in the candidate poses".into(),
        });
    }
    Ok(Design {
        k,
        states,
        free,
        kept,
    })
}

/// The planner's prediction for any set of `poses`: the mean position std (mm) over the candidates of
/// `cfg` after calibrating the identifiable parameters on `poses` (infinite if they do not determine them).
pub fn predicted_mean_position_std_mm(
    nominal: &Model,
    cfg: &PlanConfig,
    poses: &[Vec<f64>],
) -> Result<f64, PipelineError> {
    let d = design(nominal, cfg, &|_| true)?;
    let (white, _) = candidate_jacobians(&d.k, poses, &d.kept, cfg)?;
    let (_, probe) = candidate_jacobians(&d.k, &d.states, &d.kept, cfg)?;
    let f = d.kept.len();
    let mut m = DMatrix::<f64>::zeros(f, f);
    for a in &white {
        m += a.transpose() * a;
    }
    Ok(match m.cholesky() {
        Some(ch) => mean_position_std_mm(&probe, &ch.inverse()),
        None => f64::INFINITY,
    })
}

/// Plans the poses for `nominal` (see the module docs).
pub fn plan_poses(nominal: &Model, cfg: &PlanConfig) -> Result<Plan, PipelineError> {
    plan_poses_with(nominal, cfg, &|_| true)
}

/// Plans the poses for `nominal` on `bench`. With `visibility_check`, only among candidates whose
/// pattern the bench predicts cleanly visible (every sphere in the image, none hidden by the arm) for
/// an arm built within `tolerances`, with the bench's servo dead band.
pub fn plan_on_bench(
    nominal: &Model,
    bench: &armcal_sim::Bench,
    cfg: &PlanConfig,
    visibility_check: Option<&armcal_sim::Tolerances>,
) -> Result<Plan, PipelineError> {
    match visibility_check {
        None => plan_poses(nominal, cfg),
        Some(tolerances) => {
            let check = bench.visibility_check(nominal, tolerances)?;
            let visible = |q: &[f64]| bench.predicted_visible_with(&check, q).unwrap_or(false);
            plan_poses_with(nominal, cfg, &visible)
        }
    }
}

/// The candidate pool [`plan_on_bench`] chooses from (same settings, seed and visibility check): joint
/// states uniform over the plannable workspace, e.g. to compare a plan with random poses of the same
/// workspace, or to evaluate a calibration over it.
pub fn candidates_on_bench(
    nominal: &Model,
    bench: &armcal_sim::Bench,
    cfg: &PlanConfig,
    visibility_check: Option<&armcal_sim::Tolerances>,
) -> Result<Vec<Vec<f64>>, PipelineError> {
    let k = Kinematics::new(nominal)?;
    match visibility_check {
        None => candidates(&k, cfg),
        Some(tolerances) => {
            let check = bench.visibility_check(nominal, tolerances)?;
            let visible = |q: &[f64]| bench.predicted_visible_with(&check, q).unwrap_or(false);
            candidates_with(&k, cfg, &visible)
        }
    }
}

/// [`plan_poses`] choosing only among candidates that also pass `filter`.
pub fn plan_poses_with(
    nominal: &Model,
    cfg: &PlanConfig,
    filter: PoseFilter,
) -> Result<Plan, PipelineError> {
    if cfg.max_poses == 0 {
        return Err(PipelineError::InvalidInput {
            reason: "need at least one pose".into(),
        });
    }
    let Design {
        k,
        states,
        free,
        kept,
    } = design(nominal, cfg, filter)?;
    let names =
        |idx: &[usize]| -> Vec<String> { idx.iter().map(|&i| k.param_ids()[i].name()).collect() };
    let not_identifiable: Vec<usize> = free.iter().copied().filter(|i| !kept.contains(i)).collect();
    let (white, plain) = candidate_jacobians(&k, &states, &kept, cfg)?;
    let f = kept.len();
    // Column scales: unit mean information per pose for every parameter.
    let n = states.len() as f64;
    let mut info_diag = vec![0.0; f];
    for a in &white {
        for c in 0..f {
            info_diag[c] += a.column(c).norm_squared();
        }
    }
    let scale: Vec<f64> = info_diag
        .iter()
        .map(|&s| if s > 0.0 { (n / s).sqrt() } else { 1.0 })
        .collect();
    let scale_cols = |m: &DMatrix<f64>| DMatrix::from_fn(m.nrows(), f, |r, c| m[(r, c)] * scale[c]);
    let a_n: Vec<DMatrix<f64>> = white.iter().map(scale_cols).collect();
    let b_n: Vec<DMatrix<f64>> = plain.iter().map(scale_cols).collect();
    let mut q_mat = DMatrix::<f64>::zeros(f, f);
    for b in &b_n {
        q_mat += b.transpose() * b;
    }
    q_mat /= n;
    let warm_up = I_OPTIMAL_WARM_UP_FACTOR * f.div_ceil(3);

    let min_poses = if cfg.min_poses == 0 { f } else { cfg.min_poses };
    let mut m = DMatrix::<f64>::identity(f, f) * INFO_REGULARISATION;
    let mut m_inv = DMatrix::<f64>::identity(f, f) / INFO_REGULARISATION;
    let mut log_det = f as f64 * INFO_REGULARISATION.ln();
    let mut chosen: Vec<usize> = Vec::new();
    let mut taken = vec![false; states.len()];
    let mut history = Vec::new();
    let mut last_std = f64::INFINITY;
    let stop_reason = loop {
        if chosen.len() >= cfg.max_poses {
            break StopReason::MaxPoses;
        }
        let i_phase = cfg.criterion == Criterion::IOptimal && chosen.len() >= warm_up;
        let r = i_phase.then(|| &m_inv * &q_mat * &m_inv);
        let mut best: Option<(usize, f64)> = None;
        for (i, a) in a_n.iter().enumerate() {
            if taken[i] {
                continue;
            }
            let score = match &r {
                // Reduction of trace(Q·C) by the rank-3 update (Woodbury).
                Some(r) => exchange::i_score(a, &m_inv, r),
                None => (a * &m_inv * a.transpose() + DMatrix::<f64>::identity(3, 3))
                    .determinant()
                    .max(f64::MIN_POSITIVE)
                    .ln(),
            };
            if best.is_none_or(|(_, b)| score > b) {
                best = Some((i, score));
            }
        }
        let Some((i, _)) = best else {
            break StopReason::OutOfCandidates;
        };
        let gain = (&a_n[i] * &m_inv * a_n[i].transpose() + DMatrix::<f64>::identity(3, 3))
            .determinant()
            .max(f64::MIN_POSITIVE)
            .ln();
        taken[i] = true;
        chosen.push(i);
        log_det += gain;
        m += a_n[i].transpose() * &a_n[i];
        m_inv = match m.clone().cholesky() {
            Some(ch) => ch.inverse(),
            None => {
                return Err(PipelineError::InvalidInput {
                    reason: "information matrix lost positive definiteness".into(),
                });
            }
        };
        let std_mm = mean_position_std_mm(&b_n, &m_inv);
        history.push(SelectionStep {
            n_poses: chosen.len(),
            log_det,
            mean_position_std_mm: std_mm,
        });
        let improvement = (last_std - std_mm) / last_std;
        last_std = std_mm;
        if chosen.len() >= min_poses && improvement < cfg.min_relative_gain {
            break StopReason::SmallGain;
        }
    };
    // The history keeps the greedy steps; the summary's figures are those after the exchanges.
    // Below the warm-up the plan is D-optimal alone: the predicted variances of a design that does
    // not yet determine the parameters are the regularisation's, not the workspace's.
    if cfg.criterion == Criterion::IOptimal
        && chosen.len() >= warm_up
        && exchange::exchange(&a_n, &q_mat, &mut chosen, &mut taken, &mut m) > 0
    {
        m_inv = match m.clone().cholesky() {
            Some(ch) => ch.inverse(),
            None => {
                return Err(PipelineError::InvalidInput {
                    reason: "information matrix lost positive definiteness".into(),
                });
            }
        };
        last_std = mean_position_std_mm(&b_n, &m_inv);
    }
    let poses: Vec<Vec<f64>> = chosen.iter().map(|&i| states[i].clone()).collect();
    let identity_order: Vec<usize> = (0..poses.len()).collect();
    let unordered = tour_length(&poses, &identity_order, cfg.start.as_deref());
    let order = order_poses(&poses, cfg.start.as_deref());
    let travel = tour_length(&poses, &order, cfg.start.as_deref());
    let predicted_param_std = (0..f)
        .map(|c| m_inv[(c, c)].max(0.0).sqrt() * scale[c])
        .collect();
    Ok(Plan {
        poses: order.iter().map(|&i| poses[i].clone()).collect(),
        summary: PlanSummary {
            model: nominal.name.clone(),
            n_candidates: states.len(),
            identifiable: names(&kept),
            not_identifiable: names(&not_identifiable),
            n_poses: chosen.len(),
            stop_reason,
            predicted_mean_position_std_mm: last_std,
            predicted_param_std,
            joint_travel_rad: travel,
            unordered_joint_travel_rad: unordered,
            history,
            config: cfg.clone(),
        },
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// The Manus arm's plan on the default bench from `n_candidates`, at most `max_poses`, with the
    /// pattern normal if given.
    fn manus_plan(
        n_candidates: usize,
        max_poses: usize,
        pattern_normal_in_tool: Option<[f64; 3]>,
    ) -> (Model, PlanConfig, Plan) {
        let nominal = armcal_kinematics::builtin("manus").unwrap();
        let mut cfg = PlanConfig::for_bench(&armcal_sim::Bench::default());
        cfg.n_candidates = n_candidates;
        cfg.max_poses = max_poses;
        cfg.pattern_normal_in_tool = pattern_normal_in_tool;
        let plan = plan_poses(&nominal, &cfg).unwrap();
        (nominal, cfg, plan)
    }

    #[test]
    fn plan_is_inside_limits_in_view_and_identifies_the_parameters() {
        let (nominal, cfg, plan) = manus_plan(400, 30, None);
        let k = Kinematics::new(&nominal).unwrap();
        assert!(!plan.poses.is_empty() && plan.poses.len() <= 30);
        for q in &plan.poses {
            for (v, (lo, hi)) in q.iter().zip(nominal.joint_limits()) {
                assert!(*v >= lo + cfg.joint_margin_rad && *v <= hi - cfg.joint_margin_rad);
            }
            assert!(cfg.view.contains(&k.tool_position(q).unwrap()));
        }
        let h = &plan.summary.history;
        assert!(h.windows(2).all(|w| w[1].log_det >= w[0].log_det));
        assert!(plan.summary.joint_travel_rad <= plan.summary.unordered_joint_travel_rad + 1e-9);
        assert!(!plan.summary.identifiable.is_empty());
        let text = poses_to_csv(&plan.poses);
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("p.csv"), text).unwrap();
        assert_eq!(
            read_poses_csv(&dir.path().join("p.csv")).unwrap(),
            plan.poses
        );
        let (csv, json) = write_plan(dir.path(), &plan).unwrap();
        assert_eq!(read_poses_csv(&csv).unwrap(), plan.poses);
        let summary: PlanSummary =
            serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
        assert_eq!(summary, plan.summary);
    }

    #[test]
    fn pattern_faces_the_camera_and_selection_stops_on_small_gain() {
        let (nominal, cfg, plan) = manus_plan(300, 300, Some([0.0, 0.0, 1.0]));
        assert_eq!(plan.summary.stop_reason, StopReason::SmallGain);
        println!(
            "stopped after {} poses at {:.3} mm predicted mean position std",
            plan.poses.len(),
            plan.summary.predicted_mean_position_std_mm
        );
        assert!(plan.poses.len() < 300 && plan.poses.len() >= plan.summary.identifiable.len());
        let h = &plan.summary.history;
        let (a, b) = (
            h[h.len() - 2].mean_position_std_mm,
            h[h.len() - 1].mean_position_std_mm,
        );
        assert!((a - b) / a < cfg.min_relative_gain);
        let k = Kinematics::new(&nominal).unwrap();
        for q in &plan.poses {
            let tool = k.tool_pose(q).unwrap();
            let n = tool.rotation * Vector3::z();
            let to_cam =
                Point3::from(cfg.view.camera_position_m) - Point3::from(tool.translation.vector);
            assert!(n.dot(&to_cam.normalize()) >= cfg.max_pattern_tilt_rad.cos() - 1e-12);
        }
    }
}
