//! Hayati β on modified-DH (Craig) rows, `A = Rx(α)·Ry(β)·Tx(a)·Rz(θ)·Tz(d)`: where it is offered, FK
//! against an independent product of the elementary transforms, analytic Jacobians against central
//! differences, β = 0 changes nothing, and the model file keeps it.

use super::*;
use nalgebra::{Isometry3, Translation3};

/// Two double-precision products of the same few transforms (m, rad).
const PRODUCT_TOLERANCE: f64 = 1e-12;
/// Consecutive axes closer to parallel than this get a β (the calibration's threshold).
const PARALLEL_DEG: f64 = 5.0;

fn mdh(a: f64, d: f64, alpha_deg: f64, theta_deg: f64) -> RowGeometry {
    RowGeometry::Dh(DhRow {
        convention: DhConvention::Modified,
        a,
        d,
        alpha: alpha_deg.to_radians(),
        theta: theta_deg.to_radians(),
        beta: None,
    })
}

/// A five-joint modified-DH arm: joint 1 parallel to the base z, a shoulder at 90°, then shoulder,
/// elbow and wrist pitch nearly parallel (0.5° and −1° off), a wrist roll at 90°, a tool point.
fn modified_arm() -> Model {
    let rows = [
        mdh(0.0, 0.10, 0.0, 0.0),
        mdh(0.02, 0.0, 90.0, 0.0),
        mdh(0.15, 0.0, 0.5, 0.0),
        mdh(0.13, 0.005, -1.0, 6.0),
        mdh(0.0, 0.06, 90.0, 0.0),
    ];
    Model {
        name: "modified".into(),
        rows: rows
            .into_iter()
            .enumerate()
            .map(|(i, g)| Row::new(g, Some(Joint::revolute(&format!("q{}", i + 1), -3.0, 3.0))))
            .collect(),
        world_from_base: Pose6 {
            x: 0.1,
            y: -0.05,
            z: 0.02,
            roll: 0.03,
            pitch: -0.02,
            yaw: 0.4,
        },
        tool: Tool::Point([0.01, -0.02, 0.05]),
        branches: Vec::new(),
        statics: Default::default(),
    }
}

/// The arm with β on its parallel rows, set to `betas` in order.
fn with_betas(betas: &[f64]) -> Model {
    let mut m = modified_arm();
    let rows = m.add_hayati_beta_where_parallel(PARALLEL_DEG.to_radians());
    for (&row, &b) in rows.iter().zip(betas) {
        m.set(
            ParamId::Dh {
                row,
                field: DhField::Beta,
            },
            b,
        )
        .unwrap();
    }
    m
}

/// The same model through the general (tree) evaluator: a servo non-linearity of zero changes no pose.
fn through_the_tree(m: &Model) -> Model {
    let mut m = m.clone();
    m.rows[2].terms.nonlinear = Some([0.0, 0.0]);
    m
}

/// The tool pose as a plain product `world_from_base · Π Rx(α)·Ry(β)·Tx(a)·Rz(θ + g·q)·Tz(d) · T(tool)`,
/// written without the compiled chain; `None` for a model with other rows or a tool frame.
fn product(m: &Model, q: &[f64]) -> Option<Isometry3<f64>> {
    let rot = |axis: Vector3<f64>, angle: f64| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_scaled_axis(axis * angle),
        )
    };
    let tr =
        |v: Vector3<f64>| Isometry3::from_parts(Translation3::from(v), UnitQuaternion::identity());
    let mut t = m.world_from_base.to_isometry();
    for (r, &qi) in m.rows.iter().zip(q) {
        let (RowGeometry::Dh(dh), Some(j)) = (&r.geometry, &r.joint) else {
            return None;
        };
        assert_eq!(dh.convention, DhConvention::Modified);
        t = t
            * rot(Vector3::x(), dh.alpha)
            * rot(Vector3::y(), dh.beta.unwrap_or(0.0))
            * tr(Vector3::x() * dh.a)
            * rot(Vector3::z(), dh.theta + j.gain * qi)
            * tr(Vector3::z() * dh.d);
    }
    let Tool::Point(p) = m.tool else {
        return None;
    };
    Some(t * tr(Vector3::new(p[0], p[1], p[2])))
}

#[test]
fn hayati_beta_is_offered_on_modified_rows_with_parallel_axes() {
    let mut m = modified_arm();
    let rows = m.add_hayati_beta_where_parallel(PARALLEL_DEG.to_radians());
    // Row 1 is parallel to the base z, rows 3 and 4 to the row before; rows 2 and 5 turn by 90°.
    assert_eq!(rows, vec![0, 2, 3]);
    let names: Vec<String> = m.params().iter().map(ParamId::name).collect();
    for n in ["row1.beta", "row3.beta", "row4.beta"] {
        assert!(names.iter().any(|x| x == n), "{n} in {names:?}");
    }
    assert!(!names.iter().any(|x| x == "row2.beta" || x == "row5.beta"));
    // Asking again adds nothing.
    assert!(
        m.add_hayati_beta_where_parallel(PARALLEL_DEG.to_radians())
            .is_empty()
    );
}

#[test]
fn a_zero_beta_on_modified_rows_leaves_the_kinematics_unchanged() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for m0 in [modified_arm(), through_the_tree(&modified_arm())] {
        let mut m1 = m0.clone();
        assert_eq!(
            m1.add_hayati_beta_where_parallel(PARALLEL_DEG.to_radians())
                .len(),
            3
        );
        let (k0, k1) = (Kinematics::new(&m0).unwrap(), Kinematics::new(&m1).unwrap());
        assert_eq!(k1.n_params(), k0.n_params() + 3);
        for _ in 0..50 {
            let q: Vec<f64> = (0..5).map(|_| rng.random_range(-3.0..3.0)).collect();
            let (a, b) = (k0.tool_pose(&q).unwrap(), k1.tool_pose(&q).unwrap());
            assert_eq!(a.translation.vector, b.translation.vector);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-15);
        }
    }
}

