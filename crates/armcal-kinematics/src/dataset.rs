//! Measurement datasets: CSV with a header.
//!
//! Columns (names case-insensitive, any order, unknown columns ignored):
//! - `q1..qN`: joint values (radians, or metres for prismatic joints);
//! - `x, y, z`: measured tool position in the world frame, metres;
//! - optional `qw, qx, qy, qz`: measured tool orientation (a unit quaternion, all four or none);
//! - optional `weight`: a positive weight per row;
//! - optional `cov_xx, cov_xy, cov_xz, cov_yy, cov_yz, cov_zz`: position covariance, m² (all six or none);
//! - optional `dir1..dirN`: each joint's approach direction before the pose (+1 when it last moved in
//!   the positive direction, −1 negative, 0 unknown; all N or none), read by backlash terms;
//! - optional `tool`: which tool point the row measured on a model with branches (0, the default, the
//!   main tool; `k` the `k`-th branch's).
//!
//! Errors name the file, the 1-based line (the header is line 1) and the column.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point3, Quaternion, UnitQuaternion};

use crate::error::KinError;

/// How far from 1 the norm of a quaternion may be (CSV written with ≥ 7 significant digits stays within it).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-6;
const COV_COLUMNS: [&str; 6] = ["cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz"];
const QUAT_COLUMNS: [&str; 4] = ["qw", "qx", "qy", "qz"];

/// One measurement: a joint state and the measured tool position (and maybe orientation).
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// Joint values.
    pub q: Vec<f64>,
    /// Measured tool position in the world frame, metres.
    pub position: Point3<f64>,
    /// Measured tool orientation in the world frame, if measured.
    pub orientation: Option<UnitQuaternion<f64>>,
    /// Weight of this measurement (1 by default).
    pub weight: f64,
    /// Covariance of the position, m², if known.
    pub covariance: Option<Matrix3<f64>>,
    /// The direction from which each joint approached this state (+1 when it last moved in the
    /// positive direction, −1 negative, 0 unknown), if recorded: columns `dir1..dirN`. Backlash
    /// terms read them; every other term ignores them.
    pub dirs: Option<Vec<f64>>,
    /// Which tool was measured: 0 the main tool, `k` the `k`-th branch's (column `tool`).
    pub tool: usize,
}

impl Measurement {
    /// A position measurement with weight 1.
    pub fn position(q: Vec<f64>, position: Point3<f64>) -> Self {
        Measurement {
            q,
            position,
            orientation: None,
            weight: 1.0,
            covariance: None,
            dirs: None,
            tool: 0,
        }
    }

    /// The approach directions as a slice, if recorded.
    pub fn dirs(&self) -> Option<&[f64]> {
        self.dirs.as_deref()
    }
}

/// A set of measurements.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Dataset {
    /// The measurements, in file order.
    pub measurements: Vec<Measurement>,
}

impl Dataset {
    /// Number of joints (of the first measurement; all have the same).
    pub fn n_joints(&self) -> Option<usize> {
        self.measurements.first().map(|m| m.q.len())
    }

    /// Number of tools the measurements refer to (1 + the highest `tool`; 0 without measurements).
    pub fn n_tools_measured(&self) -> usize {
        self.measurements
            .iter()
            .map(|m| m.tool + 1)
            .max()
            .unwrap_or(0)
    }

    /// Whether every measurement records its approach directions (and there is at least one).
    pub fn has_dirs(&self) -> bool {
        !self.is_empty() && self.measurements.iter().all(|m| m.dirs.is_some())
    }

    /// Number of measurements.
    pub fn len(&self) -> usize {
        self.measurements.len()
    }

    /// Whether there are no measurements.
    pub fn is_empty(&self) -> bool {
        self.measurements.is_empty()
    }
}

/// Largest magnitude of a joint value (rad or m), a position (m) or a covariance (m²) in a dataset:
/// a thousand is past any arm and any joint's turns, and keeps the solver's sums finite.
const MAX_ABS_VALUE: f64 = 1000.0;

struct Columns {
    q: Vec<usize>,
    /// `None` only when reading joint states alone and the file has no position columns.
    xyz: Option<[usize; 3]>,
    quat: Option<[usize; 4]>,
    weight: Option<usize>,
    cov: Option<[usize; 6]>,
    /// `dir1..dirN`, all or none.
    dirs: Option<Vec<usize>>,
    tool: Option<usize>,
}

