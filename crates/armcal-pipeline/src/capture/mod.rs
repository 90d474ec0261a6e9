//! The `capture` stage: drive the arm through a plan and log one record per pose.
//!
//! For each pose without a record: move (through the [`Limited`] safety decorator, which refuses targets
//! and paths outside the limits or below the table), wait until settled, measure (several frames → the
//! per-axis median, or one frame passed through), and append the record to the session at once (see
//! [`crate::session`]). A refused or failed move, a pose that does not settle and a measurement the vision
//! rejects are rejected records, and the capture goes on. A stop request holds the arm and returns
//! [`CaptureEnd::Stopped`]; a measurement error or a failed safe stop holds the arm and returns the error.
//!
//! The vision measurement is a closure (`&mut dyn FnMut(&[f64]) -> Result<MeasureOutcome, _>`, called with
//! the joint values read back). For the simulated rig, [`sim::sim_measurement`] measures the true tool position
//! with [`armcal_sim::NoiseModel`] camera noise: a stand-in for the rendered-frame path until the vision
//! stage lands.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use armcal_hw::{Arm, HwError, Limited, OnFault, StopFlag};
use nalgebra::{Matrix3, Point3};
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;

pub mod camera;
pub mod rendered;
pub mod sim;

use crate::session::{Record, Session, Status, covariance_to_array};
pub use sim::{SimCameraConfig, SimSetup, SimSetupConfig, sim_measurement, sim_setup};

/// The variance of the median of n Gaussian samples is about π/(2n) σ² (large-n asymptote, close from n = 3).
const MEDIAN_VARIANCE_FACTOR: f64 = std::f64::consts::FRAC_PI_2;

/// What the vision stage made of one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum MeasureOutcome {
    /// The tool was measured.
    Accepted {
        /// Tool position in the world frame, metres.
        position_m: Point3<f64>,
        /// Its covariance, m², if known.
        covariance: Option<Matrix3<f64>>,
        /// A quality score, if the vision gives one.
        quality: Option<f64>,
    },
    /// No measurement, and why (tool not visible, pattern not found, ...).
    Rejected {
        /// The reason.
        reason: String,
    },
}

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
    /// Poses per minute in this run.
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
    Record(Record),
    Stop,
}

/// Moves to `q`, retrying device errors; routes through the retreat pose when the direct path is refused.
fn move_with_retries<A: Arm>(
    arm: &mut Limited<A>,
    q: &[f64],
    cfg: &CaptureConfig,
) -> Result<Result<(), String>, PipelineError> {
    let mut last = String::new();
    let mut via_retreat = false;
    let mut attempt = 0;
    while attempt < cfg.move_attempts.max(1) {
        attempt += 1;
        let r = match (&cfg.retreat, via_retreat) {
            (Some(home), true) => arm.move_to(home).and_then(|()| arm.move_to(q)),
            _ => arm.move_to(q),
        };
        match r {
            Ok(()) => return Ok(Ok(())),
            Err(HwError::Stopped) => return Err(HwError::Stopped.into()),
            Err(e @ HwError::SafeStopFailed { .. }) => return Err(e.into()),
            Err(e) if is_refusal(&e) => {
                if cfg.retreat.is_some() && !via_retreat && arm.check_target(q).is_ok() {
                    via_retreat = true;
                    attempt -= 1;
                    last = format!("refused by the safety layer: {e}");
                    continue;
                }
                return Ok(Err(format!("refused by the safety layer: {e}")));
            }
            Err(e) => last = format!("move failed: {e}"),
        }
    }
    Ok(Err(last))
}

/// The per-axis median of the accepted frames, or a rejection if fewer than half were accepted.
fn combine(frames: Vec<MeasureOutcome>) -> MeasureOutcome {
    let n = frames.len();
    let mut pos = Vec::new();
    let mut covs = Vec::new();
    let mut quals = Vec::new();
    let mut reasons = Vec::new();
    for f in frames {
        match f {
            MeasureOutcome::Accepted {
                position_m,
                covariance,
                quality,
            } => {
                pos.push(position_m);
                covs.extend(covariance);
                quals.extend(quality);
            }
            MeasureOutcome::Rejected { reason } => reasons.push(reason),
        }
    }
    if pos.is_empty() || 2 * pos.len() < n {
        reasons.dedup();
        return MeasureOutcome::Rejected {
            reason: reasons.join("; "),
        };
    }
    if pos.len() == 1 {
        return MeasureOutcome::Accepted {
            position_m: pos[0],
            covariance: covs.first().copied(),
            quality: quals.first().copied(),
        };
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let m = v.len() / 2;
        if v.len() % 2 == 1 {
            v[m]
        } else {
            0.5 * (v[m - 1] + v[m])
        }
    };
    let k = pos.len() as f64;
    let position_m = Point3::new(
        median(pos.iter().map(|p| p.x).collect()),
        median(pos.iter().map(|p| p.y).collect()),
        median(pos.iter().map(|p| p.z).collect()),
    );
    let covariance = (covs.len() == pos.len())
        .then(|| covs.iter().sum::<Matrix3<f64>>() / k * (MEDIAN_VARIANCE_FACTOR / k));
    let quality = (!quals.is_empty()).then(|| median(quals));
    MeasureOutcome::Accepted {
        position_m,
        covariance,
        quality,
    }
}

