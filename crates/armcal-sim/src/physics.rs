//! Real-arm physics for the simulated arms: what a DH table cannot express, with magnitudes typical of
//! hobby servo arms — joints that give under gravity (servo gears and horns are soft), servo scale errors,
//! a servo non-linearity and backlash (each joint sits a little behind where it was sent, on the side it
//! came from). The true arm gets these terms in its model ([`armcal_kinematics::RowTerms`]), so the
//! simulated measurements, the rendered frames and the grasps all see them; the simulated measurements
//! and the rig follow the direction from which each joint approached its pose.

use armcal_kinematics::{Compliance, JointSampler, LumpedMasses, Model};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::measure::sym;

/// Joint states sampled to find each joint's largest gravity torque.
const TORQUE_SAMPLES: usize = 300;

/// The physics of the simulated arms (each number drawn per arm, uniformly).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Physics {
    /// The nominal lumped masses; each true mass is drawn around it.
    pub masses: LumpedMasses,
    /// Relative spread of each true mass around the nominal (±).
    pub mass_spread: f64,
    /// Spread of the payload's centre of mass around the tool point, metres (±, per axis).
    pub payload_offset_m: f64,
    /// The gravity deflection of the most loaded joint at its largest gravity torque within the limits,
    /// radians: each joint's compliance (one servo type, so about equally stiff) is drawn as this range
    /// over that torque, and less loaded joints sag less.
    pub sag_at_reach_rad: [f64; 2],
    /// Servo non-linearity: each `nl_sin`, `nl_cos` coefficient within ± this, radians.
    pub nonlinear_rad: f64,
    /// Backlash of each revolute joint, radians each way: drawn uniformly in this range (the joint
    /// lags behind its command by this much on the side it approached from).
    #[serde(default)]
    pub backlash_rad: [f64; 2],
}

impl Physics {
    /// Hobby servo arms: up to about 1° of sag at full reach (0.3–1.0° per joint at the most loaded
    /// joint's largest torque), masses ±30 % off
    /// the nominal lumped model, the payload's centre ±10 mm off the tool point, non-linearity ±0.2°,
    /// backlash 0.1–0.3° each way (0.2–0.6° of play).
    /// (Servo scale errors, ±1 %, are [`crate::Tolerances::gain`].)
    pub fn hobby_servo() -> Self {
        Physics {
            masses: LumpedMasses::default(),
            mass_spread: 0.3,
            payload_offset_m: 0.01,
            sag_at_reach_rad: [0.3f64.to_radians(), 1.0f64.to_radians()],
            nonlinear_rad: 0.2f64.to_radians(),
            backlash_rad: [0.1f64.to_radians(), 0.3f64.to_radians()],
        }
    }
}

/// Gives the true arm `truth` the physics `p`: lumped masses drawn around the nominal ones, a joint
/// compliance per revolute joint scaled to the drawn sag at its largest gravity torque, a servo
/// non-linearity and a backlash.
pub fn apply_physics(truth: &Model, p: &Physics, rng: &mut ChaCha8Rng) -> Result<Model, SimError> {
    let mut m = truth.with_lumped_masses(&p.masses);
    let last = m.rows.len().saturating_sub(1);
    for (i, row) in m.rows.iter_mut().enumerate() {
        if let Some(mass) = &mut row.terms.mass {
            mass.kg *= 1.0 + sym(rng, p.mass_spread);
            if i == last {
                for c in &mut mass.position {
                    *c += sym(rng, p.payload_offset_m);
                }
            }
        }
    }
    let sampler = JointSampler::new(&m);
    let states: Vec<Vec<f64>> = (0..TORQUE_SAMPLES).map(|_| sampler.sample(rng)).collect();
    let peak = m.gravity_torque_peaks(states.iter().map(Vec::as_slice))?;
    let rows = m.add_joint_compliance();
    let [lo, hi] = p.sag_at_reach_rad;
    let most = peak.iter().copied().fold(0.0, f64::max);
    for &r in &rows {
        let sag = if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        };
        let c = if most > 1e-9 { sag / most } else { 0.0 };
        m.rows[r].terms.compliance = Some(Compliance {
            joint: c,
            transversal: None,
        });
    }
    if p.nonlinear_rad > 0.0 {
        for r in m.add_servo_nonlinearity() {
            m.rows[r].terms.nonlinear =
                Some([sym(rng, p.nonlinear_rad), sym(rng, p.nonlinear_rad)]);
        }
    }
    let [lo, hi] = p.backlash_rad;
    if hi > 0.0 {
        for r in m.add_backlash() {
            let b = if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            };
            // θ += backlash·dir: the joint stays behind on the side it came from.
            m.rows[r].terms.backlash = Some(-b);
        }
    }
    Ok(m)
}
