//! The `demo`: simulated Manus arms as in the seed (500 train + 500 test each; the CLI's arms have
//! real-arm physics, [`armcal_sim::Tolerances::seed_like_physics`]), calibrated with the seed's method
//! (geometry only) and with armcal's default (LM, terms beyond geometry chosen from the data) against
//! the noise floor and the noise-free truth; then, per arm, planned
//! poses captured on the simulated rig (rendered frames through the whole vision chain, the same
//! capture as `armcal capture --rig sim`) and calibrated; then the grasping experiment on the
//! simulated rig (the same loop as `armcal grasp`). The arms run in parallel; each is seeded alone,
//! so the results do not depend on the threads.

use std::path::{Path, PathBuf};

use armcal_calib::{CalibOptions, Method, SelectOptions};
use armcal_kinematics::{Dataset, Kinematics, Model};
use armcal_sim::{SimConfig, Tolerances, simulate_robot};
use serde::{Deserialize, Serialize};

use crate::calibrate::{CalibrationReport, method_name, run_selecting};
use crate::capture::{CaptureConfig, run_capture};
use crate::error::{PipelineError, io_err};
use crate::grasp::{GraspConfig, GraspOutcome, GraspTable, Verdict, park_pose_on, run_grasp};
use crate::plan::{PlanConfig, plan_on_bench};
use crate::report::Residuals;
use crate::rig::{Rig, RigOptions, RigSpec, SimRigSpec, SimTruthSource};
use crate::session::{Session, Status};
use crate::tables::Table1Row;

/// Settings of the demo.
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// The simulated arms, their bench and their datasets.
    pub sim: SimConfig,
    /// Number of arms.
    pub arms: usize,
    /// Planned poses captured on the simulated rig per arm (0: skip the capture; the grasping
    /// experiment then finds the cube with the noise model).
    pub frames: usize,
    /// The grasping experiment.
    pub grasp: GraspConfig,
}

/// Which calibration of an arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunKind {
    /// The seed's method on the noise-model dataset.
    Paper,
    /// `lm` on the noise-model dataset.
    Lm,
    /// `lm` on the rendered capture of planned poses.
    LmRendered,
}

impl RunKind {
    /// The label in Table 1.
    pub fn label(self) -> &'static str {
        match self {
            RunKind::Paper => "paper",
            RunKind::Lm => "lm",
            RunKind::LmRendered => "lm, rendered",
        }
    }

    /// The suffix of the run's folder (`arm<i>-<suffix>`).
    pub fn folder(self) -> &'static str {
        match self {
            RunKind::Paper => "paper",
            RunKind::Lm => "lm",
            RunKind::LmRendered => "lm-rendered",
        }
    }
}

/// One calibration of one arm.
#[derive(Debug, Clone)]
pub struct DemoRun {
    /// Which.
    pub kind: RunKind,
    /// Its report.
    pub report: CalibrationReport,
    /// Its per-measurement test errors before and after.
    pub residuals: Residuals,
}

/// One arm of the demo.
#[derive(Debug, Clone)]
pub struct DemoArm {
    /// Arm number (1-based).
    pub arm: usize,
    /// The calibrations.
    pub runs: Vec<DemoRun>,
    /// The grasping experiment with the nominal and the last calibrated model.
    pub grasp: GraspOutcome,
}

/// What the demo made.
#[derive(Debug, Clone)]
pub struct DemoResult {
    /// Per arm.
    pub arms: Vec<DemoArm>,
    /// Table 1.
    pub rows: Vec<Table1Row>,
    /// Table 2.
    pub grasp: GraspTable,
    /// The HTML report.
    pub html: PathBuf,
}

