//! The `capture` stage: drive the arm through a plan and log one record per pose.
//!
//! For each pose without a record: move (through the [`Limited`] safety decorator, which refuses targets
//! and paths outside the limits or below the table), wait until settled, measure (several frames → the
//! per-axis median, or one frame passed through), and append the record to the session at once (see
//! [`crate::session`]). A refused or failed move, a pose that does not settle and a measurement the vision
//! rejects are rejected records with their reason as data ([`RejectReason`]), and the capture goes on. A
//! stop request holds the arm and returns [`CaptureEnd::Stopped`]; a measurement error or a failed safe
//! stop holds the arm and returns the error.
//!
//! Each record keeps the direction from which each joint approached the pose ([`Record::approach_dirs`],
//! followed by [`Rig::approach`] over every move commanded), for backlash. With
//! [`CaptureConfig::one_side_rad`] every pose is approached from below on every joint (first to the
//! pose minus that much, then to the pose), the classic way to cancel backlash: it then becomes a
//! constant joint offset, which the geometric calibration fits. A pose whose approach point is refused
//! is approached directly, and its record says so by its directions.
//!
//! Every rig measures the same way ([`crate::rig::Sensor::measure_tool`]): a camera's frame through the
//! vision stage, or, for the simulator's camera-less noise model, the true tool plus camera noise.

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use armcal_hw::{Arm, HwError, Limited, OnFault};
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;
use crate::rig::Rig;

mod outcome;

use crate::session::{Record, ResumeReport, Session, Status, covariance_to_array};
use outcome::combine;
pub use outcome::{MeasureOutcome, RejectReason};

/// Settings of the capture loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaptureConfig {
    /// A pose is settled when every joint reads within this of its target, radians.
    pub settle_tolerance_rad: f64,
    /// Longest wait for settling.
    pub settle_timeout: Duration,
    /// Frames measured per pose (median of the accepted ones; 1 = pass-through).
    pub frames_per_pose: usize,
    /// Tries of a move that fails with a device error before the pose is rejected.
    pub move_attempts: usize,
    /// A safe joint state to pass through when the direct path to a pose is refused.
    pub retreat: Option<Vec<f64>>,
    /// Export joint values read back after settling (otherwise the commanded ones).
    pub use_read_joints: bool,
    /// What to do with the arm at the end.
    pub at_end: OnFault,
    /// Approach every pose from below on every joint, from this far below it (radians, metres for a
    /// prismatic joint); `None` moves straight from the last pose.
    #[serde(default)]
    pub one_side_rad: Option<f64>,
}

impl CaptureConfig {
    /// Default settling tolerance: 1.2°, above a hobby servo's ±0.4° dead band and a 4096-count encoder.
    pub const DEFAULT_SETTLE_TOLERANCE_RAD: f64 = 0.021;
    /// Default settling timeout: 5 s, ten times a hobby servo's settling after a long move.
    pub const DEFAULT_SETTLE_TIMEOUT: Duration = Duration::from_secs(5);
    /// Default frames: 3, the fewest whose median rejects one bad frame.
    pub const DEFAULT_FRAMES_PER_POSE: usize = 3;
    /// Default move tries: 3, a bus that drops one packet in a hundred almost never drops three in a row.
    pub const DEFAULT_MOVE_ATTEMPTS: usize = 3;
}

impl Default for CaptureConfig {
    fn default() -> Self {
        Self {
            settle_tolerance_rad: Self::DEFAULT_SETTLE_TOLERANCE_RAD,
            settle_timeout: Self::DEFAULT_SETTLE_TIMEOUT,
            frames_per_pose: Self::DEFAULT_FRAMES_PER_POSE,
            move_attempts: Self::DEFAULT_MOVE_ATTEMPTS,
            retreat: None,
            use_read_joints: true,
            at_end: OnFault::Hold,
            one_side_rad: None,
        }
    }
}

/// Progress, after each record.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Plan index just recorded.
    pub index: usize,
    /// Its status.
    pub status: Status,
    /// Poses with a record (this run and earlier ones).
    pub done: usize,
    /// Poses in the plan.
    pub total: usize,
    /// Accepted records in the session.
    pub accepted: usize,
    /// Rejected records in the session.
    pub rejected: usize,
    /// Poses per minute of rig time in this run (simulated time on a simulated rig).
    pub rate_per_min: f64,
    /// Estimated time to finish at this rate.
    pub eta: Option<Duration>,
}

