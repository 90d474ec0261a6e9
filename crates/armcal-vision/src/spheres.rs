//! The sphere pattern in one image: colour segmentation, sub-pixel boundaries, sphere centres with
//! perspective bias correction, correspondence of identical spheres, and the pattern pose.
//!
//! 1. HSV segmentation ([`segment`]) and 8-connected blobs.
//! 2. Boundary points along rays from each blob's centroid ([`edges`]), at the half level of the
//!    red-minus-blue signal between the local inside and outside levels; where the sphere differs
//!    from its background in luma, the luma boundary too, and the colour points are moved onto it
//!    ([`luma`]: subsampled chroma puts the colour boundary up to about a pixel off).
//! 3. Per blob, a direct ellipse fit in pixels (shape checks, and the naive centre) and a robust fit
//!    of the sphere's tangent cone to the undistorted boundary rays ([`fit`]): its axis is the true
//!    centre direction (the ellipse centre is biased by perspective), its half-angle gives the depth.
//! 4. Correspondence: every assignment of blobs to pattern spheres is scored by absolute orientation
//!    of the 3D centres; the best few are refined on reprojection ([`pose`]); the best must beat the
//!    second by a ratio, else the hint pose breaks the tie, else the frame is ambiguous.
//!
//! Motion blur is judged on the whole pattern ([`sharpness`]): the outer half-widths of its
//! spheres' luma edges, pooled by direction, widen along a smear and not across it; compression and
//! chroma subsampling leave luma sharp.

mod correspondence;
pub mod edges;
pub mod fit;
pub mod luma;
pub mod pose;
pub mod segment;
pub mod sharpness;
pub mod step_fit;

