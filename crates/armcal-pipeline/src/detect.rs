//! The `detect` stage: frames → the vision stage's verdict on each, kept as one JSON line per frame
//! (`detections.jsonl`). A record holds the vision result itself ([`FrameMeasurement`] or
//! [`Rejection`]), so whatever the vision stage reports is written and read back by the same types.

use std::path::{Path, PathBuf};

use armcal_vision::measure::{
    FrameMeasurement, FrameResult, Rejection, process_frame_with_chroma, read_frame_with_chroma,
};
use armcal_vision::overlay::draw_overlay;
use serde::{Deserialize, Serialize};

use crate::error::{PipelineError, io_err};
use crate::rig::VisionSetup;

/// The vision stage's verdict on one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Verdict {
    /// Measured.
    Accepted {
        /// W, G, `M = W⁻¹·G`, the tool point and their covariances, the observations behind them.
        measurement: Box<FrameMeasurement>,
    },
    /// Not measured.
    Rejected {
        /// Why.
        reason: Rejection,
    },
}

impl From<FrameResult> for Verdict {
    fn from(r: FrameResult) -> Self {
        match r {
            FrameResult::Accepted(measurement) => Verdict::Accepted { measurement },
            FrameResult::Rejected(reason) => Verdict::Rejected { reason },
        }
    }
}

/// One line of `detections.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionRecord {
    /// The frame's file.
    pub file: PathBuf,
    /// What the vision stage made of it.
    #[serde(flatten)]
    pub verdict: Verdict,
}

impl DetectionRecord {
    /// Whether the frame was measured.
    pub fn accepted(&self) -> bool {
        matches!(self.verdict, Verdict::Accepted { .. })
    }
}

/// The image files of `inputs`: files as given, folders by their PNG/JPEG files in name order.
pub fn image_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, PipelineError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(io_err(p))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    let ext = f
                        .extension()
                        .and_then(|e| e.to_str())
                        .map(str::to_ascii_lowercase);
                    matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg"))
                })
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    if out.is_empty() {
        let given: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
        return Err(PipelineError::InvalidInput {
            reason: format!("no PNG or JPEG images in {}", given.join(", ")),
        });
    }
    Ok(out)
}

/// Runs the vision stage on every frame of `files` and writes one record a line to `out`; with
/// `overlay`, also draws what was found on each frame as `<overlay>/<name>.overlay.png`. `each` is
/// told every record as it is made. A file that is no readable image, or a frame of another size
/// than the intrinsics, is an error naming the file; `out` is written atomically once every frame
/// is done, so a failed run leaves an earlier `out` as it was.
pub fn detect_files(
    vision: &VisionSetup,
    files: &[PathBuf],
    out: &Path,
    overlay: Option<&Path>,
    each: &mut dyn FnMut(&DetectionRecord),
) -> Result<Vec<DetectionRecord>, PipelineError> {
    let mut text = String::new();
    if let Some(dir) = overlay {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let mut records = Vec::with_capacity(files.len());
    for f in files {
        let (frame, chroma) = match read_frame_with_chroma(f)? {
            // A file given as a frame that is no image is a bad input, not a rejected frame.
            Err(rejection) => {
                return Err(PipelineError::InvalidInput {
                    reason: format!("{}: not a readable image: {rejection:?}", f.display()),
                });
            }
            Ok((image, _))
                if image.dimensions() != (vision.camera.width_px, vision.camera.height_px) =>
            {
                return Err(PipelineError::InvalidInput {
                    reason: format!(
                        "{}: the frame is {}x{} px but the camera intrinsics are for {}x{} px images",
                        f.display(),
                        image.width(),
                        image.height(),
                        vision.camera.width_px,
                        vision.camera.height_px
                    ),
                });
            }
            Ok(decoded) => decoded,
        };
        // No nominal prediction of the pattern pose is known here: the correspondence must be unique by itself.
        let image = &frame;
        let result = process_frame_with_chroma(
            image,
            chroma,
            &vision.camera,
            &vision.board,
            &vision.pattern,
            None,
        )?;
        if let Some(dir) = overlay {
            let stem = f
                .file_stem()
                .map_or_else(|| "frame".into(), |s| s.to_string_lossy());
            let path = dir.join(format!("{stem}.overlay.png"));
            let drawn = draw_overlay(
                image,
                &vision.camera,
                &vision.board,
                &vision.pattern,
                &result,
            );
            crate::atomic::write_png(&path, &drawn)?;
        }
        let record = DetectionRecord {
            file: f.clone(),
            verdict: result.into(),
        };
        let mut line = serde_json::to_string(&record).map_err(|e| PipelineError::Json {
            path: out.to_path_buf(),
            message: e.to_string(),
        })?;
        line.push('\n');
        text.push_str(&line);
        each(&record);
        records.push(record);
    }
    crate::atomic::write_atomic(out, text.as_bytes())?;
    Ok(records)
}

/// Reads a `detections.jsonl`, naming the line of a record that does not parse.
pub fn read_detections(path: &Path) -> Result<Vec<DetectionRecord>, PipelineError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| PipelineError::BadLine {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!("not a detection record: {e}"),
            })
        })
        .collect()
}