/// How a capture run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CaptureEnd {
    /// Every pose has a record.
    Completed,
    /// Stopped on request; resume to continue.
    Stopped,
}

/// The outcome of a capture run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaptureSummary {
    /// How it ended.
    pub end: CaptureEnd,
    /// Records written in this run.
    pub recorded_now: usize,
    /// Accepted records in the session.
    pub accepted: usize,
    /// Rejected records in the session.
    pub rejected: usize,
    /// Poses still without a record.
    pub remaining: usize,
    /// Records (in the session) whose pose every joint approached from below.
    #[serde(default)]
    pub from_below: usize,
    /// How long this run took in the rig's time, seconds: the simulated clock on a simulated rig (its
    /// timing model: moves at the speed and acceleration limits, settling, pauses), the wall clock on
    /// hardware.
    #[serde(default)]
    pub rig_time_s: f64,
    /// Whether `rig_time_s` is simulated time.
    #[serde(default)]
    pub simulated_time: bool,
}

impl CaptureSummary {
    /// Records written per minute of rig time in this run (0 when no time passed).
    pub fn records_per_min(&self) -> f64 {
        per_minute(self.recorded_now, self.rig_time_s)
    }
}

/// `count` per minute of `seconds` (0 when no time passed).
fn per_minute(count: usize, seconds: f64) -> f64 {
    if seconds > 0.0 {
        count as f64 * 60.0 / seconds
    } else {
        0.0
    }
}

fn unix_time() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

pub(crate) fn is_refusal(e: &HwError) -> bool {
    matches!(
        e,
        HwError::OutsideLimits { .. }
            | HwError::BelowTable { .. }
            | HwError::OutsideWorkspace { .. }
            | HwError::NotFinite { .. }
            | HwError::WrongJointCount { .. }
    )
}

/// Either a pose result or the end of the run.
enum Step {
    Record(Box<Record>),
    Stop,
}

/// When a joint state counts as reached: every joint within `tolerance_rad` of it, waited for at most
/// `timeout`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Settle {
    pub tolerance_rad: f64,
    pub timeout: Duration,
}

/// Moves to `q`, retrying device errors; routes through the retreat pose when the direct path is
/// refused, waiting there until the arm has settled (`settle`): the safety layer checks the next move
/// from where the arm is, and a servo still on its way to the retreat pose is somewhere else.
/// `Ok(Ok(via_retreat))` when the move was made (through the retreat pose or not), `Ok(Err(reason))`
/// when it was refused or failed on every try.
pub(crate) fn move_with_retries<A: Arm>(
    arm: &mut Limited<A>,
    q: &[f64],
    attempts: usize,
    retreat: Option<&[f64]>,
    settle: Settle,
) -> Result<Result<bool, RejectReason>, PipelineError> {
    let mut last = RejectReason::MoveFailed {
        message: "no attempt".into(),
    };
    let mut via_retreat = false;
    let mut attempt = 0;
    while attempt < attempts.max(1) {
        attempt += 1;
        let r = match (retreat, via_retreat) {
            (Some(home), true) => arm
                .move_to(home)
                .and_then(|()| arm.wait_settled(home, settle.tolerance_rad, settle.timeout))
                .and_then(|_| arm.move_to(q)),
            _ => arm.move_to(q),
        };
        match r {
            Ok(()) => return Ok(Ok(via_retreat)),
            Err(HwError::Stopped) => return Err(HwError::Stopped.into()),
            Err(e @ HwError::SafeStopFailed { .. }) => return Err(e.into()),
            Err(e) if is_refusal(&e) => {
                let refused = RejectReason::Refused {
                    message: e.to_string(),
                };
                if retreat.is_some() && !via_retreat && arm.check_target(q).is_ok() {
                    via_retreat = true;
                    attempt -= 1;
                    last = refused;
                    continue;
                }
                return Ok(Err(refused));
            }
            Err(e) => {
                last = RejectReason::MoveFailed {
                    message: e.to_string(),
                }
            }
        }
    }
    Ok(Err(last))
}

