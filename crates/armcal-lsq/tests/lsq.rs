//! The least-squares core against closed forms: weighted linear least squares and its covariance,
//! masks, priors, robust losses, infeasible regions, termination reasons, and the pose increment and
//! Kabsch fit on random poses.

use armcal_lsq::{
    Block, Evaluation, Feasibility, FinalNormal, Loss, LsqError, Options, Problem, Solver,
    SqrtInfo, Termination, kabsch, pose,
};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// `y_j ≈ A_j x` in blocks of two rows, each with its own 2×2 square-root information.
struct Linear {
    a: Vec<[f64; 6]>,
    y: Vec<[f64; 2]>,
    l: Vec<[f64; 4]>,
    priors: Vec<(usize, f64, f64)>,
}

impl Problem for Linear {
    type State = Vec<f64>;
    type Error = LsqError;
    fn dim(&self, _: &Self::State) -> usize {
        3
    }
    fn evaluate(&self, x: &Vec<f64>, out: &mut Evaluation) -> Result<Feasibility, LsqError> {
        for ((a, y), l) in self.a.iter().zip(&self.y).zip(&self.l) {
            let r = [
                a[0] * x[0] + a[1] * x[1] + a[2] * x[2] - y[0],
                a[3] * x[0] + a[4] * x[1] + a[5] * x[2] - y[1],
            ];
            // column-major 2×3
            let j = [a[0], a[3], a[1], a[4], a[2], a[5]];
            out.block(&Block {
                residual: &r,
                columns: &[0, 1, 2],
                jacobian: &j,
                sqrt_info: SqrtInfo::Matrix(l),
            });
        }
        for &(i, m, s) in &self.priors {
            out.prior(i, x[i] - m, s);
        }
        Ok(Feasibility::Feasible)
    }
    fn retract(&self, x: &Vec<f64>, step: &[f64]) -> Result<Vec<f64>, LsqError> {
        Ok(x.iter().zip(step).map(|(a, b)| a + b).collect())
    }
    fn state_norm(&self, x: &Vec<f64>) -> f64 {
        x.iter().map(|v| v * v).sum::<f64>().sqrt()
    }
}

fn linear(seed: u64, n: usize) -> Linear {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth = [0.3, -1.2, 2.5];
    let mut p = Linear {
        a: Vec::new(),
        y: Vec::new(),
        l: Vec::new(),
        priors: Vec::new(),
    };
    for _ in 0..n {
        let a: [f64; 6] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let noise = [rng.random_range(-0.01..0.01), rng.random_range(-0.01..0.01)];
        p.y.push([
            a[0] * truth[0] + a[1] * truth[1] + a[2] * truth[2] + noise[0],
            a[3] * truth[0] + a[4] * truth[1] + a[5] * truth[2] + noise[1],
        ]);
        p.a.push(a);
        // lower-triangular, positive diagonal
        p.l.push([
            rng.random_range(0.5..2.0),
            0.0,
            rng.random_range(-0.5..0.5),
            rng.random_range(0.5..2.0),
        ]);
    }
    p
}

/// The whitened design matrix and right-hand side over the columns `cols`, with `x_fixed` moved right.
fn whitened(p: &Linear, cols: &[usize], x_fixed: &[f64; 3]) -> (DMatrix<f64>, DVector<f64>) {
    let n = p.a.len();
    let mut a = DMatrix::zeros(2 * n, cols.len());
    let mut b = DVector::zeros(2 * n);
    for j in 0..n {
        let l = nalgebra::Matrix2::new(p.l[j][0], p.l[j][1], p.l[j][2], p.l[j][3]);
        let aj = nalgebra::Matrix2x3::new(
            p.a[j][0], p.a[j][1], p.a[j][2], p.a[j][3], p.a[j][4], p.a[j][5],
        );
        let mut yj = nalgebra::Vector2::new(p.y[j][0], p.y[j][1]);
        for c in 0..3 {
            if !cols.contains(&c) {
                yj -= aj.column(c) * x_fixed[c];
            }
        }
        let la = l * aj;
        let ly = l * yj;
        for (k, &c) in cols.iter().enumerate() {
            a[(2 * j, k)] = la[(0, c)];
            a[(2 * j + 1, k)] = la[(1, c)];
        }
        b[2 * j] = ly[0];
        b[2 * j + 1] = ly[1];
    }
    (a, b)
}

