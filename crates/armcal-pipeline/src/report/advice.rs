//! "What to do next": plain-words actions derived from the numbers of a calibration report.

use armcal_calib::{Method, SelectOptions, Term};
use armcal_kinematics::{JointKind, Model, RowGeometry};
use serde::{Deserialize, Serialize};

use crate::calibrate::CalibrationReport;

/// A joint zero corrected by more than this (degrees) is worth re-zeroing the servo (a hobby servo horn
/// can be set to about one spline tooth, ≈ 1°).
pub const JOINT_ZERO_DEG: f64 = 1.0;
/// A length corrected by more than this (mm) points at a part or a nominal dimension to check
/// (printed parts are usually within ±0.5 mm; the seed's repeatability is ±3 mm).
pub const LENGTH_MM: f64 = 2.0;
/// A fixed angle (twist, base, tool) corrected by more than this (degrees) is worth a mechanical look.
pub const ANGLE_DEG: f64 = 2.0;
/// A joint gain corrected by more than this (%) means the servo's scale is off.
pub const GAIN_PERCENT: f64 = 1.0;
/// Calibrated test error above this multiple of the training error suggests overfitting.
pub const OVERFIT_RATIO: f64 = 1.3;
/// ... and only when the gap is at least this large (mm), to ignore noise on small errors.
pub const OVERFIT_MIN_GAP_MM: f64 = 0.5;
/// Calibrated error above this multiple of the noise floor: the model misses something.
pub const ABOVE_FLOOR_RATIO: f64 = 1.5;
/// A largest error above this multiple of the median flags outlying measurements.
pub const OUTLIER_MAX_OVER_MEDIAN: f64 = 5.0;
/// The seed's method still improving by more than this fraction of the loss over its last tenth of steps.
pub const STILL_IMPROVING_FRACTION: f64 = 0.01;
/// Predicted 1-σ position uncertainty (mm) above which more poses are worth adding.
pub const UNCERTAINTY_MM: f64 = 1.0;

/// How urgent an item is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Level {
    /// Something to do.
    Action,
    /// Worth knowing.
    Note,
    /// The numbers look good.
    Good,
}

/// One item of "what to do next".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Advice {
    /// How urgent.
    pub level: Level,
    /// The advice in plain words.
    pub text: String,
    /// The parameter it is about, as `report.json` and the parameter table name it (`row3.theta`).
    #[serde(default)]
    pub parameter: Option<String>,
}

fn item(level: Level, text: String) -> Advice {
    Advice {
        level,
        text,
        parameter: None,
    }
}

fn about(level: Level, text: String, parameter: &str) -> Advice {
    Advice {
        level,
        text,
        parameter: Some(parameter.to_string()),
    }
}

/// `joint 3` or `joint 3 (elbow_flex)` when the model names its joints other than `q3`.
fn joint_label(model: &Model, j: usize) -> String {
    let name = model
        .rows
        .iter()
        .filter_map(|r| r.joint.as_ref())
        .nth(j.wrapping_sub(1))
        .map(|jt| jt.name.as_str());
    match name {
        Some(n) if n != format!("q{j}") && !n.is_empty() => format!("joint {j} ({n})"),
        _ => format!("joint {j}"),
    }
}

/// The 1-based number of the first joint at or after 1-based row `row1`.
fn next_joint(model: &Model, row1: usize) -> Option<usize> {
    let skip = row1.checked_sub(1)?;
    let before = model
        .rows
        .get(..skip)?
        .iter()
        .filter(|r| r.joint.is_some())
        .count();
    model.rows[skip..]
        .iter()
        .any(|r| r.joint.is_some())
        .then_some(before + 1)
}

/// A parameter in the words of the person holding the arm: `row3.theta` → "the zero of joint 3",
/// `base.yaw` → "the base's turn about the vertical (yaw)". Names it does not know stay as they are.
pub fn plain_name(model: &Model, name: &str) -> String {
    let pose = |f: &str| match f {
        "x" | "y" | "z" => format!("position along {f}"),
        "roll" => "tilt about x (roll)".to_string(),
        "pitch" => "tilt about y (pitch)".to_string(),
        "yaw" => "turn about z (yaw)".to_string(),
        other => other.to_string(),
    };
    if let Some(f) = name.strip_prefix("base.") {
        return format!("the base's {} (where the arm stands on the table)", pose(f));
    }
    if let Some(f) = name.strip_prefix("tool.") {
        return format!("the tool point's {} (the pattern on the wrist)", pose(f));
    }
    let Some((row, field)) = row_field(name) else {
        return name.to_string();
    };
    match (joint_of_row(model, row), field) {
        (Some((j, _)), "theta") => format!("the zero of {}", joint_label(model, j)),
        (Some((j, _)), "gain") => format!("the scale of {}", joint_label(model, j)),
        (Some((j, _)), f) => {
            let what = match f {
                "a" => "length (a)",
                "d" => "offset along its axis (d)",
                "alpha" => "twist (α)",
                "beta" => "tilt (β)",
                _ => return format!("{} of {}", f, joint_label(model, j)),
            };
            format!("the {what} of the link moved by {}", joint_label(model, j))
        }
        (None, f) => match next_joint(model, row) {
            Some(j) => format!(
                "the {} of the fixed part before {}",
                pose(f),
                joint_label(model, j)
            ),
            None => format!("the {} of the fixed part after the last joint", pose(f)),
        },
    }
}

