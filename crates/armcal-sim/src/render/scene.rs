//! What the renderer draws: the table with its board, the sphere pattern, the arm body, distractors.

use armcal_vision::board::BoardSpec;
use armcal_vision::pattern::PatternSpec;
use nalgebra::{Isometry3, Point2, Point3, Vector3};

/// Linear RGB reflectance (0..1 per channel).
pub type Albedo = [f64; 3];

/// Reflectance of orange PLA in linear RGB.
pub const ORANGE: Albedo = [0.95, 0.42, 0.06];
/// Reflectance of the grey arm body.
pub const ARM_GREY: Albedo = [0.42, 0.42, 0.44];
/// Reflectance of a wooden table (desaturated, so it is not taken for orange).
pub const TABLE: Albedo = [0.50, 0.47, 0.43];
/// Reflectance of the board's white squares.
pub const BOARD_WHITE: f64 = 0.88;
/// Reflectance of the board's black squares.
pub const BOARD_BLACK: f64 = 0.06;

/// The picture printed on the board: intensity 1 white, 0 black, `None` outside the board.
pub enum BoardTexture {
    /// A plain checkerboard of `cols × rows` squares with its corner at the board origin,
    /// x along the columns and y along the rows (for tests that need no board detection).
    Checker {
        /// Squares along x.
        cols: u32,
        /// Squares along y.
        rows: u32,
        /// Square side, metres.
        square: f64,
    },
    /// A ChArUco board (its printed layout, via `armcal_vision::board`).
    Charuco(BoardSpec),
    /// No board: the bare table.
    None,
    /// Any texture function of the point in the board plane (metres).
    Custom(Box<dyn Fn(Point2<f64>) -> Option<f64> + Send + Sync>),
}

impl BoardTexture {
    /// Intensity at a point of the board plane (metres, board frame). For many samples of a
    /// ChArUco board use the renderer, which resolves the layout once.
    pub fn intensity_at(&self, p: Point2<f64>) -> Option<f64> {
        match self {
            Self::Charuco(spec) => armcal_vision::board::board_intensity_at(spec, p),
            Self::None => None,
            Self::Checker { cols, rows, square } => {
                let (i, j) = ((p.x / square).floor(), (p.y / square).floor());
                if i < 0.0 || j < 0.0 || i >= f64::from(*cols) || j >= f64::from(*rows) {
                    return None;
                }
                // i and j are small non-negative integers here.
                Some(if (i + j).rem_euclid(2.0) < 0.5 {
                    0.0
                } else {
                    1.0
                })
            }
            Self::Custom(f) => f(p),
        }
    }
}

/// A capsule (cylinder with hemispherical ends) between two points: one link of the arm body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end, world frame.
    pub a: Point3<f64>,
    /// The other end, world frame.
    pub b: Point3<f64>,
    /// Radius, metres.
    pub radius: f64,
    /// Reflectance.
    pub albedo: Albedo,
}

/// A ball that is not part of the pattern (e.g. a second orange ball on the table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ball {
    /// Centre, world frame.
    pub centre: Point3<f64>,
    /// Radius, metres.
    pub radius: f64,
    /// Reflectance.
    pub albedo: Albedo,
}

/// A box resting on the table (e.g. the grasping experiment's 20 mm cube).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cuboid {
    /// Its frame (centre, axes), world frame.
    pub world_from_box: Isometry3<f64>,
    /// Half extents along its axes, metres.
    pub half_extents_m: Vector3<f64>,
    /// Reflectance.
    pub albedo: Albedo,
}

/// One distant light plus ambient light, with a Blinn–Phong highlight on the spheres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Direction towards the light, world frame (need not be unit).
    pub towards_light_in_world: Vector3<f64>,
    /// Ambient term (fraction of the albedo seen everywhere).
    pub ambient: f64,
    /// Diffuse strength.
    pub diffuse: f64,
    /// Specular strength on the spheres (white).
    pub specular: f64,
    /// Blinn–Phong exponent.
    pub shininess: f64,
}

impl Default for Light {
    fn default() -> Self {
        Self {
            towards_light_in_world: Vector3::new(0.3, -0.4, 1.0),
            ambient: 0.35,
            diffuse: 0.65,
            specular: 0.5,
            shininess: 40.0,
        }
    }
}

