//! One 640×480 frame of the Manus bench: the board, the pattern and the arm, rendered with the bench's
//! settings (supersampled edges, defocus, noise).

use armcal_kinematics::{Kinematics, builtin};
use armcal_sim::Bench;

fn main() {
    divan::main();
}

#[divan::bench]
fn render_manus_bench_frame(bencher: divan::Bencher) {
    let bench = Bench::default();
    let (Ok(model), q) = (builtin("manus"), [0.2, 0.3, -0.4, 0.2, 0.1]) else {
        return;
    };
    let Ok(k) = Kinematics::new(&model) else {
        return;
    };
    bencher.bench_local(|| divan::black_box(bench.render(&k, &q, None, &[], 1).is_ok()));
}
