//! Simulated robots and measurement datasets: "true" robots perturbing a nominal model within
//! tolerances, joint states inside the limits where the bench's camera sees the tool, the servo dead
//! band, anisotropic camera noise and optional outliers. Deterministic for a seed.

use armcal_kinematics::{
    ApproachTracker, Dataset, DhField, JointSampler, Kinematics, Measurement, Model, ParamId,
    ParamKind, PoseField,
};
use nalgebra::{DMatrix, Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::bench::{Bench, NoiseModel};
use crate::error::SimError;
use crate::physics::{Physics, apply_physics};

/// Attempts per accepted joint state before giving up (the visible workspace is too small).
const MAX_SAMPLING_ATTEMPTS_PER_STATE: usize = 2000;

/// How far a "true" robot may differ from the nominal model (uniform within ±).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    /// Lengths (DH a and d, rigid offsets, base and tool translations), metres.
    pub length_m: f64,
    /// Angles (DH α, fixed-row θ, Hayati β, rigid and base rotations), radians.
    pub angle_rad: f64,
    /// Joint zeros (θ of revolute joint rows), radians.
    pub joint_zero_rad: f64,
    /// Joint gain errors (relative).
    pub gain: f64,
    /// Translation of the true base in the world, metres. 0 by default: as in the seed, the table board
    /// defines the robot base frame, so measurements `M = W⁻¹·G` are in it.
    pub base_length_m: f64,
    /// Rotation of the true base in the world, radians (0 by default, see `base_length_m`).
    pub base_angle_rad: f64,
    /// Real-arm physics beyond geometry (gravity compliance, servo non-linearity), if simulated.
    pub physics: Option<Physics>,
}

impl Default for Tolerances {
    /// Like a 3D-printed arm: lengths ±2 mm, angles ±1°, joint zeros ±3.5°, no gain errors, the base
    /// where the board says it is.
    fn default() -> Self {
        Tolerances {
            length_m: 2e-3,
            angle_rad: 1f64.to_radians(),
            joint_zero_rad: 3.5f64.to_radians(),
            gain: 0.0,
            base_length_m: 0.0,
            base_angle_rad: 0.0,
            physics: None,
        }
    }
}

/// A simulation setting.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Training measurements per robot.
    pub n_train: usize,
    /// Test measurements per robot.
    pub n_test: usize,
    /// Perturbation of the true robots.
    pub tolerances: Tolerances,
    /// The bench: camera (the view ray of the noise), its view, the servo dead band, the noise model.
    pub bench: Bench,
    /// Seed; robot `i` uses `seed + i`.
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            n_train: 500,
            n_test: 500,
            tolerances: Tolerances::default(),
            bench: Bench::default(),
            seed: 1,
        }
    }
}

/// One simulated robot with its data and exact ground truth.
#[derive(Debug, Clone)]
pub struct SimulatedRobot {
    /// The true model.
    pub truth: Model,
    /// Noisy training measurements (commanded joint states, measured positions with covariance).
    pub train: Dataset,
    /// Noisy test measurements.
    pub test: Dataset,
    /// Noise-free truth at the training joint states (true model at the commanded q).
    pub train_truth: Dataset,
    /// Noise-free truth at the test joint states.
    pub test_truth: Dataset,
    /// Which training rows are outliers.
    pub train_outliers: Vec<bool>,
}

/// Uniform within ±`half` (0 when `half` is 0).
pub(crate) fn sym(rng: &mut ChaCha8Rng, half: f64) -> f64 {
    if half > 0.0 {
        rng.random_range(-half..=half)
    } else {
        0.0
    }
}

/// A "true" robot: every parameter of `nominal` perturbed uniformly within the tolerances, and the
/// tolerances' physics, if any, added.
pub fn perturb(nominal: &Model, tol: &Tolerances, rng: &mut ChaCha8Rng) -> Result<Model, SimError> {
    let mut m = nominal.clone();
    for id in nominal.params() {
        let v = nominal.get(id).unwrap_or(0.0);
        m.set(id, v + sym(rng, tol.half_range(nominal, id)))?;
    }
    if let Some(p) = &tol.physics {
        m = apply_physics(&m, p, rng)?;
    }
    m.name = format!("{} (true)", nominal.name);
    Ok(m)
}

