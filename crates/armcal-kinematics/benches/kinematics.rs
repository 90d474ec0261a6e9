//! FK + full parameter Jacobian for 500 joint states of `manus` (target ≤ 100 µs on one core).

use armcal_kinematics::{Kinematics, Scratch, builtin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
}

fn states(k: &Kinematics, n: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let limits = k.model().joint_limits();
    (0..n)
        .map(|_| {
            limits
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..=hi))
                .collect()
        })
        .collect()
}

#[divan::bench]
fn manus_500_fk_and_parameter_jacobian(bencher: divan::Bencher) {
    let Ok(model) = builtin("manus") else { return };
    let Ok(k) = Kinematics::new(&model) else {
        return;
    };
    let qs = states(&k, 500);
    let mut scratch = Scratch::default();
    let mut jac = vec![0.0; 3 * k.n_params()];
    bencher.bench_local(|| {
        let mut acc = 0.0;
        for q in &qs {
            if let Ok(p) = k.position_and_jacobian_into(q, &mut scratch, &mut jac, None) {
                acc += p.x + jac[7];
            }
        }
        divan::black_box(acc)
    });
}

#[divan::bench]
fn manus_500_fk_only(bencher: divan::Bencher) {
    let Ok(model) = builtin("manus") else { return };
    let Ok(k) = Kinematics::new(&model) else {
        return;
    };
    let qs = states(&k, 500);
    bencher.bench_local(|| {
        let mut acc = 0.0;
        for q in &qs {
            if let Ok(p) = k.tool_position(q) {
                acc += p.x;
            }
        }
        divan::black_box(acc)
    });
}
