//! `armcal camera calibrate` (and the dispatch of the webcam commands in `cmd_camera`), `armcal board`, `armcal pattern`, `armcal detect`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use armcal_drivers::rig::VisionFiles;
use armcal_pipeline::atomic::{Staged, write_atomic};
use armcal_pipeline::detect::{detect_files, image_files};
use armcal_pipeline::rig::VisionSetup;
use armcal_vision::board::{BoardSpec, DEFAULT_BOARD_TOML, Paper, board_sheet_svg, board_svg};
use armcal_vision::board::{CornerOptions, CornerRefiner, CornerRule};
use armcal_vision::camcal::{CamcalOptions, calibrate_camera, views_from_images_opts};
use armcal_vision::intrinsics::{IntrinsicsFormat, format_intrinsics};
use armcal_vision::pattern::PatternSpec;
use armcal_vision::pattern_scad::{PatternMount, PatternPart, pattern_openscad_parts};
use clap::{Args, Subcommand, ValueEnum};

/// `armcal camera …`
#[derive(Subcommand)]
pub enum CameraCommand {
    /// List the webcams (/dev/video*) with their names, formats and frame sizes
    List,
    /// Grab one frame from a webcam (or a recorded stream) into a PNG
    Grab(crate::cmd_camera::GrabArgs),
    /// Record a webcam's raw frames (MJPEG or YUYV as it sends them) into a folder, to replay with
    /// `--replay` or a rig file's `stream_dir`
    Record(crate::cmd_camera::RecordArgs),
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

/// Which found corners `armcal camera calibrate` keeps.
#[derive(Clone, Copy, ValueEnum)]
pub enum CornerRuleArg {
    /// Only corners whose two touching markers were decoded (ChArUco's rule, as OpenCV's CharucoDetector)
    BothMarkers,
    /// Every labelled corner, also at the board's edge and beside undecoded markers
    All,
}

/// Sub-pixel corner refiners of `armcal camera calibrate`.
#[derive(Clone, Copy, ValueEnum)]
pub enum RefinerArg {
    /// Quadratic saddle-point fit
    Saddle,
    /// Saddle point, then gradient-orthogonality refinement in a window clear of the markers (OpenCV's CharucoDetector positions)
    Subpix,
    /// Centre of mass of the ChESS response
    CenterOfMass,
}

/// Arguments of `armcal camera calibrate`.
#[derive(Args)]
pub struct CamcalArgs {
    /// Board description (TOML: squares_x, squares_y, square_length_m, marker_length_m, dictionary; a [base_from_board] table is allowed and not needed here)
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
    /// Sub-pixel corner localisation
    #[arg(long, value_enum, default_value_t = RefinerArg::Saddle)]
    corner_refiner: RefinerArg,
    /// Which found corners are kept
    #[arg(long, value_enum, default_value_t = CornerRuleArg::BothMarkers)]
    corner_rule: CornerRuleArg,
    /// Images (PNG/JPEG) or folders of them
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

/// Runs `armcal camera …`.
pub fn camera(cmd: &CameraCommand) -> Result<()> {
    match cmd {
        CameraCommand::List => crate::cmd_camera::list(),
        CameraCommand::Grab(a) => crate::cmd_camera::grab(a),
        CameraCommand::Record(a) => crate::cmd_camera::record(a),
        CameraCommand::Calibrate(a) => calibrate(a),
    }
}

/// Runs `armcal camera calibrate`.
fn calibrate(a: &CamcalArgs) -> Result<()> {
    let spec = BoardSpec::load_for_intrinsics(&a.board)?;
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
    let refiner = match a.corner_refiner {
        RefinerArg::Subpix => CornerRefiner::MarkerLimitedSubPix,
        RefinerArg::Saddle => CornerRefiner::SaddlePoint,
        RefinerArg::CenterOfMass => CornerRefiner::CenterOfMass,
    };
    let rule = match a.corner_rule {
        CornerRuleArg::BothMarkers => CornerRule::BothMarkers,
        CornerRuleArg::All => CornerRule::AllLabelled,
    };
    let options = CornerOptions { refiner, rule };
    let (views, rejections) = views_from_images_opts(&spec, &images, options)?;
    for (f, r) in files.iter().zip(&rejections) {
        if let Some(r) = r {
            say!("  {}: board not usable ({r:?})", f.display());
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
            Some(e) => say!(
                "  {}: {corners} corners ({dropped} dropped as outliers), {e:.3} px RMS",
                f.display()
            ),
            None => say!("  {}: {corners} corners, view not used", f.display()),
        }
        per_view.push(serde_json::json!({
            "image": f.display().to_string(),
            "corners": corners,
            "corners_dropped": dropped,
            "corner_ids": corner_ids(&spec, &views[i].object_points),
            "corners_px": views[i].image_px.iter().map(|p| [round4(p.x), round4(p.y)]).collect::<Vec<_>>(),
            "used": cal.used[i],
            "rms_px": rms,
            "rejection": rejections[i].as_ref().map(|r| format!("{r:?}")),
        }));
    }
    let c = &cal.camera;
    say!(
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
    write_atomic(&a.out, format_intrinsics(c, format).as_bytes())?;
    say!("wrote {}", a.out.display());
    let views_path = a.out.with_extension("views.json");
    let report = serde_json::json!({
        "rms_px": cal.rms_px,
        "views_used": cal.used.iter().filter(|&&u| u).count(),
        "fx_fy_cx_cy": [c.fx, c.fy, c.cx, c.cy],
        "dist": c.dist,
        "std_fx_fy_cx_cy_k1_k2_p1_p2_k3": cal.intrinsics_std,
        "views": per_view,
    });
    write_atomic(
        &views_path,
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )?;
    say!(
        "wrote {} (per-view corners, their ids and pixels, and RMS)",
        views_path.display()
    );
    Ok(())
}

/// ChArUco corner ids (OpenCV numbering) of a view's board points, to compare corner for corner with other tools.
fn corner_ids(spec: &BoardSpec, object_points: &[nalgebra::Point3<f64>]) -> Vec<u32> {
    let inner_x = f64::from(spec.squares_x.saturating_sub(1));
    object_points
        .iter()
        .map(|p| {
            let (i, j) = (
                (p.x / spec.square_length_m).round() - 1.0,
                (p.y / spec.square_length_m).round() - 1.0,
            );
            (j * inner_x + i) as u32
        })
        .collect()
}

/// A pixel coordinate to 1e-4 px, the JSON's precision.
fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// Paper sizes of `armcal board`.
#[derive(Clone, Copy, ValueEnum)]
pub enum PaperArg {
    /// ISO A4 (210 × 297 mm)
    A4,
    /// US Letter (8.5 × 11 in)
    Letter,
    /// A sheet of the drawing's own size (a large board for a print shop)
    Fit,
}

/// Arguments of `armcal board`.
#[derive(Args)]
pub struct BoardArgs {
    /// Board description (TOML); without it the default board (8×6 squares of 25 mm) is written and drawn
    #[arg(long)]
    board: Option<PathBuf>,
    /// Output SVG (true scale, millimetres; the robot base position and axes marked)
    #[arg(long)]
    out: PathBuf,
    /// Paper: the drawing is centred on it, portrait or landscape, 6.35 mm from every edge
    #[arg(long, value_enum, default_value_t = PaperArg::A4)]
    paper: PaperArg,
}

/// Runs `armcal board`.
pub fn board(a: &BoardArgs) -> Result<()> {
    // The default description and the drawing: both new or both old.
    let mut staged = Staged::new();
    let (spec, toml_path) = match &a.board {
        Some(p) => (BoardSpec::load(p)?, None),
        None => {
            let toml_path = a.out.with_extension("toml");
            staged.add(&toml_path, DEFAULT_BOARD_TOML.as_bytes())?;
            let spec = BoardSpec::from_toml_str(DEFAULT_BOARD_TOML, Path::new("default board"))?;
            (spec, Some(toml_path))
        }
    };
    let (svg, page) = match a.paper {
        PaperArg::Fit => (board_svg(&spec)?, None),
        PaperArg::A4 | PaperArg::Letter => {
            let paper = if matches!(a.paper, PaperArg::A4) {
                Paper::A4
            } else {
                Paper::Letter
            };
            let (svg, layout) = board_sheet_svg(&spec, paper)?;
            let orientation = if layout.landscape {
                "landscape"
            } else {
                "portrait"
            };
            (svg, Some(format!("{} {orientation}", paper.name())))
        }
    };
    staged.add(&a.out, svg.as_bytes())?;
    staged.commit()?;
    if let Some(t) = toml_path {
        say!("wrote the default board description {}", t.display());
    }
    match page {
        Some(p) => say!(
            "wrote {} ({p}; print at 100 %, no fit to page)",
            a.out.display()
        ),
        None => say!("wrote {} (print at 100 %)", a.out.display()),
    }
    Ok(())
}

/// Which part the written SCAD file renders (its `part` variable; `openscad -D 'part="plate"'` switches it).
#[derive(Clone, Copy, ValueEnum)]
pub enum PartArg {
    /// The plate, posts, pegs and mount (one colour)
    Plate,
    /// The spheres, each with a flat seat and a socket for its post's peg (the spheres' colour)
    Spheres,
    /// Both, assembled in the pattern frame (a two-colour print loads the two parts as one object)
    All,
}

/// How the printed pattern is fixed to the arm.
#[derive(Clone, Copy, ValueEnum)]
pub enum MountArg {
    /// Four M5 holes on a 31.5 mm bolt circle and a centring recess (a small ISO-style tool flange)
    Flange,
    /// A sleeve over the SO-101's fixed jaw, clamped by two M3 screws (jaw sizes are parameters in the file)
    So101,
    /// A tab that the Manus gripper holds, its root a stop for the jaws' tips (sizes are parameters)
    Manus,
    /// A plain plate (glue or strap it on)
    None,
}

/// Arguments of `armcal pattern`.
#[derive(Args)]
pub struct PatternArgs {
    /// Pattern description (TOML); without it the default pattern (five 20 mm spheres) is used and written
    /// next to --out, with the mount's nominal `flange_from_pattern` and tool point for so101 and manus
    #[arg(long)]
    pattern: Option<PathBuf>,
    /// Output OpenSCAD file (modules plate() and spheres(); the sphere centres are the description's)
    #[arg(long)]
    out: PathBuf,
    /// Part the file renders by default: plate, spheres or all
    #[arg(long, value_enum, default_value = "all")]
    part: PartArg,
    /// Mount under the plate: flange, so101, manus or none (where the pattern frame sits is printed and
    /// written in the file)
    #[arg(long, value_enum, default_value = "flange")]
    mount: MountArg,
}

/// Runs `armcal pattern`.
pub fn pattern(a: &PatternArgs) -> Result<()> {
    let part = match a.part {
        PartArg::Plate => PatternPart::Plate,
        PartArg::Spheres => PatternPart::Spheres,
        PartArg::All => PatternPart::All,
    };
    let mount = match a.mount {
        MountArg::Flange => PatternMount::Flange,
        MountArg::So101 => PatternMount::So101,
        MountArg::Manus => PatternMount::Manus,
        MountArg::None => PatternMount::None,
    };
    let mut staged = Staged::new();
    let (spec, toml_path) = match &a.pattern {
        Some(p) => (PatternSpec::load(p)?, None),
        None => {
            let mut s = PatternSpec::default();
            if let Some((pose, tool)) = mount.nominal_pose(&s) {
                s.flange_from_pattern = pose;
                s.tool_point_in_flange_mm = tool;
            }
            let toml_path = a.out.with_extension("toml");
            staged.add(&toml_path, s.to_toml_string()?.as_bytes())?;
            (s, Some(toml_path))
        }
    };
    staged.add(
        &a.out,
        pattern_openscad_parts(&spec, part, mount).as_bytes(),
    )?;
    staged.commit()?;
    if let Some(t) = toml_path {
        say!("wrote the default pattern description {}", t.display());
    }
    say!(
        "wrote {} (part {}, mount {}; render a part with openscad -D 'part=\"plate\"' or \"spheres\")",
        a.out.display(),
        part.name(),
        mount.name()
    );
    say!("pattern frame: {}", mount.tool_frame(&spec));
    if let Some((pose, tool)) = mount.nominal_pose(&spec)
        && (pose != spec.flange_from_pattern || tool != spec.tool_point_in_flange_mm)
    {
        say!(
            "note: the pattern file's flange_from_pattern {:?} mm / {:?} deg and tool point {:?} mm differ \
             from the mount's nominal {:?} mm / {:?} deg and {:?} mm",
            spec.flange_from_pattern.xyz_mm,
            spec.flange_from_pattern.rpy_deg,
            spec.tool_point_in_flange_mm,
            pose.xyz_mm,
            pose.rpy_deg,
            tool
        );
    }
    Ok(())
}

/// Arguments of `armcal detect`.
#[derive(Args)]
pub struct DetectArgs {
    /// Camera intrinsics (OpenCV YAML/XML, ROS camera_info, Manus)
    #[arg(long)]
    camera: PathBuf,
    /// Image size WxH (e.g. 640x480) for an intrinsics file that gives none, such as Manus's
    /// `calibration.xml`; a size in the file wins
    #[arg(long, value_name = "WxH", value_parser = crate::checks::image_size)]
    image_size: Option<(u32, u32)>,
    /// Table board description (TOML)
    #[arg(long)]
    board: PathBuf,
    /// Sphere pattern description (TOML)
    #[arg(long)]
    pattern: PathBuf,
    /// Output: one JSON line per frame: the file and `status` accepted (with the vision stage's whole
    /// measurement: W, G, the flange and tool point with covariances, the sphere and board
    /// observations) or rejected (with the reason)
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
    let vision = VisionSetup::load(
        &VisionFiles {
            intrinsics: a.camera.clone(),
            board: a.board.clone(),
            pattern: a.pattern.clone(),
        },
        a.image_size,
    )?;
    let files = image_files(&a.images)?;
    let records = detect_files(&vision, &files, &a.out, a.overlay.as_deref(), &mut |r| {
        let status = if r.accepted() { "accepted" } else { "rejected" };
        say!("{}: {status}", r.file.display());
    })?;
    let acc = records.iter().filter(|r| r.accepted()).count();
    say!(
        "{acc} accepted, {} rejected; wrote {}",
        records.len() - acc,
        a.out.display()
    );
    Ok(())
}
