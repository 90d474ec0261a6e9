//! Integration tests of the kinematics crate: built-in models, the Robotics Toolbox oracle, Jacobians
//! against central differences, model files and datasets.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod modified_beta;
mod terms;

use std::path::{Path, PathBuf};

use armcal_kinematics::*;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// FK against a published tip position (mm).
const TIP_TOLERANCE_MM: f64 = 0.01;
/// FK against the Robotics Toolbox (m): both are exact double-precision products.
const ORACLE_TOLERANCE_M: f64 = 1e-12;
/// Analytic vs central-difference Jacobians, relative to the column scale.
const JACOBIAN_RELATIVE_TOLERANCE: f64 = 1e-6;
/// UR5 nominal FK vs the authors' `x_nominal` columns (mm), the issue's acceptance.
const UR5_NOMINAL_MAX_MM: f64 = 0.05;

fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// The built-in SO-101 against its own URDF (m): the same rows and numbers, so only rounding differs.
const SO101_URDF_TOLERANCE_M: f64 = 1e-12;
/// The SO-101 tip at q = 0 as the URDF's README states it, to its three decimals (m).
const SO101_TIP_ROUNDING_M: f64 = 0.0005;

#[test]
fn so101_builtin_is_the_current_urdf_to_the_gripper_frame() {
    let path = repo_path("data/so101/so101_new_calib.urdf");
    let imported = load_urdf(&path, Some("gripper_frame_link")).unwrap();
    let built = builtin("so101").unwrap();
    assert_eq!(imported.rows, built.rows, "rows differ from the URDF's");
    assert_eq!(imported.world_from_base, built.world_from_base);
    let Tool::Frame(tip) = imported.tool else {
        panic!("the URDF's gripper frame is rotated: {:?}", imported.tool)
    };
    assert_eq!(built.tool, Tool::Point([tip.x, tip.y, tip.z]));
    let (ki, kb) = (
        Kinematics::new(&imported).unwrap(),
        Kinematics::new(&built).unwrap(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(101);
    let limits = built.joint_limits();
    let mut worst = 0.0_f64;
    for _ in 0..1000 {
        let q: Vec<f64> = limits
            .iter()
            .map(|&(lo, hi)| rng.random_range(lo..=hi))
            .collect();
        worst = worst.max((ki.tool_position(&q).unwrap() - kb.tool_position(&q).unwrap()).norm());
    }
    assert!(worst < SO101_URDF_TOLERANCE_M, "{worst:e} m");
    let p0 = kb.tool_position(&[0.0; 5]).unwrap();
    assert!(
        (p0 - Point3::new(0.391, 0.0, 0.226)).abs().max() < SO101_TIP_ROUNDING_M,
        "{p0}"
    );
    let wrist_roll = built.rows[9].joint.as_ref().unwrap();
    assert_eq!(
        (wrist_roll.name.as_str(), wrist_roll.lower, wrist_roll.upper),
        ("wrist_roll", -2.74385, 2.84121)
    );
    let RowGeometry::Rigid(before_roll) = built.rows[8].geometry else {
        panic!("no rigid row before wrist_roll")
    };
    assert_eq!(before_roll.pitch, 0.0486795);
}

#[test]
fn manus_tip_positions_match_the_issue() {
    let k = Kinematics::new(&builtin("manus").unwrap()).unwrap();
    let p0 = k.tool_position(&[0.0; 5]).unwrap() * 1000.0;
    assert!(
        (p0 - Point3::new(320.0, 0.0, 100.0)).norm() < TIP_TOLERANCE_MM,
        "{p0}"
    );
    let q: Vec<f64> = [0.0, 150.0, -90.0, -70.0, 0.0]
        .iter()
        .map(|d: &f64| d.to_radians())
        .collect();
    let p1 = k.tool_position(&q).unwrap() * 1000.0;
    assert!(
        (p1 - Point3::new(60.95, 0.0, 233.63)).norm() < TIP_TOLERANCE_MM,
        "{p1}"
    );
}

#[test]
fn ur5_reproduces_the_authors_nominal_columns() {
    let k = Kinematics::new(&builtin("ur5").unwrap()).unwrap();
    for file in ["ur5_grid.csv", "ur5_random.csv"] {
        let text =
            std::fs::read_to_string(repo_path(&format!("data/ur5-laser-tracker/{file}"))).unwrap();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |n: &str| head.iter().position(|h| h.eq_ignore_ascii_case(n)).unwrap();
        let (qi, ni) = (
            (1..=6).map(|i| col(&format!("q{i}"))).collect::<Vec<_>>(),
            col("x_nominal"),
        );
        let mut diffs = Vec::new();
        for line in lines {
            let f: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
            let q: Vec<f64> = qi.iter().map(|&i| f[i]).collect();
            let nominal = Point3::new(f[ni], f[ni + 1], f[ni + 2]);
            diffs.push(nominal - k.tool_position(&q).unwrap());
        }
        let n = diffs.len() as f64;
        let raw_max_mm = diffs.iter().map(|d| d.norm()).fold(0.0, f64::max) * 1000.0;
        // The authors' frame sits a constant ~0.09 mm above UR's published base (their ur5.json verifies
        // "after fit" of base and tool); fit that translation (3 numbers, least squares) as they did.
        let shift = diffs.iter().sum::<Vector3<f64>>() / n;
        let max_mm = diffs.iter().map(|d| (d - shift).norm()).fold(0.0, f64::max) * 1000.0;
        println!(
            "{file}: {n} rows, raw max {raw_max_mm:.4} mm; base shift {:.4?} mm; max after shift {max_mm:.4} mm",
            shift * 1000.0
        );
        assert!(raw_max_mm < 0.1, "{file}: raw {raw_max_mm} mm");
        assert!(max_mm <= UR5_NOMINAL_MAX_MM, "{file}: {max_mm} mm");
    }
}

#[test]
fn fk_matches_the_robotics_toolbox_fixtures() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/rtb_fk.json");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut checked = 0;
    for case in doc["cases"].as_array().unwrap() {
        let convention = match case["convention"].as_str().unwrap() {
            "standard" => DhConvention::Standard,
            _ => DhConvention::Modified,
        };
        let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
        let rows = case["rows"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let joint = match r["joint"].as_str().unwrap() {
                    "revolute" => Some(Joint::revolute(&format!("j{i}"), -10.0, 10.0)),
                    "prismatic" => Some(Joint {
                        name: format!("j{i}"),
                        kind: JointKind::Prismatic,
                        gain: 1.0,
                        lower: -10.0,
                        upper: 10.0,
                    }),
                    _ => None,
                };
                let dh = DhRow {
                    convention,
                    a: f(r, "a_m"),
                    d: f(r, "d_m"),
                    alpha: f(r, "alpha_rad"),
                    theta: f(r, "theta_rad"),
                    beta: None,
                };
                Row::new(RowGeometry::Dh(dh), joint)
            })
            .collect();
        let tool: Vec<f64> = case["tool_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let model = Model {
            name: case["name"].as_str().unwrap().into(),
            rows,
            world_from_base: Pose6::IDENTITY,
            tool: Tool::Point([tool[0], tool[1], tool[2]]),
            branches: Vec::new(),
            statics: Default::default(),
        };
        let k = Kinematics::new(&model).unwrap();
        for (q, tip) in case["q"]
            .as_array()
            .unwrap()
            .iter()
            .zip(case["tip_m"].as_array().unwrap())
        {
            let q: Vec<f64> = q
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let t: Vec<f64> = tip
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let p = k.tool_position(&q).unwrap();
            let err = (p - Point3::new(t[0], t[1], t[2])).norm();
            assert!(
                err < ORACLE_TOLERANCE_M,
                "{}: q={q:?} err={err}",
                model.name
            );
            checked += 1;
        }
    }
    println!("checked {checked} poses against the Robotics Toolbox");
    assert!(checked >= 900);
}