pub(crate) fn data_err(
    path: &Path,
    line: usize,
    column: &str,
    message: impl Into<String>,
) -> KinError {
    KinError::Data {
        path: path.to_path_buf(),
        line,
        column: column.to_string(),
        message: message.into(),
    }
}

fn find_columns(
    headers: &[String],
    path: &Path,
    expected_joints: Option<usize>,
    positions_required: bool,
) -> Result<Columns, KinError> {
    let find = |name: &str| {
        headers
            .iter()
            .position(|h| h.trim().eq_ignore_ascii_case(name))
    };
    // A column the reader uses must be there once: which of two `x` columns is meant?
    for (i, h) in headers.iter().enumerate() {
        let h = h.trim();
        let known = ["x", "y", "z", "weight", "tool"]
            .iter()
            .chain(QUAT_COLUMNS.iter())
            .chain(COV_COLUMNS.iter())
            .any(|k| h.eq_ignore_ascii_case(k))
            || ["q", "Q", "dir", "DIR", "Dir"].iter().any(|p| {
                h.strip_prefix(p)
                    .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
            });
        if known
            && headers[..i]
                .iter()
                .any(|o| o.trim().eq_ignore_ascii_case(h))
        {
            return Err(data_err(
                path,
                1,
                h,
                format!(
                    "column {h} appears twice (columns {} and {})",
                    find(h).map_or(0, |k| k + 1),
                    i + 1
                ),
            ));
        }
    }
    let mut q = Vec::new();
    while let Some(i) = find(&format!("q{}", q.len() + 1)) {
        q.push(i);
    }
    if q.is_empty() {
        return Err(data_err(
            path,
            1,
            "q1",
            "missing joint column q1 (expected q1..qN, radians)",
        ));
    }
    if let Some(n) = expected_joints {
        if q.len() < n {
            return Err(data_err(
                path,
                1,
                &format!("q{}", q.len() + 1),
                format!(
                    "the model has {n} joints but the file has only q1..q{}",
                    q.len()
                ),
            ));
        }
        if q.len() > n {
            return Err(data_err(
                path,
                1,
                &format!("q{}", n + 1),
                format!("the model has {n} joints but the file has q1..q{}", q.len()),
            ));
        }
    }
    let xyz = if positions_required || ["x", "y", "z"].iter().any(|n| find(n).is_some()) {
        let mut xyz = [0; 3];
        for (k, name) in ["x", "y", "z"].iter().enumerate() {
            xyz[k] = find(name)
                .ok_or_else(|| data_err(path, 1, name, "missing position column (metres)"))?;
        }
        Some(xyz)
    } else {
        None
    };
    let group = |names: &[&str]| -> Result<Option<Vec<usize>>, KinError> {
        let found: Vec<Option<usize>> = names.iter().map(|n| find(n)).collect();
        if found.iter().all(Option::is_none) {
            return Ok(None);
        }
        match found.iter().position(Option::is_none) {
            Some(missing) => Err(data_err(
                path,
                1,
                names[missing],
                format!("missing; give all of {} or none", names.join(", ")),
            )),
            None => Ok(Some(found.into_iter().flatten().collect())),
        }
    };
    let quat = group(&QUAT_COLUMNS)?.map(|v| [v[0], v[1], v[2], v[3]]);
    let cov = group(&COV_COLUMNS)?.map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let dir_names: Vec<String> = (1..=q.len()).map(|j| format!("dir{j}")).collect();
    let dir_refs: Vec<&str> = dir_names.iter().map(String::as_str).collect();
    let dirs = group(&dir_refs)?;
    Ok(Columns {
        q,
        xyz,
        quat,
        weight: find("weight"),
        cov,
        dirs,
        tool: find("tool"),
    })
}

/// Parses a dataset from CSV bytes; `path` names the source in errors. With `expected_joints`, the number
/// of `q` columns must match.
pub fn parse_dataset(
    bytes: &[u8],
    path: &Path,
    expected_joints: Option<usize>,
) -> Result<Dataset, KinError> {
    parse(bytes, path, expected_joints, true)
}

