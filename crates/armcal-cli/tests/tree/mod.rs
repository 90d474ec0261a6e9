//! `armcal calibrate` on a kinematic tree: the two-arm torso of `torso.toml`, each joint state measuring
//! both hands (a `tool` column), read from files as a user gives them.

use std::path::Path;

use armcal_kinematics::{Dataset, JointSampler, Kinematics, Measurement, Model, load_model_file};
use armcal_sim::{Tolerances, perturb};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{armcal, ok};

/// The calibrated test error may exceed the noise floor by this fraction (issue 13's acceptance).
const FLOOR_FRACTION: f64 = 0.10;
/// Measurement noise per axis, metres.
const NOISE_M: f64 = 0.5e-3;

fn torso() -> Model {
    load_model_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tree/torso.toml")).unwrap()
}

/// Both hands at `states` random joint states of `truth`, with noise.
fn measure(truth: &Model, states: usize, rng: &mut ChaCha8Rng) -> Dataset {
    let k = Kinematics::new(truth).unwrap();
    let sampler = JointSampler::new(truth);
    let mut d = Dataset::default();
    for _ in 0..states {
        let q = sampler.sample(rng);
        for tool in 0..k.n_tools() {
            let p = k.tool_position_of(&q, None, tool).unwrap();
            let n = Vector3::from_fn(|_, _| {
                // Box–Muller
                let u: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
                let v: f64 = rng.random();
                NOISE_M * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            });
            let mut m = Measurement::position(q.clone(), p + n);
            m.tool = tool;
            d.measurements.push(m);
        }
    }
    d
}

#[test]
fn calibrate_fits_both_arms_of_a_torso_from_a_tool_column() {
    let nominal = torso();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let truth = perturb(&nominal, &Tolerances::default(), &mut rng).unwrap();
    let (train, test) = (
        measure(&truth, 200, &mut rng),
        measure(&truth, 100, &mut rng),
    );
    let dir = tempfile::tempdir().unwrap();
    let p = |f: &str| dir.path().join(f).to_string_lossy().into_owned();
    std::fs::write(p("train.csv"), armcal_kinematics::dataset_to_csv(&train)).unwrap();
    std::fs::write(p("test.csv"), armcal_kinematics::dataset_to_csv(&test)).unwrap();
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tree/torso.toml");
    let model = model.to_string_lossy();
    let args = ["calibrate", "--model", &model, "--train", &p("train.csv")];
    let out = ok(&[&args[..], &["--test", &p("test.csv"), "--out", &p("cal")]].concat());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("cal/report.json")).unwrap()).unwrap();
    let mean = |when: &str| report["test"][when]["mean_mm"].as_f64().unwrap();
    let floor = armcal_calib::evaluate(&Kinematics::new(&truth).unwrap(), &test)
        .unwrap()
        .mean_mm;
    println!(
        "torso through the CLI: test {:.2} → {:.3} mm, floor {floor:.3} mm",
        mean("before"),
        mean("after")
    );
    assert!(mean("before") > 10.0 * floor, "{out}");
    assert!(mean("after") <= floor * (1.0 + FLOOR_FRACTION), "{out}");

    // A row naming a tool the torso does not have is refused by its number.
    let text = armcal_kinematics::dataset_to_csv(&train);
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    assert!(lines[0].ends_with(",tool"), "{}", lines[0]);
    // line 3: the second measurement; its last field is the tool
    let cut = lines[2].rfind(',').unwrap();
    lines[2].replace_range(cut + 1.., "7");
    std::fs::write(p("bad.csv"), lines.join("\n") + "\n").unwrap();
    let out = armcal(&[&args[..3], &["--train", &p("bad.csv"), "--out", &p("bad")]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("measurement 2 (line 3") && err.contains("tool 7"),
        "{err}"
    );
}
