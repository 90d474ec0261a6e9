//! Property tests of every input reader: a valid file mutated at random (bytes replaced, inserted,
//! deleted; bad tokens spliced in) never panics, and either is refused or reads as finite values.

mod so101_urdf;

use std::path::Path;

use armcal_kinematics::{Dataset, Kinematics, Measurement, Model, builtin, model_to_toml};
use proptest::prelude::*;

/// Tokens that break numbers and structure in every format.
const TOKENS: &[&str] = &[
    "nan", "NaN", ".nan", "inf", "-inf", ".inf", "1e308", "-1e308", "1e-320", "0", "-1", "", ",",
    "\n", "[", "]", "{", "}", "\"", "&a ", "*a", "<", "/>", "=", ":", "- ", "q1", "x", "#",
];

#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, u8),
    Insert(usize, u8),
    Delete(usize, usize),
    Token(usize, usize),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(
        prop_oneof![
            (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Replace(i, b)),
            (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Insert(i, b)),
            (any::<usize>(), 1usize..40).prop_map(|(i, n)| Edit::Delete(i, n)),
            (any::<usize>(), 0..TOKENS.len()).prop_map(|(i, t)| Edit::Token(i, t)),
        ],
        1..6,
    )
}

fn mutate(text: &str, edits: &[Edit]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for e in edits {
        let at = |i: usize, len: usize| if len == 0 { 0 } else { i % (len + 1) };
        match *e {
            Edit::Replace(i, v) if !b.is_empty() => {
                let k = i % b.len();
                b[k] = v;
            }
            Edit::Replace(..) => {}
            Edit::Insert(i, v) => {
                let k = at(i, b.len());
                b.insert(k, v);
            }
            Edit::Delete(i, n) => {
                let k = at(i, b.len());
                let end = (k + n).min(b.len());
                b.drain(k..end);
            }
            Edit::Token(i, t) => {
                let k = at(i, b.len());
                let tail = b.split_off(k);
                b.extend_from_slice(TOKENS[t].as_bytes());
                b.extend(tail);
            }
        }
    }
    b
}

fn model_is_finite(m: &Model) {
    for id in m.params() {
        let v = m.get(id).unwrap();
        assert!(v.is_finite(), "{} = {v}", id.name());
    }
    for (lo, hi) in m.joint_limits() {
        assert!(lo.is_finite() && hi.is_finite() && lo <= hi, "{lo}..{hi}");
    }
}

fn manus_dataset_csv() -> String {
    let m = builtin("manus").unwrap();
    let k = Kinematics::new(&m).unwrap();
    let mut d = Dataset::default();
    for i in 0..4 {
        let q: Vec<f64> = (0..m.n_joints()).map(|j| 0.1 * (i + j) as f64).collect();
        let p = k.tool_position(&q).unwrap();
        d.measurements.push(Measurement::position(q, p));
    }
    armcal_kinematics::dataset_to_csv(&d)
}

const SERVOS: &str = "motors:\n  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}\n  - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}\n";

const MANUS_MODEL: &str = "name: m\njoints:\n  - type: rotation\n    dh: {theta: 0.0, alpha: 90.0, d: 110.0, a: 0.0}\n    min: -90.0\n    max: 90.0\n  - type: rotation\n    dh: {theta: 0.0, alpha: 0.0, d: 0.0, a: 120.0}\n    min: -90.0\n    max: 90.0\n";

