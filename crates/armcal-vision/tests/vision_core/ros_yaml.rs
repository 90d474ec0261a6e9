//! ROS `camera_info` YAML as ROS's Python tools read it: the written file is a golden fixture, and
//! `tools/ros_yaml/check.py` (PyYAML's `safe_load`, the reader of ROS's Python camera tools) recorded
//! what it read from that file in `pyyaml.json`. Rewrite both with
//! `ARMCAL_WRITE_FIXTURES=1 cargo test -p armcal-vision --test vision_core ros_yaml`, then
//! `bash tools/ros_yaml/setup.sh && tools/ros_yaml/.venv/bin/python tools/ros_yaml/check.py
//! crates/armcal-vision/tests/fixtures/ros_yaml/camera_info.yaml --json crates/armcal-vision/tests/fixtures/ros_yaml/pyyaml.json`.

use super::*;
use armcal_vision::intrinsics::{IntrinsicsFormat, format_intrinsics, parse_intrinsics};

/// A calibrated-looking 2048×1536 camera whose numbers the old writer put in exponent form
/// (`2.851307159855629e3`, `0e0`, `-1e-7`).
fn camera() -> CameraModel {
    let mut c = CameraModel::pinhole(2048, 1536, 2851.307159855629, 2849.9911002, 1023.5, 767.25);
    c.dist = [-0.11, 0.0, 2.5e-5, -1e-7, 0.0123];
    c
}

#[test]
fn ros_yaml_golden_file_and_what_pyyaml_read_from_it() -> TestResult {
    let text = format_intrinsics(&camera(), IntrinsicsFormat::RosCameraInfo);
    let path = fixture("ros_yaml/camera_info.yaml");
    if std::env::var_os("ARMCAL_WRITE_FIXTURES").is_some() {
        std::fs::write(&path, &text)?;
    }
    assert_eq!(
        std::fs::read_to_string(&path)?,
        text,
        "the ROS writer changed: rewrite the fixture and re-run tools/ros_yaml/check.py"
    );
    assert_eq!(parse_intrinsics(&text, None)?, camera());
    let read: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("ros_yaml/pyyaml.json"))?)?;
    assert_eq!(read["ok"], serde_json::Value::Bool(true), "{read}");
    let c = camera();
    let want: [(&str, Vec<f64>); 4] = [
        (
            "camera_matrix",
            vec![c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        ),
        ("distortion_coefficients", c.dist.to_vec()),
        (
            "rectification_matrix",
            vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        ),
        (
            "projection_matrix",
            vec![
                c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
        ),
    ];
    for (key, values) in want {
        let m = &read["matrices"][key];
        let types: Vec<&str> = m["types"]
            .as_array()
            .ok_or(format!("pyyaml.json: {key}.types"))?
            .iter()
            .filter_map(|t| t.as_str())
            .collect();
        assert_eq!(types, vec!["float"; values.len()], "{key}: PyYAML's types");
        let got: Vec<f64> = m["data"]
            .as_array()
            .ok_or(format!("pyyaml.json: {key}.data"))?
            .iter()
            .filter_map(|v| v.as_f64())
            .collect();
        assert_eq!(got, values, "{key}: the values PyYAML read");
    }
    for key in ["image_width", "image_height"] {
        assert_eq!(read["ints"][key]["type"], "int", "{key}");
    }
    assert_eq!(read["ints"]["image_width"]["value"], 2048);
    Ok(())
}
