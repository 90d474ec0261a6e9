//! Fast exact undistortion of the pixel-corner grid: Newton's method on the distortion model,
//! each corner starting from its left neighbour's solution (two or three steps suffice).

use armcal_vision::CameraModel;
use nalgebra::Point2;

/// Newton steps at most per corner (the first corner of a row may need more).
const MAX_NEWTON_STEPS: usize = 12;
/// Stop when the residual of the distortion is below this (normalised units, ≈ 1e-10 px).
const NEWTON_TOLERANCE: f64 = 1e-13;

/// Distorted coordinates and the 2×2 Jacobian `[dxd/dx, dxd/dy, dyd/dx, dyd/dy]`.
fn distort_with_jacobian(camera: &CameraModel, x: f64, y: f64) -> ((f64, f64), [f64; 4]) {
    let [k1, k2, p1, p2, k3] = camera.dist;
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    let d = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    let off = 2.0 * d * x * y + 2.0 * p1 * x + 2.0 * p2 * y;
    let j = [
        radial + 2.0 * d * x * x + 2.0 * p1 * y + 6.0 * p2 * x,
        off,
        off,
        radial + 2.0 * d * y * y + 6.0 * p1 * y + 2.0 * p2 * x,
    ];
    ((xd, yd), j)
}

/// Undistorts distorted normalised coordinates starting from `guess`.
fn undistort_from(camera: &CameraModel, xd: f64, yd: f64, guess: (f64, f64)) -> (f64, f64) {
    let (mut x, mut y) = guess;
    for _ in 0..MAX_NEWTON_STEPS {
        let ((fx, fy), j) = distort_with_jacobian(camera, x, y);
        let (ex, ey) = (fx - xd, fy - yd);
        if ex.abs() < NEWTON_TOLERANCE && ey.abs() < NEWTON_TOLERANCE {
            break;
        }
        let det = j[0] * j[3] - j[1] * j[2];
        if det.abs() < 1e-12 {
            return camera.undistort_normalized(xd, yd);
        }
        x -= (j[3] * ex - j[1] * ey) / det;
        y -= (-j[2] * ex + j[0] * ey) / det;
    }
    (x, y)
}

/// Undistorted normalised coordinates of the pixel corners `(x − 0.5, y − 0.5)`,
/// `x ∈ 0..=width`, `y ∈ 0..=height`, row-major.
pub fn corner_grid(camera: &CameraModel) -> Vec<[f64; 2]> {
    let (w, h) = (camera.width_px as usize, camera.height_px as usize);
    let mut out = Vec::with_capacity((w + 1) * (h + 1));
    let no_distortion = camera.dist.iter().all(|&k| k == 0.0);
    for y in 0..=h {
        let yd = (y as f64 - 0.5 - camera.cy) / camera.fy;
        let mut guess: Option<(f64, f64)> = None;
        for x in 0..=w {
            let xd = (x as f64 - 0.5 - camera.cx) / camera.fx;
            let (xu, yu) = if no_distortion {
                (xd, yd)
            } else {
                let start = guess.unwrap_or_else(|| camera.undistort_normalized(xd, yd));
                undistort_from(camera, xd, yd, start)
            };
            guess = Some((xu, yu));
            out.push([xu, yu]);
        }
    }
    out
}

/// The corner grid entry of pixel corner `(x, y)` as a point (for tests).
pub fn corner(grid: &[[f64; 2]], camera: &CameraModel, x: usize, y: usize) -> Option<Point2<f64>> {
    grid.get(y * (camera.width_px as usize + 1) + x)
        .map(|c| Point2::new(c[0], c[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_grid_inverts_the_distortion() {
        let mut camera = CameraModel::manus_default();
        camera.dist = [-0.12, 0.06, 0.0008, -0.0005, 0.01];
        let grid = corner_grid(&camera);
        for &(x, y) in &[
            (0usize, 0usize),
            (640, 480),
            (320, 240),
            (17, 401),
            (600, 3),
        ] {
            let n = corner(&grid, &camera, x, y);
            let back = n.map(|n| camera.distort_normalized(n.x, n.y));
            let xd = (x as f64 - 0.5 - camera.cx) / camera.fx;
            let yd = (y as f64 - 0.5 - camera.cy) / camera.fy;
            assert!(
                back.is_some_and(|(bx, by)| (bx - xd).abs() < 1e-12 && (by - yd).abs() < 1e-12)
            );
        }
    }
}
