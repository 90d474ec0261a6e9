//! Corner for corner against OpenCV's `CharucoDetector` (cv2 4.14, `../fixtures/opencv/charuco_corners.json`)
//! on two of the shared real photos (`../fixtures/photos`), made by `tools/opencv/charuco_reference.py`; the
//! whole set is compared by `tools/opencv/photo_corner_check.py` on `armcal camera calibrate`'s views JSON.
//!
//! Measured on the 22 shared photos (cv2.calibrateCamera, k1 k2 p1 p2 k3, no flags, the same 18 views on both
//! sides; σ is OpenCV's):
//! - OpenCV's own corners (1218): fx 2861.06 ± 11.44, fy 2861.40 ± 11.38, cx 602.98 ± 8.41, cy 548.10 ± 6.97,
//!   RMS 1.366 px; its corners on cal13 and cal15 fit their views at 6.4 and 4.6 px RMS (wrongly placed).
//! - armcal's saddle-point corners (1790: every corner of OpenCV's but 11, and 583 more whose neighbouring
//!   markers OpenCV did not decode): fx 2843.08 ± 5.67, fy 2843.61, cx 634.25 ± 3.44, cy 548.51, RMS 1.050 px.
//! - The common ids at OpenCV's positions: fx 2860.80, cx 606.70, RMS 1.316; at armcal's saddle positions:
//!   fx 2860.85, cx 613.05, RMS 0.889; at armcal's [`CornerRefiner::MarkerLimitedSubPix`] positions (no shift
//!   limit): fx 2858.82, cx 605.81, RMS 1.211.
//!
//! So the gap comes from the corner *set* (and OpenCV's two bad views), not from the sub-pixel positions:
//! on a common set the intrinsics agree within 0.3 σ whichever refiner places the corners.

use super::camcal::{opencv_corners, photo_board, read_json};
use super::*;
use armcal_vision::board::{
    CornerOptions, CornerRefiner, CornerRule, detect_corners_opts, detect_corners_with,
};

/// Largest mean distance to OpenCV's corner with the OpenCV-style refiner, pixels (measured 0.011, 0.008).
const SUBPIX_MEAN_PX: f64 = 0.02;
/// Largest distance to OpenCV's corner with the OpenCV-style refiner, pixels (measured 0.091, 0.065).
const SUBPIX_MAX_PX: f64 = 0.2;
/// Largest mean distance with the saddle-point refiner, pixels (measured 0.183, 0.160).
const SADDLE_MEAN_PX: f64 = 0.3;
/// Largest distance with the saddle-point refiner, pixels (measured 0.61, 0.75).
const SADDLE_MAX_PX: f64 = 1.2;
/// Largest systematic offset (mean vector) of either refiner, pixels (a pixel-convention error shows as 0.5).
const OFFSET_PX: f64 = 0.08;

#[test]
fn every_opencv_corner_of_the_photos_is_found_at_opencvs_position() -> TestResult {
    let json = read_json("opencv/charuco_corners.json")?;
    let spec = photo_board();
    for image in ["cal01.jpg", "cal12.jpg"] {
        let gray = image::open(fixture(&format!("photos/{image}")))?.to_luma8();
        let theirs = opencv_corners(&json, image)?;
        for (refiner, mean_limit, max_limit) in [
            (
                CornerRefiner::MarkerLimitedSubPix,
                SUBPIX_MEAN_PX,
                SUBPIX_MAX_PX,
            ),
            (CornerRefiner::SaddlePoint, SADDLE_MEAN_PX, SADDLE_MAX_PX),
        ] {
            let ours = detect_corners_with(&spec, &gray, refiner)?
                .map_err(|r| format!("{image}: {r:?}"))?;
            let at: std::collections::HashMap<u32, Point2<f64>> = ours
                .ids
                .iter()
                .copied()
                .zip(ours.image_px.iter().copied())
                .collect();
            let mut missing: Vec<u32> = theirs
                .keys()
                .filter(|id| !at.contains_key(id))
                .copied()
                .collect();
            missing.sort_unstable();
            assert!(
                missing.is_empty(),
                "{image}: OpenCV's corners {missing:?} not found"
            );
            let diffs: Vec<(u32, nalgebra::Vector2<f64>)> =
                theirs.iter().map(|(id, q)| (*id, at[id] - q)).collect();
            let n = diffs.len() as f64;
            let offset = diffs.iter().map(|(_, d)| d).sum::<nalgebra::Vector2<f64>>() / n;
            let mean = diffs.iter().map(|(_, d)| d.norm()).sum::<f64>() / n;
            let (worst_id, worst) = diffs
                .iter()
                .map(|(id, d)| (*id, d.norm()))
                .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            eprintln!(
                "{image} {refiner:?}: {} corners, OpenCV {}, all of OpenCV's found; offset ({:+.4}, {:+.4}), mean {mean:.4} px, max {worst:.4} px (id {worst_id})",
                ours.ids.len(),
                theirs.len(),
                offset.x,
                offset.y
            );
            assert!(
                offset.norm() < OFFSET_PX,
                "{image} {refiner:?}: offset {offset:?}"
            );
            assert!(mean < mean_limit, "{image} {refiner:?}: mean {mean} px");
            assert!(
                worst < max_limit,
                "{image} {refiner:?}: corner {worst_id} {worst} px off"
            );
        }
    }
    Ok(())
}

