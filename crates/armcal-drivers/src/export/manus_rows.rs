//! The rows of a Manus manipulator description and their forward kinematics, as Manus computes it,
//! and the decomposition of any rigid transform into the fixed rows the format can hold.
//!
//! Manus (`manus-project/manus`, `src/manipulator.cpp` `parse_joint`, `src/planner.cpp`) builds a KDL
//! chain of standard DH frames `DH(a, α, d, θ) = Rz(θ)·Tz(d)·Tx(a)·Rx(α)`, one segment per row:
//! a `rotation` row is `Rz(q)·DH(a, α, d, 0)` (its θ is the joint value alone: the file has no θ
//! for it), a `translation` row `Tz(q)·DH(a, α, 0, θ)`, a `fixed` row `DH(a, α, d, θ)` and the
//! `gripper` row `Tz(grip)` (the planner treats it as a fixed row with `d = grip`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// One row of a Manus manipulator description, SI units (metres, radians) inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ManusRow {
    /// `type: rotation`: `dh: {alpha, d, a}`, limits and the safe position (rad).
    Rotation {
        /// Twist α (rad).
        alpha: f64,
        /// Offset d (m).
        d: f64,
        /// Length a (m).
        a: f64,
        /// Lowest joint value (rad).
        min: f64,
        /// Highest joint value (rad).
        max: f64,
        /// Rest position (rad).
        safe: f64,
    },
    /// `type: translation`: `dh: {theta, alpha, a}`, limits and the safe position (m).
    Translation {
        /// Angle θ (rad).
        theta: f64,
        /// Twist α (rad).
        alpha: f64,
        /// Length a (m).
        a: f64,
        /// Lowest joint value (m).
        min: f64,
        /// Highest joint value (m).
        max: f64,
        /// Rest position (m).
        safe: f64,
    },
    /// `type: fixed`: `dh: {theta, alpha, d, a}`.
    Fixed {
        /// Angle θ (rad).
        theta: f64,
        /// Twist α (rad).
        alpha: f64,
        /// Offset d (m).
        d: f64,
        /// Length a (m).
        a: f64,
    },
    /// `type: gripper`: `min`, `max` (the opening, 0…1) and `grip` (m along z).
    Gripper {
        /// Closed value.
        min: f64,
        /// Open value.
        max: f64,
        /// Distance along z from the last frame to the grip point (m).
        grip: f64,
    },
}

impl ManusRow {
    /// Whether Manus binds a motor to the row (every row but `fixed`, the gripper included).
    pub fn has_motor(&self) -> bool {
        !matches!(self, Self::Fixed { .. })
    }

    /// The row's transform at joint value `q` (ignored by fixed and gripper rows).
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        match *self {
            Self::Rotation { alpha, d, a, .. } => dh(a, alpha, d, q),
            Self::Translation {
                theta, alpha, a, ..
            } => dh(a, alpha, q, theta),
            Self::Fixed { theta, alpha, d, a } => dh(a, alpha, d, theta),
            Self::Gripper { grip, .. } => dh(0.0, 0.0, grip, 0.0),
        }
    }
}

/// KDL's `Frame::DH(a, alpha, d, theta)`: `Rz(θ)·Tz(d)·Tx(a)·Rx(α)`.
pub fn dh(a: f64, alpha: f64, d: f64, theta: f64) -> Isometry3<f64> {
    let (st, ct) = theta.sin_cos();
    Isometry3::from_parts(
        Translation3::new(a * ct, a * st, d),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    )
}

/// The frame at the end of `rows` with joint values `q` (one per row with a motor, in order; the
/// gripper's value is not used).
pub fn rows_fk(rows: &[ManusRow], q: &[f64]) -> Option<Isometry3<f64>> {
    let mut out = Isometry3::identity();
    let mut k = 0;
    for r in rows {
        let v = if r.has_motor() {
            k += 1;
            *q.get(k - 1)?
        } else {
            0.0
        };
        out *= r.transform(v);
    }
    Some(out)
}

/// Below this a length (m) or angle (rad) of a generated fixed row is zero: the row is dropped.
const NEGLIGIBLE: f64 = 1e-15;

