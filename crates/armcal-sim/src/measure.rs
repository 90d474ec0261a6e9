//! Simulated robots and measurement datasets: "true" robots made by perturbing a nominal model within
//! tolerances, joint states inside limits and in the camera's view, servo dead band, anisotropic camera
//! noise and optional outliers. Deterministic for a seed.

use armcal_kinematics::{
    Dataset, DhField, Kinematics, Measurement, Model, ParamId, ParamKind, PoseField,
};
use nalgebra::{Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::SimError;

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
        }
    }
}

/// Measurement noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    /// Servo dead band: the reached joint value is uniform within ±this of the commanded one, radians.
    pub joint_deadband_rad: f64,
    /// Camera position in the world (base) frame, metres: the view ray runs from here to the tool.
    pub camera_position: [f64; 3],
    /// Camera noise across the view ray (σ per axis), metres.
    pub sigma_across_m: f64,
    /// Camera noise along the view ray (σ), metres.
    pub sigma_along_m: f64,
    /// Fraction of measurements replaced by an outlier.
    pub outlier_fraction: f64,
    /// Outlier displacement range, metres.
    pub outlier_range_m: (f64, f64),
}

impl Default for NoiseModel {
    /// The seed's setting: ±0.4° servo dead band (about ±3 mm at the tip), a webcam 0.6 m from the
    /// workspace with 0.3 mm across and 1.5 mm along the view ray, no outliers.
    fn default() -> Self {
        NoiseModel {
            joint_deadband_rad: 0.4f64.to_radians(),
            camera_position: [0.25, -0.55, 0.35],
            sigma_across_m: 0.3e-3,
            sigma_along_m: 1.5e-3,
            outlier_fraction: 0.0,
            outlier_range_m: (0.015, 0.060),
        }
    }
}

/// Where joint states are sampled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Workspace {
    /// The tool must be at least this high above the table (world z = 0), metres.
    pub min_height_m: f64,
    /// Half-angle of the camera's view cone, radians (the camera looks at `look_at`).
    pub view_half_angle_rad: f64,
    /// The point the camera looks at, world frame, metres.
    pub look_at: [f64; 3],
    /// Largest distance from the camera, metres.
    pub max_range_m: f64,
}

impl Default for Workspace {
    fn default() -> Self {
        Workspace {
            min_height_m: 0.02,
            view_half_angle_rad: 30f64.to_radians(),
            look_at: [0.15, 0.0, 0.15],
            max_range_m: 1.2,
        }
    }
}

/// A simulation setting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Training measurements per robot.
    pub n_train: usize,
    /// Test measurements per robot.
    pub n_test: usize,
    /// Perturbation of the true robots.
    pub tolerances: Tolerances,
    /// Noise.
    pub noise: NoiseModel,
    /// Joint-state sampling.
    pub workspace: Workspace,
    /// Seed; robot `i` uses `seed + i`.
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            n_train: 500,
            n_test: 500,
            tolerances: Tolerances::default(),
            noise: NoiseModel::default(),
            workspace: Workspace::default(),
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

fn sym(rng: &mut ChaCha8Rng, half: f64) -> f64 {
    if half > 0.0 {
        rng.random_range(-half..=half)
    } else {
        0.0
    }
}

