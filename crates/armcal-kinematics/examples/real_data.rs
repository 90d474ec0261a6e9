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

fn wam() {
    let dir = repo("data/wam-laser-tracker");
    let train = |dirs| read_samples(&dir.join("wam_grid.csv"), 7, dirs);
    let test = |dirs| read_samples(&dir.join("wam_random.csv"), 7, dirs);
    // The nominal model reproduces the authors' targets (x_nominal) after a rigid tool/base fit?
    let nominal = wam_nominal();
    {
        let d = read_dataset_with_extras(&dir.join("wam_grid.csv"), Some(7), &[]).expect("grid");
        let text = std::fs::read_to_string(dir.join("wam_grid.csv")).expect("grid");
        let head: Vec<&str> = text.lines().next().unwrap_or("").split(',').collect();
        let xi = head
            .iter()
            .position(|h| *h == "x_nominal")
            .expect("x_nominal");
        let nominal_samples: Vec<Sample> = text
            .lines()
            .skip(1)
            .zip(&d.dataset.measurements)
            .map(|(line, m)| {
                let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap_or(0.0)).collect();
                Sample {
                    q: m.q.clone(),
                    dirs: None,
                    targets: vec![Some(Point3::new(f[xi], f[xi + 1], f[xi + 2]))],
                }
            })
            .collect();
        let mut k = Kinematics::new(&nominal).expect("wam");
        let geo = free_where(&k, |id| matches!(id, ParamId::Base(_) | ParamId::Tool(_)));
        fit(&mut k, &nominal_samples, &geo);
        let d = distances_mm(&k, &nominal_samples);
        println!(
            "WAM nominal (libbarrett standard DH) vs the authors' targets after a base+tool fit: mean {:.4} mm, max {:.4} mm",
            mean(&d),
            d.iter().copied().fold(0.0, f64::max)
        );
        let mut k = Kinematics::new(&nominal).expect("wam");
        fit(&mut k, &train(false), &geo);
        println!(
            "uncalibrated (nominal, base+tool fitted): train {:.3} mm, test {:.3} mm",
            mean(&distances_mm(&k, &train(false))),
            mean(&distances_mm(&k, &test(false)))
        );
    }
    let geometric = nominal.clone();
    // Compliance on joints 2-4, the cable-driven joints that carry the arm's weight (joint 1 is vertical and
    // carries none; the wrist joints carry almost none, so their compliance would only fit noise).
    let compliant = with_terms(&nominal, |i, r| {
        if (1..4).contains(&i) {
            r.terms.compliance = Some(Compliance {
                joint: 0.0,
                transversal: None,
            });
        }
    });
    let transversal = with_terms(&nominal, |i, r| {
        if (1..4).contains(&i) {
            r.terms.compliance = Some(Compliance {
                joint: 0.0,
                transversal: Some([0.0, 0.0]),
            });
        }
    });
    let nonlinear = |m: &Model| with_terms(m, |_, r| r.terms.nonlinear = Some([0.0, 0.0]));
    let backlash = |m: &Model| with_terms(m, |_, r| r.terms.backlash = Some(0.0));
    let payload = |m: &Model| {
        let mut m = m.clone();
        if let Some(r) = m.rows.last_mut() {
            r.terms.mass = Some(PointMass {
                kg: 1.0,
                position: [0.0, 0.0, 0.0],
            });
        }
        m
    };
    let geo = || Box::new(|id: &ParamId| is_geometric(id)) as Box<dyn Fn(&ParamId) -> bool>;
    let geo_gain = || {
        Box::new(|id: &ParamId| is_geometric(id) || matches!(id, ParamId::Gain { .. }))
            as Box<dyn Fn(&ParamId) -> bool>
    };
    let with_comp = |extra: fn(&ParamId) -> bool| {
        Box::new(move |id: &ParamId| {
            is_geometric(id)
                || matches!(id, ParamId::Gain { .. } | ParamId::Compliance { .. })
                || extra(id)
        }) as Box<dyn Fn(&ParamId) -> bool>
    };
    let none = |_: &ParamId| false;
    let nl = |id: &ParamId| matches!(id, ParamId::Nonlinear { .. });
    let bk = |id: &ParamId| matches!(id, ParamId::Backlash { .. });
    let pay = |id: &ParamId| {
        matches!(
            id,
            ParamId::Mass {
                row: 6,
                field: MassField::Kg
            }
        )
    };
    let variants = vec![
        Variant {
            name: "geometric (DH, base, tool)",
            model: geometric.clone(),
            free: geo(),
            dirs: false,
        },
        Variant {
            name: "+ gains",
            model: geometric.clone(),
            free: geo_gain(),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance (nominal masses)",
            model: compliant.clone(),
            free: with_comp(none),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance + payload mass",
            model: payload(&compliant),
            free: with_comp(pay),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint + transversal compliance",
            model: transversal.clone(),
            free: with_comp(none),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance + non-linearity",
            model: nonlinear(&compliant),
            free: with_comp(nl),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance + backlash (dir from step order)",
            model: backlash(&compliant),
            free: with_comp(bk),
            dirs: true,
        },
        Variant {
            name: "+ gains + backlash (no compliance)",
            model: backlash(&geometric),
            free: Box::new(|id: &ParamId| {
                is_geometric(id) || matches!(id, ParamId::Gain { .. } | ParamId::Backlash { .. })
            }),
            dirs: true,
        },
        Variant {
            name: "+ gains + joint + transversal compliance + backlash",
            model: backlash(&transversal),
            free: with_comp(bk),
            dirs: true,
        },
        Variant {
            name: "+ gains + joint compliance + backlash + non-linearity",
            model: nonlinear(&backlash(&compliant)),
            free: with_comp(|id| {
                matches!(id, ParamId::Backlash { .. } | ParamId::Nonlinear { .. })
            }),
            dirs: true,
        },
        Variant {
            name: "+ gains + joint compliance (equilibrium) + backlash",
            model: {
                let mut m = backlash(&compliant);
                m.statics.solve = StaticSolve::Equilibrium;
                m
            },
            free: with_comp(bk),
            dirs: true,
        },
        Variant {
            name: "+ gains + non-linearity (no compliance)",
            model: nonlinear(&geometric),
            free: Box::new(|id: &ParamId| {
                is_geometric(id) || matches!(id, ParamId::Gain { .. } | ParamId::Nonlinear { .. })
            }),
            dirs: false,
        },
    ];
    run_variants(variants, &train, &test);
}

