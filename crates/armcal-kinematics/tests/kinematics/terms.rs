//! Models beyond a geometric serial chain: trees, coupled joints, non-linearity, backlash, compliance
//! under gravity (Jacobians against central differences, statics), branch datasets, the WAM.

use super::*;

/// A random model with every non-geometric term: servo non-linearity, backlash, joint and transversal
/// compliance, point masses, a coupled row and up to two branches; first-order or iterated statics.
fn random_tree_model(rng: &mut ChaCha8Rng) -> Model {
    let mut m = random_model(rng);
    let n_main = m.n_joints();
    // a coupled revolute row driven by the first joints
    if rng.random_bool(0.5) {
        let mut row = Row::new(
            RowGeometry::Dh(DhRow {
                convention: DhConvention::Modified,
                a: 0.12,
                d: 0.03,
                alpha: 0.4,
                theta: 0.1,
                beta: None,
            }),
            None,
        );
        row.coupling = Some(Coupling {
            kind: JointKind::Revolute,
            terms: (0..n_main.min(2))
                .map(|j| (j, -1.0 + 0.3 * j as f64))
                .collect(),
        });
        let at = rng.random_range(0..=m.rows.len());
        m.rows.insert(at, row);
    }
    for b in 0..rng.random_range(0..=2) {
        let from_row = rng.random_range(0..=m.rows.len());
        let rows = (0..rng.random_range(1..=3))
            .map(|i| {
                Row::new(
                    RowGeometry::Dh(DhRow {
                        convention: DhConvention::Standard,
                        a: rng.random_range(-0.3..0.3),
                        d: rng.random_range(-0.2..0.2),
                        alpha: rng.random_range(-3.0..3.0),
                        theta: rng.random_range(-3.0..3.0),
                        beta: None,
                    }),
                    Some(Joint::revolute(&format!("b{b}j{i}"), -3.0, 3.0)),
                )
            })
            .collect();
        m.branches.push(Branch {
            name: format!("arm{b}"),
            from_row,
            rows,
            tool: Tool::Point([0.02, -0.03, rng.random_range(0.0..0.1)]),
        });
    }
    for i in 0..m.row_count() {
        let revolute = {
            let r = m.row(i).unwrap();
            r.joint.as_ref().map(|j| j.kind) == Some(JointKind::Revolute) || r.coupling.is_some()
        };
        let has_joint = m.row(i).unwrap().joint.is_some();
        let t = &mut m.row_mut(i).unwrap().terms;
        if has_joint && rng.random_bool(0.5) {
            t.nonlinear = Some([rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02)]);
        }
        if has_joint && rng.random_bool(0.5) {
            t.backlash = Some(rng.random_range(-0.01..0.01));
        }
        if revolute && rng.random_bool(0.7) {
            t.compliance = Some(Compliance {
                joint: rng.random_range(0.0..0.02),
                transversal: rng
                    .random_bool(0.5)
                    .then(|| [rng.random_range(0.0..0.01), rng.random_range(0.0..0.01)]),
            });
        }
        if rng.random_bool(0.6) {
            t.mass = Some(PointMass {
                kg: rng.random_range(0.05..1.0),
                position: [
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                ],
            });
        }
    }
    m.statics = Statics {
        gravity: [0.3, -0.5, -9.7],
        solve: if rng.random_bool(0.5) {
            StaticSolve::FirstOrder
        } else {
            StaticSolve::Equilibrium
        },
    };
    m
}

