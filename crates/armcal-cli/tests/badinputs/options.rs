//! Absurd option values for every command, impossible requests, outputs that cannot be written,
//! and a standard output closed by its reader.

use super::{Base, Case, Expect};

const TRAIN: &str = "{B}/sim/robot1/train.csv";
const TEST: &str = "{B}/sim/robot1/test.csv";
const CAL: &[&str] = &[
    "calibrate",
    "--model",
    "manus",
    "--train",
    TRAIN,
    "--out",
    "{C}/o",
];
const SIM: &[&str] = &[
    "simulate",
    "--robots",
    "1",
    "--n",
    "10",
    "--out",
    "{C}/o/sim",
];
const PLAN: &[&str] = &[
    "plan",
    "--candidates",
    "300",
    "--max-poses",
    "3",
    "--no-early-stop",
    "--out",
    "{C}/o",
];
const GRASP: &[&str] = &[
    "grasp",
    "--calibrated",
    "{B}/cal/model.toml",
    "--truth",
    "{B}/sim/robot1/truth.toml",
    "--no-render",
    "--out",
    "{C}/o",
];

fn with(base: &[&str], extra: &[&str]) -> Vec<String> {
    base.iter().chain(extra).map(|s| s.to_string()).collect()
}

fn case(name: String, args: Vec<String>, mentions: &[&str]) -> Case {
    Case {
        args,
        ..Case::fail(name, &[], mentions)
    }
}

/// `--opt=value` for each value, each a case naming the option.
fn values(out: &mut Vec<Case>, cmd: &[&str], opt: &str, vals: &[&str]) {
    for v in vals {
        out.push(case(
            format!("opt-{}{opt}={v}", cmd[0]),
            with(cmd, &[&format!("{opt}={v}")]),
            &[opt],
        ));
    }
}

fn calibrate(out: &mut Vec<Case>) {
    values(
        out,
        CAL,
        "--sigma-mm",
        &["-1", "0", "nan", "inf", "-inf", "1e308"],
    );
    values(
        out,
        CAL,
        "--robust-scale-mm",
        &["0", "-5", "nan", "inf", "1e308"],
    );
    values(
        out,
        CAL,
        "--prior",
        &[
            "nan,1", "-3,1", "1,inf", "1,1,nan", "1,1,-1", "0,0", "1", "1,2,3,4",
        ],
    );
    values(
        out,
        CAL,
        "--base-guess",
        &[
            "1e308,0,0,0,0,0",
            "nan,0,0,0,0,0",
            "0,0,0,0,0,inf",
            "1,2,3",
            "0,0,0,1e308,0,0",
        ],
    );
    let paper = with(CAL, &["--method", "paper"]);
    let paper: Vec<&str> = paper.iter().map(String::as_str).collect();
    values(out, &paper, "--steps", &["0", "1000000000000"]);
    values(out, CAL, "--fix", &["row9.q", "no.such"]);
    out.push(case(
        "opt-calibrate-train-missing".into(),
        with(&CAL[..4], &["{C}/none.csv", "--out", "{C}/o"]),
        &["none.csv"],
    ));
    out.push(case(
        "opt-calibrate-model-unknown".into(),
        with(
            &[
                "calibrate",
                "--model",
                "nosuchmodel",
                "--train",
                TRAIN,
                "--out",
                "{C}/o",
            ],
            &[],
        ),
        &["nosuchmodel"],
    ));
    out.push(case(
        "opt-calibrate-test-missing".into(),
        with(CAL, &["--test", "{C}/none.csv"]),
        &["none.csv"],
    ));
    out.push(case(
        "opt-calibrate-truth-joints".into(),
        with(CAL, &["--test", TEST, "--truth-model", "ur5"]),
        &["--truth-model"],
    ));
    out.push(case(
        "opt-calibrate-model-joints".into(),
        vec![
            "calibrate".into(),
            "--model".into(),
            "ur5".into(),
            "--train".into(),
            TRAIN.into(),
            "--out".into(),
            "{C}/o".into(),
        ],
        &["train.csv", "q6"],
    ));
}