use image::RgbImage;
use nalgebra::{Isometry3, Matrix6, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::CameraModel;
use crate::decode::ChromaSampling;
use crate::measure::Rejection;
use crate::pattern::PatternSpec;
use correspondence::solve_correspondence;
pub use correspondence::{MAX_POSE_RMS_PX, MIN_AMBIGUITY_RATIO};
use fit::Ellipse;

/// JSON has no infinity: a non-finite value is written as `null`, and `null` reads back as infinity.
mod infinity_as_null {
    /// Writes `v`, or `null` when it is not finite.
    pub fn serialize<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    /// Reads a number, or `null` as infinity.
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

/// A blob is a clean sphere when at least this fraction of its rays gave cone inliers.
const MIN_INLIER_FRACTION: f64 = 0.8;
/// RMS of a clean sphere's boundary about its cone, pixels: noise gives ≈ 0.05–0.2, JPEG's
/// blocky chroma (the boundary is found in red minus blue) 0.3–0.7 at quality 70–95; a sphere
/// partly hidden or merged with something orange gives more.
const MAX_CONE_RMS_PX: f64 = 0.8;
/// The same limit for a frame with subsampled colour, whose colour is blurred over a chroma
/// sample and quantised in blocks of 16 pixels: on rendered frames at quality 70–95 with 4:2:2
/// or 4:2:0 chroma, the colour boundaries of whole spheres measured 0.59 px (median), 0.94 (90th
/// percentile), 1.29 (99th); a merged or partial sphere still fails the inlier and area tests.
const MAX_CONE_RMS_SUBSAMPLED_PX: f64 = 1.3;
/// A blob more elongated than this (moment axes ratio) holds more than one sphere: one sphere's
/// image is at most 1/cos 35° ≈ 1.22 times longer than wide at this camera's image corners.
const MERGED_ELONGATION: f64 = 1.4;
/// A blob this much larger than its fitted sphere holds more than one sphere (with subsampled
/// colour, than the fitted sphere widened by [`chroma_reach_px`]).
const MERGED_AREA_RATIO: f64 = 1.3;
/// A pattern whose luma edges widen along one direction by more than this (pixels, see
/// [`sharpness::directional_widening`]) is smeared by motion. On the rendered webcam matrix, sharp
/// frames (defocus σ ≤ 0.8 px, JPEG at quality ≥ 70 with any chroma subsampling, noise, shading,
/// the arm and the board behind) measure 0.42–0.98 px, 3 px of motion blur in any direction
/// 1.05–1.51 px and 6 px 1.6–2.2 px; the independent frames' 3 px frame 1.26 px.
const MAX_DIRECTIONAL_WIDENING_PX: f64 = 1.02;
/// Where luma has too few edges to judge (every sphere on a background of its own luma, or a smear
/// so long that no edge reaches a flat outside), the red-minus-blue edges decide, with the limit
/// of a sharp uncompressed frame (2–3 px soft to harsh light, 3 px of motion blur 3.5–4.2 px). A
/// sharp 4:2:0 or 4:2:2 JPEG measures 4.1–5.0 px there, so without luma edges it is rejected too:
/// the safe side, as its sharpness cannot be shown.
const MAX_CHROMA_EDGE_WIDTH_PX: f64 = 3.3;
/// Blobs smaller than this (pixels) are left out of the sharpness: specks and slivers of orange
/// whose edges are not a sphere's.
const MIN_SHARPNESS_AREA_PX: usize = 100;
/// Most spheres for the exhaustive correspondence search (7! = 5040 assignments).
pub const MAX_SPHERES: usize = 7;
/// One sphere found in the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SphereObservation {
    /// Projection of the sphere centre, pixels (bias-corrected).
    #[serde(with = "crate::serde_fields::point2")]
    pub centre_px: Point2<f64>,
    /// Radius of the sphere's image, pixels (the boundary ellipse's √(a·b)).
    pub radius_px: f64,
    /// Centre of the boundary ellipse, pixels (the naive, perspective-biased estimate).
    #[serde(with = "crate::serde_fields::point2")]
    pub ellipse_centre_px: Point2<f64>,
    /// Sphere centre in the camera frame from the tangent cone (depth from the apparent size), metres.
    #[serde(with = "crate::serde_fields::point3")]
    pub centre_in_camera: Point3<f64>,
    /// The boundary ellipse in pixels.
    pub ellipse: Ellipse,
    /// RMS of the boundary about the fitted cone, pixels.
    pub cone_rms_px: f64,
    /// Boundary points used / rays cast.
    pub inliers: usize,
    /// Blob area, pixels.
    pub area_px: usize,
    /// Median outer half-width of the sphere's luma edges, pixels (or the 80th percentile of the
    /// red-minus-blue widths where luma has too little contrast; 0 where neither has edges).
    pub edge_width_px: f64,
    /// What the boundary points (and so the centre) were located on.
    #[serde(default)]
    pub boundary: BoundarySignal,
}

/// What a sphere's boundary points were located on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "signal", rename_all = "snake_case")]
pub enum BoundarySignal {
    /// Subsampled colour: luma where the sphere differs from its background in luma, the colour
    /// elsewhere (see [`luma`]).
    Luma {
        /// Rays with a luma point.
        luma_rays: usize,
    },
    /// The colour points alone: always with full-resolution colour; with subsampled colour where
    /// the sphere has about the luma of its background on too much of its outline.
    Colour {
        /// Rays with a luma point.
        luma_rays: usize,
    },
}

impl Default for BoundarySignal {
    fn default() -> Self {
        Self::Colour { luma_rays: 0 }
    }
}

/// Why a coloured blob is not a clean sphere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "defect", rename_all = "snake_case")]
pub enum BlobDefect {
    /// Too few clean boundary points (occluded, cut by the image border, or not a sphere).
    Partial {
        /// Blob centroid, pixels.
        #[serde(with = "crate::serde_fields::point2")]
        centroid_px: Point2<f64>,
        /// Fraction of rays that gave inliers.
        inlier_fraction: f64,
    },
    /// More area than one sphere: two or more spheres (or a sphere and something orange) touch.
    Merged {
        /// Blob centroid, pixels.
        #[serde(with = "crate::serde_fields::point2")]
        centroid_px: Point2<f64>,
        /// Blob area over the fitted sphere's image area (widened by the chroma's reach in a
        /// frame with subsampled colour).
        area_ratio: f64,
    },
    /// The blob touches the image border: the sphere is only partly in the picture.
    CutByBorder {
        /// Blob centroid, pixels.
        #[serde(with = "crate::serde_fields::point2")]
        centroid_px: Point2<f64>,
    },
}

/// All coloured blobs of one image, sorted into clean spheres and defects.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SphereDetections {
    /// Clean spheres.
    pub spheres: Vec<SphereObservation>,
    /// Blobs that are not clean spheres.
    pub defects: Vec<BlobDefect>,
    /// Directional widening of the luma edges of every sphere-like blob, pixels (see
    /// [`sharpness::directional_widening`]); `None` where luma has too few edges.
    #[serde(default)]
    pub directional_widening_px: Option<f64>,
    /// 80th percentile of the red-minus-blue edge widths of every sphere-like blob, pixels
    /// (`None` without edges).
    #[serde(default)]
    pub chroma_width_px: Option<f64>,
}

