//! The simulated bench: one value that says where everything of the simulated world is and how it
//! behaves — the camera (intrinsics, `world_from_camera`), the table board, the sphere pattern and its
//! mount on the flange, the arm's body, its servos, the camera-noise model, the camera's view cone and
//! the renderer's settings. Planning, rendering, the noise model and the visibility checks all read it.
//!
//! A bench is data: it reads from and writes to a TOML file ([`Bench::load`], [`Bench::to_toml`]; the
//! keys are those of the example below, plus an optional top-level `home_deg = [...]`, the arm's rest
//! pose, see [`Bench::home_rad`]). The built-in benches, one per arm that has one (`manus`, `so101`, `ur5`,
//! see [`BUILTIN_BENCHES`]), are given by [`Bench::builtin`] and chosen by the start of the model's
//! name by [`Bench::for_model`];
//! the default is the Manus arm's ([`Bench::default`]).
//!
//! Where real-arm physics goes: servo effects (dead band today; backlash, scale errors) belong to
//! [`ServoModel`] and [`crate::rig::SimRig`], which turn a commanded joint value into the angle the
//! servo reaches; effects of the structure (joints that give under gravity) belong to
//! [`crate::world::TrueArm::joints`], the angles the links really have, which every simulated camera uses.
//!
//! ```
//! let text = r#"
//! name = "manus"
//!
//! [camera]
//! eye_mm = [150.0, -550.0, 450.0]     # where the webcam is (world = robot base frame)
//! look_at_mm = [150.0, -50.0, 80.0]   # the point it is aimed at (image x stays level)
//!
//! [camera.intrinsics]                 # as in an intrinsics file, pixels
//! width_px = 640
//! height_px = 480
//! fx = 657.59
//! fy = 660.95
//! cx = 316.5
//! cy = 227.61
//! dist = [-0.12, 0.06, 0.0008, -0.0005, 0.0]
//!
//! [board]                             # as in a board file (armcal board)
//! squares_x = 8
//! squares_y = 6
//! square_length_m = 0.03
//! marker_length_m = 0.022
//! dictionary = "DICT_4X4_50"
//!
//! [board.base_from_board]
//! xyz_mm = [60.0, -120.0, 0.0]
//! rpy_deg = [180.0, 0.0, 0.0]
//!
//! [pattern]                           # as in a pattern file (armcal pattern)
//! name = "armcal-5"
//! sphere_diameter_mm = 20.0
//! centres_mm = [[0.0, 0.0, 0.0], [47.0, -3.0, 10.0], [-1.0, 51.0, 22.0], [-44.0, -30.0, 34.0], [35.0, 54.0, 46.0]]
//! tool_point_in_flange_mm = [0.0, 0.0, 0.0]
//!
//! [pattern.colour]
//! hue_min_deg = 5.0
//! hue_max_deg = 45.0
//! saturation_min = 0.45
//! value_min = 0.12
//!
//! [pattern.flange_from_pattern]       # the mount
//! xyz_mm = [0.0, 0.0, 30.0]
//! rpy_deg = [0.0, 0.0, 0.0]
//!
//! [arm]
//! link_radius_mm = 12.0               # the links drawn (and checked for occlusion) as capsules
//!
//! [servos]
//! deadband_deg = 0.4                  # reached = commanded ± this (uniform)
//! settle_time_s = 0.3
//! encoder_counts_per_turn = 4096
//! move_failure_probability = 0.0002   # a command that gets no status packet
//! max_speed_rad_s = 1.5
//!
//! [noise]                             # the camera-noise model (capture --no-render, simulate)
//! sigma_across_mm = 0.3
//! sigma_along_mm = 1.5
//! outlier_fraction = 0.0
//! outlier_range_mm = [15.0, 60.0]
//! reject_probability = 0.02
//!
//! [view]                              # the noise model's view: a cone around the optical axis
//! half_angle_deg = 30.0
//! max_range_mm = 1200.0
//! min_tool_height_mm = 20.0
//!
//! [render]
//! supersample = 4
//! noise_sigma = 2.0                   # grey levels
//! defocus_sigma_px = 0.5
//! motion_blur_px = [0.0, 0.0]
//! exposure = 1.0
//!
//! [grasp]                             # the grasping experiment (armcal grasp, demo)
//! places_radius_mm = [140.0, 240.0]   # the simulated cube's places: distance from the base's z axis
//! places_half_angle_deg = 60.0        # ... within this angle of the base's x axis
//! gripper_axis = "+z"                 # the flange axis the gripper points along ("+z" or "-z")
//! ## park_deg = [180.0, 90.0, 0.0, 0.0, 0.0]  # where the arm waits while the camera looks (default:
//! ##                                  # turned half a turn away from the places, upper arm raised)
//! "#;
//! let bench = armcal_sim::Bench::from_toml_str(text, std::path::Path::new("manus.toml"))?;
//! assert_eq!(bench, armcal_sim::Bench::default());
//! # Ok::<(), armcal_sim::SimError>(())
//! ```

