//! The HTML page: one self-contained file (inline CSS, inline SVG), no scripts, no network.

use std::fmt::Write as _;

use armcal_calib::{BeforeAfter, ErrorStats, Method};

use crate::calibrate::{CalibrationReport, method_name};
use crate::report::plots::Figure;
use crate::report::{GraspTable, Level, ReportData, Run, advise, plain_name};

const CSS: &str = "
html{-webkit-text-size-adjust:100%;text-size-adjust:100%}
body{font-family:'DejaVu Sans',Verdana,sans-serif;margin:0 auto;max-width:1000px;padding:16px 24px;color:#222;line-height:1.4}
p,li,figcaption,summary{overflow-wrap:anywhere}
h1{font-size:1.7em;margin-bottom:.2em}h2{border-bottom:2px solid #0072b2;padding-bottom:3px;margin-top:1.8em}
h3{margin-bottom:.3em}
.scroll{max-width:100%;overflow-x:auto}
table{border-collapse:collapse;margin:.5em 0 1em;font-size:.9em}
th,td{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eef3f8}
td.l,th.l{text-align:left}
.sd{white-space:nowrap}#table1 .sd{display:block;font-size:.85em;color:#555}
figure{margin:1em 0}figure svg{max-width:100%;height:auto;display:block}
figcaption{font-size:.85em;color:#555}
details{margin:.6em 0}summary{cursor:pointer}summary h2,summary h3{display:inline;border:0}
details.run>summary{border-bottom:2px solid #0072b2;padding-bottom:3px;margin-top:1.2em;font-size:1.5em;font-weight:bold}
details details{margin-left:.3em}
ul.advice li{margin:.25em 0}
.action::before{content:'▶ ';color:#d55e00}.note::before{content:'• ';color:#0072b2}.good::before{content:'✓ ';color:#009e73}
.muted{color:#666;font-size:.9em}
.kept{color:#888}
@media (max-width:600px){body{padding:8px 10px}h1{font-size:1.4em}table{font-size:.8em}th,td{padding:2px 4px}}
";

/// Makes a label safe for file names and HTML ids.
pub(crate) fn slug(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect();
    if s.is_empty() { "run".into() } else { s }
}

/// Escapes text for HTML content and attribute values.
pub(crate) fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            _ => o.push(c),
        }
    }
    o
}

fn num(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".into()
    }
}

fn pm(s: Option<&ErrorStats>) -> String {
    match s {
        Some(s) => format!("{} ± {}", num(s.mean_mm, 2), num(s.std_mm, 2)),
        None => "–".into(),
    }
}

/// A Table 1 cell: the mean, and the standard deviation beside it (below it on a phone).
fn pm_cell(s: Option<&ErrorStats>) -> String {
    match s {
        Some(s) => format!(
            "<td>{}<span class=\"sd\"> ± {}</span></td>",
            num(s.mean_mm, 2),
            num(s.std_mm, 2)
        ),
        None => "<td>–</td>".into(),
    }
}

/// A Table 1 orientation cell: the calibrated orientation error (test set, else training) as mean / p95
/// / max degrees, when measured.
fn rotation_cell(r: Option<&Run>) -> String {
    let rot = r.and_then(|r| {
        r.report
            .test
            .as_ref()
            .and_then(|t| t.after.rotation)
            .or(r.report.train.after.rotation)
    });
    match rot {
        Some(x) => format!(
            "<td>{}<span class=\"sd\"> / {} / {}</span></td>",
            num(x.mean_deg, 2),
            num(x.p95_deg, 2),
            num(x.max_deg, 2)
        ),
        None => "<td>–</td>".into(),
    }
}

/// The arm and the method of a run: `arm3-lm-rendered` → (`3`, `lm-rendered`); any other label is an arm
/// of its own, named by its label, with the solver's method.
fn arm_and_method(run: &Run) -> (String, String) {
    if let Some((arm, method)) = run
        .label
        .strip_prefix("arm")
        .and_then(|rest| rest.split_once('-'))
        .filter(|(arm, method)| !arm.is_empty() && !method.is_empty())
    {
        return (arm.to_string(), method.to_string());
    }
    (
        run.label.clone(),
        method_name(run.report.calibration.solver.method).to_string(),
    )
}

/// Runs grouped by arm (in folder order), and the methods in order of first appearance.
type ArmRows<'a> = Vec<(String, Vec<(String, &'a Run)>)>;

fn by_arm(data: &ReportData) -> (ArmRows<'_>, Vec<String>) {
    let mut arms: ArmRows<'_> = Vec::new();
    let mut methods: Vec<String> = Vec::new();
    for r in &data.runs {
        let (arm, method) = arm_and_method(r);
        if !methods.contains(&method) {
            methods.push(method.clone());
        }
        match arms.iter_mut().find(|(a, _)| *a == arm) {
            Some((_, runs)) => runs.push((method, r)),
            None => arms.push((arm, vec![(method, r)])),
        }
    }
    // The seed's method first, as its Table 1 is the one to compare with.
    methods.sort_by_key(|m| m != method_name(Method::Paper));
    (arms, methods)
}

/// Table 1 as the seed lays it out: one row per arm, uncalibrated then calibrated, train then test, the
/// methods side by side under each calibrated column.
fn table1(o: &mut String, data: &ReportData) {
    let (arms, methods) = by_arm(data);
    let floor = data.runs.iter().any(|r| r.report.noise_floor.is_some());
    let rotation = data.runs.iter().any(|r| {
        r.report.train.after.rotation.is_some()
            || r.report
                .test
                .as_ref()
                .is_some_and(|t| t.after.rotation.is_some())
    });
    let m = methods.len();
    let two = m > 1;
    let rs = if two { " rowspan=\"2\"" } else { "" };
    let _ = write!(
        o,
        "<section id=\"table1\"><h2>Table 1: mean distance ± standard deviation (mm)</h2>\n<div class=\"scroll\"><table><tr><th class=\"l\"{rs}>arm</th><th{rs}>uncalibrated train</th><th{rs}>uncalibrated test</th><th colspan=\"{m}\">calibrated train</th><th colspan=\"{m}\">calibrated test</th>"
    );
    if rotation {
        let _ = write!(
            o,
            "<th colspan=\"{m}\">calibrated orientation error, mean / p95 / max (°)</th>"
        );
    }
    if floor {
        let _ = write!(o, "<th{rs}>noise floor (test)</th>");
    }
    o.push_str("</tr>\n");
    if two {
        let heads: String = methods
            .iter()
            .map(|x| format!("<th>{}</th>", esc(x)))
            .collect();
        let _ = writeln!(o, "<tr>{}</tr>", heads.repeat(if rotation { 3 } else { 2 }));
    }
    let mut own_before = Vec::new();
    for (arm, runs) in &arms {
        // The uncalibrated errors are the first run's; a run on other measurements is named below.
        let first = &runs[0].1.report;
        for (method, r) in &runs[1..] {
            if r.report.train.before != first.train.before {
                own_before.push(format!("{arm} ({method})"));
            }
        }
        let find = |method: &str| runs.iter().find(|(x, _)| x == method).map(|(_, r)| r);
        let _ = write!(
            o,
            "<tr><td class=\"l\"><a href=\"#{}\">{}</a></td>{}{}",
            slug(&runs[0].1.label),
            esc(arm),
            pm_cell(Some(&first.train.before)),
            pm_cell(first.test.as_ref().map(|t| &t.before)),
        );
        for method in &methods {
            let _ = write!(
                o,
                "{}",
                pm_cell(find(method).map(|r| &r.report.train.after))
            );
        }
        for method in &methods {
            let test = find(method).and_then(|r| r.report.test.as_ref());
            let _ = write!(o, "{}", pm_cell(test.map(|t| &t.after)));
        }
        if rotation {
            for method in &methods {
                o.push_str(&rotation_cell(find(method).copied()));
            }
        }
        if floor {
            let _ = write!(o, "{}", pm_cell(first.noise_floor.as_ref()));
        }
        o.push_str("</tr>\n");
    }
    o.push_str("</table></div>\n<p class=\"muted\">Distances are between the model's tool point and the measured one. ");
    if rotation {
        o.push_str("Orientation errors are the angles between the model's tool orientation and the measured one (on the test set when there is one). ");
    }
    if !own_before.is_empty() {
        let _ = write!(
            o,
            "The uncalibrated columns are the first method's; {} calibrated on measurements of its own (its uncalibrated errors are in its section below). ",
            esc(&own_before.join(", "))
        );
    }
    o.push_str("The noise floor is the error of the true model on the test set (known in simulations only); each calibration's section compares its model with the noise-free positions too. The seed reports 3.6–5.3 mm mean test error after calibration on its four real arms (18.5–24.9 mm before).</p></section>\n");
}

fn table2(o: &mut String, g: &GraspTable) {
    o.push_str("<section id=\"table2\"><h2>Table 2: successful moves of the cube</h2>\n<div class=\"scroll\"><table><tr><th class=\"l\">arm</th><th>uncalibrated</th><th>calibrated</th><th>attempts</th></tr>\n");
    for a in &g.arms {
        let _ = writeln!(
            o,
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            a.arm, a.nominal_successes, a.calibrated_successes, a.attempts
        );
    }
    o.push_str("</table></div><p class=\"muted\">From grasp.json in this folder.</p></section>\n");
}

fn figure(o: &mut String, f: &Figure, caption: &str) {
    let _ = writeln!(
        o,
        "<figure id=\"fig-{}\">{}<figcaption>{} (<code>plots/{}.svg</code>, <code>.png</code>)</figcaption></figure>",
        esc(&f.name),
        strip_xml_header(&f.svg),
        esc(caption),
        esc(&f.name)
    );
}

fn strip_xml_header(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

fn caption_of(name: &str) -> &'static str {
    if name.ends_with("-figure5") {
        "Per-measurement error before and after calibration (seed's Figure 5)"
    } else if name.ends_with("-workspace") {
        "Where the remaining error is: measured positions seen from above"
    } else if name.ends_with("-histogram") {
        "Error histograms"
    } else if name.ends_with("-joints") {
        "Calibrated error against each joint value: a trend here means the model misses a joint effect"
    } else if name.contains("-params-") {
        "Corrections of the estimated parameters (bars: ± 1 σ where the solver estimated an uncertainty)"
    } else {
        ""
    }
}

fn stats_table(
    o: &mut String,
    sets: &[(&str, &BeforeAfter)],
    floor: Option<&ErrorStats>,
    vs_truth: Option<&ErrorStats>,
) {
    o.push_str("<div class=\"scroll\"><table><tr><th class=\"l\">set</th><th class=\"l\">model</th><th>mean</th><th>std</th><th>rms</th><th>median</th><th>p95</th><th>max</th><th>n</th></tr>\n");
    let mut row = |set: &str, which: &str, s: &ErrorStats| {
        let _ = writeln!(
            o,
            "<tr><td class=\"l\">{set}</td><td class=\"l\">{which}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            num(s.mean_mm, 2),
            num(s.std_mm, 2),
            num(s.rms_mm, 2),
            num(s.median_mm, 2),
            num(s.p95_mm, 2),
            num(s.max_mm, 2),
            s.n
        );
    };
    for (set, ba) in sets {
        row(set, "uncalibrated", &ba.before);
        row(set, "calibrated", &ba.after);
    }
    if let Some(f) = floor {
        row("test", "true model (noise floor)", f);
    }
    if let Some(t) = vs_truth {
        row("noise-free", "calibrated vs truth", t);
    }
    o.push_str("</table></div>\n");
}

fn params_table(o: &mut String, rep: &CalibrationReport) {
    o.push_str("<details><summary><h3>Parameters</h3></summary><div class=\"scroll\"><table><tr><th class=\"l\">parameter</th><th class=\"l\">what it is</th><th class=\"l\">unit</th><th>nominal</th><th>calibrated</th><th>correction</th><th>± std</th><th class=\"l\">status</th></tr>\n");
    for p in &rep.parameters {
        let d = if p.unit == "ratio" { 5 } else { 3 };
        let _ = writeln!(
            o,
            "<tr{}><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            if p.estimated { "" } else { " class=\"kept\"" },
            esc(&p.name),
            esc(&plain_name(&rep.calibration.model, &p.name)),
            esc(&p.unit),
            num(p.nominal, d),
            num(p.calibrated, d),
            num(p.correction, d),
            p.std.map(|s| num(s, d)).unwrap_or_else(|| "–".into()),
            if p.estimated { "estimated" } else { "kept" }
        );
    }
    o.push_str("</table></div></details>\n");
}

