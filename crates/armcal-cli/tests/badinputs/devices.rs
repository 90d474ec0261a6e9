//! Bad files of the vision and hardware side: camera intrinsics, boards, patterns, images, benches,
//! rig files and Manus servo tables, LeRobot calibrations, reports and session logs.

use super::files::{DETECT_OUT, TOML_BAD, YAML_BAD, args, field_cases};
use super::mutate::{self, number_fields};
use super::{Base, Case};

pub(super) fn vision_cases(base: &Base, out: &mut Vec<Case>) {
    let cam = base.text("s/camera.yaml");
    let detect_cam = args(&[
        &[
            "detect",
            "--camera",
            "{C}/cam.yaml",
            "--board",
            "{B}/s/board.toml",
            "--pattern",
            "{B}/s/pattern.toml",
        ],
        DETECT_OUT,
    ]);
    field_cases(
        out,
        "camera-yaml",
        "cam.yaml",
        &cam,
        ':',
        YAML_BAD,
        &[],
        &|_| detect_cam.clone(),
    );
    for key in ["image_width", "width"] {
        if cam.contains(key) {
            let f = number_fields(&cam, ':').into_iter().find(|f| f.key == key);
            if let Some(f) = f {
                let big = mutate::replace(&cam, &f, "100000");
                let g = number_fields(&big, ':')
                    .into_iter()
                    .find(|g| g.key.contains("height"));
                let big = g.map_or(big.clone(), |g| mutate::replace(&big, &g, "100000"));
                out.push(
                    Case::fail(
                        "camera-yaml-100000x100000",
                        &detect_cam,
                        &["cam.yaml", "640"],
                    )
                    .file("cam.yaml", big),
                );
            }
        }
    }
    for (what, t) in [("alias-bomb", mutate::yaml_alias_bomb()), ("deep", mutate::yaml_deep(100_000)), ("xml-truncated", "<?xml version=\"1.0\"?>\n<opencv_storage><camera_matrix type_id=\"opencv-matrix\"><rows>3</rows>".to_string()), ("xml-nan", "<?xml version=\"1.0\"?>\n<opencv_storage><image_width>640</image_width><image_height>480</image_height><camera_matrix type_id=\"opencv-matrix\"><rows>3</rows><cols>3</cols><dt>d</dt><data>nan 0 320 0 500 240 0 0 1</data></camera_matrix></opencv_storage>\n".to_string()), ("xml-deep", mutate::xml_deep(100_000))] {
        out.push(Case::fail(format!("camera-{what}"), &detect_cam, &["cam.yaml"]).file("cam.yaml", t));
    }
    let board = base.text("s/board.toml");
    let board_cmds = [
        args(&[
            &[
                "detect",
                "--camera",
                "{B}/s/camera.yaml",
                "--board",
                "{C}/b.toml",
                "--pattern",
                "{B}/s/pattern.toml",
            ],
            DETECT_OUT,
        ]),
        args(&[&["board", "--board", "{C}/b.toml", "--out", "{C}/o/board.svg"]]),
        args(&[&[
            "camera",
            "calibrate",
            "--board",
            "{C}/b.toml",
            "--out",
            "{C}/o/cam.yaml",
            "{B}/s/frames",
        ]]),
    ];
    field_cases(out, "board", "b.toml", &board, '=', TOML_BAD, &[], &|i| {
        board_cmds[i % 3].clone()
    });
    for (i, (key, v)) in [
        ("squares_x", "0"),
        ("squares_y", "100000"),
        ("square_length_m", "0"),
        ("square_length_m", "-0.04"),
        ("marker_length_m", "0.5"),
        ("marker_length_m", "0"),
    ]
    .into_iter()
    .enumerate()
    {
        let f = number_fields(&board, '=')
            .into_iter()
            .find(|f| f.key == key)
            .unwrap();
        out.push(
            Case::fail(
                format!("board-{key}={v}"),
                &board_cmds[i % 3],
                &["b.toml", key],
            )
            .file("b.toml", mutate::replace(&board, &f, v)),
        );
    }
    let pattern = base.text("s/pattern.toml");
    let pattern_cmds = [
        args(&[
            &[
                "detect",
                "--camera",
                "{B}/s/camera.yaml",
                "--board",
                "{B}/s/board.toml",
                "--pattern",
                "{C}/pt.toml",
            ],
            DETECT_OUT,
        ]),
        args(&[&[
            "pattern",
            "--pattern",
            "{C}/pt.toml",
            "--out",
            "{C}/o/pattern.scad",
        ]]),
    ];
    field_cases(
        out,
        "pattern",
        "pt.toml",
        &pattern,
        '=',
        TOML_BAD,
        &[],
        &|i| pattern_cmds[i % 2].clone(),
    );
    for (i, (key, v)) in [
        ("hue_min_deg", "500"),
        ("hue_max_deg", "-1"),
        ("saturation_min", "1.5"),
        ("value_min", "-0.5"),
        ("sphere_diameter_mm", "0"),
        ("sphere_diameter_mm", "-20"),
    ]
    .into_iter()
    .enumerate()
    {
        let f = number_fields(&pattern, '=')
            .into_iter()
            .find(|f| f.key == key)
            .unwrap();
        out.push(
            Case::fail(
                format!("pattern-{key}={v}"),
                &pattern_cmds[i % 2],
                &["pt.toml", key],
            )
            .file("pt.toml", mutate::replace(&pattern, &f, v)),
        );
    }
    let images: Vec<(&str, Vec<u8>)> = vec![
        ("empty", Vec::new()),
        ("truncated", base.first_frame()[..600].to_vec()),
        ("huge-declared", mutate::png_with_size(100_000, 100_000)),
        ("zero-size", mutate::png_with_size(0, 0)),
        ("garbage", mutate::garbage(5000, 5)),
        (
            "jpeg-header",
            vec![0xFF, 0xD8, 0xFF, 0xE0, 0, 16, b'J', b'F', b'I', b'F', 0],
        ),
    ];
    for (what, bytes) in images {
        let detect = args(&[&[
            "detect",
            "--camera",
            "{B}/s/camera.yaml",
            "--board",
            "{B}/s/board.toml",
            "--pattern",
            "{B}/s/pattern.toml",
            "--out",
            "{C}/o/detections.jsonl",
            "{C}/img/f.png",
        ]]);
        out.push(
            Case::fail(format!("image-detect-{what}"), &detect, &["f.png"])
                .file("img/f.png", bytes.clone()),
        );
        let camcal = args(&[&[
            "camera",
            "calibrate",
            "--board",
            "{B}/s/board.toml",
            "--out",
            "{C}/o/cam.yaml",
            "{C}/img",
        ]]);
        out.push(
            Case::fail(format!("image-camcal-{what}"), &camcal, &["f.png"])
                .file("img/f.png", bytes),
        );
    }
    let empty_dir = args(&[&[
        "detect",
        "--camera",
        "{B}/s/camera.yaml",
        "--board",
        "{B}/s/board.toml",
        "--pattern",
        "{B}/s/pattern.toml",
        "--out",
        "{C}/o/detections.jsonl",
        "{C}/nothing",
    ]]);
    out.push(Case::fail("image-empty-folder", &empty_dir, &["nothing"]).dir("nothing"));
    let camcal_empty = args(&[&[
        "camera",
        "calibrate",
        "--board",
        "{B}/s/board.toml",
        "--out",
        "{C}/o/cam.yaml",
        "{C}/nothing",
    ]]);
    out.push(Case::fail("image-camcal-empty-folder", &camcal_empty, &["nothing"]).dir("nothing"));
}