/// A "true" robot: every parameter of `nominal` perturbed uniformly within the tolerances.
pub fn perturb(nominal: &Model, tol: &Tolerances, rng: &mut ChaCha8Rng) -> Result<Model, SimError> {
    let mut m = nominal.clone();
    for id in nominal.params() {
        let v = nominal.get(id).unwrap_or(0.0);
        m.set(id, v + sym(rng, tol.half_range(nominal, id)))?;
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

fn visible(p: &Point3<f64>, noise: &NoiseModel, ws: &Workspace) -> bool {
    let cam = Point3::from(noise.camera_position);
    let axis = (Point3::from(ws.look_at) - cam).normalize();
    let ray = p - cam;
    let dist = ray.norm();
    p.z >= ws.min_height_m
        && dist <= ws.max_range_m
        && ray.dot(&axis) / dist >= ws.view_half_angle_rad.cos()
}

/// Joint states uniform within the limits whose nominal tool point is visible and above the table.
pub fn sample_states(
    nominal: &Kinematics,
    n: usize,
    noise: &NoiseModel,
    ws: &Workspace,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Vec<f64>>, SimError> {
    let limits = nominal.model().joint_limits();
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
        let q: Vec<f64> = limits
            .iter()
            .map(|&(lo, hi)| {
                if hi > lo {
                    rng.random_range(lo..=hi)
                } else {
                    lo
                }
            })
            .collect();
        if visible(&nominal.tool_position(&q)?, noise, ws) {
            out.push(q);
        }
    }
    Ok(out)
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Camera noise covariance at a point: σ_along² along the view ray, σ_across² across it.
pub fn camera_covariance(p: &Point3<f64>, noise: &NoiseModel) -> Matrix3<f64> {
    let u = (p - Point3::from(noise.camera_position)).normalize();
    let along = u * u.transpose();
    along * noise.sigma_along_m.powi(2)
        + (Matrix3::identity() - along) * noise.sigma_across_m.powi(2)
}

fn measure_set(
    truth: &Kinematics,
    states: &[Vec<f64>],
    noise: &NoiseModel,
    rng: &mut ChaCha8Rng,
) -> Result<(Dataset, Dataset, Vec<bool>), SimError> {
    let mut noisy = Dataset::default();
    let mut clean = Dataset::default();
    let mut outliers = Vec::with_capacity(states.len());
    // Tip scatter of the dead band, for the covariance written with each measurement.
    let deadband_var = noise.joint_deadband_rad.powi(2) / 3.0;
    for q in states {
        let exact = truth.tool_position(q)?;
        clean
            .measurements
            .push(Measurement::position(q.clone(), exact));
        let reached: Vec<f64> = q
            .iter()
            .map(|&v| v + sym(rng, noise.joint_deadband_rad))
            .collect();
        let jac = truth.jacobians(&reached)?;
        let p = Point3::from(jac.world_from_tool.translation.vector);
        let u = (p - Point3::from(noise.camera_position)).normalize();
        let (a, b) = orthonormal_pair(&u);
        let e = u * (noise.sigma_along_m * gauss(rng))
            + (a * gauss(rng) + b * gauss(rng)) * noise.sigma_across_m;
        let mut measured = p + e;
        let is_outlier =
            noise.outlier_fraction > 0.0 && rng.random_bool(noise.outlier_fraction.clamp(0.0, 1.0));
        if is_outlier {
            let dir = Vector3::new(gauss(rng), gauss(rng), gauss(rng)).normalize();
            let (lo, hi) = noise.outlier_range_m;
            measured += dir * rng.random_range(lo..=hi.max(lo));
        }
        outliers.push(is_outlier);
        let jq = &jac.d_position_d_joints;
        let joint_cov = Matrix3::from_fn(|r, c| {
            (0..jq.ncols())
                .map(|j| jq[(r, j)] * jq[(c, j)])
                .sum::<f64>()
                * deadband_var
        });
        let cov = camera_covariance(&p, noise) + joint_cov;
        let mut m = Measurement::position(q.clone(), measured);
        m.covariance = Some(cov);
        noisy.measurements.push(m);
    }
    Ok((noisy, clean, outliers))
}

fn orthonormal_pair(u: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let t = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let a = u.cross(&t).normalize();
    (a, u.cross(&a))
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
    let train_q = sample_states(&k_nom, cfg.n_train, &cfg.noise, &cfg.workspace, &mut rng)?;
    let test_q = sample_states(&k_nom, cfg.n_test, &cfg.noise, &cfg.workspace, &mut rng)?;
    let (train, train_truth, train_outliers) =
        measure_set(&k_true, &train_q, &cfg.noise, &mut rng)?;
    let (test, test_truth, _) = measure_set(
        &k_true,
        &test_q,
        &NoiseModel {
            outlier_fraction: 0.0,
            ..cfg.noise
        },
        &mut rng,
    )?;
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
