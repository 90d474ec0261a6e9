//! The measured tool pose `M = W⁻¹·G` with propagated covariance, and the per-frame verdict.
//!
//! `W = camera_from_base` (the table board), `G = camera_from_pattern` (the sphere pattern). Every
//! covariance is of `(δt [m], δω [rad])` with `t ← t + δt`, `R ← exp(δω)·R` in the frame on the left
//! of the transform's name (camera for W and G, base for the results).

use std::path::Path;

use armcal_lsq::pose::{difference, perturb};
use image::{GrayImage, RgbImage};
use nalgebra::{Isometry3, Matrix3, Matrix6, Point3, SMatrix};
use serde::{Deserialize, Serialize};

use crate::CameraModel;
use crate::board::{self, BoardDetection, BoardSpec};
use crate::decode::ChromaSampling;
use crate::error::VisionError;
use crate::pattern::PatternSpec;
use crate::spheres::{self, PatternPose, PatternResult};

/// A frame whose mean grey level is below this (of 255) is black (lens cap, lights off).
const BLACK_MEAN_LEVEL: f64 = 8.0;
/// A frame with more than this fraction of clipped pixels is over-exposed.
const MAX_SATURATED_FRACTION: f64 = 0.25;
/// A pixel with a channel at or above this level is clipped.
const SATURATED_LEVEL: u8 = 254;
/// Step of the numerical covariance propagation (metres and radians).
const PROPAGATION_STEP: f64 = 1e-6;

/// Why a frame gives no measurement (JSON: `{"reason": "motion_blur", "edge_width_px": …}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Rejection {
    /// The file could not be decoded as an image.
    CorruptFile {
        /// The decoder's message.
        #[serde(rename = "detail")]
        reason: String,
    },
    /// The image is (nearly) black.
    ImageBlack {
        /// Mean grey level, 0..255.
        mean_level: f64,
    },
    /// Too much of the image is clipped.
    ImageSaturated {
        /// Fraction of clipped pixels.
        saturated_fraction: f64,
    },
    /// The table board was not found (or gave no reliable pose).
    BoardNotFound {
        /// The board detector's reason.
        #[serde(rename = "detail")]
        reason: String,
    },
    /// Fewer clean spheres than the pattern has (hidden, out of view, partly occluded).
    MissingSpheres {
        /// Clean spheres found.
        found: usize,
        /// Spheres in the pattern.
        expected: usize,
    },
    /// A sphere is only partly visible: its image is cut by the image border (its centre would
    /// be biased, so the frame gives no measurement).
    SphereCutByBorder {
        /// Blobs that touch the border.
        cut: usize,
        /// Clean spheres found.
        found: usize,
        /// Spheres in the pattern.
        expected: usize,
    },
    /// Spheres touch in the image and form one blob.
    MergedSpheres {
        /// Blob area over one sphere's area.
        area_ratio: f64,
    },
    /// More sphere-like blobs of the pattern's colour than the pattern has.
    ExtraBlobs {
        /// Clean spheres found.
        found: usize,
        /// Spheres in the pattern.
        expected: usize,
    },
    /// Sphere boundaries widened along one direction: motion blur.
    MotionBlur {
        /// The pattern's directional widening of its luma edges (or, where luma has no edges, the
        /// 80th percentile of its red-minus-blue edge widths), pixels.
        edge_width_px: f64,
        /// The limit, pixels.
        max_px: f64,
    },
    /// The best correspondence is not clearly better than the second.
    AmbiguousCorrespondence {
        /// Second-best over best reprojection RMS.
        ratio: f64,
        /// The limit.
        min_ratio: f64,
    },
    /// The pattern pose does not fit the sphere centres well enough.
    ResidualTooLarge {
        /// Reprojection RMS, pixels.
        rms_px: f64,
        /// The limit, pixels.
        max_px: f64,
    },
    /// The pose refinement failed (degenerate geometry).
    PoseFailed,
    /// The pattern has too many spheres for the exhaustive correspondence search.
    TooManySpheres {
        /// Spheres in the pattern.
        spheres: usize,
        /// The limit.
        max: usize,
    },
}

/// The measured pattern, flange and tool point in the robot base frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ToolMeasurement {
    /// `W⁻¹·G` (the seed's M).
    #[serde(with = "crate::serde_fields::pose")]
    pub base_from_pattern: Isometry3<f64>,
    /// Its covariance (base frame).
    #[serde(with = "crate::serde_fields::matrix")]
    pub base_from_pattern_covariance: Matrix6<f64>,
    /// `W⁻¹·G·pattern_from_flange`: the measured flange pose.
    #[serde(with = "crate::serde_fields::pose")]
    pub base_from_flange: Isometry3<f64>,
    /// Its covariance (base frame).
    #[serde(with = "crate::serde_fields::matrix")]
    pub base_from_flange_covariance: Matrix6<f64>,
    /// The tool point in the base frame, metres.
    #[serde(with = "crate::serde_fields::point3")]
    pub tool_in_base: Point3<f64>,
    /// Its covariance, m².
    #[serde(with = "crate::serde_fields::matrix")]
    pub tool_covariance: Matrix3<f64>,
}

