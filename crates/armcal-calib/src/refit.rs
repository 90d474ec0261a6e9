//! Refitting a chosen subset of a model's parameters, the others held: what a calibration becomes in a
//! format that can hold only some of them (LeRobot's homing offsets hold the joint zeros and nothing
//! else). [`fit_subset`] is plain least squares on the tool positions, solved by the calibration's LM
//! ([`crate::lm`]) with the subset as its mask; parameters of the subset that the data cannot tell apart
//! are held too ([`crate::identify`]), so a rank-deficient subset (link lengths with joint zeros) still
//! gives the best fit the subset can reach.

use armcal_kinematics::{Dataset, DhField, JointKind, Kinematics, Model, ParamId};
use serde::{Deserialize, Serialize};

use crate::error::CalibError;
use crate::identify::analyse;
use crate::lm::{LmOptions, Termination, solve};
use crate::problem::{Loss, Problem};
use crate::stats::{ErrorStats, evaluate};

/// Whitening σ of the refit's residuals (m): any positive value gives the same least-squares solution;
/// 1 mm keeps the solver's numbers near one.
const REFIT_SIGMA_M: f64 = 1e-3;

/// The kinds of parameters an export may or may not hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ParamGroup {
    /// θ of the revolute joint rows: the joint zeros (a servo's homing offset).
    JointZeros,
    /// Link lengths and offsets: DH a and d, the translations of rigid rows.
    Lengths,
    /// Twists and fixed angles: DH α, Hayati β, θ of rows without a joint, rigid rotations.
    Angles,
    /// `world_from_base`.
    Base,
    /// The tool point (or frame).
    Tool,
    /// Joint gains.
    Gains,
    /// Non-geometric terms (non-linearity, backlash, compliance, masses) and branch tools.
    Other,
}

impl ParamGroup {
    /// Every group, in the order reports list them.
    pub const ALL: [ParamGroup; 7] = [
        ParamGroup::JointZeros,
        ParamGroup::Lengths,
        ParamGroup::Angles,
        ParamGroup::Base,
        ParamGroup::Tool,
        ParamGroup::Gains,
        ParamGroup::Other,
    ];

    /// The group of a parameter of `model`.
    pub fn of(model: &Model, id: ParamId) -> ParamGroup {
        match id {
            ParamId::Dh {
                row,
                field: DhField::Theta,
            } => {
                let revolute = model
                    .row(row)
                    .and_then(|r| r.joint.as_ref())
                    .is_some_and(|j| j.kind == JointKind::Revolute);
                if revolute {
                    ParamGroup::JointZeros
                } else {
                    ParamGroup::Angles
                }
            }
            ParamId::Dh {
                field: DhField::A | DhField::D,
                ..
            } => ParamGroup::Lengths,
            ParamId::Dh { .. } => ParamGroup::Angles,
            ParamId::Rigid { field, .. } if field.is_angle() => ParamGroup::Angles,
            ParamId::Rigid { .. } => ParamGroup::Lengths,
            ParamId::Base(_) => ParamGroup::Base,
            ParamId::Tool(_) => ParamGroup::Tool,
            ParamId::Gain { .. } => ParamGroup::Gains,
            _ => ParamGroup::Other,
        }
    }

    /// What the group is, in words for a report.
    pub fn describe(self) -> &'static str {
        match self {
            ParamGroup::JointZeros => "joint zeros",
            ParamGroup::Lengths => "link lengths and offsets",
            ParamGroup::Angles => "link twists and fixed angles",
            ParamGroup::Base => "the base pose",
            ParamGroup::Tool => "the tool point",
            ParamGroup::Gains => "joint gains",
            ParamGroup::Other => "non-geometric terms",
        }
    }

    /// The parameters of `model` in this group.
    pub fn params(self, model: &Model) -> Vec<ParamId> {
        model
            .params()
            .into_iter()
            .filter(|&id| ParamGroup::of(model, id) == self)
            .collect()
    }
}

/// The result of [`fit_subset`].
#[derive(Debug, Clone)]
pub struct SubsetFit {
    /// The start model with the fitted values of the subset.
    pub model: Model,
    /// The parameters that were fitted (names), after dropping those the data cannot tell apart.
    pub fitted: Vec<String>,
    /// Parameters of the subset held at their start value because the data cannot tell them apart.
    pub held: Vec<String>,
    /// Why the solver stopped.
    pub termination: Termination,
    /// The distance of the fitted model to the data.
    pub error: ErrorStats,
}

