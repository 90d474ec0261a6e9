//! Camera calibration from views of a planar target (ChArUco corners): Zhang's closed-form start from
//! homographies, then Levenberg–Marquardt over `fx, fy, cx, cy, k1, k2, p1, p2, k3` and every view's pose.
//!
//! RMS is OpenCV's: `sqrt(Σ|r|² / number of points)`. Pose parameters as in [`crate::pnp`].

use nalgebra::Vector3;
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Point2, Point3, SMatrix, Translation3, UnitQuaternion,
};

use crate::board::{BoardRejection, BoardSpec, detect_corners};
use crate::camera::CameraModel;
use crate::error::VisionError;
use crate::pnp::solve_pnp;

/// A homography (8 unknowns) and a pose need more than 4 points; 8 keeps a view from being nearly degenerate.
pub const MIN_POINTS_PER_VIEW: usize = 8;
/// Zhang's closed form needs 3 views with a free principal point (2 give fx, fy with the centre fixed).
pub const MIN_VIEWS: usize = 3;
/// A view whose RMS exceeds this multiple of the median view RMS is dropped as a bad detection.
const OUTLIER_VIEW_FACTOR: f64 = 4.0;
/// …but never for an RMS below this: sub-pixel spreads between good views are normal.
const OUTLIER_VIEW_FLOOR_PX: f64 = 1.0;
/// A point whose residual exceeds this multiple of the total RMS is an outlier (mislocated corner)…
const OUTLIER_POINT_FACTOR: f64 = 3.0;
/// …but never below this residual.
const OUTLIER_POINT_FLOOR_PX: f64 = 1.0;
/// Global LM iterations; ~20 views converge in a few dozen.
const MAX_ITERATIONS: usize = 200;
/// Relative cost decrease below which LM has converged.
const COST_TOLERANCE: f64 = 1e-12;
/// Initial LM damping relative to the diagonal of JᵀJ.
const INITIAL_LAMBDA: f64 = 1e-3;
/// Damping at which no step lowers the cost any more.
const MAX_LAMBDA: f64 = 1e10;
/// Number of intrinsic parameters: fx, fy, cx, cy, k1, k2, p1, p2, k3.
const N_INTRINSICS: usize = 9;

/// The board corners seen in one image: board-frame points (z = 0) and their pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationView {
    /// Board-frame points, metres (planar target: z = 0).
    pub object_points: Vec<Point3<f64>>,
    /// Measured pixels, OpenCV convention.
    pub image_px: Vec<Point2<f64>>,
}

/// Which parameters to estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CamcalOptions {
    /// Keep k3 at zero (advisable for narrow lenses, where it is poorly determined).
    pub fix_k3: bool,
    /// Keep p1, p2 at zero.
    pub fix_tangential: bool,
    /// Drop views whose RMS is far above the median and solve again.
    pub reject_outlier_views: bool,
    /// Then drop single points far off the fit (residual > 3 × RMS, floor 1 px) and solve again.
    pub reject_outlier_points: bool,
}

impl Default for CamcalOptions {
    fn default() -> Self {
        Self {
            fix_k3: false,
            fix_tangential: false,
            reject_outlier_views: true,
            reject_outlier_points: true,
        }
    }
}

/// The result of a camera calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCalibration {
    /// The estimated camera.
    pub camera: CameraModel,
    /// RMS reprojection error over all points of the used views, pixels.
    pub rms_px: f64,
    /// RMS per input view (`None` for a view not used).
    pub per_view_rms_px: Vec<Option<f64>>,
    /// Whether each input view was used.
    pub used: Vec<bool>,
    /// Board pose per input view (`None` for a view not used).
    pub camera_from_board: Vec<Option<Isometry3<f64>>>,
    /// One-sigma uncertainty of `fx, fy, cx, cy, k1, k2, p1, p2, k3` (0 for a fixed one).
    pub intrinsics_std: [f64; N_INTRINSICS],
    /// The closed-form (Zhang) start: fx, fy, cx, cy.
    pub initial_fx_fy_cx_cy: [f64; 4],
    /// LM iterations of the last solve.
    pub iterations: usize,
    /// Points of each view left out as outliers (see [`CamcalOptions::reject_outlier_points`]).
    pub points_rejected: Vec<usize>,
}