/// Moves to `q` as [`move_with_retries`] does and follows the joints' approach directions over the
/// moves made (through the retreat pose when it was used): `Ok(Ok(dirs))` with the directions at `q`.
fn move_following(
    rig: &mut Rig,
    q: &[f64],
    cfg: &CaptureConfig,
    settle: Settle,
) -> Result<Result<Vec<f64>, RejectReason>, PipelineError> {
    let retreat = cfg.retreat.as_deref();
    Ok(
        match move_with_retries(&mut rig.arm, q, cfg.move_attempts, retreat, settle)? {
            Ok(via_retreat) => {
                if let (true, Some(home)) = (via_retreat, retreat) {
                    rig.approach.move_to(home);
                }
                Ok(rig.approach.move_to(q))
            }
            Err(reason) => Err(reason),
        },
    )
}

fn capture_pose(
    rig: &mut Rig,
    index: usize,
    q: &[f64],
    cfg: &CaptureConfig,
) -> Result<Step, PipelineError> {
    let mut rec = Record::new(index, q);
    let rejected = |rec: Record, reason: RejectReason| {
        Ok(Step::Record(Box::new(rec.rejected(reason, unix_time()))))
    };
    let settle = Settle {
        tolerance_rad: cfg.settle_tolerance_rad,
        timeout: cfg.settle_timeout,
    };
    if let Some(m) = cfg.one_side_rad {
        let below: Vec<f64> = q.iter().map(|v| v - m.abs()).collect();
        // A refused approach point leaves the arm where it was: the pose is then approached directly.
        match move_following(rig, &below, cfg, settle) {
            Ok(_) => {}
            Err(PipelineError::Hw(HwError::Stopped)) => return Ok(Step::Stop),
            Err(e) => return Err(e),
        }
    }
    match move_following(rig, q, cfg, settle) {
        Ok(Ok(dirs)) => rec.approach_dirs = Some(dirs),
        Ok(Err(reason)) => return rejected(rec, reason),
        Err(PipelineError::Hw(HwError::Stopped)) => return Ok(Step::Stop),
        Err(e) => return Err(e),
    }
    let q_read = match rig
        .arm
        .wait_settled(q, cfg.settle_tolerance_rad, cfg.settle_timeout)
    {
        Ok(q_read) => q_read,
        Err(HwError::Stopped) => return Ok(Step::Stop),
        Err(e @ HwError::SafeStopFailed { .. }) => return Err(e.into()),
        Err(e) => {
            return rejected(
                rec,
                RejectReason::NotSettled {
                    message: e.to_string(),
                },
            );
        }
    };
    let mut frames = Vec::with_capacity(cfg.frames_per_pose.max(1));
    for _ in 0..cfg.frames_per_pose.max(1) {
        frames.push(rig.sensor.measure_tool(&rig.vision, &q_read)?);
    }
    rec.q_read = Some(q_read);
    match combine(frames) {
        MeasureOutcome::Accepted {
            position_m,
            covariance,
            quality,
        } => {
            rec.status = Status::Accepted;
            rec.position_m = Some([position_m.x, position_m.y, position_m.z]);
            rec.covariance = covariance.as_ref().map(covariance_to_array);
            rec.quality = quality;
            rec.time = unix_time();
            Ok(Step::Record(Box::new(rec)))
        }
        MeasureOutcome::Rejected(reason) => rejected(rec, reason),
    }
}

fn put_safe<A: Arm>(arm: &mut Limited<A>, how: OnFault) -> Result<(), HwError> {
    match how {
        OnFault::Hold => arm.hold(),
        OnFault::Relax => arm.relax(),
    }
}

