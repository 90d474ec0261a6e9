//! The command-line contract: simulate → calibrate → predict → export → report, and clear errors.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use std::path::Path;
use std::process::Command;

mod badinputs;
mod hardware;
mod lerobot;
mod readers;
mod tree;
mod walkthrough;

/// The generated bad-input corpus: no crash, hang, accepted invalid input, unclear error or
/// clobbered output (the table is printed; `-- --nocapture` shows it).
#[test]
fn bad_input_corpus_is_refused_clearly_without_harm() {
    let bin = Path::new(env!("CARGO_BIN_EXE_armcal"));
    let dir = tempfile::tempdir().unwrap();
    let base = badinputs::make_base(bin, &dir.path().join("base"));
    let cases = badinputs::corpus(&base);
    let (table, bad) = badinputs::run_all(bin, &base, &cases, dir.path());
    println!("{table}");
    if std::env::var("ARMCAL_BADINPUTS_FILTER").is_err() {
        assert!(cases.len() >= 500, "{} cases", cases.len());
    }
    assert_eq!(bad, 0, "{table}");
}

fn armcal(args: &[&str]) -> std::process::Output {
    armcal_with_env(args, &[])
}

/// `armcal args` with extra environment variables.
fn armcal_with_env(args: &[&str], env: &[(&str, &std::ffi::OsStr)]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_armcal"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .envs(env.iter().copied())
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    ok_with_env(args, &[])
}

