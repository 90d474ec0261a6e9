//! URDF both ways: round trips of the built-ins and random models, the published SO-101 origins,
//! imports of arbitrary axes, errors, and fixtures checked by an independent URDF library.

use super::*;

/// Export → import → FK must agree to this (m): both are double-precision products.
const URDF_ROUND_TRIP_TOLERANCE_M: f64 = 1e-9;
/// …and the tool orientation to this (rad).
const URDF_ROUND_TRIP_TOLERANCE_RAD: f64 = 1e-9;

/// A random model with standard and modified DH rows, Hayati β, rigid rows, revolute and prismatic
/// joints, a base and a tool point or frame; all gains 1 (URDF has none).
pub(super) fn random_model(rng: &mut ChaCha8Rng) -> Model {
    use armcal_kinematics::{DhConvention, DhRow, Joint, JointKind, Pose6, Row, RowGeometry, Tool};
    let n = rng.random_range(2..=8);
    let ang = |rng: &mut ChaCha8Rng| rng.random_range(-3.1..3.1);
    let len = |rng: &mut ChaCha8Rng| rng.random_range(-0.4..0.4);
    let pose = |rng: &mut ChaCha8Rng| Pose6 {
        x: len(rng),
        y: len(rng),
        z: len(rng),
        roll: ang(rng),
        pitch: ang(rng),
        yaw: ang(rng),
    };
    let mut rows = Vec::new();
    for i in 0..n {
        let kind = rng.random_range(0..10);
        if kind == 0 {
            rows.push(Row {
                geometry: RowGeometry::Rigid(pose(rng)),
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
        let beta = rng.random_bool(0.3).then(|| rng.random_range(-0.2..0.2));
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
                gain: 1.0,
                lower: -0.5,
                upper: 0.5,
            }),
            _ => Some(Joint::revolute(&format!("j{i}"), -3.0, 3.0)),
        };
        rows.push(Row::new(RowGeometry::Dh(dh), joint));
    }
    let tool = if rng.random_bool(0.5) {
        Tool::Point([len(rng), len(rng), len(rng)])
    } else {
        Tool::Frame(pose(rng))
    };
    Model {
        name: "random".into(),
        rows,
        world_from_base: pose(rng),
        tool,
        branches: Vec::new(),
        statics: Default::default(),
    }
}

/// The largest position and angle difference of the tool between two models over random joint states.
fn max_fk_difference(a: &Model, b: &Model, rng: &mut ChaCha8Rng, states: usize) -> (f64, f64) {
    let (ka, kb) = (Kinematics::new(a).unwrap(), Kinematics::new(b).unwrap());
    assert_eq!(a.n_joints(), b.n_joints());
    let (mut dp, mut da) = (0.0_f64, 0.0_f64);
    for _ in 0..states {
        let q = random_q(rng, a);
        let (pa, pb) = (ka.tool_pose(&q).unwrap(), kb.tool_pose(&q).unwrap());
        dp = dp.max((pa.translation.vector - pb.translation.vector).norm());
        da = da.max(pa.rotation.angle_to(&pb.rotation));
    }
    (dp, da)
}

fn urdf_round_trip(model: &Model) -> Model {
    let text = armcal_kinematics::model_to_urdf(model).unwrap();
    armcal_kinematics::model_from_urdf(&text, None, std::path::Path::new("mem.urdf")).unwrap()
}

#[test]
fn urdf_round_trip_keeps_fk_of_the_builtins_and_random_models() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst = (0.0_f64, 0.0_f64);
    let mut models: Vec<Model> = ["manus", "ur5", "so101"]
        .iter()
        .map(|n| builtin(n).unwrap())
        .collect();
    models.extend((0..200).map(|_| random_model(&mut rng)));
    for model in &models {
        let back = urdf_round_trip(model);
        let (dp, da) = max_fk_difference(model, &back, &mut rng, 50);
        assert!(dp <= URDF_ROUND_TRIP_TOLERANCE_M, "{}: {dp} m", model.name);
        assert!(
            da <= URDF_ROUND_TRIP_TOLERANCE_RAD,
            "{}: {da} rad",
            model.name
        );
        let names: Vec<_> = model
            .joints()
            .map(|j| (&j.name, j.kind, j.lower, j.upper))
            .collect();
        let back_names: Vec<_> = back
            .joints()
            .map(|j| (&j.name, j.kind, j.lower, j.upper))
            .collect();
        assert_eq!(names, back_names);
        worst = (worst.0.max(dp), worst.1.max(da));
    }
    println!(
        "URDF round trip over {} models: worst {:.2e} m, {:.2e} rad",
        models.len(),
        worst.0,
        worst.1
    );
}

