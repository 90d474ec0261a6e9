//! The grasping experiment (the seed's Table 2), simulated: a 20 mm cube lies at set places on the table,
//! the camera measures where it is, the arm plans a top grasp by inverse kinematics with a given model
//! (nominal or calibrated), and the arm's *true* kinematics (with its servo dead band) decide whether
//! the gripper centre ends up close enough to the cube to grasp it.
//!
//! The cube is found one of two ways ([`CubeSensing`]): in a rendered camera frame of the bench (the
//! arm parked, the board → W, the cube's colour segmented and its blob's sight line met with the
//! table plane through W), or from the simulator's camera noise model (σ on the table plane).
//! The seed's cube was black; the rendered cube is blue, since black would merge with the board's
//! black squares in a colour segmentation. On a real rig, [`real`] runs the experiment with the arm's
//! gripper, and the camera judges whether the cube was picked up.

pub mod real;

use armcal_kinematics::{IkOptions, IkTarget, Kinematics, Model, solve_ik};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;

/// Edge of the seed's cube, metres.
pub const CUBE_SIZE_M: f64 = 0.020;
/// The gripper closes on the cube if its centre is within this horizontal distance of the cube's
/// centre (fingers open to 36 mm around a 20 mm cube: 8 mm to spare on each side).
pub const GRIPPER_LATERAL_TOLERANCE_M: f64 = 0.008;
/// …and within this height of the cube's centre (the fingers must hold it between its top and bottom
/// with 4 mm of finger pad on it).
pub const GRIPPER_VERTICAL_TOLERANCE_M: f64 = 0.006;
/// A 5-DOF arm cannot point exactly down everywhere once its geometry is calibrated (its axes are not
/// exactly coplanar); a top grasp tolerates this much tilt of the approach.
pub const GRASP_APPROACH_TOLERANCE_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;
/// The planned gripper centre must match the target to this, metres (the IK trades a few µm of position
/// for the tilt it cannot remove; 0.1 mm is far below the gripper's tolerance).
pub const GRASP_POSITION_TOLERANCE_M: f64 = 1e-4;
/// σ of the camera's cube position on the table plane, metres.
pub const CUBE_SIGMA_M: f64 = 0.0005;

/// Colour of the rendered cube (blue PLA under indoor light).
pub fn cube_colour() -> armcal_vision::pattern::HsvRange {
    armcal_vision::pattern::HsvRange {
        hue_min_deg: 200.0,
        hue_max_deg: 250.0,
        saturation_min: 0.45,
        value_min: 0.12,
    }
}

/// Reflectance of the rendered cube (linear RGB).
const CUBE_ALBEDO: [f64; 3] = [0.06, 0.16, 0.62];

/// Where the arm waits while the camera looks for the cube: turned away from the places (the first
/// joint half a turn from the middle of its range, or as far as it goes), upper arm up, the rest
/// in the middle of their ranges.
pub fn park_pose(model: &Model) -> Vec<f64> {
    model
        .joint_limits()
        .iter()
        .enumerate()
        .map(|(j, &(lo, hi))| {
            let mid = 0.5 * (lo + hi);
            match j {
                0 => (mid + std::f64::consts::PI).clamp(lo, hi),
                1 => std::f64::consts::FRAC_PI_2.clamp(lo, hi),
                _ => mid,
            }
        })
        .collect()
}

/// How the camera finds the cube.
pub enum CubeSensing<'a> {
    /// The simulator's camera noise model: the true place plus [`CUBE_SIGMA_M`] on the table plane.
    NoiseModel,
    /// A rendered frame of `bench` with the true arm parked at `park_q`: board → W, then the cube's
    /// colour ([`cube_colour`]) located on the table through W.
    Rendered {
        /// The simulated camera bench.
        bench: &'a crate::capture::rendered::RenderedBench,
        /// Where the arm waits while the camera looks (out of the way of the places).
        park_q: Vec<f64>,
        /// Keep every rendered frame here (`cubeNNNN.png`), if given.
        save_dir: Option<std::path::PathBuf>,
    },
}

/// Where the camera sees the cube at `cube` (rotated by `yaw` about the vertical), or why not.
fn sense_cube(
    sensing: &CubeSensing<'_>,
    truth: &Kinematics,
    cube: &Point3<f64>,
    yaw: f64,
    frame_seed: u64,
    rng: &mut ChaCha8Rng,
) -> Result<Result<Point3<f64>, String>, PipelineError> {
    match sensing {
        CubeSensing::NoiseModel => {
            let e = Vector3::new(gauss(rng), gauss(rng), 0.0) * CUBE_SIGMA_M;
            Ok(Ok(cube + e))
        }
        CubeSensing::Rendered {
            bench,
            park_q,
            save_dir,
        } => {
            let half = 0.5 * CUBE_SIZE_M;
            let cuboid = armcal_sim::render::Cuboid {
                world_from_box: nalgebra::Isometry3::new(cube.coords, Vector3::z() * yaw),
                half_extents_m: Vector3::new(half, half, half),
                albedo: CUBE_ALBEDO,
            };
            let frame = bench.render_with_boxes(truth, park_q, frame_seed, &[cuboid])?;
            if let Some(dir) = save_dir {
                let path = dir.join(format!("cube{frame_seed:020}.png"));
                frame
                    .image
                    .save(&path)
                    .map_err(|e| PipelineError::InvalidInput {
                        reason: format!("{}: {e}", path.display()),
                    })?;
            }
            Ok(locate_cube(&frame.image, &bench.camera, &bench.board)?)
        }
    }
}