#[test]
fn modified_beta_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let h = 1e-6;
    for case in 0..200 {
        let betas: Vec<f64> = (0..3).map(|_| rng.random_range(-0.2..0.2)).collect();
        let mut m = with_betas(&betas);
        if case % 2 == 1 {
            m = through_the_tree(&m);
        }
        let mut k = Kinematics::new(&m).unwrap();
        assert_eq!(k.is_geometric_chain(), case % 2 == 0);
        let q: Vec<f64> = (0..5).map(|_| rng.random_range(-2.5..2.5)).collect();
        let jac = k.jacobians(&q).unwrap();
        let p0 = k.params().to_vec();
        let mut betas_checked = 0;
        for i in 0..k.n_params() {
            let mut pp = p0.clone();
            pp[i] += h;
            k.set_params(&pp).unwrap();
            let plus = k.tool_pose(&q).unwrap();
            pp[i] -= 2.0 * h;
            k.set_params(&pp).unwrap();
            let minus = k.tool_pose(&q).unwrap();
            k.set_params(&p0).unwrap();
            let dp = (plus.translation.vector - minus.translation.vector) / (2.0 * h);
            let dr = rotation_log(&plus.rotation, &minus.rotation) / (2.0 * h);
            let ap = Vector3::from_iterator(jac.d_position_d_params.column(i).iter().copied());
            let ar = Vector3::from_iterator(jac.d_orientation_d_params.column(i).iter().copied());
            let name = k.param_ids()[i].name();
            assert!(
                (dp - ap).norm() / (1.0 + ap.norm()) < JACOBIAN_RELATIVE_TOLERANCE,
                "case {case}, {name}: {dp} vs {ap}"
            );
            assert!(
                (dr - ar).norm() / (1.0 + ar.norm()) < JACOBIAN_RELATIVE_TOLERANCE,
                "case {case}, {name}: {dr} vs {ar}"
            );
            if name.ends_with(".beta") {
                // A β moves the tool: its column is not trivially zero.
                assert!(ap.norm() > 1e-3 && ar.norm() > 0.5, "{name}: {ap} {ar}");
                betas_checked += 1;
            }
        }
        assert_eq!(betas_checked, 3);
        // The hot path agrees with the full Jacobian.
        let mut buf = vec![0.0; 3 * k.n_params()];
        k.position_and_jacobian_into(&q, &mut Scratch::default(), &mut buf, None)
            .unwrap();
        for i in 0..k.n_params() {
            for r in 0..3 {
                assert!((buf[3 * i + r] - jac.d_position_d_params[(r, i)]).abs() < 1e-12);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn modified_rows_with_beta_are_the_product_of_their_transforms(
        betas in proptest::collection::vec(-0.2f64..0.2, 3),
        q in proptest::collection::vec(-3.0f64..3.0, 5),
    ) {
        let m = with_betas(&betas);
        prop_assert_eq!(m.params().len(), modified_arm().params().len() + 3);
        let want = product(&m, &q).unwrap();
        for model in [m.clone(), through_the_tree(&m)] {
            let got = Kinematics::new(&model).unwrap().tool_pose(&q).unwrap();
            prop_assert!((got.translation.vector - want.translation.vector).norm() < PRODUCT_TOLERANCE);
            prop_assert!(got.rotation.angle_to(&want.rotation) < PRODUCT_TOLERANCE);
        }
    }

    #[test]
    fn modified_beta_round_trips_through_the_model_file(
        betas in proptest::collection::vec(-0.2f64..0.2, 3),
    ) {
        let m = with_betas(&betas);
        let text = model_to_toml(&m);
        prop_assert_eq!(text.matches("type = \"mdh\"").count(), 5);
        prop_assert_eq!(text.matches("beta_").count(), 3, "{}", text);
        let back = model_from_toml(&text, Path::new("mem.toml")).unwrap();
        prop_assert_eq!(m.param_values().iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            back.param_values().iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(m, back);
    }
}

#[test]
fn a_hand_written_modified_row_with_beta_reads_as_rx_ry_tx_rz_tz() {
    let text = r#"
format = "armcal-model/1"
name = "one mdh row"
[tool]
x_mm = 10.0
y_mm = 0.0
z_mm = 50.0
[[rows]]
type = "mdh"
a_mm = 100.0
d_mm = 20.0
alpha_deg = 0.0
theta_deg = 0.0
beta_deg = 90.0
joint = { name = "q1", kind = "revolute", gain = 1.0, min_deg = -180.0, max_deg = 180.0 }
"#;
    let m = model_from_toml(text, Path::new("mem.toml")).unwrap();
    let k = Kinematics::new(&m).unwrap();
    // Ry(90°) turns x to −z and z to +x: a runs down −z, then d and the tool's z run along +x and the
    // tool's x (at q = 0) along −z.
    let p = k.tool_position(&[0.0]).unwrap();
    assert!(
        (p - Point3::new(0.07, 0.0, -0.11)).norm() < PRODUCT_TOLERANCE,
        "{p}"
    );
    // The joint turns about the world x axis: a quarter turn swings the tool's x offset to +y.
    let p = k.tool_position(&[std::f64::consts::FRAC_PI_2]).unwrap();
    assert!(
        (p - Point3::new(0.07, 0.01, -0.1)).norm() < PRODUCT_TOLERANCE,
        "{p}"
    );
}