pub(super) fn bench_cases(base: &Base, out: &mut Vec<Case>) {
    let bench = base.text("s/bench.toml");
    let cmds = [
        args(&[&[
            "plan",
            "--bench",
            "{C}/bench.toml",
            "--candidates",
            "300",
            "--max-poses",
            "3",
            "--no-early-stop",
            "--out",
            "{C}/o",
        ]]),
        args(&[&[
            "simulate",
            "--bench",
            "{C}/bench.toml",
            "--robots",
            "1",
            "--n",
            "10",
            "--out",
            "{C}/o/sim",
        ]]),
        args(&[&[
            "capture",
            "--bench",
            "{C}/bench.toml",
            "--plan",
            "{B}/p/plan.csv",
            "--session",
            "{C}/sess",
            "--no-render",
        ]]),
    ];
    field_cases(
        out,
        "bench",
        "bench.toml",
        &bench,
        '=',
        &["nan", "inf", "1e308", "-1e308"],
        &[],
        &|i| cmds[i % 3].clone(),
    );
}

/// A valid five-joint Feetech rig file (the port does not exist: a valid file fails only there).
fn rig_text() -> String {
    let mut rig = String::from(
        "max_speed_rad_s = 2.0\n\n[bus]\nprotocol = \"feetech\"\nport = \"{C}/no-such-port\"\nbaud = 1000000\n\n[camera]\nframes_dir = \"{B}/s/frames\"\n\n[vision]\nintrinsics = \"{B}/s/camera.yaml\"\nboard = \"{B}/s/board.toml\"\npattern = \"{B}/s/pattern.toml\"\n",
    );
    for id in 1..=5 {
        rig.push_str(&format!(
            "\n[[joints]]\nid = {id}\nmap = {{ zero_ticks = 2048.0, direction = \"forward\", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }}\n"
        ));
    }
    rig
}

