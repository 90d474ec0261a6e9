//! `armcal export` and `armcal ik`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use armcal_drivers::export::lerobot::{lerobot_from_json, lerobot_to_json};
use armcal_drivers::export::lerobot_home::lerobot_calibration_path;
use armcal_drivers::export::manus::{
    manus_export, manus_model_to_yaml, manus_servos_to_yaml, max_fk_difference,
};
use armcal_kinematics::{
    IkOptions, IkStatus, IkTarget, Kinematics, model_to_toml, model_to_urdf, read_dataset, solve_ik,
};
use armcal_pipeline::atomic::write_keeping_backup;
use armcal_pipeline::export::{
    DEFAULT_FIT_STATES, lerobot_export, lerobot_summary, sample_fit_states,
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
    /// Manus manipulator description and servo file (`--out` and `<out stem>_servos.yaml`), exact:
    /// base, tool, Hayati β and sub-tick zero corrections as fixed rows, servo centres and factors
    /// from the arm's servo file (`--manus-servos`)
    Manus,
    /// LeRobot SO-100/SO-101 calibration JSON: the joint zeros refitted alone (all LeRobot's homing
    /// offsets can hold) and written on top of an existing file; prints what accuracy survives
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
    /// The LeRobot calibration JSON the joint values were read with, to update (lerobot; default with
    /// --lerobot-id: the file LeRobot keeps for that id)
    #[arg(long)]
    lerobot_base: Option<PathBuf>,
    /// The URDF the model came from (a file, or `so101` for the built-in SO-101's SO-ARM100 URDF), to
    /// export in its terms: its link and tip names, its joint `effort`/`velocity` limits, its tip
    /// frame's rotation (urdf). Default: the `--model` file itself when it is a URDF, the bundled
    /// URDF for `--model so101`
    #[arg(long, value_name = "FILE|so101")]
    urdf_source: Option<String>,
    /// The arm's own Manus servo file (`motors: [{id, min, max, center, factor}]`, one motor per
    /// joint and the gripper's last), the one the joint values were read with (manus)
    #[arg(long)]
    manus_servos: Option<PathBuf>,
    /// Write the LeRobot file where LeRobot keeps it: $HF_LEROBOT_CALIBRATION (default
    /// ~/.cache/huggingface/lerobot/calibration)/robots/<--lerobot-robot>/<ID>.json; an existing file
    /// is kept as <ID>.json.bak (.bak.2, …)
    #[arg(long, value_name = "ID")]
    lerobot_id: Option<String>,
    /// LeRobot's robot folder for --lerobot-id: so_follower (SO-100/SO-101 followers in current LeRobot;
    /// releases before 2026 used so101_follower)
    #[arg(long, default_value = armcal_drivers::export::lerobot_home::SO_FOLLOWER, value_name = "NAME")]
    lerobot_robot: String,
    /// Joint states to refit the joint zeros at (lerobot): a dataset CSV, best the calibration's own
    /// training set; default: 500 states spread within the joint limits
    #[arg(long)]
    data: Option<PathBuf>,
    /// A test set (dataset CSV) to report the error through the exported file on (lerobot)
    #[arg(long)]
    test: Option<PathBuf>,
    /// Output file (needed unless --lerobot-id gives it); an existing LeRobot file is kept as <name>.bak
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Tick readings the Manus export checks its files on.
const MANUS_CHECK_SAMPLES: usize = 200;

/// Where the Manus servo file goes: `<out stem>_servos.yaml` beside `--out`.
fn manus_servos_path(out: &std::path::Path) -> PathBuf {
    let stem = out.file_stem().map_or_else(
        || "manipulator".into(),
        |s| s.to_string_lossy().into_owned(),
    );
    out.with_file_name(format!("{stem}_servos.yaml"))
}

/// The URDF the exported model came from, if any (see `--urdf-source`).
fn urdf_source(a: &ExportArgs) -> Result<Option<armcal_kinematics::urdf_source::UrdfSource>> {
    use armcal_kinematics::builtin::{SO101_TIP_LINK, SO101_URDF};
    use armcal_kinematics::urdf_source::urdf_source as read_source;
    let is_urdf = |p: &str| {
        std::path::Path::new(p)
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
    };
    let named = a
        .urdf_source
        .as_deref()
        .or(if is_urdf(&a.model) || a.model == "so101" {
            Some(a.model.as_str())
        } else {
            None
        });
    let Some(name) = named else {
        return Ok(None);
    };
    if name == "so101" {
        let path = std::path::Path::new("so101_new_calib.urdf");
        return Ok(Some(read_source(SO101_URDF, Some(SO101_TIP_LINK), path)?));
    }
    let path = std::path::Path::new(name);
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {name}"))?;
    let tip = crate::TIP_LINK.get().and_then(Option::as_deref);
    Ok(Some(read_source(&text, tip, path)?))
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
    if !matches!(a.format, Format::Lerobot)
        && (a.lerobot_id.is_some() || a.data.is_some() || a.test.is_some())
    {
        bail!("--lerobot-id, --data and --test are options of --format lerobot");
    }
    let out = |a: &ExportArgs| a.out.clone().context("--out <file> is needed");
    // Manus's files and URDF hold geometry only: a model with terms beyond it is exported as its
    // geometric stand-in, and the loss is said.
    let full = model;
    let model = match a.format {
        Format::Manus | Format::Urdf => {
            let states = sample_fit_states(&full, DEFAULT_FIT_STATES);
            let keep_gains = matches!(a.format, Format::Manus);
            match armcal_pipeline::export::geometric_stand_in(&full, &states, keep_gains)? {
                Some((m, err)) => {
                    let mut lost = armcal_pipeline::export::non_geometric_terms(&full);
                    if !keep_gains
                        && full
                            .rows
                            .iter()
                            .filter_map(|r| r.joint.as_ref())
                            .any(|j| j.gain != 1.0)
                    {
                        lost.push("joint gains (servo scale)");
                    }
                    say!(
                        "  {} of the calibrated model: not expressible in this format; exported its geometry refitted to the calibrated model at {DEFAULT_FIT_STATES} joint states within the limits (mean {:.2} mm, largest {:.2} mm from it); keep using the calibrated model where that matters",
                        lost.join(", "),
                        err.mean_mm,
                        err.max_mm
                    );
                    m
                }
                None => full,
            }
        }
        _ => full,
    };
    let text = match a.format {
        Format::Toml => model_to_toml(&model),
        Format::Urdf => match urdf_source(a)? {
            Some(source) => {
                say!(
                    "  in the terms of {}: links {}, tip {}",
                    source.names.robot,
                    source.names.links.join(", "),
                    source.names.tip_link
                );
                armcal_kinematics::urdf_source::model_to_urdf_from(&model, &source)?
            }
            None => model_to_urdf(&model)?,
        },
        Format::Manus => {
            let nom = nominal()?;
            if nom.n_joints() != model.n_joints() || nom.rows.len() != model.rows.len() {
                bail!(
                    "--nominal {}: {} joints in {} rows, but the calibrated model has {} joints in {} rows",
                    a.nominal.as_deref().unwrap_or_default(),
                    nom.n_joints(),
                    nom.rows.len(),
                    model.n_joints(),
                    model.rows.len()
                );
            }
            let path = a
                .manus_servos
                .as_ref()
                .context("--manus-servos <servos.yaml> (the arm's own servo file) is needed")?;
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let servos = armcal_drivers::openservo::servo_table_from_manus_yaml(&text, path)?;
            let files = manus_export(&nom, &model, &servos)?;
            for (joint, ticks, left) in &files.centre_shifts {
                say!(
                    "  {joint}: centre {ticks:+} ticks, {:+.5}° below a tick as a fixed row",
                    left.to_degrees()
                );
            }
            let worst = max_fk_difference(&model, &files, &servos, MANUS_CHECK_SAMPLES)?;
            say!(
                "  Manus's forward kinematics from these files is the calibrated model's within {:.2e} mm ({MANUS_CHECK_SAMPLES} readings)",
                worst * 1000.0
            );
            let servos_out = manus_servos_path(&out(a)?);
            armcal_pipeline::atomic::write_atomic(
                &servos_out,
                manus_servos_to_yaml(&files).as_bytes(),
            )?;
            say!("wrote {}", servos_out.display());
            manus_model_to_yaml(&files)
        }
        Format::Lerobot => return export_lerobot(a, &nominal()?, &model),
    };
    let path = out(a)?;
    armcal_pipeline::atomic::write_atomic(&path, text.as_bytes())?;
    say!("wrote {}", path.display());
    Ok(())
}

fn export_lerobot(
    a: &ExportArgs,
    nominal: &armcal_kinematics::Model,
    model: &armcal_kinematics::Model,
) -> Result<()> {
    let env = |k: &str| std::env::var(k).ok();
    let id_path = match &a.lerobot_id {
        Some(id) => Some(lerobot_calibration_path(&env, &a.lerobot_robot, id)?),
        None => None,
    };
    let target = match (&a.out, &id_path) {
        (Some(o), _) => o.clone(),
        (None, Some(p)) => p.clone(),
        (None, None) => bail!("--out <file> or --lerobot-id <id> is needed"),
    };
    let base = match (&a.lerobot_base, &id_path) {
        (Some(b), _) => b.clone(),
        (None, Some(p)) if p.is_file() => p.clone(),
        (None, Some(p)) => bail!(
            "{} does not exist: give the LeRobot calibration the joint values were read with as --lerobot-base",
            p.display()
        ),
        (None, None) => bail!("--lerobot-base <calibration.json> is needed"),
    };
    let existing = lerobot_from_json(
        &std::fs::read_to_string(&base).with_context(|| format!("reading {}", base.display()))?,
        &base,
    )?;
    let n = nominal.n_joints();
    let states: Vec<Vec<f64>> = match &a.data {
        Some(p) => read_dataset(p, Some(n))?
            .measurements
            .into_iter()
            .map(|m| m.q)
            .collect(),
        None => sample_fit_states(nominal, DEFAULT_FIT_STATES),
    };
    let test = match &a.test {
        Some(p) => Some(read_dataset(p, Some(n))?),
        None => None,
    };
    let report = lerobot_export(nominal, model, &existing, &states, test.as_ref())?;
    say!(
        "joint zeros refitted alone at {} joint states ({}):",
        states.len(),
        a.data.as_ref().map_or_else(
            || "spread within the joint limits; --data <train.csv> fits the measured workspace"
                .into(),
            |p| p.display().to_string()
        )
    );
    for line in lerobot_summary(&report) {
        say!("{line}");
    }
    for (j, r) in &report.export.residual_rad {
        if r.abs() > 0.0 {
            say!(
                "  {j}: {:.4}° of the zero correction is below one tick and not exported",
                r.to_degrees()
            );
        }
    }
    if !report.not_held.is_empty() {
        say!(
            "  not expressible in LeRobot's format: {}",
            report.not_held.join(", ")
        );
    }
    let text = lerobot_to_json(&report.export.calibration);
    if let Some(b) = write_keeping_backup(&target, text.as_bytes())? {
        say!("kept the earlier {} as {}", target.display(), b.display());
    }
    say!("wrote {}", target.display());
    match (&a.lerobot_id, &id_path) {
        (Some(id), Some(p)) if *p == target => say!(
            "LeRobot loads it for --robot.id={id} (robot folder {}); it writes the homing offsets into the servos when it connects",
            a.lerobot_robot
        ),
        _ => {
            let example = lerobot_calibration_path(&env, &a.lerobot_robot, "<id>")
                .map_or_else(|e| e.to_string(), |p| p.display().to_string());
            say!("LeRobot looks for {example} (write it there with --lerobot-id <id>)");
        }
    }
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
