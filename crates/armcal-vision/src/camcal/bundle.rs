//! The bundle adjustment of camera calibration: Levenberg–Marquardt over the intrinsics and every
//! used view's pose, one 2-row block per corner, the fixed distortion terms its mask.

use armcal_lsq::{
    Block, Evaluation, Feasibility, Loss, LsqError, Options, Problem, Solver, SqrtInfo,
};
use nalgebra::{Isometry3, Point2, Point3, SMatrix};

use crate::camcal::{CalibrationView, N_INTRINSICS};
use crate::camera::CameraModel;
use crate::error::VisionError;

/// The bundle adjustment's settings: ~20 views converge in a few dozen iterations; the relative cost
/// decrease of 1e-12 is far below any pixel noise.
const BUNDLE_OPTIONS: Options = Options {
    max_iterations: 200,
    ftol: 1e-12,
    xtol: 1e-15,
    gtol: 0.0,
    initial_damping: 1e-3,
    jacobian_with_trial: true,
};
/// What one bundle adjustment gives: the RMS over all points, per view, the intrinsics' standard
/// deviations and the iterations.
pub(super) struct Solved {
    pub rms_px: f64,
    pub per_view: Vec<Option<f64>>,
    pub std: [f64; N_INTRINSICS],
    pub iterations: usize,
}

fn intrinsics_vector(c: &CameraModel) -> [f64; N_INTRINSICS] {
    let [k1, k2, p1, p2, k3] = c.dist;
    [c.fx, c.fy, c.cx, c.cy, k1, k2, p1, p2, k3]
}

fn set_intrinsics(c: &mut CameraModel, v: &[f64]) {
    (c.fx, c.fy, c.cx, c.cy) = (v[0], v[1], v[2], v[3]);
    c.dist = [v[4], v[5], v[6], v[7], v[8]];
}

/// Residuals and Jacobian of one point: d(pixel)/d(intrinsics) (2×9) and d(pixel)/d(pose) (2×6).
fn point_jacobian(
    camera: &CameraModel,
    pose: &Isometry3<f64>,
    p: &Point3<f64>,
) -> Option<(Point2<f64>, SMatrix<f64, 2, 9>, SMatrix<f64, 2, 6>)> {
    let rotated = pose.rotation * p.coords;
    let pc = Point3::from(rotated + pose.translation.vector);
    let (uv, d_point) = camera.project_with_jacobian(&pc)?;
    let (x, y) = (pc.x / pc.z, pc.y / pc.z);
    let (xd, yd) = camera.distort_normalized(x, y);
    let r2 = x * x + y * y;
    let (fx, fy) = (camera.fx, camera.fy);
    #[rustfmt::skip]
    let di = SMatrix::<f64, 2, 9>::from_row_slice(&[
        xd, 0.0, 1.0, 0.0, fx * x * r2, fx * x * r2 * r2, fx * 2.0 * x * y, fx * (r2 + 2.0 * x * x), fx * x * r2 * r2 * r2,
        0.0, yd, 0.0, 1.0, fy * y * r2, fy * y * r2 * r2, fy * (r2 + 2.0 * y * y), fy * 2.0 * x * y, fy * y * r2 * r2 * r2,
    ]);
    let dp = d_point * armcal_lsq::pose::point_jacobian(&rotated);
    Some((uv, di, dp))
}

/// The camera and the board pose of every used view: the state of the bundle adjustment.
#[derive(Debug, Clone)]
struct Bundle {
    camera: CameraModel,
    poses: Vec<Isometry3<f64>>,
}

/// The reprojection of every used view's points: one 2-row block per point, over the intrinsics
/// (parameters 0..9) and its view's pose (the six parameters after them).
struct BundleProblem<'a> {
    views: &'a [CalibrationView],
    used_index: &'a [usize],
}