/// Fits only the parameters `free` of `start` to the tool positions of `data` (plain least squares,
/// every other parameter held); an error names a parameter `start` does not have.
pub fn fit_subset(
    start: &Model,
    data: &Dataset,
    free: &[ParamId],
    opts: &LmOptions,
) -> Result<SubsetFit, CalibError> {
    if data.is_empty() {
        return Err(CalibError::NoMeasurements {
            set: "refit".into(),
        });
    }
    let mut k = Kinematics::new(start)?;
    let ids = k.param_ids().to_vec();
    let mut candidates = Vec::with_capacity(free.len());
    for id in free {
        let i = ids
            .iter()
            .position(|x| x == id)
            .ok_or_else(|| CalibError::InvalidOption {
                reason: format!("refit: the model has no parameter {}", id.name()),
            })?;
        if !candidates.contains(&i) {
            candidates.push(i);
        }
    }
    let mut kept = Vec::new();
    if !candidates.is_empty() {
        let probe = Problem::new(data, candidates.clone(), REFIT_SIGMA_M, None, Loss::Squared)?;
        kept = analyse(&k, &candidates, &probe.normal(&k)?.jtj).kept;
    }
    let held: Vec<String> = candidates
        .iter()
        .filter(|i| !kept.contains(i))
        .map(|&i| ids[i].name())
        .collect();
    let termination = if kept.is_empty() {
        Termination::MaxIterations
    } else {
        let problem = Problem::new(data, kept.clone(), REFIT_SIGMA_M, None, Loss::Squared)?;
        solve(&mut k, &problem, opts)?.termination
    };
    let error = evaluate(&k, data)?;
    Ok(SubsetFit {
        model: k.model().clone(),
        fitted: kept.iter().map(|&i| ids[i].name()).collect(),
        held,
        termination,
        error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use armcal_kinematics::{Measurement, RowGeometry, builtin};

    fn data_of(model: &Model, n: usize) -> Dataset {
        use rand::SeedableRng;
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let k = Kinematics::new(model).unwrap();
        let sampler = armcal_kinematics::JointSampler::new(model);
        let mut d = Dataset::default();
        for _ in 0..n {
            let q = sampler.sample(&mut rng);
            let p = k.tool_position(&q).unwrap();
            d.measurements.push(Measurement::position(q, p));
        }
        d
    }

    #[test]
    fn joint_zeros_alone_are_recovered_and_nothing_else_moves() {
        let nominal = builtin("so101").unwrap();
        let mut truth = nominal.clone();
        let offsets = [0.04, -0.05, 0.03, -0.06, 0.02];
        let mut j = 0;
        for row in &mut truth.rows {
            if let (Some(_), RowGeometry::Dh(dh)) = (&row.joint, &mut row.geometry) {
                dh.theta += offsets[j];
                j += 1;
            }
        }
        let free = ParamGroup::JointZeros.params(&nominal);
        assert_eq!(free.len(), 5);
        let fit = fit_subset(
            &nominal,
            &data_of(&truth, 200),
            &free,
            &LmOptions::default(),
        )
        .unwrap();
        assert!(fit.error.max_mm < 1e-6, "{:?}", fit.error);
        for id in nominal.params() {
            let (a, b) = (truth.get(id).unwrap(), fit.model.get(id).unwrap());
            assert!((a - b).abs() < 1e-6, "{}: {a} vs {b}", id.name());
        }
    }

    #[test]
    fn a_tool_error_stays_in_the_residual_of_a_joint_zero_fit() {
        let nominal = builtin("so101").unwrap();
        let mut truth = nominal.clone();
        truth.tool = armcal_kinematics::Tool::Point([-0.0079, 0.01, -0.0981274]);
        let data = data_of(&truth, 200);
        let free = ParamGroup::JointZeros.params(&nominal);
        let fit = fit_subset(&nominal, &data, &free, &LmOptions::default()).unwrap();
        assert!(fit.error.mean_mm > 1.0, "{:?}", fit.error);
        let mut with_tool = free.clone();
        with_tool.extend(ParamGroup::Tool.params(&nominal));
        let fit = fit_subset(&nominal, &data, &with_tool, &LmOptions::default()).unwrap();
        assert!(fit.error.max_mm < 1e-6, "{:?}", fit.error);
    }
}