#[test]
fn weighted_linear_least_squares_and_covariance_match_the_closed_form() -> TestResult {
    let p = linear(1, 40);
    let sol = Solver::default().solve(&p, vec![0.0; 3])?;
    assert!(sol.termination.converged(), "{:?}", sol.termination);
    let (a, b) = whitened(&p, &[0, 1, 2], &[0.0; 3]);
    let ata = a.transpose() * &a;
    let x = ata
        .clone()
        .cholesky()
        .ok_or("singular")?
        .solve(&(a.transpose() * b));
    for i in 0..3 {
        assert!(
            (sol.state[i] - x[i]).abs() < 1e-9,
            "x{i}: {} vs {}",
            sol.state[i],
            x[i]
        );
    }
    let cov = sol.normal.covariance(1.0).ok_or("singular")?;
    let expected = ata.try_inverse().ok_or("singular")?;
    assert!((&cov - &expected).norm() < 1e-9 * (1.0 + expected.norm()));
    assert_eq!(sol.normal.n_residuals, 80);
    Ok(())
}

#[test]
fn a_fixed_parameter_stays_and_the_rest_solve_the_reduced_problem() -> TestResult {
    let p = linear(2, 30);
    let start = vec![0.0, 0.7, 0.0];
    let sol = Solver::default().with_free(3, &[0, 2]).solve(&p, start)?;
    assert_eq!(sol.state[1], 0.7, "a fixed parameter must not move at all");
    assert_eq!(sol.normal.free, vec![0, 2]);
    assert_eq!(sol.normal.jtj.nrows(), 2);
    let (a, b) = whitened(&p, &[0, 2], &[0.0, 0.7, 0.0]);
    let x = (a.transpose() * &a)
        .cholesky()
        .ok_or("singular")?
        .solve(&(a.transpose() * b));
    assert!((sol.state[0] - x[0]).abs() < 1e-9 && (sol.state[2] - x[1]).abs() < 1e-9);
    let wrong = Solver {
        fixed: vec![false; 2],
        ..Solver::default()
    };
    assert!(matches!(
        wrong.solve(&p, vec![0.0; 3]),
        Err(LsqError::MaskLength {
            expected: 3,
            got: 2
        })
    ));
    Ok(())
}

#[test]
fn a_gaussian_prior_adds_its_information() -> TestResult {
    let mut p = linear(3, 10);
    p.priors.push((1, -1.0, 0.01));
    let sol = Solver::default().solve(&p, vec![0.0; 3])?;
    let (a, b) = whitened(&p, &[0, 1, 2], &[0.0; 3]);
    let mut ata = a.transpose() * &a;
    let mut atb = a.transpose() * b;
    ata[(1, 1)] += 1e4;
    atb[1] -= 1e4; // prior mean −1 with information 1e4
    let x = ata.clone().cholesky().ok_or("singular")?.solve(&atb);
    for i in 0..3 {
        assert!((sol.state[i] - x[i]).abs() < 1e-9);
    }
    let cov = sol.normal.covariance(1.0).ok_or("singular")?;
    assert!((cov - ata.try_inverse().ok_or("singular")?).norm() < 1e-9);
    Ok(())
}

/// A location in 1-D from samples, residual blocks of one value each.
struct Location(Vec<f64>);

