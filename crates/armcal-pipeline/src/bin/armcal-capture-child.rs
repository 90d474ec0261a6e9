//! Test helper: resumes the capture session in a folder on the simulated rig and runs it to the end.
//! The SIGKILL test of `tests/capture.rs` starts it and kills it at random moments.
//!
//! Usage: `armcal-capture-child <session-dir> <robot-seed> <run-seed> <frame-delay-ms>`

use std::path::PathBuf;
use std::time::Duration;

use armcal_pipeline::capture::{
    CaptureConfig, SimCameraConfig, SimSetupConfig, run_capture, sim_setup,
};
use armcal_pipeline::plan::PlanConfig;
use armcal_pipeline::session::Session;
use armcal_sim::rig::RigConfig;
use armcal_sim::{NoiseModel, Tolerances, Workspace};

/// Probability that a simulated frame is rejected: enough that every run sees some rejections.
const REJECT_PROBABILITY: f64 = 0.1;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        return Err(
            "usage: armcal-capture-child <session-dir> <robot-seed> <run-seed> <frame-delay-ms>"
                .into(),
        );
    }
    let dir = PathBuf::from(&args[1]);
    let robot_seed: u64 = args[2].parse()?;
    let run_seed: u64 = args[3].parse()?;
    let frame_delay = Duration::from_millis(args[4].parse()?);
    let nominal = armcal_kinematics::builtin("manus")?;
    let noise = NoiseModel::default();
    let view = PlanConfig::from_sim(&noise, &Workspace::default()).view;
    let start = vec![0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let cfg = SimSetupConfig {
        robot_seed,
        tolerances: Tolerances::default(),
        rig: RigConfig {
            seed: run_seed,
            ..RigConfig::default()
        },
        camera: SimCameraConfig {
            noise,
            view,
            reject_probability: REJECT_PROBABILITY,
            frame_delay,
            seed: run_seed + 1,
        },
        start: start.clone(),
    };
    let mut setup = sim_setup(&nominal, &cfg)?;
    let (mut session, report) = Session::resume(&dir)?;
    let ccfg = CaptureConfig {
        retreat: Some(start),
        ..CaptureConfig::default()
    };
    let summary = run_capture(
        &mut setup.arm,
        &mut *setup.measure,
        &mut session,
        &ccfg,
        &setup.stop,
        &mut |_| {},
    )?;
    println!(
        "resumed with {} records ({} bytes cut); now {} accepted, {} rejected, {} remaining",
        report.records,
        report.truncated_bytes,
        summary.accepted,
        summary.rejected,
        summary.remaining
    );
    Ok(())
}
