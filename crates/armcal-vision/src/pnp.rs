//! Perspective-n-point: the pose of a known object from its image.
//!
//! [`solve_pnp`] starts from a closed form on undistorted normalised coordinates (≥ 4 points: the
//! decomposed homography of a planar object and its mirror pose, EPnP for a non-planar one, both for a
//! nearly flat one, and P3P on the widest triangle, ranked by their reprojection error) or a caller's
//! guess, then refines with the least-squares core ([`armcal_lsq`]) on the pixel reprojection error,
//! using the analytic Jacobian of the distorted projection; with few points (where several poses fit
//! almost equally) it refines the best four starts and keeps the lowest cost.
//! [`p3p`] gives the up to four closed-form poses from three points (a fourth point ranks them).
//!
//! Pose parameters of the refinement and of the covariance: the core's increment
//! ([`armcal_lsq::pose`]), the 6-vector `(δt, δω)` with `t ← t + δt` (metres, camera frame) and
//! `R ← exp(δω)·R` (rotation vector, radians, camera frame), for `camera_from_object = (R, t)`.

mod epnp;
mod p3p;
pub(crate) mod start;

use armcal_lsq::{
    Block, Evaluation, Feasibility, LsqError, Normal, Options, Problem, Solver, SqrtInfo,
};
use nalgebra::{Isometry3, Matrix6, Point2, Point3};

use crate::camera::CameraModel;
use crate::error::VisionError;

pub use p3p::{P3pCandidate, p3p, p3p_rays};
pub(crate) use start::{homography, smallest_eigenvector};

/// The closed-form starts need at least four correspondences.
pub const MIN_POINTS_CLOSED_FORM: usize = 4;
/// With an initial guess, three points (six residuals) determine the six pose parameters.
pub const MIN_POINTS_WITH_GUESS: usize = 3;
/// Up to this many points, several closed-form poses can fit about equally well under noise…
const FEW_POINTS: usize = 8;
/// …so LM runs from this many of the best starts and keeps the lowest cost.
const STARTS_FOR_FEW_POINTS: usize = 4;
/// Pixel noise assumed for the covariance when there are no redundant residuals (exactly 3 points).
const FALLBACK_SIGMA_PX: f64 = 0.5;
/// The refinement's settings: LM from a closed-form start converges in well under 100 iterations;
/// it stops once a step is below 1e-10 of the distance (0.05 nm at 0.5 m: far below any pixel noise,
/// and before steps reach the rounding floor, where exact data sit at ~1e-20 px²).
const REFINE_OPTIONS: Options = Options {
    max_iterations: 100,
    ftol: 1e-15,
    xtol: 1e-10,
    gtol: 0.0,
    initial_damping: 1e-4,
    jacobian_with_trial: true,
};

/// A refined pose with its quality.
#[derive(Debug, Clone, PartialEq)]
pub struct PnpSolution {
    /// The pose of the object in the camera frame.
    pub camera_from_object: Isometry3<f64>,
    /// Root mean square of the per-point reprojection distances, pixels.
    pub rms_px: f64,
    /// Reprojection distance of each point, pixels, in input order.
    pub residuals_px: Vec<f64>,
    /// Covariance of `(δt [m], δω [rad])` (see the module docs), `σ²·(JᵀJ)⁻¹`
    /// with `σ²` the residual variance `Σr²/(2n − 6)`.
    pub covariance: Matrix6<f64>,
    /// LM iterations used.
    pub iterations: usize,
}

/// Pose of an object from ≥ 4 (or ≥ 3 with `initial`) point correspondences, refined by LM.
pub fn solve_pnp(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
    initial: Option<&Isometry3<f64>>,
) -> Result<PnpSolution, VisionError> {
    camera.validate()?;
    check_inputs(object_points, image_px)?;
    let needed = if initial.is_some() {
        MIN_POINTS_WITH_GUESS
    } else {
        MIN_POINTS_CLOSED_FORM
    };
    if object_points.len() < needed {
        return Err(VisionError::TooFewPoints {
            needed,
            got: object_points.len(),
        });
    }
    let refined = match initial {
        Some(pose) => refine(camera, object_points, image_px, *pose)?,
        None => refine_from_closed_form(camera, object_points, image_px)?,
    };
    let n = object_points.len();
    let dof = 2 * n - 6;
    let sigma2 = if dof > 0 {
        refined.cost / dof as f64
    } else {
        FALLBACK_SIGMA_PX * FALLBACK_SIGMA_PX
    };
    let covariance = refined
        .covariance(sigma2)
        .ok_or_else(|| VisionError::EstimationFailed {
            reason: "degenerate geometry: the pose is not determined by the points (JᵀJ singular)"
                .into(),
        })?;
    Ok(refined.into_solution(covariance))
}