#[test]
fn urdf_export_of_so101_writes_the_published_joint_origins() {
    let text = armcal_kinematics::model_to_urdf(&builtin("so101").unwrap()).unwrap();
    assert!(
        text.contains(
            "<origin xyz=\"0.0388353 -8.97657e-9 0.0624\" rpy=\"3.14159 4.18253e-17 -3.14159\"/>"
        ),
        "{text}"
    );
    assert!(!text.contains("calibration"));
}

#[test]
fn urdf_export_refuses_a_gain_other_than_one() {
    let mut model = builtin("manus").unwrap();
    model.rows[1].joint.as_mut().unwrap().gain = 1.001;
    let e = armcal_kinematics::model_to_urdf(&model).unwrap_err();
    assert!(e.to_string().contains("gain"), "{e}");
}

/// FK of a URDF chain computed directly: Π origin · rotation(axis, q) (or translation), the oracle of
/// the arbitrary-axis import test.
fn urdf_chain_fk(
    joints: &[([f64; 3], [f64; 3], [f64; 3], bool)],
    q: &[f64],
) -> nalgebra::Isometry3<f64> {
    let mut t = nalgebra::Isometry3::identity();
    let mut k = 0;
    for (xyz, rpy, axis, moving) in joints {
        t *= nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(xyz[0], xyz[1], xyz[2]),
            nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        );
        if *moving {
            let u = Vector3::from(*axis).normalize();
            t *= nalgebra::Isometry3::rotation(u * q[k]);
            k += 1;
        }
    }
    t
}

#[test]
fn urdf_import_turns_arbitrary_axes_into_z_rows() {
    let joints = [
        ([0.1, 0.0, 0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], true),
        ([0.0, 0.05, 0.1], [0.3, -0.2, 0.1], [1.0, 0.0, 0.0], true),
        ([0.2, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], false),
        ([0.0, 0.1, 0.0], [0.0, 1.2, 0.0], [0.0, -1.0, 0.0], true),
        ([0.0, 0.0, 0.1], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0], true),
        ([0.0, 0.0, 0.1], [0.1, 0.2, 0.3], [0.3, -0.5, 0.8], true),
        ([0.01, 0.02, 0.03], [0.4, 0.5, 0.6], [0.0, 0.0, 1.0], false),
    ];
    let mut text = String::from("<robot name=\"axes\">\n<link name=\"l0\"/>\n");
    for (i, (xyz, rpy, axis, moving)) in joints.iter().enumerate() {
        let kind = if *moving {
            if i == 0 { "continuous" } else { "revolute" }
        } else {
            "fixed"
        };
        text += &format!(
            "<link name=\"l{}\"/><joint name=\"j{i}\" type=\"{kind}\"><parent link=\"l{i}\"/><child link=\"l{}\"/>\
             <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/><axis xyz=\"{} {} {}\"/>\
             <limit lower=\"-2\" upper=\"2\" effort=\"1\" velocity=\"1\"/></joint>\n",
            i + 1,
            i + 1,
            xyz[0],
            xyz[1],
            xyz[2],
            rpy[0],
            rpy[1],
            rpy[2],
            axis[0],
            axis[1],
            axis[2]
        );
    }
    text += "</robot>\n";
    let model =
        armcal_kinematics::model_from_urdf(&text, Some("l7"), std::path::Path::new("axes.urdf"))
            .unwrap();
    assert_eq!(model.n_joints(), 5);
    assert_eq!(
        model.joint_limits()[0],
        (-std::f64::consts::PI, std::f64::consts::PI)
    );
    let kin = Kinematics::new(&model).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut worst = 0.0_f64;
    for _ in 0..200 {
        let q = random_q(&mut rng, &model);
        let expect = urdf_chain_fk(&joints, &q);
        let got = kin.tool_pose(&q).unwrap();
        worst = worst.max((got.translation.vector - expect.translation.vector).norm());
        worst = worst.max(got.rotation.angle_to(&expect.rotation));
    }
    assert!(worst < 1e-12, "{worst}");
}

