//! EPnP (Lepetit, Moreno-Noguer, Fua 2009): four virtual control points (the centroid and one RMS
//! extent along each principal axis), their camera coordinates from the kernel of a 2n × 12 system, the
//! kernel weights from the preserved control-point distances (the three approximations of the paper),
//! each polished by Gauss–Newton, then the core's Kabsch fit of the object points.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, SMatrix, SVector, Vector3};

use super::start::{PrincipalFrame, Rays};

/// Gauss–Newton iterations on EPnP's kernel weights (converges in a handful).
const EPNP_GAUSS_NEWTON_ITERATIONS: usize = 8;
/// Relative singular value below which a least-squares system is treated as rank-deficient.
const RANK_TOLERANCE: f64 = 1e-12;

/// The pairs of control points whose distances EPnP preserves.
const PAIRS: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// EPnP's candidate poses (kernel dimensions 1, 2, 3 and the 4-vector linearisation, each polished by
/// Gauss–Newton on the four kernel weights). The frame's extents must all be positive.
pub(super) fn epnp(
    object: &[Point3<f64>],
    rays: &Rays,
    frame: &PrincipalFrame,
) -> Vec<Isometry3<f64>> {
    // Control points: the centroid and one RMS extent along each principal axis.
    let mut control = [frame.centroid; 4];
    for j in 0..3 {
        control[j + 1] += frame.axes.column(j) * frame.extents[j];
    }
    let alphas: Vec<[f64; 4]> = object
        .iter()
        .map(|p| {
            let l = frame.local(p);
            let a = [
                l.x / frame.extents[0],
                l.y / frame.extents[1],
                l.z / frame.extents[2],
            ];
            [1.0 - a[0] - a[1] - a[2], a[0], a[1], a[2]]
        })
        .collect();
    let mut mtm = SMatrix::<f64, 12, 12>::zeros();
    for (a, m) in alphas.iter().zip(rays) {
        let mut rx = SVector::<f64, 12>::zeros();
        let mut ry = SVector::<f64, 12>::zeros();
        for j in 0..4 {
            rx[3 * j] = a[j];
            rx[3 * j + 2] = -a[j] * m.x;
            ry[3 * j + 1] = a[j];
            ry[3 * j + 2] = -a[j] * m.y;
        }
        mtm += rx * rx.transpose() + ry * ry.transpose();
    }
    let eig = mtm.symmetric_eigen();
    let mut order: Vec<usize> = (0..12).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let kernel: [SVector<f64, 12>; 4] =
        std::array::from_fn(|i| eig.eigenvectors.column(order[i]).into_owned());
    let (l, rho) = distance_system(&kernel, &control);
    let mut poses = Vec::new();
    for betas in [betas_n1(&l, &rho), betas_n2(&l, &rho), betas_n3(&l, &rho)]
        .into_iter()
        .flatten()
    {
        let betas = gauss_newton(&l, &rho, betas);
        if let Some(pose) = pose_from_betas(&kernel, &betas, &alphas, object) {
            poses.push(pose);
        }
    }
    poses
}

/// `L` (6 × 10) and ρ (6): `‖Σ βᵢ (vᵢ[a] − vᵢ[b])‖² = ρ_ab` written linearly in the products
/// `[β₀β₀, β₀β₁, β₁β₁, β₀β₂, β₁β₂, β₂β₂, β₀β₃, β₁β₃, β₂β₃, β₃β₃]`.
fn distance_system(
    kernel: &[SVector<f64, 12>; 4],
    control: &[Vector3<f64>; 4],
) -> (SMatrix<f64, 6, 10>, SVector<f64, 6>) {
    let mut l = SMatrix::<f64, 6, 10>::zeros();
    let mut rho = SVector::<f64, 6>::zeros();
    for (k, &(a, b)) in PAIRS.iter().enumerate() {
        let dv: [Vector3<f64>; 4] = std::array::from_fn(|i| {
            kernel[i].fixed_rows::<3>(3 * a) - kernel[i].fixed_rows::<3>(3 * b)
        });
        let row = [
            dv[0].dot(&dv[0]),
            2.0 * dv[0].dot(&dv[1]),
            dv[1].dot(&dv[1]),
            2.0 * dv[0].dot(&dv[2]),
            2.0 * dv[1].dot(&dv[2]),
            dv[2].dot(&dv[2]),
            2.0 * dv[0].dot(&dv[3]),
            2.0 * dv[1].dot(&dv[3]),
            2.0 * dv[2].dot(&dv[3]),
            dv[3].dot(&dv[3]),
        ];
        for (c, v) in row.iter().enumerate() {
            l[(k, c)] = *v;
        }
        rho[k] = (control[a] - control[b]).norm_squared();
    }
    (l, rho)
}

/// Least squares on the chosen columns of `L`.
fn solve_columns(
    l: &SMatrix<f64, 6, 10>,
    rho: &SVector<f64, 6>,
    cols: &[usize],
) -> Option<DVector<f64>> {
    let a = DMatrix::from_fn(6, cols.len(), |r, c| l[(r, cols[c])]);
    let b = DVector::from_column_slice(rho.as_slice());
    let svd = a.svd(true, true);
    let eps = RANK_TOLERANCE * svd.singular_values.max();
    svd.solve(&b, eps).ok()
}

