//! `armcal camera calibrate`, `armcal board`, `armcal pattern`, `armcal detect`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use armcal_vision::board::{BoardSpec, board_svg};
use armcal_vision::camcal::{CamcalOptions, calibrate_camera, views_from_images};
use armcal_vision::intrinsics::{IntrinsicsFormat, load_intrinsics, save_intrinsics};
use armcal_vision::measure::{FrameResult, process_frame, read_frame};
use armcal_vision::overlay::draw_overlay;
use armcal_vision::pattern::{PatternSpec, pattern_openscad};
use clap::{Args, Subcommand, ValueEnum};
use nalgebra::{Isometry3, UnitQuaternion};

/// `armcal camera …`
#[derive(Subcommand)]
pub enum CameraCommand {
    /// Calibrate a webcam from images of a ChArUco board: Zhang's start, then LM; writes the intrinsics
    Calibrate(CamcalArgs),
}

/// Intrinsics file formats.
#[derive(Clone, Copy, ValueEnum)]
pub enum IntrinsicsArg {
    /// OpenCV FileStorage YAML
    OpencvYaml,
    /// OpenCV FileStorage XML
    OpencvXml,
    /// ROS camera_info YAML
    Ros,
}

/// Arguments of `armcal camera calibrate`.
#[derive(Args)]
pub struct CamcalArgs {
    /// Board description (TOML: squares_x, squares_y, square_length_m, marker_length_m, dictionary, [base_from_board])
    #[arg(long)]
    board: PathBuf,
    /// Output intrinsics file
    #[arg(long)]
    out: PathBuf,
    /// Output format
    #[arg(long, value_enum, default_value_t = IntrinsicsArg::OpencvYaml)]
    format: IntrinsicsArg,
    /// Keep k3 at zero (narrow lenses)
    #[arg(long)]
    fix_k3: bool,
    /// Images (PNG/JPEG) or folders of them
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

fn image_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading {}", p.display()))?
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
        bail!("no images given");
    }
    Ok(out)
}