#[test]
fn urdf_import_errors_name_the_file_and_the_joint() {
    let text = "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/>\
        <joint name=\"bad\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>\
        <origin xyz=\"1 2\"/></joint></robot>";
    let e = armcal_kinematics::model_from_urdf(text, None, std::path::Path::new("x.urdf"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("x.urdf") && e.contains("bad") && e.contains("xyz"),
        "{e}"
    );
    let e = armcal_kinematics::model_from_urdf("<robot", None, std::path::Path::new("y.urdf"))
        .unwrap_err();
    assert!(e.to_string().contains("y.urdf"));
}

// ---------------------------------------------------------------------------------------------
// URDF against an independent parser (tools/urdf_check)

/// Joint states per fixture model.
const FIXTURE_STATES: usize = 50;
/// The independent parser's FK vs armcal's (m / rad): both are double-precision products.
const INDEPENDENT_TOLERANCE: f64 = 1e-9;
/// armcal's FK now vs the FK stored in the fixture.
const FIXTURE_FK_TOLERANCE: f64 = 1e-12;

pub(super) fn fixture_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/exports")
}

/// A fixed model with every kind of row: standard and modified DH, Hayati β, rigid rows, a prismatic
/// joint, a fixed row, a base pose and a tool frame.
fn mixed_model() -> Model {
    use armcal_kinematics::{DhConvention, DhRow, Joint, JointKind, Pose6, Row, RowGeometry, Tool};
    use std::f64::consts::FRAC_PI_2;
    let dh = |convention, a, d, alpha, theta, beta| {
        RowGeometry::Dh(DhRow {
            convention,
            a,
            d,
            alpha,
            theta,
            beta,
        })
    };
    let (s, m) = (DhConvention::Standard, DhConvention::Modified);
    let rev = |name: &str| Some(Joint::revolute(name, -2.5, 2.5));
    let rows = vec![
        Row {
            geometry: dh(s, 0.02, 0.15, FRAC_PI_2, 0.1, None),
            joint: rev("a1"),
            coupling: None,
            terms: Default::default(),
        },
        Row {
            geometry: dh(s, 0.25, 0.0, 0.0, -0.05, Some(0.01)),
            joint: rev("a2"),
            coupling: None,
            terms: Default::default(),
        },
        Row {
            geometry: dh(m, 0.2, 0.01, 0.02, 0.3, Some(-0.02)),
            joint: rev("a3"),
            coupling: None,
            terms: Default::default(),
        },
        Row {
            geometry: RowGeometry::Rigid(Pose6 {
                x: 0.01,
                y: -0.02,
                z: 0.05,
                roll: 0.2,
                pitch: -FRAC_PI_2,
                yaw: 0.4,
            }),
            joint: None,
            coupling: None,
            terms: Default::default(),
        },
        Row {
            geometry: dh(m, 0.0, 0.05, -1.2, 0.7, None),
            joint: Some(Joint {
                name: "slide".into(),
                kind: JointKind::Prismatic,
                gain: 1.0,
                lower: -0.1,
                upper: 0.2,
            }),
            coupling: None,
            terms: Default::default(),
        },
        Row {
            geometry: dh(s, 0.0, 0.03, FRAC_PI_2, FRAC_PI_2, None),
            joint: None,
            coupling: None,
            terms: Default::default(),
        },
        Row {
            geometry: dh(s, 0.0, 0.08, 0.0, 0.0, Some(0.003)),
            joint: rev("a5"),
            coupling: None,
            terms: Default::default(),
        },
    ];
    Model {
        name: "mixed".into(),
        rows,
        world_from_base: Pose6 {
            x: 0.3,
            y: -0.2,
            z: 0.01,
            roll: 0.01,
            pitch: -0.02,
            yaw: 1.1,
        },
        tool: Tool::Frame(Pose6 {
            x: 0.01,
            y: 0.0,
            z: 0.12,
            roll: 0.0,
            pitch: 0.3,
            yaw: -0.2,
        }),
        branches: Vec::new(),
        statics: Default::default(),
    }
}

fn fixture_models() -> Vec<Model> {
    let mut models: Vec<Model> = ["manus", "ur5", "so101"]
        .iter()
        .map(|n| builtin(n).unwrap())
        .collect();
    models.push(mixed_model());
    models
}

