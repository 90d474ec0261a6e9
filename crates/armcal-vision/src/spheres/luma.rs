//! Sphere boundaries in frames with subsampled chroma: luma where it shows the boundary.
//!
//! A JPEG with subsampled chroma (4:2:2, 4:2:0: most webcams' MJPEG) keeps luma at full
//! resolution, so where a sphere differs from its background in luma, the luma boundary
//! ([`super::edges::EdgePoint::luma_px`]) is as exact as in an uncompressed frame. It covers only
//! part of the outline (a lit limb often has about the luma of a grey table), so the colour
//! points, located by the fit of a blurred step ([`super::step_fit`]), fill in the other rays,
//! weighted by their scatter. Frames with full-resolution colour do not come here.

use nalgebra::{Point2, Vector3};

use super::{BoundarySignal, edges, fit};
use crate::CameraModel;

/// Scatter of luma boundary points about the true boundary, pixels (rendered frames: median
/// 0.03 px, 90 % within 0.2 px); the colour points' is their cone's RMS.
const LUMA_POINT_SIGMA_PX: f64 = 0.1;
/// Fewest luma points for a sphere's boundary to use them (fewer say little and may be strays).
const MIN_LUMA_RAYS: usize = 8;

/// A sphere's boundary points and their cone: the luma point on every ray that has one, the
/// colour point elsewhere, weighted by their scatter (`LUMA_POINT_SIGMA_PX`, and the colour
/// cone's RMS); the colour points alone where fewer than `MIN_LUMA_RAYS` rays have a luma point.
pub(super) fn hybrid_boundary(
    points: &[edges::EdgePoint],
    colour_cone: fit::ConeFit,
    camera: &CameraModel,
    focal: f64,
) -> (Vec<Point2<f64>>, BoundarySignal, Option<fit::ConeFit>) {
    let luma_rays = points.iter().filter(|e| e.luma_px.is_some()).count();
    if luma_rays < MIN_LUMA_RAYS {
        let colour = points.iter().map(|e| e.px).collect();
        return (
            colour,
            BoundarySignal::Colour { luma_rays },
            Some(colour_cone),
        );
    }
    let colour_sigma = colour_cone.rms_px.max(LUMA_POINT_SIGMA_PX);
    let (px, sigmas): (Vec<Point2<f64>>, Vec<f64>) = points
        .iter()
        .map(|e| match e.luma_px {
            Some(l) => (l, LUMA_POINT_SIGMA_PX),
            None => (e.px, colour_sigma),
        })
        .unzip();
    let rays: Vec<Vector3<f64>> = px.iter().map(|p| camera.unproject(p)).collect();
    (
        px,
        BoundarySignal::Luma { luma_rays },
        fit::fit_cone_weighted(&rays, &sigmas, focal),
    )
}