/// Runs the demo (see the module docs) and writes everything into `out`: each run's report folder
/// (`arm<i>-<kind>/`), each arm's capture session (`arm<i>-capture/`), `grasp.json` and the HTML
/// report. `progress` is told each finished step.
pub fn run_demo(
    nominal: &Model,
    cfg: &DemoConfig,
    out: &Path,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<DemoResult, PipelineError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let results: Vec<Result<DemoArm, PipelineError>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..cfg.arms)
            .map(|i| {
                let job = ArmJob {
                    nominal,
                    cfg,
                    arm: i + 1,
                    out,
                    progress,
                };
                s.spawn(move || demo_arm(&job))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(PipelineError::InvalidInput {
                        reason: "a demo arm's thread panicked".into(),
                    })
                })
            })
            .collect()
    });
    let arms = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    let rows = arms
        .iter()
        .flat_map(|a| {
            a.runs.iter().map(move |r| {
                Table1Row::from_report(format!("{} ({})", a.arm, r.kind.label()), &r.report)
            })
        })
        .collect();
    let grasp = GraspTable {
        arms: arms.iter().map(|a| a.grasp.clone()).collect(),
    };
    for a in &arms {
        for r in &a.runs {
            let d = out.join(format!("arm{}-{}", a.arm, r.kind.folder()));
            crate::calibrate::write(&r.report, &d)?;
            crate::report::write_residuals(&d, &r.residuals)?;
        }
    }
    grasp.write(out)?;
    let html = crate::report::write_report(out)?;
    Ok(DemoResult {
        arms,
        rows,
        grasp,
        html,
    })
}

/// One arm's share of the demo.
struct ArmJob<'a> {
    nominal: &'a Model,
    cfg: &'a DemoConfig,
    /// Arm number (1-based).
    arm: usize,
    out: &'a Path,
    progress: &'a (dyn Fn(&str) + Sync),
}

impl ArmJob<'_> {
    /// The seed of this arm's rigs and plan.
    fn seed(&self) -> u64 {
        self.cfg.sim.seed.wrapping_add(self.arm as u64 - 1)
    }
}

