//! `predict` writes the tool orientation when the model has a tool frame, and positions only for a point.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use armcal_kinematics::{Kinematics, Pose6, Tool, builtin, read_dataset};
use armcal_pipeline::predict::predict_file;

#[test]
fn predict_writes_orientations_for_a_tool_frame_and_positions_for_a_point() {
    let dir = tempfile::tempdir().unwrap();
    let joints = dir.path().join("j.csv");
    std::fs::write(
        &joints,
        "q1,q2,q3,q4,q5,q6\n0.1,0.2,0.3,0.4,0.5,0.6\n-0.5,0.4,0.3,0.2,0.1,0.0\n",
    )
    .unwrap();
    let mut model = builtin("ur5").unwrap();
    let out = dir.path().join("point.csv");
    predict_file(&model, &joints, &out).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(!text.contains("qw"), "{text}");
    model.tool = Tool::Frame(Pose6 {
        z: 0.05,
        roll: 0.3,
        ..Pose6::IDENTITY
    });
    let out = dir.path().join("frame.csv");
    predict_file(&model, &joints, &out).unwrap();
    let data = read_dataset(&out, Some(6)).unwrap();
    let k = Kinematics::new(&model).unwrap();
    for m in &data.measurements {
        let pose = k.tool_pose(&m.q).unwrap();
        let o = m.orientation.expect("an orientation per row");
        assert!(o.angle_to(&pose.rotation) < 1e-9);
        assert!((m.position.coords - pose.translation.vector).norm() < 1e-12);
    }
}
