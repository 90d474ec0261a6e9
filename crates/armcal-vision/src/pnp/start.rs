//! Closed-form starts for PnP on undistorted normalised image coordinates: the plane-induced
//! homography, decomposed into a pose (and its mirror), for (nearly) planar objects; EPnP
//! ([`super::epnp`]) for the others; P3P on the widest triangle for all. The caller refines with
//! Levenberg–Marquardt on the pixel reprojection error.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Point2, Point3, Rotation3, SMatrix, SVector,
    Translation3, UnitQuaternion, Vector3,
};

/// The object counts as planar when its thinnest extent (RMS) is below this fraction of its widest:
/// EPnP's control points are then degenerate.
const PLANAR_RATIO: f64 = 1e-3;
/// Below this thickness ratio the homography start is tried as well as EPnP (nearly flat objects).
const NEARLY_PLANAR_RATIO: f64 = 0.1;

/// Normalised, undistorted image coordinates `(x/z, y/z)` of each object point.
pub(crate) type Rays = [Point2<f64>];

/// Closed-form `camera_from_object` candidates for ≥ 4 correspondences, best first (by the
/// reprojection error of the normalised coordinates; points behind the camera rule a candidate out):
/// the homography's and EPnP's poses as the object's flatness allows, and P3P's on its widest triangle.
pub(crate) fn closed_form_poses(object: &[Point3<f64>], rays: &Rays) -> Vec<Isometry3<f64>> {
    if object.len() < 4 || object.len() != rays.len() {
        return Vec::new();
    }
    let Some(frame) = PrincipalFrame::of(object) else {
        return Vec::new();
    };
    let ratio = frame.thickness_ratio();
    let mut candidates: Vec<Isometry3<f64>> = Vec::new();
    if ratio < NEARLY_PLANAR_RATIO {
        candidates.extend(planar_poses(object, rays, &frame));
    }
    if ratio >= PLANAR_RATIO {
        candidates.extend(super::epnp::epnp(object, rays, &frame));
    }
    candidates.extend(p3p_on_widest_triangle(object, rays));
    let mut scored: Vec<(f64, Isometry3<f64>)> = candidates
        .into_iter()
        .map(|pose| (normalised_error(&pose, object, rays), pose))
        .filter(|(e, _)| e.is_finite())
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    scored.into_iter().map(|(_, pose)| pose).collect()
}

/// P3P's poses on three well-spread points: the first, the farthest from it, and the one spanning the
/// largest triangle with both.
fn p3p_on_widest_triangle(object: &[Point3<f64>], rays: &Rays) -> Vec<Isometry3<f64>> {
    let far = |from: &dyn Fn(&Point3<f64>) -> f64| {
        (0..object.len()).max_by(|&i, &j| from(&object[i]).total_cmp(&from(&object[j])))
    };
    let a = 0;
    let Some(b) = far(&|p| (p - object[a]).norm_squared()) else {
        return Vec::new();
    };
    let Some(c) = far(&|p| {
        (object[b] - object[a])
            .cross(&(p - object[a]))
            .norm_squared()
    }) else {
        return Vec::new();
    };
    let objects = [object[a], object[b], object[c]];
    let ray = |i: usize| Vector3::new(rays[i].x, rays[i].y, 1.0);
    super::p3p_rays(&objects, &[ray(a), ray(b), ray(c)])
}

/// Σ of squared normalised reprojection errors (∞ if a point is behind the camera).
fn normalised_error(pose: &Isometry3<f64>, object: &[Point3<f64>], rays: &Rays) -> f64 {
    object
        .iter()
        .zip(rays)
        .map(|(p, m)| {
            let c = pose * p;
            if c.z <= 0.0 {
                f64::INFINITY
            } else {
                (c.x / c.z - m.x).powi(2) + (c.y / c.z - m.y).powi(2)
            }
        })
        .sum()
}

/// The object's centroid and principal axes (columns of `axes`, by decreasing extent, right-handed).
pub(super) struct PrincipalFrame {
    pub(super) centroid: Vector3<f64>,
    pub(super) axes: Matrix3<f64>,
    /// RMS extent along each axis.
    pub(super) extents: [f64; 3],
}