impl BundleProblem<'_> {
    /// Σ|r|² of each used view at `x` (`None` if a point falls behind the camera).
    fn view_costs(&self, x: &Bundle) -> Option<Vec<f64>> {
        self.used_index
            .iter()
            .zip(&x.poses)
            .map(|(&vi, pose)| {
                let view = &self.views[vi];
                view.object_points
                    .iter()
                    .zip(&view.image_px)
                    .map(|(p, m)| Some((x.camera.project(&(pose * p))? - m).norm_squared()))
                    .sum()
            })
            .collect()
    }
}

impl Problem for BundleProblem<'_> {
    type State = Bundle;
    type Error = VisionError;

    fn dim(&self, x: &Bundle) -> usize {
        N_INTRINSICS + 6 * x.poses.len()
    }

    fn evaluate(&self, x: &Bundle, out: &mut Evaluation) -> Result<Feasibility, VisionError> {
        if x.camera.validate().is_err() {
            return Ok(Feasibility::Infeasible);
        }
        let mut columns = [0; N_INTRINSICS + 6];
        for (c, v) in columns.iter_mut().enumerate().take(N_INTRINSICS) {
            *v = c;
        }
        let mut jacobian = [0.0; 2 * (N_INTRINSICS + 6)];
        for (k, (&vi, pose)) in self.used_index.iter().zip(&x.poses).enumerate() {
            let o = N_INTRINSICS + 6 * k;
            for (c, v) in columns.iter_mut().enumerate().skip(N_INTRINSICS) {
                *v = o + c - N_INTRINSICS;
            }
            let view = &self.views[vi];
            for (p, m) in view.object_points.iter().zip(&view.image_px) {
                let Some((uv, di, dp)) = point_jacobian(&x.camera, pose, p) else {
                    return Ok(Feasibility::Infeasible);
                };
                jacobian[..2 * N_INTRINSICS].copy_from_slice(di.as_slice());
                jacobian[2 * N_INTRINSICS..].copy_from_slice(dp.as_slice());
                let r = uv - m;
                out.block(&Block {
                    residual: r.as_slice(),
                    columns: &columns,
                    jacobian: &jacobian,
                    sqrt_info: SqrtInfo::Identity,
                });
            }
        }
        Ok(Feasibility::Feasible)
    }

    fn retract(&self, x: &Bundle, step: &[f64]) -> Result<Bundle, VisionError> {
        let mut camera = x.camera.clone();
        let mut intr = intrinsics_vector(&x.camera);
        for (v, d) in intr.iter_mut().zip(step) {
            *v += d;
        }
        set_intrinsics(&mut camera, &intr);
        let poses = x
            .poses
            .iter()
            .enumerate()
            .map(|(k, pose)| {
                let o = N_INTRINSICS + 6 * k;
                armcal_lsq::pose::perturb_slice(pose, step.get(o..o + 6).unwrap_or(&[]))
            })
            .collect();
        Ok(Bundle { camera, poses })
    }

    fn state_norm(&self, x: &Bundle) -> f64 {
        intrinsics_vector(&x.camera)
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt()
    }
}

