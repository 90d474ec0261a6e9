//! Integration tests of the planning, capture and session stages on the simulated rig.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod planning;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use armcal_calib::{CalibOptions, calibrate, evaluate};
use armcal_hw::{HwError, OnFault};
use armcal_kinematics::{Kinematics, Model, builtin};
use armcal_pipeline::PipelineError;
use armcal_pipeline::capture::RejectReason;
use armcal_pipeline::capture::{CaptureConfig, CaptureEnd, run_capture};
use armcal_pipeline::plan::{
    Criterion, Plan, PlanConfig, plan_on_bench, plan_poses, predicted_mean_position_std_mm,
};
use armcal_pipeline::rig::{Rig, RigOptions, RigSpec, Sensor, SimRigSpec};
use armcal_pipeline::session::{LOG_FILE, Session, Status, read_log};
use armcal_sim::measure::measure_states;
use armcal_sim::{Bench, SimConfig, Tolerances, simulate_robot};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Kill-and-resume rounds.
const KILL_TRIALS: u64 = 20;
/// The kill comes this many milliseconds after the start, uniformly (the brief's 5–200 ms).
const KILL_AFTER_MS: (u64, u64) = (5, 200);
/// Real time per simulated frame in the child, so that a capture lasts longer than the latest kill.
const CHILD_FRAME_DELAY_MS: u64 = 2;
/// At least this many kills must land mid-capture, or the test proves nothing.
const MIN_MID_CAPTURE_KILLS: usize = 10;
/// Poses in the kill test's plan.
const KILL_PLAN_POSES: usize = 40;

fn small_plan(nominal: &Model, n: usize, seed: u64) -> Plan {
    let mut cfg = PlanConfig::for_bench(&Bench::default());
    cfg.n_candidates = 500;
    cfg.max_poses = n;
    cfg.min_relative_gain = 0.0;
    cfg.seed = seed;
    plan_poses(nominal, &cfg).unwrap()
}

/// The newline-terminated lines of the log, as bytes.
fn complete_lines(path: &Path) -> Vec<Vec<u8>> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    bytes[..end]
        .split_inclusive(|&b| b == b'\n')
        .map(<[u8]>::to_vec)
        .collect()
}

/// Poses start here in the rigs of these tests: upper arm up.
const START: [f64; 5] = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];

/// A noise-model rig (10 % of frames lost) of a true robot from `robot_seed`, servos seeded by `seed`,
/// each reading taking `frame_delay` of real time.
fn noise_model_rig(robot_seed: u64, seed: u64, frame_delay: Duration) -> Rig {
    let nominal = builtin("manus").unwrap();
    let mut bench = Bench::default();
    bench.noise.reject_probability = 0.1;
    let spec = SimRigSpec {
        truth: armcal_pipeline::rig::SimTruthSource::Perturbed {
            seed: robot_seed,
            tolerances: Tolerances::default(),
        },
        start: Some(START.to_vec()),
        render: false,
        frame_delay,
        ..SimRigSpec::new(&nominal, bench, seed)
    };
    Rig::open(
        &RigSpec::Sim(Box::new(spec)),
        &RigOptions::capture(&nominal),
    )
    .unwrap()
}

/// The session folder a child process resumes (set by the SIGKILL test for its children).
const CHILD_SESSION_ENV: &str = "ARMCAL_TEST_CHILD_SESSION";
/// The child's servo seed.
const CHILD_SEED_ENV: &str = "ARMCAL_TEST_CHILD_SEED";

/// Resumes the capture session in `dir` on the noise-model rig and runs it to the end; returns the
/// records then in the log.
fn resume_to_the_end(dir: &Path, seed: u64) -> usize {
    let mut rig = noise_model_rig(5, seed, Duration::from_millis(CHILD_FRAME_DELAY_MS));
    let (mut session, _) = Session::resume(dir).unwrap();
    let cfg = CaptureConfig {
        retreat: Some(START.to_vec()),
        ..CaptureConfig::default()
    };
    let summary = run_capture(&mut rig, &mut session, &cfg, &mut |_| {}).unwrap();
    assert_eq!(summary.end, CaptureEnd::Completed);
    session.records().len()
}