/// How to move a joint's zero by `c` degrees on this kind of arm.
fn how_to_re_zero(model_name: &str, j: usize, c: f64) -> String {
    let lower = model_name.to_ascii_lowercase();
    if lower.starts_with("so10") {
        format!(
            "write it into LeRobot's calibration file with `armcal export --format lerobot --model <calibrate out>/model.toml --nominal {model_name} --data <train.csv> --lerobot-base <your calibration>.json --out <new>.json` (it refits the joint zeros alone and shifts servo {j}'s homing offset; `--lerobot-id <id>` writes it where LeRobot loads it), or run LeRobot's calibration again; or keep using the calibrated model"
        )
    } else if lower.starts_with("manus") {
        format!(
            "write it into the Manus files with `armcal export --format manus --model <calibrate out>/model.toml --nominal {model_name} --manus-servos servos.yaml --out manipulator.yaml` (servo {j}'s centre in `manipulator_servos.yaml`); or keep using the calibrated model"
        )
    } else {
        format!(
            "shift servo {j}'s zero by {:+.1}° in its controller, or keep using the calibrated model",
            -c
        )
    }
}

/// For a 1-based row number, the 1-based joint number and its kind, if the row has a joint.
fn joint_of_row(model: &Model, row1: usize) -> Option<(usize, JointKind)> {
    let row = model.rows.get(row1.checked_sub(1)?)?;
    let joint = row.joint.as_ref()?;
    let number = model.rows[..row1 - 1]
        .iter()
        .filter(|r| r.joint.is_some())
        .count()
        + 1;
    Some((number, joint.kind))
}

/// Splits `row3.theta` into (3, "theta").
fn row_field(name: &str) -> Option<(usize, &str)> {
    let rest = name.strip_prefix("row")?;
    let (num, field) = rest.split_once('.')?;
    Some((num.parse().ok()?, field))
}

fn is_dh_row(model: &Model, row1: usize) -> bool {
    matches!(
        model.rows.get(row1.wrapping_sub(1)).map(|r| &r.geometry),
        Some(RowGeometry::Dh(_))
    )
}

/// The fixed parameters whose effect `name` stands in for (from the identifiability findings).
fn absorbed(r: &CalibrationReport, name: &str) -> Vec<String> {
    let Some(id) = &r.calibration.identifiability else {
        return Vec::new();
    };
    id.findings
        .iter()
        .filter(|f| f.partners.iter().any(|(p, _)| p == name))
        .map(|f| f.fixed.clone())
        .collect()
}

/// "; it also stands for x, y, which these poses cannot tell apart from it" or "".
fn stands_for(list: &[String]) -> String {
    if list.is_empty() {
        String::new()
    } else {
        format!(
            "; it also stands for {}, which these poses cannot tell apart from it",
            list.join(", ")
        )
    }
}

