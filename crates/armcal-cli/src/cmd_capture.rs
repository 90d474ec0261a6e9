//! `armcal plan`, `armcal capture` and `armcal report`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use armcal_kinematics::Model;

use crate::load_model;
use armcal_pipeline::capture::{CaptureEnd, capture_session, open_session};
use armcal_pipeline::plan::{
    Criterion, PlanConfig, candidates_on_bench, check_poses, plan_on_bench, poses_to_csv,
    write_plan,
};
use armcal_pipeline::rig::{Rig, RigOptions, RigSpec, SimRigSpec};
use armcal_sim::{Bench, Tolerances};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

/// The bench of `--bench`, else that of the rig file (its `bench`, with its `[vision]` files), else the
/// model's own built-in bench (the Manus bench for every arm without one).
pub fn bench_of(arg: Option<&str>, rig_file: Option<&Path>, model: &Model) -> Result<Bench> {
    Ok(match (arg, rig_file) {
        (Some(b), _) => Bench::load_named(b).with_context(|| format!("--bench {b}"))?,
        (None, Some(path)) => armcal_pipeline::rig_bench::bench_of_rig_file(path, model)
            .with_context(|| format!("the bench of --rig-file {}", path.display()))?,
        (None, None) => Bench::for_model(model),
    })
}

/// Arguments of `armcal plan`.
#[derive(Args)]
pub struct PlanArgs {
    /// Nominal model (built-in name or file)
    #[arg(long, default_value = "manus")]
    model: String,
    /// The bench (camera, board, pattern, noise): a built-in name (manus, so101, ur5) or a bench TOML
    /// file (see armcal_sim::bench); default: the --rig-file's, else the model's own, else the Manus bench
    #[arg(long)]
    bench: Option<String>,
    /// A rig file: plan on its bench (its `bench` or the model's, with its [vision] files)
    #[arg(long)]
    rig_file: Option<PathBuf>,
    /// Largest number of poses (the planner stops earlier when the predicted uncertainty stops improving)
    #[arg(long, default_value_t = 50, value_parser = crate::checks::count(1, crate::checks::MAX_POSES))]
    max_poses: usize,
    /// Random candidates to choose from
    #[arg(long, default_value_t = 2000, value_parser = crate::checks::count(1, crate::checks::MAX_CANDIDATES))]
    candidates: usize,
    /// Seed
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Skip the bench's visibility check (all spheres in the image, none hidden by the arm)
    #[arg(long)]
    no_render_check: bool,
    /// Take exactly --max-poses poses (no early stop when the predicted uncertainty stops improving)
    #[arg(long)]
    no_early_stop: bool,
    /// Selection criterion: d-optimal (largest information determinant; the default) or i-optimal
    /// (smallest mean predicted position variance over the candidate workspace, after a d-optimal warm-up,
    /// refined by exchanges; weighs positions only, so on few noisy poses it can leave the tool's
    /// orientation less well determined)
    #[arg(long, value_enum)]
    criterion: Option<CriterionArg>,
    /// Also write the candidate pool (q1..qN CSV: joint states uniform over the plannable workspace, the
    /// same checks and seed) to this file, e.g. to draw random poses of the same workspace
    #[arg(long)]
    candidates_out: Option<PathBuf>,
    /// Output folder (plan.csv, plan.json)
    #[arg(long)]
    out: PathBuf,
}

/// `--criterion` of `armcal plan`.
#[derive(Clone, Copy, ValueEnum)]
pub enum CriterionArg {
    /// Smallest mean predicted position variance over the candidates
    IOptimal,
    /// Largest log det of the information matrix
    DOptimal,
}

/// Runs `armcal plan`.
pub fn plan(a: &PlanArgs) -> Result<()> {
    let nominal = load_model(&a.model).with_context(|| format!("--model {}", a.model))?;
    let bench = bench_of(a.bench.as_deref(), a.rig_file.as_deref(), &nominal)?;
    let mut cfg = PlanConfig::for_bench(&bench);
    cfg.max_poses = a.max_poses;
    cfg.n_candidates = a.candidates;
    cfg.seed = a.seed;
    if a.no_early_stop {
        cfg.min_relative_gain = 0.0;
        cfg.min_poses = a.max_poses;
    }
    if let Some(c) = a.criterion {
        cfg.criterion = match c {
            CriterionArg::IOptimal => Criterion::IOptimal,
            CriterionArg::DOptimal => Criterion::DOptimal,
        };
    }
    let check = (!a.no_render_check).then(Tolerances::default);
    if let Some(path) = &a.candidates_out {
        let pool = candidates_on_bench(&nominal, &bench, &cfg, check.as_ref())?;
        std::fs::write(path, poses_to_csv(&pool))
            .with_context(|| format!("writing {}", path.display()))?;
        say!("wrote {} candidates to {}", pool.len(), path.display());
    }
    let p = plan_on_bench(&nominal, &bench, &cfg, check.as_ref())?;
    let (csv, json) = write_plan(&a.out, &p)?;
    let s = &p.summary;
    say!(
        "{} poses from {} candidates ({:?}); predicted mean position std {:.3} mm; joint travel {:.1} rad (unordered {:.1})",
        s.n_poses,
        s.n_candidates,
        s.stop_reason,
        s.predicted_mean_position_std_mm,
        s.joint_travel_rad,
        s.unordered_joint_travel_rad
    );
    say!("wrote {} and {}", csv.display(), json.display());
    Ok(())
}

/// Which rig captures.
#[derive(Clone, Copy, ValueEnum)]
pub enum RigKind {
    /// The simulated arm and camera (true perturbed kinematics, dead band, settling, failed moves)
    Sim,
    /// A real arm and camera, described by --rig-file (servo bus, joint mapping, webcam, vision files)
    Real,
}

