//! The `armcal` command: one subcommand per stage, plus `demo`.

// Doc comments here are the CLI help text (clap), written for a terminal: `<dir>` and `[,gain]` are not HTML or links.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use armcal_calib::{CalibOptions, LossKind, Method, Priors, SelectOptions, Term, WorldFrame};
use armcal_kinematics::Pose6;
use armcal_pipeline::calibrate::{CalibrateJob, CalibrationReport, calibrate_files, method_name};
use armcal_pipeline::demo::DemoConfig;
use armcal_pipeline::grasp::GraspConfig;
use armcal_pipeline::tables::{Table1Row, table1};
use armcal_sim::{SimConfig, Tolerances};
use clap::{Parser, Subcommand, ValueEnum};

#[macro_use]
mod out;
mod checks;
mod cmd_camera;
mod cmd_capture;
mod cmd_export;
mod cmd_grasp;
mod cmd_rig;
mod cmd_sim;
mod cmd_vision;

#[derive(Parser)]
#[command(
    name = "armcal",
    version,
    about = "Calibrate the geometric model of low-cost robot arms with one webcam"
)]
struct Cli {
    /// The tip link of URDF model files (`--model robot.urdf`): default `tool0`, else the only leaf
    /// link (the SO-101's URDF has two leaves: `--tip gripper_frame_link`)
    #[arg(long, global = true, value_name = "LINK")]
    tip: Option<String>,
    #[command(subcommand)]
    command: Command,
}

/// The `--tip` given on the command line.
static TIP_LINK: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

/// A built-in model by name, or a model file; a URDF file's chain ends at `--tip` when given.
pub(crate) fn load_model(
    name_or_path: &str,
) -> Result<armcal_kinematics::Model, armcal_kinematics::KinError> {
    let is_urdf = std::path::Path::new(name_or_path)
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("urdf"));
    let tip = TIP_LINK
        .get()
        .and_then(Option::as_deref)
        .filter(|_| is_urdf);
    armcal_kinematics::load_model_to_tip(name_or_path, tip)
}

#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    /// Robust Levenberg–Marquardt with automatic identifiability (default)
    Lm,
    /// The seed's gradient descent (mean distance + λ·Σ|Δ|, lr 0.1, λ 0.05, mm and degrees)
    Paper,
}