const SERVOS: &str = "motors:\n  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}\n  - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}\n  - {id: 19, min: 200, max: 3900, center: 2000, factor: 0.0009}\n  - {id: 20, min: 200, max: 3900, center: 2000, factor: 0.0009}\n  - {id: 21, min: 200, max: 3900, center: 2000, factor: 0.0009}\n";

pub(super) fn rig_cases(out: &mut Vec<Case>) {
    let rig = rig_text();
    let capture = args(&[&[
        "capture",
        "--rig",
        "real",
        "--rig-file",
        "{C}/rig.toml",
        "--plan",
        "{B}/p/plan.csv",
        "--session",
        "{C}/sess",
    ]]);
    let grasp = args(&[&[
        "grasp",
        "--rig",
        "real",
        "--rig-file",
        "{C}/rig.toml",
        "--calibrated",
        "{B}/cal/model.toml",
        "--no-prompt",
        "--attempts",
        "1",
    ]]);
    let pick = |i: usize| {
        if i % 4 == 3 {
            grasp.clone()
        } else {
            capture.clone()
        }
    };
    field_cases(out, "rig", "rig.toml", &rig, '=', TOML_BAD, &[], &pick);
    for (i, (key, v)) in [
        ("baud", "0"),
        ("baud", "-1"),
        ("max_speed_rad_s", "0"),
        ("max_speed_rad_s", "-1"),
        ("ticks_per_rad", "0"),
        ("min_ticks", "-1"),
        ("max_ticks", "70000"),
    ]
    .into_iter()
    .enumerate()
    {
        let f = number_fields(&rig, '=')
            .into_iter()
            .find(|f| f.key == key)
            .unwrap();
        out.push(
            Case::fail(format!("rig-{key}={v}"), &pick(i), &["rig.toml", key])
                .file("rig.toml", mutate::replace(&rig, &f, v)),
        );
    }
    let structural = [
        (
            "three-joints",
            rig.split("\n[[joints]]")
                .take(4)
                .collect::<Vec<_>>()
                .join("\n[[joints]]"),
            "joint",
        ),
        (
            "unknown-protocol",
            rig.replace("\"feetech\"", "\"carrier-pigeon\""),
            "protocol",
        ),
        (
            "ticks-reversed",
            rig.replacen(
                "min_ticks = 0, max_ticks = 4095",
                "min_ticks = 4000, max_ticks = 100",
                1,
            ),
            "min_ticks",
        ),
        ("dup-id", rig.replacen("id = 2", "id = 1", 1), "id"),
        ("id-300", rig.replacen("id = 2", "id = 300", 1), "id"),
        (
            "baud-odd",
            rig.replace("baud = 1000000", "baud = 12345"),
            "baud",
        ),
        ("no-bus", rig.replace("[bus]", "[bux]"), "bus"),
    ];
    for (i, (what, t, m)) in structural.into_iter().enumerate() {
        out.push(Case::fail(format!("rig-{what}"), &pick(i), &["rig.toml", m]).file("rig.toml", t));
    }
    let start = rig.find("[[joints]]").unwrap_or(rig.len());
    let os_rig = format!(
        "servo_table = \"servos.yaml\"\n{}",
        rig[..start]
            .replace("protocol = \"feetech\"", "protocol = \"openservo\"")
            .replace("baud = 1000000\n", "")
    );
    field_cases(
        out,
        "servo-yaml",
        "servos.yaml",
        SERVOS,
        ':',
        &[".nan", ".inf", "1e308", "-1e308"],
        &[("rig.toml", os_rig.clone())],
        &pick,
    );
    for (i, (what, t)) in [
        ("alias-bomb", mutate::yaml_alias_bomb()),
        ("deep", mutate::yaml_deep(100_000)),
        (
            "min-above-max",
            SERVOS.replacen("min: 164, max: 3920", "min: 3920, max: 164", 1),
        ),
        (
            "two-motors",
            SERVOS.lines().take(3).collect::<Vec<_>>().join("\n"),
        ),
    ]
    .into_iter()
    .enumerate()
    {
        out.push(
            Case::fail(format!("servo-yaml-{what}"), &pick(i), &["servos.yaml"])
                .file("servos.yaml", t)
                .file("rig.toml", os_rig.clone()),
        );
    }
}

