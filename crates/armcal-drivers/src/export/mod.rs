//! Calibration exports to the robots' servo files: the Manus platform's manipulator description and
//! servo file ([`manus`]; its rows and their forward kinematics in [`manus_rows`]) and LeRobot's
//! SO-100/SO-101 calibration JSON ([`lerobot`]). They live with the drivers because they are written
//! in servo ticks: every tick ↔ radian step goes through [`crate::mapping::TickScale`]. URDF is in
//! `armcal_kinematics::urdf`, the armcal TOML model in `armcal_kinematics::model_file`.
//!
//! Both formats hold a calibrated robot *relative to* the servo calibration the joint values were
//! read with, so each export takes the nominal model, the calibrated model (same rows, same joints)
//! and the servo table in use. LeRobot's has a reader and an `apply_*` function that rebuilds the
//! calibrated [`Model`]; Manus's has readers that follow Manus's own and its forward kinematics
//! ([`manus::manus_fk`]), for round-trip tests and for loading.

pub mod lerobot;
pub mod lerobot_home;
pub mod manus;
pub mod manus_rows;

use armcal_kinematics::{DhRow, KinError, Model, Row, RowGeometry};

/// The rows of both models side by side, checked to have the same structure; the DH numbers of
/// both for DH rows, `None` for rigid rows.
pub(crate) type RowPair<'a> = (&'a Row, Option<(&'a DhRow, &'a DhRow)>);

/// See [`RowPair`].
pub(crate) fn paired_rows<'a>(
    operation: &str,
    nominal: &'a Model,
    calibrated: &'a Model,
) -> Result<Vec<RowPair<'a>>, KinError> {
    let bad = |reason: String| KinError::Unsupported {
        operation: operation.to_string(),
        reason,
    };
    nominal.validate()?;
    calibrated.validate()?;
    if let Some(what) = [nominal, calibrated]
        .iter()
        .find_map(|m| m.tree_structure())
    {
        return Err(bad(format!("a serial-chain format cannot hold {what}")));
    }
    if nominal.rows.len() != calibrated.rows.len() {
        return Err(bad(format!(
            "the nominal model has {} rows, the calibrated one {}",
            nominal.rows.len(),
            calibrated.rows.len()
        )));
    }
    let mut out = Vec::new();
    for (i, (n, c)) in nominal.rows.iter().zip(&calibrated.rows).enumerate() {
        let dh = match (&n.geometry, &c.geometry) {
            (RowGeometry::Dh(dn), RowGeometry::Dh(dc)) => Some((dn, dc)),
            (RowGeometry::Rigid(_), RowGeometry::Rigid(_)) => None,
            _ => return Err(bad(format!("row {}: a DH row against a rigid row", i + 1))),
        };
        let same_joint = match (&n.joint, &c.joint) {
            (None, None) => true,
            (Some(a), Some(b)) => a.kind == b.kind && a.name == b.name,
            _ => false,
        };
        let same_convention = dh.is_none_or(|(dn, dc)| dn.convention == dc.convention);
        if !same_convention || !same_joint {
            return Err(bad(format!(
                "row {}: the calibrated row differs in convention or joint from the nominal one",
                i + 1
            )));
        }
        out.push((n, dh));
    }
    Ok(out)
}

/// What an export (or applying one) cannot do, as the kinematics' `Unsupported` error.
pub(crate) fn unsupported(operation: &str, reason: String) -> crate::DriverError {
    KinError::Unsupported {
        operation: operation.to_string(),
        reason,
    }
    .into()
}

/// Shortest text that reads back as exactly `v` (never an exponent, so any YAML or JSON reader takes it).
pub(crate) fn num(v: f64) -> String {
    if v == 0.0 { "0".into() } else { format!("{v}") }
}