impl Problem for Location {
    type State = f64;
    type Error = LsqError;
    fn dim(&self, _: &Self::State) -> usize {
        1
    }
    fn evaluate(&self, x: &f64, out: &mut Evaluation) -> Result<Feasibility, LsqError> {
        for v in &self.0 {
            out.block(&Block {
                residual: &[x - v],
                columns: &[0],
                jacobian: &[1.0],
                sqrt_info: SqrtInfo::Scalar(2.0),
            });
        }
        Ok(Feasibility::Feasible)
    }
    fn retract(&self, x: &f64, step: &[f64]) -> Result<f64, LsqError> {
        Ok(x + step[0])
    }
    fn state_norm(&self, x: &f64) -> f64 {
        x.abs()
    }
}

#[test]
fn robust_losses_resist_an_outlier_and_reach_their_fixed_point() -> TestResult {
    let mut data: Vec<f64> = (0..20).map(|i| 1.0 + 0.01 * f64::from(i % 5)).collect();
    data.push(50.0);
    let p = Location(data.clone());
    let squared = Solver::default().solve(&p, 0.0)?.state;
    let mean = data.iter().sum::<f64>() / data.len() as f64;
    assert!((squared - mean).abs() < 1e-9);
    for loss in [Loss::Huber { k: 0.2 }, Loss::Cauchy { k: 0.2 }] {
        let opts = Options {
            max_iterations: 500,
            ftol: 1e-14,
            ..Options::default()
        };
        let x = Solver::new(opts).with_loss(loss).solve(&p, 0.0)?.state;
        assert!((x - 1.02).abs() < 0.05, "{loss:?}: {x}");
        // IRLS fixed point: Σ ρ'(s_j) (x − v_j) = 0 with s_j = (2(x − v_j))².
        let g: f64 = data
            .iter()
            .map(|v| loss.eval((2.0 * (x - v)).powi(2)).1 * (x - v))
            .sum();
        assert!(g.abs() < 1e-6, "{loss:?}: gradient {g}");
    }
    Ok(())
}

/// `ln(x) = c` residuals: infeasible for x ≤ 0.
struct Log;

impl Problem for Log {
    type State = f64;
    type Error = LsqError;
    fn dim(&self, _: &Self::State) -> usize {
        1
    }
    fn evaluate(&self, x: &f64, out: &mut Evaluation) -> Result<Feasibility, LsqError> {
        if *x <= 0.0 {
            return Ok(Feasibility::Infeasible);
        }
        out.block(&Block {
            residual: &[x.ln() - 3.0],
            columns: &[0],
            jacobian: &[1.0 / x],
            sqrt_info: SqrtInfo::Identity,
        });
        Ok(Feasibility::Feasible)
    }
    fn retract(&self, x: &f64, step: &[f64]) -> Result<f64, LsqError> {
        Ok(x + step[0])
    }
    fn state_norm(&self, x: &f64) -> f64 {
        x.abs()
    }
}

#[test]
fn steps_into_an_infeasible_region_are_rejected_and_an_infeasible_start_is_an_error() -> TestResult
{
    // From 100 the Gauss–Newton step on ln(x) − 3 overshoots far below zero.
    let opts = Options {
        initial_damping: 1e-12,
        ..Options::default()
    };
    let sol = Solver::new(opts).solve(&Log, 100.0)?;
    assert!(sol.termination.converged());
    assert!((sol.state - 3f64.exp()).abs() < 1e-6, "{}", sol.state);
    assert!(matches!(
        Solver::default().solve(&Log, -1.0),
        Err(LsqError::InfeasibleStart { .. })
    ));
    Ok(())
}

/// Rosenbrock as residuals (10(y − x²), 1 − x).
struct Rosenbrock;

