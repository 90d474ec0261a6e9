//! The bench of a rig file: the one description a user writes of a rig gives `plan`, the simulated
//! capture and the real capture the same camera placement, board placement and pattern mount. The rig
//! file's `bench` (a built-in bench's name, a bench file, or an inline `[bench]` table with a bench
//! file's keys) or else the arm's built-in bench ([`Bench::for_model`]), with its camera intrinsics,
//! board and pattern replaced by the rig's `[vision]` files — what the real capture measures with.

use std::path::Path;

use armcal_drivers::rig::{BenchEntry, RigFile};
use armcal_kinematics::Model;
use armcal_sim::Bench;
use armcal_sim::bench::BUILTIN_BENCHES;

use crate::error::PipelineError;
use crate::rig::VisionSetup;

/// The bench of the rig file at `path` for `model` (see the module docs).
pub fn bench_of_rig_file(path: &Path, model: &Model) -> Result<Bench, PipelineError> {
    let file = RigFile::load(path)?;
    let mut bench = match &file.bench {
        None => Bench::for_model(model),
        Some(BenchEntry::Named(name))
            if BUILTIN_BENCHES.contains(&name.to_ascii_lowercase().as_str()) =>
        {
            Bench::builtin(name)?
        }
        Some(BenchEntry::Named(file_name)) => {
            let dir = path.parent().unwrap_or_else(|| Path::new("."));
            Bench::load(&dir.join(file_name))?
        }
        Some(BenchEntry::Inline(table)) => {
            let text = toml::to_string(table).map_err(|e| PipelineError::InvalidInput {
                reason: format!("{}: [bench]: {e}", path.display()),
            })?;
            Bench::from_toml_str(&text, path)?
        }
    };
    // The webcam's requested size stands in for an intrinsics file without one (as the capture does).
    let size = (file.camera.width_px, file.camera.height_px);
    let vision = VisionSetup::load(&file.vision, Some(size))?;
    bench.camera = vision.camera;
    bench.board = vision.board;
    bench.pattern = vision.pattern;
    Ok(bench)
}
