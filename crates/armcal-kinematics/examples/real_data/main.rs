//! Which model terms real data needs: calibrates model variants on public real datasets with a small local
//! Levenberg–Marquardt (truncated SVD on scaled columns, so redundant parameters are dropped as the
//! identifiability analysis would) and prints the mean position error per variant on held-out poses.
//!
//! `cargo run --release -p armcal-kinematics --example real_data -- wam` — Barrett WAM, laser tracker,
//! `data/wam-laser-tracker` (216 grid poses to train, the 20 random poses to test, the authors' split).
//! `cargo run --release -p armcal-kinematics --example real_data -- justin FILE` — DLR's Agile Justin,
//! Vicon, two markers at once; FILE is the `dataset/measurements.csv` of `dlr-alr/dlr-elastic-calibration`
//! converted by `tools/laser_tracker_data/convert_justin.py` (not in this repository: no licence is stated).

#![allow(clippy::expect_used, clippy::unwrap_used)] // a prototype: a failure stops it with its reason

mod justin;
mod ur5;
mod wam;

use std::path::{Path, PathBuf};

use armcal_kinematics::*;
use nalgebra::{DMatrix, DVector, Point3};

/// One measurement: joints, approach directions, and the measured point of each tool (if measured).
#[derive(Clone)]
struct Sample {
    q: Vec<f64>,
    dirs: Option<Vec<f64>>,
    targets: Vec<Option<Point3<f64>>>,
}

/// Singular values below this fraction of the largest (on unit-norm columns) are treated as redundant
/// (`ARMCAL_SVD_CUTOFF` overrides it).
const SVD_RELATIVE_CUTOFF: f64 = 1e-9;
const MAX_ITERATIONS: usize = 200;

fn svd_cutoff() -> f64 {
    std::env::var("ARMCAL_SVD_CUTOFF")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(SVD_RELATIVE_CUTOFF)
}

fn residuals(
    k: &Kinematics,
    s: &[Sample],
    free: &[usize],
    jac: bool,
) -> (DVector<f64>, DMatrix<f64>) {
    try_residuals(k, s, free, jac).unwrap_or_else(|| {
        (
            DVector::from_element(1, f64::INFINITY),
            DMatrix::zeros(0, free.len()),
        )
    })
}

/// `None` when the model cannot be evaluated (a static equilibrium that does not settle).
fn try_residuals(
    k: &Kinematics,
    s: &[Sample],
    free: &[usize],
    jac: bool,
) -> Option<(DVector<f64>, DMatrix<f64>)> {
    let rows: usize = s
        .iter()
        .map(|x| x.targets.iter().flatten().count() * 3)
        .sum();
    let mut r = DVector::zeros(rows);
    let mut j = DMatrix::zeros(if jac { rows } else { 0 }, free.len());
    let mut at = 0;
    for x in s {
        let dirs = x.dirs.as_deref();
        if jac {
            let tj = k.tool_jacobians(&x.q, dirs).ok()?;
            for (t, target) in x.targets.iter().enumerate() {
                let Some(m) = target else { continue };
                let p = tj[t].world_from_tool.translation.vector;
                for a in 0..3 {
                    r[at + a] = p[a] - m[a];
                    for (c, &f) in free.iter().enumerate() {
                        j[(at + a, c)] = tj[t].d_position_d_params[(a, f)];
                    }
                }
                at += 3;
            }
        } else {
            let poses = k.tool_poses(&x.q, dirs).ok()?;
            for (t, target) in x.targets.iter().enumerate() {
                let Some(m) = target else { continue };
                let p = poses[t].translation.vector;
                for a in 0..3 {
                    r[at + a] = p[a] - m[a];
                }
                at += 3;
            }
        }
    }
    Some((r, j))
}

/// Levenberg–Marquardt on the free parameters; returns the number of parameters the data determined.
fn fit(k: &mut Kinematics, s: &[Sample], free: &[usize]) -> usize {
    if free.is_empty() {
        return 0;
    }
    let mut lambda = 1e-3;
    let mut rank = 0;
    for _ in 0..MAX_ITERATIONS {
        let Some((r, j)) = try_residuals(k, s, free, true) else {
            break;
        };
        let cost = r.norm_squared();
        let norms: Vec<f64> = (0..free.len()).map(|c| j.column(c).norm()).collect();
        let top = norms.iter().copied().fold(0.0, f64::max);
        // A column that is zero at this point (a mass while every compliance is zero) waits for the next step.
        let live: Vec<bool> = norms.iter().map(|&n| n > 1e-12 * top).collect();
        let scale: Vec<f64> = norms
            .iter()
            .zip(&live)
            .map(|(&n, &l)| if l { n } else { 1.0 })
            .collect();
        let mut js = j.clone();
        for (c, sc) in scale.iter().enumerate() {
            let f = if live[c] { 1.0 / sc } else { 0.0 };
            js.column_mut(c).scale_mut(f);
        }
        let svd = js.svd(true, true);
        let (u, vt) = (svd.u.expect("u"), svd.v_t.expect("v"));
        let smax = svd.singular_values.max();
        let utr = u.transpose() * &r;
        let cutoff = svd_cutoff();
        let mut improved = false;
        for _ in 0..12 {
            let mut z = DVector::zeros(free.len());
            rank = 0;
            for (i, &sv) in svd.singular_values.iter().enumerate() {
                if sv > cutoff * smax {
                    rank += 1;
                    let f = sv / (sv * sv + lambda * smax * smax);
                    z -= vt.row(i).transpose() * (f * utr[i]);
                }
            }
            let mut p = k.params().to_vec();
            for (c, &f) in free.iter().enumerate() {
                if live[c] {
                    p[f] += z[c] / scale[c];
                }
            }
            let old = k.params().to_vec();
            k.set_params(&p).expect("params");
            let new_cost = residuals(k, s, free, false).0.norm_squared();
            if new_cost < cost {
                lambda = (lambda / 4.0).max(1e-12);
                improved = (cost - new_cost) > 1e-12 * cost;
                break;
            }
            k.set_params(&old).expect("params");
            lambda *= 8.0;
        }
        if !improved {
            break;
        }
    }
    rank
}