impl Problem for Rosenbrock {
    type State = [f64; 2];
    type Error = LsqError;
    fn dim(&self, _: &Self::State) -> usize {
        2
    }
    fn evaluate(&self, p: &[f64; 2], out: &mut Evaluation) -> Result<Feasibility, LsqError> {
        out.block(&Block {
            residual: &[10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]],
            columns: &[0, 1],
            jacobian: &[-20.0 * p[0], -1.0, 10.0, 0.0],
            sqrt_info: SqrtInfo::Identity,
        });
        Ok(Feasibility::Feasible)
    }
    fn retract(&self, p: &[f64; 2], s: &[f64]) -> Result<[f64; 2], LsqError> {
        Ok([p[0] + s[0], p[1] + s[1]])
    }
    fn state_norm(&self, p: &[f64; 2]) -> f64 {
        p[0].hypot(p[1])
    }
}

#[test]
fn rosenbrock_converges_and_stopping_is_data() -> TestResult {
    for jacobian_with_trial in [true, false] {
        let opts = Options {
            jacobian_with_trial,
            ..Options::default()
        };
        let sol = Solver::new(opts).solve(&Rosenbrock, [-1.2, 1.0])?;
        assert!(sol.termination.converged(), "{:?}", sol.termination);
        assert!((sol.state[0] - 1.0).abs() < 1e-6 && (sol.state[1] - 1.0).abs() < 1e-6);
        assert!(sol.final_cost < sol.initial_cost);
    }
    let one = Options {
        max_iterations: 1,
        ..Options::default()
    };
    let sol = Solver::new(one).solve(&Rosenbrock, [-1.2, 1.0])?;
    assert_eq!(sol.termination, Termination::MaxIterations);
    assert_eq!(sol.iterations, 1);
    let at_minimum = Solver::default().solve(&Rosenbrock, [1.0, 1.0])?;
    assert_eq!(at_minimum.termination, Termination::GradientConverged);
    assert_eq!(at_minimum.iterations, 0);
    assert_eq!(Solver::default().cost(&Rosenbrock, &[0.0, 0.0])?, Some(1.0));
    Ok(())
}

#[test]
fn a_solve_without_its_final_jacobian_takes_the_same_steps() -> TestResult {
    let solver = Solver::default();
    let full = solver.solve(&Rosenbrock, [-1.2, 1.0])?;
    let lean = solver.solve_until(&Rosenbrock, [-1.2, 1.0], None, FinalNormal::CostOnly)?;
    assert_eq!(lean.state, full.state);
    assert_eq!(lean.iterations, full.iterations);
    assert_eq!(lean.termination, full.termination);
    assert_eq!(lean.final_cost, full.final_cost);
    assert_eq!(lean.normal.block_sq_norms, full.normal.block_sq_norms);
    Ok(())
}

/// A pose from 3-D point pairs, stepped with the SE(3) increment.
struct Align {
    from: Vec<Point3<f64>>,
    to: Vec<Point3<f64>>,
}

impl Problem for Align {
    type State = Isometry3<f64>;
    type Error = LsqError;
    fn dim(&self, _: &Self::State) -> usize {
        6
    }
    fn evaluate(&self, x: &Isometry3<f64>, out: &mut Evaluation) -> Result<Feasibility, LsqError> {
        for (f, t) in self.from.iter().zip(&self.to) {
            let rotated = x.rotation * f.coords;
            let r = rotated + x.translation.vector - t.coords;
            let j = pose::point_jacobian(&rotated);
            out.block(&Block {
                residual: r.as_slice(),
                columns: &[0, 1, 2, 3, 4, 5],
                jacobian: j.as_slice(),
                sqrt_info: SqrtInfo::Identity,
            });
        }
        Ok(Feasibility::Feasible)
    }
    fn retract(&self, x: &Isometry3<f64>, step: &[f64]) -> Result<Isometry3<f64>, LsqError> {
        Ok(pose::perturb_slice(x, step))
    }
    fn state_norm(&self, x: &Isometry3<f64>) -> f64 {
        x.translation.vector.norm()
    }
}

fn random_pose(rng: &mut ChaCha8Rng) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let rot = UnitQuaternion::from_scaled_axis(axis.normalize() * rng.random_range(0.0..3.0));
    let t = Translation3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    Isometry3::from_parts(t, rot)
}

