//! The ChArUco board on the table: its description (TOML), its exact printed layout, its detection,
//! and the camera pose `camera_from_base` (the seed's W) it gives.
//!
//! Board frame (as OpenCV ≥ 4.6): origin at the outer top-left corner of the printed squares, x to the right
//! along `squares_x`, y down along `squares_y`, z = x × y into the board (away from a viewer of the print).
//! Square `(i, j)` covers `[i·s, (i+1)·s) × [j·s, (j+1)·s)`; ChArUco corner `id` sits at
//! `((id mod (squares_x−1)) + 1, (id div (squares_x−1)) + 1)·s`.
//!
//! TOML example (units at the edge: metres for the board, millimetres and degrees for its pose):
//! ```toml
//! squares_x = 7
//! squares_y = 5
//! square_length_m = 0.03
//! marker_length_m = 0.022
//! dictionary = "DICT_4X4_50"
//! legacy = false
//! [base_from_board]
//! xyz_mm = [150.0, -100.0, 0.0]
//! rpy_deg = [180.0, 0.0, 90.0]   # R = Rz(yaw)·Ry(pitch)·Rx(roll)
//! ```

mod detect;
mod edge;
pub mod roi;
mod sheet;
pub mod subpix;

pub use detect::{
    CornerOptions, CornerRefiner, CornerRule, detect_corners, detect_corners_in_whole_frame,
    detect_corners_opts, detect_corners_with,
};
pub use sheet::{
    DEFAULT_BOARD_TOML, PRINT_MARGIN_MM, Paper, SheetLayout, board_sheet_svg, board_svg,
};

use std::path::Path;

use calib_targets::aruco::Dictionary;
use image::GrayImage;
use nalgebra::{Isometry3, Matrix6, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;
use crate::error::VisionError;
use crate::pnp::solve_pnp;

/// Fewer corners than this give a PnP pose too weakly determined to calibrate with (6 unknowns, margin for noise).
pub const MIN_BOARD_CORNERS: usize = 6;
/// A board pose whose corners reproject worse than this (RMS) is a wrong detection or a moving board.
pub const MAX_BOARD_RMS_PX: f64 = 2.0;
/// A corner whose PnP residual exceeds this multiple of the RMS is an outlier (partly hidden, mislabelled)…
const OUTLIER_CORNER_FACTOR: f64 = 3.0;
/// …unless its residual is below this: with sub-pixel corners, a small absolute residual is never an outlier.
const OUTLIER_CORNER_FLOOR_PX: f64 = 1.0;
/// Shift from calib-targets 0.16 corner coordinates to ours (OpenCV: top-left pixel centre at (0, 0)).
/// calib-targets-core documents "pixel centers sit at integer coordinates", and the rendered-board test
/// measures a mean offset below 0.05 px with no shift (and ≈ 0.5 px with a −0.5 shift): so zero.
pub const CALIB_TARGETS_TO_OPENCV_PX: f64 = 0.0;
/// ArUco marker border width in bits (OpenCV's `borderBits`, 1 on every standard board).
const MARKER_BORDER_BITS: usize = 1;

/// A ChArUco board and where it lies in the robot base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardSpec {
    /// Number of squares along x.
    pub squares_x: u32,
    /// Number of squares along y.
    pub squares_y: u32,
    /// Side of a chessboard square, metres.
    pub square_length_m: f64,
    /// Side of an ArUco marker (black border included), metres.
    pub marker_length_m: f64,
    /// OpenCV dictionary name, e.g. `DICT_4X4_50`.
    pub dictionary: String,
    /// OpenCV's `setLegacyPattern(true)` layout (differs from the current one only for an even `squares_y`).
    pub legacy: bool,
    /// Pose of the board frame in the robot base frame.
    pub base_from_board: Isometry3<f64>,
}

