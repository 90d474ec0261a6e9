//! ChArUco corner detection (calib-targets), in the board's region of the frame when it has one.

use calib_targets::charuco::{CharucoBoardSpec, CharucoParams};
use image::GrayImage;
use nalgebra::{Point2, Vector2};

use super::edge;
use super::roi::{board_region, crop};
use super::subpix;
use super::{
    BoardCorners, BoardRejection, BoardSpec, CALIB_TARGETS_TO_OPENCV_PX, MIN_BOARD_CORNERS,
};
use crate::error::VisionError;

/// Sub-pixel localisation of the chessboard corners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CornerRefiner {
    /// calib-targets' default: centre of mass of the ChESS response (0.26 px RMS on the rendered test board).
    CenterOfMass,
    /// Quadratic saddle-point fit on the image (0.05 px RMS on the rendered test board). On blurred real
    /// photos its corners fit one board pose better than OpenCV's (0.56 against 0.88 px on the shared
    /// cal16, with OpenCV's own intrinsics), so it stays the default.
    #[default]
    SaddlePoint,
    /// The saddle point, then OpenCV's gradient-orthogonality refinement (`cornerSubPix`) in a window kept
    /// clear of the markers, as OpenCV's `CharucoDetector` ([`super::subpix`]): OpenCV's positions to
    /// 0.005–0.08 px mean on the sharp shared photos, for results comparable with OpenCV's; on the blurred cal16
    /// and cal17 0.56 and 0.34 px mean from them (OpenCV starts from the markers' interpolation and stops
    /// at steps under 0.1 px; here a move over 1 px from the saddle point is refused).
    MarkerLimitedSubPix,
}

/// Which of the found chessboard corners are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CornerRule {
    /// Every corner calib-targets labels, including corners at the board's edge or next to an occlusion
    /// whose neighbouring markers were not decoded (the most corners; the robot-frame default).
    #[default]
    AllLabelled,
    /// ChArUco's own rule, as OpenCV's `CharucoDetector` (`minMarkers = 2`): a corner is kept only when
    /// both markers that touch it were decoded, so every kept corner is identified by its own markers.
    BothMarkers,
}

/// How corners are found: the sub-pixel refiner and the rule for which corners are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CornerOptions {
    /// Sub-pixel localisation.
    pub refiner: CornerRefiner,
    /// Which labelled corners are kept.
    pub rule: CornerRule,
}

fn charuco_params(spec: &BoardSpec, refiner: CornerRefiner) -> Result<CharucoParams, VisionError> {
    spec.validate()?;
    if spec.parity_offset() != 0 {
        return Err(VisionError::InvalidBoard {
            key: "legacy".into(),
            reason: "the legacy layout with an even squares_y cannot be detected (calib-targets supports the current layout)".into(),
        });
    }
    let board = CharucoBoardSpec::new(
        spec.squares_y,
        spec.squares_x,
        (spec.square_length_m * 1e3) as f32,
        (spec.marker_length_m / spec.square_length_m) as f32,
        spec.resolved_dictionary()?,
    );
    let mut params = CharucoParams::for_board(board);
    if refiner != CornerRefiner::CenterOfMass {
        params.chess = params
            .chess
            .with_refiner(calib_targets::detect::ImageRefiner::saddle_point());
    }
    Ok(params)
}

/// Detects the ChArUco corners of `spec` in a grayscale image (pixels in the OpenCV convention) with the
/// default [`CornerRefiner`]. `Err` only for an unusable spec; a missing board is `Ok(Err(rejection))`.
pub fn detect_corners(
    spec: &BoardSpec,
    image: &GrayImage,
) -> Result<Result<BoardCorners, BoardRejection>, VisionError> {
    detect_corners_with(spec, image, CornerRefiner::default())
}

/// [`detect_corners`] with a chosen sub-pixel refiner.
pub fn detect_corners_with(
    spec: &BoardSpec,
    image: &GrayImage,
    refiner: CornerRefiner,
) -> Result<Result<BoardCorners, BoardRejection>, VisionError> {
    detect_corners_opts(
        spec,
        image,
        CornerOptions {
            refiner,
            ..CornerOptions::default()
        },
    )
}

/// [`detect_corners`] with chosen [`CornerOptions`].
pub fn detect_corners_opts(
    spec: &BoardSpec,
    image: &GrayImage,
    options: CornerOptions,
) -> Result<Result<BoardCorners, BoardRejection>, VisionError> {
    let params = charuco_params(spec, options.refiner)?;
    // The board's region first (most frames show the board in part of the image); the whole frame
    // when that finds too few corners, so the crop never loses a board.
    if let Some(region) = board_region(image) {
        let crop = crop(image, region);
        if let Ok(d) = calib_targets::detect::detect_charuco(&crop, &params) {
            let offset = (f64::from(region.x0), f64::from(region.y0));
            let corners = corners_of(spec, &params, &d, offset, image, options);
            if corners.ids.len() >= MIN_BOARD_CORNERS {
                return Ok(Ok(corners));
            }
        }
    }
    match whole_frame(spec, image, &params, options)? {
        Err(BoardRejection::NotFound { reason }) => {
            // Small squares (a board far off in a webcam frame, ~20 px a square) defeat the
            // chessboard stage at the image's own scale; it finds them in the frame upscaled 2x.
            let mut upscaled = params;
            upscaled.chess = upscaled
                .chess
                .with_upscale(chess_corners::UpscaleConfig::Fixed(UPSCALE_FACTOR));
            match whole_frame(spec, image, &upscaled, options)? {
                Ok(corners) if corners.ids.len() >= MIN_BOARD_CORNERS => Ok(Ok(corners)),
                _ => Ok(Err(BoardRejection::NotFound { reason })),
            }
        }
        other => Ok(other),
    }
}

