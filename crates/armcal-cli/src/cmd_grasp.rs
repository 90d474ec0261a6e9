//! `armcal grasp`: the seed's grasping experiment (Table 2) with a nominal and a calibrated model.

use std::path::PathBuf;

use anyhow::{Context, Result};
use armcal_kinematics::load_model;
use armcal_pipeline::capture::rendered::RenderedBench;
use armcal_pipeline::grasp::{
    CubeSensing, GraspConfig, GraspTable, grasp_trials_with, park_pose, table2,
};
use clap::Args;

use crate::cmd_capture::Rig;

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
    #[arg(long)]
    truth: PathBuf,
    /// Attempts (set places on the table)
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
    if let Rig::Real = a.rig {
        anyhow::bail!(
            "grasping on a real rig is not implemented yet (it needs the gripper servo in the rig file); \
             run it on the simulated rig, or drive the arm with `armcal ik` and the calibrated model"
        );
    }
    let nominal = load_model(&a.model)?;
    let calibrated = load_model(&a.calibrated.display().to_string())?;
    let truth = load_model(&a.truth.display().to_string())?;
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
        CubeSensing::Rendered {
            bench: &bench,
            park_q: park_pose(&nominal),
        }
    };
    let outcome = grasp_trials_with(&nominal, &calibrated, &truth, 1, &cfg, &sensing)?;
    let table = GraspTable {
        arms: vec![outcome.clone()],
    };
    println!("Table 2 analogue (successful grasps of a 20 mm cube, nominal vs calibrated model):");
    print!("{}", table2(&table));
    println!(
        "cube {}: not found in {} of {} frames; mean position error {:.2} mm",
        if a.no_render {
            "from the noise model"
        } else {
            "found in rendered frames"
        },
        outcome.cube_not_seen,
        outcome.attempts,
        outcome.cube_error_mm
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