/// The cube's centre in the base frame from one frame: the board gives W, then the cube's colour is
/// located on the table through it; `Ok(Err(reason))` when the board or the cube is not found.
pub fn locate_cube(
    image: &image::RgbImage,
    camera: &armcal_vision::CameraModel,
    board: &armcal_vision::board::BoardSpec,
) -> Result<Result<Point3<f64>, String>, PipelineError> {
    let gray = armcal_vision::measure::grayscale(image);
    let w = match armcal_vision::board::detect_board(board, camera, &gray)? {
        armcal_vision::board::BoardDetection::Found(p) => p.camera_from_base,
        armcal_vision::board::BoardDetection::Rejected(r) => {
            return Ok(Err(format!("board not found: {r:?}")));
        }
    };
    Ok(
        armcal_vision::object::locate_on_table(image, camera, &w, &cube_colour(), CUBE_SIZE_M)
            .map(|o| o.centre_in_base)
            .map_err(|r| format!("cube not found: {r:?}")),
    )
}

/// Settings of the experiment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GraspConfig {
    /// Attempts per arm (the seed: 100).
    pub attempts: usize,
    /// Servo dead band of the true arm, radians (uniform ±).
    pub deadband_rad: f64,
    /// Inner and outer radius of the set places around the base, metres.
    pub radius_m: (f64, f64),
    /// Half-angle of the sector of set places, radians.
    pub half_angle_rad: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for GraspConfig {
    fn default() -> Self {
        GraspConfig {
            attempts: 100,
            deadband_rad: 0.4f64.to_radians(),
            radius_m: (0.14, 0.24),
            half_angle_rad: 60f64.to_radians(),
            seed: 7,
        }
    }
}

/// The result for one arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspOutcome {
    /// Arm number (1-based).
    pub arm: usize,
    /// Attempts made.
    pub attempts: usize,
    /// Successes with the nominal model.
    pub nominal_successes: usize,
    /// Successes with the calibrated model.
    pub calibrated_successes: usize,
    /// Attempts where the camera did not find the cube (failed for both models).
    #[serde(default)]
    pub cube_not_seen: usize,
    /// Mean horizontal error of the camera's cube position, mm (attempts where it was seen).
    #[serde(default)]
    pub cube_error_mm: f64,
    /// Mean distance of the gripper centre from the cube centre with the nominal model, mm.
    pub nominal_mean_miss_mm: f64,
    /// Same with the calibrated model, mm.
    pub calibrated_mean_miss_mm: f64,
}

/// What `grasp.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspTable {
    /// One entry per arm.
    pub arms: Vec<GraspOutcome>,
}

