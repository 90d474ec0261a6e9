//! Times armcal's whole frame processing (read + decode, exposure, spheres → G, board → W, M) on
//! the frames of a directory with the files `camera.yaml`, `board.toml`, `pattern.toml`, and writes
//! the median to `armcal_timing.json` there (for `tools/opencv/frame_timing.py`). Used on the frames
//! armcal-pipeline's `render_frames` example writes and on their JPEG copies: `cargo run --release -p armcal-vision --example file_timing -- <dir> jpg`

use std::path::PathBuf;
use std::time::Instant;

use armcal_vision::board::BoardSpec;
use armcal_vision::intrinsics::load_intrinsics;
use armcal_vision::measure::{FrameResult, process_frame_file};
use armcal_vision::pattern::PatternSpec;

/// Timed passes over the frames (the median per frame is reported).
const PASSES: usize = 5;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/frames".into()),
    );
    let ext = std::env::args().nth(2).unwrap_or_else(|| "png".into());
    let camera = load_intrinsics(&dir.join("camera.yaml"), None)?;
    let board = BoardSpec::load(&dir.join("board.toml"))?;
    let pattern = PatternSpec::load(&dir.join("pattern.toml"))?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some(ext.as_str()))
        .collect();
    files.sort();
    let (mut times, mut accepted) = (Vec::new(), 0);
    for pass in 0..PASSES {
        for f in &files {
            let t0 = Instant::now();
            let r = process_frame_file(f, &camera, &board, &pattern, None)?;
            times.push(t0.elapsed().as_secs_f64());
            if pass == 0 && matches!(r, FrameResult::Accepted(_)) {
                accepted += 1;
            }
        }
    }
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    std::fs::write(
        dir.join("armcal_timing.json"),
        format!(
            "{{\"median_frame_s\": {median}, \"frames\": {}, \"accepted\": {accepted}}}",
            files.len()
        ),
    )?;
    println!(
        "armcal: {} {ext} frames, {accepted} accepted; whole frame (read + decode + spheres + board + M) median {:.2} ms",
        files.len(),
        median * 1e3
    );
    Ok(())
}
