//! `armcal camera list`, `armcal camera grab`, `armcal camera record`: V4L2 webcams in the default
//! build, and recorded raw streams that replay through the same decoding.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use armcal_drivers::webcam::{
    FrameSource, PixelFormat, STREAM_FILE, StreamFormat, StreamRequest, Webcam, frame_file_name,
    list_devices,
};
use armcal_pipeline::atomic::{Staged, write_atomic};
use clap::{Args, ValueEnum};

/// Frames dropped after a device starts streaming, by default: UVC webcams' first frames are dark
/// or grey until the auto exposure settles.
const DEVICE_WARMUP_FRAMES: u32 = 5;
/// Most frames one `record` writes (30 s at 30 frames a second).
const MAX_RECORD_FRAMES: u32 = 900;
/// Most frames skipped before grabbing.
const MAX_SKIP_FRAMES: u32 = 1000;

/// Pixel formats on the command line.
#[derive(Clone, Copy, ValueEnum)]
pub enum FormatArg {
    /// Motion JPEG (MJPG)
    Mjpeg,
    /// YUYV 4:2:2
    Yuyv,
}

/// Where frames come from: a webcam, or a recorded stream.
#[derive(Args)]
pub struct SourceArgs {
    /// The webcam (`armcal camera list` shows them)
    #[arg(long, default_value = "/dev/video0")]
    device: PathBuf,
    /// Replay a recorded stream (a folder written by `armcal camera record`) instead of a webcam
    #[arg(long, value_name = "DIR", conflicts_with = "device")]
    replay: Option<PathBuf>,
    /// Width to ask the webcam for, pixels (it picks the closest it offers)
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Height to ask the webcam for, pixels
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Frames a second to ask the webcam for
    #[arg(long, default_value_t = 30)]
    fps: u32,
    /// Pixel format (default: MJPEG if the webcam offers it, else YUYV)
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Frames to drop first (default: 5 from a webcam, while its exposure settles; 0 from a replay)
    #[arg(long)]
    skip: Option<u32>,
}

/// Arguments of `armcal camera grab`.
#[derive(Args)]
pub struct GrabArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Output image (PNG)
    #[arg(long)]
    out: PathBuf,
}

/// Arguments of `armcal camera record`.
#[derive(Args)]
pub struct RecordArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Number of frames to record
    #[arg(long, default_value_t = 30)]
    frames: u32,
    /// Output folder (new or empty): `stream.toml` and the raw frames, for `--replay` and a rig
    /// file's `stream_dir`
    #[arg(long)]
    out: PathBuf,
}

/// A webcam or a replayed stream, opened, warm-up frames dropped.
enum Opened {
    Device(Webcam<armcal_drivers::webcam::V4l2Source>),
    Replay(Webcam<armcal_drivers::webcam::RecordedStream>),
}

impl Opened {
    fn open(a: &SourceArgs) -> Result<(Self, String)> {
        if a.skip.is_some_and(|s| s > MAX_SKIP_FRAMES) {
            bail!("--skip: at most {MAX_SKIP_FRAMES} frames");
        }
        let (mut cam, name, skip) = match &a.replay {
            Some(dir) => (
                Self::Replay(Webcam::replay(dir)?),
                dir.display().to_string(),
                a.skip.unwrap_or(0),
            ),
            None => {
                let request = StreamRequest {
                    width_px: a.width,
                    height_px: a.height,
                    fps: a.fps,
                    format: a.format.map(|f| match f {
                        FormatArg::Mjpeg => PixelFormat::Mjpeg,
                        FormatArg::Yuyv => PixelFormat::Yuyv,
                    }),
                };
                (
                    Self::Device(Webcam::open(&a.device, &request)?),
                    a.device.display().to_string(),
                    a.skip.unwrap_or(DEVICE_WARMUP_FRAMES),
                )
            }
        };
        for _ in 0..skip {
            cam.next_raw()?;
        }
        Ok((cam, name))
    }

    fn format(&self) -> StreamFormat {
        match self {
            Self::Device(c) => c.format(),
            Self::Replay(c) => c.format(),
        }
    }

