//! The `demo`: four simulated Manus arms as in the seed (500 train + 500 test each), calibrated with the
//! seed's method and with LM, against the noise floor and the noise-free truth.

use armcal_calib::{CalibOptions, ErrorStats, Method, evaluate};
use armcal_kinematics::{Kinematics, Model};
use armcal_sim::{SimConfig, simulate_robot};

use crate::calibrate::{CalibrationReport, method_name, run};
use crate::error::PipelineError;
use crate::grasp::{CubeSensing, GraspConfig, GraspOutcome, grasp_trials_with, park_pose};
use crate::tables::Table1Row;

/// One arm of the demo.
#[derive(Debug, Clone)]
pub struct DemoArm {
    /// Arm number (1-based).
    pub arm: usize,
    /// Reports per method (`paper`, `lm`).
    pub reports: Vec<CalibrationReport>,
    /// The grasping experiment with the nominal and the `lm`-calibrated model.
    pub grasp: GraspOutcome,
    /// Per-measurement test errors before and after, one per report.
    pub residuals: Vec<crate::report::Residuals>,
}

/// Runs the demo for `n_arms` simulated arms: simulated datasets calibrated with `paper` and `lm`,
/// `frames` rendered camera frames through the whole vision chain and calibrated (0 skips it), and the
/// grasping experiment; `progress` is told each finished step.
pub fn run_demo(
    nominal: &Model,
    cfg: &SimConfig,
    n_arms: usize,
    frames: usize,
    mut progress: impl FnMut(&str),
) -> Result<Vec<DemoArm>, PipelineError> {
    let mut arms = Vec::with_capacity(n_arms);
    let bench = if frames > 0 {
        Some(crate::capture::rendered::RenderedBench::default_bench()?)
    } else {
        None
    };
    for i in 0..n_arms {
        let robot = simulate_robot(nominal, cfg, i as u64)?;
        let k_true = Kinematics::new(&robot.truth)?;
        let floor = evaluate(&k_true, &robot.test)?;
        let mut reports = Vec::new();
        for method in [Method::Paper, Method::Lm] {
            let opts = CalibOptions {
                method,
                ..CalibOptions::default()
            };
            let mut rep = run(nominal, &robot.train, Some(&robot.test), &opts)?;
            rep.noise_floor = Some(floor);
            let k_cal = Kinematics::new(&rep.calibration.model)?;
            rep.vs_truth = Some(evaluate(&k_cal, &robot.test_truth)?);
            progress(&format!(
                "arm {} {}: test {:.2} mm (floor {:.2} mm)",
                i + 1,
                method_name(method),
                rep.test.map(|t| t.after.mean_mm).unwrap_or(f64::NAN),
                floor.mean_mm
            ));
            reports.push(rep);
        }
        let mut rendered_test = None;
        if let Some(bench) = &bench {
            let truth = bench.true_model_with_pattern_tool(&robot.truth);
            // Plan: informative poses among those the bench predicts fully visible and unhidden.
            // The planner assumes a typically built arm (the default tolerances), not the demo's
            // far-off ones: margins for ±7° joint zeros would leave almost no pose in view.
            let check = bench.visibility_check(
                nominal,
                &armcal_sim::Tolerances::default(),
                cfg.noise.joint_deadband_rad,
            )?;
            let mut pcfg = crate::plan::PlanConfig::from_sim(&cfg.noise, &cfg.workspace);
            pcfg.max_poses = frames;
            pcfg.min_poses = frames;
            pcfg.min_relative_gain = 0.0;
            pcfg.seed = cfg.seed.wrapping_add(i as u64);
            let visible = |q: &[f64]| bench.predicted_visible_with(&check, q).unwrap_or(false);
            let plan = crate::plan::plan_poses_with(nominal, &pcfg, &visible)?;
            let kt = Kinematics::new(&truth)?;
            let cap = crate::capture::rendered::capture_rendered_poses(
                bench,
                &kt,
                &plan.poses,
                cfg.noise.joint_deadband_rad,
                cfg.seed.wrapping_add(i as u64),
            )?;
            progress(&format!(
                "arm {} rendered: {} frames, {} measured, rejected {:?}",
                i + 1,
                cap.frames,
                cap.data.len(),
                cap.rejections
            ));
            let test_truth = armcal_kinematics::Dataset {
                measurements: robot
                    .test
                    .measurements
                    .iter()
                    .map(|m| {
                        Ok(armcal_kinematics::Measurement::position(
                            m.q.clone(),
                            kt.tool_position(&m.q)?,
                        ))
                    })
                    .collect::<Result<_, PipelineError>>()?,
            };
            let mut rep = run(
                nominal,
                &cap.data,
                Some(&test_truth),
                &CalibOptions::default(),
            )?;
            rep.vs_truth = rep.test.map(|t| t.after);
            rep.model = format!("{} (rendered frames)", nominal.name);
            progress(&format!(
                "arm {} rendered lm: vs truth {:.2} mm (uncalibrated {:.2} mm)",
                i + 1,
                rep.test.map(|t| t.after.mean_mm).unwrap_or(f64::NAN),
                rep.test.map(|t| t.before.mean_mm).unwrap_or(f64::NAN)
            ));
            reports.push(rep);
            rendered_test = Some(test_truth);
        }
        let lm_model = reports
            .last()
            .map(|r| r.calibration.model.clone())
            .unwrap_or_else(|| nominal.clone());
        // The cube is found in a rendered frame when the demo renders, else by the noise model.
        let sensing = match &bench {
            Some(bench) => CubeSensing::Rendered {
                bench,
                park_q: park_pose(nominal),
                save_dir: None,
            },
            None => CubeSensing::NoiseModel,
        };
        let grasp = grasp_trials_with(
            nominal,
            &lm_model,
            &robot.truth,
            i + 1,
            &GraspConfig::default(),
            &sensing,
        )?;
        progress(&format!(
            "arm {} grasping: {}/{} nominal, {}/{} calibrated",
            i + 1,
            grasp.nominal_successes,
            grasp.attempts,
            grasp.calibrated_successes,
            grasp.attempts
        ));
        let mut residuals = Vec::with_capacity(reports.len());
        for (k, r) in reports.iter().enumerate() {
            let test = if k < 2 {
                &robot.test
            } else {
                rendered_test.as_ref().unwrap_or(&robot.test)
            };
            residuals.push(crate::report::residuals_of(
                nominal,
                &r.calibration.model,
                test,
                "test",
            )?);
        }
        arms.push(DemoArm {
            arm: i + 1,
            reports,
            grasp,
            residuals,
        });
    }
    Ok(arms)
}

