//! The HTML report, built from freshly computed calibrations of a simulated arm, and checked in headless
//! Chromium when it is installed (`tools/chromium/install.sh`; `ARMCAL_REQUIRE_CHROMIUM=1` makes its
//! absence a failure). `ARMCAL_REPORT_OUT=<dir>` keeps the page of the first test there.
#![allow(clippy::unwrap_used, clippy::panic)] // tests may: a failure is the test's verdict

use std::path::{Path, PathBuf};
use std::process::Command;

use armcal_calib::{CalibOptions, Method, evaluate};
use armcal_kinematics::{Kinematics, Model, RowGeometry, builtin};
use armcal_pipeline::PipelineError;
use armcal_pipeline::calibrate::{CalibrationReport, method_name, run, write};
use armcal_pipeline::report::{
    GRASP_JSON, REPORT_DATA_JSON, ReportData, advise, residuals_of, write_report, write_residuals,
};
use armcal_sim::{SimConfig, simulate_robot};

/// Where Debian puts Chromium; `ARMCAL_CHROMIUM` overrides it (e.g. to check the "absent" path).
const CHROMIUM: &str = "/usr/bin/chromium";

fn chromium() -> PathBuf {
    std::env::var_os("ARMCAL_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(CHROMIUM))
}

/// Calibrates one simulated Manus arm with each method into `dir/arm1-<method>/`, with residuals.
fn calibrate_into(dir: &Path, n: usize, methods: &[Method]) -> Vec<CalibrationReport> {
    calibrate_with_truth(dir, n, methods).0
}

fn calibrate_with_truth(
    dir: &Path,
    n: usize,
    methods: &[Method],
) -> (Vec<CalibrationReport>, Model) {
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        n_train: n,
        n_test: n,
        ..SimConfig::default()
    };
    let robot = simulate_robot(&nominal, &cfg, 0).unwrap();
    let floor = evaluate(&Kinematics::new(&robot.truth).unwrap(), &robot.test).unwrap();
    let mut reports = Vec::new();
    for &method in methods {
        let opts = CalibOptions {
            method,
            ..CalibOptions::default()
        };
        let mut rep = run(&nominal, &robot.train, Some(&robot.test), &opts).unwrap();
        rep.noise_floor = Some(floor);
        let sub = dir.join(format!("arm1-{}", method_name(method)));
        write(&rep, &sub).unwrap();
        let res = residuals_of(&nominal, &rep.calibration.model, &robot.test, "test").unwrap();
        // The residuals must agree with the report's own statistics.
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let test = rep.test.unwrap();
        assert!((mean(&res.after_mm) - test.after.mean_mm).abs() < 1e-9);
        assert!((mean(&res.before_mm) - test.before.mean_mm).abs() < 1e-9);
        write_residuals(&sub, &res).unwrap();
        reports.push(rep);
    }
    (reports, robot.truth)
}

fn out_dir() -> (Option<tempfile::TempDir>, PathBuf) {
    match std::env::var_os("ARMCAL_REPORT_OUT") {
        Some(d) => {
            let p = PathBuf::from(d);
            std::fs::create_dir_all(&p).unwrap();
            (None, p)
        }
        None => {
            let t = tempfile::tempdir().unwrap();
            let p = t.path().to_path_buf();
            (Some(t), p)
        }
    }
}