fn findings(o: &mut String, rep: &CalibrationReport) {
    let cal = &rep.calibration;
    o.push_str("<details><summary><h3>Identifiability and solver</h3></summary><ul>\n");
    let status = match (cal.solver.method, cal.solver.termination.converged()) {
        (Method::Paper, _) => " (the seed's method always runs its fixed number of steps)",
        (Method::Lm, true) => " (converged)",
        (Method::Lm, false) => " (<b>not converged</b>)",
    };
    let _ = writeln!(
        o,
        "<li>Solver: {} ended with <b>{:?}</b> after {} iterations{status}; final cost {}; residual σ per axis {} mm.</li>",
        method_name(cal.solver.method),
        cal.solver.termination,
        cal.solver.iterations,
        num(cal.solver.final_cost, 4),
        num(cal.solver.residual_sigma_mm, 3)
    );
    if !cal.hayati_rows.is_empty() {
        let rows: Vec<String> = cal
            .hayati_rows
            .iter()
            .map(|r| format!("row{}", r + 1))
            .collect();
        let _ = writeln!(
            o,
            "<li>Nearly parallel consecutive axes got a Hayati β: {}.</li>",
            rows.join(", ")
        );
    }
    match &cal.identifiability {
        Some(id) => {
            let _ = writeln!(
                o,
                "<li>{} parameters estimated; condition number of the normalised Jacobian {}.</li>",
                id.kept.len(),
                num(id.condition_number, 1)
            );
            for f in &id.findings {
                let _ = writeln!(o, "<li>{}</li>", esc(&f.message));
            }
        }
        None => o.push_str("<li>No identifiability analysis (the seed's method frees every DH number and relies on its L1 penalty).</li>\n"),
    }
    for c in &cal.correlations {
        let _ = writeln!(
            o,
            "<li>{} and {} are strongly correlated (ρ = {:+.3}).</li>",
            esc(&c.a),
            esc(&c.b),
            c.rho
        );
    }
    if let Some(u) = &cal.workspace_uncertainty {
        let _ = writeln!(
            o,
            "<li>Predicted 1-σ position uncertainty of the calibrated model: mean {} mm, largest {} mm.</li>",
            num(u.mean_mm, 3),
            num(u.max_mm, 3)
        );
    }
    match &rep.noise_floor {
        Some(f) => {
            let _ = writeln!(o, "<li>Noise floor (true model on the test set): {} mm, median {} mm.</li>", pm(Some(f)), num(f.median_mm, 2));
        }
        None => o.push_str("<li>Noise floor: unknown (real measurements; the seed puts the arm's repeatability at about ±3 mm).</li>\n"),
    }
    o.push_str("</ul></details>\n");
}