fn distances_mm(k: &Kinematics, s: &[Sample]) -> Vec<f64> {
    let (r, _) = residuals(k, s, &[], false);
    (0..r.len() / 3)
        .map(|i| r.fixed_rows::<3>(3 * i).norm() * 1000.0)
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn free_where(k: &Kinematics, pred: impl Fn(&ParamId) -> bool) -> Vec<usize> {
    k.param_ids()
        .iter()
        .enumerate()
        .filter(|(_, id)| pred(id))
        .map(|(i, _)| i)
        .collect()
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn read_samples(path: &Path, n_joints: usize, dirs: bool) -> Vec<Sample> {
    let d = read_dataset_with_extras(path, Some(n_joints), &[]).expect("dataset");
    d.dataset
        .measurements
        .iter()
        .zip(&d.extras)
        .map(|(m, e)| Sample {
            q: m.q.clone(),
            dirs: if dirs { e.dirs.clone() } else { None },
            targets: vec![Some(m.position)],
        })
        .collect()
}

/// The Barrett WAM (7-DOF): the built-in `wam` (standard DH of libbarrett's `config/wam7w.conf`) with the
/// link masses of its `dynamics` section as point masses on each link's frame.
fn wam_nominal() -> Model {
    let mut m = builtin("wam").expect("wam");
    for (r, &(kg, position)) in m.rows.iter_mut().zip(WAM_LINK_MASSES.iter()) {
        r.terms.mass = Some(PointMass { kg, position });
    }
    m
}

/// Adds a term to every joint row of a model (with a closure on the row index and row).
fn with_terms(m: &Model, f: impl Fn(usize, &mut Row)) -> Model {
    let mut m = m.clone();
    for i in 0..m.row_count() {
        if let Some(r) = m.row_mut(i) {
            f(i, r);
        }
    }
    m
}

fn is_geometric(id: &ParamId) -> bool {
    matches!(
        id,
        ParamId::Dh { .. }
            | ParamId::Rigid { .. }
            | ParamId::Base(_)
            | ParamId::Tool(_)
            | ParamId::BranchTool { .. }
    )
}

struct Variant {
    name: &'static str,
    model: Model,
    free: Box<dyn Fn(&ParamId) -> bool>,
    dirs: bool,
}

fn run_variants(
    variants: Vec<Variant>,
    train: &dyn Fn(bool) -> Vec<Sample>,
    test: &dyn Fn(bool) -> Vec<Sample>,
) {
    println!("| model | free params (rank) | train mean mm | test mean mm | test p95 mm |");
    println!("|---|---|---|---|---|");
    let only = std::env::var("ARMCAL_VARIANTS").unwrap_or_default();
    for v in variants {
        if !only.is_empty() && !only.split(',').any(|o| v.name.contains(o)) {
            continue;
        }
        let (tr, te) = (train(v.dirs), test(v.dirs));
        let mut k = Kinematics::new(&v.model).expect("model");
        // Start from a rigid fit of the geometry (base and tool), then free the variant's set.
        let geo = free_where(&k, |id| {
            matches!(
                id,
                ParamId::Base(_) | ParamId::Tool(_) | ParamId::BranchTool { .. }
            )
        });
        fit(&mut k, &tr, &geo);
        // Then the geometry the variant frees, then everything it frees (non-geometric terms start at zero).
        let geometric = free_where(&k, |id| (v.free)(id) && is_geometric(id));
        fit(&mut k, &tr, &geometric);
        let free = free_where(&k, |id| (v.free)(id));
        let rank = fit(&mut k, &tr, &free);
        let (dtr, mut dte) = (distances_mm(&k, &tr), distances_mm(&k, &te));
        dte.sort_by(f64::total_cmp);
        let p95 = dte[((dte.len() as f64 * 0.95).ceil() as usize)
            .saturating_sub(1)
            .min(dte.len() - 1)];
        println!(
            "| {} | {} ({rank}) | {:.3} | {:.3} | {:.3} |",
            v.name,
            free.len(),
            mean(&dtr),
            mean(&dte),
            p95
        );
        if std::env::var_os("ARMCAL_SHOW_TERMS").is_some() {
            for (i, id) in k.param_ids().iter().enumerate() {
                if id.is_non_geometric() && free.contains(&i) {
                    println!("    {} = {:.6e} {}", id.name(), k.params()[i], id.si_unit());
                }
            }
        }
    }
}

/// Joint approach directions from the order of the rows: the sign of each joint's move from the previous row.
fn dirs_from_order(s: &mut [Sample]) {
    let mut prev: Option<Vec<f64>> = None;
    for x in s.iter_mut() {
        let d = match &prev {
            None => vec![0.0; x.q.len()],
            Some(p) => {
                x.q.iter()
                    .zip(p)
                    .map(|(a, b)| (a - b).signum() * f64::from(u8::from(a != b)))
                    .collect()
            }
        };
        prev = Some(x.q.clone());
        x.dirs = Some(d);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("wam") | None => wam::wam(),
        Some("ur5") => ur5::ur5(),
        Some("justin") => match args.get(1) {
            Some(p) => justin::justin(Path::new(p)),
            None => eprintln!("justin needs the converted measurements file"),
        },
        Some(other) => eprintln!("unknown dataset {other} (wam, ur5, justin FILE)"),
    }
}