/// Runs headless Chromium on the page and returns the DOM, or `None` if Chromium is not installed.
fn dump_dom(page: &Path) -> Option<String> {
    let chromium = chromium();
    if !chromium.exists() {
        let msg = format!(
            "{} not found: the HTML report was not checked in a browser (run tools/chromium/install.sh)",
            chromium.display()
        );
        if std::env::var("ARMCAL_REQUIRE_CHROMIUM").as_deref() == Ok("1") {
            panic!("{msg}, and ARMCAL_REQUIRE_CHROMIUM=1");
        }
        eprintln!("{msg}");
        return None;
    }
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let out = Command::new(&chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(String::from_utf8_lossy(&out.stdout).into_owned())
}

#[test]
fn report_of_fresh_calibrations_renders_in_chromium() {
    let (_keep, dir) = out_dir();
    let reports = calibrate_into(&dir, 200, &[Method::Paper, Method::Lm]);
    let page = write_report(&dir).unwrap();
    assert_eq!(page, dir.join("report.html"));
    let html = std::fs::read_to_string(&page).unwrap();
    for needle in [
        "id=\"table1\"",
        "What to do next",
        "id=\"figure4\"",
        "arm1-paper",
        "arm1-lm",
        "Parameters",
        "<svg",
    ] {
        assert!(html.contains(needle), "report.html lacks {needle}");
    }
    assert!(
        !html.contains("NaN") && !html.contains(">inf") && !html.contains(" inf "),
        "a number did not format"
    );
    // Self-contained: nothing loaded from elsewhere (the SVG namespace URI is a name, not a fetch).
    for fetch in [
        "src=\"http",
        "href=\"http",
        "url(",
        "@import",
        "<script",
        "<link",
    ] {
        assert!(
            !html.contains(fetch),
            "the page must load nothing ({fetch})"
        );
    }
    assert!(
        !html.contains("id=\"table2\""),
        "no grasp.json, so no Table 2"
    );
    // Table 1 shows the calibrated test error of each report as computed.
    for r in &reports {
        let t = r.test.unwrap().after;
        assert!(html.contains(&format!("{:.2} ± {:.2}", t.mean_mm, t.std_mm)));
    }
    // Plot files beside the page, the data it was made from, and one residual plot set per run.
    for stem in [
        "figure4",
        "arm1-lm-figure5",
        "arm1-paper-histogram",
        "arm1-lm-joints",
        "arm1-lm-params-mm",
    ] {
        for ext in ["svg", "png"] {
            let p = dir.join("plots").join(format!("{stem}.{ext}"));
            assert!(
                p.metadata().map(|m| m.len() > 1000).unwrap_or(false),
                "{} missing or empty",
                p.display()
            );
        }
    }
    let data: ReportData =
        serde_json::from_str(&std::fs::read_to_string(dir.join(REPORT_DATA_JSON)).unwrap())
            .unwrap();
    assert_eq!(data.runs.len(), 2);
    assert!(data.runs.iter().all(|r| r.residuals.is_some()));

    if let Some(dom) = dump_dom(&page) {
        for needle in [
            "id=\"table1\"",
            "<table",
            "armcal calibration report",
            "id=\"next\"",
            "<svg",
        ] {
            assert!(dom.contains(needle), "the DOM lacks {needle}");
        }
        assert!(
            !dom.contains("ERR_") && !dom.contains("neterror"),
            "chromium showed an error page"
        );
        assert_eq!(
            dom.matches("<svg").count(),
            html.matches("<svg").count(),
            "every inline plot parsed"
        );
    }
}

#[test]
fn grasp_json_becomes_table_2() {
    let dir = tempfile::tempdir().unwrap();
    calibrate_into(dir.path(), 60, &[Method::Lm]);
    let grasp =
        r#"{"arms":[{"arm":1,"nominal_successes":69,"calibrated_successes":99,"attempts":100}]}"#;
    std::fs::write(dir.path().join(GRASP_JSON), grasp).unwrap();
    let html = std::fs::read_to_string(write_report(dir.path()).unwrap()).unwrap();
    assert!(html.contains("id=\"table2\""));
    assert!(html.contains("<td class=\"l\">1</td><td>69</td><td>99</td><td>100</td>"));
}

#[test]
fn a_folder_without_reports_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(
        write_report(dir.path()),
        Err(PipelineError::Report { .. })
    ));
}