/// A random model with every kind of row, joint, base and tool.
fn random_model(rng: &mut ChaCha8Rng) -> Model {
    let n = rng.random_range(2..=7);
    let mut rows = Vec::new();
    for i in 0..n {
        let kind = rng.random_range(0..10);
        let ang = |rng: &mut ChaCha8Rng| rng.random_range(-3.1..3.1);
        let len = |rng: &mut ChaCha8Rng| rng.random_range(-0.4..0.4);
        if kind == 0 {
            let p = Pose6 {
                x: len(rng),
                y: len(rng),
                z: len(rng),
                roll: ang(rng),
                pitch: ang(rng),
                yaw: ang(rng),
            };
            rows.push(Row {
                geometry: RowGeometry::Rigid(p),
                joint: None,
                coupling: None,
                terms: Default::default(),
            });
            continue;
        }
        let convention = if rng.random_bool(0.5) {
            DhConvention::Standard
        } else {
            DhConvention::Modified
        };
        let beta = if rng.random_bool(0.3) {
            Some(rng.random_range(-0.2..0.2))
        } else {
            None
        };
        let dh = DhRow {
            convention,
            a: len(rng),
            d: len(rng),
            alpha: ang(rng),
            theta: ang(rng),
            beta,
        };
        let joint = match kind {
            1 => None,
            2 => Some(Joint {
                name: format!("j{i}"),
                kind: JointKind::Prismatic,
                gain: rng.random_range(0.9..1.1),
                lower: -1.0,
                upper: 1.0,
            }),
            _ => Some(Joint {
                name: format!("j{i}"),
                kind: JointKind::Revolute,
                gain: rng.random_range(0.9..1.1),
                lower: -3.0,
                upper: 3.0,
            }),
        };
        rows.push(Row::new(RowGeometry::Dh(dh), joint));
    }
    if !rows.iter().any(|r| r.joint.is_some()) {
        rows.push(Row {
            geometry: RowGeometry::Dh(DhRow {
                convention: DhConvention::Standard,
                a: 0.1,
                d: 0.05,
                alpha: 0.3,
                theta: 0.2,
                beta: None,
            }),
            joint: Some(Joint::revolute("jlast", -3.0, 3.0)),
            coupling: None,
            terms: Default::default(),
        });
    }
    let base = Pose6 {
        x: 0.3,
        y: -0.2,
        z: 0.1,
        roll: 0.2,
        pitch: -0.4,
        yaw: 1.1,
    };
    let tool = if rng.random_bool(0.5) {
        Tool::Point([
            rng.random_range(-0.1..0.1),
            0.02,
            rng.random_range(-0.1..0.1),
        ])
    } else {
        Tool::Frame(Pose6 {
            x: 0.01,
            y: 0.02,
            z: 0.08,
            roll: 0.3,
            pitch: -0.2,
            yaw: 0.7,
        })
    };
    Model {
        name: "random".into(),
        rows,
        world_from_base: base,
        tool,
        branches: Vec::new(),
        statics: Default::default(),
    }
}

