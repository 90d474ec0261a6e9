//! The `predict` stage: a model's tool positions at given joint states.

use std::path::Path;

use armcal_kinematics::{
    Dataset, Kinematics, Measurement, Model, dataset_to_csv, read_joint_states,
};

use crate::error::PipelineError;

/// Reads the joint states of `joints` (`q1..qN`, other columns ignored) and writes `model`'s tool
/// positions there to `out` (`q1..qN,x,y,z`); returns the number of rows.
pub fn predict_file(model: &Model, joints: &Path, out: &Path) -> Result<usize, PipelineError> {
    let k = Kinematics::new(model)?;
    let states = read_joint_states(joints, Some(model.n_joints()))?;
    let mut data = Dataset::default();
    for q in &states {
        data.measurements
            .push(Measurement::position(q.clone(), k.tool_position(q)?));
    }
    crate::atomic::write_atomic(out, dataset_to_csv(&data).as_bytes())?;
    Ok(data.len())
}
