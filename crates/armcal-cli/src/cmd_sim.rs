//! `armcal simulate`.

use std::path::PathBuf;
use std::time::Instant;

use crate::load_model;
use anyhow::{Context, Result};
use armcal_sim::{SimConfig, Tolerances};
use clap::Args;

use crate::checks;

/// Arguments of `armcal simulate`.
#[derive(Args)]
pub struct SimulateArgs {
    /// Built-in model name or model file
    #[arg(long, default_value = "manus")]
    model: String,
    /// Number of simulated robots
    #[arg(long, default_value_t = 4, value_parser = checks::count(1, checks::MAX_ROBOTS))]
    robots: usize,
    /// Training and test measurements per robot
    #[arg(long, default_value_t = 500, value_parser = checks::count(1, checks::MAX_MEASUREMENTS))]
    n: usize,
    /// Length tolerance, mm (uniform ±)
    #[arg(long, default_value_t = 2.0, value_parser = checks::non_negative(checks::MAX_TOL_MM))]
    length_tol_mm: f64,
    /// Angle tolerance, degrees
    #[arg(long, default_value_t = 1.0, value_parser = checks::non_negative(checks::MAX_TOL_DEG))]
    angle_tol_deg: f64,
    /// Joint zero tolerance, degrees
    #[arg(long, default_value_t = 3.5, value_parser = checks::non_negative(checks::MAX_TOL_DEG))]
    joint_zero_tol_deg: f64,
    /// Joint gain tolerance, percent
    #[arg(long, default_value_t = 0.0, value_parser = checks::non_negative(checks::MAX_GAIN_TOL_PERCENT))]
    gain_tol_percent: f64,
    /// Real-arm physics in the simulated arms: gravity compliance (0.3–1° of sag at full reach per joint,
    /// masses ±30 % off a lumped model), servo non-linearity (±0.2°) and backlash (0.1–0.3° each way, by
    /// the approach direction each dataset row records); add `--gain-tol-percent 1` for servo scale errors
    #[arg(long)]
    physics: bool,
    /// Base placement tolerance in the world (board) frame, mm (0: the board defines the base, as in the seed)
    #[arg(long, default_value_t = 0.0, value_parser = checks::non_negative(checks::MAX_TOL_MM))]
    base_tol_mm: f64,
    /// Base rotation tolerance, degrees
    #[arg(long, default_value_t = 0.0, value_parser = checks::non_negative(checks::MAX_TOL_DEG))]
    base_tol_deg: f64,
    /// Servo dead band, degrees (±)
    #[arg(long, default_value_t = 0.4, value_parser = checks::non_negative(checks::MAX_TOL_DEG))]
    deadband_deg: f64,
    /// Camera noise across the view ray, mm (σ)
    #[arg(long, default_value_t = 0.3, value_parser = checks::non_negative(checks::MAX_TOL_MM))]
    sigma_across_mm: f64,
    /// Camera noise along the view ray, mm (σ)
    #[arg(long, default_value_t = 1.5, value_parser = checks::non_negative(checks::MAX_TOL_MM))]
    sigma_along_mm: f64,
    /// The bench (camera pose, view, noise): a built-in name (manus, so101, ur5) or a bench TOML file; default:
    /// the model's own, else the Manus bench
    #[arg(long)]
    bench: Option<String>,
    /// Move the bench's camera to x,y,z mm in the world (still aimed at the same point)
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = checks::finite_within(checks::MAX_MM))]
    camera_mm: Option<Vec<f64>>,
    /// Fraction of training measurements that are outliers (0..1)
    #[arg(long, default_value_t = 0.0, value_parser = checks::fraction)]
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
    let mut bench = crate::cmd_capture::bench_of(a.bench.as_deref(), None, &nominal)?;
    bench.servos.deadband_rad = a.deadband_deg.to_radians();
    bench.noise.sigma_across_m = a.sigma_across_mm / 1000.0;
    bench.noise.sigma_along_m = a.sigma_along_mm / 1000.0;
    bench.noise.outlier_fraction = a.outliers;
    if let Some(c) = &a.camera_mm {
        if c.len() != 3 {
            anyhow::bail!("--camera-mm takes x,y,z");
        }
        let eye = nalgebra::Point3::new(c[0], c[1], c[2]) / 1000.0;
        bench.world_from_camera = armcal_sim::bench::look_at(eye, bench.look_at_m);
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
            physics: a.physics.then(armcal_sim::Physics::hobby_servo),
        },
        bench,
        seed: a.seed,
    };
    let t0 = Instant::now();
    let robots = armcal_pipeline::simulate::simulate_to_dir(&nominal, &cfg, a.robots, &a.out)?;
    let secs = t0.elapsed().as_secs_f64();
    say!(
        "{:<10} {:>22} {:>22}",
        "robot",
        "uncalibrated test mm",
        "noise floor test mm"
    );
    for r in &robots {
        say!(
            "{:<10} {:>12.2} ± {:<7.2} {:>12.2} ± {:<7.2}",
            r.dir.file_name().and_then(|s| s.to_str()).unwrap_or("?"),
            r.uncalibrated.mean_mm,
            r.uncalibrated.std_mm,
            r.noise_floor.mean_mm,
            r.noise_floor.std_mm
        );
    }
    say!(
        "wrote {} robots under {} in {:.3} s",
        robots.len(),
        a.out.display(),
        secs
    );
    Ok(())
}