fn rotation_log(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> Vector3<f64> {
    (a * b.inverse()).scaled_axis()
}

#[test]
fn analytic_jacobians_match_central_differences_on_1000_random_cases() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let h = 1e-6;
    let mut cases = 0;
    let mut worst: f64 = 0.0;
    while cases < 1000 {
        let model = random_model(&mut rng);
        let mut k = Kinematics::new(&model).unwrap();
        let q: Vec<f64> = (0..k.n_joints())
            .map(|_| rng.random_range(-2.5..2.5))
            .collect();
        let jac = k.jacobians(&q).unwrap();
        let p0 = k.params().to_vec();
        // parameters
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
            let ep = (dp - ap).norm() / (1.0 + ap.norm());
            let er = (dr - ar).norm() / (1.0 + ar.norm());
            worst = worst.max(ep).max(er);
            assert!(
                ep < JACOBIAN_RELATIVE_TOLERANCE,
                "param {}: {dp} vs {ap}",
                k.param_ids()[i].name()
            );
            assert!(
                er < JACOBIAN_RELATIVE_TOLERANCE,
                "param {}: {dr} vs {ar}",
                k.param_ids()[i].name()
            );
        }
        // joints
        for j in 0..k.n_joints() {
            let mut qq = q.clone();
            qq[j] += h;
            let plus = k.tool_pose(&qq).unwrap();
            qq[j] -= 2.0 * h;
            let minus = k.tool_pose(&qq).unwrap();
            let dp = (plus.translation.vector - minus.translation.vector) / (2.0 * h);
            let dr = rotation_log(&plus.rotation, &minus.rotation) / (2.0 * h);
            let ap = Vector3::from_iterator(jac.d_position_d_joints.column(j).iter().copied());
            let ar = Vector3::from_iterator(jac.d_orientation_d_joints.column(j).iter().copied());
            assert!((dp - ap).norm() / (1.0 + ap.norm()) < JACOBIAN_RELATIVE_TOLERANCE);
            assert!((dr - ar).norm() / (1.0 + ar.norm()) < JACOBIAN_RELATIVE_TOLERANCE);
        }
        // the hot path agrees with the full Jacobian
        let mut buf = vec![0.0; 3 * k.n_params()];
        let mut bq = vec![0.0; 3 * k.n_joints()];
        let p = k
            .position_and_jacobian_into(&q, &mut Scratch::default(), &mut buf, Some(&mut bq))
            .unwrap();
        assert!((p.coords - jac.world_from_tool.translation.vector).norm() < 1e-14);
        for i in 0..k.n_params() {
            for r in 0..3 {
                assert!((buf[3 * i + r] - jac.d_position_d_params[(r, i)]).abs() < 1e-14);
            }
        }
        cases += 1;
    }
    println!("1000 random models: worst relative Jacobian error {worst:.2e}");
}