/// Parses only the joint states `q1..qN` of a CSV (positions need not be there; other columns are ignored),
/// with the same checks and messages as [`parse_dataset`].
pub fn parse_joint_states(
    bytes: &[u8],
    path: &Path,
    expected_joints: Option<usize>,
) -> Result<Vec<Vec<f64>>, KinError> {
    Ok(parse(bytes, path, expected_joints, false)?
        .measurements
        .into_iter()
        .map(|m| m.q)
        .collect())
}

/// Reads the joint states `q1..qN` of a CSV file (see [`parse_joint_states`]).
pub fn read_joint_states(
    path: &Path,
    expected_joints: Option<usize>,
) -> Result<Vec<Vec<f64>>, KinError> {
    let bytes = std::fs::read(path).map_err(|source| KinError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_joint_states(&bytes, path, expected_joints)
}

/// A CSV reader over `bytes` (trimmed fields, every row as long as the header) and its header cells.
pub(crate) fn csv_with_headers<'a>(
    bytes: &'a [u8],
    path: &Path,
) -> Result<(csv::Reader<&'a [u8]>, Vec<String>), KinError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let headers: Vec<String> = rdr
        .headers()
        .map_err(|e| data_err(path, 1, "", format!("cannot read the header: {e}")))?
        .iter()
        .map(str::to_string)
        .collect();
    Ok((rdr, headers))
}

fn parse(
    bytes: &[u8],
    path: &Path,
    expected_joints: Option<usize>,
    positions_required: bool,
) -> Result<Dataset, KinError> {
    let (mut rdr, headers) = csv_with_headers(bytes, path)?;
    if headers.iter().all(|h| h.is_empty()) {
        return Err(data_err(
            path,
            1,
            "",
            "empty file: expected a header q1..qN,x,y,z",
        ));
    }
    let cols = find_columns(&headers, path, expected_joints, positions_required)?;
    let mut out = Dataset::default();
    for (k, rec) in rdr.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| {
            let line = e.position().map(|p| p.line() as usize).unwrap_or(line);
            data_err(path, line, "", format!("{e}"))
        })?;
        let field = |i: usize| -> Result<f64, KinError> {
            let name = headers.get(i).map(String::as_str).unwrap_or("?");
            let s = rec.get(i).unwrap_or("");
            let v: f64 = s
                .parse()
                .map_err(|_| data_err(path, line, name, format!("'{s}' is not a number")))?;
            if !v.is_finite() {
                return Err(data_err(
                    path,
                    line,
                    name,
                    format!("{v} is not a finite number"),
                ));
            }
            if v.abs() > MAX_ABS_VALUE {
                return Err(data_err(
                    path,
                    line,
                    name,
                    format!(
                        "{v} is out of range (at most ±{MAX_ABS_VALUE}: radians, metres or m²)"
                    ),
                ));
            }
            Ok(v)
        };
        let q = cols
            .q
            .iter()
            .map(|&i| field(i))
            .collect::<Result<Vec<_>, _>>()?;
        let position = match cols.xyz {
            Some(ix) => Point3::new(field(ix[0])?, field(ix[1])?, field(ix[2])?),
            None => Point3::origin(),
        };
        let orientation = match cols.quat {
            None => None,
            Some(ix) => {
                let qq =
                    Quaternion::new(field(ix[0])?, field(ix[1])?, field(ix[2])?, field(ix[3])?);
                let n = qq.norm();
                if (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                    return Err(data_err(
                        path,
                        line,
                        "qw",
                        format!(
                            "quaternion norm {n} is not 1 (within {QUATERNION_NORM_TOLERANCE})"
                        ),
                    ));
                }
                Some(UnitQuaternion::from_quaternion(qq))
            }
        };
        let weight = match cols.weight {
            None => 1.0,
            Some(i) => {
                let w = field(i)?;
                if w <= 0.0 {
                    return Err(data_err(
                        path,
                        line,
                        "weight",
                        format!("{w} is not positive"),
                    ));
                }
                w
            }
        };
        let covariance = match cols.cov {
            None => None,
            Some(ix) => {
                let v = ix
                    .iter()
                    .map(|&i| field(i))
                    .collect::<Result<Vec<_>, _>>()?;
                let m = covariance_from_array(&[v[0], v[1], v[2], v[3], v[4], v[5]]);
                if m.cholesky().is_none() {
                    return Err(data_err(
                        path,
                        line,
                        "cov_xx",
                        "covariance is not positive definite",
                    ));
                }
                Some(m)
            }
        };
        let dirs = match &cols.dirs {
            None => None,
            Some(ix) => {
                let mut v = Vec::with_capacity(ix.len());
                for &i in ix {
                    let d = field(i)?;
                    if !(-1.0..=1.0).contains(&d) {
                        return Err(data_err(
                            path,
                            line,
                            &headers[i],
                            format!("{d} is not an approach direction (-1, 0 or +1)"),
                        ));
                    }
                    v.push(d);
                }
                Some(v)
            }
        };
        let tool = match cols.tool {
            None => 0,
            Some(i) => {
                let t = field(i)?;
                if t < 0.0 || t.fract() != 0.0 {
                    return Err(data_err(
                        path,
                        line,
                        "tool",
                        format!("{t} is not a tool number (0 the main tool, 1.. the branches')"),
                    ));
                }
                t as usize
            }
        };
        out.measurements.push(Measurement {
            q,
            position,
            orientation,
            weight,
            covariance,
            dirs,
            tool,
        });
    }
    if out.measurements.is_empty() {
        return Err(data_err(path, 2, "", "no data rows after the header"));
    }
    Ok(out)
}

