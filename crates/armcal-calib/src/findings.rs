//! The findings of the model selection in plain words: what each freed term came to, per joint.

use armcal_kinematics::{Dataset, Kinematics, ParamId};

use crate::calibrate::Calibration;
use crate::error::CalibError;
use crate::select::Term;

/// What the freed terms came to, per joint, in plain words.
pub(crate) fn findings_in_words(
    cal: &Calibration,
    train: &Dataset,
    chosen: &[Term],
) -> Result<Vec<String>, CalibError> {
    let k = Kinematics::new(&cal.model)?;
    let joint_of_row = |row: usize| -> String {
        let before = cal.model.rows[..row]
            .iter()
            .filter(|r| r.joint.is_some())
            .count();
        match &cal.model.rows[row].joint {
            Some(j) if j.name.is_empty() => format!("joint {}", before + 1),
            Some(j) => format!("joint {} ({})", before + 1, j.name),
            None => format!("row {}", row + 1),
        }
    };
    let mut out = Vec::new();
    if chosen.contains(&Term::Gains) {
        let mut gains: Vec<(usize, f64, Option<f64>)> = cal
            .params
            .iter()
            .zip(k.param_ids())
            .filter_map(|(p, id)| match id {
                ParamId::Gain { row } if p.estimated => Some((*row, p.calibrated - 1.0, p.std)),
                _ => None,
            })
            .filter(|(_, g, s)| g.abs() > 0.002 && s.is_none_or(|s| g.abs() > 3.0 * s))
            .collect();
        gains.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        let words: Vec<String> = gains
            .iter()
            .map(|(r, g, _)| format!("{}'s scale is off by {:+.1} %", joint_of_row(*r), g * 100.0))
            .collect();
        if !words.is_empty() {
            out.push(words.join("; "));
        }
    }
    if chosen.contains(&Term::Compliance) {
        // The largest first-order sag of each joint: its compliance times its largest torque.
        let torque = cal
            .model
            .gravity_torque_peaks(train.measurements.iter().map(|m| m.q.as_slice()))?;
        let words: Vec<String> = cal
            .model
            .rows
            .iter()
            .enumerate()
            .filter_map(|(r, row)| {
                let c = row.terms.compliance?.joint;
                let sag = c.abs() * torque.get(r).copied().unwrap_or(0.0);
                (sag > 0.05f64.to_radians()).then(|| {
                    format!(
                        "gravity compliance of {}: {:.2}°/N·m (up to {:.2}° of sag in these poses)",
                        joint_of_row(r),
                        c.to_degrees(),
                        sag.to_degrees()
                    )
                })
            })
            .collect();
        if !words.is_empty() {
            out.push(words.join("; "));
        }
    }
    if chosen.contains(&Term::Backlash) {
        let words: Vec<String> = cal
            .params
            .iter()
            .zip(k.param_ids())
            .filter_map(|(p, id)| match id {
                ParamId::Backlash { row } if p.estimated => Some((*row, p.calibrated, p.std)),
                _ => None,
            })
            .filter(|(_, b, s)| b.abs() > 0.02f64.to_radians() && s.is_none_or(|s| b.abs() > 3.0 * s))
            .map(|(r, b, _)| {
                format!(
                    "backlash of {}: {:.2}° each way ({:.2}° between approaching from below and from above)",
                    joint_of_row(r),
                    b.abs().to_degrees(),
                    2.0 * b.abs().to_degrees()
                )
            })
            .collect();
        if !words.is_empty() {
            out.push(words.join("; "));
        }
    }
    Ok(out)
}
