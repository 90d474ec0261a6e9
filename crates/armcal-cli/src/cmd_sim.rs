//! `armcal simulate`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use armcal_calib::evaluate;
use armcal_kinematics::{Kinematics, load_model};
use armcal_sim::{NoiseModel, SimConfig, Tolerances};
use clap::Args;

/// Arguments of `armcal simulate`.
#[derive(Args)]
pub struct SimulateArgs {
    /// Built-in model name or model file
    #[arg(long, default_value = "manus")]
    model: String,
    /// Number of simulated robots
    #[arg(long, default_value_t = 4)]
    robots: usize,
    /// Training and test measurements per robot
    #[arg(long, default_value_t = 500)]
    n: usize,
    /// Length tolerance, mm (uniform ±)
    #[arg(long, default_value_t = 2.0)]
    length_tol_mm: f64,
    /// Angle tolerance, degrees
    #[arg(long, default_value_t = 1.0)]
    angle_tol_deg: f64,
    /// Joint zero tolerance, degrees
    #[arg(long, default_value_t = 3.5)]
    joint_zero_tol_deg: f64,
    /// Joint gain tolerance, percent
    #[arg(long, default_value_t = 0.0)]
    gain_tol_percent: f64,
    /// Base placement tolerance in the world (board) frame, mm (0: the board defines the base, as in the seed)
    #[arg(long, default_value_t = 0.0)]
    base_tol_mm: f64,
    /// Base rotation tolerance, degrees
    #[arg(long, default_value_t = 0.0)]
    base_tol_deg: f64,
    /// Servo dead band, degrees (±)
    #[arg(long, default_value_t = 0.4)]
    deadband_deg: f64,
    /// Camera noise across the view ray, mm (σ)
    #[arg(long, default_value_t = 0.3)]
    sigma_across_mm: f64,
    /// Camera noise along the view ray, mm (σ)
    #[arg(long, default_value_t = 1.5)]
    sigma_along_mm: f64,
    /// Camera position in the world, mm: x,y,z
    #[arg(long, value_delimiter = ',')]
    camera_mm: Option<Vec<f64>>,
    /// Fraction of training measurements that are outliers (0..1)
    #[arg(long, default_value_t = 0.0)]
    outliers: f64,
    /// Random seed
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder
    #[arg(long, default_value = "sim")]
    out: PathBuf,
}

/// Runs `armcal simulate`.
pub fn simulate(a: &SimulateArgs) -> Result<()> {
    let nominal = load_model(&a.model).with_context(|| format!("loading model {}", a.model))?;
    let mut noise = NoiseModel {
        joint_deadband_rad: a.deadband_deg.to_radians(),
        sigma_across_m: a.sigma_across_mm / 1000.0,
        sigma_along_m: a.sigma_along_mm / 1000.0,
        outlier_fraction: a.outliers,
        ..NoiseModel::default()
    };
    if let Some(c) = &a.camera_mm {
        if c.len() != 3 {
            anyhow::bail!("--camera-mm takes x,y,z");
        }
        noise.camera_position = [c[0] / 1000.0, c[1] / 1000.0, c[2] / 1000.0];
    }
    let cfg = SimConfig {
        n_train: a.n,
        n_test: a.n,
        tolerances: Tolerances {
            length_m: a.length_tol_mm / 1000.0,
            angle_rad: a.angle_tol_deg.to_radians(),
            joint_zero_rad: a.joint_zero_tol_deg.to_radians(),
            gain: a.gain_tol_percent / 100.0,
            base_length_m: a.base_tol_mm / 1000.0,
            base_angle_rad: a.base_tol_deg.to_radians(),
        },
        noise,
        seed: a.seed,
        ..SimConfig::default()
    };
    let t0 = Instant::now();
    let robots = armcal_pipeline::simulate::simulate_to_dir(&nominal, &cfg, a.robots, &a.out)?;
    let secs = t0.elapsed().as_secs_f64();
    let k_nom = Kinematics::new(&nominal)?;
    println!(
        "{:<10} {:>22} {:>22}",
        "robot", "uncalibrated test mm", "noise floor test mm"
    );
    for r in &robots {
        let unc = evaluate(&k_nom, &r.robot.test)?;
        let floor = evaluate(&Kinematics::new(&r.robot.truth)?, &r.robot.test)?;
        println!(
            "{:<10} {:>12.2} ± {:<7.2} {:>12.2} ± {:<7.2}",
            r.dir.file_name().and_then(|s| s.to_str()).unwrap_or("?"),
            unc.mean_mm,
            unc.std_mm,
            floor.mean_mm,
            floor.std_mm
        );
    }
    println!(
        "wrote {} robots under {} in {:.3} s",
        robots.len(),
        a.out.display(),
        secs
    );
    Ok(())
}