fn parameter_advice(r: &CalibrationReport, out: &mut Vec<Advice>) {
    let model = &r.calibration.model;
    for p in r.parameters.iter().filter(|p| p.estimated) {
        let c = p.correction;
        let others: Vec<String> = absorbed(r, &p.name)
            .iter()
            .map(|n| plain_name(model, n))
            .collect();
        let said = plain_name(model, &p.name);
        let also = stands_for(&others);
        let parts = if others.is_empty() {
            "that part"
        } else {
            "those parts"
        };
        let rf = row_field(&p.name);
        let joint = rf.and_then(|(row, _)| joint_of_row(model, row));
        match (p.unit.as_str(), rf, joint) {
            ("deg", Some((row, "theta")), Some((j, JointKind::Revolute))) if is_dh_row(model, row) && c.abs() > JOINT_ZERO_DEG => {
                out.push(about(
                    Level::Action,
                    format!(
                        "{} zero is off by {c:+.1}°{also}: {}",
                        joint_label(model, j),
                        how_to_re_zero(&r.model, j, c)
                    ),
                    &p.name,
                ));
            }
            ("mm", _, _) if c.abs() > LENGTH_MM => out.push(about(
                Level::Action,
                format!(
                    "{said} differs from the drawing by {c:+.1} mm{also}: measure {parts} and fix the nominal model or the print, or keep using the calibrated model"
                ),
                &p.name,
            )),
            ("deg", _, _) if c.abs() > ANGLE_DEG => out.push(about(
                Level::Action,
                format!("{said} differs from the drawing by {c:+.1}°{also}: check that {parts} are mounted square, or keep using the calibrated model"),
                &p.name,
            )),
            ("ratio", _, _) if (c.abs() * 100.0) > GAIN_PERCENT => out.push(about(
                Level::Action,
                format!("{said} is off by {:+.1} %: the servo turns more or less than its ticks say; keep using the calibrated model, which has the corrected scale", c * 100.0),
                &p.name,
            )),
            _ => {}
        }
    }
}

fn error_advice(r: &CalibrationReport, out: &mut Vec<Advice>) {
    let train = r.train.after.mean_mm;
    if let Some(test) = r.test {
        let (before, after) = (test.before.mean_mm, test.after.mean_mm);
        if after >= before {
            out.push(item(
                Level::Action,
                format!("calibration did not help on the test set ({before:.2} → {after:.2} mm): check the measurements and the nominal model"),
            ));
        }
        if after > OVERFIT_RATIO * train && after - train > OVERFIT_MIN_GAP_MM {
            out.push(item(
                Level::Action,
                format!(
                    "test error {after:.2} mm ≫ training error {train:.2} mm: the model overfits; take more measurements spread over the workspace or free fewer parameters"
                ),
            ));
        }
        if test.after.median_mm > 0.0
            && test.after.max_mm > OUTLIER_MAX_OVER_MEDIAN * test.after.median_mm
        {
            out.push(item(
                Level::Note,
                format!(
                    "a few test measurements are far off (largest {:.1} mm, median {:.1} mm): look for wrong optical measurements",
                    test.after.max_mm, test.after.median_mm
                ),
            ));
        }
        match r.noise_floor {
            Some(floor) if after > ABOVE_FLOOR_RATIO * floor.mean_mm => out.push(item(
                Level::Action,
                format!(
                    "calibrated test error {after:.2} mm is well above the noise floor {:.2} mm: the model misses an effect ({})",
                    floor.mean_mm,
                    missing_effect_hint(r)
                ),
            )),
            Some(floor) => out.push(item(
                Level::Good,
                format!(
                    "calibrated test error {after:.2} mm is near the noise floor {:.2} mm: only better measurements can improve it",
                    floor.mean_mm
                ),
            )),
            None => {}
        }
    }
}

/// What to try when the model misses an effect, given what the calibration already chose.
fn missing_effect_hint(r: &CalibrationReport) -> String {
    let freed = r
        .calibration
        .selection
        .as_ref()
        .map(|s| s.freed())
        .unwrap_or_default();
    let untried: Vec<&str> = Term::ALL
        .into_iter()
        .filter(|t| !freed.contains(t))
        .map(Term::describe)
        .collect();
    if untried.is_empty() {
        "servo scale, gravity compliance and non-linearity are already free: look for backlash (approach every pose from one side), an unknown base pose or a loose part".into()
    } else {
        format!(
            "calibrate with `--terms auto` to let the data choose {}; also Hayati β or an unknown base pose",
            untried.join(", ")
        )
    }
}

/// The terms beyond geometry the data chose, and what that means for the exports.
fn selection_advice(r: &CalibrationReport, out: &mut Vec<Advice>) {
    let Some(sel) = &r.calibration.selection else {
        return;
    };
    let freed = sel.freed();
    for d in sel.decisions.iter().filter(|d| d.freed) {
        out.push(item(Level::Note, d.summary.clone()));
    }
    for n in &sel.notes {
        out.push(item(Level::Note, n.clone()));
    }
    let suggested: Vec<String> = sel
        .decisions
        .iter()
        .filter(|d| !d.freed && d.forced)
        .filter_map(|d| d.held_out_mm.map(|(a, b)| (d, a, b)))
        .filter(|(_, a, b)| *b < a * (1.0 - SelectOptions::default().min_gain))
        .map(|(d, a, b)| format!("{} (held-out error {a:.2} → {b:.2} mm)", d.term.describe()))
        .collect();
    if !suggested.is_empty() {
        out.push(item(
            Level::Action,
            format!(
                "the data suggests terms that were kept fixed as asked: {}",
                suggested.join("; ")
            ),
        ));
    }
    if !freed.is_empty() {
        let what: Vec<&str> = freed.iter().map(|t| t.describe()).collect();
        out.push(item(
            Level::Note,
            format!(
                "{} are in the calibrated model (model.toml, used by `armcal predict`, `ik` and `grasp`); LeRobot's and Manus's calibration files hold joint offsets only, so an export there refits the joint zeros and loses them (it says how much accuracy survives)",
                what.join(", ")
            ),
        ));
    }
}

