//! Gaussian priors of the calibration: on the robot's own numbers (manufacturing tolerances), never on
//! the frames of the set-up.

use armcal_kinematics::{ParamId, ParamKind};
use serde::{Deserialize, Serialize};

/// Gaussian priors on the robot's own corrections (manufacturing tolerances), one σ per kind, centred
/// on the starting model.
///
/// A prior means something only where the robot has a tolerance, so [`Priors::sigma`] gives one to:
/// - the numbers of DH rows (a, d, α, θ, Hayati β) and of rigid rows: `length_m` or `angle_rad`;
/// - the joint gains: `gain`;
/// - the servo non-linearity and backlash terms, which are joint-angle errors in radians: `angle_rad`.
///
/// The base pose (`base.*`, the world frame the table board defines), the tool point or frame (`tool.*`,
/// where the pattern sits on the flange) and the branches' tools (`branchN.tool.*`) are frames of the
/// set-up, unknown before the calibration, not tolerances of the robot: they stay free without a prior,
/// since one would pull them toward their nominal and bias the fit. Compliances (rad/(N·m)) have no σ
/// here and get none; point masses are never free. With priors, the identifiability analysis also
/// keeps a frame parameter in preference to a robot parameter it is confounded with (base.yaw before
/// row1.theta), so a frame offset is taken up by the frame rather than by a robot number under its prior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Priors {
    /// σ of length corrections, metres.
    pub length_m: f64,
    /// σ of angle corrections, radians.
    pub angle_rad: f64,
    /// σ of gain corrections.
    pub gain: f64,
}

impl Priors {
    /// The σ of the prior on `id` (in its SI unit), or `None` for a parameter that gets no prior:
    /// the base, tool and branch-tool frames, compliances and point masses (see [`Priors`]).
    pub fn sigma(&self, id: &ParamId) -> Option<f64> {
        let by_kind = || match id.kind() {
            ParamKind::Length => self.length_m,
            ParamKind::Angle => self.angle_rad,
            ParamKind::Scale => self.gain,
        };
        match id {
            ParamId::Dh { .. } | ParamId::Rigid { .. } | ParamId::Gain { .. } => Some(by_kind()),
            ParamId::Nonlinear { .. } | ParamId::Backlash { .. } => Some(self.angle_rad),
            ParamId::Base(_)
            | ParamId::Tool(_)
            | ParamId::BranchTool { .. }
            | ParamId::Compliance { .. }
            | ParamId::Mass { .. } => None,
        }
    }
}

/// Whether `id` is a number of a set-up frame (base, tool, a branch's tool) rather than of the robot.
pub(crate) fn is_frame(id: &ParamId) -> bool {
    matches!(
        id,
        ParamId::Base(_) | ParamId::Tool(_) | ParamId::BranchTool { .. }
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use armcal_kinematics::{ComplianceAxis, DhField, MassField, NonlinearTerm, PoseField};

    const PRIORS: Priors = Priors {
        length_m: 0.002,
        angle_rad: 0.01,
        gain: 0.03,
    };

    #[test]
    fn robot_numbers_get_the_sigma_of_their_kind() {
        let dh = |field| ParamId::Dh { row: 1, field };
        assert_eq!(PRIORS.sigma(&dh(DhField::A)), Some(0.002));
        assert_eq!(PRIORS.sigma(&dh(DhField::D)), Some(0.002));
        assert_eq!(PRIORS.sigma(&dh(DhField::Alpha)), Some(0.01));
        assert_eq!(PRIORS.sigma(&dh(DhField::Theta)), Some(0.01));
        assert_eq!(PRIORS.sigma(&dh(DhField::Beta)), Some(0.01));
        let rigid = |field| ParamId::Rigid { row: 0, field };
        assert_eq!(PRIORS.sigma(&rigid(PoseField::Z)), Some(0.002));
        assert_eq!(PRIORS.sigma(&rigid(PoseField::Yaw)), Some(0.01));
        assert_eq!(PRIORS.sigma(&ParamId::Gain { row: 2 }), Some(0.03));
        let nl = ParamId::Nonlinear {
            row: 0,
            term: NonlinearTerm::Sin,
        };
        assert_eq!(PRIORS.sigma(&nl), Some(0.01));
        assert_eq!(PRIORS.sigma(&ParamId::Backlash { row: 0 }), Some(0.01));
    }

    #[test]
    fn frames_compliances_and_masses_get_no_prior() {
        for f in PoseField::ALL {
            assert_eq!(PRIORS.sigma(&ParamId::Base(f)), None, "{f:?}");
            assert_eq!(PRIORS.sigma(&ParamId::Tool(f)), None, "{f:?}");
            let bt = ParamId::BranchTool {
                branch: 0,
                field: f,
            };
            assert_eq!(PRIORS.sigma(&bt), None, "{f:?}");
            assert!(is_frame(&ParamId::Base(f)) && is_frame(&bt));
        }
        let c = ParamId::Compliance {
            row: 1,
            axis: ComplianceAxis::Joint,
        };
        assert_eq!(PRIORS.sigma(&c), None);
        let m = ParamId::Mass {
            row: 1,
            field: MassField::Kg,
        };
        assert_eq!(PRIORS.sigma(&m), None);
        assert!(!is_frame(&ParamId::Gain { row: 0 }));
    }
}