#[test]
fn frames_end_at_the_tool_pose() {
    let k = Kinematics::new(&builtin("so101").unwrap()).unwrap();
    let q = [0.1, -0.3, 0.4, 0.2, -0.5];
    let frames = k.frames(&q).unwrap();
    assert_eq!(frames.len(), k.model().rows.len() + 2);
    let last = frames.last().unwrap().translation.vector;
    assert!((last - k.tool_position(&q).unwrap().coords).norm() < 1e-15);
}

#[test]
fn joint_count_mismatch_is_an_error() {
    let k = Kinematics::new(&builtin("manus").unwrap()).unwrap();
    assert!(matches!(
        k.tool_position(&[0.0; 4]),
        Err(KinError::JointCount {
            expected: 5,
            got: 4
        })
    ));
}

#[test]
fn builtins_round_trip_through_toml_exactly() {
    for name in BUILTIN_NAMES {
        let m = builtin(name).unwrap();
        let text = model_to_toml(&m);
        let back = model_from_toml(&text, Path::new("mem.toml")).unwrap();
        assert_eq!(m, back, "{name}:\n{text}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn random_models_round_trip_through_toml_bit_for_bit(seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = random_model(&mut rng);
        let text = model_to_toml(&m);
        let back = model_from_toml(&text, Path::new("mem.toml")).unwrap();
        prop_assert_eq!(m.param_values().iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            back.param_values().iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(m, back);
    }

    #[test]
    fn the_dataset_reader_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = parse_dataset(&bytes, Path::new("fuzz.csv"), None);
    }

    #[test]
    fn the_dataset_reader_never_panics_on_csv_like_text(
        cells in proptest::collection::vec("(q1|q2|x|y|z|qw|qx|qy|qz|weight|cov_xx|nan|inf|-1|0.5|1e308|,|\n| )", 0..60)
    ) {
        let _ = parse_dataset(cells.concat().as_bytes(), Path::new("fuzz.csv"), Some(2));
    }
}

#[test]
fn toml_errors_name_the_row_and_key() {
    let text = "format = \"armcal-model/1\"\n[[rows]]\ntype = \"dh\"\nalpah_deg = 3.0\n";
    let e = model_from_toml(text, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.toml") && e.contains("row 1") && e.contains("alpah_deg"),
        "{e}"
    );
}

#[test]
fn manus_yaml_import_equals_the_builtin() {
    let nested = "name: manus\njoints:\n  - type: rotation\n    dh: {alpha: 90, d: 100, a: 0}\n    min: -180\n    max: 180\n    safe: 0\n  - type: rotation\n    dh: {alpha: 0, d: 0, a: 108}\n    min: 0\n    max: 180\n  - type: rotation\n    dh: {alpha: 0, d: 0, a: 112}\n    min: -110\n    max: 110\n  - type: rotation\n    dh: {alpha: 0, d: 0, a: 20}\n    min: -180\n    max: 180\n  - type: fixed\n    dh: {theta: 90, alpha: 90, d: 0, a: 0}\n  - type: rotation\n    dh: {theta: 0, alpha: 0, d: 80, a: 0}\n    min: -90\n    max: 90\n  - type: gripper\n    min: 0\n    max: 1\n";
    let flat = "joints:\n  - {type: rotation, dh_theta: 0, dh_alpha: 90, dh_d: 100, dh_a: 0, dh_min: -180, dh_max: 180, dh_safe: 0}\n  - {type: rotation, dh_alpha: 0, dh_d: 0, dh_a: 108, dh_min: 0, dh_max: 180}\n  - {type: rotation, dh_alpha: 0, dh_d: 0, dh_a: 112, dh_min: -110, dh_max: 110}\n  - {type: rotation, dh_alpha: 0, dh_d: 0, dh_a: 20, dh_min: -180, dh_max: 180}\n  - {type: fixed, dh_theta: 90, dh_alpha: 90, dh_d: 0, dh_a: 0}\n  - {type: rotation, dh_alpha: 0, dh_d: 80, dh_a: 0, dh_min: -90, dh_max: 90}\n  - {type: gripper, dh_min: 0, dh_max: 1}\n";
    let reference = Kinematics::new(&builtin("manus").unwrap()).unwrap();
    for text in [nested, flat] {
        let m = armcal_kinematics::manus_yaml::model_from_manus_yaml(text, Path::new("m.yaml"))
            .unwrap();
        let k = Kinematics::new(&m).unwrap();
        for q in [[0.0; 5], [0.3, 1.2, -0.5, 0.7, 0.2]] {
            let d = (k.tool_position(&q).unwrap() - reference.tool_position(&q).unwrap()).norm();
            assert!(d < 1e-12);
        }
        assert_eq!(m.joint_limits(), reference.model().joint_limits());
    }
    let bad = "joints:\n  - {type: rotation, dh_a: ten, dh_min: 0, dh_max: 1}\n";
    let e =
        armcal_kinematics::manus_yaml::model_from_manus_yaml(bad, Path::new("m.yaml")).unwrap_err();
    assert!(e.to_string().contains("joints[0]"), "{e}");
}

fn parse(text: &str, n: Option<usize>) -> Result<Dataset, KinError> {
    parse_dataset(text.as_bytes(), Path::new("data.csv"), n)
}

#[test]
fn dataset_round_trips_and_ignores_unknown_columns() {
    let text = "Q1,Q2,x,y,z,note,qw,qx,qy,qz,weight\n0.1,0.2,1,2,3,hello,1,0,0,0,2\n0.3,0.4,4,5,6,x,0,1,0,0,1\n";
    let d = parse(text, Some(2)).unwrap();
    assert_eq!(d.len(), 2);
    assert_eq!(d.measurements[0].weight, 2.0);
    let back = parse(&armcal_kinematics::dataset::dataset_to_csv(&d), Some(2)).unwrap();
    assert_eq!(d, back);
}

#[test]
fn dataset_errors_name_file_line_and_column() {
    let cases: [(&str, Option<usize>, &str); 6] = [
        ("", None, "empty"),
        ("q1,q2,x,y,z\n", None, "no data rows"),
        ("q1,q2,x,y,z\n0,0,1,2,3\n", Some(3), "column 'q3'"),
        (
            "q1,q2,x,y,z\n0,0,1,2,3\n0,NaN,1,2,3\n",
            None,
            "data.csv:3: column 'q2'",
        ),
        (
            "q1,x,y,z,qw,qx,qy,qz\n0,1,2,3,1,1,0,0\n",
            None,
            "data.csv:2: column 'qw'",
        ),
        ("q1,x,y,z\n0,1,2,inf\n", None, "data.csv:2: column 'z'"),
    ];
    for (text, n, want) in cases {
        let e = parse(text, n).unwrap_err().to_string();
        assert!(e.contains(want), "{text:?}: {e}");
    }
}

#[test]
fn the_shared_ur5_data_reads_with_its_extra_columns() {
    let d = read_dataset(&repo_path("data/ur5-laser-tracker/ur5_grid.csv"), Some(6)).unwrap();
    assert_eq!(d.len(), 1000);
}

#[test]
fn hayati_beta_is_added_only_on_parallel_axes() {
    let mut m = builtin("manus").unwrap();
    let rows = m.add_hayati_beta_where_parallel(5f64.to_radians());
    assert_eq!(rows, vec![1, 2, 3, 5]);
    let k0 = Kinematics::new(&builtin("manus").unwrap()).unwrap();
    let k1 = Kinematics::new(&m).unwrap();
    let q = [0.2, 1.0, -0.4, 0.3, 0.1];
    assert!((k0.tool_position(&q).unwrap() - k1.tool_position(&q).unwrap()).norm() < 1e-15);
}

#[test]
fn joint_states_read_without_positions_with_the_same_checks() {
    let ok = parse_joint_states(
        b"note,q2,q1\nhi,0.2,0.1\nx,0.4,0.3\n",
        Path::new("j.csv"),
        Some(2),
    )
    .unwrap();
    assert_eq!(ok, vec![vec![0.1, 0.2], vec![0.3, 0.4]]);
    let e = parse_joint_states(b"q1,q2\n0.1,inf\n", Path::new("j.csv"), Some(2))
        .unwrap_err()
        .to_string();
    assert!(e.contains("j.csv:2: column 'q2'"), "{e}");
    let e = parse_joint_states(b"q1\n0.1\n", Path::new("j.csv"), Some(2))
        .unwrap_err()
        .to_string();
    assert!(e.contains("column 'q2'"), "{e}");
    // A partial position block is still an error.
    assert!(parse_joint_states(b"q1,x\n0.1,0.2\n", Path::new("j.csv"), Some(1)).is_err());
}
