//! Gradient-orthogonality sub-pixel refinement of chessboard corners (Förstner's operator, as OpenCV's
//! `cornerSubPix`), with the window of each ChArUco corner limited by its distance to the nearest marker
//! corner (as OpenCV's `CharucoDetector`), so that the markers' black borders never enter the fit.
//!
//! At the true corner `q`, every image gradient `∇I(p)` in the window is orthogonal to `p − q` (on a flat
//! patch the gradient is zero, on an edge through `q` it is normal to `p − q`); `q` solves
//! `Σ w ∇I∇Iᵀ · q = Σ w ∇I∇Iᵀ · p` with Gaussian weights `w`, re-centred until it moves less than
//! [`SUBPIX_EPS_PX`].

use image::GrayImage;
use nalgebra::{Point2, Vector2};

/// Most iterations per corner (OpenCV's ArUco `cornerRefinementMaxIterations`).
pub const SUBPIX_MAX_ITERATIONS: usize = 30;
/// A step shorter than this ends the iteration, pixels (OpenCV's `cornerRefinementMinAccuracy`).
pub const SUBPIX_EPS_PX: f64 = 0.1;
/// Largest half-window, pixels (OpenCV's ChArUco limit).
pub const MAX_HALF_WINDOW_PX: i32 = 10;
/// Pixels kept between the window's edge and the nearest marker corner (OpenCV's safety margin).
pub const MARKER_CLEARANCE_PX: f64 = 2.0;
/// A refinement moving a corner farther than this from its saddle-point start is refused, pixels. On the
/// shared photos the two agree within 1.5 px wherever OpenCV's corners fit their view; the refinement moved
/// 2–13 px only where its window reached a marker's border (close or blurred views), as OpenCV's does.
pub const MAX_SHIFT_FROM_START_PX: f64 = 1.0;
/// Smallest structure tensor determinant treated as a corner (a flat or one-edge patch is singular).
const MIN_DETERMINANT: f64 = 1e-9;

/// Half-window for a corner whose nearest marker corner is `marker_distance_px` away: `⌊d − 2⌋` in `[1, 10]`.
pub fn half_window_px(marker_distance_px: f64) -> i32 {
    let w = (marker_distance_px - MARKER_CLEARANCE_PX).floor();
    if w.is_finite() {
        (w as i32).clamp(1, MAX_HALF_WINDOW_PX)
    } else {
        1
    }
}

/// Bilinear sample at `(x, y)` (pixel centres at integers), the border replicated.
fn sample(image: &GrayImage, x: f64, y: f64) -> f64 {
    let (w, h) = image.dimensions();
    let (max_x, max_y) = (f64::from(w) - 1.0, f64::from(h) - 1.0);
    let (x, y) = (x.clamp(0.0, max_x), y.clamp(0.0, max_y));
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as u32, y0 as u32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let p = |x: u32, y: u32| f64::from(image.get_pixel(x, y).0[0]);
    (p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy)
        + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy
}

/// Refines one corner from `start` with a `(2·half+1)²` window; `None` when the patch has no corner
/// (singular structure tensor), the result left the window or moved more than [`MAX_SHIFT_FROM_START_PX`].
pub fn refine_corner(image: &GrayImage, start: Point2<f64>, half: i32) -> Option<Point2<f64>> {
    let (w, h) = image.dimensions();
    if w < 2 || h < 2 || half < 1 {
        return None;
    }
    let n = (2 * half + 1) as usize;
    let weight: Vec<f64> = (0..n)
        .map(|k| {
            let t = (k as f64 - f64::from(half)) / f64::from(half);
            (-t * t).exp()
        })
        .collect();
    let side = n + 2;
    let mut patch = vec![0.0; side * side];
    let mut q = start;
    for _ in 0..SUBPIX_MAX_ITERATIONS {
        // Patch of (n + 2)² samples centred on q, for central differences over the n² window.
        for (r, row) in patch.chunks_exact_mut(side).enumerate() {
            let y = q.y + r as f64 - f64::from(half + 1);
            for (c, v) in row.iter_mut().enumerate() {
                *v = sample(image, q.x + c as f64 - f64::from(half + 1), y);
            }
        }
        let (mut a, mut b, mut c, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let py = i as f64 - f64::from(half);
            for j in 0..n {
                let px = j as f64 - f64::from(half);
                let m = weight[i] * weight[j];
                let gx = patch[(i + 1) * side + j + 2] - patch[(i + 1) * side + j];
                let gy = patch[(i + 2) * side + j + 1] - patch[i * side + j + 1];
                let (gxx, gxy, gyy) = (gx * gx * m, gx * gy * m, gy * gy * m);
                a += gxx;
                b += gxy;
                c += gyy;
                b1 += gxx * px + gxy * py;
                b2 += gxy * px + gyy * py;
            }
        }
        let det = a * c - b * b;
        if det.abs() <= MIN_DETERMINANT * (a * c).max(1.0) {
            return None;
        }
        let step = Vector2::new(c * b1 - b * b2, a * b2 - b * b1) / det;
        q += step;
        if !(q.x >= 0.0 && q.y >= 0.0 && q.x <= f64::from(w - 1) && q.y <= f64::from(h - 1)) {
            return None;
        }
        if step.norm() <= SUBPIX_EPS_PX {
            break;
        }
    }
    let moved = q - start;
    (moved.x.abs() <= f64::from(half)
        && moved.y.abs() <= f64::from(half)
        && moved.norm() <= MAX_SHIFT_FROM_START_PX)
        .then_some(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A blurred (box-filtered by area sampling) chessboard corner at `(x0, y0)`.
    fn corner_image(x0: f64, y0: f64) -> GrayImage {
        GrayImage::from_fn(41, 41, |x, y| {
            let mut s = 0.0_f64;
            for k in 0..8 {
                for l in 0..8 {
                    let (u, v) = (
                        f64::from(x) - 0.5 + (f64::from(k) + 0.5) / 8.0,
                        f64::from(y) - 0.5 + (f64::from(l) + 0.5) / 8.0,
                    );
                    s += if (u < x0) == (v < y0) { 40.0 } else { 215.0 };
                }
            }
            image::Luma([(s / 64.0).round() as u8])
        })
    }

    #[test]
    fn finds_a_sub_pixel_corner_from_a_pixel_away() {
        let img = corner_image(20.3, 19.7);
        // A 5×5 window sees an unblurred edge through few pixels: 0.06 px measured, 0.035 with a 9×9 one.
        for (half, limit) in [(2, 0.08), (4, 0.05), (7, 0.05)] {
            let q = refine_corner(&img, Point2::new(21.0, 19.0), half).expect("a corner");
            assert!(
                (q - Point2::new(20.3, 19.7)).norm() < limit,
                "half {half}: {q}"
            );
        }
    }

    #[test]
    fn a_flat_patch_has_no_corner() {
        let img = GrayImage::from_pixel(30, 30, image::Luma([128]));
        assert_eq!(refine_corner(&img, Point2::new(15.0, 15.0), 3), None);
    }

    #[test]
    fn window_follows_the_marker_distance() {
        assert_eq!(half_window_px(2.5), 1);
        assert_eq!(half_window_px(5.7), 3);
        assert_eq!(half_window_px(40.0), MAX_HALF_WINDOW_PX);
        assert_eq!(half_window_px(f64::NAN), 1);
    }
}
