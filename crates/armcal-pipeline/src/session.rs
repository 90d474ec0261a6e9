//! A capture session on disk, safe against being killed at any moment.
//!
//! The folder holds `plan.csv` (`q1..qN`, radians, written once, atomically) and `session.jsonl`, an
//! append-only log with one JSON [`Record`] per attempted pose. Each record is written as one full line by
//! a single `write_all`, then flushed and `sync_data`-ed before the capture moves on, so a kill (even
//! SIGKILL or a power cut after the fsync) never loses an acknowledged record. A kill in the middle of a
//! write can leave at most a torn last line, which has no terminating newline: [`read_log`] ignores it and
//! [`Session::resume`] truncates it away before appending again. A complete line that does not parse is
//! not a torn write; it is reported as an error with its line number.
//!
//! Every plan index is attempted once: accepted or rejected, a pose with a record is done and a resumed
//! capture continues with the poses that have none.

use std::collections::BTreeSet;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use armcal_kinematics::{Dataset, Measurement, dataset_to_csv};
pub use armcal_kinematics::{covariance_from_array, covariance_to_array};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::capture::RejectReason;
use crate::error::{PipelineError, io_err};
use crate::plan::{poses_to_csv, read_poses_csv};

/// The plan inside a session folder.
pub const PLAN_FILE: &str = "plan.csv";
/// The append-only log inside a session folder.
pub const LOG_FILE: &str = "session.jsonl";

/// Whether a pose's measurement was kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Measured: the record has a position.
    Accepted,
    /// Not measured: the record has a reason.
    Rejected,
}

/// One attempted pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Index into the plan.
    pub index: usize,
    /// The commanded joint state, radians.
    pub q_commanded: Vec<f64>,
    /// The joint state read back after settling, radians (none if the arm never settled).
    pub q_read: Option<Vec<f64>>,
    /// Accepted or rejected.
    pub status: Status,
    /// Why it was rejected, in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Why it was rejected, as data (logs written before it was kept have only `reason`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rejection: Option<RejectReason>,
    /// Measured tool position in the world frame, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_m: Option<[f64; 3]>,
    /// Its covariance `[xx, xy, xz, yy, yz, zz]`, m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<[f64; 6]>,
    /// A measurement quality score from the vision stage, if it gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<f64>,
    /// The direction from which each joint approached the pose (+1 / −1, 0 unknown), for backlash.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub approach_dirs: Option<Vec<f64>>,
    /// Wall-clock time of the record, seconds since the Unix epoch.
    pub time: f64,
}

impl Record {
    /// A record of pose `index` commanded at `q`, not yet measured.
    pub fn new(index: usize, q: &[f64]) -> Self {
        Self {
            index,
            q_commanded: q.to_vec(),
            q_read: None,
            status: Status::Rejected,
            reason: None,
            rejection: None,
            position_m: None,
            covariance: None,
            quality: None,
            approach_dirs: None,
            time: 0.0,
        }
    }

    /// The record rejected for `reason` at `time` (seconds since the Unix epoch).
    pub fn rejected(mut self, reason: RejectReason, time: f64) -> Self {
        self.status = Status::Rejected;
        self.reason = Some(reason.to_string());
        self.rejection = Some(reason);
        self.time = time;
        self
    }
}

/// The complete records of a log, and where its torn tail starts.
#[derive(Debug, Clone, PartialEq)]
pub struct LogContents {
    /// Records of the complete lines, in file order.
    pub records: Vec<Record>,
    /// Length in bytes of the complete lines (the file is cut back to this on resume).
    pub valid_len: u64,
    /// Bytes after the last complete line (a write cut short by a kill), if any.
    pub torn_bytes: usize,
}

/// Reads a session log: every newline-terminated line must be a record; an unterminated last line is a
/// torn write and is ignored. A missing file reads as empty.
pub fn read_log(path: &Path) -> Result<LogContents, PipelineError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(io_err(path)(e)),
    };
    let valid = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let mut records = Vec::new();
    for (i, line) in bytes[..valid].split(|&b| b == b'\n').enumerate() {
        if line.is_empty() {
            continue;
        }
        let rec: Record = serde_json::from_slice(line).map_err(|e| PipelineError::BadLine {
            path: path.to_path_buf(),
            line: i + 1,
            message: format!("not a session record: {e}"),
        })?;
        records.push(rec);
    }
    Ok(LogContents {
        records,
        valid_len: valid as u64,
        torn_bytes: bytes.len() - valid,
    })
}

/// What [`Session::resume`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResumeReport {
    /// Records already in the log.
    pub records: usize,
    /// Of which accepted.
    pub accepted: usize,
    /// Bytes of a torn last line that were cut away.
    pub truncated_bytes: usize,
}