impl PrincipalFrame {
    fn of(points: &[Point3<f64>]) -> Option<PrincipalFrame> {
        let n = points.len() as f64;
        let centroid = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
        let mut scatter = Matrix3::zeros();
        for p in points {
            let d = p.coords - centroid;
            scatter += d * d.transpose();
        }
        let eig = (scatter / n).symmetric_eigen();
        let mut order = [0, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let e0 = eig.eigenvectors.column(order[0]).into_owned();
        let e1 = eig.eigenvectors.column(order[1]).into_owned();
        let e2 = e0.cross(&e1);
        let extents = order.map(|i| eig.eigenvalues[i].max(0.0).sqrt());
        (extents[0] > 0.0 && extents.iter().all(|e| e.is_finite())).then(|| PrincipalFrame {
            centroid,
            axes: Matrix3::from_columns(&[e0, e1, e2]),
            extents,
        })
    }

    fn thickness_ratio(&self) -> f64 {
        self.extents[2] / self.extents[0]
    }

    /// Coordinates of `p` in the principal frame.
    pub(super) fn local(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.axes.transpose() * (p.coords - self.centroid)
    }
}

/// The homography of the object's principal plane, decomposed (exact for planar objects), and its
/// mirror: the pose with the plane's tilt reflected about the line of sight, which a small or distant
/// plane fits almost as well (the planar PnP ambiguity).
fn planar_poses(
    object: &[Point3<f64>],
    rays: &Rays,
    frame: &PrincipalFrame,
) -> Vec<Isometry3<f64>> {
    let src: Vec<(f64, f64)> = object
        .iter()
        .map(|p| {
            let l = frame.local(p);
            (l.x, l.y)
        })
        .collect();
    let dst: Vec<(f64, f64)> = rays.iter().map(|m| (m.x, m.y)).collect();
    let Some(h) = homography(&src, &dst) else {
        return Vec::new();
    };
    let (h1, h2, h3) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let scale = (h1.norm() + h2.norm()) / 2.0;
    if scale <= 0.0 || !scale.is_finite() {
        return Vec::new();
    }
    // The plane's origin (the centroid) lies in front of the camera.
    let sign = if h3.z < 0.0 { -1.0 } else { 1.0 };
    let (r1, r2, t) = (
        h1 * (sign / scale),
        h2 * (sign / scale),
        h3 * (sign / scale),
    );
    let Some(rotation) = nearest_rotation(&Matrix3::from_columns(&[r1, r2, r1.cross(&r2)])) else {
        return Vec::new();
    };
    let Some(v) = t.try_normalize(f64::EPSILON) else {
        return Vec::new();
    };
    let mirror = (Matrix3::identity() - v * v.transpose() * 2.0)
        * rotation
        * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
    [rotation, mirror]
        .iter()
        .map(|camera_from_plane| {
            // camera_from_object = camera_from_plane · plane_from_object, plane_from_object(p) = Aᵀ(p − c).
            let r = camera_from_plane * frame.axes.transpose();
            let translation = t - r * frame.centroid;
            Isometry3::from_parts(
                Translation3::from(translation),
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
            )
        })
        .collect()
}

/// The rotation nearest to `m` in the Frobenius norm (SVD, reflection removed).
fn nearest_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Some(u * d * v_t)
}