/// Finds the pattern-coloured spheres of radius `pattern.radius()` in an image with colour at
/// full resolution (see [`detect_spheres_with_chroma`]).
pub fn detect_spheres(
    image: &RgbImage,
    camera: &CameraModel,
    pattern: &PatternSpec,
) -> SphereDetections {
    detect_spheres_with_chroma(image, ChromaSampling::Full, camera, pattern)
}

/// Finds the pattern-coloured spheres of radius `pattern.radius()` in the image, whose colour
/// was stored as `chroma` says (see [`crate::decode::chroma_sampling`]): with full-resolution
/// colour the boundaries are the colour edges; with subsampled colour, the luma edges where the
/// sphere differs from its background in luma, and the colour edges moved onto them elsewhere
/// ([`luma`]).
pub fn detect_spheres_with_chroma(
    image: &RgbImage,
    chroma: ChromaSampling,
    camera: &CameraModel,
    pattern: &PatternSpec,
) -> SphereDetections {
    let subsampled = chroma != ChromaSampling::Full;
    let reach_px = chroma_reach_px(chroma);
    // The light's colour from the scene's white, so a cast does not move the colour test or the edges.
    let gains = segment::white_balance_gains(image);
    let mask = segment::colour_mask_with_gains(image, &pattern.colour, gains);
    let blobs = segment::connected_components(
        &mask,
        image.width(),
        image.height(),
        segment::MIN_BLOB_AREA_PX,
    );
    let score = edges::ScoreImage::with_gains(image, gains);
    let focal = 0.5 * (camera.fx + camera.fy);
    let scans: Vec<edges::EdgeScan> = blobs
        .iter()
        .map(|b| edges::edge_points_with(&score, b, subsampled))
        .collect();
    let mut out = SphereDetections::default();
    let (mut luma_rays, mut chroma_widths) = (Vec::new(), Vec::new());
    for (blob, scan) in blobs.iter().zip(scans) {
        if is_sphere_like(blob) {
            luma_rays.extend_from_slice(&scan.luma_widths_px);
            chroma_widths.extend_from_slice(&scan.widths_px);
        }
        match classify_blob(blob, scan, camera, focal, pattern.radius(), reach_px) {
            Ok(sphere) => out.spheres.push(sphere),
            Err(defect) => out.defects.push(defect),
        }
    }
    out.directional_widening_px = sharpness::directional_widening(&luma_rays);
    out.chroma_width_px = percentile_80(&mut chroma_widths);
    out
}

/// How far, pixels, a sphere's colour reaches past its outline in a frame whose colour was stored
/// as `chroma`: half a chroma sample (averaged over the two directions). The colour mask of a
/// subsampled frame follows the upsampled chroma, blurred over a chroma sample, so it grows by
/// about this much, while the colour boundary fitted on the same blurred chroma (the steepest
/// change, pulled inwards on the shaded side of the sphere) shrinks by as much: on 640×480 frames
/// re-encoded with block-averaged 4:2:0 chroma at quality 85, the blob area over the colour
/// ellipse's measured 1.08–1.44 (median 1.20) for single spheres of radius 8–10 px, against
/// 1.02–1.08 on the same frames without JPEG. 0 with full-resolution colour.
fn chroma_reach_px(chroma: ChromaSampling) -> f64 {
    match chroma {
        ChromaSampling::Full => 0.0,
        ChromaSampling::Subsampled {
            horizontal,
            vertical,
        } => 0.25 * (f64::from(horizontal) + f64::from(vertical)),
    }
}

/// A blob that may be one whole sphere: inside the image, not a speck, not elongated.
fn is_sphere_like(blob: &segment::Blob) -> bool {
    !blob.touches_border
        && blob.area_px >= MIN_SHARPNESS_AREA_PX
        && blob.elongation() <= MERGED_ELONGATION
}

/// The 80th percentile (`None` when empty).
fn percentile_80(values: &mut [f64]) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    values.get(values.len() * 4 / 5).copied()
}