fn simulate(out: &mut Vec<Case>) {
    for opt in [
        "--length-tol-mm",
        "--angle-tol-deg",
        "--joint-zero-tol-deg",
        "--gain-tol-percent",
        "--base-tol-mm",
        "--base-tol-deg",
        "--deadband-deg",
        "--sigma-across-mm",
        "--sigma-along-mm",
    ] {
        values(out, SIM, opt, &["nan", "inf", "-1", "1e308"]);
    }
    values(out, SIM, "--outliers", &["1.5", "-0.1", "nan"]);
    values(out, SIM, "--robots", &["0", "100000000000"]);
    values(out, SIM, "--n", &["0", "100000000000"]);
    values(out, SIM, "--camera-mm", &["1e308,0,0", "nan,0,0", "1,2"]);
    values(out, SIM, "--gain-tol-percent", &["150"]);
    values(out, SIM, "--bench", &["{C}/nobench.toml"]);
}

fn plan_capture_grasp(out: &mut Vec<Case>) {
    values(out, PLAN, "--candidates", &["0", "1000000000000"]);
    values(out, PLAN, "--max-poses", &["0", "1000000000000"]);
    values(out, PLAN, "--model", &["nosuchmodel"]);
    values(out, GRASP, "--attempts", &["0", "1000000000000"]);
    values(out, GRASP, "--model", &["ur5"]);
    let cap = &[
        "capture",
        "--plan",
        "{B}/p/plan.csv",
        "--session",
        "{C}/sess",
        "--no-render",
    ];
    values(out, cap, "--model", &["nosuchmodel"]);
    out.push(case(
        "opt-capture-model-joints".into(),
        with(cap, &["--model", "ur5"]),
        &["plan.csv", "6 joints"],
    ));
    values(out, cap, "--plan", &["{C}/none.csv"]);
    out.push(case(
        "opt-capture-resume-nothing".into(),
        with(&["capture", "--session", "{C}/sess", "--resume"], &[]),
        &["sess"],
    ));
    out.push(case(
        "opt-capture-real-without-file".into(),
        with(&["capture", "--rig", "real", "--session", "{C}/sess"], &[]),
        &["--rig-file"],
    ));
    out.push(case(
        "opt-report-missing".into(),
        with(&["report", "{C}/none"], &[]),
        &["none"],
    ));
    out.push(case(
        "opt-report-no-json".into(),
        with(&["report", "{C}/o"], &[]),
        &["report.json"],
    ));
    let demo = &["demo", "--out", "{C}/o/demo"];
    values(out, demo, "--arms", &["0", "100000000000"]);
    values(out, demo, "--n", &["0", "100000000000"]);
    values(out, demo, "--frames", &["100000000000"]);
}

fn ik_export(out: &mut Vec<Case>) {
    let ik = &["ik", "--model", "manus"];
    for t in [
        "10000,0,0",
        "0,0,-5000",
        "1e308,0,0",
        "nan,0,0",
        "1,2",
        "0,0,0,0",
    ] {
        out.push(case(
            format!("opt-ik-target={t}"),
            with(ik, &[&format!("--target-mm={t}")]),
            &["--target-mm"],
        ));
    }
    out.push(case(
        "opt-ik-down-unreachable".into(),
        with(ik, &["--target-mm=900,0,10", "--down"]),
        &["reach"],
    ));
    let exp = &[
        "export",
        "--model",
        "{B}/cal/model.toml",
        "--out",
        "{C}/o/export.out",
    ];
    out.push(case(
        "opt-export-manus-no-nominal".into(),
        with(exp, &["--format", "manus"]),
        &["--nominal"],
    ));
    out.push(case(
        "opt-export-lerobot-no-base".into(),
        with(exp, &["--format", "lerobot", "--nominal", "manus"]),
        &["--lerobot-base"],
    ));
    out.push(case(
        "opt-export-nominal-joints".into(),
        with(exp, &["--format", "manus", "--nominal", "ur5"]),
        &["joint"],
    ));
    let board = &["board", "--out", "{C}/o/none/board.svg"];
    out.push(case(
        "opt-board-out-missing-dir".into(),
        with(board, &[]),
        &["board"],
    ));
}