/// Captures every pose of `session` that has no record yet on `rig` (see the module docs); the rig's
/// stop flag also interrupts a move in progress.
pub fn run_capture(
    rig: &mut Rig,
    session: &mut Session,
    cfg: &CaptureConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<CaptureSummary, PipelineError> {
    let pending = session.pending();
    let total = session.plan().len();
    let count = |s: &Session, st: Status| s.records().iter().filter(|r| r.status == st).count();
    let started = rig.now();
    let mut recorded_now = 0;
    let mut end = CaptureEnd::Completed;
    for index in pending {
        if rig.stop.is_stop_requested() {
            end = CaptureEnd::Stopped;
            break;
        }
        let q = session.plan()[index].clone();
        let step = match capture_pose(rig, index, &q, cfg) {
            Ok(s) => s,
            Err(e) => {
                // Limited already held or relaxed the arm after a hardware error; the vision's errors reach here.
                let how = rig.arm.config().on_fault;
                return Err(match put_safe(&mut rig.arm, how) {
                    Ok(()) => e,
                    Err(safe_stop) => PipelineError::SafeStopFailed {
                        original: Box::new(e),
                        safe_stop,
                    },
                });
            }
        };
        let rec = match step {
            Step::Record(r) => *r,
            Step::Stop => {
                end = CaptureEnd::Stopped;
                break;
            }
        };
        let status = rec.status;
        session.append(rec)?;
        recorded_now += 1;
        let done = total - session.pending().len();
        let rate_per_min = per_minute(recorded_now, rig.time_since(started).as_secs_f64());
        let eta = (rate_per_min > 0.0)
            .then(|| Duration::from_secs_f64((total - done) as f64 / rate_per_min * 60.0));
        progress(&Progress {
            index,
            status,
            done,
            total,
            accepted: count(session, Status::Accepted),
            rejected: count(session, Status::Rejected),
            rate_per_min,
            eta,
        });
    }
    let safe_how = if end == CaptureEnd::Stopped {
        rig.arm.config().on_fault
    } else {
        cfg.at_end
    };
    put_safe(&mut rig.arm, safe_how)?;
    let from_below = session
        .records()
        .iter()
        .filter(|r| {
            r.approach_dirs
                .as_ref()
                .is_some_and(|d| d.iter().all(|&v| v > 0.5))
        })
        .count();
    Ok(CaptureSummary {
        end,
        recorded_now,
        accepted: count(session, Status::Accepted),
        rejected: count(session, Status::Rejected),
        remaining: session.pending().len(),
        from_below,
        rig_time_s: rig.time_since(started).as_secs_f64(),
        simulated_time: rig.truth.is_some(),
    })
}

/// A new session for the plan file `plan`, or the session in `dir` resumed (with what was found).
pub fn open_session(
    dir: &Path,
    plan: Option<&Path>,
    resume: bool,
) -> Result<(Session, Option<ResumeReport>), PipelineError> {
    if resume {
        let (s, r) = Session::resume(dir)?;
        return Ok((s, Some(r)));
    }
    let plan = plan.ok_or_else(|| PipelineError::InvalidInput {
        reason: "a new session needs a plan (plan.csv), or resume an existing one".into(),
    })?;
    let poses = crate::plan::read_poses_csv(plan)?;
    if poses.is_empty() {
        return Err(PipelineError::BadLine {
            path: plan.to_path_buf(),
            line: 2,
            message: "the plan has no poses (no rows after the q1..qN header)".into(),
        });
    }
    Ok((Session::create(dir, &poses)?, None))
}

/// The measurements file of a session folder.
pub const MEASUREMENTS_FILE: &str = "measurements.csv";

/// What [`capture_session`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionReport {
    /// How the run ended.
    pub summary: CaptureSummary,
    /// Rows written to the measurements file.
    pub exported: usize,
    /// The measurements file.
    pub measurements: PathBuf,
}

/// The whole `capture` command on an open rig: for a simulated rig writes its true model
/// (`truth.toml`) and, with saved frames, the bench's files `armcal detect` needs; runs the plan
/// (the arm's starting pose is the retreat), then writes `measurements.csv` with the read-back or the
/// commanded joints. `one_side_rad`: see [`CaptureConfig::one_side_rad`].
pub fn capture_session(
    rig: &mut Rig,
    session: &mut Session,
    use_read_joints: bool,
    save_frames: bool,
    one_side_rad: Option<f64>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<SessionReport, PipelineError> {
    let dir = session.dir().to_path_buf();
    if let Some(truth) = &rig.truth {
        // The simulated rig's true kinematics, so that results can be checked against the truth.
        crate::atomic::write_atomic(
            &dir.join("truth.toml"),
            armcal_kinematics::model_to_toml(truth.model()).as_bytes(),
        )?;
        if save_frames {
            crate::atomic::write_bench_setup(&truth.bench, &dir)?;
        }
    }
    let cfg = CaptureConfig {
        retreat: Some(rig.home.clone()),
        use_read_joints,
        one_side_rad,
        ..CaptureConfig::default()
    };
    let summary = run_capture(rig, session, &cfg, progress)?;
    let measurements = dir.join(MEASUREMENTS_FILE);
    let exported = session.export_dataset(&measurements, use_read_joints)?;
    Ok(SessionReport {
        summary,
        exported,
        measurements,
    })
}