mod builtins;
mod file;
mod grasp;
mod units;
mod visibility;

use std::path::Path;
use std::time::Duration;

use armcal_kinematics::{Kinematics, Model, Tool};
use armcal_vision::CameraModel;
use armcal_vision::board::BoardSpec;
use armcal_vision::pattern::PatternSpec;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::render::{self, BoardTexture, Capsule, Cuboid, RenderSettings, Scene};

pub use builtins::{
    SO101_BOARD_CORNER_MM, SO101_HOME_DEG, SO101_MIN_TOOL_HEIGHT_M, SO101_PARK_DEG,
    SO101_PLACES_RADIUS_M, SO101_TIP_IN_FLANGE_MM, UR5_HOME_DEG, UR5_MIN_TOOL_HEIGHT_M,
    UR5_PARK_DEG, UR5_TOOL_IN_FLANGE_MM,
};
pub use grasp::{GraspSetup, GripperAxis};
pub use visibility::{UNCERTAINTY_SIGMAS, VisibilityCheck, VisibilityFailure};

/// Names of the built-in benches.
pub const BUILTIN_BENCHES: [&str; 3] = ["manus", "so101", "ur5"];

/// The arm's body as the renderer draws it and the visibility check sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmBody {
    /// Radius of the capsule drawn along each link, metres.
    #[serde(rename = "link_radius_mm", with = "units::mm")]
    pub link_radius_m: f64,
}

impl Default for ArmBody {
    /// A 3D-printed hobby arm: 12 mm.
    fn default() -> Self {
        Self {
            link_radius_m: 0.012,
        }
    }
}

/// The simulated servos.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoModel {
    /// Dead band: the reached value is uniform within ±this of the commanded one, radians.
    #[serde(rename = "deadband_deg", with = "units::deg")]
    pub deadband_rad: f64,
    /// Simulated time a servo takes to reach a new target.
    #[serde(rename = "settle_time_s", with = "units::secs")]
    pub settle_time: Duration,
    /// Encoder resolution of the joint read-back, radians.
    #[serde(rename = "encoder_counts_per_turn", with = "units::per_turn")]
    pub encoder_resolution_rad: f64,
    /// Probability that one `move_to` call fails with a device error.
    pub move_failure_probability: f64,
    /// Top joint speed the safety layer commands, rad/s.
    pub max_speed_rad_s: f64,
}

impl Default for ServoModel {
    /// The seed's hobby servo: ±0.4° dead band, 0.3 s to settle after a short step, 4096 counts per
    /// turn as STS/Dynamixel encoders, about one pose in 100 hit by a dropped packet (with ~50
    /// speed-limited steps per pose), 1.5 rad/s under load.
    fn default() -> Self {
        Self {
            deadband_rad: 0.4f64.to_radians(),
            settle_time: Duration::from_millis(300),
            encoder_resolution_rad: std::f64::consts::TAU / 4096.0,
            move_failure_probability: 2e-4,
            max_speed_rad_s: 1.5,
        }
    }
}

/// The camera-noise model: what a measurement made without rendering gets (the tool position plus
/// anisotropic noise), for `armcal simulate` and `capture --no-render`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseModel {
    /// Noise across the view ray (σ per axis), metres.
    #[serde(rename = "sigma_across_mm", with = "units::mm")]
    pub sigma_across_m: f64,
    /// Noise along the view ray (σ), metres.
    #[serde(rename = "sigma_along_mm", with = "units::mm")]
    pub sigma_along_m: f64,
    /// Fraction of training measurements replaced by an outlier (datasets only).
    pub outlier_fraction: f64,
    /// Outlier displacement range, metres.
    #[serde(rename = "outlier_range_mm", with = "units::mm_pair")]
    pub outlier_range_m: (f64, f64),
    /// Probability that a frame is rejected as "pattern not detected" (blur, glare), as on a real bench.
    pub reject_probability: f64,
}