impl Tolerances {
    /// Arms as far off their drawings as the seed's four Manus arms, whose uncalibrated mean errors
    /// were about 20–25 mm: lengths ±3 mm, angles ±1.5°, joint zeros ±7°, no gain errors, the base
    /// where the board says it is.
    pub fn seed_like() -> Self {
        Tolerances {
            length_m: 3e-3,
            angle_rad: 1.5f64.to_radians(),
            joint_zero_rad: 7f64.to_radians(),
            ..Tolerances::default()
        }
    }

    /// The seed's arms with real-arm physics: [`Tolerances::seed_like`] plus servo scale errors of ±1 %,
    /// gravity compliance and servo non-linearity ([`Physics::hobby_servo`]).
    pub fn seed_like_physics() -> Self {
        Tolerances {
            gain: 0.01,
            physics: Some(Physics::hobby_servo()),
            ..Tolerances::seed_like()
        }
    }

    /// Half-width of the uniform error of parameter `id` of `model` (its unit: metres, radians, or
    /// relative for gains); the standard deviation is this over √3.
    pub fn half_range(&self, model: &Model, id: ParamId) -> f64 {
        let joint_zero = matches!(id, ParamId::Dh { row, field: DhField::Theta } if model.rows.get(row).is_some_and(|r| r.joint.is_some()));
        match id.kind() {
            ParamKind::Scale => self.gain,
            ParamKind::Length if matches!(id, ParamId::Base(_)) => self.base_length_m,
            ParamKind::Angle if matches!(id, ParamId::Base(_)) => self.base_angle_rad,
            _ if joint_zero => self.joint_zero_rad,
            ParamKind::Length => self.length_m,
            ParamKind::Angle => self.angle_rad,
        }
    }
}

