//! PnP: round trips with and without noise, P3P, and the round-trip property.

use super::*;

#[test]
fn exact_round_trip_planar_and_non_planar_with_distortion() -> TestResult {
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for trial in 0..100 {
        let planar = trial % 2 == 0;
        let truth = random_pose(&mut rng, 1.0);
        let pts = object(&mut rng, 4 + trial % 12, planar);
        let px = project_all(&cam, &truth, &pts, 0.0, &mut rng)?;
        let sol = solve_pnp(&cam, &pts, &px, None)?;
        let (dt, dr) = pose_error(&sol.camera_from_object, &truth);
        assert!(
            dt < 1e-8 && dr < 1e-8,
            "trial {trial} planar={planar}: dt={dt:e} m dr={dr:e} rad"
        );
        assert!(sol.rms_px < 1e-6, "trial {trial}: rms {}", sol.rms_px);
    }
    Ok(())
}

#[test]
fn noisy_round_trip_covariance_is_consistent() -> TestResult {
    // Mean Mahalanobis distance² of the pose error must be near 6 if the covariance is right.
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let noise_px = 0.5;
    let (mut sum_d2, mut sum_dt2, mut sum_dw2, trials) = (0.0, 0.0, 0.0, 300);
    for trial in 0..trials {
        let truth = random_pose(&mut rng, 0.8);
        let pts = object(&mut rng, 30, trial % 2 == 0);
        let px = project_all(&cam, &truth, &pts, noise_px, &mut rng)?;
        let sol = solve_pnp(&cam, &pts, &px, None)?;
        let est = &sol.camera_from_object;
        let dt = est.translation.vector - truth.translation.vector;
        let dw = (est.rotation * truth.rotation.inverse()).scaled_axis();
        let e = Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z);
        let info = sol.covariance.try_inverse().ok_or("singular covariance")?;
        sum_d2 += (e.transpose() * info * e)[(0, 0)];
        sum_dt2 += dt.norm_squared();
        sum_dw2 += dw.norm_squared();
        assert!(
            (sol.rms_px - noise_px * 2f64.sqrt()).abs() < 0.35,
            "rms {}",
            sol.rms_px
        );
        assert!(
            dt.norm() < 0.01,
            "trial {trial}: translation error {} m",
            dt.norm()
        );
    }
    let mean_d2 = sum_d2 / f64::from(trials);
    eprintln!(
        "PnP, 30 points, {noise_px} px noise: rms translation error {:.3} mm, rotation {:.4} deg, mean Mahalanobis² {mean_d2:.2}",
        (sum_dt2 / f64::from(trials)).sqrt() * 1e3,
        (sum_dw2 / f64::from(trials)).sqrt().to_degrees()
    );
    assert!(
        (4.5..8.0).contains(&mean_d2),
        "mean Mahalanobis² {mean_d2}, expected ≈ 6"
    );
    Ok(())
}

#[test]
fn p3p_contains_the_true_pose_and_a_fourth_point_ranks_it_first() -> TestResult {
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut max_count = 0;
    for trial in 0..200 {
        let truth = random_pose(&mut rng, 1.2);
        let pts = object(&mut rng, 4, false);
        let px = project_all(&cam, &truth, &pts, 0.0, &mut rng)?;
        let three = p3p(&cam, &pts[..3], &px[..3])?;
        max_count = max_count.max(three.len());
        assert!(three.len() <= 4);
        let found = three.iter().any(|c| {
            let (dt, dr) = pose_error(&c.camera_from_object, &truth);
            dt < 1e-6 && dr < 1e-6
        });
        let errs: Vec<(f64, f64)> = three
            .iter()
            .map(|c| pose_error(&c.camera_from_object, &truth))
            .collect();
        assert!(
            found,
            "trial {trial}: true pose not among {} candidates: {errs:?}",
            three.len()
        );
        let four = p3p(&cam, &pts, &px)?;
        let best = four.first().ok_or("no candidate")?;
        let (dt, dr) = pose_error(&best.camera_from_object, &truth);
        assert!(
            dt < 1e-6 && dr < 1e-6,
            "trial {trial}: best of four is not the truth"
        );
        assert!(best.check_error_px.is_some_and(|e| e < 1e-4));
    }
    assert!(
        max_count >= 2,
        "never more than one P3P solution: suspicious"
    );
    Ok(())
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// PnP round trip over poses, point counts and planarity (distortion on, no noise).
    #[test]
    fn pnp_round_trip_property(
        rx in -1.0..1.0_f64, ry in -1.0..1.0_f64, rz in -3.1..3.1_f64,
        tx in -0.08..0.08_f64, ty in -0.06..0.06_f64, tz in 0.4..0.9_f64,
        n in 4_usize..20, planar: bool, seed: u64,
    ) {
        let cam = camera();
        let truth = Isometry3::from_parts(Translation3::new(tx, ty, tz), UnitQuaternion::from_euler_angles(rx, ry, rz));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pts = object(&mut rng, n, planar);
        let px = project_all(&cam, &truth, &pts, 0.0, &mut rng).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
        let sol = solve_pnp(&cam, &pts, &px, None).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
        let (dt, dr) = pose_error(&sol.camera_from_object, &truth);
        proptest::prop_assert!(dt < 1e-7 && dr < 1e-7, "dt {dt:e} dr {dr:e}");
    }
}
