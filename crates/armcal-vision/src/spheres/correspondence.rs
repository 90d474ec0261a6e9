//! Correspondence of identical spheres: every assignment of blobs to pattern spheres is scored by
//! absolute orientation of the 3D centres; the best few are refined on reprojection
//! ([`super::pose`]); the best must beat the second by a ratio, else the hint pose breaks the tie,
//! else the frame is ambiguous.

use nalgebra::{Isometry3, Point2, Point3};

use crate::CameraModel;
use crate::measure::Rejection;
use crate::pattern::PatternSpec;
use crate::spheres::{PatternPose, PatternResult, SphereObservation, pose};

/// Best-vs-second reprojection RMS ratio below which the correspondence is ambiguous.
pub const MIN_AMBIGUITY_RATIO: f64 = 4.0;
/// Reprojection RMS floor in the ratio (pixels), so two excellent fits are not called ambiguous.
const RATIO_FLOOR_PX: f64 = 0.1;
/// Largest pattern-pose reprojection RMS accepted, pixels.
pub const MAX_POSE_RMS_PX: f64 = 0.5;
/// Correspondence candidates (by 3D fit) refined on reprojection (a symmetric pattern has up to
/// four equally good ones, a rectangle for instance).
const REFINED_CANDIDATES: usize = 6;
/// The hint breaks a tie only if the chosen candidate is within this rotation of it (radians).
const HINT_MAX_ANGLE_RAD: f64 = 0.35;
/// All permutations of `0..n` (Heap's algorithm).
fn permutations(n: usize) -> Vec<Vec<usize>> {
    let mut a: Vec<usize> = (0..n).collect();
    let mut c = vec![0usize; n];
    let mut out = vec![a.clone()];
    let mut i = 0;
    while i < n {
        if c[i] < i {
            if i % 2 == 0 {
                a.swap(0, i);
            } else {
                a.swap(c[i], i);
            }
            out.push(a.clone());
            c[i] += 1;
            i = 0;
        } else {
            c[i] = 0;
            i += 1;
        }
    }
    out
}