/// Arguments of `armcal capture`.
#[derive(Args)]
pub struct CaptureArgs {
    /// Rig
    #[arg(long, value_enum, default_value_t = RigKind::Sim)]
    rig: RigKind,
    /// The real rig's TOML file (bus, joints, camera, vision files, bench; see armcal_drivers::rig);
    /// with --rig sim, the simulated rig takes its bench
    #[arg(long, required_if_eq("rig", "real"))]
    rig_file: Option<PathBuf>,
    /// Nominal model (built-in name or file); the safety checks use it
    #[arg(long, default_value = "manus")]
    model: String,
    /// The simulated rig's bench: a built-in name (manus, so101, ur5) or a bench TOML file; default:
    /// the --rig-file's, else the model's own, else the Manus bench
    #[arg(long)]
    bench: Option<String>,
    /// Plan CSV (q1..qN), e.g. from `armcal plan`; required for a new session
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Session folder (session.jsonl, plan.csv, measurements.csv)
    #[arg(long)]
    session: PathBuf,
    /// Continue an interrupted session without repeating or losing anything
    #[arg(long)]
    resume: bool,
    /// Seed of the simulated true robot (and of its servos and camera noise)
    #[arg(long, default_value_t = 0)]
    robot_seed: u64,
    /// Measure with the camera noise model instead of rendering and detecting each frame (fast)
    #[arg(long)]
    no_render: bool,
    /// Keep every frame in <session>/frames (numbered in capture order; a resumed session
    /// continues the numbering): a webcam's MJPEG frame as the JPEG file it sent (so `detect`
    /// measures it with its chroma subsampling, as the capture did), any other as PNG; on the
    /// simulated rig also the camera.yaml, board.toml,
    /// pattern.toml (and bench.toml) that `armcal detect` needs to process them again
    #[arg(long, conflicts_with = "no_render")]
    save_frames: bool,
    /// Joint values written to measurements.csv: those the servos read back after settling (bus
    /// servos with encoders), or those commanded (servos that cannot report their position)
    #[arg(long, value_enum, default_value_t = JointSource::Read)]
    joints: JointSource,
    /// Approach every pose from below on every joint, from this many degrees below it (the classic way
    /// to cancel backlash: it becomes a constant joint offset); default: straight from the last pose,
    /// with each joint's approach direction recorded so that `calibrate` can fit the backlash
    #[arg(long, value_parser = crate::checks::positive(crate::checks::MAX_TOL_DEG))]
    one_side_deg: Option<f64>,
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
    let nominal = load_model(&a.model).with_context(|| format!("--model {}", a.model))?;
    let (mut session, resumed) = open_session(&a.session, a.plan.as_deref(), a.resume)?;
    let plan_file = match (&a.plan, a.resume) {
        (Some(p), false) => p.clone(),
        _ => a.session.join("plan.csv"),
    };
    check_poses(session.plan(), &nominal, &plan_file)?;
    if let Some(r) = resumed {
        say!(
            "resumed: {} records kept, {} torn bytes cut",
            r.records,
            r.truncated_bytes
        );
    }
    let spec = match (a.rig, &a.rig_file) {
        (RigKind::Real, Some(path)) => RigSpec::File(path.clone()),
        (RigKind::Real, None) => bail!("--rig real needs --rig-file <rig.toml>"),
        (RigKind::Sim, _) => RigSpec::Sim(Box::new(SimRigSpec {
            render: !a.no_render,
            ..SimRigSpec::new(
                &nominal,
                bench_of(a.bench.as_deref(), a.rig_file.as_deref(), &nominal)?,
                a.robot_seed,
            )
        })),
    };
    let options = RigOptions {
        save_frames: a.save_frames.then(|| a.session.join("frames")),
        ..RigOptions::capture(&nominal)
    };
    let mut rig = Rig::open(&spec, &options)?;
    crate::stop_on_ctrl_c(&rig.stop)?;
    let bar = ProgressBar::new(session.plan().len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let r = capture_session(
        &mut rig,
        &mut session,
        matches!(a.joints, JointSource::Read),
        a.save_frames,
        a.one_side_deg.map(f64::to_radians),
        &mut |p| {
            bar.set_position(p.done as u64);
            let eta = p
                .eta
                .map(|d| format!("{:.0} s left", d.as_secs_f64()))
                .unwrap_or_default();
            bar.set_message(format!(
                "{} accepted, {} rejected, {:.0}/min {eta}",
                p.accepted, p.rejected, p.rate_per_min
            ));
        },
    )?;
    bar.finish();
    let s = &r.summary;
    say!(
        "{:?}: {} accepted, {} rejected, {} remaining; {} measurements in {}",
        s.end,
        s.accepted,
        s.rejected,
        s.remaining,
        r.exported,
        r.measurements.display()
    );
    if s.recorded_now > 0 {
        say!(
            "{} poses in {:.1} min of {}: {:.1} measurements per minute",
            s.recorded_now,
            s.rig_time_s / 60.0,
            if s.simulated_time {
                "simulated rig time (moves at the rig's speed and acceleration limits, settling)"
            } else {
                "wall-clock time"
            },
            s.records_per_min()
        );
    }
    match a.one_side_deg {
        Some(deg) => say!(
            "approached {} of {} recorded poses from below on every joint ({deg}° below first): their \
             backlash is a constant joint offset, which the calibration fits",
            s.from_below,
            s.accepted + s.rejected
        ),
        None => say!(
            "each pose approached straight from the last one; measurements.csv records each joint's \
             approach direction (dir1..dirN), so `calibrate` can fit the backlash"
        ),
    }
    if matches!(s.end, CaptureEnd::Stopped) {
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
    say!("report: {}", html.display());
    Ok(())
}
