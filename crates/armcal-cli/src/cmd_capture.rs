//! `armcal plan`, `armcal capture` and `armcal report`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use armcal_kinematics::load_model;
use armcal_pipeline::capture::rendered::{RenderedBench, rendered_measurement};
use armcal_pipeline::capture::{
    CaptureConfig, CaptureEnd, SimCameraConfig, SimSetupConfig, run_capture, sim_setup,
};
use armcal_pipeline::plan::{PlanConfig, plan_poses, read_poses_csv, write_plan};
use armcal_pipeline::session::Session;
use armcal_sim::rig::RigConfig;
use armcal_sim::{NoiseModel, Tolerances, Workspace};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

/// Fraction of simulated frames in which the pattern is not found (blur, glare), as on a real bench.
const SIM_REJECT_PROBABILITY: f64 = 0.02;

/// Arguments of `armcal plan`.
#[derive(Args)]
pub struct PlanArgs {
    /// Nominal model (built-in name or file)
    #[arg(long, default_value = "manus")]
    model: String,
    /// Largest number of poses (the planner stops earlier when the predicted uncertainty stops improving)
    #[arg(long, default_value_t = 50)]
    max_poses: usize,
    /// Random candidates to choose from
    #[arg(long, default_value_t = 2000)]
    candidates: usize,
    /// Seed
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Skip the rendered bench's visibility check (all spheres in the image, none hidden by the arm)
    #[arg(long)]
    no_render_check: bool,
    /// Take exactly --max-poses poses (no early stop when the predicted uncertainty stops improving)
    #[arg(long)]
    no_early_stop: bool,
    /// Output folder (plan.csv, plan.json)
    #[arg(long)]
    out: PathBuf,
}

/// Runs `armcal plan`.
pub fn plan(a: &PlanArgs) -> Result<()> {
    let nominal = load_model(&a.model)?;
    let mut cfg = PlanConfig::from_sim(&NoiseModel::default(), &Workspace::default());
    cfg.max_poses = a.max_poses;
    cfg.n_candidates = a.candidates;
    cfg.seed = a.seed;
    if a.no_early_stop {
        cfg.min_relative_gain = 0.0;
        cfg.min_poses = a.max_poses;
    }
    let p = if a.no_render_check {
        plan_poses(&nominal, &cfg)?
    } else {
        let bench = RenderedBench::default_bench()?;
        let check = bench.visibility_check(
            &nominal,
            &Tolerances::default(),
            NoiseModel::default().joint_deadband_rad,
        )?;
        let visible = |q: &[f64]| bench.predicted_visible_with(&check, q).unwrap_or(false);
        armcal_pipeline::plan::plan_poses_with(&nominal, &cfg, &visible)?
    };
    let (csv, json) = write_plan(&a.out, &p)?;
    let s = &p.summary;
    println!(
        "{} poses from {} candidates ({:?}); predicted mean position std {:.3} mm; joint travel {:.1} rad (unordered {:.1})",
        s.n_poses,
        s.n_candidates,
        s.stop_reason,
        s.predicted_mean_position_std_mm,
        s.joint_travel_rad,
        s.unordered_joint_travel_rad
    );
    println!("wrote {} and {}", csv.display(), json.display());
    Ok(())
}

/// Which rig captures.
#[derive(Clone, Copy, ValueEnum)]
pub enum Rig {
    /// The simulated arm and camera (true perturbed kinematics, dead band, settling, failed moves)
    Sim,
    /// A real arm and camera, described by --rig-file (servo bus, joint mapping, webcam, vision files)
    Real,
}

