//! Writes one calibration problem (500 simulated Manus measurements, the free identifiable parameters,
//! the loss) as JSON for `tools/scipy_compare/compare.py`, and times armcal's LM on it.
//! `cargo run --release -p armcal-calib --example scipy_problem -- <out.json> [squared|huber]`

use std::time::Instant;

use armcal_calib::{CalibOptions, Loss, calibrate, lm, problem::Problem};
use armcal_kinematics::{Dataset, Kinematics, builtin};
use armcal_sim::{SimConfig, simulate_robot};
use serde_json::json;

/// Position σ for whitening, metres (1 mm), the same in both solvers.
const SIGMA_M: f64 = 1e-3;
/// Huber threshold in whitened units (3 σ).
const HUBER_K: f64 = 3.0;
/// Timed repetitions.
const REPEATS: usize = 50;

fn strip(d: &Dataset) -> Dataset {
    Dataset {
        measurements: d
            .measurements
            .iter()
            .map(|m| armcal_kinematics::Measurement {
                covariance: None,
                ..m.clone()
            })
            .collect(),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "problem.json".into());
    let loss_name = std::env::args().nth(2).unwrap_or_else(|| "squared".into());
    let loss = if loss_name == "huber" {
        Loss::Huber { k: HUBER_K }
    } else {
        Loss::Squared
    };
    let manus = builtin("manus")?;
    let r = simulate_robot(&manus, &SimConfig::default(), 0)?;
    let (train, test) = (strip(&r.train), strip(&r.test));
    // The free set: what armcal's identifiability keeps (Hayati β on parallel axes).
    let opts = CalibOptions {
        position_sigma_m: SIGMA_M,
        ..CalibOptions::default()
    };
    let cal = calibrate(&manus, &train, Some(&test), &opts)?;
    let free = cal
        .identifiability
        .as_ref()
        .map(|i| i.kept.clone())
        .unwrap_or_default();
    let mut start = manus.clone();
    start.add_hayati_beta_where_parallel(5f64.to_radians());
    let k0 = Kinematics::new(&start)?;
    let problem = Problem::new(&train, free.clone(), SIGMA_M, None, loss)?;
    let mut times = Vec::with_capacity(REPEATS);
    let mut k = k0.clone();
    let mut outcome = None;
    for _ in 0..REPEATS {
        k = k0.clone();
        let t0 = Instant::now();
        outcome = Some(lm::solve(&mut k, &problem, &lm::LmOptions::default())?);
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[REPEATS / 2];
    let truth_err: Vec<f64> = r
        .test_truth
        .measurements
        .iter()
        .map(|m| {
            Ok::<f64, armcal_kinematics::KinError>((k.tool_position(&m.q)? - m.position).norm())
        })
        .collect::<Result<_, _>>()?;
    let mean_truth_mm = truth_err.iter().sum::<f64>() / truth_err.len() as f64 * 1000.0;
    let ds = |d: &Dataset| -> serde_json::Value {
        json!(
            d.measurements
                .iter()
                .map(|m| json!({"q": m.q, "p": [m.position.x, m.position.y, m.position.z]}))
                .collect::<Vec<_>>()
        )
    };
    let o = outcome.ok_or("no solve")?;
    let doc = json!({
        "description": "manus arm 1 of the armcal simulator, 500 train / 500 test; residual = (FK(q) - p)/sigma",
        "motions": k0.motions(),
        "param_names": k0.param_ids().iter().map(|p| p.name()).collect::<Vec<_>>(),
        "params_start": k0.params(),
        "free": free,
        "sigma_m": SIGMA_M,
        "loss": loss_name,
        "huber_k_whitened": HUBER_K,
        "train": ds(&train),
        "test_truth": ds(&r.test_truth),
        "armcal": {
            "median_solve_s": median,
            "min_solve_s": times[0],
            "iterations": o.iterations,
            "termination": format!("{:?}", o.termination),
            "final_cost": o.final_cost,
            "params": k.params(),
            "test_vs_truth_mean_mm": mean_truth_mm,
        }
    });
    std::fs::write(&out, serde_json::to_string(&doc)?)?;
    println!(
        "armcal LM ({loss_name}): median {:.3} ms over {REPEATS} solves, {} iterations, {} free parameters, test vs truth {:.4} mm -> {out}",
        median * 1000.0,
        o.iterations,
        free.len(),
        mean_truth_mm
    );
    Ok(())
}