/// Farthest the robot base may be from the board, millimetres (100 m).
const MAX_BOARD_OFFSET_MM: f64 = 100_000.0;
/// Most squares along a side of a board.
const MAX_SQUARES: u32 = 100;
/// Largest square, metres.
const MAX_SQUARE_M: f64 = 1.0;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoardFile {
    squares_x: u32,
    squares_y: u32,
    square_length_m: f64,
    marker_length_m: f64,
    dictionary: String,
    #[serde(default)]
    legacy: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    base_from_board: Option<PoseFile>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseFile {
    xyz_mm: [f64; 3],
    rpy_deg: [f64; 3],
}

impl BoardSpec {
    /// Parses the TOML description; `path` only names the source in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, VisionError> {
        Self::parse(text, path, true)
    }

    /// [`Self::from_toml_str`] for a board that only calibrates a camera: `base_from_board` may be
    /// left out (the board is then placed at the base's origin, a pose nothing reads).
    pub fn from_toml_str_for_intrinsics(text: &str, path: &Path) -> Result<Self, VisionError> {
        Self::parse(text, path, false)
    }

    fn parse(text: &str, path: &Path, base_needed: bool) -> Result<Self, VisionError> {
        let parse = |message: String| VisionError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let file: BoardFile = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let pose = match (&file.base_from_board, base_needed) {
            (Some(p), _) => p,
            (None, true) => {
                return Err(parse(
                    "base_from_board: missing (where the board lies in the robot base frame: \
                     a [base_from_board] table with xyz_mm and rpy_deg)"
                        .into(),
                ));
            }
            (None, false) => &PoseFile {
                xyz_mm: [0.0; 3],
                rpy_deg: [0.0; 3],
            },
        };
        for (key, values, max) in [
            ("base_from_board.xyz_mm", pose.xyz_mm, MAX_BOARD_OFFSET_MM),
            ("base_from_board.rpy_deg", pose.rpy_deg, 360.0),
        ] {
            if let Some(v) = values.iter().find(|v| !(v.is_finite() && v.abs() <= max)) {
                return Err(parse(format!(
                    "{key}: {v} is out of range (a finite number, at most ±{max})"
                )));
            }
        }
        if file.squares_x > MAX_SQUARES || file.squares_y > MAX_SQUARES {
            return Err(parse(format!(
                "squares_x/squares_y: {}×{} squares (at most {MAX_SQUARES} a side)",
                file.squares_x, file.squares_y
            )));
        }
        if file.square_length_m.is_nan() || file.square_length_m > MAX_SQUARE_M {
            return Err(parse(format!(
                "square_length_m: {} is out of range (at most {MAX_SQUARE_M} m)",
                file.square_length_m
            )));
        }
        let [x, y, z] = pose.xyz_mm;
        let [roll, pitch, yaw] = pose.rpy_deg.map(f64::to_radians);
        let spec = Self {
            squares_x: file.squares_x,
            squares_y: file.squares_y,
            square_length_m: file.square_length_m,
            marker_length_m: file.marker_length_m,
            dictionary: file.dictionary,
            legacy: file.legacy,
            base_from_board: Isometry3::from_parts(
                Translation3::new(x * 1e-3, y * 1e-3, z * 1e-3),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            ),
        };
        spec.validate().map_err(|e| parse(e.to_string()))?;
        Ok(spec)
    }

    /// Reads a board TOML file.
    pub fn load(path: &Path) -> Result<Self, VisionError> {
        let text = std::fs::read_to_string(path).map_err(VisionError::io(path))?;
        Self::from_toml_str(&text, path)
    }

    /// Reads a board TOML file that only calibrates a camera ([`Self::from_toml_str_for_intrinsics`]).
    pub fn load_for_intrinsics(path: &Path) -> Result<Self, VisionError> {
        let text = std::fs::read_to_string(path).map_err(VisionError::io(path))?;
        Self::from_toml_str_for_intrinsics(&text, path)
    }

    /// The TOML description (round-trips through [`Self::from_toml_str`]).
    pub fn to_toml(&self) -> Result<String, VisionError> {
        let t = self.base_from_board.translation.vector.map(mm_of_m);
        let (roll, pitch, yaw) = self.base_from_board.rotation.euler_angles();
        let file = BoardFile {
            squares_x: self.squares_x,
            squares_y: self.squares_y,
            square_length_m: self.square_length_m,
            marker_length_m: self.marker_length_m,
            dictionary: self.dictionary.clone(),
            legacy: self.legacy,
            base_from_board: Some(PoseFile {
                xyz_mm: [t.x, t.y, t.z],
                rpy_deg: [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()],
            }),
        };
        toml::to_string(&file).map_err(|e| VisionError::EstimationFailed {
            reason: format!("board to TOML: {e}"),
        })
    }

    /// Checks the geometry and the dictionary, naming the offending key.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |key: &str, why: String| {
            Err(VisionError::InvalidBoard {
                key: key.to_string(),
                reason: why,
            })
        };
        if self.squares_x < 2 || self.squares_y < 2 {
            return bad(
                "squares_x/squares_y",
                format!(
                    "need ≥ 2 squares, got {}×{}",
                    self.squares_x, self.squares_y
                ),
            );
        }
        if !(self.square_length_m.is_finite() && self.square_length_m > 0.0) {
            return bad(
                "square_length_m",
                format!("must be > 0, got {}", self.square_length_m),
            );
        }
        if !(self.marker_length_m.is_finite()
            && self.marker_length_m > 0.0
            && self.marker_length_m < self.square_length_m)
        {
            return bad(
                "marker_length_m",
                format!(
                    "must be in (0, square_length_m), got {}",
                    self.marker_length_m
                ),
            );
        }
        let dict = self.resolved_dictionary()?;
        let needed = self.marker_count();
        if dict.codes().len() < needed {
            return bad(
                "dictionary",
                format!(
                    "{} has {} markers, board needs {needed}",
                    self.dictionary,
                    dict.codes().len()
                ),
            );
        }
        Ok(())
    }

    /// The calib-targets ArUco dictionary named by [`Self::dictionary`].
    pub fn resolved_dictionary(&self) -> Result<Dictionary, VisionError> {
        calib_targets::aruco::builtins::builtin_dictionary(&self.dictionary).ok_or_else(|| {
            VisionError::InvalidBoard {
                key: "dictionary".into(),
                reason: format!(
                    "unknown dictionary {:?} (expected e.g. DICT_4X4_50)",
                    self.dictionary
                ),
            }
        })
    }

    /// Whether square `(i, j)` carries a marker (white square) in this layout.
    fn is_marker_square(&self, i: u32, j: u32) -> bool {
        (i + j + self.parity_offset()) % 2 == 1
    }

    fn parity_offset(&self) -> u32 {
        u32::from(self.legacy && self.squares_y.is_multiple_of(2))
    }

    /// Number of markers (white squares) on the board.
    pub fn marker_count(&self) -> usize {
        (0..self.squares_y)
            .map(|j| self.markers_in_row_before(j, self.squares_x) as usize)
            .sum()
    }

    fn markers_in_row_before(&self, j: u32, n: u32) -> u32 {
        let first_marker_column = (1 + j + self.parity_offset()) % 2;
        (n + 1 - first_marker_column) / 2
    }

    /// Marker id on square `(i, j)`, if it carries one (ids run row-major over white squares, as OpenCV).
    pub fn marker_id_at(&self, i: u32, j: u32) -> Option<u32> {
        if i >= self.squares_x || j >= self.squares_y || !self.is_marker_square(i, j) {
            return None;
        }
        let before: u32 = (0..j)
            .map(|row| self.markers_in_row_before(row, self.squares_x))
            .sum();
        Some(before + self.markers_in_row_before(j, i))
    }

    /// Board-frame position (metres, z = 0) of ChArUco corner `id`; `None` for an id not on the board.
    pub fn corner_position(&self, id: u32) -> Option<Point3<f64>> {
        let inner_x = self.squares_x.checked_sub(1)?;
        if id >= inner_x * self.squares_y.checked_sub(1)? {
            return None;
        }
        let s = self.square_length_m;
        Some(Point3::new(
            f64::from(id % inner_x + 1) * s,
            f64::from(id / inner_x + 1) * s,
            0.0,
        ))
    }

    /// Width and height of the printed squares, metres.
    pub fn size_m(&self) -> (f64, f64) {
        (
            f64::from(self.squares_x) * self.square_length_m,
            f64::from(self.squares_y) * self.square_length_m,
        )
    }

    /// A layout with the dictionary resolved once, for rendering many samples.
    pub fn layout(&self) -> Result<BoardLayout<'_>, VisionError> {
        self.validate()?;
        Ok(BoardLayout {
            spec: self,
            dictionary: self.resolved_dictionary()?,
        })
    }
}