/// One blob: a clean sphere, or what is wrong with it (cut by the border, merged, partial).
/// With subsampled colour (`reach_px`, see [`chroma_reach_px`], over 0) the boundary takes the
/// luma points where there are enough ([`luma`]), else it is the colour points alone, and the
/// blob's area is judged against the colour ellipse widened by `reach_px`.
fn classify_blob(
    blob: &segment::Blob,
    scan: edges::EdgeScan,
    camera: &CameraModel,
    focal: f64,
    radius: f64,
    reach_px: f64,
) -> Result<SphereObservation, BlobDefect> {
    let subsampled = reach_px > 0.0;
    let centroid_px = Point2::new(blob.centroid[0], blob.centroid[1]);
    if blob.touches_border {
        return Err(BlobDefect::CutByBorder { centroid_px });
    }
    let mut luma: Vec<f64> = scan.luma_widths_px.iter().map(|&(_, w)| w).collect();
    luma.sort_by(f64::total_cmp);
    let mut chroma = scan.widths_px.clone();
    let edge_width_px = luma
        .get(luma.len() / 2)
        .copied()
        .or_else(|| percentile_80(&mut chroma))
        .unwrap_or(0.0);
    let points = scan.points;
    let rays: Vec<Vector3<f64>> = points.iter().map(|e| camera.unproject(&e.px)).collect();
    let colour_cone = fit::fit_cone(&rays, focal);
    // Whether the outline is whole is judged on the colour points (every ray has one).
    let inliers = colour_cone
        .as_ref()
        .map_or(0, |c| c.inliers.iter().filter(|k| **k).count());
    let inlier_fraction = inliers as f64 / edges::RAYS_PER_BLOB as f64;
    let partial = BlobDefect::Partial {
        centroid_px,
        inlier_fraction,
    };
    let inlier_ellipse = |px: &[Point2<f64>], c: &fit::ConeFit| {
        let inlier_px: Vec<Point2<f64>> = px
            .iter()
            .zip(&c.inliers)
            .filter(|(_, k)| **k)
            .map(|(p, _)| *p)
            .collect();
        fit::fit_ellipse(&inlier_px)
    };
    // The blob's area is the colour mask's, so merging is judged on the colour boundary's ellipse.
    let colour_px: Vec<Point2<f64>> = points.iter().map(|e| e.px).collect();
    let colour_ellipse = colour_cone
        .as_ref()
        .and_then(|c| inlier_ellipse(&colour_px, c));
    let colour_rms_px = colour_cone.as_ref().map_or(f64::INFINITY, |c| c.rms_px);
    let luma_rays = points.iter().filter(|e| e.luma_px.is_some()).count();
    let (boundary_px, boundary, cone) = match (colour_cone, subsampled) {
        (Some(colour_cone), true) => luma::hybrid_boundary(&points, colour_cone, camera, focal),
        (Some(colour_cone), false) => (
            colour_px.clone(),
            BoundarySignal::Colour { luma_rays },
            Some(colour_cone),
        ),
        (None, _) => (Vec::new(), BoundarySignal::default(), None),
    };
    let max_rms_px = if subsampled {
        MAX_CONE_RMS_SUBSAMPLED_PX
    } else {
        MAX_CONE_RMS_PX
    };
    let ellipse = cone.as_ref().and_then(|c| inlier_ellipse(&boundary_px, c));
    let (Some(cone), Some(ellipse), Some(colour_ellipse)) = (cone, ellipse, colour_ellipse) else {
        // No sphere fits at all: an elongated blob is two touching spheres, else a fragment.
        let elongation = blob.elongation();
        return Err(if elongation > MERGED_ELONGATION {
            BlobDefect::Merged {
                centroid_px,
                area_ratio: elongation,
            }
        } else {
            partial
        });
    };
    let ellipse_area = |widening_px: f64| {
        std::f64::consts::PI
            * (colour_ellipse.axes[0] + widening_px)
            * (colour_ellipse.axes[1] + widening_px)
    };
    let area_ratio = blob.area_px as f64 / ellipse_area(reach_px);
    // An elongated blob that fills its whole ellipse is two spheres side by side (a sphere partly
    // hidden fills less); the colour mask only grows with the chroma's reach, so the fill is
    // judged against the ellipse itself.
    let fills_ellipse = blob.area_px as f64 > ellipse_area(0.0);
    if area_ratio > MERGED_AREA_RATIO || (fills_ellipse && blob.elongation() > MERGED_ELONGATION) {
        return Err(BlobDefect::Merged {
            centroid_px,
            area_ratio,
        });
    }
    if inlier_fraction < MIN_INLIER_FRACTION
        || colour_rms_px > max_rms_px
        || cone.rms_px > max_rms_px
    {
        return Err(partial);
    }
    let centre_in_camera = cone.sphere_centre(radius);
    let centre_px = camera.project(&centre_in_camera).ok_or(partial)?;
    Ok(SphereObservation {
        centre_px,
        radius_px: (ellipse.axes[0] * ellipse.axes[1]).sqrt(),
        ellipse_centre_px: ellipse.centre,
        centre_in_camera,
        ellipse,
        cone_rms_px: cone.rms_px,
        inliers,
        area_px: blob.area_px,
        edge_width_px,
        boundary,
    })
}