/// Joint states uniform within the limits whose nominal tool point the bench's noise model sees.
pub fn sample_states(
    nominal: &Kinematics,
    n: usize,
    bench: &Bench,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Vec<f64>>, SimError> {
    let sampler = JointSampler::new(nominal.model());
    let mut out = Vec::with_capacity(n);
    let mut attempts = 0;
    while out.len() < n {
        attempts += 1;
        if attempts > MAX_SAMPLING_ATTEMPTS_PER_STATE * (n + 1) {
            return Err(SimError::WorkspaceTooSmall {
                found: out.len(),
                wanted: n,
            });
        }
        let q = sampler.sample(rng);
        if bench.noise_model_sees(&nominal.tool_position(&q)?) {
            out.push(q);
        }
    }
    Ok(out)
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Camera noise covariance at a point `p` seen from `camera`: σ_along² along the view ray,
/// σ_across² across it.
pub fn camera_covariance(
    p: &Point3<f64>,
    camera: &Point3<f64>,
    sigma_along_m: f64,
    sigma_across_m: f64,
) -> Matrix3<f64> {
    let u = (p - camera).normalize();
    let along = u * u.transpose();
    along * sigma_along_m.powi(2) + (Matrix3::identity() - along) * sigma_across_m.powi(2)
}

/// Tip covariance of a uniform servo dead band of ±`deadband_rad` on every joint:
/// `J_q J_qᵀ · band²/3`, from the 3 × N position Jacobian over the joints.
pub fn deadband_covariance(d_position_d_joints: &DMatrix<f64>, deadband_rad: f64) -> Matrix3<f64> {
    let s = deadband_rad / 3f64.sqrt();
    let mut cov = Matrix3::zeros();
    for k in 0..d_position_d_joints.ncols() {
        let c = d_position_d_joints.column(k);
        cov += c * c.transpose() * (s * s);
    }
    cov
}

/// One noisy sample of the camera noise at the true point `p` seen from `camera`.
pub fn camera_noise(
    p: &Point3<f64>,
    camera: &Point3<f64>,
    noise: &NoiseModel,
    rng: &mut ChaCha8Rng,
) -> Vector3<f64> {
    let u = (p - camera).normalize();
    let t = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let a = u.cross(&t).normalize();
    let b = u.cross(&a);
    u * (noise.sigma_along_m * gauss(rng))
        + (a * gauss(rng) + b * gauss(rng)) * noise.sigma_across_m
}

/// Noisy measurements at the commanded `states`, visited in order, by the true kinematics: the bench's
/// dead band on the joints, its camera noise, the covariance of both, and `outlier_fraction` of outliers.
/// Each measurement records the direction from which each joint approached it (from the state before;
/// 0 for a joint that has not moved yet), which the true arm's backlash follows. Returns the noisy
/// dataset, the noise-free truth at the commanded states, and which rows are outliers.
pub fn measure_states(
    truth: &Kinematics,
    states: &[Vec<f64>],
    bench: &Bench,
    outlier_fraction: f64,
    rng: &mut ChaCha8Rng,
) -> Result<(Dataset, Dataset, Vec<bool>), SimError> {
    let mut noisy = Dataset::default();
    let mut clean = Dataset::default();
    let mut outliers = Vec::with_capacity(states.len());
    let (noise, camera) = (&bench.noise, bench.camera_position());
    let mut approach = ApproachTracker::new(None);
    for q in states {
        let dirs = approach.move_to(q);
        let exact = truth.tool_position_at(q, Some(&dirs))?;
        let mut c = Measurement::position(q.clone(), exact);
        c.dirs = Some(dirs.clone());
        clean.measurements.push(c);
        let reached: Vec<f64> = q
            .iter()
            .map(|&v| v + sym(rng, bench.servos.deadband_rad))
            .collect();
        let jac = truth.jacobians_at(&reached, Some(&dirs))?;
        let p = Point3::from(jac.world_from_tool.translation.vector);
        let mut measured = p + camera_noise(&p, &camera, noise, rng);
        let is_outlier =
            outlier_fraction > 0.0 && rng.random_bool(outlier_fraction.clamp(0.0, 1.0));
        if is_outlier {
            let dir = Vector3::new(gauss(rng), gauss(rng), gauss(rng)).normalize();
            let (lo, hi) = noise.outlier_range_m;
            measured += dir * rng.random_range(lo..=hi.max(lo));
        }
        outliers.push(is_outlier);
        let cov = camera_covariance(&p, &camera, noise.sigma_along_m, noise.sigma_across_m)
            + deadband_covariance(&jac.d_position_d_joints, bench.servos.deadband_rad);
        let mut m = Measurement::position(q.clone(), measured);
        m.covariance = Some(cov);
        m.dirs = Some(dirs);
        noisy.measurements.push(m);
    }
    Ok((noisy, clean, outliers))
}

/// Simulates robot number `index` (seed `cfg.seed + index`).
pub fn simulate_robot(
    nominal: &Model,
    cfg: &SimConfig,
    index: u64,
) -> Result<SimulatedRobot, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(index));
    let truth = perturb(nominal, &cfg.tolerances, &mut rng)?;
    let k_nom = Kinematics::new(nominal)?;
    let k_true = Kinematics::new(&truth)?;
    let train_q = sample_states(&k_nom, cfg.n_train, &cfg.bench, &mut rng)?;
    let test_q = sample_states(&k_nom, cfg.n_test, &cfg.bench, &mut rng)?;
    let (train, train_truth, train_outliers) = measure_states(
        &k_true,
        &train_q,
        &cfg.bench,
        cfg.bench.noise.outlier_fraction,
        &mut rng,
    )?;
    let (test, test_truth, _) = measure_states(&k_true, &test_q, &cfg.bench, 0.0, &mut rng)?;
    Ok(SimulatedRobot {
        truth,
        train,
        test,
        train_truth,
        test_truth,
        train_outliers,
    })
}

/// All pose fields (re-exported for callers that build tolerances per field).
pub const POSE_FIELDS: [PoseField; 6] = PoseField::ALL;