/// Table 1 rows of the demo, one per arm and method.
pub fn demo_rows(arms: &[DemoArm]) -> Vec<Table1Row> {
    let mut rows = Vec::new();
    for a in arms {
        for r in &a.reports {
            let m = if r.model.contains("rendered") {
                "lm, rendered"
            } else {
                method_name(r.calibration.solver.method)
            };
            rows.push(Table1Row {
                label: format!("{} ({m})", a.arm),
                train_before: r.train.before,
                test_before: r.test.map(|t| t.before),
                train_after: r.train.after,
                test_after: r.test.map(|t| t.after),
                floor: r.noise_floor,
                vs_truth: r.vs_truth,
            });
        }
    }
    rows
}

/// Mean of a statistic over arms (for summaries).
pub fn mean_of(stats: &[ErrorStats]) -> f64 {
    stats.iter().map(|s| s.mean_mm).sum::<f64>() / stats.len().max(1) as f64
}

/// Writes each arm's reports (`arm<i>-<method>/`), `grasp.json`, and the HTML report; returns the page.
pub fn write_demo(
    arms: &[DemoArm],
    table: &crate::grasp::GraspTable,
    out: &std::path::Path,
) -> Result<std::path::PathBuf, PipelineError> {
    for a in arms {
        for (k, (r, res)) in a.reports.iter().zip(&a.residuals).enumerate() {
            // The third report of an arm is the calibration from rendered frames.
            let d = out.join(format!(
                "arm{}-{}{}",
                a.arm,
                method_name(r.calibration.solver.method),
                if k >= 2 { "-rendered" } else { "" }
            ));
            crate::calibrate::write(r, &d)?;
            crate::report::write_residuals(&d, res)?;
        }
    }
    let gpath = out.join("grasp.json");
    let text = serde_json::to_string_pretty(table).map_err(|e| PipelineError::Json {
        path: gpath.clone(),
        message: e.to_string(),
    })?;
    std::fs::write(&gpath, text).map_err(crate::error::io_err(&gpath))?;
    crate::report::write_report(out)
}