/// Kernel dimension 1 (the four-vector linearisation of Lepetit et al.).
fn betas_n1(l: &SMatrix<f64, 6, 10>, rho: &SVector<f64, 6>) -> Option<[f64; 4]> {
    let b = solve_columns(l, rho, &[0, 1, 3, 6])?;
    let (s, b0) = if b[0] < 0.0 {
        (-1.0, (-b[0]).sqrt())
    } else {
        (1.0, b[0].sqrt())
    };
    (b0 > 0.0).then(|| [b0, s * b[1] / b0, s * b[2] / b0, s * b[3] / b0])
}

/// Kernel dimension 2.
fn betas_n2(l: &SMatrix<f64, 6, 10>, rho: &SVector<f64, 6>) -> Option<[f64; 4]> {
    let b = solve_columns(l, rho, &[0, 1, 2])?;
    let (b0, b1) = first_two(b[0], b[1], b[2]);
    (b0 != 0.0).then_some([b0, b1, 0.0, 0.0])
}

/// Kernel dimension 3.
fn betas_n3(l: &SMatrix<f64, 6, 10>, rho: &SVector<f64, 6>) -> Option<[f64; 4]> {
    let b = solve_columns(l, rho, &[0, 1, 2, 3, 4])?;
    let (b0, b1) = first_two(b[0], b[1], b[2]);
    (b0 != 0.0).then(|| [b0, b1, b[3] / b0, 0.0])
}

/// β₀ and β₁ from the products β₀β₀, β₀β₁, β₁β₁ (signs as in Lepetit et al.).
fn first_two(b00: f64, b01: f64, b11: f64) -> (f64, f64) {
    let (mut b0, b1) = if b00 < 0.0 {
        ((-b00).sqrt(), if b11 < 0.0 { (-b11).sqrt() } else { 0.0 })
    } else {
        (b00.sqrt(), if b11 > 0.0 { b11.sqrt() } else { 0.0 })
    };
    if b01 < 0.0 {
        b0 = -b0;
    }
    (b0, b1)
}

/// Gauss–Newton on the four kernel weights: minimises `Σ (L·products(β) − ρ)²`.
fn gauss_newton(l: &SMatrix<f64, 6, 10>, rho: &SVector<f64, 6>, mut b: [f64; 4]) -> [f64; 4] {
    for _ in 0..EPNP_GAUSS_NEWTON_ITERATIONS {
        let mut j = SMatrix::<f64, 6, 4>::zeros();
        let mut r = SVector::<f64, 6>::zeros();
        for k in 0..6 {
            let lk = |c: usize| l[(k, c)];
            j[(k, 0)] = 2.0 * lk(0) * b[0] + lk(1) * b[1] + lk(3) * b[2] + lk(6) * b[3];
            j[(k, 1)] = lk(1) * b[0] + 2.0 * lk(2) * b[1] + lk(4) * b[2] + lk(7) * b[3];
            j[(k, 2)] = lk(3) * b[0] + lk(4) * b[1] + 2.0 * lk(5) * b[2] + lk(8) * b[3];
            j[(k, 3)] = lk(6) * b[0] + lk(7) * b[1] + lk(8) * b[2] + 2.0 * lk(9) * b[3];
            let products = [
                b[0] * b[0],
                b[0] * b[1],
                b[1] * b[1],
                b[0] * b[2],
                b[1] * b[2],
                b[2] * b[2],
                b[0] * b[3],
                b[1] * b[3],
                b[2] * b[3],
                b[3] * b[3],
            ];
            r[k] = rho[k] - (0..10).map(|c| lk(c) * products[c]).sum::<f64>();
        }
        let svd = j.svd(true, true);
        let eps = RANK_TOLERANCE * svd.singular_values.max();
        let Ok(step) = svd.solve(&r, eps) else {
            break;
        };
        if !step.iter().all(|v| v.is_finite()) {
            break;
        }
        for (bi, si) in b.iter_mut().zip(step.iter()) {
            *bi += si;
        }
    }
    b
}

/// Camera coordinates of the control points and the object points from the weights, then Kabsch.
fn pose_from_betas(
    kernel: &[SVector<f64, 12>; 4],
    betas: &[f64; 4],
    alphas: &[[f64; 4]],
    object: &[Point3<f64>],
) -> Option<Isometry3<f64>> {
    let x: SVector<f64, 12> = (0..4).fold(SVector::zeros(), |acc, i| acc + kernel[i] * betas[i]);
    let control: [Vector3<f64>; 4] = std::array::from_fn(|j| x.fixed_rows::<3>(3 * j).into_owned());
    let mut camera: Vec<Point3<f64>> = alphas
        .iter()
        .map(|a| Point3::from((0..4).fold(Vector3::zeros(), |acc, j| acc + control[j] * a[j])))
        .collect();
    // The kernel's sign is arbitrary: the object lies in front of the camera.
    if camera.iter().map(|p| p.z).sum::<f64>() < 0.0 {
        for p in &mut camera {
            *p = -*p;
        }
    }
    let pose = armcal_lsq::kabsch(object, &camera)?;
    pose.translation
        .vector
        .iter()
        .chain(pose.rotation.coords.iter())
        .all(|v| v.is_finite())
        .then_some(pose)
}
