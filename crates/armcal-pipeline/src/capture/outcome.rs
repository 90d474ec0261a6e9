//! What one frame or one pose gave: a measurement or a rejection with its reason as data, and the
//! median of a pose's frames.

use nalgebra::{Matrix3, Point3};
use serde::{Deserialize, Serialize};

/// The variance of the median of n Gaussian samples is about π/(2n) σ² (large-n asymptote, close from n = 3).
const MEDIAN_VARIANCE_FACTOR: f64 = std::f64::consts::FRAC_PI_2;

/// Why a pose or a frame gave no measurement (kept in the session as data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RejectReason {
    /// The vision stage rejected the frame.
    Vision {
        /// Its verdict.
        rejection: armcal_vision::measure::Rejection,
    },
    /// The camera gave a frame that is not an image.
    BadFrame {
        /// What is wrong with it.
        message: String,
    },
    /// The noise model: the tool is outside the camera's view.
    NotInView,
    /// The noise model: the frame was lost (blur, glare).
    NotDetected,
    /// The safety layer refused the move.
    Refused {
        /// Its reason.
        message: String,
    },
    /// The move failed on every try.
    MoveFailed {
        /// The last failure.
        message: String,
    },
    /// The arm did not settle at the pose.
    NotSettled {
        /// Why.
        message: String,
    },
    /// Fewer than half of the pose's frames were accepted; the reasons of the others.
    Frames {
        /// The distinct reasons.
        reasons: Vec<RejectReason>,
    },
}

impl RejectReason {
    /// A short key for counting rejections: the vision verdict's name, or the kind of reason.
    pub fn key(&self) -> String {
        match self {
            RejectReason::Vision { rejection } => match serde_json::to_value(rejection) {
                Ok(serde_json::Value::String(s)) => s,
                Ok(serde_json::Value::Object(o)) => o.keys().next().cloned().unwrap_or_default(),
                _ => "vision".into(),
            },
            RejectReason::BadFrame { .. } => "bad_frame".into(),
            RejectReason::NotInView => "not_in_view".into(),
            RejectReason::NotDetected => "not_detected".into(),
            RejectReason::Refused { .. } => "refused".into(),
            RejectReason::MoveFailed { .. } => "move_failed".into(),
            RejectReason::NotSettled { .. } => "not_settled".into(),
            RejectReason::Frames { reasons } => reasons
                .iter()
                .map(RejectReason::key)
                .collect::<Vec<_>>()
                .join("+"),
        }
    }
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RejectReason::Vision { rejection } => write!(f, "frame rejected: {rejection:?}"),
            RejectReason::BadFrame { message } => write!(f, "bad frame: {message}"),
            RejectReason::NotInView => f.write_str("tool not in the camera's view"),
            RejectReason::NotDetected => f.write_str("pattern not detected (simulated)"),
            RejectReason::Refused { message } => {
                write!(f, "refused by the safety layer: {message}")
            }
            RejectReason::MoveFailed { message } => write!(f, "move failed: {message}"),
            RejectReason::NotSettled { message } => write!(f, "did not settle: {message}"),
            RejectReason::Frames { reasons } => {
                for (i, r) in reasons.iter().enumerate() {
                    if i > 0 {
                        f.write_str("; ")?;
                    }
                    write!(f, "{r}")?;
                }
                Ok(())
            }
        }
    }
}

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
    /// No measurement, and why.
    Rejected(RejectReason),
}

/// The per-axis median of the accepted frames, or a rejection if fewer than half were accepted.
pub(super) fn combine(frames: Vec<MeasureOutcome>) -> MeasureOutcome {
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
            MeasureOutcome::Rejected(reason) => reasons.push(reason),
        }
    }
    if pos.is_empty() || 2 * pos.len() < n {
        reasons.dedup();
        return MeasureOutcome::Rejected(match reasons.len() {
            1 => reasons.remove(0),
            _ => RejectReason::Frames { reasons },
        });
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
        let rej = || MeasureOutcome::Rejected(RejectReason::NotDetected);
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
            MeasureOutcome::Rejected(RejectReason::NotDetected)
        ));
        assert!(matches!(
            combine(vec![acc(1.0), acc(1.0), rej()]),
            MeasureOutcome::Accepted { .. }
        ));
        assert_eq!(combine(vec![acc(3.0)]), acc(3.0));
    }
}
