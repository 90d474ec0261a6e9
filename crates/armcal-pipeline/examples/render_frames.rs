//! Renders frames of the simulated bench (board + sphere pattern + arm) where the arm is visible, and writes
//! them as PNG with the camera, board and pattern files, for armcal's `file_timing` example (armcal-vision)
//! and `tools/opencv/frame_timing.py` to time on the same files.
//! `cargo run --release -p armcal-pipeline --example render_frames -- <dir> [n]` (or `bash tools/opencv/frame_timing.sh`)

use std::path::PathBuf;

use armcal_kinematics::{Kinematics, builtin};
use armcal_sim::Bench;
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/frames".into()),
    );
    let n: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(20);
    std::fs::create_dir_all(&dir)?;
    let bench = Bench::default();
    let nominal = builtin("manus")?;
    let k = Kinematics::new(&nominal)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let sampler = armcal_kinematics::JointSampler::new(&nominal);
    let mut files = Vec::new();
    while files.len() < n {
        let q = sampler.sample(&mut rng);
        if !bench.predicted_visible(&k, &q)? {
            continue;
        }
        let path = dir.join(format!("frame{:03}.png", files.len()));
        bench
            .render(&k, &q, None, &[], files.len() as u64)?
            .image
            .save(&path)?;
        files.push(path);
    }
    armcal_pipeline::atomic::write_bench_setup(&bench, &dir)?;
    println!("wrote {n} frames and the setup files to {}", dir.display());
    Ok(())
}