fn run_section(o: &mut String, i: usize, run: &Run, figs: &[(Option<usize>, Figure)]) {
    let rep = &run.report;
    let test = rep
        .test
        .map(|t| {
            format!(
                "test error {} → {} mm",
                num(t.before.mean_mm, 2),
                num(t.after.mean_mm, 2)
            )
        })
        .unwrap_or_else(|| {
            format!(
                "training error {} → {} mm",
                num(rep.train.before.mean_mm, 2),
                num(rep.train.after.mean_mm, 2)
            )
        });
    let _ = writeln!(
        o,
        "<section class=\"run\" id=\"{}\"><details class=\"run\"><summary>{} <span class=\"muted\">({test})</span></summary>",
        slug(&run.label),
        esc(&run.label)
    );
    let _ = writeln!(
        o,
        "<p class=\"muted\">Model {}, method {}, armcal {}, from <code>{}/report.json</code>.</p>",
        esc(&rep.model),
        method_name(rep.calibration.solver.method),
        esc(&rep.armcal_version),
        esc(&run.folder.display().to_string())
    );
    let mut sets = vec![("train", &rep.train)];
    if let Some(t) = &rep.test {
        sets.push(("test", t));
    }
    stats_table(o, &sets, rep.noise_floor.as_ref(), rep.vs_truth.as_ref());
    if run.residuals.is_none() {
        o.push_str("<p class=\"muted\">No residuals.json beside this report: the per-measurement plots (Figure 5, histograms, error against each joint) are left out.</p>\n");
    }
    for (_, f) in figs.iter().filter(|(r, _)| *r == Some(i)) {
        figure(o, f, caption_of(&f.name));
    }
    params_table(o, rep);
    findings(o, rep);
    o.push_str("</details></section>\n");
}