pub(crate) fn check_inputs(
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
) -> Result<(), VisionError> {
    if object_points.len() != image_px.len() {
        return Err(VisionError::MismatchedLengths {
            what: "object points vs image points",
            left: object_points.len(),
            right: image_px.len(),
        });
    }
    if let Some(i) = object_points
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(VisionError::NonFinite {
            what: format!("object point {i}"),
        });
    }
    if let Some(i) = image_px
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(VisionError::NonFinite {
            what: format!("image point {i}"),
        });
    }
    Ok(())
}

/// LM from the closed-form starts (on undistorted normalised coordinates): from the best one, and
/// for few points (where several poses can fit about equally well) from the next ones too, keeping the
/// lowest cost.
fn refine_from_closed_form(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
) -> Result<Refined, VisionError> {
    let rays: Vec<Point2<f64>> = image_px
        .iter()
        .map(|px| camera.pixel_to_normalized(px))
        .collect();
    let starts = start::closed_form_poses(object_points, &rays);
    let tries = if object_points.len() <= FEW_POINTS {
        STARTS_FOR_FEW_POINTS
    } else {
        1
    };
    let mut best: Option<Refined> = None;
    for pose in starts.into_iter().take(tries) {
        let Ok(r) = refine(camera, object_points, image_px, pose) else {
            continue;
        };
        if best.as_ref().is_none_or(|b| r.cost < b.cost) {
            best = Some(r);
        }
    }
    best.ok_or_else(|| VisionError::EstimationFailed {
        reason: "no closed-form pose: the points are degenerate (coincident or collinear)".into(),
    })
}

/// The reprojection of object points under `camera_from_object`: one 2-row block (pixels) per point.
struct Reprojection<'a> {
    camera: &'a CameraModel,
    object: &'a [Point3<f64>],
    image: &'a [Point2<f64>],
}

/// Every column of a pose block.
const POSE_COLUMNS: [usize; 6] = [0, 1, 2, 3, 4, 5];

impl Problem for Reprojection<'_> {
    type State = Isometry3<f64>;
    type Error = VisionError;

    fn dim(&self, _: &Isometry3<f64>) -> usize {
        6
    }

    fn evaluate(
        &self,
        pose: &Isometry3<f64>,
        out: &mut Evaluation,
    ) -> Result<Feasibility, VisionError> {
        for (p, measured) in self.object.iter().zip(self.image) {
            let rotated = pose.rotation * p.coords;
            let p_cam = Point3::from(rotated + pose.translation.vector);
            let Some((uv, d_point)) = self.camera.project_with_jacobian(&p_cam) else {
                return Ok(Feasibility::Infeasible);
            };
            let r = uv - measured;
            let j = d_point * armcal_lsq::pose::point_jacobian(&rotated);
            out.block(&Block {
                residual: r.as_slice(),
                columns: &POSE_COLUMNS,
                jacobian: j.as_slice(),
                sqrt_info: SqrtInfo::Identity,
            });
        }
        Ok(Feasibility::Feasible)
    }

    fn retract(&self, pose: &Isometry3<f64>, step: &[f64]) -> Result<Isometry3<f64>, VisionError> {
        Ok(armcal_lsq::pose::perturb_slice(pose, step))
    }

    fn state_norm(&self, pose: &Isometry3<f64>) -> f64 {
        pose.translation.vector.norm()
    }
}

/// A refined pose before its covariance is scaled.
pub(crate) struct Refined {
    pose: Isometry3<f64>,
    normal: Normal,
    /// Σ r² at the pose, px².
    pub(crate) cost: f64,
    iterations: usize,
    /// Reprojection distance of each point, px.
    residuals_px: Vec<f64>,
}