fn capture_pose<A: Arm>(
    arm: &mut Limited<A>,
    measure: &mut dyn FnMut(&[f64]) -> Result<MeasureOutcome, PipelineError>,
    index: usize,
    q: &[f64],
    cfg: &CaptureConfig,
) -> Result<Step, PipelineError> {
    let mut rec = Record {
        index,
        q_commanded: q.to_vec(),
        q_read: None,
        status: Status::Rejected,
        reason: None,
        position_m: None,
        covariance: None,
        quality: None,
        time: 0.0,
    };
    let done = |mut rec: Record, reason: String| {
        rec.reason = Some(reason);
        rec.time = unix_time();
        Ok(Step::Record(rec))
    };
    match move_with_retries(arm, q, cfg) {
        Ok(Ok(())) => {}
        Ok(Err(reason)) => return done(rec, reason),
        Err(PipelineError::Hw(HwError::Stopped)) => return Ok(Step::Stop),
        Err(e) => return Err(e),
    }
    let q_read = match arm.wait_settled(q, cfg.settle_tolerance_rad, cfg.settle_timeout) {
        Ok(q_read) => q_read,
        Err(HwError::Stopped) => return Ok(Step::Stop),
        Err(e @ HwError::SafeStopFailed { .. }) => return Err(e.into()),
        Err(e) => return done(rec, format!("did not settle: {e}")),
    };
    rec.q_read = Some(q_read.clone());
    let mut frames = Vec::with_capacity(cfg.frames_per_pose.max(1));
    for _ in 0..cfg.frames_per_pose.max(1) {
        frames.push(measure(&q_read)?);
    }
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
            Ok(Step::Record(rec))
        }
        MeasureOutcome::Rejected { reason } => done(rec, reason),
    }
}

fn put_safe<A: Arm>(arm: &mut Limited<A>, how: OnFault) -> Result<(), HwError> {
    match how {
        OnFault::Hold => arm.hold(),
        OnFault::Relax => arm.relax(),
    }
}

/// Captures every pose of `session` that has no record yet (see the module docs). `stop` should be the
/// flag the [`Limited`] arm was built with, so a stop also interrupts a move in progress.
pub fn run_capture<A: Arm>(
    arm: &mut Limited<A>,
    measure: &mut dyn FnMut(&[f64]) -> Result<MeasureOutcome, PipelineError>,
    session: &mut Session,
    cfg: &CaptureConfig,
    stop: &StopFlag,
    progress: &mut dyn FnMut(&Progress),
) -> Result<CaptureSummary, PipelineError> {
    let pending = session.pending();
    let total = session.plan().len();
    let count = |s: &Session, st: Status| s.records().iter().filter(|r| r.status == st).count();
    let started = Instant::now();
    let mut recorded_now = 0;
    let mut end = CaptureEnd::Completed;
    for index in pending {
        if stop.is_stop_requested() {
            end = CaptureEnd::Stopped;
            break;
        }
        let q = session.plan()[index].clone();
        let step = match capture_pose(arm, measure, index, &q, cfg) {
            Ok(s) => s,
            Err(e) => {
                // Limited already held or relaxed the arm after a hardware error; the vision's errors reach here.
                return Err(match put_safe(arm, arm.config().on_fault) {
                    Ok(()) => e,
                    Err(safe_stop) => PipelineError::SafeStopFailed {
                        original: Box::new(e),
                        safe_stop,
                    },
                });
            }
        };
        let rec = match step {
            Step::Record(r) => r,
            Step::Stop => {
                end = CaptureEnd::Stopped;
                break;
            }
        };
        let status = rec.status;
        session.append(rec)?;
        recorded_now += 1;
        let done = total - session.pending().len();
        let minutes = started.elapsed().as_secs_f64() / 60.0;
        let rate_per_min = if minutes > 0.0 {
            recorded_now as f64 / minutes
        } else {
            0.0
        };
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
        arm.config().on_fault
    } else {
        cfg.at_end
    };
    put_safe(arm, safe_how)?;
    Ok(CaptureSummary {
        end,
        recorded_now,
        accepted: count(session, Status::Accepted),
        rejected: count(session, Status::Rejected),
        remaining: session.pending().len(),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    fn acc(x: f64) -> MeasureOutcome {
        MeasureOutcome::Accepted {
            position_m: Point3::new(x, 2.0 * x, 0.0),
            covariance: Some(Matrix3::identity()),
            quality: None,
        }
    }

    #[test]
    fn median_of_frames_rejects_one_outlier_and_needs_a_majority() {
        let rej = || MeasureOutcome::Rejected {
            reason: "not found".into(),
        };
        match combine(vec![acc(1.0), acc(100.0), acc(1.2)]) {
            MeasureOutcome::Accepted {
                position_m,
                covariance,
                ..
            } => {
                assert_eq!(position_m, Point3::new(1.2, 2.4, 0.0));
                let c = covariance.unwrap();
                assert!((c[(0, 0)] - MEDIAN_VARIANCE_FACTOR / 3.0).abs() < 1e-12);
            }
            r => panic!("{r:?}"),
        }
        assert!(matches!(
            combine(vec![acc(1.0), rej(), rej()]),
            MeasureOutcome::Rejected { .. }
        ));
        assert!(matches!(
            combine(vec![acc(1.0), acc(1.0), rej()]),
            MeasureOutcome::Accepted { .. }
        ));
        assert_eq!(combine(vec![acc(3.0)]), acc(3.0));
    }
}
