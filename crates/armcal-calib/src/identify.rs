//! Identifiability: which free parameters the data can tell apart, found by a pivoted Cholesky
//! (equivalent to column-pivoted QR in the given priority order) of the column-normalised JᵀJ.
//! Redundant parameters are fixed at their current value and explained in plain words.

use armcal_kinematics::{Kinematics, ParamId};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A parameter whose normalised column lies within this distance of the span of the earlier ones
/// (a relative singular value of 1e-4) cannot be told apart from them by these poses.
pub const IDENTIFIABILITY_TOLERANCE: f64 = 1e-4;
/// A column this much weaker than the strongest does not move the tool in these poses.
const NO_EFFECT_RATIO: f64 = 1e-9;
/// Partners whose coefficient is at least this fraction of the largest are named in the explanation.
const PARTNER_FRACTION: f64 = 0.2;
/// Coefficients this close to ±1 are explained as a plain sum or difference.
const UNIT_COEFFICIENT_TOLERANCE: f64 = 0.02;

/// One parameter fixed because the data cannot identify it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Finding {
    /// The parameter that was fixed.
    pub fixed: String,
    /// The parameters it is confounded with, and the coefficients in physical units (`Δfixed ≈ Σ c·Δpartner`).
    pub partners: Vec<(String, f64)>,
    /// Its distance from the span of the kept parameters (0 = exactly redundant).
    pub residual: f64,
    /// A plain-words explanation.
    pub message: String,
}

/// The result of the identifiability analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identifiability {
    /// Indices (into the model's parameters) of the parameters kept free.
    pub kept: Vec<usize>,
    /// Parameters fixed, with reasons.
    pub findings: Vec<Finding>,
    /// Condition number of the kept, column-normalised JᵀJ (its square root, i.e. of J).
    pub condition_number: f64,
}

fn describe(id: &ParamId) -> String {
    id.name()
}

/// Analyses the candidate parameters (`candidates`, in priority order: earlier ones are kept) given JᵀJ over them.
pub fn analyse(k: &Kinematics, candidates: &[usize], jtj: &DMatrix<f64>) -> Identifiability {
    let n = candidates.len();
    let ids = k.param_ids();
    let norms: Vec<f64> = (0..n).map(|i| jtj[(i, i)].max(0.0).sqrt()).collect();
    let max_norm = norms.iter().copied().fold(0.0, f64::max);
    let mut kept_local: Vec<usize> = Vec::new();
    let mut findings = Vec::new();
    for c in 0..n {
        let name = describe(&ids[candidates[c]]);
        if norms[c] <= NO_EFFECT_RATIO * max_norm || norms[c] == 0.0 {
            findings.push(Finding {
                fixed: name.clone(),
                partners: vec![],
                residual: 0.0,
                message: format!(
                    "{name} does not move the tool in these measurements; kept at its current value"
                ),
            });
            continue;
        }
        if kept_local.is_empty() {
            kept_local.push(c);
            continue;
        }
        // Normalised Gram matrix of the kept set and the candidate's correlations with it.
        let m = kept_local.len();
        let g = DMatrix::from_fn(m, m, |a, b| {
            jtj[(kept_local[a], kept_local[b])] / (norms[kept_local[a]] * norms[kept_local[b]])
        });
        let gc = DVector::from_fn(m, |a, _| {
            jtj[(kept_local[a], c)] / (norms[kept_local[a]] * norms[c])
        });
        let Some(chol) = g.cholesky() else {
            kept_local.push(c);
            continue;
        };
        let coef = chol.solve(&gc);
        let residual2 = (1.0 - gc.dot(&coef)).max(0.0);
        let residual = residual2.sqrt();
        if residual >= IDENTIFIABILITY_TOLERANCE {
            kept_local.push(c);
            continue;
        }
        // Physical coefficients: Δcol_c ≈ Σ coef_a (norm_c / norm_a) col_a.
        let phys: Vec<(usize, f64)> = (0..m)
            .map(|a| (kept_local[a], coef[a] * norms[c] / norms[kept_local[a]]))
            .collect();
        let max_abs = coef.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let mut partners: Vec<(usize, f64, f64)> = phys
            .iter()
            .zip(coef.iter())
            .filter(|(_, cn)| cn.abs() >= PARTNER_FRACTION * max_abs)
            .map(|(&(a, p), &cn)| (a, p, cn.abs()))
            .collect();
        partners.sort_by(|x, y| y.2.total_cmp(&x.2));
        let partner_list: Vec<(String, f64)> = partners
            .iter()
            .map(|&(a, p, _)| (describe(&ids[candidates[a]]), p))
            .collect();
        let message = explain(
            &name,
            &partner_list,
            &ids[candidates[c]],
            &partners
                .iter()
                .map(|p| ids[candidates[p.0]])
                .collect::<Vec<_>>(),
        );
        findings.push(Finding {
            fixed: name,
            partners: partner_list,
            residual,
            message,
        });
    }
    let kept: Vec<usize> = kept_local.iter().map(|&c| candidates[c]).collect();
    let condition_number = condition(jtj, &kept_local, &norms);
    Identifiability {
        kept,
        findings,
        condition_number,
    }
}

fn explain(
    name: &str,
    partners: &[(String, f64)],
    id: &ParamId,
    partner_ids: &[ParamId],
) -> String {
    if partners.len() == 1 && id.kind() == partner_ids[0].kind() {
        let (p, c) = &partners[0];
        if (c.abs() - 1.0).abs() < UNIT_COEFFICIENT_TOLERANCE {
            let op = if *c > 0.0 { "+" } else { "-" };
            return format!(
                "{p} and {name} enter only as {p} {op} {name}; {name} kept at its current value"
            );
        }
    }
    // Coefficients are shown only between parameters of the same kind (otherwise they carry units).
    let list: Vec<String> = partners
        .iter()
        .zip(partner_ids)
        .map(|((p, c), pid)| {
            if pid.kind() == id.kind() {
                format!("{p} ({c:+.3})")
            } else {
                p.clone()
            }
        })
        .collect();
    format!(
        "{name} cannot be told apart from {} in these measurements; {name} kept at its current value",
        if list.is_empty() {
            "the other parameters".to_string()
        } else {
            list.join(", ")
        }
    )
}

fn condition(jtj: &DMatrix<f64>, kept: &[usize], norms: &[f64]) -> f64 {
    let m = kept.len();
    if m == 0 {
        return f64::INFINITY;
    }
    let g = DMatrix::from_fn(m, m, |a, b| {
        jtj[(kept[a], kept[b])] / (norms[kept[a]] * norms[kept[b]])
    });
    let eig = g.symmetric_eigenvalues();
    let max = eig.iter().copied().fold(0.0, f64::max);
    let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
    if min <= 0.0 {
        f64::INFINITY
    } else {
        (max / min).sqrt()
    }
}
