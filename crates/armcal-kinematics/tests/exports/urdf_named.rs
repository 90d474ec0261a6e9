//! The URDF export in the robot's own terms: the built-in `so101` exported against the SO-ARM100 URDF
//! it came from (`data/so101/so101_new_calib.urdf`) keeps that file's joint and link names, its
//! `effort`/`velocity` limits and its tip frame's rotation; `tools/urdf_check/check_urdf.py` loads the
//! export and the source with yourdfpy, compares the chains' names and limits and the forward
//! kinematics of both.

use armcal_kinematics::urdf_source::{model_to_urdf_from, urdf_source, with_source_tip};
use armcal_kinematics::{Kinematics, builtin};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The export and its source must agree to this (m, rad): the same published numbers.
const SOURCE_TOLERANCE: f64 = 1e-9;

fn source() -> armcal_kinematics::urdf_source::UrdfSource {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/so101/so101_new_calib.urdf");
    let text = std::fs::read_to_string(&path).unwrap();
    urdf_source(&text, Some("gripper_frame_link"), &path).unwrap()
}

#[test]
fn so101_urdf_export_uses_the_source_names_limits_and_tip_rotation() {
    let so101 = builtin("so101").unwrap();
    let src = source();
    assert_eq!(src.names.links[0], "shoulder_link");
    assert_eq!(src.names.tip_joint, "gripper_frame_joint");
    let text = model_to_urdf_from(&so101, &src).unwrap();
    for want in [
        "<robot name=\"so101_new_calib\">",
        "<joint name=\"shoulder_pan\" type=\"revolute\">\n    <parent link=\"base_link\"/>\n    <child link=\"shoulder_link\"/>",
        "<joint name=\"wrist_roll\" type=\"revolute\">\n    <parent link=\"wrist_link\"/>\n    <child link=\"gripper_link\"/>",
        "effort=\"10\" velocity=\"10\"",
        "<joint name=\"gripper_frame_joint\" type=\"fixed\">\n    <parent link=\"gripper_link\"/>\n    <child link=\"gripper_frame_link\"/>",
    ] {
        assert!(text.contains(want), "missing {want}\n{text}");
    }
    let dir = super::urdf::fixture_dir();
    let (urdf, json) = (
        dir.join("so101_named.urdf"),
        dir.join("so101_named_fk.json"),
    );
    let model = with_source_tip(&so101, &src);
    if std::env::var_os("ARMCAL_WRITE_FIXTURES").is_some() {
        std::fs::write(&urdf, &text).unwrap();
        let kin = Kinematics::new(&model).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2025);
        let states: Vec<serde_json::Value> = (0..50)
            .map(|_| {
                let q = super::random_q(&mut rng, &model);
                serde_json::json!({ "q": q, "armcal": super::urdf::pose_json(&kin.tool_pose(&q).unwrap()) })
            })
            .collect();
        let data = serde_json::json!({
            "model": "so101_named",
            "urdf": "so101_named.urdf",
            "source_urdf": "../../../../../data/so101/so101_new_calib.urdf",
            "root_link": "world",
            "tip_link": "gripper_frame_link",
            "joint_names": model.joints().map(|j| j.name.clone()).collect::<Vec<_>>(),
            "states": states,
        });
        std::fs::write(&json, serde_json::to_string_pretty(&data).unwrap() + "\n").unwrap();
        return;
    }
    assert_eq!(
        std::fs::read_to_string(&urdf).unwrap(),
        text,
        "the export changed: regenerate (ARMCAL_WRITE_FIXTURES=1) and re-run tools/urdf_check"
    );
    let data: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(
        data["names_match"], true,
        "run tools/urdf_check/check_urdf.py"
    );
    let kin = Kinematics::new(&model).unwrap();
    let mut worst = 0.0_f64;
    for s in data["states"].as_array().unwrap() {
        let q: Vec<f64> = serde_json::from_value(s["q"].clone()).unwrap();
        let now = kin.tool_pose(&q).unwrap();
        let other = super::urdf::pose_from_json(&s["independent"]);
        worst = worst
            .max((now.translation.vector - other.translation.vector).norm())
            .max(now.rotation.angle_to(&other.rotation));
    }
    let src_diff = &data["source_max_difference"];
    let (sp, sa) = (
        src_diff["position_m"].as_f64().unwrap(),
        src_diff["angle_rad"].as_f64().unwrap(),
    );
    println!(
        "so101 named URDF: yourdfpy vs armcal {worst:.2e}; export vs source URDF {sp:.2e} m, {sa:.2e} rad"
    );
    assert!(worst < SOURCE_TOLERANCE && sp < SOURCE_TOLERANCE && sa < SOURCE_TOLERANCE);
}
