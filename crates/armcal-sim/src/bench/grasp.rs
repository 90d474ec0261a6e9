//! The bench's grasping setup (`[grasp]` in a bench file): where the simulated experimenter puts the
//! cube, which way the arm's gripper points in its flange frame, and where the arm waits while the
//! camera looks for the cube.

use serde::{Deserialize, Serialize};

use super::units;

/// The flange axis the gripper points along (from the flange towards the jaws' tips).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GripperAxis {
    /// The flange's +z axis (the Manus arm, a UR5's tool flange).
    #[serde(rename = "+z")]
    PlusZ,
    /// The flange's −z axis (the SO-101: its `gripper_link` frame's z axis points back up the wrist).
    #[serde(rename = "-z")]
    MinusZ,
}

impl GripperAxis {
    /// The world direction the flange's z axis points to in a top grasp (the gripper pointing
    /// straight down): down for [`GripperAxis::PlusZ`], up for [`GripperAxis::MinusZ`].
    pub fn flange_z_in_top_grasp(self) -> [f64; 3] {
        match self {
            GripperAxis::PlusZ => [0.0, 0.0, -1.0],
            GripperAxis::MinusZ => [0.0, 0.0, 1.0],
        }
    }
}

/// The grasping setup of a bench (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspSetup {
    /// Inner and outer distance of the simulated cube places from the base's z axis, metres.
    #[serde(rename = "places_radius_mm", with = "units::mm_pair")]
    pub places_radius_m: (f64, f64),
    /// The places lie within this angle of the base's x axis (either side), radians.
    #[serde(rename = "places_half_angle_deg", with = "units::deg")]
    pub places_half_angle_rad: f64,
    /// The flange axis the gripper points along.
    pub gripper_axis: GripperAxis,
    /// Where the arm waits while the camera looks for the cube, radians (file: `park_deg`); `None`:
    /// the first joint half a turn from the places, the upper arm raised (the Manus arm's park pose).
    #[serde(
        rename = "park_deg",
        default,
        skip_serializing_if = "Option::is_none",
        with = "units::opt_deg_vec"
    )]
    pub park_rad: Option<Vec<f64>>,
}

impl Default for GraspSetup {
    /// The seed's Manus experiment: places 0.14 to 0.24 m from the base within ±60° of its x axis,
    /// the gripper along the flange's z axis, the generic park pose.
    fn default() -> Self {
        Self {
            places_radius_m: (0.14, 0.24),
            places_half_angle_rad: 60f64.to_radians(),
            gripper_axis: GripperAxis::PlusZ,
            park_rad: None,
        }
    }
}

impl GraspSetup {
    /// Checks the ranges: `Err` names the key.
    pub(super) fn validate(&self) -> Result<(), String> {
        let (lo, hi) = self.places_radius_m;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(
                "[grasp]: places_radius_mm must be [inner, outer] with 0 < inner ≤ outer".into(),
            );
        }
        let a = self.places_half_angle_rad;
        if !(a.is_finite() && (0.0..=std::f64::consts::PI).contains(&a)) {
            return Err("[grasp]: places_half_angle_deg must be 0 to 180".into());
        }
        if let Some(p) = &self.park_rad
            && p.iter().any(|v| !v.is_finite())
        {
            return Err("[grasp]: park_deg must be finite".into());
        }
        Ok(())
    }
}
