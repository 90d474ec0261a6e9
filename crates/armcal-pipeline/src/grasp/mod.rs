//! The grasping experiment (the seed's Table 2), one loop for every rig: the cube lies on the table
//! (a simulated rig's experimenter puts it at set places; on a real rig the user does), the camera
//! finds it (board → W, the cube's colour on the table plane through W), and each model in turn plans
//! a top grasp by inverse kinematics, opens the gripper above the cube, descends, closes, lifts and
//! parks; the camera then looks again: a cube no longer at its place was picked up. The cube is put
//! back where it was taken for the next model. Safety refusals are verdicts, not errors.
//!
//! On a simulated rig the true arm decides (its gripper catches the cube only if its true centre is
//! within the gripper's tolerances, see [`armcal_sim::world`]), and the truth adds what a real rig
//! cannot know: the camera's cube error and how far each grasp missed. The seed's cube was black; the
//! rendered cube is blue, since black would merge with the board's black squares in a colour
//! segmentation.

use std::time::Duration;

use armcal_hw::{Arm, Grip, Gripper, Limited};
use armcal_kinematics::{Kinematics, Model};
use armcal_sim::{Bench, GripperAxis};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::capture::{CaptureConfig, RejectReason, Settle, move_with_retries};
use crate::error::PipelineError;
use crate::rig::Rig;

mod plan;

use plan::{
    PLAN_LIMIT_SLACK_RAD, for_the_approach, inside_limits, middle_of_limits, places, plan,
    plan_near,
};

/// Edge of the seed's cube, metres.
pub const CUBE_SIZE_M: f64 = 0.020;
/// A 5-DOF arm cannot point exactly down everywhere once its geometry is calibrated (its axes are not
/// exactly coplanar); a top grasp tolerates this much tilt of the approach.
pub const GRASP_APPROACH_TOLERANCE_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;
/// The planned gripper centre must match the target to this, metres (the IK trades a few µm of position
/// for the tilt it cannot remove; 0.1 mm is far below the gripper's tolerance).
pub const GRASP_POSITION_TOLERANCE_M: f64 = 1e-4;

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

/// The park pose keeps this far inside every joint limit, radians (the safety layer refuses targets
/// within its 3° margin of a limit).
const PARK_LIMIT_MARGIN_RAD: f64 = 0.1;

/// Where the arm waits while the camera looks for the cube: turned away from the places (the first
/// joint half a turn from the middle of its range, or as far as it goes), upper arm up, the rest
/// in the middle of their ranges; all inside the safety layer's limits.
pub fn park_pose(model: &Model) -> Vec<f64> {
    model
        .joint_limits()
        .iter()
        .enumerate()
        .map(|(j, &(lo, hi))| {
            let mid = 0.5 * (lo + hi);
            let (a, b) = (lo + PARK_LIMIT_MARGIN_RAD, hi - PARK_LIMIT_MARGIN_RAD);
            let want = match j {
                0 => mid + std::f64::consts::PI,
                1 => std::f64::consts::FRAC_PI_2,
                _ => mid,
            };
            if b > a { want.clamp(a, b) } else { mid }
        })
        .collect()
}