/// The set places: a deterministic spread over the sector, each reachable pointing down by the nominal model.
fn places(
    nominal: &Kinematics,
    cfg: &GraspConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Point3<f64>>, PipelineError> {
    let mut out = Vec::with_capacity(cfg.attempts);
    let mut tries = 0;
    while out.len() < cfg.attempts && tries < 100 * cfg.attempts.max(1) {
        tries += 1;
        let r = rng.random_range(cfg.radius_m.0..=cfg.radius_m.1);
        let a = rng.random_range(-cfg.half_angle_rad..=cfg.half_angle_rad);
        let c = Point3::new(r * a.cos(), r * a.sin(), CUBE_SIZE_M / 2.0);
        if plan(nominal, &c)?.is_some() {
            out.push(c);
        }
    }
    Ok(out)
}

pub(crate) fn plan(
    k: &Kinematics,
    target: &Point3<f64>,
) -> Result<Option<Vec<f64>>, PipelineError> {
    let seed: Vec<f64> = k
        .model()
        .joint_limits()
        .iter()
        .map(|(lo, hi)| 0.5 * (lo + hi))
        .collect();
    plan_from(k, target, &seed)
}

/// Plans a top grasp starting the IK from `seed` (the calibrated plan starts from the nominal one, as a
/// controller refining its nominal plan would).
pub(crate) fn plan_from(
    k: &Kinematics,
    target: &Point3<f64>,
    seed: &[f64],
) -> Result<Option<Vec<f64>>, PipelineError> {
    let t = IkTarget::PositionApproach {
        position: *target,
        approach: -Vector3::z(),
    };
    let opts = IkOptions {
        position_tolerance_m: GRASP_POSITION_TOLERANCE_M,
        angle_tolerance_rad: GRASP_APPROACH_TOLERANCE_RAD,
        ..IkOptions::default()
    };
    let sol = solve_ik(k, &t, seed, &opts)?;
    Ok(if sol.converged() { Some(sol.q) } else { None })
}

/// Runs the experiment for one arm with the camera noise model: the same places and noise for both
/// models (see [`grasp_trials_with`]).
pub fn grasp_trials(
    nominal: &Model,
    calibrated: &Model,
    truth: &Model,
    arm: usize,
    cfg: &GraspConfig,
) -> Result<GraspOutcome, PipelineError> {
    grasp_trials_with(
        nominal,
        calibrated,
        truth,
        arm,
        cfg,
        &CubeSensing::NoiseModel,
    )
}

/// Runs the experiment for one arm, the cube found by `sensing`: the same places, cube sightings
/// and dead-band errors for both models. A cube the camera does not find fails both.
pub fn grasp_trials_with(
    nominal: &Model,
    calibrated: &Model,
    truth: &Model,
    arm: usize,
    cfg: &GraspConfig,
    sensing: &CubeSensing<'_>,
) -> Result<GraspOutcome, PipelineError> {
    let kn = Kinematics::new(nominal)?;
    let kc = Kinematics::new(calibrated)?;
    let kt = Kinematics::new(truth)?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(arm as u64));
    let spots = places(&kn, cfg, &mut rng)?;
    let mut succ = [0usize; 2];
    let mut miss = [0.0f64; 2];
    let (mut not_seen, mut cube_err, mut seen_n) = (0usize, 0.0f64, 0usize);
    for (k, cube) in spots.iter().enumerate() {
        let yaw = rng.random_range(0.0..std::f64::consts::FRAC_PI_2);
        let frame_seed = cfg
            .seed
            .wrapping_mul(7919)
            .wrapping_add((arm * 1000 + k) as u64);
        let deadband: Vec<f64> = (0..kt.n_joints())
            .map(|_| rng.random_range(-cfg.deadband_rad..=cfg.deadband_rad))
            .collect();
        let seen = match sense_cube(sensing, &kt, cube, yaw, frame_seed, &mut rng)? {
            Ok(p) => Point3::new(p.x, p.y, cube.z),
            Err(_) => {
                not_seen += 1;
                for m in &mut miss {
                    *m += 1000.0 * CUBE_SIZE_M;
                }
                continue;
            }
        };
        cube_err += (seen - cube).xy().norm() * 1000.0;
        seen_n += 1;
        let nominal_plan = plan(&kn, &seen)?;
        for (m, k) in [&kn, &kc].into_iter().enumerate() {
            let planned = match (m, &nominal_plan) {
                (0, p) => p.clone(),
                (_, Some(seed)) => plan_from(k, &seen, seed)?,
                (_, None) => plan(k, &seen)?,
            };
            let Some(q) = planned else {
                miss[m] += 1000.0 * CUBE_SIZE_M;
                continue;
            };
            let reached: Vec<f64> = q.iter().zip(&deadband).map(|(a, b)| a + b).collect();
            let g = kt.tool_position(&reached)?;
            let d = g - cube;
            miss[m] += d.norm() * 1000.0;
            if d.xy().norm() <= GRIPPER_LATERAL_TOLERANCE_M
                && d.z.abs() <= GRIPPER_VERTICAL_TOLERANCE_M
            {
                succ[m] += 1;
            }
        }
    }
    let n = spots.len().max(1) as f64;
    Ok(GraspOutcome {
        arm,
        attempts: spots.len(),
        nominal_successes: succ[0],
        calibrated_successes: succ[1],
        cube_not_seen: not_seen,
        cube_error_mm: cube_err / seen_n.max(1) as f64,
        nominal_mean_miss_mm: miss[0] / n,
        calibrated_mean_miss_mm: miss[1] / n,
    })
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// The seed's Table 2 as text (a miss distance that is not known, on a real rig, is shown as –).
pub fn table2(t: &GraspTable) -> String {
    let mut s = format!(
        "{:<6} {:>14} {:>14} {:>18} {:>18}\n",
        "arm", "uncalibrated", "calibrated", "miss nominal mm", "miss calibrated mm"
    );
    let mm = |v: f64| {
        if v.is_finite() {
            format!("{v:.2}")
        } else {
            "–".into()
        }
    };
    for a in &t.arms {
        s.push_str(&format!(
            "{:<6} {:>10}/{:<3} {:>10}/{:<3} {:>18} {:>18}\n",
            a.arm,
            a.nominal_successes,
            a.attempts,
            a.calibrated_successes,
            a.attempts,
            mm(a.nominal_mean_miss_mm),
            mm(a.calibrated_mean_miss_mm)
        ));
    }
    s
}
