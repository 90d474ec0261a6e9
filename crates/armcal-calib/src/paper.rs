//! The seed's method, reproduced: plain gradient descent on the mean tool-point distance plus an L1
//! penalty on the corrections (seed eq. 4–5), all four DH parameters of every row free, in millimetres
//! and degrees, learning rate 0.1, λ = 0.05.

use armcal_kinematics::{Dataset, DhField, Kinematics, ParamId, ParamKind, Scratch};
use serde::{Deserialize, Serialize};

use crate::error::CalibError;
use crate::stats::distances_m;

/// The seed's learning rate.
pub const PAPER_LEARNING_RATE: f64 = 0.1;
/// The seed's L1 weight λ.
pub const PAPER_LAMBDA: f64 = 0.05;
/// Steps shown in the seed's Figure 4.
pub const PAPER_STEPS: usize = 200;

/// Settings of the seed's method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperOptions {
    /// Learning rate (per mm or degree).
    pub learning_rate: f64,
    /// L1 weight on the corrections (mm and degrees).
    pub lambda: f64,
    /// Number of gradient steps.
    pub steps: usize,
}

impl Default for PaperOptions {
    fn default() -> Self {
        PaperOptions {
            learning_rate: PAPER_LEARNING_RATE,
            lambda: PAPER_LAMBDA,
            steps: PAPER_STEPS,
        }
    }
}

/// Mean distances at one step (step 0 is the uncalibrated model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Step number.
    pub step: usize,
    /// Loss (mean distance in mm + λ·Σ|Δ|).
    pub loss: f64,
    /// Mean distance on the training set, mm.
    pub train_mean_mm: f64,
    /// Mean distance on the test set, mm (if a test set was given).
    pub test_mean_mm: Option<f64>,
}

/// Scale from SI to the seed's units (mm for lengths, degrees for angles).
fn unit_scale(id: &ParamId) -> f64 {
    match id.kind() {
        ParamKind::Length => 1000.0,
        ParamKind::Angle => 180.0 / std::f64::consts::PI,
        ParamKind::Scale => 1.0,
    }
}

fn mean_mm(k: &Kinematics, data: &Dataset) -> Result<f64, CalibError> {
    let d = distances_m(k, data)?;
    Ok(d.iter().sum::<f64>() / d.len().max(1) as f64 * 1000.0)
}

/// The parameters the seed's method frees: the four DH numbers of every row (indices into `k`'s parameters).
pub fn paper_free(k: &Kinematics) -> Vec<usize> {
    k.param_ids()
        .iter()
        .enumerate()
        .filter(|(_, id)| {
            matches!(
                id,
                ParamId::Dh {
                    field: DhField::A | DhField::D | DhField::Alpha | DhField::Theta,
                    ..
                }
            )
        })
        .map(|(i, _)| i)
        .collect()
}

/// Runs the seed's gradient descent from `k`'s parameters (updated in place); returns the curve.
pub fn gradient_descent(
    k: &mut Kinematics,
    train: &Dataset,
    test: Option<&Dataset>,
    opts: &PaperOptions,
) -> Result<Vec<CurvePoint>, CalibError> {
    if train.is_empty() {
        return Err(CalibError::NoMeasurements {
            set: "train".into(),
        });
    }
    let ids = k.param_ids().to_vec();
    let free = paper_free(k);
    let scale: Vec<f64> = free.iter().map(|&i| unit_scale(&ids[i])).collect();
    let nominal: Vec<f64> = k.params().to_vec();
    // Corrections Δ in mm / degrees.
    let mut delta: Vec<f64> = vec![0.0; free.len()];
    let np = k.n_params();
    let mut jac = vec![0.0; 3 * np];
    let mut scratch = Scratch::default();
    let n = train.len() as f64;
    let mut curve = Vec::with_capacity(opts.steps + 1);
    for step in 0..=opts.steps {
        let mut grad = vec![0.0; free.len()];
        let mut sum_mm = 0.0;
        for m in &train.measurements {
            let p =
                k.position_and_jacobian_of(&m.q, m.dirs(), m.tool, &mut scratch, &mut jac, None)?;
            let e_mm = (p - m.position) * 1000.0;
            let dist = e_mm.norm();
            sum_mm += dist;
            if dist > 0.0 {
                let u = e_mm / dist;
                for (g, (&fi, &sc)) in grad.iter_mut().zip(free.iter().zip(&scale)) {
                    // d dist_mm / d Δ (mm or deg) = uᵀ · (∂p_m/∂param · 1000) / scale
                    let d = u.x * jac[3 * fi] + u.y * jac[3 * fi + 1] + u.z * jac[3 * fi + 2];
                    *g += d * 1000.0 / sc / n;
                }
            }
        }
        let l1: f64 = delta.iter().map(|d: &f64| d.abs()).sum();
        let train_mean = sum_mm / n;
        let test_mean = match test {
            Some(t) => Some(mean_mm(k, t)?),
            None => None,
        };
        curve.push(CurvePoint {
            step,
            loss: train_mean + opts.lambda * l1,
            train_mean_mm: train_mean,
            test_mean_mm: test_mean,
        });
        if step == opts.steps {
            break;
        }
        for (d, g) in delta.iter_mut().zip(&grad) {
            let sub = if *d > 0.0 {
                1.0
            } else if *d < 0.0 {
                -1.0
            } else {
                0.0
            };
            *d -= opts.learning_rate * (g + opts.lambda * sub);
        }
        let mut full = nominal.clone();
        for ((&fi, &sc), &d) in free.iter().zip(&scale).zip(&delta) {
            full[fi] = nominal[fi] + d / sc;
        }
        k.set_params(&full)?;
    }
    Ok(curve)
}