/// Runs `armcal camera calibrate`.
pub fn camera(cmd: &CameraCommand) -> Result<()> {
    let CameraCommand::Calibrate(a) = cmd;
    let spec = BoardSpec::load(&a.board)?;
    let files = image_files(&a.images)?;
    let mut images = Vec::with_capacity(files.len());
    for f in &files {
        images.push(
            image::open(f)
                .with_context(|| format!("reading {}", f.display()))?
                .to_luma8(),
        );
    }
    let (w, h) = images.first().map(|i| i.dimensions()).unwrap_or((0, 0));
    let (views, rejections) = views_from_images(&spec, &images)?;
    for (f, r) in files.iter().zip(&rejections) {
        if let Some(r) = r {
            println!("  {}: board not usable ({r:?})", f.display());
        }
    }
    let opts = CamcalOptions {
        fix_k3: a.fix_k3,
        ..CamcalOptions::default()
    };
    let cal = calibrate_camera(&views, w, h, &opts)?;
    let mut per_view = Vec::with_capacity(files.len());
    for (i, f) in files.iter().enumerate() {
        let corners = views[i].image_px.len();
        let rms = cal.per_view_rms_px[i];
        let dropped = cal.points_rejected[i];
        match rms {
            Some(e) => println!(
                "  {}: {corners} corners ({dropped} dropped as outliers), {e:.3} px RMS",
                f.display()
            ),
            None => println!("  {}: {corners} corners, view not used", f.display()),
        }
        per_view.push(serde_json::json!({
            "image": f.display().to_string(),
            "corners": corners,
            "corners_dropped": dropped,
            "used": cal.used[i],
            "rms_px": rms,
            "rejection": rejections[i].as_ref().map(|r| format!("{r:?}")),
        }));
    }
    let c = &cal.camera;
    println!(
        "fx {:.2} fy {:.2} cx {:.2} cy {:.2} dist {:?}; RMS {:.3} px over {} of {} views",
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.dist,
        cal.rms_px,
        cal.used.iter().filter(|&&u| u).count(),
        files.len()
    );
    let format = match a.format {
        IntrinsicsArg::OpencvYaml => IntrinsicsFormat::OpenCvYaml,
        IntrinsicsArg::OpencvXml => IntrinsicsFormat::OpenCvXml,
        IntrinsicsArg::Ros => IntrinsicsFormat::RosCameraInfo,
    };
    save_intrinsics(&a.out, c, format)?;
    println!("wrote {}", a.out.display());
    let views_path = a.out.with_extension("views.json");
    let report = serde_json::json!({
        "rms_px": cal.rms_px,
        "views_used": cal.used.iter().filter(|&&u| u).count(),
        "fx_fy_cx_cy": [c.fx, c.fy, c.cx, c.cy],
        "dist": c.dist,
        "std_fx_fy_cx_cy_k1_k2_p1_p2_k3": cal.intrinsics_std,
        "views": per_view,
    });
    std::fs::write(&views_path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", views_path.display()))?;
    println!(
        "wrote {} (per-view corner counts and RMS)",
        views_path.display()
    );
    Ok(())
}

/// A printable default table board: ChArUco 7×5 squares of 40 mm on A3, the robot base 60 mm beyond its edge.
const DEFAULT_BOARD_TOML: &str = "squares_x = 7\nsquares_y = 5\nsquare_length_m = 0.04\nmarker_length_m = 0.03\ndictionary = \"DICT_4X4_50\"\n\n[base_from_board]\nxyz_mm = [60.0, -100.0, 0.0]\nrpy_deg = [0.0, 0.0, 0.0]\n";

/// Arguments of `armcal board`.
#[derive(Args)]
pub struct BoardArgs {
    /// Board description (TOML); without it a default board is written and described
    #[arg(long)]
    board: Option<PathBuf>,
    /// Output SVG (true scale, millimetres; the robot base position marked)
    #[arg(long)]
    out: PathBuf,
}

/// Runs `armcal board`.
pub fn board(a: &BoardArgs) -> Result<()> {
    let spec = match &a.board {
        Some(p) => BoardSpec::load(p)?,
        None => {
            let toml_path = a.out.with_extension("toml");
            std::fs::write(&toml_path, DEFAULT_BOARD_TOML)
                .with_context(|| format!("writing {}", toml_path.display()))?;
            println!(
                "wrote the default board description {}",
                toml_path.display()
            );
            BoardSpec::from_toml_str(DEFAULT_BOARD_TOML, Path::new("default board"))?
        }
    };
    std::fs::write(&a.out, board_svg(&spec)?)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!("wrote {} (print at 100 %)", a.out.display());
    Ok(())
}

/// Arguments of `armcal pattern`.
#[derive(Args)]
pub struct PatternArgs {
    /// Pattern description (TOML); without it the default pattern (five 20 mm spheres) is used and written
    #[arg(long)]
    pattern: Option<PathBuf>,
    /// Output OpenSCAD file
    #[arg(long)]
    out: PathBuf,
}

/// Runs `armcal pattern`.
pub fn pattern(a: &PatternArgs) -> Result<()> {
    let spec = match &a.pattern {
        Some(p) => PatternSpec::load(p)?,
        None => {
            let s = PatternSpec::default();
            let toml_path = a.out.with_extension("toml");
            std::fs::write(&toml_path, s.to_toml_string()?)
                .with_context(|| format!("writing {}", toml_path.display()))?;
            println!(
                "wrote the default pattern description {}",
                toml_path.display()
            );
            s
        }
    };
    std::fs::write(&a.out, pattern_openscad(&spec))
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!("wrote {}", a.out.display());
    Ok(())
}

/// Arguments of `armcal detect`.
#[derive(Args)]
pub struct DetectArgs {
    /// Camera intrinsics (OpenCV YAML/XML, ROS camera_info, Manus)
    #[arg(long)]
    camera: PathBuf,
    /// Table board description (TOML)
    #[arg(long)]
    board: PathBuf,
    /// Sphere pattern description (TOML)
    #[arg(long)]
    pattern: PathBuf,
    /// Output: one JSON line per frame (accepted with the tool position and covariance, or the rejection reason)
    #[arg(long, default_value = "detections.jsonl")]
    out: PathBuf,
    /// Also write an overlay image per frame into this folder (`<name>.overlay.png`): green border
    /// accepted, red rejected; board corners yellow; sphere ellipses and centres green, defective
    /// blobs red; base axes from W and the pattern re-projected from G (cyan) on accepted frames
    #[arg(long, value_name = "DIR")]
    overlay: Option<PathBuf>,
    /// Frames (PNG/JPEG) or folders of them
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

/// Runs `armcal detect`.
pub fn detect(a: &DetectArgs) -> Result<()> {
    let camera = load_intrinsics(&a.camera, None)?;
    let board = BoardSpec::load(&a.board)?;
    let pattern = PatternSpec::load(&a.pattern)?;
    let files = image_files(&a.images)?;
    let mut out =
        std::fs::File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let (mut acc, mut rej) = (0, 0);
    // No nominal prediction of the pattern pose is known here: the correspondence must be unique by itself.
    let hint: Option<Isometry3<f64>> = None;
    if let Some(dir) = &a.overlay {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    for f in &files {
        let frame = read_frame(f)?;
        let r = match &frame {
            Ok(image) => process_frame(image, &camera, &board, &pattern, hint.as_ref())?,
            Err(rejection) => FrameResult::Rejected(rejection.clone()),
        };
        if let (Some(dir), Ok(image)) = (&a.overlay, &frame) {
            let stem = f
                .file_stem()
                .map_or_else(|| "frame".into(), |s| s.to_string_lossy());
            let path = dir.join(format!("{stem}.overlay.png"));
            draw_overlay(image, &camera, &board, &pattern, &r)
                .save(&path)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        let line = match &r {
            FrameResult::Accepted(m) => {
                acc += 1;
                let t = &m.tool;
                let q: UnitQuaternion<f64> = t.base_from_flange.rotation;
                let c = &t.tool_covariance;
                serde_json::json!({
                    "file": f.display().to_string(),
                    "status": "accepted",
                    "tool_m": [t.tool_in_base.x, t.tool_in_base.y, t.tool_in_base.z],
                    "flange_quaternion_wxyz": [q.w, q.i, q.j, q.k],
                    "cov_m2": [c[(0, 0)], c[(0, 1)], c[(0, 2)], c[(1, 1)], c[(1, 2)], c[(2, 2)]],
                    "pattern_rms_px": m.pattern.rms_px,
                    "board_rms_px": m.board.rms_px,
                    "board_corners": m.board.n_corners,
                })
            }
            FrameResult::Rejected(reason) => {
                rej += 1;
                serde_json::json!({"file": f.display().to_string(), "status": "rejected", "reason": format!("{reason:?}")})
            }
        };
        writeln!(out, "{line}").with_context(|| format!("writing {}", a.out.display()))?;
        println!(
            "{}: {}",
            f.display(),
            line["status"].as_str().unwrap_or("?")
        );
    }
    println!("{acc} accepted, {rej} rejected; wrote {}", a.out.display());
    Ok(())
}
