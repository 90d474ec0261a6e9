//! Whether a pose gives the camera a clean view of the pattern: every sphere in the image with a margin,
//! apart from the others, above the table, at a distance the detector is specified for, and no arm link
//! near its sight line. [`VisibilityCheck`] grows the image and table margins by the uncertainty of the
//! arm as it may be built.

use armcal_kinematics::{Kinematics, Model};
use nalgebra::{Matrix3, Point2, Point3};

use super::{Bench, flange, link_segments};
use crate::error::SimError;
use crate::measure::{Tolerances, deadband_covariance};

/// Sphere images must stay this many sphere radii inside the image and apart from each other.
const VISIBILITY_MARGIN_RADII: f64 = 3.0;
/// Sphere centres must be at least this high above the table, metres.
const MIN_SPHERE_HEIGHT_M: f64 = 0.03;
/// Sight lines must clear a link by this many sphere radii (the nominal model is a few mm off).
const OCCLUSION_MARGIN: f64 = 1.0;
/// How far behind a sphere the sight line is kept clear, metres.
const SIGHT_BEYOND_M: f64 = 0.5;
/// Standard deviations of the predicted tool position added to the image and table margins.
pub const UNCERTAINTY_SIGMAS: f64 = 2.5;
/// Samples per segment in the distance between two segments.
const SEGMENT_SAMPLES: usize = 32;
/// Range of pattern distances the detector is specified for, metres, with a sphere radius and focal
/// length whose product is [`PATTERN_RANGE_REFERENCE_PX_M`] (20 mm spheres, the hobby webcam): the
/// range scales with the sphere's image size, so a bigger pattern or a longer lens is seen further.
const PATTERN_RANGE_M: (f64, f64) = (0.3, 0.9);
/// Focal length × sphere radius the detector's range is given for, pixel·metres.
const PATTERN_RANGE_REFERENCE_PX_M: f64 = 657.59 * 0.010;

/// A nominal model with the uncertainty of the arm it stands for: the visibility check of
/// [`Bench::predicted_visible_with`] (the margin for the model's uncertainty).
#[derive(Debug, Clone)]
pub struct VisibilityCheck {
    /// The nominal model, its tool at the pattern's tool point.
    kinematics: Kinematics,
    /// Standard deviation of each parameter (model order), from the build tolerances.
    param_std: Vec<f64>,
    /// The servo dead band (uniform ±), radians.
    deadband_rad: f64,
}

/// Why a pose is predicted not to give a clean view of the pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VisibilityFailure {
    /// A sphere is too close to the table.
    NearTable,
    /// The pattern is nearer or further than the detector's range.
    OutOfRange,
    /// A sphere is outside the image or too close to its edge.
    OutsideImage,
    /// Two spheres' images are too close (one may hide the other).
    SpheresOverlap,
    /// An arm link is near the sight line to a sphere.
    HiddenByArm,
}

impl Bench {
    /// The visibility check of a nominal model built within `tolerances`, its joints within this
    /// bench's servo dead band (see [`VisibilityCheck`]).
    pub fn visibility_check(
        &self,
        nominal: &Model,
        tolerances: &Tolerances,
    ) -> Result<VisibilityCheck, SimError> {
        let model = self.with_pattern_tool(nominal);
        let kinematics = Kinematics::new(&model)?;
        let param_std = kinematics
            .param_ids()
            .iter()
            .map(|&id| tolerances.half_range(&model, id) / 3f64.sqrt())
            .collect();
        Ok(VisibilityCheck {
            kinematics,
            param_std,
            deadband_rad: self.servos.deadband_rad,
        })
    }

    /// Whether the pattern is predicted well visible at `q` for the arm as it may be built: the
    /// checks of [`Self::visibility_failure`] with the image and table margins grown by
    /// [`UNCERTAINTY_SIGMAS`] times the predicted tool position's standard deviation.
    pub fn predicted_visible_with(
        &self,
        check: &VisibilityCheck,
        q: &[f64],
    ) -> Result<bool, SimError> {
        // Most candidates fail without any margin: no Jacobian for them.
        if self.visibility_failure(&check.kinematics, q)?.is_some() {
            return Ok(false);
        }
        let j = check.kinematics.jacobians(q)?;
        let mut cov = Matrix3::<f64>::zeros();
        for (k, s) in check.param_std.iter().enumerate() {
            let c = j.d_position_d_params.column(k);
            cov += c * c.transpose() * (s * s);
        }
        cov += deadband_covariance(&j.d_position_d_joints, check.deadband_rad);
        let sigma_m = cov.symmetric_eigenvalues().max().max(0.0).sqrt();
        let tool_in_camera =
            self.world_from_camera.inverse() * j.world_from_tool.translation.vector;
        let sigma_px = self.camera.fx * sigma_m / tool_in_camera.z.max(PATTERN_RANGE_M.0);
        Ok(self
            .visibility_failure_with_margins(
                &check.kinematics,
                q,
                UNCERTAINTY_SIGMAS * sigma_px,
                UNCERTAINTY_SIGMAS * sigma_m,
            )?
            .is_none())
    }