/// A modified-DH row `Rx(α) Tx(a) Rz(θ+q) Tz(d)` (rokin's `[d, θ, a, α]` order).
fn mdh(d: f64, theta: f64, a: f64, alpha: f64, joint: Option<Joint>) -> Row {
    Row::new(
        RowGeometry::Dh(DhRow {
            convention: DhConvention::Modified,
            a,
            d,
            alpha,
            theta,
            beta: None,
        }),
        joint,
    )
}

/// A rigid row from a rotation matrix (rows) and a translation.
fn rigid(r: [[f64; 3]; 3], t: [f64; 3]) -> Row {
    let m = nalgebra::Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    );
    let rot = nalgebra::Rotation3::from_matrix(&m);
    let iso = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(t[0], t[1], t[2]),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
    );
    Row::new(RowGeometry::Rigid(Pose6::from_isometry(&iso)), None)
}

fn with_mass(mut r: Row, kg: f64, position: [f64; 3]) -> Row {
    r.terms.mass = Some(PointMass { kg, position });
    r
}

/// DLR's Agile Justin upper body as a tree: torso (3 joints and the coupled fourth, `q4 = −(q2 + q3)`), the
/// right arm as the main chain to the right-hand marker, the left arm and the head as branches. Geometry,
/// static frames and the CAD mass model (point masses) from DLR's `rokin` (`Robots/Justin19/justin19_par.py`,
/// `masses.py`); the base (Vicon camera → robot) and marker offsets from the dataset page.
fn justin_nominal() -> Model {
    use std::f64::consts::{FRAC_PI_2 as H, PI};
    let lim = 2.0 * PI;
    let j = |n: usize| Some(Joint::revolute(&format!("q{n}"), -lim, lim));
    let torso_m = [4.651, 5.470, 2.925, 5.759];
    let torso_c = [
        [1.3342422e-3, 1.5386544e-2, 7.4260405e-3],
        [2.1859133e-1, -1.3019641e-2, 6.2231342e-3],
        [1.5320139e-1, -2.2720538e-2, 1.9282567e-3],
        [5.3666155e-2, 7.4570502e-2, 6.8257189e-4],
    ];
    let arm_m = [2.6370, 2.326, 2.239, 2.204, 1.101, 1.641, 0.675];
    let right_c = [
        [-4.1410813e-4, 2.0290376e-2, -4.5943169e-2],
        [-2.9078800e-5, 1.1406515e-1, 1.6447191e-2],
        [-3.0257825e-5, 1.6511890e-2, -1.1329461e-1],
        [-3.0879429e-5, 1.1374485e-1, 1.6369065e-2],
        [1.0916025e-4, 2.1900792e-2, -1.0562437e-1],
        [4.9984737e-4, -7.8452020e-3, -8.7059954e-3],
        [2.9083180e-2, 7.8114352e-2, 1.9575027e-2],
    ];
    let left_c = [
        [4.1410813e-4, -2.0290376e-2, 4.5943169e-2],
        [2.9078800e-5, -1.1406515e-1, 1.6447191e-2],
        [-3.0257825e-5, -1.6511890e-2, 1.1329461e-1],
        [-3.0879429e-5, -1.1374485e-1, -1.6369065e-2],
        [-1.0916025e-4, 2.1900792e-2, 1.0562437e-1],
        [4.9984737e-4, -7.8452020e-3, 8.7059954e-3],
        [2.9083180e-2, 7.8114352e-2, -1.9575027e-2],
    ];
    // torso
    let mut rows = vec![rigid(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [0.0, 0.0, 0.5884],
    )];
    rows.push(with_mass(
        mdh(0.1055, 0.0, 0.0, 0.0, j(1)),
        torso_m[0],
        torso_c[0],
    ));
    rows.push(with_mass(
        mdh(0.0, -H, 0.0, -H, j(2)),
        torso_m[1],
        torso_c[1],
    ));
    rows.push(with_mass(
        mdh(0.0, 0.0, 0.3, 0.0, j(3)),
        torso_m[2],
        torso_c[2],
    ));
    let mut coupled = with_mass(mdh(0.0, 0.0, 0.3, 0.0, None), torso_m[3], torso_c[3]);
    coupled.coupling = Some(Coupling {
        kind: JointKind::Revolute,
        terms: vec![(1, -1.0), (2, -1.0)],
    });
    rows.push(coupled);
    let torso_rows = rows.len();
    let tcp = [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]];
    // right arm (main chain)
    rows.push(rigid(
        [[-0.866, 0.0, 0.5], [0.0, 1.0, 0.0], [-0.5, 0.0, -0.866]],
        [0.190, 0.088, -0.256],
    ));
    let right = [
        (0.0, 0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0, H),
        (0.4, -H, 0.0, -H),
        (0.0, 0.0, 0.0, H),
        (0.39, -PI, 0.0, -H),
        (0.0, H, 0.0, H),
        (0.0, -H, 0.0, H),
    ];
    for (i, &(d, th, a, al)) in right.iter().enumerate() {
        rows.push(with_mass(mdh(d, th, a, al, j(4 + i)), arm_m[i], right_c[i]));
    }
    rows.push(with_mass(
        rigid(tcp, [0.0, 0.118, 0.0]),
        2.0,
        [0.0, 0.0, 0.10],
    ));
    // left arm (branch)
    let mut left_rows = vec![rigid(
        [[0.866, 0.0, 0.5], [0.0, 1.0, 0.0], [-0.5, 0.0, 0.866]],
        [0.190, 0.088, 0.256],
    )];
    let left = [
        (0.0, 0.0, 0.0, PI),
        (0.0, 0.0, 0.0, H),
        (-0.4, -H, 0.0, -H),
        (0.0, 0.0, 0.0, H),
        (-0.39, 0.0, 0.0, -H),
        (0.0, H, 0.0, -H),
        (0.0, -H, 0.0, -H),
    ];
    for (i, &(d, th, a, al)) in left.iter().enumerate() {
        left_rows.push(with_mass(mdh(d, th, a, al, j(11 + i)), arm_m[i], left_c[i]));
    }
    left_rows.push(with_mass(
        rigid(tcp, [0.0, 0.118, 0.0]),
        2.0,
        [0.0, 0.0, 0.10],
    ));
    // head (branch, not measured: it only carries its mass)
    let head_rows = vec![
        rigid(
            [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            [0.235, 0.088, 0.0],
        ),
        mdh(0.0, 0.0, 0.0, 0.0, j(18)),
        with_mass(mdh(0.0, 0.0, 0.0, -H, j(19)), 3.0, [0.01, -0.14, 0.0]),
    ];
    // camera_from_base of the dataset page: x_base → camera y, y_base → camera −x.
    let base = Pose6 {
        x: -2.5,
        y: 2.0,
        z: 0.1,
        roll: 0.0,
        pitch: 0.0,
        yaw: H,
    };
    Model {
        name: "agile-justin".into(),
        rows,
        world_from_base: base,
        tool: Tool::Point([-0.1, -0.03, 0.1]),
        branches: vec![
            Branch {
                name: "left".into(),
                from_row: torso_rows,
                rows: left_rows,
                tool: Tool::Point([-0.1, 0.03, 0.05]),
            },
            Branch {
                name: "head".into(),
                from_row: torso_rows,
                rows: head_rows,
                tool: Tool::Point([0.0, 0.0, 0.0]),
            },
        ],
        statics: Statics::default(),
    }
}