fn vision_opts(out: &mut Vec<Case>) {
    let detect = &[
        "detect",
        "--camera",
        "{B}/s/camera.yaml",
        "--board",
        "{B}/s/board.toml",
        "--pattern",
        "{B}/s/pattern.toml",
        "--out",
        "{C}/o/detections.jsonl",
    ];
    out.push(case(
        "opt-detect-missing-image".into(),
        with(detect, &["{C}/nope.png"]),
        &["nope.png"],
    ));
    out.push(case(
        "opt-detect-camera-missing".into(),
        with(
            &[
                "detect",
                "--camera",
                "{C}/nocam.yaml",
                "--board",
                "{B}/s/board.toml",
                "--pattern",
                "{B}/s/pattern.toml",
                "--out",
                "{C}/o/detections.jsonl",
                "{B}/s/frames",
            ],
            &[],
        ),
        &["nocam.yaml"],
    ));
}

/// Outputs that cannot be written: every earlier output must stay as it was.
fn clobbers(out: &mut Vec<Case>) {
    out.push(
        case(
            "clobber-calibrate-report".into(),
            with(CAL, &[]),
            &["report.json"],
        )
        .dir("o/report.json"),
    );
    out.push(
        case(
            "clobber-calibrate-residuals".into(),
            with(CAL, &["--test", TEST]),
            &["residuals.json"],
        )
        .dir("o/residuals.json"),
    );
    out.push(case("clobber-plan-json".into(), with(PLAN, &[]), &["plan.json"]).dir("o/plan.json"));
    out.push(
        case(
            "clobber-simulate-test".into(),
            with(SIM, &[]),
            &["test.csv"],
        )
        .dir("o/sim/robot1/test.csv"),
    );
    out.push(
        case(
            "clobber-board-svg".into(),
            with(&["board", "--out", "{C}/o/board.svg"], &[]),
            &["board.svg"],
        )
        .dir("o/board.svg"),
    );
    out.push(
        case(
            "clobber-pattern-scad".into(),
            with(&["pattern", "--out", "{C}/o/pattern.scad"], &[]),
            &["pattern.scad"],
        )
        .dir("o/pattern.scad"),
    );
}

fn closed_stdout(out: &mut Vec<Case>) {
    let cmds: Vec<(&str, Vec<String>)> = vec![
        ("calibrate", with(CAL, &["--test", TEST])),
        ("simulate", with(SIM, &[])),
        (
            "predict",
            with(
                &[
                    "predict",
                    "--model",
                    "manus",
                    "--joints",
                    TRAIN,
                    "--out",
                    "{C}/o/pred.csv",
                ],
                &[],
            ),
        ),
        (
            "ik",
            with(&["ik", "--model", "manus", "--target-mm", "150,0,150"], &[]),
        ),
        ("plan", with(PLAN, &[])),
    ];
    for (name, args) in cmds {
        out.push(Case {
            expect: Expect::ClosedStdout,
            ..case(format!("pipe-{name}"), args, &[])
        });
    }
}

/// Every option case.
pub fn cases(_base: &Base) -> Vec<Case> {
    let mut out = Vec::new();
    calibrate(&mut out);
    simulate(&mut out);
    plan_capture_grasp(&mut out);
    ik_export(&mut out);
    vision_opts(&mut out);
    clobbers(&mut out);
    closed_stdout(&mut out);
    out
}
