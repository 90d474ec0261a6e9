//! Robust losses on the squared whitened norm of one residual block.

/// A robust loss ρ on the squared, whitened norm `s = ‖L·r‖²` of one residual block.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Loss {
    /// Plain least squares: ρ(s) = s.
    Squared,
    /// Huber with threshold `k` (whitened units): quadratic inside, linear outside.
    Huber {
        /// Threshold on ‖L·r‖.
        k: f64,
    },
    /// Cauchy (Lorentzian) with scale `k`: ρ(s) = k²·ln(1 + s/k²).
    Cauchy {
        /// Scale on ‖L·r‖.
        k: f64,
    },
}

impl Loss {
    /// ρ(s) and ρ'(s). The solver weighs a block's normal equations by ρ'(s) (iteratively reweighted
    /// least squares, without the second-order term of ρ).
    pub fn eval(&self, s: f64) -> (f64, f64) {
        match *self {
            Loss::Squared => (s, 1.0),
            Loss::Huber { k } => {
                let k2 = k * k;
                if s <= k2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * k * r - k2, k / r)
                }
            }
            Loss::Cauchy { k } => {
                let k2 = k * k;
                (k2 * (1.0 + s / k2).ln(), 1.0 / (1.0 + s / k2))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_central_differences() {
        for loss in [
            Loss::Squared,
            Loss::Huber { k: 1.5 },
            Loss::Cauchy { k: 0.7 },
        ] {
            for s in [0.01, 0.5, 2.0, 9.0, 40.0] {
                let h = 1e-6 * s;
                let numeric = (loss.eval(s + h).0 - loss.eval(s - h).0) / (2.0 * h);
                let (_, d) = loss.eval(s);
                assert!(
                    (numeric - d).abs() < 1e-6 * (1.0 + d.abs()),
                    "{loss:?} at {s}"
                );
            }
        }
    }

    #[test]
    fn huber_is_continuous_at_the_threshold() {
        let loss = Loss::Huber { k: 2.0 };
        let (below, _) = loss.eval(4.0 - 1e-12);
        let (above, _) = loss.eval(4.0 + 1e-12);
        assert!((below - above).abs() < 1e-9);
    }
}