/// A validated board with its dictionary, answering intensity queries quickly.
#[derive(Debug, Clone)]
pub struct BoardLayout<'a> {
    spec: &'a BoardSpec,
    dictionary: Dictionary,
}

impl BoardLayout<'_> {
    /// Printed intensity at a board-frame point (metres): 1 white, 0 black, `None` outside the squares.
    pub fn intensity_at(&self, p_in_board: Point2<f64>) -> Option<f64> {
        let spec = self.spec;
        let s = spec.square_length_m;
        let (w, h) = spec.size_m();
        if !(p_in_board.x >= 0.0 && p_in_board.y >= 0.0 && p_in_board.x < w && p_in_board.y < h) {
            return None;
        }
        let i = ((p_in_board.x / s).floor() as u32).min(spec.squares_x - 1);
        let j = ((p_in_board.y / s).floor() as u32).min(spec.squares_y - 1);
        let Some(id) = spec.marker_id_at(i, j) else {
            return Some(0.0);
        };
        let m = spec.marker_length_m;
        let offset = 0.5 * (s - m);
        let (mx, my) = (
            p_in_board.x - f64::from(i) * s - offset,
            p_in_board.y - f64::from(j) * s - offset,
        );
        if mx < 0.0 || my < 0.0 || mx >= m || my >= m {
            return Some(1.0);
        }
        let bits = self.dictionary.marker_size();
        let cells = bits + 2 * MARKER_BORDER_BITS;
        let cell = m / cells as f64;
        let cx = ((mx / cell).floor() as usize).min(cells - 1);
        let cy = ((my / cell).floor() as usize).min(cells - 1);
        let inner = MARKER_BORDER_BITS..MARKER_BORDER_BITS + bits;
        if !inner.contains(&cx) || !inner.contains(&cy) {
            return Some(0.0);
        }
        let code = self.dictionary.codes().get(id as usize).copied()?;
        let index = (cy - MARKER_BORDER_BITS) * bits + (cx - MARKER_BORDER_BITS);
        // Codes store black = 1, row-major from the marker's top-left bit.
        Some(if (code >> index) & 1 == 1 { 0.0 } else { 1.0 })
    }
}