#[derive(Clone, Copy, ValueEnum)]
enum LossArg {
    Squared,
    Huber,
    Cauchy,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate four Manus arms as the seed did (or another arm with --model): calibrate each with
    /// `paper` and `lm`, capture planned poses on the simulated rig with rendered frames and calibrate
    /// them, run the grasping experiment; print Tables 1 and 2 and write the HTML report
    Demo {
        /// The arm: a built-in model (manus, so101, ur5) or a model file, simulated on its own bench
        /// (a built-in one by the model's name, else the Manus bench)
        #[arg(long, default_value = "manus")]
        model: String,
        /// Number of simulated arms
        #[arg(long, default_value_t = 4, value_parser = checks::count(1, checks::MAX_ROBOTS))]
        arms: usize,
        /// Training and test measurements per arm
        #[arg(long, default_value_t = 500, value_parser = checks::count(1, checks::MAX_MEASUREMENTS))]
        n: usize,
        /// Random seed
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Planned poses per arm captured on the simulated rig, each frame rendered and detected (0: skip)
        #[arg(long, default_value_t = 60, value_parser = checks::count(0, checks::MAX_FRAMES))]
        frames: usize,
        /// Folder for the reports, grasp.json and report.html
        #[arg(long, default_value = "armcal-demo")]
        out: PathBuf,
    },
    /// Make simulated robots and measurement datasets (train, test, noise-free truth, true model)
    Simulate(cmd_sim::SimulateArgs),
    /// Calibrate a model on measurements; writes <out>/model.toml and <out>/report.json
    Calibrate {
        /// Built-in model name (manus, ur5, so101) or a model file (.toml, Manus .yaml)
        #[arg(long)]
        model: String,
        /// Training CSV (q1..qN rad, x,y,z m, optional qw..qz, weight, cov_*)
        #[arg(long)]
        train: PathBuf,
        /// Test CSV
        #[arg(long)]
        test: Option<PathBuf>,
        /// Method
        #[arg(long, value_enum, default_value_t = MethodArg::Lm)]
        method: MethodArg,
        /// Robust loss (lm)
        #[arg(long, value_enum, default_value_t = LossArg::Huber)]
        loss: LossArg,
        /// Fixed robust threshold in mm (default: estimated from the residuals)
        #[arg(long, value_parser = checks::positive(checks::MAX_TOL_MM))]
        robust_scale_mm: Option<f64>,
        /// Free the joint gains (servo scale errors) whatever the data says
        #[arg(long)]
        free_gains: bool,
        /// Terms beyond geometry: `auto` (default) frees servo scale (gains), gravity compliance, servo
        /// non-linearity and backlash (when the data has approach directions, `dir1..dirN`) where 4-fold
        /// cross-validation on the training set says they help; `geometry` frees none; a list
        /// (`gains,compliance,nonlinear,backlash`) frees exactly those
        #[arg(long, default_value = "auto", value_parser = parse_terms)]
        terms: TermsArg,
        /// Do not give nearly parallel axes a Hayati β
        #[arg(long)]
        no_hayati: bool,
        /// The world frame is unknown: estimate the base pose (from --base-guess or by alignment)
        #[arg(long)]
        unknown_world: bool,
        /// Rough world_from_base guess: x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = checks::finite_within(checks::MAX_MM))]
        base_guess: Option<Vec<f64>>,
        /// σ of a position measurement without covariance columns, mm
        #[arg(long, default_value_t = 1.0, value_parser = checks::positive(checks::MAX_TOL_MM))]
        sigma_mm: f64,
        /// Gaussian priors on the robot's own numbers, its manufacturing tolerances: length_mm,angle_deg[,gain]
        /// (gain defaults to 0.01), σ of the DH and rigid rows' lengths and angles, the servo non-linearity
        /// (angle) and the joint gains. The base pose and the tool point or frame are unknown frames of the
        /// set-up, not tolerances: they stay free without a prior
        #[arg(long, value_delimiter = ',', value_parser = checks::positive(checks::MAX_TOL_MM))]
        prior: Option<Vec<f64>>,
        /// Keep these parameters fixed (names as in the report, e.g. row2.d)
        #[arg(long, value_delimiter = ',')]
        fix: Vec<String>,
        /// Gradient steps (paper)
        #[arg(long, default_value_t = armcal_calib::paper::PAPER_STEPS, value_parser = checks::count(1, checks::MAX_STEPS))]
        steps: usize,
        /// True model of a simulation (adds the noise floor to the report)
        #[arg(long)]
        truth_model: Option<String>,
        /// Output folder
        #[arg(long)]
        out: PathBuf,
        /// Print every identifiability finding and correlation (report.json always holds them)
        #[arg(short, long)]
        verbose: bool,
    },
    /// Export a calibrated model for other tools: armcal TOML, URDF, Manus calibration YAML, LeRobot JSON
    Export(cmd_export::ExportArgs),
    /// Rig files: start one from a LeRobot calibration JSON (`rig from-lerobot`)
    #[command(subcommand)]
    Rig(cmd_rig::RigCommand),
    /// Inverse kinematics of a model for a target position (optionally pointing down)
    Ik(cmd_export::IkArgs),
    /// Webcams (list, grab, record; V4L2, MJPEG and YUYV) and camera calibration
    #[command(subcommand)]
    Camera(cmd_vision::CameraCommand),
    /// Write a printable SVG of the table board at true scale, with the robot base marked
    Board(cmd_vision::BoardArgs),
    /// Write an OpenSCAD model of the sphere pattern to print: a plate part and a spheres part (two
    /// colours, joined by pegs), with a mount for a tool flange, the SO-101's fixed jaw or the Manus gripper
    Pattern(cmd_vision::PatternArgs),
    /// Find the board and the sphere pattern in frames: tool pose per frame, or the reason for rejecting it
    Detect(cmd_vision::DetectArgs),
    /// Plan informative, safe, visible poses (greedy D-optimal on the identification Jacobian)
    Plan(cmd_capture::PlanArgs),
    /// Move through a plan, measure, and append each result durably to a session (--resume continues)
    Capture(cmd_capture::CaptureArgs),
    /// Write a self-contained HTML report of a calibration folder (plots, tables, what to do next)
    Report(cmd_capture::ReportArgs),
    /// The seed's grasping experiment: a 20 mm cube at set places, found by the camera, grasped with the
    /// nominal and the calibrated model; the simulated arm's true kinematics decide (Table 2)
    Grasp(cmd_grasp::GraspArgs),
    /// Tool positions of a model for joint states: writes x,y,z (m) per row
    Predict {
        /// Built-in model name or model file
        #[arg(long)]
        model: String,
        /// CSV with at least q1..qN (rad)
        #[arg(long)]
        joints: PathBuf,
        /// Output CSV
        #[arg(long)]
        out: PathBuf,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    TIP_LINK.get_or_init(|| cli.tip.clone());
    match cli.command {
        Command::Demo {
            model,
            arms,
            n,
            seed,
            frames,
            out,
        } => demo(&model, arms, n, seed, frames, &out),
        Command::Simulate(args) => cmd_sim::simulate(&args),
        Command::Calibrate {
            model,
            train,
            test,
            method,
            loss,
            robust_scale_mm,
            free_gains,
            terms,
            no_hayati,
            unknown_world,
            base_guess,
            sigma_mm,
            prior,
            fix,
            steps,
            truth_model,
            out,
            verbose,
        } => {
            let nominal = load_model(&model).with_context(|| format!("loading model {model}"))?;
            if base_guess.as_ref().is_some_and(|g| g.len() != 6) {
                bail!("--base-guess takes x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg");
            }
            if let Some(a) = base_guess
                .as_ref()
                .and_then(|g| g[3..].iter().find(|a| a.abs() > 360.0))
            {
                bail!("--base-guess: angle {a}° is out of range (at most ±360°)");
            }
            let world = if unknown_world || base_guess.is_some() {
                let guess = base_guess.map(|g| Pose6 {
                    x: g[0] / 1000.0,
                    y: g[1] / 1000.0,
                    z: g[2] / 1000.0,
                    roll: g[3].to_radians(),
                    pitch: g[4].to_radians(),
                    yaw: g[5].to_radians(),
                });
                WorldFrame::Unknown { guess }
            } else {
                WorldFrame::Known
            };
            let priors = match prior.as_deref() {
                None => None,
                Some([l, a]) => Some(Priors {
                    length_m: l / 1000.0,
                    angle_rad: a.to_radians(),
                    gain: 0.01,
                }),
                Some([l, a, g]) => Some(Priors {
                    length_m: l / 1000.0,
                    angle_rad: a.to_radians(),
                    gain: *g,
                }),
                Some(_) => bail!("--prior takes length_mm,angle_deg[,gain]"),
            };
            let mut opts = CalibOptions {
                method: match method {
                    MethodArg::Lm => Method::Lm,
                    MethodArg::Paper => Method::Paper,
                },
                loss: match loss {
                    LossArg::Squared => LossKind::Squared,
                    LossArg::Huber => LossKind::Huber,
                    LossArg::Cauchy => LossKind::Cauchy,
                },
                robust_scale_m: robust_scale_mm.map(|v| v / 1000.0),
                free_gains,
                hayati: !no_hayati,
                world,
                position_sigma_m: sigma_mm / 1000.0,
                priors,
                fix,
                ..CalibOptions::default()
            };
            opts.paper.steps = steps;
            let truth = match &truth_model {
                Some(tm) => {
                    let t = load_model(tm).with_context(|| format!("--truth-model {tm}"))?;
                    if t.n_joints() != nominal.n_joints() {
                        bail!(
                            "--truth-model {tm} has {} joints, the model {model} has {}",
                            t.n_joints(),
                            nominal.n_joints()
                        );
                    }
                    Some(t)
                }
                None => None,
            };
            let select = Some(match terms {
                TermsArg::Auto => SelectOptions::default(),
                TermsArg::Exactly(list) => SelectOptions {
                    forced_off: Term::ALL
                        .into_iter()
                        .filter(|t| !(list.contains(t) || (free_gains && *t == Term::Gains)))
                        .collect(),
                    forced_on: list,
                    ..SelectOptions::default()
                },
            });
            let job = CalibrateJob {
                nominal,
                train,
                test,
                truth,
                opts,
                select,
                out,
            };
            let r = calibrate_files(&job)?;
            print_report(&r.report, r.seconds, verbose);
            say!(
                "wrote {} and {}",
                job.out.join("model.toml").display(),
                job.out.join("report.json").display()
            );
            Ok(())
        }
        Command::Predict { model, joints, out } => {
            let m = load_model(&model).with_context(|| format!("loading model {model}"))?;
            let n = armcal_pipeline::predict::predict_file(&m, &joints, &out)?;
            say!("wrote {n} tool positions to {}", out.display());
            Ok(())
        }
        Command::Export(a) => cmd_export::export(&a),
        Command::Rig(c) => cmd_rig::rig(&c),
        Command::Plan(a) => cmd_capture::plan(&a),
        Command::Camera(c) => cmd_vision::camera(&c),
        Command::Board(a) => cmd_vision::board(&a),
        Command::Pattern(a) => cmd_vision::pattern(&a),
        Command::Detect(a) => cmd_vision::detect(&a),
        Command::Capture(a) => cmd_capture::capture(&a),
        Command::Report(a) => cmd_capture::report(&a),
        Command::Grasp(a) => cmd_grasp::grasp(&a),
        Command::Ik(a) => cmd_export::ik(&a),
    }
}

/// Findings and correlations printed without `--verbose`; the rest are counted.
const SUMMARY_LINES: usize = 3;

/// `--terms`: chosen from the data, or exactly these.
#[derive(Debug, Clone, PartialEq)]
enum TermsArg {
    Auto,
    Exactly(Vec<Term>),
}

fn parse_terms(s: &str) -> Result<TermsArg, String> {
    match s.trim() {
        "auto" => Ok(TermsArg::Auto),
        "geometry" | "none" => Ok(TermsArg::Exactly(Vec::new())),
        list => list
            .split(',')
            .map(|t| {
                Term::parse(t.trim()).ok_or_else(|| {
                    format!(
                        "unknown term `{}`: give auto, geometry, or a list of gains, compliance, nonlinear, backlash",
                        t.trim()
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()
            .map(TermsArg::Exactly),
    }
}

fn print_report(r: &CalibrationReport, secs: f64, verbose: bool) {
    let s = &r.calibration.solver;
    say!(
        "method {}: {:?} after {} iterations in {:.1} ms",
        method_name(s.method),
        s.termination,
        s.iterations,
        secs * 1000.0
    );
    let shown = if verbose { usize::MAX } else { SUMMARY_LINES };
    if let Some(id) = &r.calibration.identifiability
        && !id.findings.is_empty()
    {
        say!(
            "  {} parameters cannot be told apart from others in this data and keep their nominal values:",
            id.findings.len()
        );
        for f in id.findings.iter().take(shown) {
            say!("  identifiability: {}", f.message);
        }
        if id.findings.len() > shown {
            say!(
                "  ... and {} more (`-v` prints them; report.json and the report list them all)",
                id.findings.len() - shown
            );
        }
    }
    let correlations = &r.calibration.correlations;
    for c in correlations.iter().take(shown) {
        say!("  correlated: {} ~ {} (ρ = {:+.3})", c.a, c.b, c.rho);
    }
    if correlations.len() > shown {
        say!(
            "  ... and {} more correlated pairs (`-v` prints them)",
            correlations.len() - shown
        );
    }
    if r.train.after.rotation.is_some()
        && matches!(r.calibration.model.tool, armcal_kinematics::Tool::Point(_))
    {
        say!(
            "  warning: the measurements have orientations but the model's tool is a point: the orientation errors are the flange's; give the model a tool frame to calibrate and predict the tool's orientation"
        );
    }
    if let Some(sel) = &r.calibration.selection {
        match (sel.geometric_held_out_mm, sel.chosen_held_out_mm) {
            (Some(a), Some(b)) => say!(
                "model chosen from the data ({}-fold cross-validation on the training set): held-out error {a:.2} → {b:.2} mm",
                sel.folds
            ),
            _ => say!("terms beyond geometry:"),
        }
        for d in &sel.decisions {
            say!("  {}", d.summary);
        }
        for n in &sel.notes {
            say!("  {n}");
        }
    }
    let row = Table1Row::from_report(r.model.clone(), r);
    say!("Table 1 (mean ± std distance, mm):\n{}", table1(&[row]));
}

/// Ctrl-C (and SIGTERM) raise `stop`: the safety layer then holds the arm and the stage ends cleanly.
fn stop_on_ctrl_c(stop: &armcal_hw::StopFlag) -> Result<()> {
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.handle())
            .context("installing the Ctrl-C handler")?;
    }
    Ok(())
}

fn demo(model: &str, arms: usize, n: usize, seed: u64, frames: usize, out: &Path) -> Result<()> {
    let nominal = load_model(model).with_context(|| format!("--model {model}"))?;
    let bench = armcal_sim::Bench::for_model(&nominal);
    let sim = SimConfig {
        n_train: n,
        n_test: n,
        seed,
        tolerances: Tolerances::seed_like_physics(),
        bench: bench.clone(),
    };
    let arm = if nominal.name == "manus" {
        "Manus".to_string()
    } else {
        format!("{} (on the {} bench)", nominal.name, bench.name)
    };
    say!(
        "armcal demo: {arms} simulated {arm} arms as far off their drawings as the seed's (lengths ±3 mm, angles ±1.5°, joint zeros ±7°) and with real-arm physics (servo scale ±1 %, joints that sag up to 1° under gravity, servo non-linearity ±0.2°, backlash 0.1–0.3°), {n} train + {n} test measurements each (seed {seed})"
    );
    let t0 = Instant::now();
    let cfg = DemoConfig {
        sim,
        arms,
        frames,
        grasp: GraspConfig::for_bench(&bench),
    };
    let result =
        armcal_pipeline::demo::run_demo(&nominal, &cfg, out, &|msg: &str| say!("  {msg}"))?;
    say!("\nTable 1 analogue (mean ± std distance between model and measurement, mm):");
    say_raw!("{}", table1(&result.rows));
    say!(
        "noise floor = the true model on the same test data; vs truth = calibrated model against the noise-free truth\n\
         paper, lm: the camera noise model and commanded joints (±0.4° dead band unknown, as the seed's servos);\n\
         lm, rendered: {frames} planned poses captured on the simulated rig, rendered and detected, joints read back from the encoders"
    );
    say!("\nTable 2 analogue (successful grasps of a 20 mm cube, nominal vs lm-calibrated model):");
    say_raw!("{}", armcal_pipeline::grasp::table2(&result.grasp));
    say!("\nreport: {}", result.html.display());
    say!("done in {:.2} s", t0.elapsed().as_secs_f64());
    Ok(())
}
