//! Built-in models, usable by name: `manus`, `ur5`, `so101`, `wam`.

use crate::error::KinError;
use crate::model::{DhConvention, DhRow, Joint, Model, Pose6, Row, RowGeometry, Tool};

/// Names of the built-in models.
pub const BUILTIN_NAMES: [&str; 4] = ["manus", "ur5", "so101", "wam"];

/// A built-in model by name.
pub fn builtin(name: &str) -> Result<Model, KinError> {
    match name.to_ascii_lowercase().as_str() {
        "manus" => Ok(manus()),
        "ur5" => Ok(ur5()),
        "so101" | "so100" | "so-101" | "so-100" => Ok(so101()),
        "wam" | "wam7" => Ok(wam()),
        _ => Err(KinError::UnknownModel {
            name: name.to_string(),
            known: BUILTIN_NAMES.join(", "),
        }),
    }
}

fn dh(a: f64, d: f64, alpha: f64, theta: f64) -> RowGeometry {
    RowGeometry::Dh(DhRow {
        convention: DhConvention::Standard,
        a,
        d,
        alpha,
        theta,
        beta: None,
    })
}

fn deg(v: f64) -> f64 {
    v.to_radians()
}

/// The seed's 5-DOF Manus arm (public Manus platform, `res/models/manipulator1.yaml`): standard DH,
/// θ = q with no offsets, tool point at the flange origin.
///
/// The joint limits are the model file's. They are wider than real servos reach: on the published
/// Manus servo tables (`openservorobot.cpp`, `q = (ticks − center)·factor` over each servo's
/// `min…max`) q1 spans −112.9°…+89.0° on one arm and −94.6°…+105.9° on the other, q4 −89.7°…+93.4°
/// and −97.4°…+82.6°. Narrowing them here moves the seeded simulation figures out of their tested
/// tolerances, so they stay; on a real arm the safety layer narrows them to each servo's tick range
/// (`armcal_hw::Arm::joint_ranges`).
pub fn manus() -> Model {
    let mm = |v: f64| v / 1000.0;
    let j = |name: &str, lo: f64, hi: f64| Some(Joint::revolute(name, deg(lo), deg(hi)));
    Model {
        name: "manus".into(),
        rows: vec![
            Row {
                geometry: dh(0.0, mm(100.0), deg(90.0), 0.0),
                joint: j("q1", -180.0, 180.0),
                coupling: None,
                terms: Default::default(),
            },
            Row {
                geometry: dh(mm(108.0), 0.0, 0.0, 0.0),
                joint: j("q2", 0.0, 180.0),
                coupling: None,
                terms: Default::default(),
            },
            Row {
                geometry: dh(mm(112.0), 0.0, 0.0, 0.0),
                joint: j("q3", -110.0, 110.0),
                coupling: None,
                terms: Default::default(),
            },
            Row {
                geometry: dh(mm(20.0), 0.0, 0.0, 0.0),
                joint: j("q4", -180.0, 180.0),
                coupling: None,
                terms: Default::default(),
            },
            Row {
                geometry: dh(0.0, 0.0, deg(90.0), deg(90.0)),
                joint: None,
                coupling: None,
                terms: Default::default(),
            },
            Row {
                geometry: dh(0.0, mm(80.0), 0.0, 0.0),
                joint: j("q5", -90.0, 90.0),
                coupling: None,
                terms: Default::default(),
            },
        ],
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Point([0.0; 3]),
        branches: Vec::new(),
        statics: Default::default(),
    }
}

/// Universal Robots UR5 (CB series): the nominal DH published by Universal Robots, as in
/// `shared/data/ur5-laser-tracker/ur5.json`, with the laser tracker's SMR at (0, 0, 0.031) m on the flange.
#[allow(clippy::approx_constant)] // the published value, not π/2
pub fn ur5() -> Model {
    let half_pi = 1.570796326795;
    let lim = 2.0 * std::f64::consts::PI;
    let rows = [
        (0.0, 0.089159, half_pi),
        (-0.425, 0.0, 0.0),
        (-0.39225, 0.0, 0.0),
        (0.0, 0.10915, half_pi),
        (0.0, 0.09465, -half_pi),
        (0.0, 0.0823, 0.0),
    ];
    Model {
        name: "ur5".into(),
        rows: rows
            .iter()
            .enumerate()
            .map(|(i, &(a, d, alpha))| Row {
                geometry: dh(a, d, alpha, 0.0),
                joint: Some(Joint::revolute(&format!("q{}", i + 1), -lim, lim)),
                coupling: None,
                terms: Default::default(),
            })
            .collect(),
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Point([0.0, 0.0, 0.031]),
        branches: Vec::new(),
        statics: Default::default(),
    }
}

/// The SO-ARM100 URDF the built-in `so101` is (`data/so101/so101_new_calib.urdf`, commit `fda892c`): the
/// names, limits and tip frame a URDF export of an SO-101 model writes
/// ([`crate::urdf_source::model_to_urdf_from`]).
pub const SO101_URDF: &str = include_str!("../../../data/so101/so101_new_calib.urdf");
/// The tip link of the built-in `so101` in [`SO101_URDF`].
pub const SO101_TIP_LINK: &str = "gripper_frame_link";