/// With ChArUco's own rule (both touching markers decoded, as OpenCV's `minMarkers = 2`) armcal keeps no
/// corner OpenCV does not have on these photos (measured: cal01 73 of OpenCV's 86, cal12 84 of 88; the
/// rest touch a marker calib-targets did not keep), where keeping every labelled corner adds 13 and 22
/// edge corners. On the 16 shared photos both sides calibrate well (cal13 and cal15 left out: OpenCV's
/// corners there fit at 6.4 and 4.6 px), `armcal camera calibrate` with this rule gives fx 2854.23
/// fy 2854.80 cx 614.35 cy 548.34, RMS 0.844 px, against cv2.calibrateCamera on OpenCV's corners fx
/// 2851.56 ± 7.64, fy 2851.36 ± 7.59, cx 607.43 ± 5.61, cy 550.38 ± 4.66, RMS 0.901 px (0.35, 0.45,
/// 1.24, 0.44 σ); keeping every labelled corner gave fx 2842.57, cx 620.38 (1.18, 2.31 σ), RMS 1.033.
#[test]
fn both_markers_rule_keeps_only_corners_opencv_also_finds() -> TestResult {
    let json = read_json("opencv/charuco_corners.json")?;
    let spec = photo_board();
    for (image, fewest) in [("cal01.jpg", 70), ("cal12.jpg", 80)] {
        let gray = image::open(fixture(&format!("photos/{image}")))?.to_luma8();
        let theirs = opencv_corners(&json, image)?;
        let options = CornerOptions {
            refiner: CornerRefiner::SaddlePoint,
            rule: CornerRule::BothMarkers,
        };
        let ours =
            detect_corners_opts(&spec, &gray, options)?.map_err(|r| format!("{image}: {r:?}"))?;
        let all = detect_corners_with(&spec, &gray, CornerRefiner::SaddlePoint)?
            .map_err(|r| format!("{image}: {r:?}"))?;
        let extra: Vec<u32> = ours
            .ids
            .iter()
            .filter(|id| !theirs.contains_key(id))
            .copied()
            .collect();
        let extra_all = all.ids.iter().filter(|id| !theirs.contains_key(id)).count();
        eprintln!(
            "{image}: both markers {} corners ({} not OpenCV's), all labelled {} ({extra_all} not OpenCV's), OpenCV {}",
            ours.ids.len(),
            extra.len(),
            all.ids.len(),
            theirs.len()
        );
        assert!(
            extra.is_empty(),
            "{image}: corners {extra:?} kept that OpenCV does not find"
        );
        assert!(
            ours.ids.len() >= fewest,
            "{image}: only {} corners",
            ours.ids.len()
        );
        assert!(extra_all > 0, "{image}: the rule made no difference");
        assert!(ours.ids.iter().all(|id| all.ids.contains(id)));
    }
    Ok(())
}