impl Default for NoiseModel {
    /// The seed's webcam 0.6 m from the workspace: 0.3 mm across and 1.5 mm along the view ray, no
    /// outliers, 2 % of frames not detected.
    fn default() -> Self {
        Self {
            sigma_across_m: 0.3e-3,
            sigma_along_m: 1.5e-3,
            outlier_fraction: 0.0,
            outlier_range_m: (0.015, 0.060),
            reject_probability: 0.02,
        }
    }
}

/// Where the noise model sees the tool: inside a cone around the camera's optical axis, in range,
/// above the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewLimits {
    /// Half-angle of the view cone, radians.
    #[serde(rename = "half_angle_deg", with = "units::deg")]
    pub half_angle_rad: f64,
    /// Largest distance from the camera, metres.
    #[serde(rename = "max_range_mm", with = "units::mm")]
    pub max_range_m: f64,
    /// The tool must be at least this high above the table (z = 0), metres.
    #[serde(rename = "min_tool_height_mm", with = "units::mm")]
    pub min_tool_height_m: f64,
}

impl Default for ViewLimits {
    fn default() -> Self {
        Self {
            half_angle_rad: 30f64.to_radians(),
            max_range_m: 1.2,
            min_tool_height_m: 0.02,
        }
    }
}

/// The camera's view as a cone from the camera towards `look_at_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ViewCone {
    /// Camera position in the world (robot base) frame, metres.
    pub camera_position_m: [f64; 3],
    /// A point on the cone's axis, metres.
    pub look_at_m: [f64; 3],
    /// Half-angle of the view cone, radians.
    pub half_angle_rad: f64,
    /// Kept away from the cone's edge (the nominal model's error and the pattern's size), radians.
    pub margin_rad: f64,
    /// Largest distance from the camera, metres.
    pub max_range_m: f64,
}

impl ViewCone {
    /// Whether `p` is inside the cone less the margin and within range.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let cam = Point3::from(self.camera_position_m);
        let axis = Point3::from(self.look_at_m) - cam;
        let ray = p - cam;
        let (dist, axis_len) = (ray.norm(), axis.norm());
        if dist <= 0.0 || axis_len <= 0.0 || dist > self.max_range_m {
            return false;
        }
        let cos = ray.dot(&axis) / (dist * axis_len);
        cos >= (self.half_angle_rad - self.margin_rad).max(0.0).cos()
    }
}

/// The whole simulated world (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Bench {
    /// A name for reports.
    pub name: String,
    /// The webcam's intrinsics.
    pub camera: CameraModel,
    /// Camera pose in the world (= robot base) frame.
    pub world_from_camera: Isometry3<f64>,
    /// The point the camera is aimed at (on its optical axis), world frame.
    pub look_at_m: Point3<f64>,
    /// The table board; its `base_from_board` puts it on the table.
    pub board: BoardSpec,
    /// The sphere pattern and its mount on the flange.
    pub pattern: PatternSpec,
    /// The arm's body.
    pub arm: ArmBody,
    /// The servos.
    pub servos: ServoModel,
    /// The camera-noise model.
    pub noise: NoiseModel,
    /// The noise model's view.
    pub view: ViewLimits,
    /// Noise, blur and supersampling of the renderer.
    pub render: RenderSettings,
    /// The arm's rest pose on this bench, radians (file: `home_deg`): where the simulated arm starts,
    /// what a capture retreats to, and where the planner requires a straight joint move clear of the
    /// table to every planned pose. `None`: the middle of the joint ranges, and no such requirement.
    pub home_rad: Option<Vec<f64>>,
    /// The grasping experiment's setup: the cube's places, the gripper's axis, the park pose.
    pub grasp: GraspSetup,
}

/// `world_from_camera` of a camera at `eye` aimed at `target`, its image x axis level.
pub fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

