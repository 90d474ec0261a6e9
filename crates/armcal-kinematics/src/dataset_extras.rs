//! Dataset columns beyond one tool position: approach directions and the tool points of branches.
//!
//! - optional `dir1..dirN`: each joint's approach direction (also read by
//!   [`crate::dataset::parse_dataset`] into [`crate::Measurement::dirs`]; repeated here row for row);
//! - for each branch named `b` that is asked for: `x_b, y_b, z_b` (m, world frame), all three; an empty
//!   cell (or `nan`) in all three means the branch's tool was not measured in that row.
//!
//! The columns `q1..qN, x, y, z` and the rest are read by [`crate::dataset::parse_dataset`] exactly as
//! before, so every reader of plain datasets keeps working; these columns are ignored there.

use std::path::Path;

use nalgebra::Point3;

use crate::dataset::data_err;
use crate::dataset::{Dataset, parse_dataset};
use crate::error::KinError;

/// The extra columns of one row.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeasurementExtras {
    /// Approach direction of every joint, if the file has `dir1..dirN`.
    pub dirs: Option<Vec<f64>>,
    /// The measured tool point of each asked-for branch (in the order asked), `None` where not measured.
    pub branch_positions: Vec<Option<Point3<f64>>>,
}

/// A dataset with its extra columns, row for row.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DatasetWithExtras {
    /// The measurements as [`crate::dataset::parse_dataset`] reads them.
    pub dataset: Dataset,
    /// The extra columns of each measurement.
    pub extras: Vec<MeasurementExtras>,
}

/// Parses a dataset with approach directions and branch tool points (`branches`: the branch names whose
/// `x_<name>, y_<name>, z_<name>` columns must be present).
pub fn parse_dataset_with_extras(
    bytes: &[u8],
    path: &Path,
    expected_joints: Option<usize>,
    branches: &[&str],
) -> Result<DatasetWithExtras, KinError> {
    let dataset = parse_dataset(bytes, path, expected_joints)?;
    let (mut rdr, headers) = crate::dataset::csv_with_headers(bytes, path)?;
    let find = |name: &str| headers.iter().position(|h| h.eq_ignore_ascii_case(name));
    let mut branch_cols = Vec::new();
    for b in branches {
        let mut c = [0; 3];
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let name = format!("{axis}_{b}");
            c[k] = find(&name).ok_or_else(|| {
                data_err(
                    path,
                    1,
                    &name,
                    format!("missing tool position of branch '{b}' (metres)"),
                )
            })?;
        }
        branch_cols.push(c);
    }
    let mut extras = Vec::with_capacity(dataset.len());
    for (k, rec) in rdr.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| data_err(path, line, "", format!("{e}")))?;
        let cell = |i: usize| rec.get(i).unwrap_or("");
        let number = |i: usize| -> Result<f64, KinError> {
            let s = cell(i);
            s.parse::<f64>()
                .map_err(|_| data_err(path, line, &headers[i], format!("'{s}' is not a number")))
        };
        let row_dirs = dataset.measurements.get(k).and_then(|m| m.dirs.clone());
        let mut positions = Vec::with_capacity(branch_cols.len());
        for c in &branch_cols {
            let missing = |i: usize| cell(i).is_empty() || cell(i).eq_ignore_ascii_case("nan");
            if c.iter().all(|&i| missing(i)) {
                positions.push(None);
                continue;
            }
            let mut p = [0.0; 3];
            for (k, &i) in c.iter().enumerate() {
                p[k] = number(i)?;
                if !p[k].is_finite() {
                    return Err(data_err(
                        path,
                        line,
                        &headers[i],
                        "not a finite number (leave all three empty when not measured)",
                    ));
                }
            }
            positions.push(Some(Point3::new(p[0], p[1], p[2])));
        }
        extras.push(MeasurementExtras {
            dirs: row_dirs,
            branch_positions: positions,
        });
    }
    Ok(DatasetWithExtras { dataset, extras })
}

/// Reads a dataset file with [`parse_dataset_with_extras`].
pub fn read_dataset_with_extras(
    path: &Path,
    expected_joints: Option<usize>,
    branches: &[&str],
) -> Result<DatasetWithExtras, KinError> {
    let bytes = std::fs::read(path).map_err(|source| KinError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_dataset_with_extras(&bytes, path, expected_joints, branches)
}
