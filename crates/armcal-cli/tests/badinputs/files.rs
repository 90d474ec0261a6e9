//! Bad files: every reader's format mutated, fed to the commands that read it.

use super::mutate::{self, Csv, number_fields};
use super::{Base, Case};

/// Bad values for a number in a CSV cell.
const CSV_BAD: &[&str] = &["NaN", "inf", "-inf", "1e308", "-1e308", "abc", ""];
/// Bad values for a number in a TOML file.
pub(super) const TOML_BAD: &[&str] = &["nan", "inf", "1e308", "-1e308"];
/// Bad values for a number in a YAML file.
pub(super) const YAML_BAD: &[&str] = &[".nan", ".inf", "1e308", "-1e308"];

const CALIBRATE: &[&str] = &["calibrate", "--model", "manus", "--out", "{C}/o"];
const TRAIN: &str = "{B}/sim/robot1/train.csv";
pub(super) const DETECT_OUT: &[&str] = &["--out", "{C}/o/detections.jsonl", "{B}/s/frames"];

pub(super) fn args(parts: &[&[&str]]) -> Vec<&'static str> {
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
pub(super) fn field_cases(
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

/// Every bad-file case.
pub fn cases(base: &Base) -> Vec<Case> {
    let mut out = Vec::new();
    csv_cases(base, &mut out);
    plan_cases(base, &mut out);
    model_cases(base, &mut out);
    super::devices::vision_cases(base, &mut out);
    super::devices::bench_cases(base, &mut out);
    super::devices::rig_cases(&mut out);
    super::devices::other_file_cases(base, &mut out);
    super::camera::camera_cases(&mut out);
    out
}
