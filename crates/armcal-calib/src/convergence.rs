//! Helpers for convergence studies: random starting models around a nominal one.

use armcal_kinematics::{Model, ParamKind};
use rand::Rng;

use crate::error::CalibError;

/// The nominal model with every length perturbed uniformly by up to ±`length_m` and every angle by
/// up to ±`angle_rad` (gains, base and tool untouched): a start for the solver.
pub fn perturbed_start<R: Rng>(
    nominal: &Model,
    length_m: f64,
    angle_rad: f64,
    rng: &mut R,
) -> Result<Model, CalibError> {
    let mut m = nominal.clone();
    for id in nominal.params() {
        if matches!(
            id,
            armcal_kinematics::ParamId::Base(_) | armcal_kinematics::ParamId::Tool(_)
        ) {
            continue;
        }
        let v = nominal.get(id).unwrap_or(0.0);
        let d = match id.kind() {
            ParamKind::Length => rng.random_range(-length_m..=length_m),
            ParamKind::Angle => rng.random_range(-angle_rad..=angle_rad),
            ParamKind::Scale => 0.0,
        };
        m.set(id, v + d)?;
    }
    Ok(m)
}