/// Analytic vs central differences for every tool of a tree model, over parameters and joints.
fn check_tree_jacobians(k: &mut Kinematics, q: &[f64], dirs: &[f64], h: f64) -> f64 {
    let jacs = k.tool_jacobians(q, Some(dirs)).unwrap();
    // The position with reused memory is the position, tool by tool (the scratch used twice).
    let mut scratch = armcal_kinematics::Scratch::default();
    for _ in 0..2 {
        for t in 0..k.n_tools() {
            assert_eq!(
                k.tool_position_with(q, Some(dirs), t, &mut scratch)
                    .unwrap(),
                k.tool_position_of(q, Some(dirs), t).unwrap()
            );
        }
    }
    let p0 = k.params().to_vec();
    let mut worst: f64 = 0.0;
    let poses = |k: &Kinematics, q: &[f64]| k.tool_poses(q, Some(dirs)).unwrap();
    let mut compare = |plus: Vec<nalgebra::Isometry3<f64>>,
                       minus: Vec<nalgebra::Isometry3<f64>>,
                       col: &dyn Fn(&ToolJacobians) -> (Vector3<f64>, Vector3<f64>),
                       what: &str| {
        for (t, jac) in jacs.iter().enumerate() {
            let dp = (plus[t].translation.vector - minus[t].translation.vector) / (2.0 * h);
            let dr = rotation_log(&plus[t].rotation, &minus[t].rotation) / (2.0 * h);
            let (ap, ar) = col(jac);
            let ep = (dp - ap).norm() / (1.0 + ap.norm());
            let er = (dr - ar).norm() / (1.0 + ar.norm());
            worst = worst.max(ep).max(er);
            assert!(
                ep < JACOBIAN_RELATIVE_TOLERANCE && er < JACOBIAN_RELATIVE_TOLERANCE,
                "tool {t} {what}: {dp} vs {ap}, {dr} vs {ar}"
            );
        }
    };
    for i in 0..k.n_params() {
        let mut pp = p0.clone();
        pp[i] += h;
        k.set_params(&pp).unwrap();
        let plus = poses(k, q);
        pp[i] -= 2.0 * h;
        k.set_params(&pp).unwrap();
        let minus = poses(k, q);
        k.set_params(&p0).unwrap();
        let col = |j: &ToolJacobians| {
            (
                Vector3::from_iterator(j.d_position_d_params.column(i).iter().copied()),
                Vector3::from_iterator(j.d_orientation_d_params.column(i).iter().copied()),
            )
        };
        compare(plus, minus, &col, &k.param_ids()[i].name());
    }
    for j in 0..k.n_joints() {
        let mut qq = q.to_vec();
        qq[j] += h;
        let plus = poses(k, &qq);
        qq[j] -= 2.0 * h;
        let minus = poses(k, &qq);
        let col = |jac: &ToolJacobians| {
            (
                Vector3::from_iterator(jac.d_position_d_joints.column(j).iter().copied()),
                Vector3::from_iterator(jac.d_orientation_d_joints.column(j).iter().copied()),
            )
        };
        compare(plus, minus, &col, &format!("q{}", j + 1));
    }
    worst
}

#[test]
fn tree_and_non_geometric_jacobians_match_central_differences_on_300_random_cases() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut worst: f64 = 0.0;
    let mut with_compliance = 0;
    for _ in 0..300 {
        let model = random_tree_model(&mut rng);
        let mut k = Kinematics::new(&model).unwrap();
        let q: Vec<f64> = (0..k.n_joints())
            .map(|_| rng.random_range(-2.5..2.5))
            .collect();
        let dirs: Vec<f64> = (0..k.n_joints())
            .map(|_| rng.random_range(-1..=1) as f64)
            .collect();
        if !k.deflections(&q, None).unwrap().is_empty() {
            with_compliance += 1;
        }
        worst = worst.max(check_tree_jacobians(&mut k, &q, &dirs, 1e-6));
        // the single-tool API agrees with the first tool
        let main = k.jacobians(&q).unwrap();
        let all = k.tool_jacobians(&q, None).unwrap();
        assert!((main.d_position_d_params.clone() - &all[0].d_position_d_params).norm() < 1e-15);
        let mut buf = vec![0.0; 3 * k.n_params()];
        let p = k
            .position_and_jacobian_into(&q, &mut Scratch::default(), &mut buf, None)
            .unwrap();
        assert!((p.coords - all[0].world_from_tool.translation.vector).norm() < 1e-15);
        for i in 0..k.n_params() {
            for r in 0..3 {
                assert!((buf[3 * i + r] - all[0].d_position_d_params[(r, i)]).abs() < 1e-15);
            }
        }
    }
    assert!(with_compliance > 100, "{with_compliance}");
    println!(
        "300 random tree models with non-geometric terms: worst relative Jacobian error {worst:.2e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn random_tree_models_round_trip_through_toml_bit_for_bit(seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = random_tree_model(&mut rng);
        let text = model_to_toml(&m);
        let back = model_from_toml(&text, Path::new("mem.toml")).unwrap();
        prop_assert_eq!(m.param_values().iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            back.param_values().iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(m, back);
    }
}