/// Where the arm waits on `bench`: the bench's `park_deg` if it has one (opening a rig checks that it
/// has one value per joint), else [`park_pose`].
pub fn park_pose_on(bench: &Bench, model: &Model) -> Vec<f64> {
    bench
        .grasp
        .park_rad
        .clone()
        .unwrap_or_else(|| park_pose(model))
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspConfig {
    /// Cube placements (the seed: 100), each tried by both models.
    pub attempts: usize,
    /// Inner and outer radius of a simulated rig's set places around the base, metres.
    pub radius_m: (f64, f64),
    /// Half-angle of the sector of set places, radians.
    pub half_angle_rad: f64,
    /// Seed of the set places and the cube's turn.
    pub seed: u64,
    /// Height of the approach point above the cube's centre, metres.
    pub approach_height_m: f64,
    /// A cube seen within this of where it was has not been picked up, metres.
    pub moved_threshold_m: f64,
    /// Joints within this of the target count as settled, radians.
    pub settle_tolerance_rad: f64,
    /// Longest wait for the arm to settle.
    pub settle_timeout: Duration,
    /// Time the gripper servo needs to open or close.
    pub grip_time: Duration,
    /// Tries of a move that fails with a device error.
    pub move_attempts: usize,
    /// The flange axis the gripper points along (a top grasp points it straight down).
    #[serde(default = "default_gripper_axis")]
    pub gripper_axis: GripperAxis,
}

fn default_gripper_axis() -> GripperAxis {
    GripperAxis::PlusZ
}

impl GraspConfig {
    /// The experiment on `bench`: its cube places and its gripper's axis (see
    /// [`armcal_sim::GraspSetup`]), the rest as [`GraspConfig::default`].
    pub fn for_bench(bench: &Bench) -> Self {
        Self {
            radius_m: bench.grasp.places_radius_m,
            half_angle_rad: bench.grasp.places_half_angle_rad,
            gripper_axis: bench.grasp.gripper_axis,
            ..Self::default()
        }
    }

    /// The world direction of the tool z axis in a top grasp.
    fn approach(&self) -> Vector3<f64> {
        Vector3::from(self.gripper_axis.flange_z_in_top_grasp())
    }
}

impl Default for GraspConfig {
    fn default() -> Self {
        GraspConfig {
            attempts: 100,
            radius_m: (0.14, 0.24),
            half_angle_rad: 60f64.to_radians(),
            seed: 7,
            approach_height_m: 0.05,
            moved_threshold_m: 0.01,
            settle_tolerance_rad: CaptureConfig::DEFAULT_SETTLE_TOLERANCE_RAD,
            settle_timeout: CaptureConfig::DEFAULT_SETTLE_TIMEOUT,
            grip_time: Duration::from_millis(800),
            move_attempts: CaptureConfig::DEFAULT_MOVE_ATTEMPTS,
            gripper_axis: GripperAxis::PlusZ,
        }
    }
}

/// The result for one arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspOutcome {
    /// Arm number (1-based).
    pub arm: usize,
    /// Cube placements tried (each by both models).
    pub attempts: usize,
    /// Successes with the nominal model.
    pub nominal_successes: usize,
    /// Successes with the calibrated model.
    pub calibrated_successes: usize,
    /// Placements where the camera did not find the cube for some attempt.
    #[serde(default)]
    pub cube_not_seen: usize,
    /// Mean horizontal error of the camera's cube position, mm (simulations only).
    #[serde(default)]
    pub cube_error_mm: Option<f64>,
    /// Mean distance of the true gripper centre from the cube centre at the grasp with the nominal
    /// model, mm (simulations only; a grasp not tried counts as the cube's size).
    #[serde(default)]
    pub nominal_mean_miss_mm: Option<f64>,
    /// Same with the calibrated model, mm.
    #[serde(default)]
    pub calibrated_mean_miss_mm: Option<f64>,
}

/// What `grasp.json` holds (written by `armcal grasp` and the demo, read by `armcal report`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspTable {
    /// One entry per arm.
    pub arms: Vec<GraspOutcome>,
}

/// The file name of a grasp table.
pub const GRASP_JSON: &str = "grasp.json";

impl GraspTable {
    /// Writes `<dir>/grasp.json`; returns its path.
    pub fn write(&self, dir: &std::path::Path) -> Result<std::path::PathBuf, PipelineError> {
        std::fs::create_dir_all(dir).map_err(crate::error::io_err(dir))?;
        let path = dir.join(GRASP_JSON);
        crate::report::write_json(&path, self)?;
        Ok(path)
    }
}

