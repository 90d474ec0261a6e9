//! Overlay images: what the detector saw in a frame, drawn over it, so a user can check a rejected
//! frame (or a suspicious measurement) at a glance.
//!
//! - a border: green for an accepted frame, red for a rejected one;
//! - the ChArUco corners found: yellow crosses;
//! - every orange blob: a clean sphere as its fitted boundary ellipse (green) with its bias-corrected
//!   centre (a green cross); a defective blob (partial, merged, blurred) as a red cross and circle;
//! - accepted frames also show the robot base axes from W (x red, y green, z blue, 50 mm), the pattern
//!   spheres re-projected from G (cyan circles) and the measured tool point (a magenta cross).
//!
//! Drawing re-runs the detectors on the frame: overlays cost time only when asked for.

use image::{Rgb, RgbImage};
use nalgebra::{Point2, Point3};

use crate::CameraModel;
use crate::board::{BoardSpec, detect_corners};
use crate::measure::{FrameResult, grayscale};
use crate::pattern::PatternSpec;
use crate::spheres::{BlobDefect, detect_spheres};

const GREEN: Rgb<u8> = Rgb([40, 220, 60]);
const RED: Rgb<u8> = Rgb([235, 40, 40]);
const YELLOW: Rgb<u8> = Rgb([250, 230, 20]);
const CYAN: Rgb<u8> = Rgb([20, 220, 240]);
const MAGENTA: Rgb<u8> = Rgb([240, 40, 230]);
const BLUE: Rgb<u8> = Rgb([40, 90, 255]);
/// Width of the accepted/rejected border, pixels.
const BORDER_PX: u32 = 4;
/// Length of the drawn base axes, metres.
const AXIS_LENGTH_M: f64 = 0.05;

/// The frame with what was found drawn over it (see the module docs for the legend).
pub fn draw_overlay(
    image: &RgbImage,
    camera: &CameraModel,
    board: &BoardSpec,
    pattern: &PatternSpec,
    result: &FrameResult,
) -> RgbImage {
    let mut out = image.clone();
    if let Ok(Ok(corners)) = detect_corners(board, &grayscale(image)) {
        for p in &corners.image_px {
            cross(&mut out, *p, 3.0, YELLOW);
        }
    }
    let detections = detect_spheres(image, camera, pattern);
    for s in &detections.spheres {
        let e = &s.ellipse;
        ellipse(&mut out, e.centre, e.axes, e.angle, GREEN);
        cross(&mut out, s.centre_px, 3.0, GREEN);
    }
    for d in &detections.defects {
        let c = match d {
            BlobDefect::Partial { centroid_px, .. }
            | BlobDefect::Merged { centroid_px, .. }
            | BlobDefect::CutByBorder { centroid_px } => *centroid_px,
        };
        cross(&mut out, c, 8.0, RED);
        ellipse(&mut out, c, [10.0, 10.0], 0.0, RED);
    }
    let accepted = if let FrameResult::Accepted(m) = result {
        let w = &m.board.camera_from_base;
        let origin = w * Point3::origin();
        for (axis, colour) in [(0, RED), (1, GREEN), (2, BLUE)] {
            let mut tip = Point3::origin();
            tip[axis] = AXIS_LENGTH_M;
            segment_3d(&mut out, camera, &origin, &(w * tip), colour);
        }
        let g = &m.pattern.camera_from_pattern;
        for c in pattern.centres() {
            if let Some(px) = camera.project(&(g * c)) {
                ellipse(&mut out, px, [4.0, 4.0], 0.0, CYAN);
            }
        }
        if let Some(px) = camera.project(&(w * m.tool.tool_in_base)) {
            cross(&mut out, px, 6.0, MAGENTA);
        }
        true
    } else {
        false
    };
    border(&mut out, if accepted { GREEN } else { RED });
    out
}

fn put(img: &mut RgbImage, x: f64, y: f64, colour: Rgb<u8>) {
    let (xr, yr) = (x.round(), y.round());
    if xr >= 0.0 && yr >= 0.0 && xr < f64::from(img.width()) && yr < f64::from(img.height()) {
        img.put_pixel(xr as u32, yr as u32, colour);
    }
}