/// An open capture session.
#[derive(Debug)]
pub struct Session {
    dir: PathBuf,
    plan: Vec<Vec<f64>>,
    records: Vec<Record>,
    done: BTreeSet<usize>,
    log: File,
}

fn sync_dir(dir: &Path) -> Result<(), PipelineError> {
    // Makes the new directory entries durable; a failure here means the files may vanish on a crash.
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io_err(dir))
}

impl Session {
    /// Creates a session in `dir` (made if missing) for `poses`. Refuses a folder that already holds a
    /// session log with records (resume it instead).
    pub fn create(dir: &Path, poses: &[Vec<f64>]) -> Result<Self, PipelineError> {
        if poses.is_empty() {
            return Err(PipelineError::InvalidInput {
                reason: "the plan has no poses (no rows after the q1..qN header)".into(),
            });
        }
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let log_path = dir.join(LOG_FILE);
        let existing = match std::fs::metadata(&log_path) {
            Ok(m) => m.len(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
            Err(e) => return Err(io_err(&log_path)(e)),
        };
        if existing > 0 {
            return Err(PipelineError::InvalidInput {
                reason: format!(
                    "{} already holds a session: resume it or pick another folder",
                    dir.display()
                ),
            });
        }
        let plan_path = dir.join(PLAN_FILE);
        let tmp = dir.join(format!("{PLAN_FILE}.tmp"));
        {
            let mut f = File::create(&tmp).map_err(io_err(&tmp))?;
            f.write_all(poses_to_csv(poses).as_bytes())
                .map_err(io_err(&tmp))?;
            f.sync_all().map_err(io_err(&tmp))?;
        }
        std::fs::rename(&tmp, &plan_path).map_err(io_err(&plan_path))?;
        let log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(io_err(&log_path))?;
        log.sync_all().map_err(io_err(&log_path))?;
        sync_dir(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            plan: poses.to_vec(),
            records: Vec::new(),
            done: BTreeSet::new(),
            log,
        })
    }

    /// Opens the session in `dir`: reads the plan and the log, cuts a torn last line away, and checks that
    /// every record names a plan index at most once and with the planned joint state.
    pub fn resume(dir: &Path) -> Result<(Self, ResumeReport), PipelineError> {
        let plan_path = dir.join(PLAN_FILE);
        let plan = read_poses_csv(&plan_path)?;
        let log_path = dir.join(LOG_FILE);
        let contents = read_log(&log_path)?;
        let mut done = BTreeSet::new();
        for (line, r) in contents.records.iter().enumerate() {
            let bad = |message: String| PipelineError::BadLine {
                path: log_path.clone(),
                line: line + 1,
                message,
            };
            match plan.get(r.index) {
                None => {
                    return Err(bad(format!(
                        "index {} is outside the plan of {} poses",
                        r.index,
                        plan.len()
                    )));
                }
                Some(q) if q != &r.q_commanded => {
                    return Err(bad(format!(
                        "pose {} was commanded at other joint values than plan.csv holds",
                        r.index
                    )));
                }
                Some(_) => {}
            }
            if !done.insert(r.index) {
                return Err(bad(format!("pose {} is recorded twice", r.index)));
            }
        }
        let log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(io_err(&log_path))?;
        if contents.torn_bytes > 0 {
            log.set_len(contents.valid_len).map_err(io_err(&log_path))?;
            log.sync_all().map_err(io_err(&log_path))?;
        }
        let report = ResumeReport {
            records: contents.records.len(),
            accepted: contents
                .records
                .iter()
                .filter(|r| r.status == Status::Accepted)
                .count(),
            truncated_bytes: contents.torn_bytes,
        };
        Ok((
            Self {
                dir: dir.to_path_buf(),
                plan,
                records: contents.records,
                done,
                log,
            },
            report,
        ))
    }

    /// The session folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The planned joint states.
    pub fn plan(&self) -> &[Vec<f64>] {
        &self.plan
    }

    /// Every record so far, in log order.
    pub fn records(&self) -> &[Record] {
        &self.records
    }

    /// Whether pose `index` has a record.
    pub fn is_done(&self, index: usize) -> bool {
        self.done.contains(&index)
    }

    /// Plan indices without a record, in plan order.
    pub fn pending(&self) -> Vec<usize> {
        (0..self.plan.len())
            .filter(|i| !self.done.contains(i))
            .collect()
    }