fn justin(path: &Path) {
    let d = read_dataset_with_extras(path, Some(19), &["left"]).expect("justin dataset");
    let all: Vec<Sample> = d
        .dataset
        .measurements
        .iter()
        .zip(&d.extras)
        .map(|(m, e)| Sample {
            q: m.q.clone(),
            dirs: None,
            targets: vec![Some(m.position), e.branch_positions[0], None],
        })
        .collect();
    // Every fifth measurement is held out (100 test, 400 train).
    let test: Vec<Sample> = all.iter().step_by(5).cloned().collect();
    let train: Vec<Sample> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 5 != 0)
        .map(|(_, s)| s.clone())
        .collect();
    let nominal = justin_nominal();
    {
        let k = Kinematics::new(&nominal).expect("justin");
        for s in all.iter().take(3) {
            let p = k.tool_poses(&s.q, None).expect("poses");
            println!(
                "nominal right {:.3?} left {:.3?} | measured {:.3?} {:.3?}",
                p[0].translation.vector.as_slice(),
                p[1].translation.vector.as_slice(),
                s.targets[0].map(|t| [t.x, t.y, t.z]),
                s.targets[1].map(|t| [t.x, t.y, t.z])
            );
        }
    }
    // Compliance where the robot's weight loads a joint: the torso's four joints and each arm's first five
    // (as DLR's model; the wrist joints carry too little torque to be told from noise). Global rows (0-based):
    // torso 1..=4, right arm 6..=12, left arm 15..=21, head 24..=25.
    let loaded = |i: usize| (1..=4).contains(&i) || (6..=10).contains(&i) || (15..=19).contains(&i);
    let joints_terms = |transversal: bool| {
        with_terms(&nominal, move |i, r| {
            let revolute = r
                .joint
                .as_ref()
                .is_some_and(|j| j.kind == JointKind::Revolute)
                || r.coupling.is_some();
            if revolute && loaded(i) {
                r.terms.compliance = Some(Compliance {
                    joint: 0.0,
                    transversal: transversal.then_some([0.0, 0.0]),
                });
            }
        })
    };
    let geo = || Box::new(|id: &ParamId| is_geometric(id)) as Box<dyn Fn(&ParamId) -> bool>;
    let comp = || {
        Box::new(|id: &ParamId| is_geometric(id) || matches!(id, ParamId::Compliance { .. }))
            as Box<dyn Fn(&ParamId) -> bool>
    };
    let comp_gain = || {
        Box::new(|id: &ParamId| {
            is_geometric(id) || matches!(id, ParamId::Compliance { .. } | ParamId::Gain { .. })
        }) as Box<dyn Fn(&ParamId) -> bool>
    };
    let mut eq = joints_terms(true);
    eq.statics.solve = StaticSolve::Equilibrium;
    let variants = vec![
        Variant {
            name: "nominal (base and markers fitted)",
            model: nominal.clone(),
            free: Box::new(|_: &ParamId| false),
            dirs: false,
        },
        Variant {
            name: "geometric (DH, static frames, base, markers)",
            model: nominal.clone(),
            free: geo(),
            dirs: false,
        },
        Variant {
            name: "+ joint compliance (CAD masses)",
            model: joints_terms(false),
            free: comp(),
            dirs: false,
        },
        Variant {
            name: "+ joint + transversal compliance",
            model: joints_terms(true),
            free: comp(),
            dirs: false,
        },
        Variant {
            name: "+ joint + transversal compliance (equilibrium)",
            model: eq,
            free: comp(),
            dirs: false,
        },
        Variant {
            name: "+ joint + transversal compliance + gains",
            model: joints_terms(true),
            free: comp_gain(),
            dirs: false,
        },
        Variant {
            name: "+ joint + transversal compliance + masses",
            model: joints_terms(true),
            free: Box::new(|id: &ParamId| {
                is_geometric(id)
                    || matches!(
                        id,
                        ParamId::Compliance { .. }
                            | ParamId::Mass {
                                field: MassField::Kg,
                                ..
                            }
                    )
            }),
            dirs: false,
        },
    ];
    run_variants(variants, &|_| train.clone(), &|_| test.clone());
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