fn demo_arm(job: &ArmJob<'_>) -> Result<DemoArm, PipelineError> {
    let (nominal, cfg, arm, progress) = (job.nominal, job.cfg, job.arm, job.progress);
    let bench = &cfg.sim.bench;
    let robot = simulate_robot(nominal, &cfg.sim, arm as u64 - 1)?;
    let seed = job.seed();
    let mut runs = Vec::new();
    for (kind, method) in [(RunKind::Paper, Method::Paper), (RunKind::Lm, Method::Lm)] {
        let opts = CalibOptions {
            method,
            ..CalibOptions::default()
        };
        // The seed's method fits geometry; armcal's default chooses the terms beyond it from the data.
        let select = (method == Method::Lm).then(SelectOptions::default);
        let mut report = run_selecting(
            nominal,
            &robot.train,
            Some(&robot.test),
            &opts,
            select.as_ref(),
        )?;
        report.set_truth(crate::evaluate::against_truth(
            &robot.truth,
            &report.calibration.model,
            &robot.test,
        )?);
        progress(&format!(
            "arm {arm} {}: test {:.2} mm (floor {:.2} mm)",
            method_name(method),
            report.test.map_or(f64::NAN, |t| t.after.mean_mm),
            report.noise_floor.map_or(f64::NAN, |f| f.mean_mm)
        ));
        let residuals =
            crate::report::residuals_of(nominal, &report.calibration.model, &robot.test, "test")?;
        runs.push(DemoRun {
            kind,
            report,
            residuals,
        });
    }
    if cfg.frames > 0 {
        runs.push(rendered_run(job, &robot.truth, &robot.test)?);
    }
    let calibrated = runs
        .last()
        .map_or_else(|| nominal.clone(), |r| r.report.calibration.model.clone());
    // The cube is found in rendered frames when the demo renders, else by the noise model.
    let spec = SimRigSpec {
        truth: SimTruthSource::Model(robot.truth.clone()),
        start: Some(park_pose_on(bench, nominal)),
        render: cfg.frames > 0,
        ..SimRigSpec::new(nominal, bench.clone(), seed)
    };
    let mut rig = Rig::open(
        &RigSpec::Sim(Box::new(spec)),
        &RigOptions::grasp(&calibrated),
    )?;
    // What became of the attempts that did not grasp, per model, in words.
    let mut failures: [std::collections::BTreeMap<&'static str, usize>; 2] = Default::default();
    let mut first_refusal: Option<String> = None;
    let grasp = run_grasp(
        &mut rig,
        nominal,
        &calibrated,
        arm,
        &cfg.grasp,
        &mut |_| true,
        &mut |a| {
            let kind = match &a.verdict {
                Verdict::Grasped => return,
                Verdict::Missed => "missed",
                Verdict::NoPlan => "no plan",
                Verdict::CubeNotSeen(_) => "cube not seen",
                Verdict::Refused(r) => {
                    first_refusal.get_or_insert_with(|| r.clone());
                    "refused"
                }
            };
            if let Some(f) = failures.get_mut(a.model) {
                *f.entry(kind).or_default() += 1;
            }
        },
    )?;
    let words = |f: &std::collections::BTreeMap<&'static str, usize>| {
        f.iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    progress(&format!(
        "arm {arm} grasping: {}/{} nominal ({}), {}/{} calibrated ({})",
        grasp.nominal_successes,
        grasp.attempts,
        words(&failures[0]),
        grasp.calibrated_successes,
        grasp.attempts,
        words(&failures[1])
    ));
    if let Some(r) = first_refusal {
        progress(&format!("arm {arm} grasping: the first refusal: {r}"));
    }
    Ok(DemoArm { arm, runs, grasp })
}

/// Planned poses captured on the simulated rig with rendered frames (session `arm<i>-capture/`),
/// calibrated with `lm` and checked against the truth at the test joint states.
fn rendered_run(job: &ArmJob<'_>, truth: &Model, test: &Dataset) -> Result<DemoRun, PipelineError> {
    let (nominal, cfg, arm, progress) = (job.nominal, job.cfg, job.arm, job.progress);
    let bench = &cfg.sim.bench;
    let seed = job.seed();
    let truth = bench.with_pattern_tool(truth);
    // Plan: informative poses among those the bench predicts fully visible and unhidden. The planner
    // assumes a typically built arm (the default tolerances), not the demo's far-off ones: margins
    // for ±7° joint zeros would leave almost no pose in view.
    let mut pcfg = PlanConfig::for_bench(bench);
    pcfg.max_poses = cfg.frames;
    pcfg.min_poses = cfg.frames;
    pcfg.min_relative_gain = 0.0;
    pcfg.seed = seed;
    let plan = plan_on_bench(nominal, bench, &pcfg, Some(&Tolerances::default()))?;
    let spec = SimRigSpec {
        truth: SimTruthSource::Model(truth.clone()),
        ..SimRigSpec::new(nominal, bench.clone(), seed)
    };
    let mut rig = Rig::open(&RigSpec::Sim(Box::new(spec)), &RigOptions::capture(nominal))?;
    let dir = job.out.join(format!("arm{arm}-capture"));
    if dir.exists() {
        // The demo's own session folder from an earlier run.
        std::fs::remove_dir_all(&dir).map_err(io_err(&dir))?;
    }
    let mut session = Session::create(&dir, &plan.poses)?;
    // The true arm, as `capture --rig sim` writes it, so that the demo's arms can be checked again
    // (`armcal grasp --truth`, `armcal evaluate`).
    crate::atomic::write_atomic(
        &dir.join("truth.toml"),
        armcal_kinematics::model_to_toml(&truth).as_bytes(),
    )?;
    // One frame per pose, as the seed measured.
    let ccfg = CaptureConfig {
        frames_per_pose: 1,
        retreat: Some(rig.home.clone()),
        ..CaptureConfig::default()
    };
    let summary = run_capture(&mut rig, &mut session, &ccfg, &mut |_| {})?;
    let mut rejections: Vec<(String, usize)> = Vec::new();
    for r in session
        .records()
        .iter()
        .filter(|r| r.status == Status::Rejected)
    {
        let key = r.rejection.as_ref().map_or_else(|| "?".into(), |r| r.key());
        match rejections.iter_mut().find(|(k, _)| *k == key) {
            Some((_, n)) => *n += 1,
            None => rejections.push((key, 1)),
        }
    }
    let data = session.dataset(true);
    progress(&format!(
        "arm {arm} rendered: {} frames, {} measured, rejected {rejections:?}",
        summary.accepted + summary.rejected,
        data.len()
    ));
    let test_truth = crate::evaluate::noise_free(&Kinematics::new(&truth)?, test)?;
    let mut report = run_selecting(
        nominal,
        &data,
        Some(&test_truth),
        &CalibOptions::default(),
        Some(&SelectOptions::default()),
    )?;
    report.vs_truth = report.test.map(|t| t.after);
    progress(&format!(
        "arm {arm} rendered lm: vs truth {:.2} mm (uncalibrated {:.2} mm)",
        report.test.map_or(f64::NAN, |t| t.after.mean_mm),
        report.test.map_or(f64::NAN, |t| t.before.mean_mm)
    ));
    let residuals =
        crate::report::residuals_of(nominal, &report.calibration.model, &test_truth, "test")?;
    Ok(DemoRun {
        kind: RunKind::LmRendered,
        report,
        residuals,
    })
}
