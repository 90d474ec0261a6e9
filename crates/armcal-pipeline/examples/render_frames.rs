//! Renders frames of the simulated bench (board + sphere pattern + arm), writes them as PNG with the camera
//! and board, and times armcal's whole frame processing (decode, exposure check, board → W, spheres → G,
//! M = W⁻¹·G) on them, for `tools/opencv/frame_timing.py` to compare with OpenCV on the same files.
//! `cargo run --release -p armcal-pipeline --example frame_timing -- <dir> [n]` (or `bash tools/opencv/frame_timing.sh`)

use std::path::PathBuf;
use std::time::Instant;

use armcal_kinematics::{Kinematics, builtin};
use armcal_sim::Bench;
use armcal_vision::measure::{FrameResult, process_frame_file};
use rand::SeedableRng;

/// Timed passes over the frames (the median per frame is reported).
const PASSES: usize = 5;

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
            .render(&k, &q, &[], files.len() as u64)?
            .image
            .save(&path)?;
        files.push(path);
    }
    bench.write_setup_files(&dir)?;
    let mut per_frame = Vec::new();
    let mut accepted = 0;
    for pass in 0..PASSES {
        for f in &files {
            let t0 = Instant::now();
            let r = process_frame_file(f, &bench.camera, &bench.board, &bench.pattern, None)?;
            per_frame.push(t0.elapsed().as_secs_f64());
            if pass == 0 && matches!(r, FrameResult::Accepted(_)) {
                accepted += 1;
            }
        }
    }
    per_frame.sort_by(f64::total_cmp);
    let median = per_frame[per_frame.len() / 2];
    std::fs::write(
        dir.join("armcal_timing.json"),
        format!("{{\"median_frame_s\": {median}, \"frames\": {n}, \"accepted\": {accepted}}}"),
    )?;
    println!(
        "armcal: {n} frames, {accepted} accepted; whole frame (PNG decode + board + spheres + M) median {:.2} ms",
        median * 1e3
    );
    Ok(())
}