/// Printed intensity of the board at a board-frame point (metres): 1.0 white, 0.0 black, `None` outside the
/// printed squares or for an invalid spec. For many samples use [`BoardSpec::layout`].
pub fn board_intensity_at(spec: &BoardSpec, p_in_board: Point2<f64>) -> Option<f64> {
    spec.layout().ok()?.intensity_at(p_in_board)
}

/// ChArUco corners found in one image.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCorners {
    /// ChArUco corner ids (OpenCV numbering).
    pub ids: Vec<u32>,
    /// Corner positions, pixels, OpenCV convention.
    pub image_px: Vec<Point2<f64>>,
    /// The same corners in the board frame, metres.
    pub object_points: Vec<Point3<f64>>,
}

/// The table board's pose in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardPose {
    /// The robot base in the camera frame: `camera_from_board · board_from_base`.
    pub camera_from_base: Isometry3<f64>,
    /// The board in the camera frame (the PnP result).
    pub camera_from_board: Isometry3<f64>,
    /// Covariance of `(δt [m], δω [rad])` of `camera_from_base`, with `t ← t + δt`, `R ← exp(δω)·R` (camera frame).
    pub covariance: Matrix6<f64>,
    /// RMS corner reprojection error, pixels.
    pub rms_px: f64,
    /// Corners used.
    pub n_corners: usize,
    /// The corners used.
    pub corners: BoardCorners,
}

/// Why a frame gave no board pose (a result, not an error).
#[derive(Debug, Clone, PartialEq)]
pub enum BoardRejection {
    /// The detector found no board.
    NotFound {
        /// The detector's reason.
        reason: String,
    },
    /// Too few corners for a reliable pose (e.g. the arm hides most of the board).
    TooFewCorners {
        /// [`MIN_BOARD_CORNERS`].
        needed: usize,
        /// Corners found.
        got: usize,
    },
    /// PnP failed on the corners.
    PoseFailed {
        /// Why.
        reason: String,
    },
    /// The corners do not fit one rigid board pose.
    HighResidual {
        /// RMS reprojection error, pixels.
        rms_px: f64,
        /// [`MAX_BOARD_RMS_PX`].
        max_px: f64,
    },
}

/// The board in one frame: its pose, or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub enum BoardDetection {
    /// A pose was estimated.
    Found(Box<BoardPose>),
    /// No usable pose.
    Rejected(BoardRejection),
}

/// Detects the board and estimates `camera_from_base`. Partial views (the arm in front) are fine
/// as long as [`MIN_BOARD_CORNERS`] corners remain.
pub fn detect_board(
    spec: &BoardSpec,
    camera: &CameraModel,
    image: &GrayImage,
) -> Result<BoardDetection, VisionError> {
    camera.validate()?;
    let corners = match detect_corners(spec, image)? {
        Ok(c) => c,
        Err(rejection) => return Ok(BoardDetection::Rejected(rejection)),
    };
    Ok(board_pose_from_corners(spec, camera, corners))
}