/// Reads a dataset file.
pub fn read_dataset(path: &Path, expected_joints: Option<usize>) -> Result<Dataset, KinError> {
    let bytes = std::fs::read(path).map_err(|source| KinError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_dataset(&bytes, path, expected_joints)
}

/// Writes a dataset as CSV text (full f64 precision).
pub fn dataset_to_csv(data: &Dataset) -> String {
    let n = data.n_joints().unwrap_or(0);
    let has_quat = data.measurements.iter().all(|m| m.orientation.is_some()) && !data.is_empty();
    let has_cov = data.measurements.iter().all(|m| m.covariance.is_some()) && !data.is_empty();
    let has_weight = data.measurements.iter().any(|m| m.weight != 1.0);
    let has_dirs = data.has_dirs();
    let has_tool = data.measurements.iter().any(|m| m.tool != 0);
    let mut head: Vec<String> = (1..=n).map(|i| format!("q{i}")).collect();
    head.extend(["x", "y", "z"].map(String::from));
    if has_quat {
        head.extend(QUAT_COLUMNS.map(String::from));
    }
    if has_weight {
        head.push("weight".into());
    }
    if has_cov {
        head.extend(COV_COLUMNS.map(String::from));
    }
    if has_dirs {
        head.extend((1..=n).map(|i| format!("dir{i}")));
    }
    if has_tool {
        head.push("tool".into());
    }
    let mut s = head.join(",");
    s.push('\n');
    for m in &data.measurements {
        let mut f: Vec<String> = m.q.iter().map(|v| v.to_string()).collect();
        f.extend([m.position.x, m.position.y, m.position.z].map(|v| v.to_string()));
        if let (true, Some(o)) = (has_quat, m.orientation) {
            f.extend([o.w, o.i, o.j, o.k].map(|v| v.to_string()));
        }
        if has_weight {
            f.push(m.weight.to_string());
        }
        if let (true, Some(c)) = (has_cov, m.covariance) {
            f.extend(covariance_to_array(&c).map(|v| v.to_string()));
        }
        if let (true, Some(d)) = (has_dirs, &m.dirs) {
            f.extend(d.iter().map(|v| v.to_string()));
        }
        if has_tool {
            f.push(m.tool.to_string());
        }
        s.push_str(&f.join(","));
        s.push('\n');
    }
    s
}

/// Writes a dataset file.
pub fn write_dataset(path: &Path, data: &Dataset) -> Result<(), KinError> {
    std::fs::write(path, dataset_to_csv(data)).map_err(|source| KinError::Io {
        path: PathBuf::from(path),
        source,
    })
}

/// `[xx, xy, xz, yy, yz, zz]` of a symmetric matrix.
pub fn covariance_to_array(c: &Matrix3<f64>) -> [f64; 6] {
    [
        c[(0, 0)],
        c[(0, 1)],
        c[(0, 2)],
        c[(1, 1)],
        c[(1, 2)],
        c[(2, 2)],
    ]
}

/// The symmetric matrix of `[xx, xy, xz, yy, yz, zz]`.
pub fn covariance_from_array(a: &[f64; 6]) -> Matrix3<f64> {
    Matrix3::new(a[0], a[1], a[2], a[1], a[3], a[4], a[2], a[4], a[5])
}