/// Detects the board in each image: one view per image (empty when the board was rejected, so indices match)
/// and the rejection reason of each image, if any.
pub fn views_from_images(
    spec: &BoardSpec,
    images: &[image::GrayImage],
) -> Result<(Vec<CalibrationView>, Vec<Option<BoardRejection>>), VisionError> {
    let mut views = Vec::with_capacity(images.len());
    let mut rejections = Vec::with_capacity(images.len());
    for img in images {
        match detect_corners(spec, img)? {
            Ok(c) => {
                views.push(CalibrationView {
                    object_points: c.object_points,
                    image_px: c.image_px,
                });
                rejections.push(None);
            }
            Err(r) => {
                views.push(CalibrationView {
                    object_points: Vec::new(),
                    image_px: Vec::new(),
                });
                rejections.push(Some(r));
            }
        }
    }
    Ok((views, rejections))
}

/// Calibrates a camera of `width_px × height_px` from views of a planar target. Views with fewer than
/// [`MIN_POINTS_PER_VIEW`] points (e.g. empty ones) are marked unused.
pub fn calibrate_camera(
    views: &[CalibrationView],
    width_px: u32,
    height_px: u32,
    options: &CamcalOptions,
) -> Result<CameraCalibration, VisionError> {
    let mut used: Vec<bool> = views.iter().map(usable).collect();
    for (i, v) in views.iter().enumerate() {
        if v.object_points.len() != v.image_px.len() {
            return Err(VisionError::MismatchedLengths {
                what: "calibration view: object vs image points",
                left: v.object_points.len(),
                right: v.image_px.len(),
            });
        }
        if used[i] && v.object_points.iter().any(|p| p.z.abs() > 1e-12) {
            return Err(VisionError::EstimationFailed {
                reason: format!("view {i}: target points must have z = 0"),
            });
        }
    }
    let n_used = used.iter().filter(|u| **u).count();
    if n_used < MIN_VIEWS {
        return Err(VisionError::TooFewPoints {
            needed: MIN_VIEWS,
            got: n_used,
        });
    }
    let homographies: Vec<Option<Matrix3<f64>>> = views
        .iter()
        .zip(&used)
        .map(|(v, &u)| if u { homography(v) } else { None })
        .collect();
    let (w, h) = (f64::from(width_px), f64::from(height_px));
    let start = zhang(&homographies, w, h);
    let mut camera =
        CameraModel::pinhole(width_px, height_px, start[0], start[1], start[2], start[3]);
    let mut poses: Vec<Option<Isometry3<f64>>> = vec![None; views.len()];
    for (i, v) in views.iter().enumerate() {
        if used[i] {
            poses[i] = solve_pnp(&camera, &v.object_points, &v.image_px, None)
                .ok()
                .map(|s| s.camera_from_object);
            used[i] = poses[i].is_some();
        }
    }
    let mask = parameter_mask(options);
    let mut solved = bundle(views, &used, &mut camera, &mut poses, &mask)?;
    if options.reject_outlier_views {
        let mut rms: Vec<f64> = solved.per_view.iter().flatten().copied().collect();
        rms.sort_by(f64::total_cmp);
        let median = rms.get(rms.len() / 2).copied().unwrap_or(0.0);
        let limit = (OUTLIER_VIEW_FACTOR * median).max(OUTLIER_VIEW_FLOOR_PX);
        let mut dropped = false;
        for (i, r) in solved.per_view.iter().enumerate() {
            if r.is_some_and(|r| r > limit) {
                used[i] = false;
                poses[i] = None;
                dropped = true;
            }
        }
        if dropped && used.iter().filter(|u| **u).count() >= MIN_VIEWS {
            solved = bundle(views, &used, &mut camera, &mut poses, &mask)?;
        }
    }
    let mut points_rejected = vec![0; views.len()];
    if options.reject_outlier_points {
        let limit = (OUTLIER_POINT_FACTOR * solved.rms_px).max(OUTLIER_POINT_FLOOR_PX);
        let mut kept_views = Vec::with_capacity(views.len());
        for (i, v) in views.iter().enumerate() {
            let Some(pose) = poses[i] else {
                kept_views.push(v.clone());
                continue;
            };
            let keep: Vec<bool> = v
                .object_points
                .iter()
                .zip(&v.image_px)
                .map(|(p, m)| {
                    camera
                        .project(&(pose * p))
                        .is_some_and(|uv| (uv - m).norm() <= limit)
                })
                .collect();
            points_rejected[i] = keep.iter().filter(|k| !**k).count();
            kept_views.push(CalibrationView {
                object_points: crate::pnp::kept(&v.object_points, &keep),
                image_px: crate::pnp::kept(&v.image_px, &keep),
            });
        }
        if points_rejected.iter().any(|n| *n > 0) {
            for (i, v) in kept_views.iter().enumerate() {
                if poses[i].is_some() && !usable(v) {
                    used[i] = false;
                    poses[i] = None;
                }
            }
            solved = bundle(&kept_views, &used, &mut camera, &mut poses, &mask)?;
        }
    }
    let used_final: Vec<bool> = poses.iter().map(Option::is_some).collect();
    Ok(CameraCalibration {
        points_rejected,
        camera,
        rms_px: solved.rms_px,
        per_view_rms_px: solved.per_view,
        used: used_final,
        camera_from_board: poses,
        intrinsics_std: solved.std,
        initial_fx_fy_cx_cy: start,
        iterations: solved.iterations,
    })
}

