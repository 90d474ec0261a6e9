//! Camera calibration from views of a planar target (ChArUco corners): Zhang's closed-form start from
//! homographies, then Levenberg–Marquardt over `fx, fy, cx, cy, k1, k2, p1, p2, k3` and every view's pose.
//!
//! The bundle adjustment is a problem of the least-squares core ([`armcal_lsq`]): one 2-row block per
//! corner, the fixed distortion terms its mask. RMS is OpenCV's: `sqrt(Σ|r|² / number of points)`.
//! Pose parameters as in [`crate::pnp`].

use nalgebra::{DMatrix, Isometry3, Matrix3, Point2, Point3};

use crate::board::{BoardRejection, BoardSpec, CornerOptions, CornerRefiner, detect_corners_opts};
use crate::camera::CameraModel;
use crate::error::VisionError;
use crate::pnp::{smallest_eigenvector, solve_pnp};

mod bundle;

use bundle::bundle;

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
/// Number of intrinsic parameters: fx, fy, cx, cy, k1, k2, p1, p2, k3.
pub(crate) const N_INTRINSICS: usize = 9;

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
    views_from_images_with(spec, images, CornerRefiner::default())
}

/// [`views_from_images`] with a chosen sub-pixel corner refiner.
pub fn views_from_images_with(
    spec: &BoardSpec,
    images: &[image::GrayImage],
    refiner: CornerRefiner,
) -> Result<(Vec<CalibrationView>, Vec<Option<BoardRejection>>), VisionError> {
    let options = CornerOptions {
        refiner,
        ..CornerOptions::default()
    };
    views_from_images_opts(spec, images, options)
}

/// [`views_from_images`] with chosen [`CornerOptions`] (refiner and corner rule).
pub fn views_from_images_opts(
    spec: &BoardSpec,
    images: &[image::GrayImage],
    options: CornerOptions,
) -> Result<(Vec<CalibrationView>, Vec<Option<BoardRejection>>), VisionError> {
    let mut views = Vec::with_capacity(images.len());
    let mut rejections = Vec::with_capacity(images.len());
    for img in images {
        match detect_corners_opts(spec, img, options)? {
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
    let src: Vec<(f64, f64)> = view.object_points.iter().map(|p| (p.x, p.y)).collect();
    let dst: Vec<(f64, f64)> = view.image_px.iter().map(|p| (p.x, p.y)).collect();
    crate::pnp::homography(&src, &dst)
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
    let closed = smallest_eigenvector(&(v.transpose() * &v)).and_then(|b| {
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