    /// Whether the model predicts the pattern well visible at `q` (all spheres in the image with a
    /// margin, apart from each other, above the table, at a usable distance, not hidden by the arm).
    pub fn predicted_visible(&self, model: &Kinematics, q: &[f64]) -> Result<bool, SimError> {
        Ok(self.visibility_failure(model, q)?.is_none())
    }

    /// Why the model predicts the pattern not well visible at `q`, or `None` when it is.
    pub fn visibility_failure(
        &self,
        model: &Kinematics,
        q: &[f64],
    ) -> Result<Option<VisibilityFailure>, SimError> {
        self.visibility_failure_with_margins(model, q, 0.0, 0.0)
    }

    /// [`Self::visibility_failure`] with the image-border margin grown by `extra_px` and the table
    /// clearance by `extra_m`.
    fn visibility_failure_with_margins(
        &self,
        model: &Kinematics,
        q: &[f64],
        extra_px: f64,
        extra_m: f64,
    ) -> Result<Option<VisibilityFailure>, SimError> {
        let frames = model.frames(q)?;
        let wfp = flange(model, &frames)? * self.pattern.flange_from_pattern();
        let cfw = self.world_from_camera.inverse();
        let r = self.pattern.radius();
        let scale = self.camera.fx * r / PATTERN_RANGE_REFERENCE_PX_M;
        let range = (PATTERN_RANGE_M.0 * scale, PATTERN_RANGE_M.1 * scale);
        let mut px: Vec<(Point2<f64>, f64)> = Vec::new();
        for c in self.pattern.centres() {
            let w = wfp * c;
            let in_cam = cfw * w;
            if w.z < MIN_SPHERE_HEIGHT_M + extra_m {
                return Ok(Some(VisibilityFailure::NearTable));
            }
            if in_cam.z < range.0 || in_cam.z > range.1 {
                return Ok(Some(VisibilityFailure::OutOfRange));
            }
            let Some(p) = self.camera.project(&in_cam) else {
                return Ok(Some(VisibilityFailure::OutsideImage));
            };
            let r_px = self.camera.fx * r / in_cam.z;
            if !self
                .camera
                .contains(&p, VISIBILITY_MARGIN_RADII * r_px + extra_px)
            {
                return Ok(Some(VisibilityFailure::OutsideImage));
            }
            if px
                .iter()
                .any(|(o, ro)| (p - o).norm() < VISIBILITY_MARGIN_RADII * r_px.max(*ro))
            {
                return Ok(Some(VisibilityFailure::SpheresOverlap));
            }
            px.push((p, r_px));
        }
        // Not hidden by the arm: the sight line to each sphere keeps clear of every link.
        let eye = self.camera_position();
        let links = link_segments(model, &frames);
        for c in self.pattern.centres() {
            let s = wfp * c;
            // A link in front hides the sphere; one just behind it touches its outline in the image, and the
            // detector no longer sees a clean sphere either: keep the whole sight line clear, and beyond.
            let beyond = s + (s - eye).normalize() * SIGHT_BEYOND_M;
            for (a, b) in &links {
                if segment_distance(&eye, &beyond, a, b)
                    < self.arm.link_radius_m + r * (1.0 + OCCLUSION_MARGIN)
                {
                    return Ok(Some(VisibilityFailure::HiddenByArm));
                }
            }
        }
        Ok(None)
    }
}

/// Distance between segments `p0–p1` and `q0–q1` (sampled along the first, exact to the second).
fn segment_distance(p0: &Point3<f64>, p1: &Point3<f64>, q0: &Point3<f64>, q1: &Point3<f64>) -> f64 {
    let d = q1 - q0;
    let len2 = d.norm_squared().max(f64::MIN_POSITIVE);
    (0..=SEGMENT_SAMPLES)
        .map(|i| {
            let p = p0 + (p1 - p0) * (i as f64 / SEGMENT_SAMPLES as f64);
            let t = ((p - q0).dot(&d) / len2).clamp(0.0, 1.0);
            (p - (q0 + d * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}
