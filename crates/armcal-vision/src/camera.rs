//! Pinhole camera with OpenCV's radial–tangential distortion (k1, k2, p1, p2, k3).
//!
//! Pixel convention: the centre of the top-left pixel is (0, 0), as in OpenCV.
//! Points are in the camera frame (x right, y down, z forward, metres).

use nalgebra::{Matrix2, Matrix2x3, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::VisionError;

/// Iterations of the fixed-point undistortion (OpenCV uses 5; more for strong distortion).
const UNDISTORT_ITERATIONS: usize = 20;
/// Points closer than this to the camera plane (metres along z) cannot be projected.
const MIN_DEPTH_M: f64 = 1e-9;

/// Intrinsics and distortion of one camera, in pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    /// Image width in pixels.
    pub width_px: u32,
    /// Image height in pixels.
    pub height_px: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Distortion coefficients in OpenCV order `[k1, k2, p1, p2, k3]`.
    pub dist: [f64; 5],
}

/// Widest or tallest image a camera model may describe, pixels (a 20000 px side is past any webcam).
pub const MAX_IMAGE_SIDE_PX: u32 = 20_000;
/// Largest focal length or principal point coordinate, pixels.
pub const MAX_FOCAL_PX: f64 = 1.0e6;
/// Largest magnitude of a distortion coefficient.
pub const MAX_DISTORTION: f64 = 1.0e4;

