//! Random joint states within a model's joint limits, for every stage that needs them (the
//! simulator's datasets, the planner's candidates, the structural identifiability analysis).
//! The caller owns the random generator, so each keeps its own seeded stream.

use rand::Rng;

use crate::model::Model;

/// Draws joint states uniformly within each joint's limits, less a margin.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSampler {
    ranges: Vec<(f64, f64)>,
}

impl JointSampler {
    /// Uniform within the model's joint limits.
    pub fn new(model: &Model) -> Self {
        Self::with_margin(model, 0.0)
    }

    /// Uniform within the model's joint limits less `margin_rad` at both ends.
    pub fn with_margin(model: &Model, margin_rad: f64) -> Self {
        Self {
            ranges: model
                .joint_limits()
                .into_iter()
                .map(|(lo, hi)| (lo + margin_rad, hi - margin_rad))
                .collect(),
        }
    }

    /// The number of joints.
    pub fn n_joints(&self) -> usize {
        self.ranges.len()
    }

    /// One joint state; a joint whose range is empty (fixed, or narrower than the margins) sits at
    /// the middle of its range.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.ranges
            .iter()
            .map(|&(a, b)| {
                if b > a {
                    rng.random_range(a..=b)
                } else {
                    0.5 * (a + b)
                }
            })
            .collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn samples_stay_inside_the_limits_less_the_margin() {
        let model = crate::builtin("manus").unwrap();
        let margin = 0.1;
        let s = JointSampler::with_margin(&model, margin);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let q = s.sample(&mut rng);
            assert_eq!(q.len(), model.n_joints());
            for (v, (lo, hi)) in q.iter().zip(model.joint_limits()) {
                assert!(
                    *v >= lo + margin && *v <= hi - margin,
                    "{v} in [{lo}, {hi}]"
                );
            }
        }
        // A margin wider than a joint's range puts the joint in the middle.
        let wide = JointSampler::with_margin(&model, 10.0).sample(&mut rng);
        for (v, (lo, hi)) in wide.iter().zip(model.joint_limits()) {
            assert!((v - 0.5 * (lo + hi)).abs() < 1e-12);
        }
    }
}