pub(super) fn pose_json(pose: &nalgebra::Isometry3<f64>) -> serde_json::Value {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..3).map(|j| r[(i, j)]).collect())
        .collect();
    serde_json::json!({ "position": pose.translation.vector.iter().collect::<Vec<_>>(), "rotation": rows })
}

pub(super) fn pose_from_json(v: &serde_json::Value) -> nalgebra::Isometry3<f64> {
    let p: Vec<f64> = serde_json::from_value(v["position"].clone()).unwrap();
    let r: Vec<Vec<f64>> = serde_json::from_value(v["rotation"].clone()).unwrap();
    let m = nalgebra::Matrix3::from_fn(|i, j| r[i][j]);
    let rot = nalgebra::UnitQuaternion::from_matrix(&m);
    nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(p[0], p[1], p[2]), rot)
}

/// Writes the URDF and the joint states with armcal's FK (run with `ARMCAL_WRITE_FIXTURES=1`, then
/// `tools/urdf_check/check_urdf.py` adds the independent parser's FK).
fn write_fixture(model: &Model) {
    let dir = fixture_dir();
    std::fs::create_dir_all(&dir).unwrap();
    let text = armcal_kinematics::model_to_urdf(model).unwrap();
    std::fs::write(dir.join(format!("{}.urdf", model.name)), &text).unwrap();
    let kin = Kinematics::new(model).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let states: Vec<serde_json::Value> = (0..FIXTURE_STATES)
        .map(|_| {
            let q = random_q(&mut rng, model);
            serde_json::json!({ "q": q, "armcal": pose_json(&kin.tool_pose(&q).unwrap()) })
        })
        .collect();
    let json = serde_json::json!({
        "model": model.name,
        "urdf": format!("{}.urdf", model.name),
        "root_link": "world",
        "tip_link": "tool0",
        "joint_names": model.joints().map(|j| j.name.clone()).collect::<Vec<_>>(),
        "states": states,
    });
    let path = dir.join(format!("{}_fk.json", model.name));
    std::fs::write(path, serde_json::to_string_pretty(&json).unwrap() + "\n").unwrap();
}

#[test]
fn urdf_fixtures_match_the_independent_parser() {
    if std::env::var_os("ARMCAL_WRITE_FIXTURES").is_some() {
        fixture_models().iter().for_each(write_fixture);
        println!(
            "fixtures written: now run tools/urdf_check/check_urdf.py on them, then this test"
        );
        return;
    }
    let mut worst = (0.0_f64, 0.0_f64);
    for model in fixture_models() {
        let dir = fixture_dir();
        let committed = std::fs::read_to_string(dir.join(format!("{}.urdf", model.name))).unwrap();
        let text = armcal_kinematics::model_to_urdf(&model).unwrap();
        assert!(
            text == committed,
            "{}: the URDF export changed; regenerate the fixtures and re-run tools/urdf_check",
            model.name
        );
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("{}_fk.json", model.name))).unwrap(),
        )
        .unwrap();
        let states = json["states"].as_array().unwrap();
        assert_eq!(states.len(), FIXTURE_STATES);
        assert!(
            json["independent_parser"]
                .as_str()
                .unwrap()
                .starts_with("yourdfpy"),
            "run tools/urdf_check/check_urdf.py"
        );
        let kin = Kinematics::new(&model).unwrap();
        for s in states {
            let q: Vec<f64> = serde_json::from_value(s["q"].clone()).unwrap();
            let now = kin.tool_pose(&q).unwrap();
            let stored = pose_from_json(&s["armcal"]);
            let other = pose_from_json(&s["independent"]);
            assert!(
                (now.translation.vector - stored.translation.vector).norm() < FIXTURE_FK_TOLERANCE
            );
            assert!(now.rotation.angle_to(&stored.rotation) < FIXTURE_FK_TOLERANCE);
            let dp = (now.translation.vector - other.translation.vector).norm();
            let da = now.rotation.angle_to(&other.rotation);
            assert!(
                dp < INDEPENDENT_TOLERANCE && da < INDEPENDENT_TOLERANCE,
                "{}: {dp} m {da} rad",
                model.name
            );
            worst = (worst.0.max(dp), worst.1.max(da));
        }
    }
    println!(
        "independent URDF parser vs armcal FK: worst {:.2e} m, {:.2e} rad",
        worst.0, worst.1
    );
}

// ---------------------------------------------------------------------------------------------
// Calibrated-looking models (the Manus and LeRobot exports and their tests are in armcal-drivers)
