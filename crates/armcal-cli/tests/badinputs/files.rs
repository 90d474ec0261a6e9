//! Bad files: every reader's format mutated, fed to the commands that read it.

use super::mutate::{self, Csv, number_fields};
use super::{Base, Case};

/// Bad values for a number in a CSV cell.
const CSV_BAD: &[&str] = &["NaN", "inf", "-inf", "1e308", "-1e308", "abc", ""];
/// Bad values for a number in a TOML file.
const TOML_BAD: &[&str] = &["nan", "inf", "1e308", "-1e308"];
/// Bad values for a number in a YAML file.
const YAML_BAD: &[&str] = &[".nan", ".inf", "1e308", "-1e308"];

const CALIBRATE: &[&str] = &["calibrate", "--model", "manus", "--out", "{C}/o"];
const TRAIN: &str = "{B}/sim/robot1/train.csv";
const DETECT_OUT: &[&str] = &["--out", "{C}/o/detections.jsonl", "{B}/s/frames"];

fn args(parts: &[&[&str]]) -> Vec<&'static str> {
    parts
        .iter()
        .flat_map(|p| p.iter())
        .map(|s| &*Box::leak(s.to_string().into_boxed_str()))
        .collect()
}

/// The commands that read a model file `{C}/<file>`, by index.
fn model_cmd(i: usize, file: &str) -> Vec<&'static str> {
    let m = &*Box::leak(format!("{{C}}/{file}").into_boxed_str());
    match i % 7 {
        0 => args(&[&[
            "calibrate",
            "--model",
            m,
            "--train",
            TRAIN,
            "--out",
            "{C}/o",
        ]]),
        1 => args(&[&[
            "predict",
            "--model",
            m,
            "--joints",
            TRAIN,
            "--out",
            "{C}/o/pred.csv",
        ]]),
        2 => args(&[&[
            "simulate",
            "--model",
            m,
            "--robots",
            "1",
            "--n",
            "10",
            "--out",
            "{C}/o/sim",
        ]]),
        3 => args(&[&[
            "plan",
            "--model",
            m,
            "--candidates",
            "300",
            "--max-poses",
            "3",
            "--no-early-stop",
            "--out",
            "{C}/o",
        ]]),
        4 => args(&[&["ik", "--model", m, "--target-mm", "150,0,150"]]),
        5 => args(&[&[
            "export",
            "--model",
            m,
            "--format",
            "urdf",
            "--out",
            "{C}/o/export.out",
        ]]),
        _ => args(&[&[
            "calibrate",
            "--model",
            "manus",
            "--train",
            TRAIN,
            "--truth-model",
            m,
            "--test",
            "{B}/sim/robot1/test.csv",
            "--out",
            "{C}/o",
        ]]),
    }
}

fn csv_cases(base: &Base, out: &mut Vec<Case>) {
    let data = Csv::parse(&base.text("sim/robot1/train.csv"));
    let targets: [(&str, Vec<&str>, Vec<&str>); 3] = [
        (
            "train",
            args(&[CALIBRATE, &["--train", "{C}/train.csv"]]),
            data.header
                .iter()
                .map(|s| &*Box::leak(s.clone().into_boxed_str()))
                .collect(),
        ),
        (
            "test",
            args(&[CALIBRATE, &["--train", TRAIN, "--test", "{C}/test.csv"]]),
            vec!["q2", "x", "z"],
        ),
        (
            "joints",
            args(&[&[
                "predict",
                "--model",
                "manus",
                "--joints",
                "{C}/joints.csv",
                "--out",
                "{C}/o/pred.csv",
            ]]),
            vec!["q1", "q3", "q5"],
        ),
    ];
    for (name, cmd, cols) in &targets {
        let file = format!("{name}.csv");
        for (k, col) in cols.iter().enumerate() {
            if !(col.starts_with('q') || matches!(*col, "x" | "y" | "z")) {
                continue;
            }
            let c = data.col(col);
            for v in CSV_BAD {
                let row = (k * 7 + v.len()) % data.rows.len();
                out.push(
                    Case::fail(format!("csv-{name}-{col}={v}"), cmd, &[&file, col])
                        .file(&file, data.with_cell(row, c, v)),
                );
            }
        }
        let q1 = data.col("q1");
        let x = data.col("x");
        let n_q = data
            .header
            .iter()
            .filter(|h| h.starts_with('q') && h.len() == 2)
            .count();
        let (short, long) = (format!("{file}:3|line 3"), format!("{file}:4|line 4"));
        let structural: Vec<(&str, String, Vec<&str>)> = vec![
            ("empty", String::new(), vec![&file]),
            ("header-only", Csv::text(&data.header, &[]), vec![&file]),
            (
                "no-header",
                data.rows.iter().map(|r| r.join(",") + "\n").collect(),
                vec![&file],
            ),
            (
                "dup-x",
                data.with_header(data.col("y"), "x"),
                vec![&file, "x"],
            ),
            (
                "dup-q1",
                data.with_header(data.col("q2"), "q1"),
                vec![&file, "q1"],
            ),
            (
                "missing-z",
                data.without_col(data.col("z")),
                vec![&file, "z"],
            ),
            (
                "missing-q-last",
                data.without_col(data.col(&format!("q{n_q}"))),
                vec![&file, "q"],
            ),
            (
                "extra-joint",
                data.with_col(q1 + n_q, &format!("q{}", n_q + 1), "0.1"),
                vec![&file, "joint"],
            ),
            (
                "short-row",
                {
                    let mut r = data.rows.clone();
                    r[1].pop();
                    Csv::text(&data.header, &r)
                },
                vec![&file, &short],
            ),
            (
                "long-row",
                {
                    let mut r = data.rows.clone();
                    r[2].push("1".into());
                    Csv::text(&data.header, &r)
                },
                vec![&file, &long],
            ),
            (
                "binary",
                String::from_utf8_lossy(&mutate::garbage(4000, 3)).into_owned(),
                vec![&file],
            ),
            (
                "x-only-header",
                format!("x\n{}\n", data.rows[0][x]),
                vec![&file],
            ),
        ];
        for (what, text, m) in structural {
            out.push(Case::fail(format!("csv-{name}-{what}"), cmd, &m).file(&file, text));
        }
    }
}