/// Refines `camera` and the poses of the `used` views together; the intrinsics outside `mask` stay
/// fixed.
pub(super) fn bundle(
    views: &[CalibrationView],
    used: &[bool],
    camera: &mut CameraModel,
    poses: &mut [Option<Isometry3<f64>>],
    mask: &[bool; N_INTRINSICS],
) -> Result<Solved, VisionError> {
    let used_index: Vec<usize> = (0..views.len())
        .filter(|&i| used[i] && poses[i].is_some())
        .collect();
    let pose_list: Vec<Isometry3<f64>> = used_index.iter().filter_map(|&i| poses[i]).collect();
    let n_points: usize = used_index
        .iter()
        .map(|&i| views[i].object_points.len())
        .sum();
    let problem = BundleProblem {
        views,
        used_index: &used_index,
    };
    let dim = N_INTRINSICS + 6 * pose_list.len();
    let mut fixed = vec![false; dim];
    for (f, &free) in fixed.iter_mut().zip(mask) {
        *f = !free;
    }
    let solver = Solver {
        options: BUNDLE_OPTIONS,
        loss: Loss::Squared,
        fixed,
    };
    let start = Bundle {
        camera: camera.clone(),
        poses: pose_list,
    };
    let solution = solver.solve(&problem, start).map_err(|e| match e {
        VisionError::Solver(LsqError::InfeasibleStart { .. }) => VisionError::EstimationFailed {
            reason: "a point lies behind the camera at the start".into(),
        },
        other => other,
    })?;
    let view_costs =
        problem
            .view_costs(&solution.state)
            .ok_or_else(|| VisionError::EstimationFailed {
                reason: "a point lies behind the camera at the solution".into(),
            })?;
    let cost = solution.final_cost;
    let Bundle {
        camera: solved_camera,
        poses: solved_poses,
    } = solution.state;
    *camera = solved_camera;
    for (k, &i) in used_index.iter().enumerate() {
        poses[i] = Some(solved_poses[k]);
    }
    let free = mask.iter().filter(|m| **m).count() + 6 * used_index.len();
    let dof = (2 * n_points).saturating_sub(free).max(1);
    let sigma2 = cost / dof as f64;
    let mut std = [0.0; N_INTRINSICS];
    if let Some(cov) = solution.normal.covariance(sigma2) {
        for (a, &c) in solution.normal.free.iter().enumerate() {
            if let Some(s) = std.get_mut(c) {
                *s = cov[(a, a)].max(0.0).sqrt();
            }
        }
    }
    let mut per_view_all = vec![None; views.len()];
    for (k, &i) in used_index.iter().enumerate() {
        per_view_all[i] = Some((view_costs[k] / views[i].object_points.len() as f64).sqrt());
    }
    Ok(Solved {
        rms_px: (cost / n_points.max(1) as f64).sqrt(),
        per_view: per_view_all,
        std,
        iterations: solution.iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector2, Vector6};

    /// Asserts that the central difference `numeric` of (u, v) matches the analytic column, relatively.
    fn agree(numeric: Vector2<f64>, analytic: (f64, f64), tol: f64, what: &str, c: usize) {
        assert!(
            (numeric.x - analytic.0).abs() < tol * (1.0 + numeric.x.abs()),
            "d u / d {what} {c}"
        );
        assert!(
            (numeric.y - analytic.1).abs() < tol * (1.0 + numeric.y.abs()),
            "d v / d {what} {c}"
        );
    }

    #[test]
    fn intrinsics_jacobian_matches_central_differences() -> Result<(), &'static str> {
        let mut cam = CameraModel::manus_default();
        cam.dist = [-0.3, 0.1, 0.002, -0.001, -0.02];
        let pose = Isometry3::from_parts(
            Translation3::new(0.02, -0.01, 0.5),
            UnitQuaternion::from_euler_angles(0.2, -0.3, 0.1),
        );
        let p = Point3::new(0.07, 0.05, 0.0);
        let (_, di, dp) = point_jacobian(&cam, &pose, &p).ok_or("behind")?;
        let base = intrinsics_vector(&cam);
        for c in 0..N_INTRINSICS {
            let h = 1e-6 * base[c].abs().max(1e-3);
            let (mut plus, mut minus) = (cam.clone(), cam.clone());
            let (mut vp, mut vm) = (base, base);
            vp[c] += h;
            vm[c] -= h;
            set_intrinsics(&mut plus, &vp);
            set_intrinsics(&mut minus, &vm);
            let a = plus.project(&(pose * p)).ok_or("behind")?;
            let b = minus.project(&(pose * p)).ok_or("behind")?;
            agree(
                (a - b) / (2.0 * h),
                (di[(0, c)], di[(1, c)]),
                1e-4,
                "param",
                c,
            );
        }
        for c in 0..6 {
            let mut s = Vector6::zeros();
            s[c] = 1e-7;
            let perturb = |sign: f64| armcal_lsq::pose::perturb(&pose, &(s * sign));
            let a = cam.project(&(perturb(1.0) * p)).ok_or("behind")?;
            let b = cam.project(&(perturb(-1.0) * p)).ok_or("behind")?;
            agree((a - b) / 2e-7, (dp[(0, c)], dp[(1, c)]), 1e-3, "pose", c);
        }
        Ok(())
    }
}