fn next_steps(o: &mut String, data: &ReportData) {
    o.push_str("<section id=\"next\"><h2>What to do next</h2>\n");
    let open = if data.runs.len() == 1 { " open" } else { "" };
    for r in &data.runs {
        let items = advise(&r.report);
        let count = |l: Level| items.iter().filter(|a| a.level == l).count();
        let _ = writeln!(
            o,
            "<details{open}><summary><h3>{}</h3> <span class=\"muted\">({} to do, {} to know)</span></summary><ul class=\"advice\">",
            esc(&r.label),
            count(Level::Action),
            count(Level::Note)
        );
        if items.is_empty() {
            o.push_str("<li class=\"good\">nothing stands out in the numbers</li>\n");
        }
        for a in items {
            let class = match a.level {
                Level::Action => "action",
                Level::Note => "note",
                Level::Good => "good",
            };
            let param = a
                .parameter
                .as_deref()
                .map(|p| format!(" <span class=\"muted\">(<code>{}</code>)</span>", esc(p)))
                .unwrap_or_default();
            let _ = writeln!(o, "<li class=\"{class}\">{}{param}</li>", esc(&a.text));
        }
        o.push_str("</ul></details>\n");
    }
    o.push_str("</section>\n");
}

/// The whole page.
pub(crate) fn page(data: &ReportData, figs: &[(Option<usize>, Figure)]) -> String {
    let mut o = String::with_capacity(1 << 20);
    let _ = write!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width\"><title>armcal calibration report</title><style>{CSS}</style></head><body>\n<h1>armcal calibration report</h1>\n<p class=\"muted\">{} calibration(s): {}.</p>\n",
        data.runs.len(),
        data.runs
            .iter()
            .map(|r| format!("<a href=\"#{}\">{}</a>", slug(&r.label), esc(&r.label)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    table1(&mut o, data);
    if let Some(g) = &data.grasp {
        table2(&mut o, g);
    }
    next_steps(&mut o, data);
    for (_, f) in figs.iter().filter(|(r, _)| r.is_none()) {
        o.push_str("<section id=\"figure4\"><h2>Figure 4: convergence of the seed's method</h2>\n");
        figure(
            &mut o,
            f,
            "Mean distance on the training (solid) and test (dashed) sets at each gradient-descent step",
        );
        o.push_str("</section>\n");
    }
    for (i, run) in data.runs.iter().enumerate() {
        run_section(&mut o, i, run, figs);
    }
    o.push_str("</body></html>\n");
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup() {
        assert_eq!(esc("<a & 'b'>"), "&lt;a &amp; &#39;b&#39;&gt;");
        assert_eq!(slug("arm 1/lm"), "arm-1-lm");
    }
}