#[test]
fn a_large_joint_zero_correction_says_which_servo_to_re_zero() {
    let dir = tempfile::tempdir().unwrap();
    let mut rep = calibrate_into(dir.path(), 60, &[Method::Lm]).remove(0);
    for p in rep.parameters.iter_mut().filter(|p| p.unit == "deg") {
        p.correction = 0.0;
    }
    let p = rep
        .parameters
        .iter_mut()
        .find(|p| p.name == "row3.theta" && p.estimated)
        .unwrap();
    p.correction = 2.9;
    let texts: Vec<String> = advise(&rep).into_iter().map(|a| a.text).collect();
    assert!(texts.iter().any(|t| t.starts_with("joint 3 zero is off by +2.9°") && t.contains("re-zero servo 3")), "{texts:?}");
    assert!(
        !texts.iter().any(|t| t.starts_with("joint 2 zero")),
        "{texts:?}"
    );
}

fn theta(m: &Model, row: usize) -> f64 {
    match &m.rows[row].geometry {
        RowGeometry::Dh(d) => d.theta,
        RowGeometry::Rigid(_) => f64::NAN,
    }
}

#[test]
fn re_zero_advice_matches_the_simulated_truth() {
    let dir = tempfile::tempdir().unwrap();
    let (reports, truth) = calibrate_with_truth(dir.path(), 300, &[Method::Lm]);
    let rep = &reports[0];
    let nominal = builtin("manus").unwrap();
    let texts: Vec<String> = advise(rep).into_iter().map(|a| a.text).collect();
    let mut checked = 0;
    for t in texts
        .iter()
        .filter(|t| t.starts_with("joint ") && t.contains("re-zero") && !t.contains("stands for"))
    {
        // "joint J zero is off by +X.X° (rowR.theta): …"
        let row: usize = t
            .split("(row")
            .nth(1)
            .unwrap()
            .split('.')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let said: f64 = t
            .split("off by ")
            .nth(1)
            .unwrap()
            .split('°')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let true_deg = (theta(&truth, row - 1) - theta(&nominal, row - 1)).to_degrees();
        eprintln!("{t}  [true offset {true_deg:+.2}°]");
        assert!(
            (said - true_deg).abs() < 0.5,
            "advised {said:+.1}° but the simulated servo is off by {true_deg:+.2}°"
        );
        checked += 1;
    }
    assert!(
        checked > 0,
        "the simulated arm has joint-zero errors up to ±3.5°, yet no servo was named: {texts:?}"
    );
}

#[test]
fn overfitting_and_non_convergence_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut rep = calibrate_into(dir.path(), 60, &[Method::Lm]).remove(0);
    let texts =
        |r: &CalibrationReport| -> Vec<String> { advise(r).into_iter().map(|a| a.text).collect() };
    let before = texts(&rep);
    assert!(
        !before
            .iter()
            .any(|t| t.contains("overfits") || t.contains("without converging")),
        "{before:?}"
    );
    let mut test = rep.test.unwrap();
    test.after.mean_mm = 3.0 * rep.train.after.mean_mm + 1.0;
    rep.test = Some(test);
    rep.calibration.solver.termination = armcal_calib::Termination::MaxIterations;
    let after = texts(&rep);
    assert!(after.iter().any(|t| t.contains("overfits")), "{after:?}");
    assert!(
        after
            .iter()
            .any(|t| t.contains("stopped without converging (MaxIterations")),
        "{after:?}"
    );
}

#[test]
fn a_calibration_without_test_set_or_residuals_still_renders() {
    let dir = tempfile::tempdir().unwrap();
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        n_train: 60,
        n_test: 10,
        ..SimConfig::default()
    };
    let robot = simulate_robot(&nominal, &cfg, 3).unwrap();
    let rep = run(&nominal, &robot.train, None, &CalibOptions::default()).unwrap();
    write(&rep, dir.path()).unwrap();
    let html = std::fs::read_to_string(write_report(dir.path()).unwrap()).unwrap();
    assert!(html.contains("id=\"table1\""));
    assert!(html.contains("No residuals.json beside this report"));
    assert!(!html.contains("id=\"figure4\""), "LM has no per-step curve");
    assert!(html.contains("Noise floor: unknown"));
}