#[test]
fn the_pose_increment_solves_an_alignment_to_the_kabsch_answer() -> TestResult {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..20 {
        let truth = random_pose(&mut rng);
        let from: Vec<Point3<f64>> = (0..8)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.2..0.2),
                    rng.random_range(-0.2..0.2),
                    rng.random_range(-0.2..0.2),
                )
            })
            .collect();
        let to: Vec<Point3<f64>> = from
            .iter()
            .map(|p| truth * p + Vector3::from_fn(|_, _| rng.random_range(-1e-3..1e-3)))
            .collect();
        let fit = kabsch(&from, &to).ok_or("kabsch failed")?;
        let start = pose::perturb(
            &fit,
            &nalgebra::Vector6::new(0.05, -0.03, 0.02, 0.2, -0.1, 0.15),
        );
        let sol = Solver::default().solve(&Align { from, to }, start)?;
        let d = pose::difference(&sol.state, &fit);
        assert!(d.norm() < 1e-7, "LM and Kabsch differ by {d:?}");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn kabsch_round_trips_random_poses(seed in 0u64..u64::MAX, n in 3usize..20) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let truth = random_pose(&mut rng);
        let from: Vec<Point3<f64>> = (0..n)
            .map(|_| Point3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)))
            .collect();
        let to: Vec<Point3<f64>> = from.iter().map(|p| truth * p).collect();
        let fit = kabsch(&from, &to);
        prop_assert!(fit.is_some());
        if let Some(fit) = fit {
            prop_assert!(pose::difference(&fit, &truth).norm() < 1e-9);
        }
    }

    #[test]
    fn perturb_then_difference_is_the_identity(seed in 0u64..u64::MAX) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a = random_pose(&mut rng);
        let d = nalgebra::Vector6::from_fn(|i, _| if i < 3 { rng.random_range(-1.0..1.0) } else { rng.random_range(-1.5..1.5) });
        prop_assert!((pose::difference(&pose::perturb(&a, &d), &a) - d).norm() < 1e-9);
    }
}

/// Ten parameters: 3-row blocks over all of them (stacked into one dense product) and 2-row blocks over
/// two (accumulated one by one), a prior, a mask and a robust loss.
struct Wide {
    dense: Vec<([f64; 30], [f64; 3])>,
    sparse: Vec<([usize; 2], [f64; 4], [f64; 2])>,
}

impl Problem for Wide {
    type State = Vec<f64>;
    type Error = LsqError;
    fn dim(&self, _: &Self::State) -> usize {
        10
    }
    fn evaluate(&self, x: &Vec<f64>, out: &mut Evaluation) -> Result<Feasibility, LsqError> {
        let all: Vec<usize> = (0..10).collect();
        let l = [1.5, 0.0, 0.0, 0.2, 0.8, 0.0, -0.1, 0.3, 1.2];
        for (j, y) in &self.dense {
            let r: Vec<f64> = (0..3)
                .map(|t| (0..10).map(|c| j[c * 3 + t] * x[c]).sum::<f64>() - y[t])
                .collect();
            out.block(&Block {
                residual: &r,
                columns: &all,
                jacobian: j,
                sqrt_info: SqrtInfo::Matrix(&l),
            });
        }
        for (cols, j, y) in &self.sparse {
            let r: Vec<f64> = (0..2)
                .map(|t| j[t] * x[cols[0]] + j[2 + t] * x[cols[1]] - y[t])
                .collect();
            out.block(&Block {
                residual: &r,
                columns: cols,
                jacobian: j,
                sqrt_info: SqrtInfo::Scalar(0.5),
            });
        }
        out.prior(4, x[4] - 1.0, 0.1);
        Ok(Feasibility::Feasible)
    }
    fn retract(&self, x: &Vec<f64>, step: &[f64]) -> Result<Vec<f64>, LsqError> {
        Ok(x.iter().zip(step).map(|(a, b)| a + b).collect())
    }
    fn state_norm(&self, x: &Vec<f64>) -> f64 {
        x.iter().map(|v| v * v).sum::<f64>().sqrt()
    }
}