/// How one attempt ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// The cube left its place with the gripper.
    Grasped,
    /// The cube is still where it was.
    Missed,
    /// The model found no top grasp for the cube's place.
    NoPlan,
    /// The camera did not find the cube (or the board), and why.
    CubeNotSeen(String),
    /// The safety layer refused a move of the attempt, and why (the arm went back to park).
    Refused(String),
}

/// One attempt of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct Attempt {
    /// Placement number (0-based).
    pub placement: usize,
    /// 0 for the nominal model, 1 for the calibrated one.
    pub model: usize,
    /// Where the camera saw the cube, base frame.
    pub cube_in_base: Option<Point3<f64>>,
    /// The outcome.
    pub verdict: Verdict,
}

/// Moves to `q` and waits until settled; a refused direct path is tried again after turning the
/// first joint alone (settled there before going on). `Ok(Err(reason))` when the safety layer
/// refuses or the move keeps failing.
fn go<A: Arm>(
    arm: &mut Limited<A>,
    q: &[f64],
    cfg: &GraspConfig,
) -> Result<Result<(), String>, PipelineError> {
    let settle = Settle {
        tolerance_rad: cfg.settle_tolerance_rad,
        timeout: cfg.settle_timeout,
    };
    match move_with_retries(arm, q, cfg.move_attempts, None, settle)? {
        Ok(_) => {}
        Err(RejectReason::Refused { message }) => {
            let mut waypoint = arm.read_joints()?;
            if let (Some(w), Some(&q0)) = (waypoint.first_mut(), q.first()) {
                *w = q0;
            }
            for (k, target) in [&waypoint[..], q].into_iter().enumerate() {
                match move_with_retries(arm, target, cfg.move_attempts, None, settle)? {
                    Ok(_) if k == 0 => {
                        arm.wait_settled(target, cfg.settle_tolerance_rad, cfg.settle_timeout)?;
                    }
                    Ok(_) => {}
                    Err(e) => {
                        return Ok(Err(format!(
                            "refused by the safety layer: {message}; via a turn first: {e}"
                        )));
                    }
                }
            }
        }
        Err(other) => return Ok(Err(other.to_string())),
    }
    arm.wait_settled(q, cfg.settle_tolerance_rad, cfg.settle_timeout)?;
    Ok(Ok(()))
}

/// Approach points above the cube tried in turn, as fractions of the configured approach height (a
/// far place may not be reachable pointing down from the full height).
const APPROACH_FRACTIONS: [f64; 3] = [1.0, 0.6, 0.3];