/// Normalised DLT homography (Hartley): `dst ≈ H · src` in homogeneous coordinates, `H[2][2] = 1`.
pub(crate) fn homography(src: &[(f64, f64)], dst: &[(f64, f64)]) -> Option<Matrix3<f64>> {
    let n = src.len();
    if n < 4 || dst.len() != n {
        return None;
    }
    let normaliser = |pts: &[(f64, f64)]| {
        let (mx, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let (mx, my) = (mx / n as f64, my / n as f64);
        let d = pts
            .iter()
            .map(|p| ((p.0 - mx).powi(2) + (p.1 - my).powi(2)).sqrt())
            .sum::<f64>()
            / n as f64;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let (ts, td) = (normaliser(src), normaliser(dst));
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (s, d) in src.iter().zip(dst) {
        let ps = ts * Vector3::new(s.0, s.1, 1.0);
        let pd = td * Vector3::new(d.0, d.1, 1.0);
        let (x, y, u, v) = (ps.x, ps.y, pd.x, pd.y);
        let rows = [
            SVector::<f64, 9>::from([-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]),
            SVector::<f64, 9>::from([0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]),
        ];
        for r in &rows {
            ata += r * r.transpose();
        }
    }
    let h = smallest_eigenvector(&DMatrix::from_column_slice(9, 9, ata.as_slice()))?;
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let full = td.try_inverse()? * hn * ts;
    (full[(2, 2)].abs() > f64::EPSILON).then(|| full / full[(2, 2)])
}

/// Eigenvector of the smallest eigenvalue of a symmetric matrix (the least-squares null vector of `A`
/// given `AᵀA`).
pub(crate) fn smallest_eigenvector(ata: &DMatrix<f64>) -> Option<DVector<f64>> {
    let eig = ata.clone().symmetric_eigen();
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    Some(eig.eigenvectors.column(i).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random pose that puts the object's centroid 0.4–1 m in front of the camera.
    fn random_pose(rng: &mut ChaCha8Rng, object: &[Point3<f64>]) -> Isometry3<f64> {
        let axis = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let rot = UnitQuaternion::from_scaled_axis(axis.normalize() * rng.random_range(0.0..3.1));
        let centre = Vector3::new(
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            rng.random_range(0.4..1.0),
        );
        let centroid =
            object.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / object.len() as f64;
        Isometry3::from_parts(Translation3::from(centre - rot * centroid), rot)
    }

    /// Points in a box of half-sizes 0.1 × 0.1 × `half_thickness`, turned and shifted off the origin.
    fn object(rng: &mut ChaCha8Rng, n: usize, half_thickness: f64) -> Vec<Point3<f64>> {
        let tilt = Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 0.05),
            UnitQuaternion::from_euler_angles(0.3, -0.5, 1.0),
        );
        let points = crate::pnp::round_trips::object(rng, n, half_thickness);
        points.iter().map(|p| tilt * p).collect()
    }

    fn rays(
        pose: &Isometry3<f64>,
        pts: &[Point3<f64>],
        noise: f64,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Point2<f64>> {
        pts.iter()
            .map(|p| {
                let c = pose * p;
                let mut e = || {
                    if noise > 0.0 {
                        rng.random_range(-noise..noise)
                    } else {
                        0.0
                    }
                };
                Point2::new(c.x / c.z + e(), c.y / c.z + e())
            })
            .collect()
    }

    fn error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
        (
            (a.translation.vector - b.translation.vector).norm(),
            a.rotation.angle_to(&b.rotation),
        )
    }

    #[test]
    fn exact_data_give_the_exact_pose_planar_flat_and_solid() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (half_thickness, label) in [(0.0, "planar"), (0.01, "flat"), (0.08, "solid")] {
            for trial in 0..200 {
                let n = 4 + trial % 20;
                let pts = object(&mut rng, n, half_thickness);
                let truth = random_pose(&mut rng, &pts);
                let m = rays(&truth, &pts, 0.0, &mut rng);
                let Some(pose) = closed_form_poses(&pts, &m).first().copied() else {
                    panic!("{label} trial {trial}: no pose");
                };
                let (dt, dr) = error(&pose, &truth);
                assert!(
                    dt < 1e-6 && dr < 1e-6,
                    "{label} trial {trial} n={n}: dt {dt:e} dr {dr:e}"
                );
            }
        }
    }

    #[test]
    fn noisy_data_give_a_start_near_the_truth() {
        // Within LM's basin: twice the worst seen (2.7 cm, 0.085 rad) over these 400 trials.
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let mut worst = (0.0f64, 0.0f64);
        for half_thickness in [0.0, 0.05] {
            for trial in 0..200 {
                let pts = object(&mut rng, 12, half_thickness);
                let truth = random_pose(&mut rng, &pts);
                // ≈ 0.5 px at f = 650 px.
                let m = rays(&truth, &pts, 8e-4, &mut rng);
                let Some(pose) = closed_form_poses(&pts, &m).first().copied() else {
                    panic!("trial {trial}: no pose");
                };
                let (dt, dr) = error(&pose, &truth);
                worst = (worst.0.max(dt), worst.1.max(dr));
            }
        }
        assert!(
            worst.0 < 0.06 && worst.1 < 0.2,
            "worst start error {worst:?}"
        );
    }

    #[test]
    fn degenerate_points_give_no_pose() {
        let line: Vec<Point3<f64>> = (0..6)
            .map(|i| Point3::new(0.02 * f64::from(i), 0.0, 0.0))
            .collect();
        let m: Vec<Point2<f64>> = line.iter().map(|p| Point2::new(p.x, 0.0)).collect();
        assert!(closed_form_poses(&line, &m).is_empty());
        let same = vec![Point3::new(0.1, 0.1, 0.1); 5];
        assert!(closed_form_poses(&same, &m[..5]).is_empty());
        assert!(closed_form_poses(&line[..3], &m[..3]).is_empty());
    }

    #[test]
    fn homography_maps_the_points_it_was_fitted_to() {
        let h_true = Matrix3::new(1.2, 0.1, 0.3, -0.2, 0.9, -0.1, 0.05, 0.02, 1.0);
        let src: Vec<(f64, f64)> = (0..10)
            .map(|i| (f64::from(i % 4) * 0.1, f64::from(i / 4) * 0.1))
            .collect();
        let dst: Vec<(f64, f64)> = src
            .iter()
            .map(|&(x, y)| {
                let v = h_true * Vector3::new(x, y, 1.0);
                (v.x / v.z, v.y / v.z)
            })
            .collect();
        let h = homography(&src, &dst);
        assert!(h.is_some_and(|h| (h - h_true).norm() < 1e-9), "{h:?}");
    }
}