fn usable(v: &CalibrationView) -> bool {
    v.object_points.len() >= MIN_POINTS_PER_VIEW && v.object_points.len() == v.image_px.len()
}

fn parameter_mask(options: &CamcalOptions) -> [bool; N_INTRINSICS] {
    let mut mask = [true; N_INTRINSICS];
    if options.fix_tangential {
        mask[6] = false;
        mask[7] = false;
    }
    if options.fix_k3 {
        mask[8] = false;
    }
    mask
}

/// Normalised DLT homography from board (x, y) to pixels.
fn homography(view: &CalibrationView) -> Option<Matrix3<f64>> {
    let n = view.object_points.len();
    let normaliser = |pts: &[(f64, f64)]| {
        let (mx, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let (mx, my) = (mx / n as f64, my / n as f64);
        let d = pts
            .iter()
            .map(|p| ((p.0 - mx).powi(2) + (p.1 - my).powi(2)).sqrt())
            .sum::<f64>()
            / n as f64;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let src: Vec<(f64, f64)> = view.object_points.iter().map(|p| (p.x, p.y)).collect();
    let dst: Vec<(f64, f64)> = view.image_px.iter().map(|p| (p.x, p.y)).collect();
    let (ts, td) = (normaliser(&src), normaliser(&dst));
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
    for (i, (s, d)) in src.iter().zip(&dst).enumerate() {
        let ps = ts * Vector3::new(s.0, s.1, 1.0);
        let pd = td * Vector3::new(d.0, d.1, 1.0);
        let (x, y, u, v) = (ps.x, ps.y, pd.x, pd.y);
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (r, row) in rows.iter().enumerate() {
            for (c, val) in row.iter().enumerate() {
                a[(2 * i + r, c)] = *val;
            }
        }
    }
    let h = smallest_right_singular_vector(&(a.transpose() * &a))?;
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let full = td.try_inverse()? * hn * ts;
    (full[(2, 2)].abs() > f64::EPSILON).then(|| full / full[(2, 2)])
}

/// Eigenvector of the smallest eigenvalue of a symmetric matrix.
fn smallest_right_singular_vector(ata: &DMatrix<f64>) -> Option<DVector<f64>> {
    let eig = ata.clone().symmetric_eigen();
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    Some(eig.eigenvectors.column(i).into_owned())
}

/// Zhang's closed form (zero skew imposed) → `[fx, fy, cx, cy]`; if it fails, the principal point at the image
/// centre and the focal length from the homographies' orthogonality constraints.
fn zhang(homographies: &[Option<Matrix3<f64>>], w: f64, h: f64) -> [f64; 4] {
    let v_ij = |hm: &Matrix3<f64>, i: usize, j: usize| {
        let (a, b) = (hm.column(i), hm.column(j));
        [
            a[0] * b[0],
            a[0] * b[1] + a[1] * b[0],
            a[1] * b[1],
            a[2] * b[0] + a[0] * b[2],
            a[2] * b[1] + a[1] * b[2],
            a[2] * b[2],
        ]
    };
    // Condition: work with pixels scaled by the image size.
    let scale = Matrix3::new(1.0 / w, 0.0, 0.0, 0.0, 1.0 / w, 0.0, 0.0, 0.0, 1.0);
    let hs: Vec<Matrix3<f64>> = homographies.iter().flatten().map(|hm| scale * hm).collect();
    let mut rows: Vec<[f64; 6]> = Vec::new();
    for hm in &hs {
        let (v11, v12, v22) = (v_ij(hm, 0, 0), v_ij(hm, 0, 1), v_ij(hm, 1, 1));
        rows.push(v12);
        rows.push(std::array::from_fn(|k| v11[k] - v22[k]));
    }
    rows.push([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]); // zero skew
    let v = DMatrix::from_fn(rows.len(), 6, |r, c| rows[r][c]);
    let closed = smallest_right_singular_vector(&(v.transpose() * &v)).and_then(|b| {
        let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
        let den = b11 * b22 - b12 * b12;
        let cy = (b12 * b13 - b11 * b23) / den;
        let lambda = b33 - (b13 * b13 + cy * (b12 * b13 - b11 * b23)) / b11;
        let fx = (lambda / b11).sqrt();
        let fy = (lambda * b11 / den).sqrt();
        let cx = -b13 * fx * fx / lambda;
        let k = [fx * w, fy * w, cx * w, cy * w];
        let plausible = k.iter().all(|x| x.is_finite())
            && k[0] > 0.0
            && k[1] > 0.0
            && (0.0..w).contains(&k[2])
            && (0.0..h).contains(&k[3]);
        plausible.then_some(k)
    });
    closed.unwrap_or_else(|| focal_with_centre(&hs, w, h))
}

/// Focal length (fx = fy) with the principal point at the image centre, from h1·h2 = 0 and |h1| = |h2| in ω.
fn focal_with_centre(hs_scaled: &[Matrix3<f64>], w: f64, h: f64) -> [f64; 4] {
    let (cx, cy) = ((w - 1.0) / 2.0 / w, (h - 1.0) / 2.0 / w);
    let centre = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let (mut num, mut den) = (0.0, 0.0);
    for hm in hs_scaled {
        let m = centre * hm;
        let (a, b) = (m.column(0), m.column(1));
        // ω = diag(1/f², 1/f², 1): a·b/f² + a2·b2 = 0 and (|a|²−|b|²)/f² + a2²−b2² = 0 (in the first two coordinates).
        for (p, q) in [
            (a[0] * b[0] + a[1] * b[1], a[2] * b[2]),
            (
                a[0] * a[0] + a[1] * a[1] - b[0] * b[0] - b[1] * b[1],
                a[2] * a[2] - b[2] * b[2],
            ),
        ] {
            // p·x + q = 0 with x = 1/f²: least squares.
            num -= p * q;
            den += p * p;
        }
    }
    let f = if num > 0.0 && den > 0.0 {
        (den / num).sqrt() * w
    } else {
        w
    };
    [f, f, cx * w, cy * w]
}

/// JᵀJ, Jᵀr, the cost Σ|r|² and the RMS of each used view.
type NormalEquations = (DMatrix<f64>, DVector<f64>, f64, Vec<f64>);

struct Solved {
    rms_px: f64,
    per_view: Vec<Option<f64>>,
    std: [f64; N_INTRINSICS],
    iterations: usize,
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
    let mut dp = SMatrix::<f64, 2, 6>::zeros();
    dp.fixed_view_mut::<2, 3>(0, 0).copy_from(&d_point);
    dp.fixed_view_mut::<2, 3>(0, 3)
        .copy_from(&(-d_point * rotated.cross_matrix()));
    Some((uv, di, dp))
}

/// Normal equations over intrinsics and the poses of the used views; `None` if a point falls behind a camera.
fn normal_equations(
    views: &[CalibrationView],
    used_index: &[usize],
    camera: &CameraModel,
    poses: &[Isometry3<f64>],
    mask: &[bool; N_INTRINSICS],
) -> Option<NormalEquations> {
    let n = N_INTRINSICS + 6 * used_index.len();
    let mut jtj = DMatrix::zeros(n, n);
    let mut jtr = DVector::zeros(n);
    let mut per_view = Vec::with_capacity(used_index.len());
    let mut cost = 0.0;
    for (k, &vi) in used_index.iter().enumerate() {
        let view = &views[vi];
        let mut view_cost = 0.0;
        for (p, m) in view.object_points.iter().zip(&view.image_px) {
            let (uv, mut di, dp) = point_jacobian(camera, &poses[k], p)?;
            for (c, &free) in mask.iter().enumerate() {
                if !free {
                    di.column_mut(c).fill(0.0);
                }
            }
            let r = uv - m;
            view_cost += r.norm_squared();
            let o = N_INTRINSICS + 6 * k;
            let ii = di.transpose() * di;
            let ip = di.transpose() * dp;
            let pp = dp.transpose() * dp;
            let mut block = jtj.view_mut((0, 0), (N_INTRINSICS, N_INTRINSICS));
            block += ii;
            let mut block = jtj.view_mut((0, o), (N_INTRINSICS, 6));
            block += ip;
            let mut block = jtj.view_mut((o, 0), (6, N_INTRINSICS));
            block += ip.transpose();
            let mut block = jtj.view_mut((o, o), (6, 6));
            block += pp;
            let mut seg = jtr.rows_mut(0, N_INTRINSICS);
            seg += di.transpose() * r;
            let mut seg = jtr.rows_mut(o, 6);
            seg += dp.transpose() * r;
        }
        per_view.push((view_cost / view.object_points.len() as f64).sqrt());
        cost += view_cost;
    }
    for (c, &free) in mask.iter().enumerate() {
        if !free {
            jtj[(c, c)] = 1.0;
        }
    }
    Some((jtj, jtr, cost, per_view))
}

fn bundle(
    views: &[CalibrationView],
    used: &[bool],
    camera: &mut CameraModel,
    poses: &mut [Option<Isometry3<f64>>],
    mask: &[bool; N_INTRINSICS],
) -> Result<Solved, VisionError> {
    let used_index: Vec<usize> = (0..views.len())
        .filter(|&i| used[i] && poses[i].is_some())
        .collect();
    let mut pose_list: Vec<Isometry3<f64>> = used_index.iter().filter_map(|&i| poses[i]).collect();
    let n_points: usize = used_index
        .iter()
        .map(|&i| views[i].object_points.len())
        .sum();
    let fail = |reason: &str| VisionError::EstimationFailed {
        reason: reason.to_string(),
    };
    let (mut jtj, mut jtr, mut cost, mut per_view) =
        normal_equations(views, &used_index, camera, &pose_list, mask)
            .ok_or_else(|| fail("a point lies behind the camera at the start"))?;
    let mut lambda = INITIAL_LAMBDA;
    let mut iterations = 0;
    while iterations < MAX_ITERATIONS && lambda < MAX_LAMBDA {
        iterations += 1;
        let mut damped = jtj.clone();
        for i in 0..damped.nrows() {
            damped[(i, i)] += lambda * jtj[(i, i)].max(f64::EPSILON);
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-&jtr))) else {
            lambda *= 10.0;
            continue;
        };
        let mut trial_camera = camera.clone();
        let mut intr = intrinsics_vector(camera);
        for (c, v) in intr.iter_mut().enumerate() {
            if mask[c] {
                *v += step[c];
            }
        }
        set_intrinsics(&mut trial_camera, &intr);
        let trial_poses: Vec<Isometry3<f64>> = pose_list
            .iter()
            .enumerate()
            .map(|(k, pose)| {
                let s = step.rows(N_INTRINSICS + 6 * k, 6);
                Isometry3::from_parts(
                    Translation3::from(pose.translation.vector + Vector3::new(s[0], s[1], s[2])),
                    UnitQuaternion::from_scaled_axis(Vector3::new(s[3], s[4], s[5]))
                        * pose.rotation,
                )
            })
            .collect();
        match normal_equations(views, &used_index, &trial_camera, &trial_poses, mask) {
            Some((j2, r2, c2, pv)) if c2 <= cost && trial_camera.validate().is_ok() => {
                let decrease = cost - c2;
                (jtj, jtr, per_view) = (j2, r2, pv);
                cost = c2;
                *camera = trial_camera;
                pose_list = trial_poses;
                lambda = (lambda * 0.1).max(1e-12);
                if decrease <= COST_TOLERANCE * cost.max(f64::MIN_POSITIVE) {
                    break;
                }
            }
            _ => lambda *= 10.0,
        }
    }
    for (k, &i) in used_index.iter().enumerate() {
        poses[i] = Some(pose_list[k]);
    }
    let free = mask.iter().filter(|m| **m).count() + 6 * used_index.len();
    let dof = (2 * n_points).saturating_sub(free).max(1);
    let sigma2 = cost / dof as f64;
    let mut std = [0.0; N_INTRINSICS];
    if let Some(inv) = jtj.clone().cholesky().map(|c| c.inverse()) {
        for (c, s) in std.iter_mut().enumerate() {
            if mask[c] {
                *s = (sigma2 * inv[(c, c)]).sqrt();
            }
        }
    }
    let mut per_view_all = vec![None; views.len()];
    for (k, &i) in used_index.iter().enumerate() {
        per_view_all[i] = Some(per_view[k]);
    }
    Ok(Solved {
        rms_px: (cost / n_points.max(1) as f64).sqrt(),
        per_view: per_view_all,
        std,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;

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
            let numeric = (a - b) / (2.0 * h);
            assert!(
                (numeric.x - di[(0, c)]).abs() < 1e-4 * (1.0 + numeric.x.abs()),
                "d u / d param {c}"
            );
            assert!(
                (numeric.y - di[(1, c)]).abs() < 1e-4 * (1.0 + numeric.y.abs()),
                "d v / d param {c}"
            );
        }
        for c in 0..6 {
            let mut s = Vector6::zeros();
            s[c] = 1e-7;
            let perturb = |sign: f64| {
                let d = s * sign;
                Isometry3::from_parts(
                    Translation3::from(pose.translation.vector + Vector3::new(d[0], d[1], d[2])),
                    UnitQuaternion::from_scaled_axis(Vector3::new(d[3], d[4], d[5]))
                        * pose.rotation,
                )
            };
            let a = cam.project(&(perturb(1.0) * p)).ok_or("behind")?;
            let b = cam.project(&(perturb(-1.0) * p)).ok_or("behind")?;
            let numeric = (a - b) / 2e-7;
            assert!(
                (numeric.x - dp[(0, c)]).abs() < 1e-3 * (1.0 + numeric.x.abs()),
                "d u / d pose {c}"
            );
            assert!(
                (numeric.y - dp[(1, c)]).abs() < 1e-3 * (1.0 + numeric.y.abs()),
                "d v / d pose {c}"
            );
        }
        Ok(())
    }
}
