//! The `predict` stage: a model's tool positions at given joint states.

use std::path::Path;

use armcal_kinematics::{
    Dataset, Kinematics, Measurement, Model, Tool, dataset_to_csv, read_joint_states,
};
use nalgebra::Point3;

use crate::error::PipelineError;

/// Reads the joint states of `joints` (`q1..qN`, other columns ignored) and writes `model`'s tool
/// positions there to `out` (`q1..qN,x,y,z`, and the orientation `qw,qx,qy,qz` when the model has a tool
/// frame); returns the number of rows.
pub fn predict_file(model: &Model, joints: &Path, out: &Path) -> Result<usize, PipelineError> {
    let k = Kinematics::new(model)?;
    let states = read_joint_states(joints, Some(model.n_joints()))?;
    let mut data = Dataset::default();
    let frame = matches!(model.tool, Tool::Frame(_));
    for q in &states {
        let pose = k.tool_pose(q)?;
        let mut m = Measurement::position(q.clone(), Point3::from(pose.translation.vector));
        if frame {
            m.orientation = Some(pose.rotation);
        }
        data.measurements.push(m);
    }
    crate::atomic::write_atomic(out, dataset_to_csv(&data).as_bytes())?;
    Ok(data.len())
}