fn plan_cases(base: &Base, out: &mut Vec<Case>) {
    let plan = Csv::parse(&base.text("p/plan.csv"));
    let cmd = args(&[&[
        "capture",
        "--plan",
        "{C}/plan.csv",
        "--session",
        "{C}/sess",
        "--no-render",
    ]]);
    for col in plan.header.clone() {
        let c = plan.col(&col);
        for v in ["NaN", "inf", "1e308", "-1e308", "abc", "", "100"] {
            out.push(
                Case::fail(format!("plan-{col}={v}"), &cmd, &["plan.csv", &col])
                    .file("plan.csv", plan.with_cell(1, c, v)),
            );
        }
    }
    let n = plan.header.len();
    let structural: Vec<(&str, String, Vec<&str>)> = vec![
        ("empty", String::new(), vec!["plan.csv"]),
        (
            "header-only",
            Csv::text(&plan.header, &[]),
            vec!["plan.csv"],
        ),
        (
            "three-joints",
            Csv::parse(&plan.without_col(4)).without_col(3),
            vec!["plan.csv", "3"],
        ),
        (
            "seven-joints",
            Csv::parse(&plan.with_col(n, "q6", "0")).with_col(n + 1, "q7", "0"),
            vec!["plan.csv", "7"],
        ),
        ("dup-q1", plan.with_header(1, "q1"), vec!["plan.csv", "q1"]),
        (
            "no-header",
            plan.rows.iter().map(|r| r.join(",") + "\n").collect(),
            vec!["plan.csv"],
        ),
        (
            "short-row",
            {
                let mut r = plan.rows.clone();
                r[0].pop();
                Csv::text(&plan.header, &r)
            },
            vec!["plan.csv", "2"],
        ),
    ];
    for (what, text, m) in structural {
        out.push(Case::fail(format!("plan-{what}"), &cmd, &m).file("plan.csv", text));
    }
}

/// Every number field of `text` replaced by each of `bad`, run with `cmd_of(i)`.
fn field_cases(
    out: &mut Vec<Case>,
    family: &str,
    file: &str,
    text: &str,
    sep: char,
    bad: &[&str],
    extra_files: &[(&str, String)],
    cmd_of: &dyn Fn(usize) -> Vec<&'static str>,
) {
    let mut i = 0;
    for f in number_fields(text, sep) {
        let line = text[..f.start].matches('\n').count() + 1;
        // The field by its key, or its line (a matrix's numbers are named by the matrix).
        let field = format!("{}|line {line}", f.key);
        for v in bad {
            let mut c = Case::fail(
                format!("{family}-{}={v}", f.key),
                &cmd_of(i),
                &[file, &field],
            )
            .file(file, mutate::replace(text, &f, v));
            for (rel, t) in extra_files {
                c = c.file(rel, t.clone());
            }
            out.push(c);
            i += 1;
        }
    }
    let cut = &text[..text.len() / 2];
    let structural = [
        ("empty", String::new()),
        ("truncated", cut.to_string()),
        (
            "binary",
            String::from_utf8_lossy(&mutate::garbage(3000, 11)).into_owned(),
        ),
    ];
    for (what, t) in structural {
        let mut c = Case::fail(format!("{family}-{what}"), &cmd_of(i), &[file]).file(file, t);
        for (rel, t) in extra_files {
            c = c.file(rel, t.clone());
        }
        out.push(c);
        i += 1;
    }
}

