//! `armcal export` and `armcal ik`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use armcal_drivers::export::lerobot::{lerobot_calibration, lerobot_from_json, lerobot_to_json};
use armcal_drivers::export::manus::{
    default_servo_table, manus_calibration, manus_calibration_to_yaml,
};
use armcal_kinematics::{
    IkOptions, IkStatus, IkTarget, Kinematics, model_to_toml, model_to_urdf, solve_ik,
};
use clap::{Args, ValueEnum};

use crate::load_model;
use nalgebra::{Point3, Vector3};

/// Export formats.
#[derive(Clone, Copy, ValueEnum)]
pub enum Format {
    /// armcal TOML model
    Toml,
    /// URDF with calibrated joint origins
    Urdf,
    /// Manus platform calibration YAML (offset, per-joint servo and additive dh corrections)
    Manus,
    /// LeRobot SO-100/SO-101 calibration JSON (homing offsets), on top of an existing file
    Lerobot,
}

/// Arguments of `armcal export`.
#[derive(Args)]
pub struct ExportArgs {
    /// The calibrated model (e.g. <calibrate out>/model.toml)
    #[arg(long)]
    model: String,
    /// Format
    #[arg(long, value_enum)]
    format: Format,
    /// The nominal model the corrections are relative to (manus, lerobot)
    #[arg(long)]
    nominal: Option<String>,
    /// The existing LeRobot calibration JSON to update (lerobot)
    #[arg(long)]
    lerobot_base: Option<PathBuf>,
    /// Output file
    #[arg(long)]
    out: PathBuf,
}

/// Runs `armcal export`.
pub fn export(a: &ExportArgs) -> Result<()> {
    let model = load_model(&a.model).with_context(|| format!("loading {}", a.model))?;
    let nominal = || -> Result<armcal_kinematics::Model> {
        let n = a
            .nominal
            .as_deref()
            .context("--nominal <name|file> is needed for this format")?;
        load_model(n).with_context(|| format!("loading {n}"))
    };
    let text = match a.format {
        Format::Toml => model_to_toml(&model),
        Format::Urdf => model_to_urdf(&model)?,
        Format::Manus => {
            let nom = nominal()?;
            let servos = default_servo_table(&nom);
            manus_calibration_to_yaml(&manus_calibration(&nom, &model, &servos)?)
        }
        Format::Lerobot => {
            let nom = nominal()?;
            let base = a
                .lerobot_base
                .as_ref()
                .context("--lerobot-base <calibration.json> is needed")?;
            let existing = lerobot_from_json(
                &std::fs::read_to_string(base)
                    .with_context(|| format!("reading {}", base.display()))?,
                base,
            )?;
            let e = lerobot_calibration(&nom, &model, &existing)?;
            for (j, r) in &e.residual_rad {
                if r.abs() > 0.0 {
                    say!(
                        "  {j}: {:.4}° of the zero correction is below one tick and not exported",
                        r.to_degrees()
                    );
                }
            }
            if !e.not_exported.is_empty() {
                say!(
                    "  not expressible in LeRobot's format: {}",
                    e.not_exported.join(", ")
                );
            }
            lerobot_to_json(&e.calibration)
        }
    };
    armcal_pipeline::atomic::write_atomic(&a.out, text.as_bytes())?;
    say!("wrote {}", a.out.display());
    Ok(())
}

/// Arguments of `armcal ik`.
#[derive(Args)]
pub struct IkArgs {
    /// Model (built-in name or file)
    #[arg(long)]
    model: String,
    /// Target position x,y,z in mm (world frame)
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = crate::checks::finite_within(crate::checks::MAX_MM))]
    target_mm: Vec<f64>,
    /// Also point the tool z axis straight down (5-DOF grasp from above)
    #[arg(long)]
    down: bool,
}

/// Runs `armcal ik`.
pub fn ik(a: &IkArgs) -> Result<()> {
    let model = load_model(&a.model).with_context(|| format!("loading model {}", a.model))?;
    let k = Kinematics::new(&model)?;
    if a.target_mm.len() != 3 {
        bail!("--target-mm takes x,y,z");
    }
    let p = Point3::new(a.target_mm[0], a.target_mm[1], a.target_mm[2]) / 1000.0;
    let target = if a.down {
        IkTarget::PositionApproach {
            position: p,
            approach: -Vector3::z(),
        }
    } else {
        IkTarget::Position(p)
    };
    let seed: Vec<f64> = model
        .joint_limits()
        .iter()
        .map(|(lo, hi)| 0.5 * (lo + hi))
        .collect();
    let sol = solve_ik(&k, &target, &seed, &IkOptions::default())?;
    let deg: Vec<String> = sol
        .q
        .iter()
        .map(|v| format!("{:.3}", v.to_degrees()))
        .collect();
    say!(
        "{:?}: q = [{}] deg, position error {:.4} mm, angle error {:.4}°",
        sol.status,
        deg.join(", "),
        sol.position_error_m * 1000.0,
        sol.angle_error_rad.to_degrees()
    );
    if sol.status != IkStatus::Converged {
        bail!(
            "--target-mm {},{},{}{}: out of reach of {} (the best solution misses by {:.1} mm, {:.1}°)",
            a.target_mm[0],
            a.target_mm[1],
            a.target_mm[2],
            if a.down { " pointing down" } else { "" },
            model.name,
            sol.position_error_m * 1000.0,
            sol.angle_error_rad.to_degrees()
        );
    }
    Ok(())
}
