//! The model file's keys for non-geometric terms, coupled joints, branches and statics (units in key
//! names, exact round trip as the rest of the file):
//! ```toml
//! [[rows]]
//! # … geometry and joint keys …
//! nl_sin_deg = 0.05            # servo non-linearity: θ += nl_sin·sin q + nl_cos·(cos q − 1)
//! nl_cos_deg = -0.02
//! backlash_deg = 0.3           # θ += backlash·dir
//! compliance_deg_per_nm = 0.9  # joint compliance; compliance_x_deg_per_nm, compliance_y_deg_per_nm: transversal
//! mass_kg = 0.055              # a point mass on this row's output frame …
//! mass_x_mm = 10.0             # … at this position in that frame (mass_y_mm, mass_z_mm)
//! coupled = { kind = "revolute", joints = [2, 3], factors = [-1.0, -1.0] }  # instead of `joint`: θ += Σ f·q
//! [statics]                    # written only when not the default
//! gravity_x_m_per_s2 = 0.0     # gravity in the world frame (y, z likewise; default (0, 0, −9.80665))
//! solve = "first-order"        # or "equilibrium"
//! [[branches]]                 # a branch of a kinematic tree, attached after main-chain row `from_row`
//! name = "left"                # dataset columns x_left, y_left, z_left
//! from_row = 4
//! tool = { x_mm = -100.0 }
//! [[branches.rows]]            # its rows, numbered after the main chain's (and earlier branches')
//! ```

use toml::{Table, Value};

use crate::error::KinError;
use crate::model::{JointKind, Model, Row};
use crate::model_file::{
    Reader, Unit, put, read_rows, read_tool, rows_values, tool_table, unit_keys,
};
use crate::terms::{Branch, Compliance, Coupling, PointMass, RowTerms, StaticSolve, Statics};

/// The extra keys a row may carry.
pub(crate) fn term_keys() -> Vec<String> {
    let mut k = unit_keys(&["nl_sin", "nl_cos", "backlash"], Unit::Angle);
    k.extend(unit_keys(
        &["compliance", "compliance_x", "compliance_y"],
        Unit::Compliance,
    ));
    k.push("mass_kg".into());
    k.extend(unit_keys(&["mass_x", "mass_y", "mass_z"], Unit::Length));
    k.push("coupled".into());
    k
}

pub(crate) fn write_row_terms(t: &mut Table, r: &Row) {
    if let Some(c) = &r.coupling {
        let mut ct = Table::new();
        let kind = match c.kind {
            JointKind::Revolute => "revolute",
            JointKind::Prismatic => "prismatic",
        };
        ct.insert("kind".into(), Value::String(kind.into()));
        let joints = c.terms.iter().map(|&(j, _)| Value::Integer(j as i64 + 1));
        ct.insert("joints".into(), Value::Array(joints.collect()));
        let factors = c.terms.iter().map(|&(_, f)| Value::Float(f));
        ct.insert("factors".into(), Value::Array(factors.collect()));
        t.insert("coupled".into(), Value::Table(ct));
    }
    let terms = &r.terms;
    if let Some([s, c]) = terms.nonlinear {
        put(t, "nl_sin", Unit::Angle, s);
        put(t, "nl_cos", Unit::Angle, c);
    }
    if let Some(b) = terms.backlash {
        put(t, "backlash", Unit::Angle, b);
    }
    if let Some(c) = &terms.compliance {
        put(t, "compliance", Unit::Compliance, c.joint);
        if let Some([x, y]) = c.transversal {
            put(t, "compliance_x", Unit::Compliance, x);
            put(t, "compliance_y", Unit::Compliance, y);
        }
    }
    if let Some(m) = &terms.mass {
        put(t, "mass", Unit::Mass, m.kg);
        for (k, v) in ["mass_x", "mass_y", "mass_z"].iter().zip(m.position) {
            put(t, k, Unit::Length, v);
        }
    }
}

pub(crate) fn read_row_terms(
    r: &Reader,
    t: &Table,
    at: &str,
) -> Result<(Option<Coupling>, RowTerms), KinError> {
    let coupling = match t.get("coupled") {
        None => None,
        Some(Value::Table(ct)) => Some(read_coupling(r, ct, &format!("{at}.coupled"))?),
        Some(_) => return Err(r.err(format!("{at}.coupled: expected a table"))),
    };
    let ang = |k: &str| r.opt_unit(t, k, Unit::Angle, at);
    let nonlinear = match (ang("nl_sin")?, ang("nl_cos")?) {
        (None, None) => None,
        (s, c) => Some([s.unwrap_or(0.0), c.unwrap_or(0.0)]),
    };
    let comp = |k: &str| r.opt_unit(t, k, Unit::Compliance, at);
    let compliance = match (
        comp("compliance")?,
        comp("compliance_x")?,
        comp("compliance_y")?,
    ) {
        (None, None, None) => None,
        (j, None, None) => Some(Compliance {
            joint: j.unwrap_or(0.0),
            transversal: None,
        }),
        (j, x, y) => Some(Compliance {
            joint: j.unwrap_or(0.0),
            transversal: Some([x.unwrap_or(0.0), y.unwrap_or(0.0)]),
        }),
    };
    let pos = |k: &str| r.opt_unit(t, k, Unit::Length, at);
    let mass = match (
        r.opt_unit(t, "mass", Unit::Mass, at)?,
        pos("mass_x")?,
        pos("mass_y")?,
        pos("mass_z")?,
    ) {
        (None, None, None, None) => None,
        (None, ..) => return Err(r.err(format!("{at}: a mass position needs mass_kg"))),
        (Some(kg), x, y, z) => Some(PointMass {
            kg,
            position: [x.unwrap_or(0.0), y.unwrap_or(0.0), z.unwrap_or(0.0)],
        }),
    };
    let terms = RowTerms {
        nonlinear,
        backlash: ang("backlash")?,
        compliance,
        mass,
    };
    Ok((coupling, terms))
}