fn model_cases(base: &Base, out: &mut Vec<Case>) {
    let toml = base.text("sim/nominal.toml");
    field_cases(
        out,
        "model-toml",
        "m.toml",
        &toml,
        '=',
        TOML_BAD,
        &[],
        &|i| model_cmd(i, "m.toml"),
    );
    let lim = mutate::number_fields(&toml, '=')
        .into_iter()
        .filter(|f| f.key.starts_with("lower") || f.key.starts_with("min"))
        .collect::<Vec<_>>();
    if let Some(f) = lim.first() {
        out.push(
            Case::fail(
                "model-toml-lower-above-upper",
                &model_cmd(0, "m.toml"),
                &["m.toml", &f.key],
            )
            .file("m.toml", mutate::replace(&toml, f, "1000")),
        );
    }
    let manus = manus_yaml_model();
    field_cases(
        out,
        "model-yaml",
        "m.yaml",
        &manus,
        ':',
        YAML_BAD,
        &[],
        &|i| model_cmd(i, "m.yaml"),
    );
    for (i, (what, t)) in [
        ("alias-bomb", mutate::yaml_alias_bomb()),
        ("deep", mutate::yaml_deep(100_000)),
        ("no-joints", "name: x\n".to_string()),
    ]
    .into_iter()
    .enumerate()
    {
        out.push(
            Case::fail(
                format!("model-yaml-{what}"),
                &model_cmd(i, "m.yaml"),
                &["m.yaml"],
            )
            .file("m.yaml", t),
        );
    }
    let urdf = base.text("manus.urdf");
    let urdf_bad: Vec<(String, String)> = vec![
        ("xyz-nan".into(), urdf.replacen("xyz=\"", "xyz=\"nan ", 2)),
        ("xyz-huge".into(), urdf.replacen("xyz=\"", "xyz=\"1e308 ", 2)),
        ("rpy-inf".into(), urdf.replacen("rpy=\"", "rpy=\"inf ", 2)),
        ("limit-nan".into(), urdf.replacen("lower=\"", "lower=\"nan\" x=\"", 1)),
        ("limit-huge".into(), urdf.replacen("upper=\"", "upper=\"1e308\" x=\"", 1)),
        ("axis-zero".into(), urdf.replacen("<axis xyz=\"", "<axis xyz=\"0 0 0\" x=\"", 1)),
        ("truncated".into(), urdf[..urdf.len() / 2].to_string()),
        ("deep".into(), mutate::xml_deep(100_000)),
        ("not-xml".into(), "robot name=x".into()),
        ("empty".into(), String::new()),
        ("entity-bomb".into(), "<?xml version=\"1.0\"?>\n<!DOCTYPE r [<!ENTITY a \"aaaaaaaaaa\"><!ENTITY b \"&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;\"><!ENTITY c \"&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;\"><!ENTITY d \"&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;\"><!ENTITY e \"&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;\"><!ENTITY f \"&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;\">]>\n<robot name=\"&f;\"/>\n".into()),
    ];
    for (i, (what, t)) in urdf_bad.into_iter().enumerate() {
        out.push(
            Case::fail(format!("urdf-{what}"), &model_cmd(i, "m.urdf"), &["m.urdf"])
                .file("m.urdf", t),
        );
    }
}

/// A five-joint Manus YAML model (millimetres and degrees).
fn manus_yaml_model() -> String {
    let mut s = String::from("name: manus-test\njoints:\n");
    for (d, a, alpha) in [
        (110.0, 0.0, 90.0),
        (0.0, 120.0, 0.0),
        (0.0, 110.0, 0.0),
        (0.0, 0.0, 90.0),
        (90.0, 0.0, 0.0),
    ] {
        s.push_str(&format!(
            "  - type: rotation\n    dh: {{theta: 0.0, alpha: {alpha}, d: {d}, a: {a}}}\n    min: -90.0\n    max: 90.0\n"
        ));
    }
    s
}

fn vision_cases(base: &Base, out: &mut Vec<Case>) {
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

fn bench_cases(base: &Base, out: &mut Vec<Case>) {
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

fn rig_cases(out: &mut Vec<Case>) {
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

fn other_file_cases(base: &Base, out: &mut Vec<Case>) {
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

/// Every bad-file case.
pub fn cases(base: &Base) -> Vec<Case> {
    let mut out = Vec::new();
    csv_cases(base, &mut out);
    plan_cases(base, &mut out);
    model_cases(base, &mut out);
    vision_cases(base, &mut out);
    bench_cases(base, &mut out);
    rig_cases(&mut out);
    other_file_cases(base, &mut out);
    out
}