/// A URDF joint: name, origin xyz (m), origin rpy (rad), lower and upper limit (rad).
type UrdfJoint = (&'static str, [f64; 3], [f64; 3], f64, f64);

/// The SO-101 arm (LeRobot's SO-100/SO-101 family): the current published URDF
/// `Simulation/SO101/so101_new_calib.urdf` of TheRobotStudio's SO-ARM100 repository (commit `fda892c`, the
/// file last changed in `385e8d7`, 2025-07-02; a copy is in the repository's `data/so101/`), generated by
/// onshape-to-robot. Each URDF joint is written as a rigid row (its `origin xyz rpy`, every digit as
/// published) followed by a revolute DH row about z (all its axes are `0 0 1`), exactly as the URDF import
/// builds them. The tool point is the origin of the tip link `gripper_frame_link` in the `gripper_link` frame
/// (the fixed joint `gripper_frame_joint`, metres); the tip frame's rotation (`rpy 0 3.14159 0`) is not part
/// of a position model. At q = 0 the tip is at (0.391, 0.000, 0.226) m. Five arm joints; the gripper jaw is
/// not part of the chain.
#[allow(clippy::approx_constant)] // the URDF's published rounded values, not π and π/2
pub fn so101() -> Model {
    let urdf_joints: [UrdfJoint; 5] = [
        (
            "shoulder_pan",
            [0.0388353, -8.97657e-09, 0.0624],
            [3.14159, 4.18253e-17, -3.14159],
            -1.91986,
            1.91986,
        ),
        (
            "shoulder_lift",
            [-0.0303992, -0.0182778, -0.0542],
            [-1.5708, -1.5708, 0.0],
            -1.74533,
            1.74533,
        ),
        (
            "elbow_flex",
            [-0.11257, -0.028, 1.73763e-16],
            [-3.63608e-16, 8.74301e-16, 1.5708],
            -1.69,
            1.69,
        ),
        (
            "wrist_flex",
            [-0.1349, 0.0052, 3.62355e-17],
            [4.02456e-15, 8.67362e-16, -1.5708],
            -1.65806,
            1.65806,
        ),
        (
            "wrist_roll",
            [5.55112e-17, -0.0611, 0.0181],
            [1.5708, 0.0486795, 3.14159],
            -2.74385,
            2.84121,
        ),
    ];
    let mut rows = Vec::new();
    for (name, xyz, rpy, lo, hi) in urdf_joints {
        rows.push(Row {
            geometry: RowGeometry::Rigid(Pose6::from_xyz_rpy(xyz, rpy)),
            joint: None,
            coupling: None,
            terms: Default::default(),
        });
        rows.push(Row {
            geometry: dh(0.0, 0.0, 0.0, 0.0),
            joint: Some(Joint::revolute(name, lo, hi)),
            coupling: None,
            terms: Default::default(),
        });
    }
    Model {
        name: "so101".into(),
        rows,
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Point([-0.0079, -0.000218121, -0.0981274]),
        branches: Vec::new(),
        statics: Default::default(),
    }
}

/// Link masses (kg) and centres of mass (m, in each link's DH frame) of the 7-DOF Barrett WAM, from the
/// `dynamics` section of libbarrett's `config/wam7w.conf` (Barrett's inertial specifications, Sept 2008):
/// point masses for a gravity-compliance model (`RowTerms::mass`).
pub const WAM_LINK_MASSES: [(f64, [f64; 3]); 7] = [
    (10.7677, [-4.43e-3, 121.89e-3, -0.66e-3]),
    (3.8749, [-2.37e-3, 31.06e-3, 15.42e-3]),
    (1.8023, [-38.26e-3, 207.51e-3, 0.03e-3]),
    (2.17266212, [0.00553408, 0.00006822, 0.11927695]),
    (0.35655692, [0.00005483, 0.02886286, 0.00148493]),
    (0.40915886, [-0.00005923, -0.01686123, 0.02419052]),
    (0.07548270, [0.00014836, 0.00007252, -0.00335185]),
];

/// The 7-DOF Barrett WAM: standard DH of libbarrett's `config/wam7w.conf` (Barrett's WAM documentation gives
/// the same table), θ offsets 0; the tool point at the flange origin (a measured SMR's offset is calibrated).
/// It reproduces the targets of `data/wam-laser-tracker` to 0.01 mm once the SMR offset is known.
pub fn wam() -> Model {
    use std::f64::consts::FRAC_PI_2 as H;
    let rows = [
        (0.0, 0.0, -H, -2.6, 2.6),
        (0.0, 0.0, H, -2.0, 2.0),
        (0.045, 0.55, -H, -2.8, 2.8),
        (-0.045, 0.0, H, -0.9, 3.1),
        (0.0, 0.3, -H, -4.76, 1.24),
        (0.0, 0.0, H, -1.6, 1.6),
        (0.0, 0.0609, -H, -3.0, 3.0),
    ];
    Model {
        name: "wam".into(),
        rows: rows
            .iter()
            .enumerate()
            .map(|(i, &(a, d, alpha, lo, hi))| {
                Row::new(
                    dh(a, d, alpha, 0.0),
                    Some(Joint::revolute(&format!("q{}", i + 1), lo, hi)),
                )
            })
            .collect(),
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Point([0.0; 3]),
        branches: Vec::new(),
        statics: Default::default(),
    }
}
