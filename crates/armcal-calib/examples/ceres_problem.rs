//! The calibration problem of `armcal calibrate` written for the Ceres Solver comparison in
//! `tools/ceres_compare/`, and the check that both solvers found the same model.
//!
//! `cargo run --release -p armcal-calib --example ceres_problem -- export <model> <train.csv> <problem.txt>`
//! runs armcal's defaults (Hayati β on parallel axes, identifiability, Huber with the scale re-estimated
//! from the MAD over three rounds) and writes the standard-DH model, its start values, the free
//! parameters armcal keeps and the solver settings as whitespace-separated text.
//!
//! `… -- check <armcal-out-dir> <ceres-result.txt> <train.csv>` compares the calibrated models of both
//! (tool positions on the training joint states, parameters, standard deviations).

use std::fmt::Write as _;
use std::path::Path;

use armcal_calib::calibrate::{HAYATI_MAX_ANGLE_DEG, MEDIAN_CHI3, ROBUST_K_SIGMAS, ROBUST_ROUNDS};
use armcal_calib::{CalibOptions, LossKind, calibrate};
use armcal_kinematics::{
    DhConvention, DhField, JointKind, Kinematics, ParamId, PoseField, RowGeometry, Tool,
    load_model, load_model_file, read_dataset,
};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        ["export", model, train, out] => export(model, Path::new(train), Path::new(out)),
        ["check", dir, result, train] => check(Path::new(dir), Path::new(result), Path::new(train)),
        _ => Err("usage: ceres_problem export <model> <train.csv> <problem.txt> | check <armcal-out-dir> <ceres-result.txt> <train.csv>".into()),
    }
}

fn export(model: &str, train_path: &Path, out: &Path) -> Result<()> {
    let nominal = load_model(model)?;
    let train = read_dataset(train_path, Some(nominal.n_joints()))?;
    if train.measurements.iter().any(|m| m.orientation.is_some()) {
        return Err("the comparison covers position measurements only".into());
    }
    let opts = CalibOptions::default();
    if opts.loss != LossKind::Huber || opts.priors.is_some() || opts.free_gains {
        return Err("the comparison follows armcal's default options".into());
    }
    let cal = calibrate(&nominal, &train, None, &opts)?;
    let free = cal
        .identifiability
        .as_ref()
        .map(|i| i.kept.clone())
        .ok_or("no identifiability analysis")?;
    let mut start = nominal.clone();
    let rows = start.add_hayati_beta_where_parallel(HAYATI_MAX_ANGLE_DEG.to_radians());
    if rows != cal.hayati_rows {
        return Err("Hayati rows differ from the calibration's".into());
    }
    let k = Kinematics::new(&start)?;
    let ids = k.param_ids();
    let idx = |id: ParamId| -> Result<usize> {
        ids.iter()
            .position(|&x| x == id)
            .ok_or_else(|| format!("the model has no parameter {}", id.name()).into())
    };
    let pose = |f: &dyn Fn(PoseField) -> ParamId| -> Result<String> {
        let mut s = String::new();
        for field in PoseField::ALL {
            write!(s, " {}", idx(f(field))?)?;
        }
        Ok(s)
    };
    let mut s = String::from("armcal-ceres-problem 1\n");
    writeln!(s, "params {}", ids.len())?;
    for (id, v) in ids.iter().zip(k.params()) {
        writeln!(s, "{} {v:.17e}", id.name())?;
    }
    // world_from_base = Tx Ty Tz Rz(yaw) Ry(pitch) Rx(roll); indices in PoseField order x y z roll pitch yaw.
    writeln!(s, "base{}", pose(&ParamId::Base)?)?;
    writeln!(s, "rows {}", start.rows.len())?;
    for (row, r) in start.rows.iter().enumerate() {
        let RowGeometry::Dh(dh) = &r.geometry else {
            return Err("the comparison covers DH rows only".into());
        };
        if dh.convention != DhConvention::Standard
            || r.joint
                .as_ref()
                .is_some_and(|j| j.kind != JointKind::Revolute)
        {
            return Err("the comparison covers standard DH rows with revolute joints".into());
        }
        let p = |field| idx(ParamId::Dh { row, field });
        let beta = match dh.beta {
            Some(_) => p(DhField::Beta)? as i64,
            None => -1,
        };
        let gain = match r.joint {
            Some(_) => idx(ParamId::Gain { row })? as i64,
            None => -1,
        };
        // A = Tz(d)·Rz(θ₀ + g·q)·Tx(a)·Rx(α)[·Ry(β)]
        writeln!(
            s,
            "dh {} {} {} {} {beta} {gain}",
            p(DhField::A)?,
            p(DhField::D)?,
            p(DhField::Alpha)?,
            p(DhField::Theta)?
        )?;
    }
    if !matches!(start.tool, Tool::Point(_)) {
        return Err("the comparison covers a tool point".into());
    }
    let tool: Vec<String> = [PoseField::X, PoseField::Y, PoseField::Z]
        .iter()
        .map(|&f| idx(ParamId::Tool(f)).map(|i| i.to_string()))
        .collect::<Result<_>>()?;
    writeln!(s, "tool {}", tool.join(" "))?;
    let free_list: Vec<String> = free.iter().map(usize::to_string).collect();
    writeln!(s, "free {} {}", free.len(), free_list.join(" "))?;
    writeln!(s, "sigma_m {:.17e}", opts.position_sigma_m)?;
    writeln!(s, "huber_k_sigmas {ROBUST_K_SIGMAS}")?;
    writeln!(s, "robust_rounds {ROBUST_ROUNDS}")?;
    writeln!(s, "median_chi3 {MEDIAN_CHI3}")?;
    writeln!(s, "max_iterations {}", opts.lm.max_iterations)?;
    writeln!(s, "ftol {:e}", opts.lm.ftol)?;
    writeln!(s, "xtol {:e}", opts.lm.xtol)?;
    writeln!(s, "gtol {:e}", opts.lm.gtol)?;
    std::fs::write(out, s)?;
    println!(
        "{} free of {} parameters (Hayati rows {:?}); armcal: {:?} after {} iterations",
        free.len(),
        ids.len(),
        rows,
        cal.solver.termination,
        cal.solver.iterations
    );
    Ok(())
}