impl Refined {
    /// `σ²·(JᵀJ)⁻¹` (`None` if singular).
    pub(crate) fn covariance(&self, sigma2: f64) -> Option<Matrix6<f64>> {
        let c = self.normal.covariance(sigma2)?;
        (c.nrows() == 6).then(|| Matrix6::from_fn(|r, k| c[(r, k)]))
    }

    /// The solution with this covariance (residuals recomputed per point).
    pub(crate) fn into_solution(self, covariance: Matrix6<f64>) -> PnpSolution {
        let n = self.residuals_px.len().max(1) as f64;
        PnpSolution {
            camera_from_object: self.pose,
            rms_px: (self.residuals_px.iter().map(|r| r * r).sum::<f64>() / n).sqrt(),
            residuals_px: self.residuals_px,
            covariance,
            iterations: self.iterations,
        }
    }
}

/// Levenberg–Marquardt on the pixel reprojection error of `object_points` from `start`.
pub(crate) fn refine(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
    start: Isometry3<f64>,
) -> Result<Refined, VisionError> {
    let problem = Reprojection {
        camera,
        object: object_points,
        image: image_px,
    };
    let solution = Solver::new(REFINE_OPTIONS)
        .solve(&problem, start)
        .map_err(|e| match e {
            VisionError::Solver(LsqError::InfeasibleStart { .. }) => {
                VisionError::EstimationFailed {
                    reason: "a point lies behind the camera at the start pose".into(),
                }
            }
            other => other,
        })?;
    let pose = solution.state;
    let residuals_px = object_points
        .iter()
        .zip(image_px)
        .map(|(p, m)| {
            camera
                .project(&(pose * p))
                .map_or(f64::INFINITY, |uv| (uv - m).norm())
        })
        .collect();
    Ok(Refined {
        pose,
        cost: solution.final_cost,
        normal: solution.normal,
        iterations: solution.iterations,
        residuals_px,
    })
}

/// The values whose `keep` flag is set (correspondences that survived an outlier test).
pub(crate) fn kept<T: Copy>(values: &[T], keep: &[bool]) -> Vec<T> {
    values
        .iter()
        .zip(keep)
        .filter(|(_, k)| **k)
        .map(|(v, _)| *v)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector6};

    type TestResult = Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn three_points_with_initial_guess_converge() -> TestResult {
        let mut cam = CameraModel::manus_default();
        cam.dist = [-0.12, 0.05, 0.001, -0.0008, -0.01];
        let truth = Isometry3::from_parts(
            Translation3::new(0.03, -0.02, 0.6),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9),
        );
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.08, 0.01, 0.02),
            Point3::new(-0.02, 0.07, -0.03),
        ];
        let px: Vec<Point2<f64>> = pts
            .iter()
            .map(|p| cam.project(&(truth * p)).ok_or("behind"))
            .collect::<Result<_, _>>()?;
        let guess =
            armcal_lsq::pose::perturb(&truth, &Vector6::new(0.01, -0.01, 0.02, 0.02, -0.01, 0.03));
        let sol = solve_pnp(&cam, &pts, &px, Some(&guess))?;
        assert!(sol.rms_px < 1e-6, "rms {}", sol.rms_px);
        assert!(
            sol.camera_from_object
                .translation
                .vector
                .metric_distance(&truth.translation.vector)
                < 1e-9
        );
        assert!(matches!(
            solve_pnp(&cam, &pts, &px, None),
            Err(VisionError::TooFewPoints { needed: 4, got: 3 })
        ));
        Ok(())
    }

    #[test]
    fn bad_inputs_are_errors() {
        let cam = CameraModel::manus_default();
        let pts = vec![Point3::origin(); 5];
        let px = vec![Point2::origin(); 4];
        assert!(matches!(
            solve_pnp(&cam, &pts, &px, None),
            Err(VisionError::MismatchedLengths { .. })
        ));
        let px = vec![Point2::new(f64::NAN, 0.0); 5];
        assert!(matches!(
            solve_pnp(&cam, &pts, &px, None),
            Err(VisionError::NonFinite { .. })
        ));
    }
}