/// The SIGKILL test's child process: this test binary run with only this test, resuming the session
/// its parent names. Run alone, it resumes a session of its own and checks that it is completed.
#[test]
fn capture_child() {
    match (
        std::env::var(CHILD_SESSION_ENV),
        std::env::var(CHILD_SEED_ENV),
    ) {
        (Ok(dir), Ok(seed)) => {
            resume_to_the_end(Path::new(&dir), seed.parse().unwrap());
        }
        _ => {
            let nominal = builtin("manus").unwrap();
            let plan = small_plan(&nominal, 6, 7);
            let dir = tempfile::tempdir().unwrap();
            drop(Session::create(dir.path(), &plan.poses).unwrap());
            assert_eq!(resume_to_the_end(dir.path(), 1), plan.poses.len());
        }
    }
}

fn run_child(dir: &Path, trial: u64) -> std::process::Child {
    Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "capture_child", "--test-threads", "1"])
        .env(CHILD_SESSION_ENV, dir)
        .env(CHILD_SEED_ENV, trial.to_string())
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn sigkill_at_random_moments_loses_no_accepted_record_and_resume_completes() {
    let nominal = builtin("manus").unwrap();
    let plan = small_plan(&nominal, KILL_PLAN_POSES, 7);
    let n = plan.poses.len();
    let root = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let (mut before_first, mut mid, mut after_end, mut torn_real, mut torn_added) = (0, 0, 0, 0, 0);
    let mut accepted_total = 0;
    let mut at_kill = Vec::new();
    for trial in 0..KILL_TRIALS {
        let dir = root.path().join(format!("trial{trial}"));
        drop(Session::create(&dir, &plan.poses).unwrap());
        let mut child = run_child(&dir, trial);
        std::thread::sleep(Duration::from_millis(
            rng.random_range(KILL_AFTER_MS.0..=KILL_AFTER_MS.1),
        ));
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();
        let log = dir.join(LOG_FILE);
        // Every complete line parses; indices are unique; accepted records are whole.
        let contents = read_log(&log).unwrap();
        if contents.torn_bytes > 0 {
            torn_real += 1;
        }
        let mut seen = BTreeMap::new();
        for r in &contents.records {
            assert!(
                seen.insert(r.index, ()).is_none(),
                "trial {trial}: pose {} twice",
                r.index
            );
            if r.status == Status::Accepted {
                assert!(r.position_m.is_some() && r.covariance.is_some() && r.q_read.is_some());
            }
        }
        at_kill.push(contents.records.len());
        match contents.records.len() {
            0 => before_first += 1,
            k if k < n => mid += 1,
            _ => after_end += 1,
        }
        let before = complete_lines(&log);
        let accepted_before: Vec<usize> = contents
            .records
            .iter()
            .filter(|r| r.status == Status::Accepted)
            .map(|r| r.index)
            .collect();
        // Odd trials: also leave a torn last line, as a kill inside `write_all` would.
        if trial % 2 == 1 && contents.records.len() < n {
            let mut f = std::fs::OpenOptions::new().append(true).open(&log).unwrap();
            f.write_all(br#"{"index":3,"q_commanded":[0.1,"#).unwrap();
            torn_added += 1;
        }
        // Resume to completion.
        let status = run_child(&dir, 100 + trial).wait().unwrap();
        assert!(status.success(), "trial {trial}: resume failed");
        let after = read_log(&log).unwrap();
        assert_eq!(
            after.torn_bytes, 0,
            "trial {trial}: torn tail left after resume"
        );
        let mut indices: Vec<usize> = after.records.iter().map(|r| r.index).collect();
        indices.sort_unstable();
        assert_eq!(
            indices,
            (0..n).collect::<Vec<_>>(),
            "trial {trial}: each plan index exactly once"
        );
        let lines_after = complete_lines(&log);
        assert_eq!(
            &lines_after[..before.len()],
            &before[..],
            "trial {trial}: earlier records changed"
        );
        for i in &accepted_before {
            assert!(
                after
                    .records
                    .iter()
                    .any(|r| r.index == *i && r.status == Status::Accepted)
            );
        }
        accepted_total += after
            .records
            .iter()
            .filter(|r| r.status == Status::Accepted)
            .count();
    }
    println!(
        "{KILL_TRIALS} SIGKILLs (records at the kill: {at_kill:?}): {before_first} before the first record, {mid} mid-capture, {after_end} after the end; \
         torn last lines: {torn_real} from the kills, {torn_added} appended on purpose; all resumed to {n} records \
         ({accepted_total} accepted in total)"
    );
    assert!(
        mid >= MIN_MID_CAPTURE_KILLS,
        "only {mid} kills landed mid-capture"
    );
}

#[test]
fn stop_flag_interrupts_and_resume_finishes_without_repeats() {
    /// Records before the stop is requested.
    const STOP_AFTER: usize = 10;
    let nominal = builtin("manus").unwrap();
    let plan = small_plan(&nominal, 30, 9);
    let n = plan.poses.len();
    let mut rig = noise_model_rig(11, 12, Duration::ZERO);
    let dir = tempfile::tempdir().unwrap();
    let ccfg = CaptureConfig {
        retreat: Some(START.to_vec()),
        ..CaptureConfig::default()
    };
    let mut session = Session::create(dir.path(), &plan.poses).unwrap();
    let stop = rig.stop.clone();
    let mut last = None;
    let summary = run_capture(&mut rig, &mut session, &ccfg, &mut |p| {
        if p.done == STOP_AFTER {
            stop.request_stop();
        }
        last = Some(p.clone());
    })
    .unwrap();
    assert_eq!(summary.end, CaptureEnd::Stopped);
    assert_eq!(summary.recorded_now, STOP_AFTER);
    let p = last.unwrap();
    assert_eq!(
        (p.done, p.total, p.accepted + p.rejected),
        (STOP_AFTER, n, STOP_AFTER)
    );
    let first: Vec<_> = session.records().to_vec();
    drop(session);

    rig.stop.clear();
    let (mut session, report) = Session::resume(dir.path()).unwrap();
    assert_eq!((report.records, report.truncated_bytes), (STOP_AFTER, 0));
    let summary = run_capture(&mut rig, &mut session, &ccfg, &mut |_| {}).unwrap();
    assert_eq!(
        (summary.end, summary.recorded_now, summary.remaining),
        (CaptureEnd::Completed, n - STOP_AFTER, 0)
    );
    assert_eq!(&session.records()[..STOP_AFTER], &first[..]);
    let mut indices: Vec<usize> = session.records().iter().map(|r| r.index).collect();
    indices.sort_unstable();
    assert_eq!(indices, (0..n).collect::<Vec<_>>());
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    for r in session
        .records()
        .iter()
        .filter(|r| r.status == Status::Rejected)
    {
        *reasons
            .entry(r.reason.clone().unwrap_or_default())
            .or_default() += 1;
    }
    println!(
        "{n} poses: {} accepted, {} rejected {reasons:?}",
        summary.accepted, summary.rejected
    );

    // The exported dataset calibrates: the true robot's error shrinks on the planned poses.
    let csv = dir.path().join("dataset.csv");
    assert_eq!(
        session.export_dataset(&csv, true).unwrap(),
        summary.accepted
    );
    let data = armcal_kinematics::read_dataset(&csv, Some(nominal.n_joints())).unwrap();
    let cal = calibrate(&nominal, &data, None, &CalibOptions::default()).unwrap();
    println!(
        "calibrated on {} captured poses: train mean {:.3} mm -> {:.3} mm",
        data.len(),
        cal.train.before.mean_mm,
        cal.train.after.mean_mm
    );
    assert!(cal.train.after.mean_mm < 0.5 * cal.train.before.mean_mm);
}

/// Planned poses in the rendered-capture test (`armcal capture --rig sim` takes 500; see the note).
const RENDERED_POSES: usize = 100;
/// Share of planned poses that must give a measurement (the brief's acceptance).
const MIN_ACCEPTED_FRACTION: f64 = 0.95;
/// Mean distance of the calibrated model to the noise-free truth, mm, after a rendered capture of
/// `RENDERED_POSES` poses with the joints read back (the calibration issue reaches 0.14–0.19 mm with
/// 500 noise-model measurements).
const RENDERED_VS_TRUTH_MM: f64 = 0.2;

/// `armcal capture --rig sim` in small: poses planned with the uncertainty-aware visibility check,
/// every frame rendered (board, pattern, arm) and detected, the read-back joints exported, then a
/// calibration checked against the true robot.
#[test]
fn rendered_capture_of_planned_poses_is_accepted_and_calibrates_to_the_truth() {
    let nominal = builtin("manus").unwrap();
    let bench = Bench::default();
    let mut pcfg = PlanConfig::for_bench(&bench);
    pcfg.max_poses = RENDERED_POSES;
    pcfg.min_poses = RENDERED_POSES;
    pcfg.min_relative_gain = 0.0;
    pcfg.n_candidates = 4000;
    pcfg.seed = 3;
    let plan = plan_on_bench(&nominal, &bench, &pcfg, Some(&Tolerances::default())).unwrap();
    assert_eq!(plan.poses.len(), RENDERED_POSES);
    let spec = SimRigSpec {
        start: Some(START.to_vec()),
        ..SimRigSpec::new(&nominal, bench, 11)
    };
    let mut rig = Rig::open(
        &RigSpec::Sim(Box::new(spec)),
        &RigOptions::capture(&nominal),
    )
    .unwrap();
    let truth = rig.truth.as_ref().unwrap().model().clone();
    let dir = tempfile::tempdir().unwrap();
    let mut session = Session::create(dir.path(), &plan.poses).unwrap();
    let ccfg = CaptureConfig {
        retreat: Some(START.to_vec()),
        ..CaptureConfig::default()
    };
    let summary = run_capture(&mut rig, &mut session, &ccfg, &mut |_| {}).unwrap();
    assert_eq!(summary.end, CaptureEnd::Completed);
    let accepted = summary.accepted as f64 / RENDERED_POSES as f64;
    let data = session.dataset(true);
    // The true robot at random joint states inside the limits, noise-free.
    let kt = Kinematics::new(&truth).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let sampler = armcal_kinematics::JointSampler::new(&nominal);
    let test_truth = armcal_kinematics::Dataset {
        measurements: (0..200)
            .map(|_| {
                let q = sampler.sample(&mut rng);
                let p = kt.tool_position(&q).unwrap();
                armcal_kinematics::Measurement::position(q, p)
            })
            .collect(),
    };
    let cal = calibrate(&nominal, &data, Some(&test_truth), &CalibOptions::default()).unwrap();
    let t = cal.test.unwrap();
    println!(
        "rendered capture: {}/{RENDERED_POSES} accepted; vs truth {:.3} mm before, {:.3} mm after calibration",
        summary.accepted, t.before.mean_mm, t.after.mean_mm
    );
    assert!(accepted >= MIN_ACCEPTED_FRACTION, "{accepted:.3} accepted");
    assert!(
        t.after.mean_mm <= RENDERED_VS_TRUTH_MM,
        "{:.3} mm",
        t.after.mean_mm
    );
}

/// A noise-model rig (10 % of frames lost) with a small plan of `n` poses.
fn rig_with_plan(n: usize, failure: f64, options: &RigOptions) -> (Rig, Vec<Vec<f64>>) {
    let nominal = builtin("manus").unwrap();
    let mut bench = Bench::default();
    bench.servos.move_failure_probability = failure;
    bench.noise.reject_probability = 0.1;
    let mut pc = PlanConfig::for_bench(&bench);
    pc.n_candidates = 300;
    pc.max_poses = n;
    pc.min_relative_gain = 0.0;
    let plan = plan_poses(&nominal, &pc).unwrap();
    let spec = SimRigSpec {
        start: Some(vec![0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]),
        render: false,
        ..SimRigSpec::new(&nominal, bench, 3)
    };
    let rig = Rig::open(&RigSpec::Sim(Box::new(spec)), options).unwrap();
    (rig, plan.poses)
}

#[test]
fn failed_moves_are_rejected_records_and_the_capture_goes_on() {
    let nominal = builtin("manus").unwrap();
    let (mut rig, poses) = rig_with_plan(5, 1.0, &RigOptions::capture(&nominal));
    let dir = tempfile::tempdir().unwrap();
    let mut session = Session::create(dir.path(), &poses).unwrap();
    let summary = run_capture(
        &mut rig,
        &mut session,
        &CaptureConfig::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(
        (summary.end, summary.rejected, summary.accepted),
        (CaptureEnd::Completed, 5, 0)
    );
    for r in session.records() {
        assert!(
            matches!(r.rejection, Some(RejectReason::MoveFailed { .. })),
            "{r:?}"
        );
        assert!(r.reason.as_deref().unwrap_or("").starts_with("move failed"));
        assert!(r.q_read.is_none());
    }
    assert!(rig.truth.unwrap().arm.torque_on(), "held, not relaxed");
}

#[test]
fn a_measurement_error_stops_the_capture_and_puts_the_arm_safe() {
    let nominal = builtin("manus").unwrap();
    for (on_fault, torque_on) in [(OnFault::Hold, true), (OnFault::Relax, false)] {
        let options = RigOptions {
            on_fault,
            ..RigOptions::capture(&nominal)
        };
        let (mut rig, poses) = rig_with_plan(4, 0.0, &options);
        // Three black frames (one pose's worth, rejected), then the camera is unplugged.
        let black = armcal_hw::Frame::new(4, 4, vec![0; 48], 0.0).unwrap();
        rig.sensor = Sensor::Camera(Box::new(armcal_hw::FakeCamera::new(vec![black; 3])));
        let dir = tempfile::tempdir().unwrap();
        let mut session = Session::create(dir.path(), &poses).unwrap();
        let r = run_capture(
            &mut rig,
            &mut session,
            &CaptureConfig::default(),
            &mut |_| {},
        );
        assert!(
            matches!(r, Err(PipelineError::Hw(HwError::NoFrame))),
            "{r:?}"
        );
        assert_eq!(
            session.records().len(),
            1,
            "the pose measured before the error is kept"
        );
        assert!(matches!(
            session.records()[0].rejection,
            Some(RejectReason::Vision { .. })
        ));
        assert_eq!(rig.truth.as_ref().unwrap().arm.torque_on(), torque_on);
    }
}

#[test]
fn a_small_plan_is_captured_and_exported() {
    let nominal = builtin("manus").unwrap();
    let (mut rig, poses) = rig_with_plan(
        12,
        armcal_sim::ServoModel::default().move_failure_probability,
        &RigOptions::capture(&nominal),
    );
    let dir = tempfile::tempdir().unwrap();
    let mut session = Session::create(dir.path(), &poses).unwrap();
    let cfg = CaptureConfig {
        retreat: Some(rig.home.clone()),
        ..CaptureConfig::default()
    };
    let mut seen = 0;
    let summary = run_capture(&mut rig, &mut session, &cfg, &mut |_| seen += 1).unwrap();
    assert_eq!(summary.end, CaptureEnd::Completed);
    assert_eq!(summary.accepted + summary.rejected, poses.len());
    assert_eq!(seen, poses.len());
    // The rate is in the simulated rig's time: no faster than the servos' top speed allows for the
    // moves through the poses reached (each joint's largest difference; a failed move stops short),
    // and not three times slower than those moves with a full settling at each pose.
    let servos = &rig.truth.as_ref().unwrap().bench.servos;
    let mut path = vec![rig.home.clone()];
    path.extend(
        session
            .records()
            .iter()
            .filter(|r| r.status == armcal_pipeline::session::Status::Accepted)
            .map(|r| poses[r.index].clone()),
    );
    let reached = path.len() - 1;
    let shortest_s: f64 = path
        .windows(2)
        .map(|w| {
            let d = w[0].iter().zip(&w[1]).map(|(a, b)| (a - b).abs());
            d.fold(0.0, f64::max) / servos.max_speed_rad_s
        })
        .sum::<f64>();
    let settled_s = shortest_s + reached as f64 * servos.settle_time.as_secs_f64();
    assert!(summary.simulated_time);
    assert!(
        summary.rig_time_s >= shortest_s && summary.rig_time_s < 3.0 * settled_s,
        "rig time {:.1} s against at least {shortest_s:.1} s",
        summary.rig_time_s
    );
    println!(
        "{} poses in {:.1} s of simulated rig time: {:.1} per minute",
        summary.recorded_now,
        summary.rig_time_s,
        summary.records_per_min()
    );
    assert!(
        summary.accepted > poses.len() / 2,
        "{summary:?} {:?}",
        session.records()
    );
    let n = session
        .export_dataset(&dir.path().join("dataset.csv"), true)
        .unwrap();
    assert_eq!(n, summary.accepted);
    // Every pose reached records the direction each joint approached it from, as the arm itself
    // followed it (the last pose: nothing moves after it), and the dataset carries them.
    let last = session
        .records()
        .iter()
        .filter(|r| r.approach_dirs.is_some())
        .max_by_key(|r| r.index)
        .unwrap();
    let truth = rig.truth.as_ref().unwrap();
    assert_eq!(
        last.approach_dirs.as_ref().unwrap(),
        &truth.arm.approach_dirs()
    );
    let data = armcal_kinematics::read_dataset(&dir.path().join("dataset.csv"), Some(5)).unwrap();
    assert!(data.has_dirs());
    let moved = data
        .measurements
        .iter()
        .flat_map(|m| m.dirs.clone().unwrap())
        .filter(|d| d.abs() == 1.0)
        .count();
    assert!(moved > 3 * 5 * n / 4, "{moved} of {}", 5 * n);
}

#[test]
fn one_sided_capture_approaches_every_pose_from_below_and_says_so() {
    let nominal = builtin("manus").unwrap();
    let (mut rig, poses) = rig_with_plan(12, 0.0, &RigOptions::capture(&nominal));
    let dir = tempfile::tempdir().unwrap();
    let mut session = Session::create(dir.path(), &poses).unwrap();
    let cfg = CaptureConfig {
        retreat: Some(rig.home.clone()),
        one_side_rad: Some(3f64.to_radians()),
        ..CaptureConfig::default()
    };
    let summary = run_capture(&mut rig, &mut session, &cfg, &mut |_| {}).unwrap();
    assert_eq!(summary.end, CaptureEnd::Completed);
    // Approach points below the lower limit are refused and those poses approached directly: the
    // summary counts the others, and the arm's own directions agree with the last record's.
    assert!(summary.from_below >= poses.len() * 2 / 3, "{summary:?}");
    let last = session
        .records()
        .iter()
        .filter(|r| r.approach_dirs.is_some())
        .max_by_key(|r| r.index)
        .unwrap();
    let truth = rig.truth.as_ref().unwrap();
    assert_eq!(
        last.approach_dirs.as_ref().unwrap(),
        &truth.arm.approach_dirs()
    );
    for r in session.records() {
        if let Some(d) = &r.approach_dirs {
            assert!(
                d.iter().all(|&v| v == 1.0 || v == -1.0 || v == 0.0),
                "{d:?}"
            );
        }
    }
}

/// Poses of the JPEG capture test.
const JPEG_POSES: usize = 6;

/// A bench whose webcam sends q85 4:2:0 JPEG (as webcams send MJPEG): the frames reach the vision
/// stage with their chroma subsampling, `--save-frames` keeps the files the camera sent, and
/// measuring a kept file again (as `armcal detect` does, with the file's subsampling) gives exactly
/// the position the capture recorded.
#[test]
fn jpeg_frames_are_measured_with_their_chroma_and_kept_as_sent() {
    use armcal_sim::render::{ChromaSubsampling, JpegSettings};
    use armcal_vision::decode::{ChromaSampling, chroma_sampling};
    let nominal = builtin("manus").unwrap();
    let mut bench = Bench::default();
    bench.render.webcam.jpeg = Some(JpegSettings {
        quality: 85,
        subsampling: ChromaSubsampling::S420,
    });
    let mut pcfg = PlanConfig::for_bench(&bench);
    pcfg.max_poses = JPEG_POSES;
    pcfg.min_poses = JPEG_POSES;
    pcfg.min_relative_gain = 0.0;
    pcfg.seed = 4;
    let plan = plan_on_bench(&nominal, &bench, &pcfg, Some(&Tolerances::default())).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    let options = RigOptions {
        save_frames: Some(frames.clone()),
        ..RigOptions::capture(&nominal)
    };
    let spec = SimRigSpec {
        start: Some(START.to_vec()),
        ..SimRigSpec::new(&nominal, bench.clone(), 12)
    };
    let mut rig = Rig::open(&RigSpec::Sim(Box::new(spec)), &options).unwrap();
    let mut session = Session::create(&dir.path().join("s"), &plan.poses).unwrap();
    let ccfg = CaptureConfig {
        retreat: Some(START.to_vec()),
        frames_per_pose: 1,
        ..CaptureConfig::default()
    };
    let summary = run_capture(&mut rig, &mut session, &ccfg, &mut |_| {}).unwrap();
    assert_eq!(summary.end, CaptureEnd::Completed);
    let mut kept: Vec<_> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    kept.sort();
    assert_eq!(kept.len(), JPEG_POSES, "{kept:?}");
    let vision = armcal_pipeline::rig::VisionSetup::of_bench(&bench);
    let recorded: Vec<_> = session.records().iter().map(|r| r.position_m).collect();
    for (file, recorded) in kept.iter().zip(&recorded) {
        assert_eq!(file.extension().unwrap(), "jpg");
        let bytes = std::fs::read(file).unwrap();
        assert_eq!(
            chroma_sampling(&bytes),
            ChromaSampling::Subsampled {
                horizontal: 2,
                vertical: 2
            }
        );
        let again = armcal_vision::measure::process_frame_file(
            file,
            &vision.camera,
            &vision.board,
            &vision.pattern,
            None,
        )
        .unwrap();
        let again = match again {
            armcal_vision::measure::FrameResult::Accepted(m) => Some([
                m.tool.tool_in_base.x,
                m.tool.tool_in_base.y,
                m.tool.tool_in_base.z,
            ]),
            armcal_vision::measure::FrameResult::Rejected(_) => None,
        };
        assert_eq!(&again, recorded, "{}", file.display());
    }
    let reasons: Vec<_> = session
        .records()
        .iter()
        .filter_map(|r| r.reason.clone())
        .collect();
    println!(
        "JPEG q85 4:2:0 capture: {}/{JPEG_POSES} accepted; rejected: {reasons:?}",
        summary.accepted
    );
    // The rendered-frame acceptance (95 % of good frames) of six poses: all of them.
    assert_eq!(summary.accepted, JPEG_POSES, "rejected: {reasons:?}");
}
