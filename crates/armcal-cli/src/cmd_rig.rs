//! `armcal rig`: rig files from what a user already has.

use std::path::PathBuf;

use anyhow::{Context, Result};
use armcal_drivers::export::lerobot::lerobot_from_json;
use armcal_drivers::rig::RigFile;
use armcal_drivers::rig::lerobot::{rig_from_lerobot, rig_to_toml};
use clap::{Args, Subcommand};

use crate::load_model;

/// Rig files.
#[derive(Subcommand)]
pub enum RigCommand {
    /// Start a rig file from a LeRobot calibration JSON (SO-100/SO-101): each joint's zero at the middle of
    /// its range and 4095/2π ticks a radian, as LeRobot's degree mode reads the servos, commands limited
    /// to range_min..range_max, the gripper from its range; the serial port, camera and vision files
    /// are placeholders to edit
    FromLerobot(FromLerobotArgs),
}

/// Arguments of `armcal rig from-lerobot`.
#[derive(Args)]
pub struct FromLerobotArgs {
    /// The LeRobot calibration JSON (e.g. ~/.cache/huggingface/lerobot/calibration/robots/so_follower/<id>.json)
    calibration: PathBuf,
    /// The model whose joints the motors are, by name (built-in name or file)
    #[arg(long, default_value = "so101")]
    model: String,
    /// The servo bus's serial port
    #[arg(long, default_value = "/dev/ttyACM0")]
    port: String,
    /// The rig file to write (an existing file is kept as <name>.bak)
    #[arg(long)]
    out: PathBuf,
}

/// Runs `armcal rig`.
pub fn rig(c: &RigCommand) -> Result<()> {
    match c {
        RigCommand::FromLerobot(a) => from_lerobot(a),
    }
}

fn from_lerobot(a: &FromLerobotArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.calibration)
        .with_context(|| format!("reading {}", a.calibration.display()))?;
    let cal = lerobot_from_json(&text, &a.calibration)?;
    let model = load_model(&a.model).with_context(|| format!("loading model {}", a.model))?;
    let joints: Vec<String> = model.joints().map(|j| j.name.clone()).collect();
    let rig = rig_from_lerobot(&cal, &joints, &a.port)
        .with_context(|| format!("{}", a.calibration.display()))?;
    let toml = format!(
        "# Started by `armcal rig from-lerobot` from {}: the servos must hold its homing offsets\n\
         # (LeRobot writes them when it connects with that file). Edit the port, the camera and the\n\
         # vision files; check the gripper's open_ticks/closed_ticks (range_max/range_min).\n{}",
        a.calibration.display(),
        rig_to_toml(&rig)?
    );
    if let Some(b) = armcal_pipeline::atomic::write_keeping_backup(&a.out, toml.as_bytes())? {
        say!("kept the earlier {} as {}", a.out.display(), b.display());
    }
    RigFile::load(&a.out).with_context(|| format!("reading back {}", a.out.display()))?;
    say!(
        "wrote {} ({} joints: {}{})",
        a.out.display(),
        joints.len(),
        joints.join(", "),
        if rig.gripper.is_some() {
            ", and the gripper"
        } else {
            ""
        }
    );
    Ok(())
}