/// Rows that realise `Rz(pending)·t` exactly, ending in a pure rotation about z returned as the new
/// pending angle (so that it can merge into the next fixed row).
pub fn fixed_rows_of(pending: f64, t: &Isometry3<f64>) -> (Vec<ManusRow>, f64) {
    let t = Isometry3::rotation(Vector3::z() * pending) * t;
    let p = t.translation.vector;
    let horizontal = p.x.hypot(p.y);
    let theta_a = if horizontal > NEGLIGIBLE {
        p.y.atan2(p.x)
    } else {
        0.0
    };
    // Trans(p)·Rz(θa) is the row (θa, d = pz, a = |pxy|, α = 0); the rotation left is ZXZ.
    let m = (UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -theta_a) * t.rotation)
        .to_rotation_matrix();
    let m = m.matrix();
    let sb = m[(0, 2)].hypot(m[(1, 2)]);
    let b = sb.atan2(m[(2, 2)]);
    let (a, c) = if sb > 1e-12 {
        (m[(0, 2)].atan2(-m[(1, 2)]), m[(2, 0)].atan2(m[(2, 1)]))
    } else if m[(2, 2)] > 0.0 {
        (0.0, m[(1, 0)].atan2(m[(0, 0)]))
    } else {
        (0.0, (-m[(1, 0)]).atan2(m[(0, 0)]))
    };
    let rows = vec![
        ManusRow::Fixed {
            theta: theta_a,
            alpha: 0.0,
            d: p.z,
            a: horizontal,
        },
        ManusRow::Fixed {
            theta: a,
            alpha: b,
            d: 0.0,
            a: 0.0,
        },
    ];
    (rows, c)
}

/// Adds `row` after `rows`, first merging the pending rotation about z into it when it is a fixed
/// row, else emitting it as a fixed row of its own.
pub fn push_row(rows: &mut Vec<ManusRow>, pending: &mut f64, row: ManusRow) {
    match row {
        ManusRow::Fixed { theta, alpha, d, a } => {
            rows.push(ManusRow::Fixed {
                theta: theta + std::mem::take(pending),
                alpha,
                d,
                a,
            });
        }
        other => {
            if pending.abs() > NEGLIGIBLE {
                rows.push(ManusRow::Fixed {
                    theta: std::mem::take(pending),
                    alpha: 0.0,
                    d: 0.0,
                    a: 0.0,
                });
            }
            *pending = 0.0;
            rows.push(other);
        }
    }
}

/// Drops identity fixed rows and merges a fixed row `Rz(θ₁)·Tz(d₁)` (no a, no α) into the fixed
/// row after it.
pub fn simplify(rows: Vec<ManusRow>) -> Vec<ManusRow> {
    let mut out: Vec<ManusRow> = Vec::with_capacity(rows.len());
    for r in rows {
        if let ManusRow::Fixed { theta, alpha, d, a } = r {
            if [theta, alpha, d, a].iter().all(|v| v.abs() <= NEGLIGIBLE) {
                continue;
            }
            if let Some(ManusRow::Fixed {
                theta: t0,
                alpha: al0,
                d: d0,
                a: a0,
            }) = out.last().copied()
                && al0.abs() <= NEGLIGIBLE
                && a0.abs() <= NEGLIGIBLE
            {
                out.pop();
                out.push(ManusRow::Fixed {
                    theta: t0 + theta,
                    alpha,
                    d: d0 + d,
                    a,
                });
                continue;
            }
        }
        out.push(r);
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn any_transform_becomes_fixed_rows_exactly() {
        let cases = [
            Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, -1.2, 2.0)),
            Isometry3::new(Vector3::new(0.0, 0.0, 0.05), Vector3::zeros()),
            Isometry3::new(
                Vector3::zeros(),
                Vector3::new(std::f64::consts::PI, 0.0, 0.0),
            ),
            Isometry3::new(Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.0, 3.0)),
            Isometry3::new(Vector3::new(0.0, 0.3, 0.0), Vector3::new(0.0, 1e-13, 0.0)),
        ];
        for (i, t) in cases.iter().enumerate() {
            for pending in [0.0, 0.7] {
                let (rows, last) = fixed_rows_of(pending, t);
                let mut rows = simplify(rows);
                rows.push(ManusRow::Fixed {
                    theta: last,
                    alpha: 0.0,
                    d: 0.0,
                    a: 0.0,
                });
                let got = rows_fk(&rows, &[]).unwrap();
                let want = Isometry3::rotation(Vector3::z() * pending) * t;
                let dp = (got.translation.vector - want.translation.vector).norm();
                let da = got.rotation.angle_to(&want.rotation);
                assert!(dp < 1e-15 && da < 1e-12, "case {i}: {dp} m, {da} rad");
            }
        }
    }
}