/// The UR5 of `data/ur5-laser-tracker` with the new terms offered: they must not make it worse.
/// Masses and centres of mass: Universal Robots' published UR5 dynamics parameters (DH link frames).
fn ur5() {
    let dir = repo("data/ur5-laser-tracker");
    let load = |file: &str, dirs: bool| {
        let mut s = read_samples(&dir.join(file), 6, false);
        if dirs {
            dirs_from_order(&mut s);
        }
        s
    };
    let masses = [
        (3.7, [0.0, -0.02561, 0.00193]),
        (8.393, [0.2125, 0.0, 0.11336]),
        (2.33, [0.15, 0.0, 0.0265]),
        (1.219, [0.0, -0.0018, 0.01634]),
        (1.219, [0.0, 0.0018, 0.01634]),
        (0.1879, [0.0, 0.0, -0.001159]),
    ];
    let mut nominal = builtin("ur5").expect("ur5");
    for (r, (kg, position)) in nominal.rows.iter_mut().zip(masses) {
        r.terms.mass = Some(PointMass { kg, position });
    }
    let compliant = with_terms(&nominal, |i, r| {
        if (1..4).contains(&i) {
            r.terms.compliance = Some(Compliance {
                joint: 0.0,
                transversal: None,
            });
        }
    });
    let backlash = with_terms(&compliant, |_, r| r.terms.backlash = Some(0.0));
    let nonlinear = with_terms(&compliant, |_, r| r.terms.nonlinear = Some([0.0, 0.0]));
    let g = |extra: fn(&ParamId) -> bool| {
        Box::new(move |id: &ParamId| is_geometric(id) || extra(id)) as Box<dyn Fn(&ParamId) -> bool>
    };
    let variants = vec![
        Variant {
            name: "geometric (DH, base, tool)",
            model: nominal.clone(),
            free: g(|_| false),
            dirs: false,
        },
        Variant {
            name: "+ gains",
            model: nominal.clone(),
            free: g(|id| matches!(id, ParamId::Gain { .. })),
            dirs: false,
        },
        Variant {
            name: "+ joint compliance",
            model: compliant.clone(),
            free: g(|id| matches!(id, ParamId::Compliance { .. })),
            dirs: false,
        },
        Variant {
            name: "+ joint compliance + backlash (dir from row order)",
            model: backlash,
            free: g(|id| matches!(id, ParamId::Compliance { .. } | ParamId::Backlash { .. })),
            dirs: true,
        },
        Variant {
            name: "+ joint compliance + non-linearity",
            model: nonlinear,
            free: g(|id| matches!(id, ParamId::Compliance { .. } | ParamId::Nonlinear { .. })),
            dirs: false,
        },
    ];
    run_variants(variants, &|d| load("ur5_grid.csv", d), &|d| {
        load("ur5_random.csv", d)
    });
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("wam") | None => wam(),
        Some("ur5") => ur5(),
        Some("justin") => match args.get(1) {
            Some(p) => justin(Path::new(p)),
            None => eprintln!("justin needs the converted measurements file"),
        },
        Some(other) => eprintln!("unknown dataset {other} (wam, ur5, justin FILE)"),
    }
}