/// Arguments of `armcal capture`.
#[derive(Args)]
pub struct CaptureArgs {
    /// Rig
    #[arg(long, value_enum, default_value_t = Rig::Sim)]
    rig: Rig,
    /// The real rig's TOML file (bus, joints, camera, vision files; see armcal_drivers::rig)
    #[arg(long, required_if_eq("rig", "real"))]
    rig_file: Option<PathBuf>,
    /// Nominal model (built-in name or file); the safety checks use it
    #[arg(long, default_value = "manus")]
    model: String,
    /// Plan CSV (q1..qN), e.g. from `armcal plan`; required for a new session
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Session folder (session.jsonl, plan.csv, measurements.csv)
    #[arg(long)]
    session: PathBuf,
    /// Continue an interrupted session without repeating or losing anything
    #[arg(long)]
    resume: bool,
    /// Seed of the simulated true robot
    #[arg(long, default_value_t = 0)]
    robot_seed: u64,
    /// Measure with the camera noise model instead of rendering and detecting each frame (fast)
    #[arg(long)]
    no_render: bool,
    /// Keep every rendered frame in <session>/frames (PNG, numbered in capture order; a resumed
    /// session continues the numbering), with the camera.yaml, board.toml and pattern.toml that
    /// `armcal detect` needs to process them again
    #[arg(long, conflicts_with = "no_render")]
    save_frames: bool,
    /// Joint values written to measurements.csv: those the servos read back after settling (bus
    /// servos with encoders), or those commanded (servos that cannot report their position)
    #[arg(long, value_enum, default_value_t = JointSource::Read)]
    joints: JointSource,
}

/// Which joint values go with each measurement.
#[derive(Clone, Copy, ValueEnum)]
enum JointSource {
    /// Read back from the servos after settling.
    Read,
    /// As commanded.
    Commanded,
}

/// Runs `armcal capture`.
pub fn capture(a: &CaptureArgs) -> Result<()> {
    let nominal = load_model(&a.model)?;
    let mut session = if a.resume {
        let (s, r) = Session::resume(&a.session)?;
        println!(
            "resumed: {} records kept, {} torn bytes cut",
            r.records, r.truncated_bytes
        );
        s
    } else {
        let plan = a
            .plan
            .as_ref()
            .context("--plan <plan.csv> is needed for a new session (or --resume)")?;
        Session::create(&a.session, &read_poses_csv(plan)?)?
    };
    match a.rig {
        Rig::Sim => capture_sim(a, &nominal, &mut session),
        Rig::Real => capture_real(a, &nominal, &mut session),
    }
}

/// `armcal capture --rig real`: the rig file's arm behind the safety layer, its camera through the
/// vision stage.
fn capture_real(
    a: &CaptureArgs,
    nominal: &armcal_kinematics::Model,
    session: &mut Session,
) -> Result<()> {
    use armcal_pipeline::capture::camera::{VisionSetup, camera_measurement, guarded_arm};
    let path = a
        .rig_file
        .as_ref()
        .context("--rig real needs --rig-file <rig.toml>")?;
    let rig = armcal_drivers::rig::RigFile::load(path)?;
    let vision = VisionSetup {
        camera: armcal_vision::intrinsics::load_intrinsics(&rig.vision.intrinsics, None)?,
        board: armcal_vision::board::BoardSpec::load(&rig.vision.board)?,
        pattern: armcal_vision::pattern::PatternSpec::load(&rig.vision.pattern)?,
    };
    let stop = armcal_hw::StopFlag::new();
    let mut arm = guarded_arm(nominal, rig.open_arm()?, rig.max_speed_rad_s, stop.clone())?;
    // Where the arm was found: the safe pose moves are routed through when a direct path is refused.
    let start = armcal_hw::Arm::read_joints(&mut arm)?;
    let save = a.save_frames.then(|| a.session.join("frames"));
    let mut measure = camera_measurement(rig.open_camera()?, vision, save)?;
    run_session(a, &mut arm, &mut measure, session, start, &stop)
}

