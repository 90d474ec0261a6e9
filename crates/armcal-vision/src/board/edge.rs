//! The markers on the board's outer squares, which calib-targets never samples.
//!
//! calib-targets 0.16 decodes a marker only in a square whose four corners are labelled chessboard
//! corners. A square on the board's edge has two inner corners at most (its outer corners are the
//! printed board's, not chessboard X-junctions), so its marker is never read, and ChArUco's
//! both-markers rule then drops every corner along the edge. OpenCV finds markers by their own
//! contours and reads them everywhere. Here each outer marker square not already decoded is placed
//! in the image by a homography fitted to the labelled corners around it (one square of
//! extrapolation, so lens distortion barely bends it), and its marker is read there with
//! calib-targets' own cell decoder; it counts as decoded only when the dictionary code read is the
//! id printed on that square.

use std::collections::HashSet;

use calib_targets::aruco::{MarkerCell, Matcher, ScanDecodeConfig, decode_marker_in_cell};
use calib_targets::charuco::{CharucoDetection, CharucoParams};
use calib_targets::core::GrayImageView;
use image::GrayImage;
use nalgebra::{Point2, Vector3};

use super::BoardSpec;
use crate::pnp::start::homography;

/// Labelled corners within this many squares (along each board axis) of an outer square's centre
/// fit its homography: the 3 nearest rows and columns of inner corners.
const NEIGHBOURHOOD_SQUARES: f64 = 2.5;
/// Fewest labelled corners a homography is fitted to.
const MIN_FIT_CORNERS: usize = 6;

/// Ids of the outer-square markers read at their predicted places (those not in `decoded`).
/// `corners_px` are the labelled corners `(id, full-frame pixel)`.
pub(super) fn outer_markers(
    spec: &BoardSpec,
    params: &CharucoParams,
    image: &GrayImage,
    corners_px: &[(u32, Point2<f64>)],
    decoded: &HashSet<u32>,
) -> Vec<u32> {
    let inner_x = spec.squares_x.saturating_sub(1);
    if inner_x == 0 || corners_px.len() < MIN_FIT_CORNERS {
        return Vec::new();
    }
    let view = GrayImageView {
        width: image.width() as usize,
        height: image.height() as usize,
        data: image.as_raw(),
    };
    let dictionary = params.board.dictionary;
    let matcher = Matcher::new(dictionary, dictionary.max_correction_bits());
    let config = ScanDecodeConfig::default()
        .with_marker_size_rel(params.board.marker_size_rel)
        .with_border_bits(params.board.border_bits)
        .with_inset_frac(params.inset_frac);
    // Board position of each labelled corner, in squares.
    let board_px: Vec<((f64, f64), (f64, f64))> = corners_px
        .iter()
        .map(|(id, p)| {
            (
                (f64::from(id % inner_x + 1), f64::from(id / inner_x + 1)),
                (p.x, p.y),
            )
        })
        .collect();
    let mut found = Vec::new();
    for j in 0..spec.squares_y {
        for i in 0..spec.squares_x {
            let outer = i == 0 || j == 0 || i + 1 == spec.squares_x || j + 1 == spec.squares_y;
            let Some(id) = spec
                .marker_id_at(i, j)
                .filter(|id| outer && !decoded.contains(id))
            else {
                continue;
            };
            let Some(quad) = square_in_image(&board_px, i, j) else {
                continue;
            };
            let cell = MarkerCell::new(calib_targets::core::Coord::new(i as i32, j as i32), quad);
            let read = decode_marker_in_cell(&view, &cell, params.px_per_square, &config, &matcher);
            if read.is_some_and(|m| m.id == id) {
                found.push(id);
            }
        }
    }
    found
}

/// Image corners (TL, TR, BR, BL in board axes) of square `(i, j)` from a homography fitted to the
/// labelled corners near it; `None` when too few surround it.
fn square_in_image(
    board_px: &[((f64, f64), (f64, f64))],
    i: u32,
    j: u32,
) -> Option<[nalgebra::Point2<f32>; 4]> {
    let centre = (f64::from(i) + 0.5, f64::from(j) + 0.5);
    let near: Vec<&((f64, f64), (f64, f64))> = board_px
        .iter()
        .filter(|((x, y), _)| {
            (x - centre.0).abs() <= NEIGHBOURHOOD_SQUARES
                && (y - centre.1).abs() <= NEIGHBOURHOOD_SQUARES
        })
        .collect();
    let distinct = |f: fn(&(f64, f64)) -> f64| {
        let mut v: Vec<i64> = near.iter().map(|(b, _)| f(b) as i64).collect();
        v.sort_unstable();
        v.dedup();
        v.len()
    };
    if near.len() < MIN_FIT_CORNERS || distinct(|b| b.0) < 2 || distinct(|b| b.1) < 2 {
        return None;
    }
    let src: Vec<(f64, f64)> = near.iter().map(|(b, _)| *b).collect();
    let dst: Vec<(f64, f64)> = near.iter().map(|(_, p)| *p).collect();
    let h = homography(&src, &dst)?;
    let (x0, y0) = (f64::from(i), f64::from(j));
    let mut quad = [nalgebra::Point2::new(0.0f32, 0.0); 4];
    for (q, (x, y)) in quad.iter_mut().zip([
        (x0, y0),
        (x0 + 1.0, y0),
        (x0 + 1.0, y0 + 1.0),
        (x0, y0 + 1.0),
    ]) {
        let p = h * Vector3::new(x, y, 1.0);
        if p.z.abs() < f64::EPSILON {
            return None;
        }
        *q = nalgebra::Point2::new((p.x / p.z) as f32, (p.y / p.z) as f32);
    }
    Some(quad)
}

/// The labelled corners of a detection in full-frame pixels of calib-targets' convention (`offset`
/// is the searched region's top-left), before the corner rule.
pub(super) fn labelled_px(
    detection: &CharucoDetection,
    offset: (f64, f64),
) -> Vec<(u32, Point2<f64>)> {
    detection
        .corners
        .iter()
        .map(|c| {
            (
                c.id,
                Point2::new(
                    f64::from(c.position.x) + offset.0,
                    f64::from(c.position.y) + offset.1,
                ),
            )
        })
        .collect()
}