/// [`ok`] with extra environment variables.
fn ok_with_env(args: &[&str], env: &[(&str, &std::ffi::OsStr)]) -> String {
    let out = armcal_with_env(args, env);
    assert!(
        out.status.success(),
        "armcal {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn simulate_calibrate_predict_export_report() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    ok(&[
        "simulate",
        "--robots",
        "1",
        "--n",
        "200",
        "--out",
        &d("sim"),
    ]);
    let text = ok(&[
        "calibrate",
        "--model",
        "manus",
        "--train",
        &d("sim/robot1/train.csv"),
        "--test",
        &d("sim/robot1/test.csv"),
        "--truth-model",
        &d("sim/robot1/truth.toml"),
        "--out",
        &d("cal"),
    ]);
    assert!(text.contains("Table 1"), "{text}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d("cal/report.json")).unwrap()).unwrap();
    // A short summary of the identifiability findings by default, every one with -v.
    let findings = report["calibration"]["identifiability"]["findings"]
        .as_array()
        .map_or(0, Vec::len);
    let printed = |t: &str| t.matches("identifiability: ").count();
    assert_eq!(printed(&text), findings.min(3), "{text}");
    let all = ok(&[
        "calibrate",
        "--model",
        "manus",
        "--train",
        &d("sim/robot1/train.csv"),
        "--out",
        &d("cal-v"),
        "-v",
    ]);
    assert_eq!(printed(&all), findings, "{all}");
    for set in ["train", "test"] {
        for when in ["before", "after"] {
            for key in ["mean_mm", "std_mm", "median_mm", "p95_mm", "max_mm", "n"] {
                assert!(
                    report[set][when][key].is_number(),
                    "report.json lacks {set}.{when}.{key}"
                );
            }
        }
    }
    let after = report["test"]["after"]["mean_mm"].as_f64().unwrap();
    let floor = report["noise_floor"]["mean_mm"].as_f64().unwrap();
    assert!(after < floor * 1.1, "{after} vs floor {floor}");
    assert!(report["parameters"].as_array().unwrap().len() > 20);
    let vs_truth = report["vs_truth"]["mean_mm"].as_f64().unwrap();
    assert!(vs_truth < after, "vs truth {vs_truth} mm, test {after} mm");
    // Table 2 for this arm (cube from the noise model, to keep the test fast).
    let text = ok(&[
        "grasp",
        "--calibrated",
        &d("cal/model.toml"),
        "--truth",
        &d("sim/robot1/truth.toml"),
        "--attempts",
        "30",
        "--no-render",
        "--out",
        &d("cal"),
    ]);
    assert!(text.contains("Table 2"), "{text}");
    let grasp: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d("cal/grasp.json")).unwrap()).unwrap();
    let arm = &grasp["arms"][0];
    assert_eq!(arm["attempts"], 30);
    assert!(
        arm["calibrated_successes"].as_u64().unwrap() >= arm["nominal_successes"].as_u64().unwrap(),
        "{text}"
    );
    ok(&[
        "predict",
        "--model",
        &d("cal/model.toml"),
        "--joints",
        &d("sim/robot1/test.csv"),
        "--out",
        &d("pred.csv"),
    ]);
    let pred = std::fs::read_to_string(d("pred.csv")).unwrap();
    assert_eq!(pred.lines().count(), 201);
    assert!(pred.starts_with("q1,q2,q3,q4,q5,x,y,z"));
    ok(&[
        "export",
        "--model",
        &d("cal/model.toml"),
        "--format",
        "urdf",
        "--out",
        &d("arm.urdf"),
    ]);
    // The exported URDF loads as a model and predicts the same tool positions.
    ok(&[
        "predict",
        "--model",
        &d("arm.urdf"),
        "--joints",
        &d("sim/robot1/test.csv"),
        "--out",
        &d("pred_urdf.csv"),
    ]);
    let a: Vec<f64> = pred
        .lines()
        .skip(1)
        .flat_map(|l| {
            l.split(',')
                .skip(5)
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    let b_text = std::fs::read_to_string(d("pred_urdf.csv")).unwrap();
    let b: Vec<f64> = b_text
        .lines()
        .skip(1)
        .flat_map(|l| {
            l.split(',')
                .skip(5)
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(a.len(), b.len());
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9));
    // The Manus export: the description and the servo file, checked against the model on export.
    std::fs::write(
        d("servos.yaml"),
        "motors:\n  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}\n  \
         - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}\n  \
         - {id: 19, min: 184, max: 3906, center: 2836, factor: 0.0009304994}\n  \
         - {id: 20, min: 16, max: 3732, center: 1836, factor: 0.0008597145}\n  \
         - {id: 21, min: 16, max: 4076, center: 2196, factor: 0.0008597145}\n  \
         - {id: 22, min: 1200, max: 2800, center: 2000, factor: 0.001}\n",
    )
    .unwrap();
    let said = ok(&[
        "export",
        "--model",
        &d("cal/model.toml"),
        "--nominal",
        "manus",
        "--format",
        "manus",
        "--manus-servos",
        &d("servos.yaml"),
        "--out",
        &d("manipulator.yaml"),
    ]);
    assert!(said.contains("forward kinematics"), "{said}");
    let motors = std::fs::read_to_string(d("manipulator_servos.yaml")).unwrap();
    assert_eq!(motors.matches("- {id: ").count(), 6, "{motors}");
    let description = std::fs::read_to_string(d("manipulator.yaml")).unwrap();
    assert!(description.contains("- type: gripper") && description.contains("version: 1.0"));
    let html = ok(&["report", &d("cal")]);
    assert!(html.contains("report.html") && Path::new(&d("cal/report.html")).exists());
}

#[test]
fn bad_input_names_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "q1,q2,q3,q4,q5,x,y,z\n0,0,0,0,0,0.3,0,0.1\n0,nan,0,0,0,0.3,0,0.1\n",
    )
    .unwrap();
    let out = armcal(&[
        "calibrate",
        "--model",
        "manus",
        "--train",
        &bad.display().to_string(),
        "--out",
        &dir.path().join("o").display().to_string(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.csv:3") && err.contains("q2"), "{err}");
    let out = armcal(&[
        "calibrate",
        "--model",
        "nosuchrobot",
        "--train",
        &bad.display().to_string(),
        "--out",
        "x",
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown built-in model"));
}

/// Plans three poses the default bench predicts well visible (`<dir>/p/plan.csv`) and captures them on
/// the simulated rig into `<dir>/<session>`, keeping the frames; returns the plan's path.
fn captured_sim_session(dir: &Path, session: &str) -> std::path::PathBuf {
    let p = dir.join("p");
    ok(&[
        "plan",
        "--max-poses",
        "3",
        "--no-early-stop",
        "--candidates",
        "300",
        "--out",
        &p.display().to_string(),
    ]);
    let plan = p.join("plan.csv");
    ok(&[
        "capture",
        "--plan",
        &plan.display().to_string(),
        "--session",
        &dir.join(session).display().to_string(),
        "--save-frames",
    ]);
    plan
}

/// plan → capture on the simulated rig keeping its frames → detect those frames again with overlays.
#[test]
fn captured_frames_are_detected_again_with_overlays() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    captured_sim_session(dir.path(), "session");
    let frames: Vec<_> = std::fs::read_dir(dir.path().join("session/frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(frames.len() >= 3, "{} frames saved", frames.len());
    let s = d("session");
    let text = ok(&[
        "detect",
        "--camera",
        &format!("{s}/camera.yaml"),
        "--board",
        &format!("{s}/board.toml"),
        "--pattern",
        &format!("{s}/pattern.toml"),
        "--out",
        &d("detections.jsonl"),
        "--overlay",
        &d("overlays"),
        &format!("{s}/frames"),
    ]);
    let lines = std::fs::read_to_string(dir.path().join("detections.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), frames.len(), "{text}");
    // The records read back as the vision stage's results.
    let records =
        armcal_pipeline::detect::read_detections(&dir.path().join("detections.jsonl")).unwrap();
    assert_eq!(records.len(), frames.len());
    for r in &records {
        if let armcal_pipeline::detect::Verdict::Accepted { measurement } = &r.verdict {
            let p = measurement.tool.tool_in_base;
            assert!(p.coords.norm() < 1.0, "{p:?}");
        }
    }
    assert!(records.iter().any(|r| r.accepted()), "{text}");
    let overlays = std::fs::read_dir(dir.path().join("overlays"))
        .unwrap()
        .count();
    assert_eq!(overlays, frames.len());
    // Every overlay carries its verdict in the border colour.
    for (line, frame) in lines.lines().zip({
        let mut f = frames.clone();
        f.sort();
        f
    }) {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let stem = frame.file_stem().unwrap().to_string_lossy().into_owned();
        let img = image::open(dir.path().join(format!("overlays/{stem}.overlay.png")))
            .unwrap()
            .to_rgb8();
        let corner = img.get_pixel(1, 1).0;
        let accepted = v["status"] == "accepted";
        assert_eq!(corner[1] > corner[0], accepted, "{line}: border {corner:?}");
    }
}

/// `armcal board` draws the default board on an A4 landscape page by default and on US Letter on
/// request, and writes its description with the base upright (roll 180°: base z out of the table).
#[test]
fn the_default_board_sheet_is_a4_or_letter_with_the_base_upright() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("board.svg");
    let out = ok(&["board", "--out", svg.to_str().unwrap()]);
    assert!(out.contains("A4 landscape"), "{out}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("width=\"297.000mm\" height=\"210.000mm\""));
    let toml = std::fs::read_to_string(dir.path().join("board.toml")).unwrap();
    assert!(toml.contains("squares_x = 8") && toml.contains("square_length_m = 0.025"));
    assert!(toml.contains("rpy_deg = [180.0, 0.0, 0.0]"), "{toml}");
    let letter = dir.path().join("letter.svg");
    let out = ok(&[
        "board",
        "--paper",
        "letter",
        "--out",
        letter.to_str().unwrap(),
    ]);
    assert!(out.contains("US Letter landscape"), "{out}");
    let text = std::fs::read_to_string(&letter).unwrap();
    assert!(text.contains("width=\"279.400mm\" height=\"215.900mm\""));
}

#[test]
fn pattern_parts_and_mounts_say_where_the_pattern_frame_sits() {
    use armcal_vision::pattern::PatternSpec;
    use armcal_vision::pattern_scad::PatternMount;
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    let out = ok(&[
        "pattern",
        "--mount",
        "so101",
        "--part",
        "plate",
        "--out",
        &d("so101.scad"),
    ]);
    assert!(out.contains("part plate, mount so101"), "{out}");
    assert!(out.contains("pattern frame: the fixed jaw's tip"), "{out}");
    let scad = std::fs::read_to_string(d("so101.scad")).unwrap();
    assert!(scad.contains("\npart = \"plate\";") && scad.contains("\njaw_width = "));
    assert!(scad.contains("module spheres()") && scad.contains("Nominal pattern file entries"));
    // The default description written beside it carries the mount's nominal pose.
    let spec = PatternSpec::load(&dir.path().join("so101.toml")).unwrap();
    let (pose, tool) = PatternMount::So101
        .nominal_pose(&PatternSpec::default())
        .unwrap();
    assert_eq!(spec.flange_from_pattern, pose);
    assert_eq!(spec.tool_point_in_flange_mm, tool);
    assert_eq!(spec.centres_mm, PatternSpec::default().centres_mm);
    // A given description is used as it is; a pose unlike the mount's nominal one is pointed out.
    let out = ok(&[
        "pattern",
        "--pattern",
        &d("so101.toml"),
        "--mount",
        "manus",
        "--out",
        &d("manus.scad"),
    ]);
    assert!(
        out.contains("part all, mount manus") && out.contains("note:"),
        "{out}"
    );
    assert!(!dir.path().join("manus.toml").exists());
    let scad = std::fs::read_to_string(d("manus.scad")).unwrap();
    assert!(scad.contains("\npart = \"all\";") && scad.contains("\ntab_width = "));
    let bad = armcal(&["pattern", "--mount", "ur5", "--out", &d("x.scad")]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("so101") && err.contains("manus"), "{err}");
}

/// Arms with real-arm physics: `calibrate` with no term flags says which terms it freed, and the
/// geometry-only formats (URDF, Manus) export the calibrated model's geometric stand-in and say what
/// they lose.
#[test]
fn default_calibration_chooses_its_terms_and_geometric_exports_say_what_they_lose() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    ok(&[
        "simulate",
        "--physics",
        "--gain-tol-percent",
        "1",
        "--robots",
        "1",
        "--n",
        "150",
        "--out",
        &d("sim"),
    ]);
    let text = ok(&[
        "calibrate",
        "--model",
        "manus",
        "--train",
        &d("sim/robot1/train.csv"),
        "--test",
        &d("sim/robot1/test.csv"),
        "--out",
        &d("cal"),
    ]);
    assert!(text.contains("model chosen from the data"), "{text}");
    assert!(text.contains("servo scale (joint gains): freed"), "{text}");
    let report = std::fs::read_to_string(d("cal/report.json")).unwrap();
    assert!(report.contains("\"selection\""));
    let geometry = ok(&[
        "calibrate",
        "--model",
        "manus",
        "--train",
        &d("sim/robot1/train.csv"),
        "--terms",
        "geometry",
        "--out",
        &d("cal-geo"),
    ]);
    assert!(
        geometry.contains("freeing it would take the held-out error"),
        "{geometry}"
    );
    let urdf = ok(&[
        "export",
        "--model",
        &d("cal/model.toml"),
        "--format",
        "urdf",
        "--out",
        &d("arm.urdf"),
    ]);
    assert!(urdf.contains("not expressible in this format"), "{urdf}");
    assert!(urdf.contains("joint gains (servo scale)"), "{urdf}");
    // The stand-in loads and predicts.
    ok(&[
        "predict",
        "--model",
        &d("arm.urdf"),
        "--joints",
        &d("sim/robot1/test.csv"),
        "--out",
        &d("pred.csv"),
    ]);
}
