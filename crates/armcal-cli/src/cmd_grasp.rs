//! `armcal grasp`: the seed's grasping experiment (Table 2) with a nominal and a calibrated model.

use std::path::PathBuf;

use crate::load_model;
use anyhow::{Context, Result, bail};
use armcal_pipeline::grasp::{
    Attempt, GraspConfig, Verdict, grasp_experiment, park_pose_on, table2,
};
use armcal_pipeline::rig::{Rig, RigOptions, RigSpec, SimRigSpec, SimTruthSource};
use clap::Args;

use crate::cmd_capture::{RigKind, bench_of};

/// Arguments of `armcal grasp`.
#[derive(Args)]
pub struct GraspArgs {
    /// Rig
    #[arg(long, value_enum, default_value_t = RigKind::Sim)]
    rig: RigKind,
    /// Nominal model (built-in name or file)
    #[arg(long, default_value = "manus")]
    model: String,
    /// The bench (the simulated rig's world; for every rig the cube places and the gripper's axis): a
    /// built-in name (manus, so101, ur5) or a bench TOML file; default: the --rig-file's, else the
    /// model's own, else the Manus bench
    #[arg(long)]
    bench: Option<String>,
    /// Calibrated model (e.g. <calibrate --out>/model.toml)
    #[arg(long)]
    calibrated: PathBuf,
    /// The simulated arm's true model, which decides success (e.g. <capture --session>/truth.toml)
    #[arg(long, required_if_eq("rig", "sim"))]
    truth: Option<PathBuf>,
    /// The real rig's TOML file, with a [gripper] (see `armcal capture --rig real`); with --rig sim,
    /// the simulated rig takes its bench
    #[arg(long, required_if_eq("rig", "real"))]
    rig_file: Option<PathBuf>,
    /// Real rig: do not wait for Enter before each placement (the cube stays where it is)
    #[arg(long)]
    no_prompt: bool,
    /// Keep every camera frame in this folder (frameNNNNNN.jpg as a webcam sent it, else .png, in
    /// the order grabbed), with the
    /// simulated bench's files `armcal detect` needs
    #[arg(long)]
    save_frames: Option<PathBuf>,
    /// Cube placements, each tried by both models (sim: set places on the table)
    #[arg(long, default_value_t = 100, value_parser = crate::checks::count(1, crate::checks::MAX_ATTEMPTS))]
    attempts: usize,
    /// Seed of the places, the servos and the frames
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Find the cube with the camera noise model instead of rendering and segmenting each frame
    #[arg(long)]
    no_render: bool,
    /// Write grasp.json (for `armcal report`) into this folder
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print every attempt (always printed on a real rig)
    #[arg(long)]
    verbose: bool,
}

/// Runs `armcal grasp`.
pub fn grasp(a: &GraspArgs) -> Result<()> {
    let nominal = load_model(&a.model).with_context(|| format!("--model {}", a.model))?;
    let calibrated = load_model(&a.calibrated.display().to_string())
        .with_context(|| format!("--calibrated {}", a.calibrated.display()))?;
    if calibrated.n_joints() != nominal.n_joints() {
        bail!(
            "--calibrated {} has {} joints, the nominal model --model {} has {}",
            a.calibrated.display(),
            calibrated.n_joints(),
            a.model,
            nominal.n_joints()
        );
    }
    let bench = bench_of(a.bench.as_deref(), a.rig_file.as_deref(), &nominal)?;
    let spec = match (a.rig, &a.rig_file, &a.truth) {
        (RigKind::Real, Some(path), _) => RigSpec::File(path.clone()),
        (RigKind::Real, None, _) => bail!("--rig real needs --rig-file <rig.toml>"),
        (RigKind::Sim, _, None) => bail!("--rig sim needs --truth <truth.toml>"),
        (RigKind::Sim, _, Some(truth)) => RigSpec::Sim(Box::new(SimRigSpec {
            truth: SimTruthSource::Model(load_model(&truth.display().to_string())?),
            // The simulated arm waits turned away from the places.
            start: Some(park_pose_on(&bench, &nominal)),
            render: !a.no_render,
            ..SimRigSpec::new(&nominal, bench.clone(), a.seed)
        })),
    };
    let options = RigOptions {
        save_frames: a.save_frames.clone(),
        ..RigOptions::grasp(&calibrated)
    };
    let mut rig = Rig::open(&spec, &options)?;
    crate::stop_on_ctrl_c(&rig.stop)?;
    let prompt = matches!(a.rig, RigKind::Real) && !a.no_prompt;
    let mut before = |k: usize| {
        if !prompt {
            return true;
        }
        say!(
            "placement {}: put the cube on the table and press Enter (q + Enter to finish)",
            k + 1
        );
        let mut line = String::new();
        std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) && line.trim() != "q"
    };
    let real = matches!(a.rig, RigKind::Real);
    // Verdicts per model: grasped, missed, no plan, cube not seen, refused.
    let mut counts = [[0usize; 5]; 2];
    let mut each = |t: &Attempt| {
        let k = match &t.verdict {
            Verdict::Grasped => 0,
            Verdict::Missed => 1,
            Verdict::NoPlan => 2,
            Verdict::CubeNotSeen(_) => 3,
            Verdict::Refused(_) => 4,
        };
        counts[t.model.min(1)][k] += 1;
        if !real && !a.verbose {
            return;
        }
        let what = match &t.verdict {
            Verdict::Grasped => "grasped".to_string(),
            Verdict::Missed => "missed".to_string(),
            Verdict::NoPlan => "no top grasp for this place".to_string(),
            Verdict::CubeNotSeen(r) => format!("cube not seen ({r})"),
            Verdict::Refused(r) => format!("not tried: {r}"),
        };
        let at = t.cube_in_base.map_or_else(String::new, |c| {
            format!(" at ({:.1}, {:.1}) mm", c.x * 1e3, c.y * 1e3)
        });
        let model = if t.model == 0 {
            "nominal"
        } else {
            "calibrated"
        };
        say!("  placement {} {model} model{at}: {what}", t.placement + 1);
    };
    let cfg = GraspConfig {
        attempts: a.attempts,
        seed: a.seed,
        ..GraspConfig::for_bench(&bench)
    };
    let table = grasp_experiment(
        &mut rig,
        &nominal,
        &calibrated,
        &cfg,
        a.save_frames.as_deref(),
        a.out.as_deref(),
        &mut before,
        &mut each,
    )?;
    for (m, c) in counts.iter().enumerate() {
        say!(
            "{} model: {} grasped, {} missed, {} without a top grasp, {} cube not seen, {} refused by the safety layer",
            if m == 0 { "nominal" } else { "calibrated" },
            c[0],
            c[1],
            c[2],
            c[3],
            c[4]
        );
    }
    say!("Table 2 analogue (successful grasps of a 20 mm cube, nominal vs calibrated model):");
    say_raw!("{}", table2(&table));
    for o in &table.arms {
        say!(
            "cube not found in {} of {} placements{}",
            o.cube_not_seen,
            o.attempts,
            o.cube_error_mm
                .map_or_else(String::new, |e| format!("; mean position error {e:.2} mm"))
        );
    }
    if let Some(dir) = &a.out {
        say!(
            "wrote {}",
            dir.join(armcal_pipeline::grasp::GRASP_JSON).display()
        );
    }
    Ok(())
}