impl CameraModel {
    /// A camera without distortion.
    pub fn pinhole(width_px: u32, height_px: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            width_px,
            height_px,
            fx,
            fy,
            cx,
            cy,
            dist: [0.0; 5],
        }
    }

    /// The public camera of the Manus platform (640×480), without distortion.
    pub fn manus_default() -> Self {
        Self::pinhole(640, 480, 657.59, 660.95, 316.50, 227.61)
    }

    /// Checks that the intrinsics are usable (positive focal lengths, finite values, a non-empty image).
    pub fn validate(&self) -> Result<(), VisionError> {
        let finite = [self.fx, self.fy, self.cx, self.cy]
            .iter()
            .chain(self.dist.iter())
            .all(|v| v.is_finite());
        let sane = self.width_px <= MAX_IMAGE_SIDE_PX
            && self.height_px <= MAX_IMAGE_SIDE_PX
            && self.fx <= MAX_FOCAL_PX
            && self.fy <= MAX_FOCAL_PX
            && self.cx.abs() <= MAX_FOCAL_PX
            && self.cy.abs() <= MAX_FOCAL_PX
            && self.dist.iter().all(|d| d.abs() <= MAX_DISTORTION);
        if !finite
            || !sane
            || self.fx <= 0.0
            || self.fy <= 0.0
            || self.width_px == 0
            || self.height_px == 0
        {
            return Err(VisionError::InvalidCamera {
                reason: format!(
                    "fx={} fy={} cx={} cy={} image_width={} image_height={} dist={:?} (fx, fy > 0; at most {MAX_FOCAL_PX} px; sides 1 to {MAX_IMAGE_SIDE_PX} px; |dist| at most {MAX_DISTORTION})",
                    self.fx, self.fy, self.cx, self.cy, self.width_px, self.height_px, self.dist
                ),
            });
        }
        Ok(())
    }

    /// Applies the distortion to normalised image coordinates (x/z, y/z).
    pub fn distort_normalized(&self, xn: f64, yn: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = xn * xn + yn * yn;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn);
        let yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn;
        (xd, yd)
    }

    /// Jacobian of [`Self::distort_normalized`] with respect to `(xn, yn)`.
    pub fn distortion_jacobian(&self, xn: f64, yn: f64) -> Matrix2<f64> {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = xn * xn + yn * yn;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let d_radial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let dxx = radial + 2.0 * xn * xn * d_radial + 2.0 * p1 * yn + 6.0 * p2 * xn;
        let dxy = 2.0 * xn * yn * d_radial + 2.0 * p1 * xn + 2.0 * p2 * yn;
        let dyx = 2.0 * xn * yn * d_radial + 2.0 * p1 * xn + 2.0 * p2 * yn;
        let dyy = radial + 2.0 * yn * yn * d_radial + 6.0 * p1 * yn + 2.0 * p2 * xn;
        Matrix2::new(dxx, dxy, dyx, dyy)
    }

    /// Projects a point in the camera frame and returns the 2×3 Jacobian d(pixel)/d(point); `None` behind the camera.
    pub fn project_with_jacobian(
        &self,
        p_in_camera: &Point3<f64>,
    ) -> Option<(Point2<f64>, Matrix2x3<f64>)> {
        let z = p_in_camera.z;
        if z <= MIN_DEPTH_M {
            return None;
        }
        let (xn, yn) = (p_in_camera.x / z, p_in_camera.y / z);
        let (xd, yd) = self.distort_normalized(xn, yn);
        let d_norm = Matrix2x3::new(1.0 / z, 0.0, -xn / z, 0.0, 1.0 / z, -yn / z);
        let d_dist = self.distortion_jacobian(xn, yn);
        let focal = Matrix2::new(self.fx, 0.0, 0.0, self.fy);
        Some((
            Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy),
            focal * d_dist * d_norm,
        ))
    }

    /// Inverts [`Self::distort_normalized`] by fixed-point iteration.
    pub fn undistort_normalized(&self, xd: f64, yd: f64) -> (f64, f64) {
        if self.dist.iter().all(|&k| k == 0.0) {
            return (xd, yd);
        }
        let [k1, k2, p1, p2, k3] = self.dist;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..UNDISTORT_ITERATIONS {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (xd - dx) / radial;
            y = (yd - dy) / radial;
        }
        (x, y)
    }

    /// Projects a point in the camera frame to pixels (with distortion); `None` behind the camera.
    pub fn project(&self, p_in_camera: &Point3<f64>) -> Option<Point2<f64>> {
        if p_in_camera.z <= MIN_DEPTH_M {
            return None;
        }
        let (xd, yd) =
            self.distort_normalized(p_in_camera.x / p_in_camera.z, p_in_camera.y / p_in_camera.z);
        Some(Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Pixel → normalised undistorted coordinates (x/z, y/z).
    pub fn pixel_to_normalized(&self, px: &Point2<f64>) -> Point2<f64> {
        let xd = (px.x - self.cx) / self.fx;
        let yd = (px.y - self.cy) / self.fy;
        let (x, y) = self.undistort_normalized(xd, yd);
        Point2::new(x, y)
    }

    /// Unit viewing ray through a pixel, in the camera frame.
    pub fn unproject(&self, px: &Point2<f64>) -> Vector3<f64> {
        let n = self.pixel_to_normalized(px);
        Vector3::new(n.x, n.y, 1.0).normalize()
    }

    /// Removes lens distortion from a pixel position: the pixel an ideal pinhole camera would see.
    pub fn undistort_pixel(&self, px: &Point2<f64>) -> Point2<f64> {
        let n = self.pixel_to_normalized(px);
        Point2::new(self.fx * n.x + self.cx, self.fy * n.y + self.cy)
    }

    /// Whether a pixel lies inside the image with `margin_px` to spare on every side.
    pub fn contains(&self, px: &Point2<f64>, margin_px: f64) -> bool {
        px.x >= -0.5 + margin_px
            && px.y >= -0.5 + margin_px
            && px.x <= f64::from(self.width_px) - 0.5 - margin_px
            && px.y <= f64::from(self.height_px) - 0.5 - margin_px
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn project_unproject_round_trip_with_distortion() {
        let mut cam = CameraModel::manus_default();
        cam.dist = [-0.12, 0.05, 0.001, -0.0008, -0.01];
        for &(x, y, z) in &[(0.1, -0.05, 0.6), (-0.2, 0.15, 0.8), (0.0, 0.0, 0.5)] {
            let p = Point3::new(x, y, z);
            let px = cam.project(&p).unwrap_or(Point2::origin());
            let ray = cam.unproject(&px);
            let expected = p.coords.normalize();
            assert_relative_eq!(ray, expected, epsilon = 1e-10);
        }
    }

    #[test]
    fn projection_jacobian_matches_central_differences() -> Result<(), &'static str> {
        let mut cam = CameraModel::manus_default();
        cam.dist = [-0.2, 0.08, 0.002, -0.001, -0.02];
        let p = Point3::new(0.12, -0.09, 0.45);
        let (_, jac) = cam
            .project_with_jacobian(&p)
            .ok_or("point in front must project")?;
        let h = 1e-7;
        for k in 0..3 {
            let mut plus = p;
            let mut minus = p;
            plus[k] += h;
            minus[k] -= h;
            let a = cam.project(&plus).ok_or("perturbed point must project")?;
            let b = cam.project(&minus).ok_or("perturbed point must project")?;
            let numeric = (a - b) / (2.0 * h);
            assert_relative_eq!(jac[(0, k)], numeric.x, epsilon = 1e-4, max_relative = 1e-6);
            assert_relative_eq!(jac[(1, k)], numeric.y, epsilon = 1e-4, max_relative = 1e-6);
        }
        Ok(())
    }

    #[test]
    fn behind_camera_is_none() {
        let cam = CameraModel::manus_default();
        assert!(cam.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }
}