impl Default for Bench {
    /// The Manus bench: a webcam 0.6 m from the arm looking down at the workspace
    /// (the Manus webcam's intrinsics with some distortion), an 8 × 6 ChArUco board beside the base,
    /// the default pattern.
    fn default() -> Self {
        builtins::manus()
    }
}

impl Bench {
    /// A built-in bench by name (see [`BUILTIN_BENCHES`]).
    pub fn builtin(name: &str) -> Result<Self, SimError> {
        match name.to_ascii_lowercase().as_str() {
            "manus" => Ok(builtins::manus()),
            "so101" => Ok(builtins::so101()),
            "ur5" => Ok(builtins::ur5()),
            _ => Err(SimError::UnknownBench {
                name: name.into(),
                known: BUILTIN_BENCHES.join(", "),
            }),
        }
    }

    /// A built-in bench name or a bench file.
    pub fn load_named(name_or_path: &str) -> Result<Self, SimError> {
        if BUILTIN_BENCHES.contains(&name_or_path.to_ascii_lowercase().as_str()) {
            Self::builtin(name_or_path)
        } else {
            Self::load(Path::new(name_or_path))
        }
    }

    /// The bench of a model: the built-in bench whose name starts the model's name (so an SO-101
    /// imported from `so101_new_calib.urdf` gets the `so101` bench), else the Manus bench.
    pub fn for_model(model: &Model) -> Self {
        let name = model.name.to_ascii_lowercase();
        BUILTIN_BENCHES
            .iter()
            .find(|b| name.starts_with(*b))
            .and_then(|b| Self::builtin(b).ok())
            .unwrap_or_default()
    }

    /// Reads a bench file.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        std::fs::read_to_string(path)
            .map_err(|source| SimError::Io {
                path: path.to_path_buf(),
                source,
            })
            .and_then(|text| Self::from_toml_str(&text, path))
    }

    /// Parses a bench from TOML text; `path` names the source in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, SimError> {
        file::from_toml_str(text, path)
    }

    /// The bench as TOML text (reads back equal through [`Self::from_toml_str`]).
    pub fn to_toml(&self) -> Result<String, SimError> {
        file::to_toml(self)
    }

    /// The camera's position in the world, metres.
    pub fn camera_position(&self) -> Point3<f64> {
        Point3::from(self.world_from_camera.translation.vector)
    }

    /// The camera's view cone with `margin_rad` kept from its edge.
    pub fn view_cone(&self, margin_rad: f64) -> ViewCone {
        let c = self.camera_position();
        ViewCone {
            camera_position_m: [c.x, c.y, c.z],
            look_at_m: [self.look_at_m.x, self.look_at_m.y, self.look_at_m.z],
            half_angle_rad: self.view.half_angle_rad,
            margin_rad,
            max_range_m: self.view.max_range_m,
        }
    }

    /// Whether the noise model sees a tool at `p`: in the view cone and above the table.
    pub fn noise_model_sees(&self, p: &Point3<f64>) -> bool {
        p.z >= self.view.min_tool_height_m && self.view_cone(0.0).contains(p)
    }

    /// The true model the bench measures: `truth` with its tool at the pattern's tool point.
    pub fn with_pattern_tool(&self, truth: &Model) -> Model {
        let mut t = truth.clone();
        let p = self.pattern.tool_point_in_flange();
        t.tool = Tool::Point([p.x, p.y, p.z]);
        t
    }

    /// The arm's link segments (joint origins in the world) of a model at `q`.
    pub fn links(
        &self,
        k: &Kinematics,
        q: &[f64],
    ) -> Result<Vec<(Point3<f64>, Point3<f64>)>, SimError> {
        let frames = k.frames(q)?;
        Ok(link_segments(k, &frames))
    }

    /// Renders the frame of an arm at `q` (its joints approached from `dirs`, for backlash) with
    /// `boxes` on the table (e.g. the grasping cube).
    pub fn render(
        &self,
        arm: &Kinematics,
        q: &[f64],
        dirs: Option<&[f64]>,
        boxes: &[Cuboid],
        seed: u64,
    ) -> Result<render::RenderedFrame, SimError> {
        let frames = arm.frames_at(q, dirs)?;
        let wff = flange(arm, &frames)?;
        let mut scene = Scene::new(
            &self.pattern,
            wff * self.pattern.flange_from_pattern(),
            self.board.base_from_board,
            BoardTexture::Charuco(self.board.clone()),
        );
        for (a, b) in link_segments(arm, &frames) {
            scene.capsules.push(Capsule {
                a,
                b,
                radius: self.arm.link_radius_m,
                albedo: render::scene::ARM_GREY,
            });
        }
        scene.boxes.extend_from_slice(boxes);
        Ok(render::render(
            &self.camera,
            &self.world_from_camera.inverse(),
            &scene,
            &self.render,
            seed,
        )?)
    }

    /// What `armcal detect` needs to process this bench's frames, as (file name, text): `camera.yaml`
    /// (OpenCV), `board.toml`, `pattern.toml`, and the bench itself as `bench.toml`. The caller
    /// writes them (the pipeline writes them atomically, all new or all old).
    pub fn setup_files(&self) -> Result<Vec<(&'static str, String)>, SimError> {
        Ok(vec![
            (
                "camera.yaml",
                armcal_vision::intrinsics::format_intrinsics(
                    &self.camera,
                    armcal_vision::intrinsics::IntrinsicsFormat::OpenCvYaml,
                ),
            ),
            ("board.toml", self.board.to_toml()?),
            ("pattern.toml", self.pattern.to_toml_string()?),
            ("bench.toml", self.to_toml()?),
        ])
    }
}