pub(super) fn other_file_cases(base: &Base, out: &mut Vec<Case>) {
    let lerobot = args(&[&[
        "export",
        "--model",
        "{B}/cal/model.toml",
        "--format",
        "lerobot",
        "--nominal",
        "so101",
        "--lerobot-base",
        "{C}/lr.json",
        "--out",
        "{C}/o/export.out",
    ]]);
    for (what, t) in [
        ("empty", ""),
        (
            "garbage",
            "{\"shoulder_pan\": {\"id\": 1, \"drive_mode\": 0, \"homing_offset\": NaN",
        ),
        ("wrong-types", "{\"shoulder_pan\": 5}"),
    ] {
        out.push(Case::fail(format!("lerobot-{what}"), &lerobot, &["lr.json"]).file("lr.json", t));
    }
    let report = args(&[&["report", "{C}/rep"]]);
    let rep = base.text("cal/report.json");
    for (what, t) in [
        ("empty", String::new()),
        ("truncated", rep[..rep.len() / 2].to_string()),
        ("garbage", "[1,2,3]".to_string()),
        (
            "nan-mean",
            rep.replacen("\"mean_mm\": ", "\"mean_mm\": NaN, \"x\": ", 1),
        ),
    ] {
        out.push(
            Case::fail(format!("report-{what}"), &report, &["report.json"])
                .file("rep/report.json", t),
        );
    }
    out.push(Case::fail("report-empty-folder", &report, &["report.json"]).dir("rep"));
    let log = args(&[&[
        "capture",
        "--session",
        "{C}/sess",
        "--resume",
        "--no-render",
    ]]);
    out.push(
        Case::fail("session-plan-missing", &log, &["plan.csv"])
            .file("sess/session.jsonl", "garbage\n"),
    );
}