/// PnP on detected corners, then `camera_from_base = camera_from_board · board_from_base`.
pub fn board_pose_from_corners(
    spec: &BoardSpec,
    camera: &CameraModel,
    corners: BoardCorners,
) -> BoardDetection {
    let n = corners.ids.len();
    if n < MIN_BOARD_CORNERS {
        return BoardDetection::Rejected(BoardRejection::TooFewCorners {
            needed: MIN_BOARD_CORNERS,
            got: n,
        });
    }
    let first = match solve_pnp(camera, &corners.object_points, &corners.image_px, None) {
        Ok(s) => s,
        Err(e) => {
            return BoardDetection::Rejected(BoardRejection::PoseFailed {
                reason: e.to_string(),
            });
        }
    };
    // Drop corners far off the fitted pose (a half-hidden or mislabelled corner), then solve again from there.
    let limit = (OUTLIER_CORNER_FACTOR * first.rms_px).max(OUTLIER_CORNER_FLOOR_PX);
    let keep: Vec<bool> = first.residuals_px.iter().map(|r| *r <= limit).collect();
    let (corners, sol) = if keep.iter().all(|k| *k) {
        (corners, first)
    } else {
        let kept = BoardCorners {
            ids: crate::pnp::kept(&corners.ids, &keep),
            image_px: crate::pnp::kept(&corners.image_px, &keep),
            object_points: crate::pnp::kept(&corners.object_points, &keep),
        };
        if kept.ids.len() < MIN_BOARD_CORNERS {
            return BoardDetection::Rejected(BoardRejection::TooFewCorners {
                needed: MIN_BOARD_CORNERS,
                got: kept.ids.len(),
            });
        }
        match solve_pnp(
            camera,
            &kept.object_points,
            &kept.image_px,
            Some(&first.camera_from_object),
        ) {
            Ok(s) => (kept, s),
            Err(e) => {
                return BoardDetection::Rejected(BoardRejection::PoseFailed {
                    reason: e.to_string(),
                });
            }
        }
    };
    let n = corners.ids.len();
    if sol.rms_px > MAX_BOARD_RMS_PX {
        return BoardDetection::Rejected(BoardRejection::HighResidual {
            rms_px: sol.rms_px,
            max_px: MAX_BOARD_RMS_PX,
        });
    }
    let camera_from_board = sol.camera_from_object;
    let board_from_base = spec.base_from_board.inverse();
    let camera_from_base = camera_from_board * board_from_base;
    // t_cb' = t_cb + δt, R_cb' = exp(δω)R_cb ⇒ t' ≈ t + δt − [R_cb·t_bb]×δω, R' = exp(δω)R.
    let lever: Vector3<f64> = camera_from_board.rotation * board_from_base.translation.vector;
    let mut a = Matrix6::identity();
    a.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-lever.cross_matrix()));
    let covariance = a * sol.covariance * a.transpose();
    BoardDetection::Found(Box::new(BoardPose {
        camera_from_base,
        camera_from_board,
        covariance,
        rms_px: sol.rms_px,
        n_corners: n,
        corners,
    }))
}

/// Renders the board as seen by `camera` at `camera_from_board` (ray casting, `supersample`² samples per pixel,
/// `background` outside the printed squares). For tests, benches and demos; not a photometric renderer.
pub fn render_board(
    spec: &BoardSpec,
    camera: &CameraModel,
    camera_from_board: &Isometry3<f64>,
    supersample: u32,
    background: f64,
) -> Result<GrayImage, VisionError> {
    camera.validate()?;
    let layout = spec.layout()?;
    let n = supersample.max(1);
    let board_from_camera = camera_from_board.inverse();
    let origin = board_from_camera.translation.vector;
    let mut img = GrayImage::new(camera.width_px, camera.height_px);
    for (u, v, pixel) in img.enumerate_pixels_mut() {
        let mut sum = 0.0;
        for sy in 0..n {
            for sx in 0..n {
                let px = Point2::new(
                    f64::from(u) + (f64::from(sx) + 0.5) / f64::from(n) - 0.5,
                    f64::from(v) + (f64::from(sy) + 0.5) / f64::from(n) - 0.5,
                );
                let d = board_from_camera.rotation * camera.unproject(&px);
                let t = -origin.z / d.z;
                sum += if d.z.abs() > f64::EPSILON && t > 0.0 {
                    let p = origin + d * t;
                    layout
                        .intensity_at(Point2::new(p.x, p.y))
                        .unwrap_or(background)
                } else {
                    background
                };
            }
        }
        let mean = sum / f64::from(n * n);
        pixel.0 = [(mean * 255.0).round().clamp(0.0, 255.0) as u8];
    }
    Ok(img)
}

/// Millimetres of `m` metres as written in a file: the shortest of `m·1000` rounded to a picometre
/// and `m·1000` itself that reads back (`· 1e-3`) as exactly `m`, so a board written from a file
/// value such as −350 mm is written as −350, not −350.00000000000006.
fn mm_of_m(m: f64) -> f64 {
    let mm = m * 1e3;
    let rounded = (mm * 1e9).round() / 1e9;
    if rounded * 1e-3 == m { rounded } else { mm }
}