/// `name value` lines after `params`, and `std name value` lines, of the Ceres result.
fn read_result(path: &Path) -> Result<(Vec<(String, f64)>, Vec<(String, f64)>)> {
    let text = std::fs::read_to_string(path)?;
    let (mut params, mut std) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["param", name, v] => params.push((name.to_string(), v.parse()?)),
            ["std", name, v] => std.push((name.to_string(), v.parse()?)),
            _ => {}
        }
    }
    Ok((params, std))
}

fn check(dir: &Path, result: &Path, train_path: &Path) -> Result<()> {
    let armcal_model = load_model_file(&dir.join("model.toml"))?;
    let ka = Kinematics::new(&armcal_model)?;
    let (params, std) = read_result(result)?;
    let names: Vec<String> = ka.param_ids().iter().map(ParamId::name).collect();
    let mut values = ka.params().to_vec();
    for (name, v) in &params {
        let i = names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| format!("armcal's model has no parameter {name}"))?;
        values[i] = *v;
    }
    let mut kc = ka.clone();
    kc.set_params(&values)?;
    let train = read_dataset(train_path, Some(armcal_model.n_joints()))?;
    let (mut max_mm, mut sum_mm) = (0.0f64, 0.0);
    for m in &train.measurements {
        let d = (ka.tool_position(&m.q)? - kc.tool_position(&m.q)?).norm() * 1000.0;
        max_mm = max_mm.max(d);
        sum_mm += d;
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json"))?)?;
    let armcal_std: Vec<(String, f64)> = report["calibration"]["params"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|p| Some((p["name"].as_str()?.to_string(), p["std"].as_f64()?)))
                .collect()
        })
        .unwrap_or_default();
    let worst_std = std
        .iter()
        .filter_map(|(n, s)| {
            let a = armcal_std.iter().find(|(m, _)| m == n)?.1;
            Some(((s - a) / a).abs())
        })
        .fold(0.0f64, f64::max);
    println!(
        "armcal vs Ceres: tool positions on the {} training states differ by {:.2e} mm mean, {:.2e} mm max; \
         parameter standard deviations by at most {:.1} % ({} compared)",
        train.len(),
        sum_mm / train.len().max(1) as f64,
        max_mm,
        worst_std * 100.0,
        std.len()
    );
    Ok(())
}