/// The best assignment of `spheres` to the pattern's spheres and its refined pose, or why none is
/// reliable.
pub(super) fn solve_correspondence(
    camera: &CameraModel,
    pattern: &PatternSpec,
    spheres: &[SphereObservation],
    hint: Option<&Isometry3<f64>>,
) -> PatternResult {
    let model = pattern.centres();
    // Score every assignment (perm[j] = observation of pattern sphere j) by 3D absolute orientation.
    let mut scored: Vec<(f64, Vec<usize>, Isometry3<f64>)> = Vec::new();
    for perm in permutations(model.len()) {
        let observed: Vec<Point3<f64>> =
            perm.iter().map(|&k| spheres[k].centre_in_camera).collect();
        let Some(pose) = armcal_lsq::kabsch(&model, &observed) else {
            continue;
        };
        let sq: f64 = model
            .iter()
            .zip(&observed)
            .map(|(m, o)| (pose * m - o).norm_squared())
            .sum();
        scored.push((sq, perm, pose));
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut refined: Vec<(pose::RefinedPose, Vec<usize>)> = Vec::new();
    for (_, perm, start) in scored.into_iter().take(REFINED_CANDIDATES) {
        let img: Vec<Point2<f64>> = perm.iter().map(|&k| spheres[k].centre_px).collect();
        if let Some(r) = pose::refine_pose(camera, &model, &img, &start) {
            refined.push((r, perm));
        }
    }
    refined.sort_by(|a, b| a.0.rms_px.total_cmp(&b.0.rms_px));
    let Some(best) = refined.first() else {
        return PatternResult::Rejected(Rejection::PoseFailed);
    };
    let ratio = refined.get(1).map_or(f64::INFINITY, |second| {
        second.0.rms_px / best.0.rms_px.max(RATIO_FLOOR_PX)
    });
    let mut chosen = 0;
    let mut decided_by_hint = false;
    if ratio < MIN_AMBIGUITY_RATIO {
        // Every candidate that fits about as well as the best is a contender; the hint must be
        // near exactly one of them.
        let floor = best.0.rms_px.max(RATIO_FLOOR_PX) * MIN_AMBIGUITY_RATIO;
        let mut angles: Vec<(f64, usize)> = refined
            .iter()
            .enumerate()
            .filter(|(_, c)| c.0.rms_px < floor)
            .map(|(i, c)| {
                let angle = hint.map_or(f64::INFINITY, |h| {
                    c.0.camera_from_object.rotation.angle_to(&h.rotation)
                });
                (angle, i)
            })
            .collect();
        angles.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (near, pick) = angles.first().copied().unwrap_or((f64::INFINITY, 0));
        let far = angles.get(1).map_or(f64::INFINITY, |a| a.0);
        if near <= HINT_MAX_ANGLE_RAD && far > 2.0 * near {
            chosen = pick;
            decided_by_hint = true;
        } else {
            return PatternResult::Rejected(Rejection::AmbiguousCorrespondence {
                ratio,
                min_ratio: MIN_AMBIGUITY_RATIO,
            });
        }
    }
    let (r, perm) = &refined[chosen];
    if r.rms_px > MAX_POSE_RMS_PX {
        return PatternResult::Rejected(Rejection::ResidualTooLarge {
            rms_px: r.rms_px,
            max_px: MAX_POSE_RMS_PX,
        });
    }
    PatternResult::Found(Box::new(PatternPose {
        camera_from_pattern: r.camera_from_object,
        covariance: r.covariance,
        rms_px: r.rms_px,
        residuals_px: r.residuals_px.clone(),
        ambiguity_ratio: ratio,
        decided_by_hint,
        spheres: perm.iter().map(|&k| spheres[k].clone()).collect(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spheres::fit::Ellipse;
    use crate::spheres::{SphereDetections, pattern_from_detections};

    #[test]
    fn permutations_are_all_distinct() {
        let mut p = permutations(4);
        assert_eq!(p.len(), 24);
        p.sort();
        p.dedup();
        assert_eq!(p.len(), 24);
    }

    /// The pattern's pose in the tests: half a metre in front of the camera, turned over.
    fn truth() -> Isometry3<f64> {
        Isometry3::from_parts(
            nalgebra::Translation3::new(0.02, -0.01, 0.5),
            nalgebra::UnitQuaternion::from_euler_angles(3.0, 0.2, 0.4),
        )
    }

    /// Observations of a pattern at a pose, exact (no image).
    fn observe(
        camera: &CameraModel,
        pattern: &PatternSpec,
        pose: &Isometry3<f64>,
    ) -> SphereDetections {
        let spheres = pattern
            .centres()
            .iter()
            .rev()
            .map(|c| {
                let p = pose * c;
                let px = camera.project(&p).unwrap_or(Point2::origin());
                SphereObservation {
                    centre_px: px,
                    radius_px: 10.0,
                    ellipse_centre_px: px,
                    centre_in_camera: p,
                    ellipse: Ellipse {
                        centre: px,
                        axes: [10.0, 10.0],
                        angle: 0.0,
                        rms: 0.0,
                    },
                    cone_rms_px: 0.0,
                    inliers: 72,
                    area_px: 300,
                    edge_width_px: 2.0,
                    boundary: Default::default(),
                }
            })
            .collect();
        SphereDetections {
            spheres,
            ..SphereDetections::default()
        }
    }

    #[test]
    fn symmetric_pattern_is_ambiguous_unless_the_hint_decides() {
        let camera = CameraModel::manus_default();
        // A rectangle: turning it by 180° about its normal maps it onto itself.
        let pattern = PatternSpec {
            centres_mm: vec![
                [-40.0, -25.0, 0.0],
                [40.0, -25.0, 0.0],
                [40.0, 25.0, 0.0],
                [-40.0, 25.0, 0.0],
            ],
            ..PatternSpec::default()
        };
        let truth = truth();
        let det = observe(&camera, &pattern, &truth);
        let without = pattern_from_detections(&camera, &pattern, &det, None);
        assert!(
            matches!(
                without,
                PatternResult::Rejected(Rejection::AmbiguousCorrespondence { .. })
            ),
            "{without:?}"
        );
        let hint = truth * nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.05, 0.1);
        let with = pattern_from_detections(&camera, &pattern, &det, Some(&hint));
        assert!(
            matches!(&with, PatternResult::Found(p) if p.decided_by_hint
                && p.camera_from_pattern.rotation.angle_to(&truth.rotation) < 1e-6),
            "{with:?}"
        );
    }

    #[test]
    fn asymmetric_default_pattern_needs_no_hint() {
        let camera = CameraModel::manus_default();
        let pattern = PatternSpec::default();
        let truth = truth();
        let det = observe(&camera, &pattern, &truth);
        let found = pattern_from_detections(&camera, &pattern, &det, None);
        assert!(
            matches!(&found, PatternResult::Found(p) if !p.decided_by_hint
                && p.camera_from_pattern.rotation.angle_to(&truth.rotation) < 1e-6),
            "{found:?}"
        );
    }

    #[test]
    fn a_displaced_centre_is_rejected_as_residual_too_large() {
        let camera = CameraModel::manus_default();
        let pattern = PatternSpec::default();
        let truth = truth();
        let mut det = observe(&camera, &pattern, &truth);
        // A reflection or a half-hidden sphere: one centre 3 px off.
        det.spheres[1].centre_px.x += 3.0;
        let r = pattern_from_detections(&camera, &pattern, &det, None);
        assert!(
            matches!(r, PatternResult::Rejected(Rejection::ResidualTooLarge { rms_px, .. }) if rms_px > MAX_POSE_RMS_PX),
            "{r:?}"
        );
    }
}