/// The pattern's pose in one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatternPose {
    /// The pattern in the camera frame (the seed's G).
    #[serde(with = "crate::serde_fields::pose")]
    pub camera_from_pattern: Isometry3<f64>,
    /// Covariance of `(δt [m], δω [rad])`, camera frame (see [`pose`]).
    #[serde(with = "crate::serde_fields::matrix")]
    pub covariance: Matrix6<f64>,
    /// RMS reprojection distance of the sphere centres, pixels.
    pub rms_px: f64,
    /// Reprojection distance per pattern sphere, pixels.
    pub residuals_px: Vec<f64>,
    /// Second-best over best correspondence RMS (with a floor); `f64::INFINITY` if only one fits
    /// (written as `null` in JSON).
    #[serde(with = "infinity_as_null")]
    pub ambiguity_ratio: f64,
    /// Whether the hint pose was needed to choose the correspondence.
    pub decided_by_hint: bool,
    /// The observation of each pattern sphere, in pattern order.
    pub spheres: Vec<SphereObservation>,
}

/// A pattern pose, or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub enum PatternResult {
    /// The pose was estimated.
    Found(Box<PatternPose>),
    /// The frame gives no reliable pose.
    Rejected(Rejection),
}

/// Detects the pattern and estimates `camera_from_pattern`; `hint` is a predicted pose used only to
/// break correspondence ties.
pub fn detect_pattern(
    image: &RgbImage,
    camera: &CameraModel,
    pattern: &PatternSpec,
    hint: Option<&Isometry3<f64>>,
) -> PatternResult {
    detect_pattern_with_chroma(image, ChromaSampling::Full, camera, pattern, hint)
}

/// [`detect_pattern`] in an image whose colour was stored as `chroma` says.
pub fn detect_pattern_with_chroma(
    image: &RgbImage,
    chroma: ChromaSampling,
    camera: &CameraModel,
    pattern: &PatternSpec,
    hint: Option<&Isometry3<f64>>,
) -> PatternResult {
    let detections = detect_spheres_with_chroma(image, chroma, camera, pattern);
    pattern_from_detections(camera, pattern, &detections, hint)
}

/// The frame-level verdict on the blobs, then the correspondence and pose.
pub fn pattern_from_detections(
    camera: &CameraModel,
    pattern: &PatternSpec,
    detections: &SphereDetections,
    hint: Option<&Isometry3<f64>>,
) -> PatternResult {
    let n = pattern.sphere_count();
    let found = detections.spheres.len();
    match (
        detections.directional_widening_px,
        detections.chroma_width_px,
    ) {
        (Some(w), _) if w > MAX_DIRECTIONAL_WIDENING_PX => {
            return PatternResult::Rejected(Rejection::MotionBlur {
                edge_width_px: w,
                max_px: MAX_DIRECTIONAL_WIDENING_PX,
            });
        }
        (None, Some(w)) if w > MAX_CHROMA_EDGE_WIDTH_PX => {
            return PatternResult::Rejected(Rejection::MotionBlur {
                edge_width_px: w,
                max_px: MAX_CHROMA_EDGE_WIDTH_PX,
            });
        }
        _ => {}
    }
    if let Some(BlobDefect::Merged { area_ratio, .. }) = detections
        .defects
        .iter()
        .find(|d| matches!(d, BlobDefect::Merged { .. }))
        && found < n
    {
        return PatternResult::Rejected(Rejection::MergedSpheres {
            area_ratio: *area_ratio,
        });
    }
    if found > n {
        return PatternResult::Rejected(Rejection::ExtraBlobs { found, expected: n });
    }
    let cut = detections
        .defects
        .iter()
        .filter(|d| matches!(d, BlobDefect::CutByBorder { .. }))
        .count();
    if found < n && cut > 0 {
        return PatternResult::Rejected(Rejection::SphereCutByBorder {
            cut,
            found,
            expected: n,
        });
    }
    if found < n {
        return PatternResult::Rejected(Rejection::MissingSpheres { found, expected: n });
    }
    if n > MAX_SPHERES {
        return PatternResult::Rejected(Rejection::TooManySpheres {
            spheres: n,
            max: MAX_SPHERES,
        });
    }
    solve_correspondence(camera, pattern, &detections.spheres, hint)
}