/// Upscaling of the frame when the board is not found at its own scale.
const UPSCALE_FACTOR: u32 = 2;

/// [`detect_corners_with`] searching the whole frame, without first looking for the board's
/// region (the reference the region search is tested against).
pub fn detect_corners_in_whole_frame(
    spec: &BoardSpec,
    image: &GrayImage,
    refiner: CornerRefiner,
) -> Result<Result<BoardCorners, BoardRejection>, VisionError> {
    let options = CornerOptions {
        refiner,
        ..CornerOptions::default()
    };
    whole_frame(spec, image, &charuco_params(spec, refiner)?, options)
}

fn whole_frame(
    spec: &BoardSpec,
    image: &GrayImage,
    params: &CharucoParams,
    options: CornerOptions,
) -> Result<Result<BoardCorners, BoardRejection>, VisionError> {
    let detection = match calib_targets::detect::detect_charuco(image, params) {
        Ok(d) => d,
        Err(e) => {
            return Ok(Err(BoardRejection::NotFound {
                reason: e.to_string(),
            }));
        }
    };
    Ok(Ok(corners_of(
        spec,
        params,
        &detection,
        (0.0, 0.0),
        image,
        options,
    )))
}

/// The detected corners with their board positions, in full-frame OpenCV pixels (`offset` is the
/// top-left of the searched region).
fn corners_of(
    spec: &BoardSpec,
    params: &CharucoParams,
    detection: &calib_targets::charuco::CharucoDetection,
    offset: (f64, f64),
    image: &GrayImage,
    options: CornerOptions,
) -> BoardCorners {
    let mut corners = BoardCorners {
        ids: Vec::new(),
        image_px: Vec::new(),
        object_points: Vec::new(),
    };
    let mut decoded: std::collections::HashSet<u32> =
        detection.markers.iter().map(|m| m.id).collect();
    if options.rule == CornerRule::BothMarkers {
        let labelled = edge::labelled_px(detection, offset);
        decoded.extend(edge::outer_markers(
            spec, params, image, &labelled, &decoded,
        ));
    }
    for c in &detection.corners {
        let Some(object) = spec.corner_position(c.id) else {
            continue;
        };
        if options.rule == CornerRule::BothMarkers
            && !touching_markers(spec, c.id)
                .iter()
                .all(|m| decoded.contains(m))
        {
            continue;
        }
        corners.ids.push(c.id);
        corners.image_px.push(Point2::new(
            f64::from(c.position.x) + CALIB_TARGETS_TO_OPENCV_PX + offset.0,
            f64::from(c.position.y) + CALIB_TARGETS_TO_OPENCV_PX + offset.1,
        ));
        corners.object_points.push(object);
    }
    if options.refiner == CornerRefiner::MarkerLimitedSubPix {
        refine_clear_of_markers(spec, image, &mut corners);
    }
    corners
}

/// The ids of the markers on the four squares around inner corner `id` (two on a ChArUco board; fewer
/// only in a layout whose markers do not fill the white squares).
fn touching_markers(spec: &BoardSpec, id: u32) -> Vec<u32> {
    let inner_x = spec.squares_x.saturating_sub(1).max(1);
    let (i, j) = (id % inner_x, id / inner_x);
    [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
        .into_iter()
        .filter_map(|(x, y)| spec.marker_id_at(x, y))
        .collect()
}

/// [`subpix::refine_corner`] on every corner, its window from the distance to the nearest marker corner
/// measured with the local square vectors (from the neighbouring corners found); a corner without a
/// found neighbour, or whose refinement fails, keeps its position.
fn refine_clear_of_markers(spec: &BoardSpec, image: &GrayImage, corners: &mut BoardCorners) {
    let inner_x = spec.squares_x.saturating_sub(1);
    if inner_x == 0 {
        return;
    }
    let at: std::collections::HashMap<(i64, i64), Point2<f64>> = corners
        .ids
        .iter()
        .zip(&corners.image_px)
        .map(|(id, p)| ((i64::from(id % inner_x), i64::from(id / inner_x)), *p))
        .collect();
    // The marker corner nearest a chessboard corner is (s − m)/2 from it along both board axes.
    let gap = 0.5 * (spec.square_length_m - spec.marker_length_m) / spec.square_length_m;
    let step = |i: i64, j: i64, di: i64, dj: i64| -> Option<Vector2<f64>> {
        let here = at.get(&(i, j))?;
        match (at.get(&(i + di, j + dj)), at.get(&(i - di, j - dj))) {
            (Some(a), Some(b)) => Some((a - b) / 2.0),
            (Some(a), None) => Some(a - here),
            (None, Some(b)) => Some(here - b),
            (None, None) => None,
        }
    };
    for (id, p) in corners.ids.iter().zip(corners.image_px.iter_mut()) {
        let (i, j) = (i64::from(id % inner_x), i64::from(id / inner_x));
        let perpendicular = |v: Vector2<f64>| Vector2::new(-v.y, v.x);
        let (ex, ey) = match (step(i, j, 1, 0), step(i, j, 0, 1)) {
            (Some(ex), Some(ey)) => (ex, ey),
            (Some(ex), None) => (ex, perpendicular(ex)),
            (None, Some(ey)) => (perpendicular(ey), ey),
            (None, None) => continue,
        };
        let distance = ((ex + ey).norm().min((ex - ey).norm())) * gap;
        if let Some(q) = subpix::refine_corner(image, *p, subpix::half_window_px(distance)) {
            *p = q;
        }
    }
}
