//! One `lm` calibration of 500 simulated Manus measurements with the full default parameter set
//! (target ≤ 5 ms on one core), and the pieces of it.

use armcal_calib::{CalibOptions, Loss, LossKind, calibrate, default_free, lm, problem::Problem};
use armcal_kinematics::{Kinematics, builtin};
use armcal_sim::{SimConfig, simulate_robot};

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 30)]
fn lm_solve_500_manus(bencher: divan::Bencher) {
    let (Ok(manus), Ok(r)) = (
        builtin("manus"),
        builtin("manus")
            .map_err(|e| e.to_string())
            .and_then(|m| simulate_robot(&m, &SimConfig::default(), 0).map_err(|e| e.to_string())),
    ) else {
        return;
    };
    let mut model = manus.clone();
    model.add_hayati_beta_where_parallel(5f64.to_radians());
    let Ok(k0) = Kinematics::new(&model) else {
        return;
    };
    let free = default_free(&k0, false, false);
    let Ok(probe) = Problem::new(&r.train, free.clone(), 1e-3, None, Loss::Squared) else {
        return;
    };
    let Ok(n0) = probe.normal(&k0) else {
        return;
    };
    let ident = armcal_calib::identify::analyse(&k0, &free, &n0.jtj);
    let Ok(problem) = Problem::new(
        &r.train,
        ident.kept.clone(),
        1e-3,
        None,
        Loss::Huber { k: 3.0 },
    ) else {
        return;
    };
    bencher.bench_local(|| {
        let mut k = k0.clone();
        divan::black_box(
            lm::solve(&mut k, &problem, &lm::LmOptions::default())
                .map(|o| o.iterations)
                .ok(),
        )
    });
}

#[divan::bench(sample_count = 20)]
fn full_calibration_500_manus(bencher: divan::Bencher) {
    let Ok(manus) = builtin("manus") else { return };
    let Ok(r) = simulate_robot(&manus, &SimConfig::default(), 0) else {
        return;
    };
    let opts = CalibOptions {
        loss: LossKind::Huber,
        ..CalibOptions::default()
    };
    bencher.bench_local(|| {
        divan::black_box(
            calibrate(&manus, &r.train, Some(&r.test), &opts)
                .map(|c| c.solver.iterations)
                .ok(),
        )
    });
}

/// The default of `armcal calibrate`: terms beyond geometry chosen by 4-fold cross-validation (issue
/// target: under 100 ms on one core), on an arm with geometric errors only and on one with real-arm
/// physics (servo scale, gravity compliance, non-linearity).
#[divan::bench(args = ["geometric", "physics"], sample_count = 3)]
fn default_calibration_with_model_selection_500_manus(bencher: divan::Bencher, arms: &str) {
    let Ok(manus) = builtin("manus") else { return };
    let cfg = SimConfig {
        tolerances: if arms == "physics" {
            armcal_sim::Tolerances::seed_like_physics()
        } else {
            armcal_sim::Tolerances::seed_like()
        },
        ..SimConfig::default()
    };
    let Ok(r) = simulate_robot(&manus, &cfg, 20) else {
        return;
    };
    let sel = armcal_calib::SelectOptions::default();
    bencher.bench_local(|| {
        divan::black_box(
            armcal_calib::calibrate_selecting(
                &manus,
                &r.train,
                Some(&r.test),
                &CalibOptions::default(),
                &sel,
            )
            .map(|c| c.solver.iterations)
            .ok(),
        )
    });
}