/// One attempt with `model`: park, find the cube, grasp, lift, park, look, put the cube back. The
/// grasp is planned from the nominal model's plan, as a controller refining its nominal plan would.
fn grasp_attempt(
    rig: &mut Rig,
    model: &Kinematics,
    nominal: &Kinematics,
    park: &[f64],
    cfg: &GraspConfig,
) -> Result<(Option<Point3<f64>>, Verdict), PipelineError> {
    if let Err(r) = go(&mut rig.arm, park, cfg)? {
        return Ok((
            None,
            Verdict::Refused(format!("going to the park pose: {r}")),
        ));
    }
    let cube = match rig.sensor.locate_cube(&rig.vision)? {
        Ok(c) => c,
        Err(reason) => return Ok((None, Verdict::CubeNotSeen(reason))),
    };
    let middle = middle_of_limits(model);
    let nominal_plan = plan(nominal, &cube, cfg)?;
    let mut seeds: Vec<&[f64]> = nominal_plan.iter().map(Vec::as_slice).collect();
    seeds.push(&middle);
    let Some(q_grasp) = plan_near(model, &cube, &seeds, cfg)? else {
        return Ok((Some(cube), Verdict::NoPlan));
    };
    let mut q_above = None;
    for f in APPROACH_FRACTIONS {
        let above = cube + Vector3::z() * (cfg.approach_height_m * f);
        q_above = plan_near(model, &above, &[&q_grasp, &middle], cfg)?;
        if q_above.is_some() {
            break;
        }
    }
    let Some(q_above) = q_above else {
        return Ok((Some(cube), Verdict::NoPlan));
    };
    let q_grasp = for_the_approach(model, &cube, park, &q_above, q_grasp, cfg)?;
    for q in [&q_above, &q_grasp] {
        if let Err(e) = rig.arm.check_target(q) {
            return Ok((
                Some(cube),
                Verdict::Refused(format!("refused by the safety layer: {e}")),
            ));
        }
    }
    // Down and up; on a refused move, back to the park pose and report it.
    let moves = |rig: &mut Rig, qs: [&[f64]; 2]| -> Result<Result<(), String>, PipelineError> {
        for q in qs {
            let r = go(&mut rig.arm, q, cfg)?;
            if r.is_err() {
                let _ = go(&mut rig.arm, park, cfg)?;
                return Ok(r);
            }
        }
        Ok(Ok(()))
    };
    let grip = |rig: &mut Rig, g: Grip| -> Result<(), PipelineError> {
        rig.arm.grip(g)?;
        rig.pause(cfg.grip_time);
        Ok(())
    };
    grip(rig, Grip::Open)?;
    if let Err(r) = moves(rig, [&q_above, &q_grasp])? {
        return Ok((
            Some(cube),
            Verdict::Refused(format!("going down to the cube: {r}")),
        ));
    }
    grip(rig, Grip::Closed)?;
    if let Err(r) = moves(rig, [&q_above, park])? {
        return Ok((
            Some(cube),
            Verdict::Refused(format!("lifting the cube: {r}")),
        ));
    }
    let verdict = match rig.sensor.locate_cube(&rig.vision)? {
        Ok(now) if (now - cube).xy().norm() <= cfg.moved_threshold_m => Verdict::Missed,
        _ => Verdict::Grasped,
    };
    // Put it back where it was (or open over the place if it was missed) for the next attempt.
    if let Err(r) = moves(rig, [&q_above, &q_grasp])? {
        return Ok((
            Some(cube),
            Verdict::Refused(format!("putting the cube back: {r}")),
        ));
    }
    grip(rig, Grip::Open)?;
    if let Err(r) = moves(rig, [&q_above, park])? {
        return Ok((
            Some(cube),
            Verdict::Refused(format!("back to the park pose: {r}")),
        ));
    }
    Ok((Some(cube), verdict))
}