const RIG: &str = "max_speed_rad_s = 2.0\n[bus]\nprotocol = \"feetech\"\nport = \"/dev/ttyUSB0\"\n[camera]\nframes_dir = \"frames\"\n[vision]\nintrinsics = \"camera.yaml\"\nboard = \"board.toml\"\npattern = \"pattern.toml\"\n[[joints]]\nid = 1\nmap = { zero_ticks = 2048.0, direction = \"forward\", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }\n";

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn dataset_csv_never_panics_and_reads_finite(e in edits()) {
        let bytes = mutate(&manus_dataset_csv(), &e);
        if let Ok(d) = armcal_kinematics::parse_dataset(&bytes, Path::new("d.csv"), Some(5)) {
            for m in &d.measurements {
                prop_assert!(m.q.iter().all(|v| v.is_finite()));
                prop_assert!(m.position.coords.iter().all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn plan_csv_never_panics_and_reads_finite(e in edits()) {
        let plan = armcal_pipeline::plan::poses_to_csv(&[vec![0.1, 0.2, 0.3], vec![0.0, -0.5, 1.0]]);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("plan.csv");
        std::fs::write(&p, mutate(&plan, &e)).unwrap();
        if let Ok(poses) = armcal_pipeline::plan::read_poses_csv(&p) {
            prop_assert!(poses.iter().flatten().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn model_toml_never_panics_and_reads_finite(e in edits()) {
        let t = model_to_toml(&builtin("manus").unwrap());
        if let Ok(m) = armcal_kinematics::model_from_toml(&text(&mutate(&t, &e)), Path::new("m.toml")) {
            model_is_finite(&m);
        }
    }

    #[test]
    fn manus_model_yaml_never_panics_and_reads_finite(e in edits()) {
        let t = text(&mutate(MANUS_MODEL, &e));
        if let Ok(m) = armcal_kinematics::manus_yaml::model_from_manus_yaml(&t, Path::new("m.yaml")) {
            model_is_finite(&m);
        }
    }

    #[test]
    fn urdf_never_panics_and_reads_finite(e in edits()) {
        let t = armcal_kinematics::model_to_urdf(&builtin("manus").unwrap()).unwrap();
        if let Ok(m) = armcal_kinematics::model_from_urdf(&text(&mutate(&t, &e)), None, Path::new("m.urdf")) {
            model_is_finite(&m);
        }
    }

    #[test]
    fn bench_toml_never_panics_and_reads_finite(e in edits()) {
        let t = armcal_sim::Bench::default().to_toml().unwrap();
        if let Ok(b) = armcal_sim::Bench::from_toml_str(&text(&mutate(&t, &e)), Path::new("bench.toml")) {
            prop_assert!(b.camera.validate().is_ok());
            prop_assert!(b.servos.max_speed_rad_s.is_finite());
            prop_assert!(b.camera_position().coords.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn camera_files_never_panic_and_read_finite(e in edits(), format in 0usize..3) {
        use armcal_vision::intrinsics::{IntrinsicsFormat, format_intrinsics, parse_intrinsics};
        let f = [IntrinsicsFormat::OpenCvYaml, IntrinsicsFormat::OpenCvXml, IntrinsicsFormat::RosCameraInfo][format];
        let t = format_intrinsics(&armcal_sim::Bench::default().camera, f);
        if let Ok(c) = parse_intrinsics(&text(&mutate(&t, &e)), None) {
            prop_assert!(c.validate().is_ok());
            prop_assert!([c.fx, c.fy, c.cx, c.cy].iter().chain(&c.dist).all(|v| v.is_finite()));
        }
    }

    #[test]
    fn board_and_pattern_never_panic(e in edits()) {
        let b = armcal_sim::Bench::default();
        let board = b.board.to_toml().unwrap();
        if let Ok(s) = armcal_vision::board::BoardSpec::from_toml_str(&text(&mutate(&board, &e)), Path::new("b.toml")) {
            prop_assert!(s.base_from_board.translation.vector.iter().all(|v| v.is_finite()));
            prop_assert!(s.base_from_board.rotation.coords.iter().all(|v| v.is_finite()));
        }
        let pattern = b.pattern.to_toml_string().unwrap();
        if let Ok(p) = armcal_vision::pattern::PatternSpec::from_toml_str(&text(&mutate(&pattern, &e)), Path::new("p.toml")) {
            prop_assert!(p.centres_mm.iter().flatten().all(|v| v.is_finite()));
            prop_assert!((0.0..=360.0).contains(&p.colour.hue_min_deg));
        }
    }

    #[test]
    fn manus_servo_yaml_never_panics_and_reads_finite(e in edits()) {
        let t = text(&mutate(SERVOS, &e));
        if let Ok(joints) = armcal_drivers::openservo::servo_table_from_manus_yaml(&t, Path::new("servos.yaml")) {
            for j in &joints {
                prop_assert!(j.map.zero_ticks.is_finite() && j.map.ticks_per_rad.is_finite());
            }
        }
    }

    #[test]
    fn rig_file_never_panics_and_reads_finite(e in edits()) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rig.toml");
        std::fs::write(&p, mutate(RIG, &e)).unwrap();
        if let Ok(r) = armcal_drivers::rig::RigFile::load(&p) {
            prop_assert!(r.max_speed_rad_s.is_finite() && r.max_speed_rad_s > 0.0);
            for j in &r.joints {
                prop_assert!(j.map.zero_ticks.is_finite() && j.map.ticks_per_rad.is_finite());
            }
        }
    }
}
