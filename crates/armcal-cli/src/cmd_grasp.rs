//! `armcal grasp`: the seed's grasping experiment (Table 2) with a nominal and a calibrated model.

use std::path::PathBuf;

use anyhow::{Context, Result};
use armcal_kinematics::{Model, load_model};
use armcal_pipeline::capture::rendered::RenderedBench;
use armcal_pipeline::grasp::{
    CubeSensing, GraspConfig, GraspOutcome, GraspTable, grasp_trials_with, park_pose, table2,
};
use clap::Args;

use crate::cmd_capture::Rig;

/// Clearance of the arm's body (joints and gripper centre, by the calibrated model) above the table
/// while grasping, metres: the 20 mm cube's centre is 10 mm up.
const GRASP_BODY_MARGIN_M: f64 = 0.005;

/// Arguments of `armcal grasp`.
#[derive(Args)]
pub struct GraspArgs {
    /// Rig
    #[arg(long, value_enum, default_value_t = Rig::Sim)]
    rig: Rig,
    /// Nominal model (built-in name or file)
    #[arg(long, default_value = "manus")]
    model: String,
    /// Calibrated model (e.g. <calibrate --out>/model.toml)
    #[arg(long)]
    calibrated: PathBuf,
    /// The simulated arm's true model, which decides success (e.g. <capture --session>/truth.toml)
    #[arg(long, required_if_eq("rig", "sim"))]
    truth: Option<PathBuf>,
    /// The real rig's TOML file, with a [gripper] (see `armcal capture --rig real`)
    #[arg(long, required_if_eq("rig", "real"))]
    rig_file: Option<PathBuf>,
    /// Real rig: do not wait for Enter before each placement (the cube stays where it is)
    #[arg(long)]
    no_prompt: bool,
    /// Simulated rig: keep the rendered cube frames in this folder
    #[arg(long)]
    save_frames: Option<PathBuf>,
    /// Attempts (sim: set places on the table; real: cube placements, each tried by both models)
    #[arg(long, default_value_t = 100)]
    attempts: usize,
    /// Seed of the places, the dead-band errors and the frames
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Find the cube with the camera noise model instead of rendering and segmenting each frame
    #[arg(long)]
    no_render: bool,
    /// Write grasp.json (for `armcal report`) into this folder
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `armcal grasp`.
pub fn grasp(a: &GraspArgs) -> Result<()> {
    let nominal = load_model(&a.model)?;
    let calibrated = load_model(&a.calibrated.display().to_string())?;
    let outcome = match a.rig {
        Rig::Sim => grasp_sim(a, &nominal, &calibrated)?,
        Rig::Real => grasp_real(a, &nominal, &calibrated)?,
    };
    let table = GraspTable {
        arms: vec![outcome.clone()],
    };
    println!("Table 2 analogue (successful grasps of a 20 mm cube, nominal vs calibrated model):");
    print!("{}", table2(&table));
    println!(
        "cube not found in {} of {} placements{}",
        outcome.cube_not_seen,
        outcome.attempts,
        if outcome.cube_error_mm.is_finite() {
            format!("; mean position error {:.2} mm", outcome.cube_error_mm)
        } else {
            String::new()
        }
    );
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join("grasp.json");
        std::fs::write(&path, serde_json::to_string_pretty(&table)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn grasp_sim(a: &GraspArgs, nominal: &Model, calibrated: &Model) -> Result<GraspOutcome> {
    let truth_path = a
        .truth
        .as_ref()
        .context("--rig sim needs --truth <truth.toml>")?;
    let truth = load_model(&truth_path.display().to_string())?;
    let cfg = GraspConfig {
        attempts: a.attempts,
        seed: a.seed,
        ..GraspConfig::default()
    };
    let bench;
    let sensing = if a.no_render {
        CubeSensing::NoiseModel
    } else {
        bench = RenderedBench::default_bench()?;
        if let Some(dir) = &a.save_frames {
            bench.write_setup_files(dir)?;
        }
        CubeSensing::Rendered {
            bench: &bench,
            park_q: park_pose(nominal),
            save_dir: a.save_frames.clone(),
        }
    };
    Ok(grasp_trials_with(
        nominal, calibrated, &truth, 1, &cfg, &sensing,
    )?)
}

fn grasp_real(a: &GraspArgs, nominal: &Model, calibrated: &Model) -> Result<GraspOutcome> {
    use armcal_pipeline::capture::camera::{VisionSetup, guarded_arm_with_margin};
    use armcal_pipeline::grasp::real::{Attempt, RealGraspConfig, Verdict, run_real_grasp};
    let path = a
        .rig_file
        .as_ref()
        .context("--rig real needs --rig-file <rig.toml>")?;
    let rig = armcal_drivers::rig::RigFile::load(path)?;
    if rig.gripper.is_none() {
        anyhow::bail!(
            "{}: grasping needs a [gripper] servo in the rig file",
            path.display()
        );
    }
    let vision = VisionSetup {
        camera: armcal_vision::intrinsics::load_intrinsics(&rig.vision.intrinsics, None)?,
        board: armcal_vision::board::BoardSpec::load(&rig.vision.board)?,
        pattern: armcal_vision::pattern::PatternSpec::load(&rig.vision.pattern)?,
    };
    let stop = armcal_hw::StopFlag::new();
    let handler_stop = stop.clone();
    ctrlc::set_handler(move || handler_stop.request_stop())
        .context("installing the Ctrl-C handler")?;
    // The gripper must come down to the cube: the calibrated model keeps the body
    // GRASP_BODY_MARGIN_M above the table.
    let mut arm = guarded_arm_with_margin(
        calibrated,
        rig.open_arm()?,
        rig.max_speed_rad_s,
        stop,
        GRASP_BODY_MARGIN_M,
    )?;
    let mut camera = rig.open_camera()?;
    // The arm parks where it was found: leave it out of the camera's view of the table.
    let park = armcal_hw::Arm::read_joints(&mut arm)?;
    let no_prompt = a.no_prompt;
    let mut before = |k: usize| {
        if no_prompt {
            return true;
        }
        println!(
            "placement {}: put the cube on the table and press Enter (q + Enter to finish)",
            k + 1
        );
        let mut line = String::new();
        std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) && line.trim() != "q"
    };
    let mut each = |t: &Attempt| {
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
        println!(
            "  placement {} {} model{at}: {what}",
            t.placement + 1,
            if t.model == 0 {
                "nominal"
            } else {
                "calibrated"
            }
        );
    };
    Ok(run_real_grasp(
        &mut arm,
        &mut *camera,
        &vision,
        nominal,
        calibrated,
        a.attempts,
        &park,
        &RealGraspConfig::default(),
        &mut before,
        &mut each,
    )?)
}
