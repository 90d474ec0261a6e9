//! DLR's Agile Justin (Vicon): a torso with a coupled joint, two arms and a head as one tree.

use super::*;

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

pub(super) fn justin(path: &Path) {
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
