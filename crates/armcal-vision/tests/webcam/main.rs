//! Vision on what webcams send: the robustness matrix on armcal-sim's renderer with every webcam
//! condition (JPEG, brightness-dependent noise, auto-exposure, a warm cast, vignetting, defocus,
//! arm shadows, the arm over the board, spheres over the board's squares, spheres near the border,
//! motion blur), and the same acceptance on frames made by an independent renderer
//! (`tools/independent_frames/make_frames.py`: OpenCV's board image, another shading model,
//! libjpeg/Pillow JPEG), committed under `tests/fixtures/independent/`; and the sphere centres'
//! bias in JPEG frames by chroma subsampling and downsampling method (`chroma`).

use armcal_sim::render::{
    self, BoardTexture, Capsule, ChromaSubsampling, JpegSettings, RenderSettings, Scene,
    WebcamEffects,
};
use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::measure::{self, FrameResult, Rejection};
use armcal_vision::pattern::PatternSpec;
use nalgebra::{Isometry3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

mod chroma;
mod independent;
mod matrix;

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// A frame counts as "good" (must be accepted) with at least this many visible board corners…
const MIN_VISIBLE_CORNERS: usize = 20;
/// …and every sphere at least this visible.
const FULLY_VISIBLE: f64 = 0.999;
/// Acceptance of good frames with every condition on.
const MIN_ACCEPTANCE: f64 = 0.95;
/// Mean tool position error on accepted good frames, metres.
const MAX_TOOL_ERROR_M: f64 = 0.5e-3;
/// Mean `camera_from_base` translation error, metres.
const MAX_W_ERROR_M: f64 = 0.3e-3;
/// Mean `camera_from_base` rotation error, degrees.
const MAX_W_ERROR_DEG: f64 = 0.05;
/// Motion blur of at least this length must be rejected, pixels.
const MIN_REJECTED_BLUR_PX: f64 = 3.0;
/// A sphere's outline reaches this multiple of its on-axis image radius from its centre (its image
/// is at most 1/cos 35° ≈ 1.22 times longer than wide at the image corners), plus a margin.
const OUTLINE_MARGIN: f64 = 1.3;
/// Radius of the simulated arm links, metres.
const LINK_RADIUS_M: f64 = 0.014;

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}