fn solver_advice(r: &CalibrationReport, out: &mut Vec<Advice>) {
    let cal = &r.calibration;
    match cal.solver.method {
        Method::Lm if !cal.solver.termination.converged() => out.push(item(
            Level::Action,
            format!(
                "the solver stopped without converging ({:?} after {} iterations): raise the iteration limit or check the data",
                cal.solver.termination, cal.solver.iterations
            ),
        )),
        Method::Paper => {
            let n = cal.curve.len();
            if n >= 10 {
                let tail = &cal.curve[n - 1 - n / 10..];
                let (first, last) = (tail[0].loss, tail[tail.len() - 1].loss);
                if first > 0.0 && (first - last) / first > STILL_IMPROVING_FRACTION {
                    out.push(item(
                        Level::Note,
                        format!(
                            "the seed's gradient descent was still improving at step {} (loss {first:.2} → {last:.2} over the last tenth): run more steps or use LM",
                            n - 1
                        ),
                    ));
                }
            }
        }
        Method::Lm => {}
    }
    for c in &cal.correlations {
        out.push(item(
            Level::Action,
            format!(
                "{} and {} cannot be told apart well (correlation {:+.2}; {} and {} in the parameter table): add poses that move them differently (wider joint ranges, other arm configurations)",
                plain_name(&cal.model, &c.a),
                plain_name(&cal.model, &c.b),
                c.rho,
                c.a,
                c.b
            ),
        ));
    }
    if let Some(u) = &cal.workspace_uncertainty {
        if u.max_mm > UNCERTAINTY_MM {
            out.push(item(
                Level::Note,
                format!(
                    "predicted model uncertainty reaches {:.2} mm (mean {:.2} mm): add poses where it is largest",
                    u.max_mm, u.mean_mm
                ),
            ));
        }
    }
    if let Some(id) = &cal.identifiability {
        if !id.findings.is_empty() {
            out.push(item(
                Level::Note,
                format!(
                    "{} parameter(s) cannot be identified from these poses and were kept at their nominal value (see the findings); this is expected for DH redundancies",
                    id.findings.len()
                ),
            ));
        }
    }
}

/// What to do next after this calibration, most urgent first.
pub fn advise(r: &CalibrationReport) -> Vec<Advice> {
    let mut out = Vec::new();
    parameter_advice(r, &mut out);
    error_advice(r, &mut out);
    selection_advice(r, &mut out);
    solver_advice(r, &mut out);
    let rank = |l: Level| match l {
        Level::Action => 0,
        Level::Note => 1,
        Level::Good => 2,
    };
    out.sort_by_key(|a| rank(a.level));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_field_parses_names() {
        assert_eq!(row_field("row3.theta"), Some((3, "theta")));
        assert_eq!(row_field("base.x"), None);
        assert_eq!(row_field("rowx.a"), None);
    }

    #[test]
    fn parameters_are_named_in_the_users_words() {
        let manus = armcal_kinematics::builtin("manus").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(plain_name(&manus, "row3.theta"), "the zero of joint 3");
        assert_eq!(
            plain_name(&manus, "row2.a"),
            "the length (a) of the link moved by joint 2"
        );
        assert!(plain_name(&manus, "base.yaw").starts_with("the base's turn about z"));
        assert_eq!(plain_name(&manus, "something.else"), "something.else");
        let so101 = armcal_kinematics::builtin("so101").unwrap_or_else(|e| panic!("{e}"));
        let named = plain_name(&so101, "row2.theta");
        assert!(named.starts_with("the zero of joint 1 ("), "{named}");
        assert!(!named.contains("row"), "{named}");
        let fixed = plain_name(&so101, "row1.x");
        assert!(fixed.contains("fixed part before joint 1"), "{fixed}");
        assert!(how_to_re_zero("so101", 2, 1.5).contains("--format lerobot"));
        assert!(how_to_re_zero("manus", 2, 1.5).contains("--format manus"));
        assert!(how_to_re_zero("ur5", 2, 1.5).contains("by -1.5°"));
    }
}