/// Runs the experiment on `rig` as arm number `arm`: up to `cfg.attempts` cube placements, each tried
/// by the nominal and then the calibrated model, the arm parked where the rig found it. On a simulated
/// rig the experimenter puts the cube at the set places (reachable pointing down by the nominal model,
/// turned at random about the vertical); `before` is then called before each placement (on a real rig,
/// to ask the user to put the cube down) and ends the experiment by returning `false`; `each` is told
/// every attempt.
pub fn run_grasp(
    rig: &mut Rig,
    nominal: &Model,
    calibrated: &Model,
    arm: usize,
    cfg: &GraspConfig,
    before: &mut dyn FnMut(usize) -> bool,
    each: &mut dyn FnMut(&Attempt),
) -> Result<GraspOutcome, PipelineError> {
    // Plan only what the safety layer allows: joints inside its margin from the limits.
    let margin = rig.arm.config().joint_margin_rad + PLAN_LIMIT_SLACK_RAD;
    let models = [
        Kinematics::new(&inside_limits(nominal, margin))?,
        Kinematics::new(&inside_limits(calibrated, margin))?,
    ];
    let park = rig.home.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(arm as u64));
    let spots = match &rig.truth {
        Some(_) => Some(places(&models, cfg, &mut rng)?),
        None => None,
    };
    let placements = spots.as_ref().map_or(cfg.attempts, Vec::len);
    let (mut succ, mut tried, mut not_seen) = ([0usize; 2], 0usize, 0usize);
    let (mut miss_mm, mut cube_err_mm, mut sightings) = ([0.0f64; 2], 0.0f64, 0usize);
    for placement in 0..placements {
        if let (Some(truth), Some(spots)) = (&rig.truth, &spots) {
            let yaw = rng.random_range(0.0..std::f64::consts::FRAC_PI_2);
            let half = 0.5 * CUBE_SIZE_M;
            truth.table.place_cube(armcal_sim::render::Cuboid {
                world_from_box: nalgebra::Isometry3::new(
                    spots[placement].coords,
                    Vector3::z() * yaw,
                ),
                half_extents_m: Vector3::new(half, half, half),
                albedo: CUBE_ALBEDO,
            });
        }
        if !before(placement) {
            break;
        }
        tried += 1;
        let mut seen = true;
        for (m, k) in models.iter().enumerate() {
            let true_cube = rig.truth.as_ref().and_then(|t| t.table.cube_on_table());
            let (cube_in_base, verdict) = grasp_attempt(rig, k, &models[0], &park, cfg)?;
            if let Some(truth) = &rig.truth {
                let grip = truth.table.take_grips().into_iter().next();
                miss_mm[m] += grip.map_or(1000.0 * CUBE_SIZE_M, |g| 1000.0 * g.offset_m.norm());
                if let (Some(seen_at), Some(at)) = (cube_in_base, true_cube) {
                    cube_err_mm += 1000.0 * (seen_at - at).xy().norm();
                    sightings += 1;
                }
            }
            if verdict == Verdict::Grasped {
                succ[m] += 1;
            }
            seen &= !matches!(verdict, Verdict::CubeNotSeen(_));
            each(&Attempt {
                placement,
                model: m,
                cube_in_base,
                verdict,
            });
        }
        not_seen += usize::from(!seen);
    }
    let sim = rig.truth.is_some();
    let per = |v: f64, n: usize| (sim && n > 0).then(|| v / n as f64);
    Ok(GraspOutcome {
        arm,
        attempts: tried,
        nominal_successes: succ[0],
        calibrated_successes: succ[1],
        cube_not_seen: not_seen,
        cube_error_mm: per(cube_err_mm, sightings),
        nominal_mean_miss_mm: per(miss_mm[0], tried),
        calibrated_mean_miss_mm: per(miss_mm[1], tried),
    })
}

/// The whole `grasp` command on an open rig: with `setup_files`, a simulated rig's bench files
/// (what `armcal detect` needs to process its frames again) are written there first; the experiment
/// runs as arm 1 ([`run_grasp`]); with `out`, the table is written as `<out>/grasp.json`.
pub fn grasp_experiment(
    rig: &mut Rig,
    nominal: &Model,
    calibrated: &Model,
    cfg: &GraspConfig,
    setup_files: Option<&std::path::Path>,
    out: Option<&std::path::Path>,
    before: &mut dyn FnMut(usize) -> bool,
    each: &mut dyn FnMut(&Attempt),
) -> Result<GraspTable, PipelineError> {
    if let (Some(dir), Some(truth)) = (setup_files, &rig.truth) {
        crate::atomic::write_bench_setup(&truth.bench, dir)?;
    }
    let outcome = run_grasp(rig, nominal, calibrated, 1, cfg, before, each)?;
    let table = GraspTable {
        arms: vec![outcome],
    };
    if let Some(dir) = out {
        table.write(dir)?;
    }
    Ok(table)
}

/// The seed's Table 2 as text (a miss distance that is not known, on a real rig, is shown as –).
pub fn table2(t: &GraspTable) -> String {
    let mut s = format!(
        "{:<6} {:>14} {:>14} {:>18} {:>18}\n",
        "arm", "uncalibrated", "calibrated", "miss nominal mm", "miss calibrated mm"
    );
    let mm = |v: Option<f64>| v.map_or_else(|| "–".into(), |v| format!("{v:.2}"));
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