/// The flange pose among a model's frames (the frame after the last row).
pub(crate) fn flange(
    k: &Kinematics,
    frames: &[Isometry3<f64>],
) -> Result<Isometry3<f64>, SimError> {
    frames
        .get(k.model().rows.len())
        .copied()
        .ok_or(SimError::NoFlange)
}

/// The segments between consecutive joint origins up to the flange, without zero-length ones.
pub(crate) fn link_segments(
    k: &Kinematics,
    frames: &[Isometry3<f64>],
) -> Vec<(Point3<f64>, Point3<f64>)> {
    let n = k.model().rows.len().min(frames.len().saturating_sub(1));
    frames[..=n]
        .windows(2)
        .map(|w| {
            (
                Point3::from(w[0].translation.vector),
                Point3::from(w[1].translation.vector),
            )
        })
        .filter(|(a, b)| (b - a).norm() > 1e-6)
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_default_bench_round_trips_through_toml() {
        let b = Bench::default();
        let text = b.to_toml().unwrap();
        let back = Bench::from_toml_str(&text, Path::new("b.toml")).unwrap();
        assert_eq!(back, b, "{text}");
        assert!(Bench::builtin("nosuch").is_err());
        // The view cone's axis is the camera's optical axis.
        let axis = b.world_from_camera.rotation * Vector3::z();
        let to_target = (b.look_at_m - b.camera_position()).normalize();
        assert!((axis - to_target).norm() < 1e-12);
    }

    /// Pixels every corner of the board's squares keeps from the image edge: a ChArUco corner needs a
    /// few pixels of both touching squares around it to be found.
    const BOARD_EDGE_MARGIN_PX: f64 = 5.0;

    /// The corners of every square of `bench`'s board (the inner ChArUco corners and the outline) that
    /// project outside the image less [`BOARD_EDGE_MARGIN_PX`].
    fn board_corners_outside_the_image(bench: &Bench) -> usize {
        let b = &bench.board;
        let camera_from_world = bench.world_from_camera.inverse();
        let mut outside = 0;
        for i in 0..=b.squares_x {
            for j in 0..=b.squares_y {
                let p_in_board = Point3::new(
                    f64::from(i) * b.square_length_m,
                    f64::from(j) * b.square_length_m,
                    0.0,
                );
                let p_in_camera = camera_from_world * (b.base_from_board * p_in_board);
                let seen = bench
                    .camera
                    .project(&p_in_camera)
                    .is_some_and(|px| bench.camera.contains(&px, BOARD_EDGE_MARGIN_PX));
                outside += usize::from(!seen);
            }
        }
        outside
    }

    /// The SO-101 bench's board lay partly below the image (21 of its 35 corners seen), which biased
    /// the board pose and so every measurement of a session the same way.
    #[test]
    fn so101_bench_board_lies_wholly_inside_the_image() {
        let bench = Bench::builtin("so101").unwrap();
        assert_eq!(board_corners_outside_the_image(&bench), 0);
        // The check sees a board that leaves the image: the old placement.
        let mut old = bench.clone();
        old.board.base_from_board = armcal_vision::pattern::PoseMmDeg {
            xyz_mm: [100.0, -120.0, 0.0],
            rpy_deg: [180.0, 0.0, 0.0],
        }
        .to_isometry();
        assert!(board_corners_outside_the_image(&old) > 0);
    }

    #[test]
    fn every_builtin_bench_round_trips_and_the_so101_gets_its_own() {
        for name in BUILTIN_BENCHES {
            let b = Bench::builtin(name).unwrap();
            let text = b.to_toml().unwrap();
            let back = Bench::from_toml_str(&text, Path::new("b.toml")).unwrap();
            assert_eq!(back, b, "{text}");
        }
        let so101 = armcal_kinematics::builtin("so101").unwrap();
        let bench = Bench::for_model(&so101);
        assert_eq!(bench.name, "so101");
        assert!(bench.to_toml().unwrap().contains("home_deg"));
        // The pattern's tool point is the model's tool point: the truth measures the gripper frame.
        let (Tool::Point(a), Tool::Point(b)) = (bench.with_pattern_tool(&so101).tool, so101.tool)
        else {
            panic!("tool points")
        };
        assert!((0..3).all(|i| (a[i] - b[i]).abs() < 1e-15), "{a:?} {b:?}");
        // The rest pose is inside the joint limits and the tip well above the table.
        let home = bench.home_rad.clone().unwrap();
        let k = Kinematics::new(&so101).unwrap();
        for (q, (lo, hi)) in home.iter().zip(so101.joint_limits()) {
            assert!((lo..=hi).contains(q));
        }
        assert!(k.tool_position(&home).unwrap().z > 0.2);
        let ur5 = armcal_kinematics::builtin("ur5").unwrap();
        assert_eq!(Bench::for_model(&ur5).name, "ur5");
        // A model imported from the SO-101's URDF is named after the file's robot.
        let mut imported = so101.clone();
        imported.name = "so101_new_calib".into();
        assert_eq!(Bench::for_model(&imported), bench);
        imported.name = "my_arm".into();
        assert_eq!(Bench::for_model(&imported), Bench::default());
    }

    #[test]
    fn each_arm_rests_and_parks_inside_its_limits_above_the_table() {
        for name in ["so101", "ur5"] {
            let model = armcal_kinematics::builtin(name).unwrap();
            let bench = Bench::for_model(&model);
            let k = Kinematics::new(&model).unwrap();
            let limits = model.joint_limits();
            for q in [bench.home_rad.clone(), bench.grasp.park_rad.clone()] {
                let q = q.unwrap();
                assert_eq!(q.len(), model.n_joints(), "{name}");
                for (v, (lo, hi)) in q.iter().zip(&limits) {
                    assert!(*lo < *v && v < hi, "{name}: {q:?}");
                }
                let frames = k.frames(&q).unwrap();
                let lowest = frames
                    .iter()
                    .map(|f| f.translation.z)
                    .fold(f64::MAX, f64::min);
                assert!(
                    lowest > -1e-9,
                    "{name}: {q:?} takes a joint below the table"
                );
                assert!(k.tool_position(&q).unwrap().z > 0.2, "{name}: {q:?}");
            }
            // Parked, the tool is outside the sector the cube is put in, on the side away from the
            // camera.
            let park = k
                .tool_position(bench.grasp.park_rad.as_ref().unwrap())
                .unwrap();
            let (inner, outer) = bench.grasp.places_radius_m;
            let r = park.xy().coords.norm();
            assert!(
                park.y.atan2(park.x).abs() > bench.grasp.places_half_angle_rad
                    || !(inner..=outer).contains(&r),
                "{name}: parked at {park:?}"
            );
            assert!(
                park.y > bench.camera_position().y,
                "{name}: parked at {park:?}"
            );
        }
    }

    #[test]
    fn a_bad_bench_file_names_the_file_and_the_key() {
        let text = Bench::default()
            .to_toml()
            .unwrap()
            .replace("deadband_deg", "deadband_degrees");
        let e = Bench::from_toml_str(&text, Path::new("my-bench.toml"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("my-bench.toml") && e.contains("deadband"), "{e}");
    }
}