/// `base_from_pattern = W⁻¹·G`, the flange and the tool point, with first-order covariance
/// propagation from the (independent) covariances of W and G.
pub fn measure_tool(
    camera_from_base: &Isometry3<f64>,
    camera_from_base_covariance: &Matrix6<f64>,
    camera_from_pattern: &Isometry3<f64>,
    camera_from_pattern_covariance: &Matrix6<f64>,
    flange_from_pattern: &Isometry3<f64>,
    tool_in_flange: &Point3<f64>,
) -> ToolMeasurement {
    let pattern_from_flange = flange_from_pattern.inverse();
    let eval = |x: &SMatrix<f64, 12, 1>| {
        let w = perturb(camera_from_base, &x.fixed_rows::<6>(0).into_owned());
        let g = perturb(camera_from_pattern, &x.fixed_rows::<6>(6).into_owned());
        let m = w.inverse() * g;
        let f = m * pattern_from_flange;
        (m, f, f * tool_in_flange)
    };
    let (m0, f0, p0) = eval(&SMatrix::zeros());
    let mut jm = SMatrix::<f64, 6, 12>::zeros();
    let mut jf = SMatrix::<f64, 6, 12>::zeros();
    let mut jp = SMatrix::<f64, 3, 12>::zeros();
    for k in 0..12 {
        let mut x = SMatrix::<f64, 12, 1>::zeros();
        x[k] = PROPAGATION_STEP;
        let (mp, fp, pp) = eval(&x);
        x[k] = -PROPAGATION_STEP;
        let (mm, fm, pm) = eval(&x);
        let h = 2.0 * PROPAGATION_STEP;
        jm.set_column(k, &((difference(&mp, &m0) - difference(&mm, &m0)) / h));
        jf.set_column(k, &((difference(&fp, &f0) - difference(&fm, &f0)) / h));
        jp.set_column(k, &((pp - pm) / h));
    }
    let mut cov = SMatrix::<f64, 12, 12>::zeros();
    cov.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(camera_from_base_covariance);
    cov.fixed_view_mut::<6, 6>(6, 6)
        .copy_from(camera_from_pattern_covariance);
    ToolMeasurement {
        base_from_pattern: m0,
        base_from_pattern_covariance: jm * cov * jm.transpose(),
        base_from_flange: f0,
        base_from_flange_covariance: jf * cov * jf.transpose(),
        tool_in_base: p0,
        tool_covariance: jp * cov * jp.transpose(),
    }
}

/// The board's pose in a frame, as the board detector gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoardObservation {
    /// `W`: the robot base in the camera frame.
    #[serde(with = "crate::serde_fields::pose")]
    pub camera_from_base: Isometry3<f64>,
    /// Its covariance of `(δt [m], δω [rad])` (camera frame).
    #[serde(with = "crate::serde_fields::matrix")]
    pub covariance: Matrix6<f64>,
    /// RMS corner reprojection error, pixels.
    pub rms_px: f64,
    /// Corners used.
    pub n_corners: usize,
}

/// One accepted frame: W (`board`), G and each sphere's centre and radius (`pattern`), and M with
/// the tool point (`tool`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameMeasurement {
    /// The measured tool.
    pub tool: ToolMeasurement,
    /// The pattern pose and its sphere observations (quality: `rms_px`, `ambiguity_ratio`).
    pub pattern: PatternPose,
    /// The board pose used.
    pub board: BoardObservation,
}

/// A frame's outcome, the verdict (JSON: `{"accepted": {…}}` or `{"rejected": {"reason": …}}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameResult {
    /// A measurement.
    Accepted(Box<FrameMeasurement>),
    /// No measurement, and why.
    Rejected(Rejection),
}

/// Black or saturated frames, judged before any detection.
pub fn check_exposure(image: &RgbImage) -> Option<Rejection> {
    let n = (image.width() as usize * image.height() as usize).max(1) as f64;
    let (mut sum, mut clipped) = (0u64, 0usize);
    for p in image.as_raw().chunks_exact(3) {
        sum += u64::from(p[0]) + u64::from(p[1]) + u64::from(p[2]);
        clipped += usize::from(p[0].max(p[1]).max(p[2]) >= SATURATED_LEVEL);
    }
    let mean_level = sum as f64 / 3.0 / n;
    let saturated_fraction = clipped as f64 / n;
    if mean_level < BLACK_MEAN_LEVEL {
        Some(Rejection::ImageBlack { mean_level })
    } else if saturated_fraction > MAX_SATURATED_FRACTION {
        Some(Rejection::ImageSaturated { saturated_fraction })
    } else {
        None
    }
}

