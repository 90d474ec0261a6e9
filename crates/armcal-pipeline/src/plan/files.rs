//! Plan files: `plan.csv` (`q1..qN`, radians) and `plan.json` (the summary).

use std::path::{Path, PathBuf};

use super::Plan;
use crate::error::{PipelineError, io_err};

/// `q1..qN` CSV text of joint states (full precision).
pub fn poses_to_csv(poses: &[Vec<f64>]) -> String {
    let n = poses.first().map_or(0, Vec::len);
    let mut s: String = (1..=n)
        .map(|i| format!("q{i}"))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    for q in poses {
        s.push_str(&q.iter().map(f64::to_string).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// Reads `q1..qN` CSV joint states (header required; all rows the same length).
pub fn read_poses_csv(path: &Path) -> Result<Vec<Vec<f64>>, PipelineError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, message: String| PipelineError::BadLine {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate();
    let n = match lines.next() {
        Some((_, h)) => {
            let cols: Vec<&str> = h.split(',').map(str::trim).collect();
            for (i, c) in cols.iter().enumerate() {
                if !c.eq_ignore_ascii_case(&format!("q{}", i + 1)) {
                    return Err(bad(
                        1,
                        format!("header column {} is `{c}`, expected q{}", i + 1, i + 1),
                    ));
                }
            }
            cols.len()
        }
        None => return Err(bad(1, "empty file: expected a q1..qN header".into())),
    };
    let mut poses = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let q: Vec<f64> = line
            .split(',')
            .enumerate()
            .map(|(j, v)| match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                Ok(x) => Err(bad(
                    i + 1,
                    format!("q{}: {x} is not a finite number", j + 1),
                )),
                Err(e) => Err(bad(i + 1, format!("q{}: `{v}`: {e}", j + 1))),
            })
            .collect::<Result<_, _>>()?;
        if q.len() != n {
            return Err(bad(
                i + 1,
                format!("{} values, the header has {n}", q.len()),
            ));
        }
        poses.push(q);
    }
    Ok(poses)
}

/// Checks a plan's poses against the model that will move through them: `q1..qN` for its N
/// joints, every value inside the joint's limits; errors name the file, the line and the joint.
pub fn check_poses(
    poses: &[Vec<f64>],
    model: &armcal_kinematics::Model,
    path: &Path,
) -> Result<(), PipelineError> {
    let limits = model.joint_limits();
    for (i, q) in poses.iter().enumerate() {
        let bad = |message: String| PipelineError::BadLine {
            path: path.to_path_buf(),
            line: i + 2,
            message,
        };
        if q.len() != limits.len() {
            return Err(bad(format!(
                "{} joint values (q1..q{}), but the model {} has {} joints",
                q.len(),
                q.len(),
                model.name,
                limits.len()
            )));
        }
        for (j, (v, (lo, hi))) in q.iter().zip(&limits).enumerate() {
            if v < lo || v > hi {
                return Err(bad(format!(
                    "q{} = {v} is outside the model's limits [{lo}, {hi}]",
                    j + 1
                )));
            }
        }
    }
    Ok(())
}

/// Writes `<dir>/plan.csv` (`q1..qN`, radians) and `<dir>/plan.json` (the summary); returns both paths.
pub fn write_plan(dir: &Path, plan: &Plan) -> Result<(PathBuf, PathBuf), PipelineError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let csv = dir.join("plan.csv");
    let json = dir.join("plan.json");
    let text = serde_json::to_string_pretty(&plan.summary).map_err(|e| PipelineError::Json {
        path: json.clone(),
        message: e.to_string(),
    })?;
    // plan.csv and plan.json: both new or both old.
    let mut staged = crate::atomic::Staged::new();
    staged.add(&csv, poses_to_csv(&plan.poses).as_bytes())?;
    staged.add(&json, text.as_bytes())?;
    staged.commit()?;
    Ok((csv, json))
}