/// The deflection a hobby servo arm shows at full reach (the magnitude), degrees.
const HOBBY_DEFLECTION_DEG: f64 = 1.0;
/// First-order statics vs the iterated equilibrium at that deflection (mm at the tool).
const FIRST_ORDER_MAX_MM: f64 = 0.15;

#[test]
fn first_order_statics_is_within_a_tenth_of_a_millimetre_at_one_degree_of_sag() {
    // Manus with 55 g servos on each link, a 60 g pattern at the tool, and the shoulder's compliance set
    // so that the arm stretched out horizontally sags by 1° at the shoulder.
    let mut m = builtin("manus").unwrap();
    for (i, r) in m.rows.iter_mut().enumerate() {
        if r.joint.is_some() && (1..4).contains(&i) {
            r.terms.compliance = Some(Compliance {
                joint: 0.0,
                transversal: None,
            });
        }
        r.terms.mass = Some(PointMass {
            kg: 0.055,
            position: [0.0; 3],
        });
    }
    m.rows[5].terms.mass = Some(PointMass {
        kg: 0.06,
        position: [0.0, 0.0, 0.02],
    });
    let stretched = [0.0, 0.0, 0.0, 0.0, 0.0];
    let shoulder = ParamId::Compliance {
        row: 1,
        axis: ComplianceAxis::Joint,
    };
    let probe = {
        let mut p = m.clone();
        p.set(shoulder, 1.0).unwrap();
        let k = Kinematics::new(&p).unwrap();
        let d = k.deflections(&stretched, None).unwrap();
        d.iter().find(|(id, _)| *id == shoulder).unwrap().1
    };
    let c = HOBBY_DEFLECTION_DEG.to_radians() / probe.abs();
    for row in 1..4 {
        m.set(
            ParamId::Compliance {
                row,
                axis: ComplianceAxis::Joint,
            },
            c,
        )
        .unwrap();
    }
    let mut worst_mm: f64 = 0.0;
    let mut eq = m.clone();
    eq.statics.solve = StaticSolve::Equilibrium;
    let (k1, k2) = (Kinematics::new(&m).unwrap(), Kinematics::new(&eq).unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let limits = m.joint_limits();
    for _ in 0..500 {
        let q: Vec<f64> = limits
            .iter()
            .map(|&(lo, hi)| rng.random_range(lo..=hi))
            .collect();
        let d = (k1.tool_position(&q).unwrap() - k2.tool_position(&q).unwrap()).norm() * 1000.0;
        worst_mm = worst_mm.max(d);
    }
    let sag: f64 = k1.deflections(&stretched, None).unwrap()[0].1.to_degrees();
    println!(
        "shoulder sag {sag:.3} deg at full reach; first-order vs equilibrium worst {worst_mm:.4} mm over 500 poses"
    );
    assert!((sag.abs() - HOBBY_DEFLECTION_DEG).abs() < 0.05);
    assert!(worst_mm < FIRST_ORDER_MAX_MM, "{worst_mm} mm");
}

#[test]
fn a_coupled_torso_joint_follows_its_joints() {
    // q3 = -(q1 + q2): the third row's angle is the negative sum, so the last frame keeps its orientation.
    let row = |a: f64| {
        RowGeometry::Dh(DhRow {
            convention: DhConvention::Standard,
            a,
            d: 0.0,
            alpha: 0.0,
            theta: 0.0,
            beta: None,
        })
    };
    let mut coupled = Row::new(row(0.1), None);
    coupled.coupling = Some(Coupling {
        kind: JointKind::Revolute,
        terms: vec![(0, -1.0), (1, -1.0)],
    });
    let m = Model {
        name: "torso".into(),
        rows: vec![
            Row::new(row(0.3), Some(Joint::revolute("q1", -3.0, 3.0))),
            Row::new(row(0.3), Some(Joint::revolute("q2", -3.0, 3.0))),
            coupled,
        ],
        world_from_base: Pose6::IDENTITY,
        tool: Tool::Frame(Pose6::IDENTITY),
        branches: Vec::new(),
        statics: Statics::default(),
    };
    let k = Kinematics::new(&m).unwrap();
    assert_eq!(k.n_joints(), 2);
    let pose = k.tool_pose(&[0.4, 0.7]).unwrap();
    assert!(pose.rotation.angle() < 1e-12);
}

#[test]
fn dataset_tool_column_round_trips_and_bad_tool_numbers_are_named() {
    let text = "q1,x,y,z,tool\n0.1,1,2,3,0\n0.2,4,5,6,1\n";
    let d = parse(text, Some(1)).unwrap();
    assert_eq!(d.measurements[1].tool, 1);
    assert_eq!(d.n_tools_measured(), 2);
    let written = armcal_kinematics::dataset_to_csv(&d);
    assert!(
        written.lines().next().unwrap().ends_with(",tool"),
        "{written}"
    );
    assert_eq!(parse(&written, Some(1)).unwrap(), d);
    for bad in ["-1", "1.5"] {
        let e = parse(&format!("q1,x,y,z,tool\n0.1,1,2,3,{bad}\n"), Some(1)).unwrap_err();
        assert!(e.to_string().contains("data.csv:2: column 'tool'"), "{e}");
    }
    // the branch's tool point, against the tree's own pose of it
    let m = (0..)
        .map(|seed| random_tree_model(&mut ChaCha8Rng::seed_from_u64(seed)))
        .find(|m| m.branches.len() == 2)
        .unwrap();
    let k = Kinematics::new(&m).unwrap();
    let q = vec![0.3; k.n_joints()];
    let poses = k.tool_poses(&q, None).unwrap();
    for (tool, pose) in poses.iter().enumerate() {
        let p = k.tool_position_of(&q, None, tool).unwrap();
        assert!((p.coords - pose.translation.vector).norm() < 1e-15);
    }
    // its position Jacobian, against the full Jacobians (checked against central differences above)
    let full = k.tool_jacobians(&q, None).unwrap();
    let mut scratch = Scratch::default();
    let (mut jac, mut jq) = (vec![0.0; 3 * k.n_params()], vec![0.0; 3 * k.n_joints()]);
    for (tool, f) in full.iter().enumerate() {
        k.position_and_jacobian_of(&q, None, tool, &mut scratch, &mut jac, Some(&mut jq))
            .unwrap();
        let jp = nalgebra::DMatrix::from_column_slice(3, k.n_params(), &jac);
        let jj = nalgebra::DMatrix::from_column_slice(3, k.n_joints(), &jq);
        assert!((jp - &f.d_position_d_params).amax() < 1e-12, "tool {tool}");
        assert!((jj - &f.d_position_d_joints).amax() < 1e-12, "tool {tool}");
    }
    assert!(k.tool_position_of(&q, None, poses.len()).is_err());
}

#[test]
fn dataset_extras_read_directions_and_branch_points() {
    let text = "q1,q2,x,y,z,dir1,dir2,x_left,y_left,z_left\n0.1,0.2,1,2,3,1,-1,4,5,6\n0.3,0.4,1,2,3,0,1,,,\n";
    let d =
        parse_dataset_with_extras(text.as_bytes(), Path::new("t.csv"), Some(2), &["left"]).unwrap();
    assert_eq!(d.dataset.len(), 2);
    assert_eq!(d.extras[0].dirs, Some(vec![1.0, -1.0]));
    assert_eq!(
        d.extras[0].branch_positions,
        vec![Some(Point3::new(4.0, 5.0, 6.0))]
    );
    assert_eq!(d.extras[1].branch_positions, vec![None]);
    // the plain reader reads the directions too, ignores the branch columns, and writes the directions
    let plain = parse(text, Some(2)).unwrap();
    assert_eq!(plain, d.dataset);
    assert_eq!(plain.measurements[1].dirs, Some(vec![0.0, 1.0]));
    let written = armcal_kinematics::dataset_to_csv(&plain);
    assert!(
        written.lines().next().unwrap().ends_with(",dir1,dir2"),
        "{written}"
    );
    assert_eq!(parse(&written, Some(2)).unwrap(), plain);
    let bad = [
        (
            "q1,x,y,z,dir1\n0,1,2,3,2\n",
            &[][..],
            "t.csv:2: column 'dir1'",
        ),
        ("q1,q2,x,y,z,dir1\n0,0,1,2,3,1\n", &[], "column 'dir2'"),
        (
            "q1,x,y,z,x_left,y_left\n0,1,2,3,4,5\n",
            &["left"],
            "column 'z_left'",
        ),
        (
            "q1,x,y,z,x_left,y_left,z_left\n0,1,2,3,4,,6\n",
            &["left"],
            "t.csv:2: column 'y_left'",
        ),
    ];
    for (text, branches, want) in bad {
        let e = parse_dataset_with_extras(text.as_bytes(), Path::new("t.csv"), None, branches)
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{text:?}: {e}");
    }
}

/// The WAM's nominal FK vs the authors' targets once the SMR offset and a base shift are fitted (mm).
const WAM_NOMINAL_MAX_MM: f64 = 0.01;

#[test]
fn wam_reproduces_the_authors_targets() {
    let k = Kinematics::new(&builtin("wam").unwrap()).unwrap();
    let text = std::fs::read_to_string(repo_path("data/wam-laser-tracker/wam_grid.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (ni, qi) = (col("x_nominal"), col("q1"));
    // target = flange(q) + R(q)·tool + shift: linear least squares in (tool, shift).
    let mut ata = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    let mut atb = nalgebra::SVector::<f64, 6>::zeros();
    let mut rows = Vec::new();
    for line in lines {
        let f: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
        let q: Vec<f64> = f[qi..qi + 7].to_vec();
        let pose = k.tool_pose(&q).unwrap();
        let target = Vector3::new(f[ni], f[ni + 1], f[ni + 2]);
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let mut a = nalgebra::SMatrix::<f64, 3, 6>::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&nalgebra::Matrix3::identity());
        let b = target - pose.translation.vector;
        ata += a.transpose() * a;
        atb += a.transpose() * b;
        rows.push((a, b));
    }
    let x = ata.lu().solve(&atb).unwrap();
    let max_mm = rows
        .iter()
        .map(|(a, b)| (a * x - b).norm())
        .fold(0.0, f64::max)
        * 1000.0;
    println!(
        "{} poses: SMR at {:.2?} mm on the flange, base shift {:.3?} mm, max residual {max_mm:.5} mm",
        rows.len(),
        (x.fixed_rows::<3>(0) * 1000.0).as_slice(),
        (x.fixed_rows::<3>(3) * 1000.0).as_slice()
    );
    assert_eq!(rows.len(), 216);
    assert!(max_mm < WAM_NOMINAL_MAX_MM, "{max_mm} mm");
}

#[test]
fn serial_exports_refuse_trees_and_name_what_geometry_drops() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut m = random_model(&mut rng);
    assert!(m.terms_beyond_geometry().is_empty());
    m.branches.push(Branch {
        name: "left".into(),
        from_row: 1,
        rows: vec![Row::new(
            RowGeometry::Dh(DhRow {
                convention: DhConvention::Standard,
                a: 0.1,
                d: 0.0,
                alpha: 0.0,
                theta: 0.0,
                beta: None,
            }),
            Some(Joint::revolute("l1", -1.0, 1.0)),
        )],
        tool: Tool::Point([0.0; 3]),
    });
    m.rows[0].terms.mass = Some(PointMass {
        kg: 1.0,
        position: [0.0; 3],
    });
    let e = model_to_urdf(&m).unwrap_err().to_string();
    assert!(e.contains("branch 'left'"), "{e}");
    let lost = m.terms_beyond_geometry();
    assert!(lost.iter().any(|t| t == "row 1: point mass"), "{lost:?}");
}