/// The grey image the board is detected in: the same sRGB luma as `image::imageops::grayscale`
/// (`(2126·R + 7152·G + 722·B) / 10000`, truncated), in one pass over the bytes.
pub fn grayscale(image: &RgbImage) -> GrayImage {
    let data: Vec<u8> = image
        .as_raw()
        .chunks_exact(3)
        .map(|p| {
            let l = 2126 * u32::from(p[0]) + 7152 * u32::from(p[1]) + 722 * u32::from(p[2]);
            (l / 10_000) as u8
        })
        .collect();
    GrayImage::from_raw(image.width(), image.height(), data)
        .unwrap_or_else(|| GrayImage::new(image.width(), image.height()))
}

/// Decodes an image file's bytes (PNG or JPEG); a file that does not decode, a truncated JPEG or
/// one with damaged data is a rejected frame with the decoder's message (see [`crate::decode`]).
pub fn decode_frame(bytes: &[u8]) -> Result<RgbImage, Rejection> {
    crate::decode::decode_rgb(bytes).map_err(|reason| Rejection::CorruptFile { reason })
}

/// [`decode_frame`], and how the frame's colour was stored (a JPEG's chroma subsampling), for
/// [`process_frame_with_chroma`].
pub fn decode_frame_with_chroma(bytes: &[u8]) -> Result<(RgbImage, ChromaSampling), Rejection> {
    crate::decode::decode_rgb_with_chroma(bytes).map_err(|reason| Rejection::CorruptFile { reason })
}

/// Reads and decodes a frame; `Err` only when the file cannot be read at all.
pub fn read_frame(path: &Path) -> Result<Result<RgbImage, Rejection>, VisionError> {
    let bytes = std::fs::read(path).map_err(VisionError::io(path))?;
    Ok(decode_frame(&bytes))
}

/// [`read_frame`], and how the frame's colour was stored (see [`decode_frame_with_chroma`]).
pub fn read_frame_with_chroma(
    path: &Path,
) -> Result<Result<(RgbImage, ChromaSampling), Rejection>, VisionError> {
    let bytes = std::fs::read(path).map_err(VisionError::io(path))?;
    Ok(decode_frame_with_chroma(&bytes))
}

/// The whole frame: exposure checks, the sphere pattern, the table board (detected in the grey
/// image), then `M = W⁻¹·G`. `Err` only for an unusable camera or board description. The colour
/// is taken to be at full resolution (see [`process_frame_with_chroma`]).
pub fn process_frame(
    image: &RgbImage,
    camera: &CameraModel,
    board: &BoardSpec,
    pattern: &PatternSpec,
    hint: Option<&Isometry3<f64>>,
) -> Result<FrameResult, VisionError> {
    process_frame_with_chroma(image, ChromaSampling::Full, camera, board, pattern, hint)
}

/// [`process_frame`] on an image whose colour was stored as `chroma` says (a decoded JPEG's
/// subsampling, from [`decode_frame_with_chroma`]): with subsampled colour the spheres'
/// boundaries are located on luma where it shows them (see [`spheres::detect_spheres_with_chroma`]).
pub fn process_frame_with_chroma(
    image: &RgbImage,
    chroma: ChromaSampling,
    camera: &CameraModel,
    board: &BoardSpec,
    pattern: &PatternSpec,
    hint: Option<&Isometry3<f64>>,
) -> Result<FrameResult, VisionError> {
    camera.validate()?;
    if let Some(r) = check_exposure(image) {
        return Ok(FrameResult::Rejected(r));
    }
    let pattern_pose =
        match spheres::detect_pattern_with_chroma(image, chroma, camera, pattern, hint) {
            PatternResult::Found(p) => *p,
            PatternResult::Rejected(r) => return Ok(FrameResult::Rejected(r)),
        };
    let gray = grayscale(image);
    let board_obs = match board::detect_board(board, camera, &gray)? {
        BoardDetection::Found(p) => BoardObservation {
            camera_from_base: p.camera_from_base,
            covariance: p.covariance,
            rms_px: p.rms_px,
            n_corners: p.n_corners,
        },
        BoardDetection::Rejected(r) => {
            return Ok(FrameResult::Rejected(Rejection::BoardNotFound {
                reason: format!("{r:?}"),
            }));
        }
    };
    Ok(finish(board_obs, pattern_pose, pattern))
}

