//! Times each stage of armcal's frame processing on a directory written by the pipeline's
//! `render_frames` example (`frame*.png`, `camera.yaml`, `board.toml`, `pattern.toml`), and prints
//! the median per stage, so a slow stage is easy to find.
//! `cargo run --release -p armcal-vision --example stage_timing -- <dir>`

use std::path::PathBuf;
use std::time::Instant;

use armcal_vision::board::{BoardSpec, board_pose_from_corners, detect_corners};
use armcal_vision::intrinsics::load_intrinsics;
use armcal_vision::measure::{check_exposure, decode_frame, grayscale};
use armcal_vision::pattern::PatternSpec;
use armcal_vision::spheres::{detect_spheres, pattern_from_detections};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/frames".into()),
    );
    let camera = load_intrinsics(&dir.join("camera.yaml"), None)?;
    let board = BoardSpec::load(&dir.join("board.toml"))?;
    let pattern = PatternSpec::load(&dir.join("pattern.toml"))?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    files.sort();
    let names = [
        "read",
        "decode",
        "exposure",
        "spheres",
        "pattern pose",
        "grayscale",
        "board corners",
        "board pose",
    ];
    let mut t: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let (mut found_corners, mut found_boards) = (0usize, 0usize);
    for _ in 0..5 {
        for f in &files {
            let mut marks = [Instant::now(); 9];
            let bytes = std::fs::read(f)?;
            marks[1] = Instant::now();
            let Ok(image) = decode_frame(&bytes) else {
                continue;
            };
            marks[2] = Instant::now();
            let _ = check_exposure(&image);
            marks[3] = Instant::now();
            let det = detect_spheres(&image, &camera, &pattern);
            marks[4] = Instant::now();
            let _ = pattern_from_detections(&camera, &pattern, &det, None);
            marks[5] = Instant::now();
            let gray = grayscale(&image);
            marks[6] = Instant::now();
            if std::env::var_os("ROI").is_some() {
                print_region(&gray);
            }
            let corners = detect_corners(&board, &gray)?;
            marks[7] = Instant::now();
            if let Ok(c) = corners {
                found_corners += c.ids.len();
                if matches!(
                    board_pose_from_corners(&board, &camera, c),
                    armcal_vision::board::BoardDetection::Found(_)
                ) {
                    found_boards += 1;
                }
            }
            marks[8] = Instant::now();
            for k in 0..names.len() {
                t[k].push((marks[k + 1] - marks[k]).as_secs_f64());
            }
        }
    }
    let mut total = 0.0;
    for (name, v) in names.iter().zip(t) {
        let m = median(v);
        total += m;
        println!("{name:>14}: {:7.3} ms", m * 1e3);
    }
    println!("{:>14}: {:7.3} ms", "sum of medians", total * 1e3);
    let runs = 5 * files.len();
    println!(
        "{runs} frame runs: board pose in {found_boards}, {:.1} corners per frame",
        found_corners as f64 / runs.max(1) as f64
    );
    Ok(())
}

/// With `ROI` set: the board's contrast region found in each frame.
fn print_region(gray: &image::GrayImage) {
    println!("{:?}", armcal_vision::board::roi::board_region(gray));
}