#[cfg(test)]
mod round_trips {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn camera() -> CameraModel {
        let mut cam = CameraModel::manus_default();
        cam.dist = [-0.12, 0.05, 0.001, -0.0008, -0.01];
        cam
    }

    fn random_pose(rng: &mut ChaCha8Rng) -> Isometry3<f64> {
        let axis = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let rot = UnitQuaternion::from_scaled_axis(axis.normalize() * rng.random_range(0.0..1.2))
            * UnitQuaternion::from_scaled_axis(Vector3::z() * rng.random_range(-3.0..3.0));
        let t = Translation3::new(
            rng.random_range(-0.08..0.08),
            rng.random_range(-0.06..0.06),
            rng.random_range(0.4..0.9),
        );
        Isometry3::from_parts(t, rot)
    }

    /// Points in a box of half-sizes 0.1 × 0.1 × `half_thickness` about the origin.
    pub(super) fn object(rng: &mut ChaCha8Rng, n: usize, half_thickness: f64) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                let z = if half_thickness > 0.0 {
                    rng.random_range(-half_thickness..half_thickness)
                } else {
                    0.0
                };
                Point3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), z)
            })
            .collect()
    }

    /// Noisy pixels, or `None` if a point falls behind the camera.
    fn pixels(
        cam: &CameraModel,
        pose: &Isometry3<f64>,
        pts: &[Point3<f64>],
        noise: Option<&Normal<f64>>,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<Point2<f64>>> {
        pts.iter()
            .map(|p| {
                let uv = cam.project(&(pose * p))?;
                let (dx, dy) = noise.map_or((0.0, 0.0), |n| (n.sample(rng), n.sample(rng)));
                Some(Point2::new(uv.x + dx, uv.y + dy))
            })
            .collect()
    }

    #[test]
    fn nearly_planar_objects_round_trip_exactly() -> Result<(), VisionError> {
        let cam = camera();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for half_thickness in [1e-5, 2e-4, 3e-3] {
            for trial in 0..100 {
                let pts = object(&mut rng, 4 + trial % 12, half_thickness);
                let truth = random_pose(&mut rng);
                let Some(px) = pixels(&cam, &truth, &pts, None, &mut rng) else {
                    continue;
                };
                let sol = solve_pnp(&cam, &pts, &px, None)?;
                let dt =
                    (sol.camera_from_object.translation.vector - truth.translation.vector).norm();
                let dr = sol.camera_from_object.rotation.angle_to(&truth.rotation);
                assert!(
                    dt < 1e-8 && dr < 1e-8,
                    "thickness {half_thickness} trial {trial}: dt {dt:e} dr {dr:e}"
                );
            }
        }
        Ok(())
    }

    /// With 0.5 px noise, LM from the closed-form starts ends where LM from the true pose ends (or
    /// lower): the starts lie in the global minimum's basin. Regression for the planar and minimal
    /// cases, where the first closed-form start alone fell into another minimum (4 of 800 trials).
    #[test]
    fn noisy_round_trips_reach_the_minimum_the_truth_reaches() -> Result<(), VisionError> {
        let cam = camera();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let Ok(noise) = Normal::new(0.0, 0.5) else {
            return Err(VisionError::NonFinite {
                what: "noise".into(),
            });
        };
        let (mut worse, mut total) = (0, 0);
        for planar in [true, false] {
            for trial in 0..600 {
                let n = 4 + trial % 27;
                let truth = random_pose(&mut rng);
                let pts = object(&mut rng, n, if planar { 0.0 } else { 0.08 });
                let Some(px) = pixels(&cam, &truth, &pts, Some(&noise), &mut rng) else {
                    continue;
                };
                total += 1;
                let from_start = solve_pnp(&cam, &pts, &px, None)?;
                let from_truth = solve_pnp(&cam, &pts, &px, Some(&truth))?;
                if from_start.rms_px > from_truth.rms_px * (1.0 + 1e-6) + 1e-9 {
                    worse += 1;
                    eprintln!(
                        "planar={planar} n={n}: {} px from the start, {} px from the truth",
                        from_start.rms_px, from_truth.rms_px
                    );
                }
            }
        }
        assert!(
            total > 1000 && worse == 0,
            "{worse} of {total} trials in a worse minimum"
        );
        Ok(())
    }
}