/// [`process_frame`] on an image file; a file that does not decode is a rejected frame, and `Err`
/// means the file could not be read (or the camera or board description is unusable).
pub fn process_frame_file(
    path: &Path,
    camera: &CameraModel,
    board: &BoardSpec,
    pattern: &PatternSpec,
    hint: Option<&Isometry3<f64>>,
) -> Result<FrameResult, VisionError> {
    match read_frame_with_chroma(path)? {
        Ok((image, chroma)) => {
            process_frame_with_chroma(&image, chroma, camera, board, pattern, hint)
        }
        Err(r) => Ok(FrameResult::Rejected(r)),
    }
}

fn finish(
    board: BoardObservation,
    pattern_pose: PatternPose,
    pattern: &PatternSpec,
) -> FrameResult {
    let tool = measure_tool(
        &board.camera_from_base,
        &board.covariance,
        &pattern_pose.camera_from_pattern,
        &pattern_pose.covariance,
        &pattern.flange_from_pattern(),
        &pattern.tool_point_in_flange(),
    );
    FrameResult::Accepted(Box::new(FrameMeasurement {
        tool,
        pattern: pattern_pose,
        board,
    }))
}

/// The whole frame given the board's pose (`Err(reason)` when the board detector found none):
/// exposure checks, the sphere pattern, then `M = W⁻¹·G`.
pub fn process_frame_with_board(
    image: &RgbImage,
    camera: &CameraModel,
    board: Result<BoardObservation, String>,
    pattern: &PatternSpec,
    hint: Option<&Isometry3<f64>>,
) -> FrameResult {
    if let Some(r) = check_exposure(image) {
        return FrameResult::Rejected(r);
    }
    let board = match board {
        Ok(b) => b,
        Err(reason) => return FrameResult::Rejected(Rejection::BoardNotFound { reason }),
    };
    let pattern_pose = match spheres::detect_pattern(image, camera, pattern, hint) {
        PatternResult::Found(p) => *p,
        PatternResult::Rejected(r) => return FrameResult::Rejected(r),
    };
    finish(board, pattern_pose, pattern)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn measure_tool_composes_and_propagates() {
        let w = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.8),
            UnitQuaternion::from_euler_angles(2.5, 0.1, 0.3),
        );
        let g = Isometry3::from_parts(
            Translation3::new(0.0, 0.05, 0.5),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        );
        let fp = Isometry3::translation(0.0, 0.0, 0.03);
        let tool = Point3::new(0.0, 0.0, 0.1);
        let zero = Matrix6::zeros();
        let mut gcov = Matrix6::zeros();
        gcov[(2, 2)] = 1e-6; // 1 mm along the camera z of G only.
        let m = measure_tool(&w, &zero, &g, &gcov, &fp, &tool);
        assert!(
            (m.base_from_pattern.to_homogeneous() - (w.inverse() * g).to_homogeneous()).norm()
                < 1e-12
        );
        let expected = w.inverse() * g * fp.inverse() * tool;
        assert!((m.tool_in_base - expected).norm() < 1e-12);
        // A pure translation of G along camera z moves the tool by 1 mm along W⁻¹'s image of z.
        let dir = w.inverse().rotation * nalgebra::Vector3::z();
        let predicted = dir * dir.transpose() * 1e-6;
        assert!(
            (m.tool_covariance - predicted).norm() < 1e-12,
            "{}",
            m.tool_covariance
        );
        assert!((m.base_from_pattern_covariance.trace() - 1e-6).abs() < 1e-12);
    }

    #[test]
    fn black_and_saturated_frames_are_rejected() {
        let black = RgbImage::new(64, 48);
        assert!(matches!(
            check_exposure(&black),
            Some(Rejection::ImageBlack { .. })
        ));
        let white = RgbImage::from_pixel(64, 48, image::Rgb([255, 255, 255]));
        assert!(matches!(
            check_exposure(&white),
            Some(Rejection::ImageSaturated { .. })
        ));
        let grey = RgbImage::from_pixel(64, 48, image::Rgb([128, 128, 128]));
        assert_eq!(check_exposure(&grey), None);
    }

    #[test]
    fn grayscale_equals_the_image_crate_luma() {
        let mut image = RgbImage::new(256, 64);
        for (i, p) in image.pixels_mut().enumerate() {
            *p = image::Rgb([(i % 256) as u8, (i * 7 % 251) as u8, (i * 13 % 253) as u8]);
        }
        assert_eq!(grayscale(&image), image::imageops::grayscale(&image));
    }

    #[test]
    fn garbage_bytes_are_a_corrupt_file() {
        assert!(matches!(
            decode_frame(b"\x89PNG\r\n\x1a\nnot really"),
            Err(Rejection::CorruptFile { .. })
        ));
    }
}