/// `armcal capture --rig sim`.
fn capture_sim(
    a: &CaptureArgs,
    nominal: &armcal_kinematics::Model,
    session: &mut Session,
) -> Result<()> {
    let nominal = nominal.clone();
    let noise = NoiseModel::default();
    let start: Vec<f64> = nominal
        .joint_limits()
        .iter()
        .map(|(lo, hi)| (0.5 * (lo + hi)).clamp(*lo, *hi))
        .collect();
    let cfg = SimSetupConfig {
        robot_seed: a.robot_seed,
        tolerances: Tolerances::default(),
        rig: RigConfig::default(),
        camera: SimCameraConfig {
            noise,
            view: PlanConfig::from_sim(&noise, &Workspace::default()).view,
            reject_probability: SIM_REJECT_PROBABILITY,
            frame_delay: std::time::Duration::from_millis(0),
            seed: a.robot_seed.wrapping_add(1),
        },
        start: start.clone(),
    };
    let mut setup = sim_setup(&nominal, &cfg)?;
    let mut truth = setup.truth.clone();
    if !a.no_render {
        // The simulated webcam: each frame rendered (board, pattern, arm body) and measured by the vision stage.
        let bench = RenderedBench::default_bench()?;
        truth = bench.true_model_with_pattern_tool(&setup.truth);
        let save = if a.save_frames {
            bench.write_setup_files(&a.session)?;
            Some(a.session.join("frames"))
        } else {
            None
        };
        setup.measure = Box::new(rendered_measurement(
            bench,
            &truth,
            setup.probe.clone(),
            a.robot_seed.wrapping_mul(1_000_003),
            save,
        )?);
    }
    // The simulated rig's true kinematics, so that results can be checked against the truth.
    armcal_kinematics::save_model(&truth, &a.session.join("truth.toml"))?;
    run_session(
        a,
        &mut setup.arm,
        &mut *setup.measure,
        session,
        start,
        &setup.stop,
    )
}

/// Runs the plan of `session` with a progress bar, then writes measurements.csv.
fn run_session<A: armcal_hw::Arm>(
    a: &CaptureArgs,
    arm: &mut armcal_hw::Limited<A>,
    measure: &mut dyn FnMut(
        &[f64],
    ) -> Result<
        armcal_pipeline::capture::MeasureOutcome,
        armcal_pipeline::PipelineError,
    >,
    session: &mut Session,
    start: Vec<f64>,
    stop_flag: &armcal_hw::StopFlag,
) -> Result<()> {
    let stop = stop_flag.clone();
    ctrlc::set_handler(move || stop.request_stop()).context("installing the Ctrl-C handler")?;
    let total = session.plan().len() as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let ccfg = CaptureConfig {
        retreat: Some(start),
        ..CaptureConfig::default()
    };
    let summary = run_capture(arm, measure, session, &ccfg, stop_flag, &mut |p| {
        bar.set_position(p.done as u64);
        let eta = p
            .eta
            .map(|d| format!("{:.0} s left", d.as_secs_f64()))
            .unwrap_or_default();
        bar.set_message(format!(
            "{} accepted, {} rejected, {:.0}/min {eta}",
            p.accepted, p.rejected, p.rate_per_min
        ));
    })?;
    bar.finish();
    let out = a.session.join("measurements.csv");
    let n = session.export_dataset(&out, matches!(a.joints, JointSource::Read))?;
    println!(
        "{:?}: {} accepted, {} rejected, {} remaining; {} measurements in {}",
        summary.end,
        summary.accepted,
        summary.rejected,
        summary.remaining,
        n,
        out.display()
    );
    if matches!(summary.end, CaptureEnd::Stopped) {
        bail!("stopped before the plan was finished: run again with --resume");
    }
    Ok(())
}

/// Arguments of `armcal report`.
#[derive(Args)]
pub struct ReportArgs {
    /// Folder with report.json (or subfolders with one each), optional residuals.json and grasp.json
    dir: PathBuf,
}

/// Runs `armcal report`.
pub fn report(a: &ReportArgs) -> Result<()> {
    let html = armcal_pipeline::report::write_report(&a.dir)?;
    println!("report: {}", html.display());
    Ok(())
}