/// A straight line, one sample per pixel of its length.
fn line(img: &mut RgbImage, a: Point2<f64>, b: Point2<f64>, colour: Rgb<u8>) {
    let n = (b - a).abs().max().ceil().clamp(1.0, 4096.0) as usize;
    for k in 0..=n {
        let p = a + (b - a) * (k as f64 / n as f64);
        put(img, p.x, p.y, colour);
    }
}

fn cross(img: &mut RgbImage, c: Point2<f64>, half: f64, colour: Rgb<u8>) {
    line(
        img,
        c - nalgebra::Vector2::new(half, 0.0),
        c + nalgebra::Vector2::new(half, 0.0),
        colour,
    );
    line(
        img,
        c - nalgebra::Vector2::new(0.0, half),
        c + nalgebra::Vector2::new(0.0, half),
        colour,
    );
}

/// An ellipse with semi-axes `axes` (major along `angle`), as a closed polyline.
fn ellipse(img: &mut RgbImage, c: Point2<f64>, axes: [f64; 2], angle: f64, colour: Rgb<u8>) {
    let steps = 64;
    let (ca, sa) = (angle.cos(), angle.sin());
    let at = |k: usize| {
        let t = std::f64::consts::TAU * k as f64 / steps as f64;
        let (u, v) = (axes[0] * t.cos(), axes[1] * t.sin());
        Point2::new(c.x + ca * u - sa * v, c.y + sa * u + ca * v)
    };
    for k in 0..steps {
        line(img, at(k), at(k + 1), colour);
    }
}

/// A 3D segment in the camera frame, projected through the lens in small steps (so distortion
/// bends it as it bends the scene); parts behind the camera are not drawn.
fn segment_3d(
    img: &mut RgbImage,
    camera: &CameraModel,
    a: &Point3<f64>,
    b: &Point3<f64>,
    colour: Rgb<u8>,
) {
    let steps = 16;
    let mut prev: Option<Point2<f64>> = None;
    for k in 0..=steps {
        let p = a + (b - a) * (f64::from(k) / f64::from(steps));
        let px = camera.project(&p);
        if let (Some(p0), Some(p1)) = (prev, px) {
            line(img, p0, p1, colour);
            line(
                img,
                p0 + nalgebra::Vector2::new(1.0, 0.0),
                p1 + nalgebra::Vector2::new(1.0, 0.0),
                colour,
            );
        }
        prev = px;
    }
}

fn border(img: &mut RgbImage, colour: Rgb<u8>) {
    let (w, h) = img.dimensions();
    for y in 0..h {
        for x in 0..w {
            if x < BORDER_PX || y < BORDER_PX || x + BORDER_PX >= w || y + BORDER_PX >= h {
                img.put_pixel(x, y, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_crosses_and_ellipses_land_where_asked_and_clip_at_the_edges() {
        let mut img = RgbImage::new(40, 30);
        line(&mut img, Point2::new(2.0, 5.0), Point2::new(30.0, 5.0), RED);
        assert_eq!(*img.get_pixel(2, 5), RED);
        assert_eq!(*img.get_pixel(16, 5), RED);
        assert_eq!(*img.get_pixel(30, 5), RED);
        assert_eq!(*img.get_pixel(16, 6), Rgb([0, 0, 0]));
        cross(&mut img, Point2::new(39.0, 29.0), 5.0, GREEN);
        assert_eq!(*img.get_pixel(36, 29), GREEN);
        ellipse(&mut img, Point2::new(20.0, 15.0), [8.0, 4.0], 0.0, CYAN);
        assert_eq!(*img.get_pixel(28, 15), CYAN);
        assert_eq!(*img.get_pixel(20, 11), CYAN);
        assert_eq!(*img.get_pixel(20, 15), Rgb([0, 0, 0]));
        border(&mut img, GREEN);
        assert_eq!(*img.get_pixel(0, 0), GREEN);
        assert_eq!(*img.get_pixel(20, 15), Rgb([0, 0, 0]));
    }
}