    /// Appends `record` durably: one `write_all` of the whole line, then flush and `sync_data`.
    /// Refuses an index outside the plan or already recorded.
    pub fn append(&mut self, record: Record) -> Result<(), PipelineError> {
        if record.index >= self.plan.len() || self.done.contains(&record.index) {
            return Err(PipelineError::InvalidInput {
                reason: format!(
                    "pose {} is outside the plan or already recorded",
                    record.index
                ),
            });
        }
        let path = self.dir.join(LOG_FILE);
        let mut line = serde_json::to_string(&record).map_err(|e| PipelineError::Json {
            path: path.clone(),
            message: e.to_string(),
        })?;
        line.push('\n');
        self.log.write_all(line.as_bytes()).map_err(io_err(&path))?;
        self.log.flush().map_err(io_err(&path))?;
        self.log.sync_data().map_err(io_err(&path))?;
        self.done.insert(record.index);
        self.records.push(record);
        Ok(())
    }

    /// The accepted records as a calibration dataset (in plan order), with the joint values read back
    /// after settling (`use_read_joints`) or the commanded ones.
    pub fn dataset(&self, use_read_joints: bool) -> Dataset {
        let mut accepted: Vec<&Record> = self
            .records
            .iter()
            .filter(|r| r.status == Status::Accepted)
            .collect();
        accepted.sort_by_key(|r| r.index);
        let measurements = accepted
            .into_iter()
            .filter_map(|r| {
                let p = r.position_m?;
                let q = match (&r.q_read, use_read_joints) {
                    (Some(q), true) => q.clone(),
                    _ => r.q_commanded.clone(),
                };
                let mut m = Measurement::position(q, Point3::from(p));
                m.covariance = r.covariance.as_ref().map(covariance_from_array);
                m.dirs = r.approach_dirs.clone();
                Some(m)
            })
            .collect();
        Dataset { measurements }
    }

    /// Writes the accepted records as a dataset CSV (`q1..qN,x,y,z,cov_*`, and `dir1..dirN` when every
    /// record has its approach directions); returns the number of rows.
    pub fn export_dataset(
        &self,
        path: &Path,
        use_read_joints: bool,
    ) -> Result<usize, PipelineError> {
        let data = self.dataset(use_read_joints);
        crate::atomic::write_atomic(path, dataset_to_csv(&data).as_bytes())?;
        Ok(data.len())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn rec(index: usize, q: &[f64], accepted: bool) -> Record {
        Record {
            index,
            q_commanded: q.to_vec(),
            q_read: Some(q.to_vec()),
            status: if accepted {
                Status::Accepted
            } else {
                Status::Rejected
            },
            reason: (!accepted).then(|| "tool not visible".into()),
            rejection: (!accepted).then_some(RejectReason::NotInView),
            position_m: accepted.then_some([0.1, 0.2, 0.3]),
            covariance: accepted.then_some([1e-6, 0.0, 0.0, 1e-6, 0.0, 4e-6]),
            quality: None,
            approach_dirs: None,
            time: 0.0,
        }
    }

    #[test]
    fn torn_last_line_is_ignored_and_cut_on_resume() {
        let dir = tempfile::tempdir().unwrap();
        let plan = vec![vec![0.0, 1.0], vec![0.5, 1.5], vec![1.0, 2.0]];
        let mut s = Session::create(dir.path(), &plan).unwrap();
        s.append(rec(0, &plan[0], true)).unwrap();
        assert!(s.append(rec(0, &plan[0], true)).is_err(), "no index twice");
        drop(s);
        let log = dir.path().join(LOG_FILE);
        let mut f = OpenOptions::new().append(true).open(&log).unwrap();
        let torn = br#"{"index":1,"q_comm"#;
        f.write_all(torn).unwrap();
        drop(f);
        let c = read_log(&log).unwrap();
        assert_eq!((c.records.len(), c.torn_bytes), (1, torn.len()));
        let (mut s, report) = Session::resume(dir.path()).unwrap();
        assert_eq!(
            report,
            ResumeReport {
                records: 1,
                accepted: 1,
                truncated_bytes: torn.len()
            }
        );
        assert_eq!(s.pending(), vec![1, 2]);
        s.append(rec(1, &plan[1], false)).unwrap();
        s.append(rec(2, &plan[2], true)).unwrap();
        let (s, report) = Session::resume(dir.path()).unwrap();
        assert_eq!((report.records, report.truncated_bytes), (3, 0));
        assert_eq!(s.dataset(true).len(), 2);
        assert!(
            Session::create(dir.path(), &plan).is_err(),
            "an existing session is not overwritten"
        );
    }

    #[test]
    fn a_corrupt_complete_line_is_an_error_with_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let plan = vec![vec![0.0]];
        drop(Session::create(dir.path(), &plan).unwrap());
        std::fs::write(dir.path().join(LOG_FILE), "garbage\n").unwrap();
        assert!(matches!(
            Session::resume(dir.path()),
            Err(PipelineError::BadLine { line: 1, .. })
        ));
    }
}
