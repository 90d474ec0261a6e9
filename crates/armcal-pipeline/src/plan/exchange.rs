//! Step 3b of the plan: the I-optimal greedy choice refined by exchanges (Fedorov). Greedy selection
//! keeps its first, D-optimal warm-up poses, which sit at the edges of the workspace; the error against
//! the truth is the mean position variance over the workspace, so each chosen pose is in turn swapped
//! for the candidate that lowers `trace(Q·C)` most (`Q`: mean `BᵀB` over the candidates, `C = M⁻¹`),
//! until a pass swaps nothing or [`EXCHANGE_PASSES`] have run.

use nalgebra::DMatrix;

/// Most exchange passes over the plan: the second pass swaps a few poses, the third hardly any.
pub(super) const EXCHANGE_PASSES: usize = 3;
/// A swap must lower `trace(Q·C)` by at least this fraction of the current one (no cycling on round-off).
const MIN_EXCHANGE_GAIN: f64 = 1e-9;

/// Reduction of `trace(Q·C)` when the whitened 3 × F block `a` is added to the information whose
/// inverse is `m_inv`, with `r = m_inv·Q·m_inv` (Woodbury).
pub(super) fn i_score(a: &DMatrix<f64>, m_inv: &DMatrix<f64>, r: &DMatrix<f64>) -> f64 {
    let g = a * m_inv * a.transpose() + DMatrix::<f64>::identity(a.nrows(), a.nrows());
    match g.try_inverse() {
        Some(g_inv) => (g_inv * (a * r * a.transpose())).trace(),
        None => f64::NEG_INFINITY,
    }
}

/// Swaps chosen poses (`chosen`, flagged in `taken`) for better candidates of `a_n` while `trace(Q·C)`
/// falls; `m` is the information of `chosen` and is kept up to date. Returns the swaps made.
pub(super) fn exchange(
    a_n: &[DMatrix<f64>],
    q_mat: &DMatrix<f64>,
    chosen: &mut [usize],
    taken: &mut [bool],
    m: &mut DMatrix<f64>,
) -> usize {
    let mut swaps = 0;
    for _ in 0..EXCHANGE_PASSES {
        let mut swapped = false;
        for k in 0..chosen.len() {
            let old = chosen[k];
            let m_minus = &*m - a_n[old].transpose() * &a_n[old];
            let Some(ch) = m_minus.clone().cholesky() else {
                continue;
            };
            let m_inv = ch.inverse();
            let r = &m_inv * q_mat * &m_inv;
            let base = (q_mat * &m_inv).trace();
            let old_score = i_score(&a_n[old], &m_inv, &r);
            let mut best = (old, old_score);
            for (i, a) in a_n.iter().enumerate() {
                if taken[i] {
                    continue;
                }
                let s = i_score(a, &m_inv, &r);
                if s > best.1 {
                    best = (i, s);
                }
            }
            let (new, score) = best;
            if new != old && score - old_score > MIN_EXCHANGE_GAIN * (base - old_score).abs() {
                taken[old] = false;
                taken[new] = true;
                chosen[k] = new;
                *m = m_minus + a_n[new].transpose() * &a_n[new];
                swaps += 1;
                swapped = true;
            }
        }
        if !swapped {
            break;
        }
    }
    swaps
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::super::{
        Criterion, PlanConfig, candidates, plan_poses, predicted_mean_position_std_mm,
    };
    use armcal_kinematics::Kinematics;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Candidates of the test plan (few, so that it runs quickly unoptimised).
    const CANDIDATES: usize = 400;
    /// Poses in the plan and in each random draw.
    const POSES: usize = 30;
    /// Random draws of `POSES` candidates the plan is compared with.
    const RANDOM_DRAWS: u64 = 8;
    /// The I-optimal plan's predicted mean position std must be at least this factor below the mean over
    /// the random draws from the same candidates: the D-optimal plan (the default) reaches 1.24, the
    /// I-optimal one refined by exchanges 1.29 (seeded, so the figures are exact).
    const MIN_PREDICTED_MARGIN: f64 = 1.27;
    /// The D-optimal plan's margin must stay at least this.
    const MIN_D_OPTIMAL_MARGIN: f64 = 1.2;

    #[test]
    fn plan_beats_random_poses_of_its_workspace_by_a_predicted_margin() {
        let nominal = armcal_kinematics::builtin("manus").unwrap();
        let mut cfg = PlanConfig::for_bench(&armcal_sim::Bench::default());
        cfg.n_candidates = CANDIDATES;
        cfg.max_poses = POSES;
        cfg.min_poses = POSES;
        cfg.min_relative_gain = 0.0;
        let pool = candidates(&Kinematics::new(&nominal).unwrap(), &cfg).unwrap();
        let mut random = 0.0;
        for seed in 0..RANDOM_DRAWS {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let draw: Vec<Vec<f64>> = rand::seq::index::sample(&mut rng, pool.len(), POSES)
                .into_iter()
                .map(|i| pool[i].clone())
                .collect();
            random += predicted_mean_position_std_mm(&nominal, &cfg, &draw).unwrap();
        }
        random /= RANDOM_DRAWS as f64;
        let margin_of = |criterion: Criterion| {
            let mut c = cfg.clone();
            c.criterion = criterion;
            let plan = plan_poses(&nominal, &c).unwrap();
            assert_eq!(plan.poses.len(), POSES);
            let planned = predicted_mean_position_std_mm(&nominal, &c, &plan.poses).unwrap();
            println!("{criterion:?}: planned {planned:.3} mm, random {random:.3} mm predicted");
            random / planned
        };
        let d_optimal = margin_of(Criterion::DOptimal);
        let i_optimal = margin_of(Criterion::IOptimal);
        println!(
            "predicted margin random/planned: D-optimal {d_optimal:.3}, I-optimal {i_optimal:.3}"
        );
        assert!(
            i_optimal >= MIN_PREDICTED_MARGIN,
            "I-optimal plan only {i_optimal:.3}× better than random (D-optimal {d_optimal:.3}×)"
        );
        assert!(
            d_optimal >= MIN_D_OPTIMAL_MARGIN,
            "D-optimal plan only {d_optimal:.3}×"
        );
    }
}
