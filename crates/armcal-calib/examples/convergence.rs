//! 1000 random starts (nominal perturbed by up to ±10 mm / ±5°): how many reach the noise floor?
//! `cargo run --release -p armcal-calib --example convergence [-- N]`

use armcal_calib::{CalibOptions, calibrate, convergence::perturbed_start, evaluate};
use armcal_kinematics::{Kinematics, builtin};
use armcal_sim::{SimConfig, simulate_robot};
use rand::SeedableRng;

/// Reaching the floor: test mean within 5 % of the true model's.
const FLOOR_FRACTION: f64 = 0.05;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(1000);
    let manus = builtin("manus")?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2024);
    let mut ok = 0;
    let t0 = std::time::Instant::now();
    for i in 0..n {
        let r = simulate_robot(&manus, &SimConfig::default(), (i % 4) as u64)?;
        let floor = evaluate(&Kinematics::new(&r.truth)?, &r.test)?.mean_mm;
        let start = perturbed_start(&manus, 0.010, 5f64.to_radians(), &mut rng)?;
        let cal = calibrate(&start, &r.train, Some(&r.test), &CalibOptions::default())?;
        let after = cal.test.map(|t| t.after.mean_mm).unwrap_or(f64::INFINITY);
        if after <= floor * (1.0 + FLOOR_FRACTION) {
            ok += 1;
        } else {
            println!(
                "start {i}: test {after:.3} mm vs floor {floor:.3} mm ({:?})",
                cal.solver.termination
            );
        }
    }
    println!(
        "{ok}/{n} random starts ({:.1} %) reached the noise floor (within {:.0} %), {:.1} s",
        100.0 * ok as f64 / n as f64,
        FLOOR_FRACTION * 100.0,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
