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
    run_chromium(page, &[])
}

/// [`dump_dom`] with extra Chromium flags.
fn run_chromium(page: &Path, extra: &[String]) -> Option<String> {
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
        .args(extra)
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

/// What the page measures in the browser (written by [`PROBE_SCRIPT`] into the DOM).
#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)] // every field is printed; some are asserted only at one width
struct Layout {
    inner_width: f64,
    scroll_width: f64,
    /// With every `<details>` folded, as the page opens.
    scroll_height: f64,
    /// With every `<details>` unfolded.
    scroll_width_open: f64,
    /// Table 1 may be wider than a phone: it scrolls inside its own box, not the page.
    table1_width: f64,
    /// Smallest rendered font size of any chart text (px on screen).
    min_chart_font_px: f64,
    /// The text that is smallest.
    min_chart_font_text: String,
    /// Resources the page fetched (`performance` entries): nothing may leave the page.
    fetched: Vec<String>,
}

/// Measures the page (the `srcdoc` of a `WIDTH` px wide frame: headless Chromium's windows are at least
/// 500 px wide) after layout, and writes the result as JSON into `#probe`.
const PROBE_SCRIPT: &str = r#"<script>
const f = document.getElementById('page');
f.addEventListener('load', () => {
  const doc = f.contentDocument, win = f.contentWindow;
  const t1 = doc.querySelector('#table1 table');
  const scrollHeight = doc.documentElement.scrollHeight;
  doc.querySelectorAll('details').forEach(d => { d.open = true; });
  let minFont = Infinity, minText = '';
  for (const svg of doc.querySelectorAll('svg')) {
    const shown = svg.getBoundingClientRect().width;
    const vb = svg.viewBox.baseVal && svg.viewBox.baseVal.width ? svg.viewBox.baseVal.width : svg.width.baseVal.value;
    for (const t of svg.querySelectorAll('text')) {
      const px = parseFloat(win.getComputedStyle(t).fontSize) * shown / vb;
      if (t.textContent.trim() && shown > 0 && px < minFont) { minFont = px; minText = t.textContent; }
    }
  }
  const r = {
    inner_width: win.innerWidth,
    scroll_width: doc.documentElement.scrollWidth,
    scroll_height: scrollHeight,
    scroll_width_open: doc.documentElement.scrollWidth,
    table1_width: t1 ? t1.getBoundingClientRect().width : -1,
    min_chart_font_px: Number.isFinite(minFont) ? minFont : -1,
    min_chart_font_text: minText,
    fetched: win.performance.getEntriesByType('resource').map(e => e.name)
      .concat(performance.getEntriesByType('resource').map(e => e.name)),
  };
  const pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify(r);
  document.body.appendChild(pre);
});
</script>"#;

/// Loads `page` in a `width` px wide frame with [`PROBE_SCRIPT`] and returns what it measured, or `None`
/// if Chromium is not installed.
fn layout_at(page: &Path, width: u32) -> Option<Layout> {
    let html = std::fs::read_to_string(page).unwrap();
    let srcdoc = html.replace('&', "&amp;").replace('"', "&quot;");
    let probe_page = page.with_file_name(format!("probe-{width}.html"));
    std::fs::write(
        &probe_page,
        format!(
            "<!DOCTYPE html><html><head><meta charset=\"utf-8\"></head><body style=\"margin:0\"><iframe id=\"page\" style=\"border:0;width:{width}px;height:844px\" srcdoc=\"{srcdoc}\"></iframe>{PROBE_SCRIPT}</body></html>"
        ),
    )
    .unwrap();
    let dom = run_chromium(
        &probe_page,
        &[
            format!("--window-size={},900", width.max(500) + 100),
            "--virtual-time-budget=10000".into(),
        ],
    );
    std::fs::remove_file(&probe_page).unwrap();
    let dom = dom?;
    let json = dom
        .split("<pre id=\"probe\">")
        .nth(1)
        .and_then(|s| s.split("</pre>").next())
        .unwrap_or_else(|| {
            panic!(
                "the probe wrote nothing: {}",
                &dom[dom.len().saturating_sub(2000)..]
            )
        });
    let json = json
        .replace("&quot;", "\"")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&");
    let l: Layout = serde_json::from_str(&json).unwrap();
    eprintln!("layout at {width} px: {l:?}");
    Some(l)
}

/// The phone checks: no sideways scrolling, chart text legible, nothing fetched.
fn assert_readable_on_a_phone(page: &Path) {
    let desktop = layout_at(page, 1280);
    if let Some(l) = layout_at(page, 390) {
        assert_eq!(l.inner_width, 390.0, "the window is not 390 px wide: {l:?}");
        assert!(
            l.scroll_width <= l.inner_width,
            "the page scrolls sideways at 390 px: {l:?}"
        );
        assert!(
            l.scroll_width_open <= l.inner_width,
            "the page scrolls sideways at 390 px once its sections are unfolded: {l:?}"
        );
        assert!(
            l.min_chart_font_px >= 9.0,
            "chart text is too small to read at 390 px: {l:?}"
        );
        assert!(l.fetched.is_empty(), "the page fetched {:?}", l.fetched);
    }
    if let Some(l) = desktop {
        assert!(l.scroll_width <= l.inner_width, "{l:?}");
        assert!(l.fetched.is_empty(), "the page fetched {:?}", l.fetched);
    }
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
    // Table 1 shows the calibrated test error of each report as computed, one row for the arm with the
    // methods side by side.
    let table1 = html
        .split("id=\"table1\"")
        .nth(1)
        .and_then(|s| s.split("</table>").next())
        .unwrap();
    for r in &reports {
        let t = r.test.unwrap().after;
        let cell = format!(
            "<td>{:.2}<span class=\"sd\"> ± {:.2}</span></td>",
            t.mean_mm, t.std_mm
        );
        assert!(table1.contains(&cell), "Table 1 lacks {cell}: {table1}");
    }
    assert_eq!(
        table1.matches("<tr><td").count(),
        1,
        "one row per arm: {table1}"
    );
    assert!(table1.contains("<th>paper</th><th>lm</th>"), "{table1}");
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
    assert_readable_on_a_phone(&page);
}

/// The demo's report (4 arms; `ARMCAL_DEMO_FRAMES` rendered frames per arm, default 0) measured at
/// 390 and 1280 px. Slow, so it runs on request: `cargo test --test report -- --ignored demo_report`.
#[test]
#[ignore = "slow: the whole demo; run with --ignored to measure the demo's page"]
fn demo_report_is_readable_on_a_phone() {
    let (_keep, dir) = out_dir();
    let nominal = builtin("manus").unwrap();
    let frames = std::env::var("ARMCAL_DEMO_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let cfg = armcal_pipeline::demo::DemoConfig {
        sim: SimConfig {
            n_train: 500,
            n_test: 500,
            seed: 1,
            tolerances: armcal_sim::Tolerances::seed_like(),
            ..SimConfig::default()
        },
        arms: 4,
        frames,
        grasp: armcal_pipeline::grasp::GraspConfig::default(),
    };
    let result = armcal_pipeline::demo::run_demo(&nominal, &cfg, &dir, &|_: &str| {}).unwrap();
    assert_readable_on_a_phone(&result.html);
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
    let advice = advise(&rep);
    let texts: Vec<String> = advice.iter().map(|a| a.text.clone()).collect();
    let zero = advice
        .iter()
        .find(|a| a.text.starts_with("joint 3 zero is off by +2.9°"))
        .unwrap_or_else(|| panic!("{texts:?}"));
    // In the user's words: the joint, and how to apply it on a Manus arm; the internal name only as a tag.
    assert!(
        zero.text.contains("--format manus") && zero.text.contains("servo 3"),
        "{zero:?}"
    );
    assert!(!zero.text.contains("row3"), "{zero:?}");
    assert_eq!(zero.parameter.as_deref(), Some("row3.theta"));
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
    let advice = advise(rep);
    let texts: Vec<String> = advice.iter().map(|a| a.text.clone()).collect();
    let mut checked = 0;
    for (t, param) in advice
        .iter()
        .filter(|a| {
            a.text.starts_with("joint ")
                && a.text.contains(" zero is off by ")
                && !a.text.contains("stands for")
        })
        .map(|a| (&a.text, a.parameter.as_deref().unwrap()))
    {
        // "joint J zero is off by +X.X°: …", about rowR.theta
        let row: usize = param
            .strip_prefix("row")
            .and_then(|p| p.strip_suffix(".theta"))
            .unwrap()
            .parse()
            .unwrap();
        let joint: usize = t["joint ".len()..]
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let joint_row = nominal
            .rows
            .iter()
            .enumerate()
            .filter(|(_, r)| r.joint.is_some())
            .nth(joint - 1)
            .unwrap()
            .0;
        assert_eq!(joint_row + 1, row, "{t} names the wrong joint for {param}");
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

#[test]
fn orientation_errors_get_their_column_in_table_1_only_when_measured() {
    let dir = tempfile::tempdir().unwrap();
    let nominal = builtin("manus").unwrap();
    let cfg = SimConfig {
        n_train: 60,
        n_test: 20,
        ..SimConfig::default()
    };
    let robot = simulate_robot(&nominal, &cfg, 3).unwrap();
    let mut rep = run(
        &nominal,
        &robot.train,
        Some(&robot.test),
        &CalibOptions::default(),
    )
    .unwrap();
    write(&rep, &dir.path().join("arm1-lm")).unwrap();
    let html = std::fs::read_to_string(write_report(dir.path()).unwrap()).unwrap();
    assert!(!html.contains("calibrated orientation error"));
    if let Some(t) = rep.test.as_mut() {
        t.after.rotation = Some(armcal_calib::RotationStats {
            mean_deg: 0.4321,
            p95_deg: 0.9876,
            max_deg: 1.5555,
        });
    }
    write(&rep, &dir.path().join("arm1-lm")).unwrap();
    let html = std::fs::read_to_string(write_report(dir.path()).unwrap()).unwrap();
    assert!(html.contains("calibrated orientation error, mean / p95 / max (°)"));
    assert!(
        html.contains("0.43<span class=\"sd\"> / 0.99 / 1.56</span>"),
        "{html}"
    );
}