#[test]
fn dense_and_sparse_blocks_give_the_normal_equations_of_the_stacked_system() -> TestResult {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut p = Wide {
        dense: Vec::new(),
        sparse: Vec::new(),
    };
    for _ in 0..30 {
        p.dense.push((
            std::array::from_fn(|_| rng.random_range(-1.0..1.0)),
            std::array::from_fn(|_| rng.random_range(-1.0..1.0)),
        ));
        let a = rng.random_range(0..10);
        let b = (a + rng.random_range(1..10)) % 10;
        p.sparse.push((
            [a, b],
            std::array::from_fn(|_| rng.random_range(-1.0..1.0)),
            std::array::from_fn(|_| rng.random_range(-1.0..1.0)),
        ));
    }
    let x: Vec<f64> = (0..10).map(|i| 0.1 * f64::from(i) - 0.3).collect();
    let loss = Loss::Huber { k: 0.8 };
    let free: Vec<usize> = vec![0, 1, 2, 3, 4, 5, 6, 7, 9];
    let solver = Solver::default().with_loss(loss).with_free(10, &free);
    let normal = solver.normal(&p, &x)?;
    // The same by hand: every block whitened, weighted by ρ'(s), the fixed column 8 dropped.
    let mut h = DMatrix::<f64>::zeros(10, 10);
    let mut g = DVector::<f64>::zeros(10);
    let mut cost = 0.0;
    let l = nalgebra::Matrix3::new(1.5, 0.0, 0.0, 0.2, 0.8, 0.0, -0.1, 0.3, 1.2);
    for (j, y) in &p.dense {
        let jm = DMatrix::from_column_slice(3, 10, j);
        let r = &jm * DVector::from_column_slice(&x) - DVector::from_column_slice(y);
        let lj = DMatrix::from_fn(3, 10, |t, c| (0..3).map(|u| l[(t, u)] * jm[(u, c)]).sum());
        let lr = DVector::from_fn(3, |t, _| (0..3).map(|u| l[(t, u)] * r[u]).sum());
        let (rho, d) = loss.eval(lr.norm_squared());
        cost += rho;
        h += lj.transpose() * &lj * d;
        g += lj.transpose() * lr * d;
    }
    for (cols, j, y) in &p.sparse {
        let mut jm = DMatrix::<f64>::zeros(2, 10);
        for t in 0..2 {
            jm[(t, cols[0])] = j[t];
            jm[(t, cols[1])] = j[2 + t];
        }
        let r = (&jm * DVector::from_column_slice(&x) - DVector::from_column_slice(y)) * 0.5;
        let jm = jm * 0.5;
        let (rho, d) = loss.eval(r.norm_squared());
        cost += rho;
        h += jm.transpose() * &jm * d;
        g += jm.transpose() * r * d;
    }
    h[(4, 4)] += 100.0;
    g[4] += 100.0 * (x[4] - 1.0);
    cost += ((x[4] - 1.0) / 0.1).powi(2);
    assert_eq!(normal.free, free);
    assert_eq!(normal.n_residuals, 30 * 3 + 30 * 2);
    assert!((normal.cost - cost).abs() < 1e-9 * cost);
    for (a, &ia) in free.iter().enumerate() {
        assert!((normal.jtr[a] - g[ia]).abs() < 1e-9 * (1.0 + g[ia].abs()));
        for (b, &ib) in free.iter().enumerate() {
            assert!(
                (normal.jtj[(a, b)] - h[(ia, ib)]).abs() < 1e-9 * (1.0 + h[(ia, ib)].abs()),
                "({ia}, {ib})"
            );
        }
    }
    Ok(())
}