/// The whole scene. The world frame is the robot base; the table is the board's z = 0 plane.
pub struct Scene {
    /// The board on the table (its z = 0 plane is the table surface).
    pub world_from_board: Isometry3<f64>,
    /// What is printed on the board.
    pub board: BoardTexture,
    /// Table colour outside the board.
    pub table_albedo: Albedo,
    /// Pose of the sphere pattern.
    pub world_from_pattern: Isometry3<f64>,
    /// Sphere centres in the pattern frame, metres.
    pub sphere_centres: Vec<Point3<f64>>,
    /// Sphere radius, metres.
    pub sphere_radius: f64,
    /// Sphere reflectance.
    pub sphere_albedo: Albedo,
    /// The arm body (occluders), world frame.
    pub capsules: Vec<Capsule>,
    /// Other balls, world frame.
    pub distractors: Vec<Ball>,
    /// Boxes on the table, world frame.
    pub boxes: Vec<Cuboid>,
    /// Lighting.
    pub light: Light,
}

impl Scene {
    /// A scene with the given pattern and board poses, orange spheres, default light, no arm body.
    pub fn new(
        pattern: &PatternSpec,
        world_from_pattern: Isometry3<f64>,
        world_from_board: Isometry3<f64>,
        board: BoardTexture,
    ) -> Self {
        Self {
            world_from_board,
            board,
            table_albedo: TABLE,
            world_from_pattern,
            sphere_centres: pattern.centres(),
            sphere_radius: pattern.radius(),
            sphere_albedo: ORANGE,
            capsules: Vec::new(),
            distractors: Vec::new(),
            boxes: Vec::new(),
            light: Light::default(),
        }
    }
}

/// Rendering options.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSettings {
    /// Samples per pixel side at object edges (4 → 16 samples).
    pub supersample: usize,
    /// Standard deviation of the Gaussian sensor noise, in 8-bit grey levels.
    pub noise_sigma: f64,
    /// Standard deviation of the Gaussian defocus blur, pixels (0: sharp).
    pub defocus_sigma_px: f64,
    /// Motion blur: image displacement during the exposure, pixels (zero: none).
    pub motion_blur_px: [f64; 2],
    /// Scale of the light reaching the sensor (1 normal; 0 black; large saturates).
    pub exposure: f64,
    /// Whether the arm and the spheres cast shadows on the table and board (off: as before).
    #[serde(default)]
    pub shadows: bool,
    /// What a webcam adds (all off by default; a bench file's `[render.webcam]`).
    #[serde(default)]
    pub webcam: WebcamEffects,
}

/// What a webcam does to the picture, beyond blur and plain noise. The default changes nothing.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WebcamEffects {
    /// Vignetting strength: brightness falls as `(1 + r²)^(−2·strength)` with `r` the normalised
    /// distance from the principal point (1 ≈ the cos⁴ law of a simple lens; 0 none).
    pub vignetting: f64,
    /// Auto-exposure: the exposure is scaled so the mean 8-bit level of the frame is this
    /// (`None`: the fixed [`RenderSettings::exposure`]).
    pub auto_exposure_level: Option<f64>,
    /// White-balance gains on red, green, blue (a warm cast: red up, blue down).
    pub white_balance: [f64; 3],
    /// Shot noise: a pixel at level `v` (8-bit) gets an extra variance of `v / this`
    /// (photon noise of a sensor whose full well is this many electrons per 255 levels; 0 none).
    pub shot_noise_levels: f64,
    /// The frame is sent as JPEG (the image is what the decoder makes of it).
    pub jpeg: Option<crate::render::post::JpegSettings>,
}

impl Default for WebcamEffects {
    fn default() -> Self {
        Self {
            vignetting: 0.0,
            auto_exposure_level: None,
            white_balance: [1.0, 1.0, 1.0],
            shot_noise_levels: 0.0,
            jpeg: None,
        }
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            supersample: 4,
            noise_sigma: 2.0,
            defocus_sigma_px: 0.0,
            motion_blur_px: [0.0, 0.0],
            exposure: 1.0,
            shadows: false,
            webcam: WebcamEffects::default(),
        }
    }
}