fn read_coupling(r: &Reader, ct: &Table, at: &str) -> Result<Coupling, KinError> {
    r.check_keys(ct, &["kind", "joints", "factors"], at)?;
    let kind = match ct.get("kind").and_then(Value::as_str).unwrap_or("revolute") {
        "revolute" => JointKind::Revolute,
        "prismatic" => JointKind::Prismatic,
        other => return Err(r.err(format!("{at}.kind: unknown kind '{other}'"))),
    };
    let list = |k: &str| match ct.get(k) {
        Some(Value::Array(a)) => Ok(a.clone()),
        _ => Err(r.err(format!("{at}.{k}: expected an array"))),
    };
    let (joints, factors) = (list("joints")?, list("factors")?);
    if joints.len() != factors.len() {
        return Err(r.err(format!(
            "{at}: {} joints but {} factors",
            joints.len(),
            factors.len()
        )));
    }
    let mut terms = Vec::new();
    for (j, f) in joints.iter().zip(&factors) {
        let j = match j.as_integer() {
            Some(j) if j >= 1 => j as usize - 1,
            _ => return Err(r.err(format!("{at}.joints: {j} is not a joint number (from 1)"))),
        };
        terms.push((j, r.num(f, &format!("{at}.factors"))?));
    }
    Ok(Coupling { kind, terms })
}

/// Writes `[statics]` (when not the default) and `[[branches]]`.
pub(crate) fn write_tree(root: &mut Table, model: &Model) {
    if model.statics != Statics::default() {
        let mut st = Table::new();
        for (k, v) in ["gravity_x", "gravity_y", "gravity_z"]
            .iter()
            .zip(model.statics.gravity)
        {
            put(&mut st, k, Unit::Acceleration, v);
        }
        let solve = match model.statics.solve {
            StaticSolve::FirstOrder => "first-order",
            StaticSolve::Equilibrium => "equilibrium",
        };
        st.insert("solve".into(), Value::String(solve.into()));
        root.insert("statics".into(), Value::Table(st));
    }
    if !model.branches.is_empty() {
        let branches = model
            .branches
            .iter()
            .map(|b| {
                let mut bt = Table::new();
                bt.insert("name".into(), Value::String(b.name.clone()));
                bt.insert("from_row".into(), Value::Integer(b.from_row as i64));
                bt.insert("tool".into(), Value::Table(tool_table(&b.tool)));
                bt.insert("rows".into(), Value::Array(rows_values(&b.rows)));
                Value::Table(bt)
            })
            .collect();
        root.insert("branches".into(), Value::Array(branches));
    }
}

/// Reads `[statics]` and `[[branches]]` (both optional).
pub(crate) fn read_tree(r: &Reader, root: &Table) -> Result<(Vec<Branch>, Statics), KinError> {
    let mut statics = Statics::default();
    match root.get("statics") {
        None => {}
        Some(Value::Table(st)) => {
            let mut allowed =
                unit_keys(&["gravity_x", "gravity_y", "gravity_z"], Unit::Acceleration);
            allowed.push("solve".into());
            let allowed: Vec<&str> = allowed.iter().map(String::as_str).collect();
            r.check_keys(st, &allowed, "statics")?;
            for (i, k) in ["gravity_x", "gravity_y", "gravity_z"].iter().enumerate() {
                if let Some(v) = r.opt_unit(st, k, Unit::Acceleration, "statics")? {
                    statics.gravity[i] = v;
                }
            }
            statics.solve = match st.get("solve").and_then(Value::as_str) {
                None | Some("first-order") => StaticSolve::FirstOrder,
                Some("equilibrium") => StaticSolve::Equilibrium,
                Some(other) => {
                    return Err(r.err(format!(
                        "statics.solve: unknown '{other}' (first-order, equilibrium)"
                    )));
                }
            };
        }
        Some(_) => return Err(r.err("statics: expected a table".into())),
    }
    let mut branches = Vec::new();
    match root.get("branches") {
        None => {}
        Some(Value::Array(a)) => {
            let mut first_row = match root.get("rows") {
                Some(Value::Array(rows)) => rows.len(),
                _ => 0,
            };
            for (i, v) in a.iter().enumerate() {
                let at = format!("branches[{i}]");
                let Value::Table(bt) = v else {
                    return Err(r.err(format!("{at}: expected a table")));
                };
                r.check_keys(bt, &["name", "from_row", "tool", "rows"], &at)?;
                let name = bt
                    .get("name")
                    .and_then(Value::as_str)
                    .ok_or_else(|| r.err(format!("{at}.name: missing")))?
                    .to_string();
                let from_row = match bt.get("from_row").and_then(Value::as_integer) {
                    Some(n) if n >= 0 => n as usize,
                    _ => {
                        return Err(
                            r.err(format!("{at}.from_row: expected a row count (0 = base)"))
                        );
                    }
                };
                let tool = read_tool(r, bt.get("tool"), &format!("{at}.tool"))?;
                let rows_v = match bt.get("rows") {
                    Some(Value::Array(rows)) => rows,
                    _ => return Err(r.err(format!("{at}.rows: missing array of tables"))),
                };
                let rows = read_rows(r, rows_v, first_row, &format!("{at}.rows"))?;
                first_row += rows.len();
                branches.push(Branch {
                    name,
                    from_row,
                    rows,
                    tool,
                });
            }
        }
        Some(_) => return Err(r.err("branches: expected an array of tables".into())),
    }
    Ok((branches, statics))
}