    fn next_raw(&mut self) -> Result<armcal_drivers::webcam::RawFrame> {
        Ok(match self {
            Self::Device(c) => c.source_mut().next_raw()?,
            Self::Replay(c) => c.source_mut().next_raw()?,
        })
    }

    fn decode_raw(&self, raw: &armcal_drivers::webcam::RawFrame) -> Result<image::RgbImage> {
        Ok(match self {
            Self::Device(c) => c.decode_raw(raw)?,
            Self::Replay(c) => c.decode_raw(raw)?,
        })
    }

    fn grab_image(&mut self) -> Result<image::RgbImage> {
        Ok(match self {
            Self::Device(c) => c.grab_image()?.0,
            Self::Replay(c) => c.grab_image()?.0,
        })
    }
}

fn describe(f: &StreamFormat) -> String {
    let rate = f
        .fps
        .map_or_else(String::new, |r| format!(" at {r:.0} fps"));
    format!("{}×{} {}{rate}", f.width_px, f.height_px, f.format.name())
}

/// Runs `armcal camera list`.
pub fn list() -> Result<()> {
    let devices = list_devices()?;
    if devices.is_empty() {
        say!(
            "no video devices (/dev/video*): plug in a webcam (in a container or VM, pass /dev/videoN through)"
        );
        return Ok(());
    }
    for d in &devices {
        let path = d.path.display();
        if let Some(e) = &d.error {
            say!("{path}: cannot be opened: {e}");
            continue;
        }
        if !d.captures {
            say!(
                "{path}: {} ({}): no video capture (a metadata node)",
                d.name,
                d.driver
            );
            continue;
        }
        say!("{path}: {} ({})", d.name, d.driver);
        for f in &d.formats {
            let sizes: Vec<String> = f.sizes.iter().map(|(w, h)| format!("{w}x{h}")).collect();
            let sizes = if f.range {
                sizes.join(" to ")
            } else {
                sizes.join(", ")
            };
            let note = if f.decodable {
                ""
            } else {
                " (armcal does not decode it)"
            };
            say!("  {} ({}){note}: {sizes}", f.fourcc, f.description);
        }
    }
    Ok(())
}

/// Runs `armcal camera grab`.
pub fn grab(a: &GrabArgs) -> Result<()> {
    let (mut cam, name) = Opened::open(&a.source)?;
    let image = cam.grab_image()?;
    let mut png = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut png, image::ImageFormat::Png)
        .context("encoding the PNG")?;
    write_atomic(&a.out, png.get_ref())?;
    say!(
        "wrote {} ({} from {name})",
        a.out.display(),
        describe(&cam.format())
    );
    Ok(())
}

/// Refuses an output folder that already holds files (a replay would mix two recordings).
fn check_new_folder(dir: &Path) -> Result<()> {
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir)
            .with_context(|| format!("--out {}: not a folder that can be read", dir.display()))?;
        if entries.next().is_some() {
            bail!(
                "--out {}: the folder is not empty; record into a new folder",
                dir.display()
            );
        }
    } else {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}

/// Runs `armcal camera record`.
pub fn record(a: &RecordArgs) -> Result<()> {
    if a.frames == 0 || a.frames > MAX_RECORD_FRAMES {
        bail!("--frames {}: give 1…{MAX_RECORD_FRAMES}", a.frames);
    }
    let (mut cam, name) = Opened::open(&a.source)?;
    check_new_folder(&a.out)?;
    let format = cam.format();
    // The frames first and the description last: a folder cut short is no stream.
    let mut staged = Staged::new();
    for i in 0..a.frames as usize {
        let raw = cam.next_raw()?;
        if i == 0 {
            // The first frame must decode, so a recording is known to replay.
            cam.decode_raw(&raw)
                .context("the first frame does not decode")?;
        }
        staged.add(&a.out.join(frame_file_name(i)), &raw.bytes)?;
    }
    staged.add(
        &a.out.join(STREAM_FILE),
        format.to_toml_string()?.as_bytes(),
    )?;
    staged.commit()?;
    say!(
        "wrote {} frames ({} from {name}) and {STREAM_FILE} to {}",
        a.frames,
        describe(&format),
        a.out.display()
    );
    Ok(())
}
