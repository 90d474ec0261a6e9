//! `armcal export --format lerobot --lerobot-id` writes where LeRobot loads its calibration, keeps the
//! file it replaces, and `armcal rig from-lerobot` starts a rig from the result.

use std::path::Path;

/// `armcal args` with LeRobot's calibration folder at `calibration_root`; its standard output.
fn run(args: &[&str], calibration_root: &Path) -> String {
    super::ok_with_env(
        args,
        &[("HF_LEROBOT_CALIBRATION", calibration_root.as_os_str())],
    )
}

#[test]
fn lerobot_export_in_place_keeps_the_old_file_and_starts_a_rig() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    let root = dir.path().join("calib");
    let base = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../armcal-drivers/tests/fixtures/exports/so101_lerobot_calibration.json");
    let base_text = std::fs::read_to_string(&base).unwrap();
    run(
        &[
            "simulate",
            "--model",
            "so101",
            "--robots",
            "1",
            "--n",
            "200",
            "--out",
            &d("sim"),
        ],
        &root,
    );
    run(
        &[
            "calibrate",
            "--model",
            "so101",
            "--train",
            &d("sim/robot1/train.csv"),
            "--out",
            &d("cal"),
        ],
        &root,
    );
    // The arm's file as LeRobot left it, in LeRobot's folder for the id.
    let in_place = root.join("robots/so_follower/arm1.json");
    std::fs::create_dir_all(in_place.parent().unwrap()).unwrap();
    std::fs::write(&in_place, &base_text).unwrap();
    let text = run(
        &[
            "export",
            "--format",
            "lerobot",
            "--model",
            &d("cal/model.toml"),
            "--nominal",
            "so101",
            "--data",
            &d("sim/robot1/train.csv"),
            "--test",
            &d("sim/robot1/test.csv"),
            "--lerobot-id",
            "arm1",
        ],
        &root,
    );
    println!("{text}");
    assert!(text.contains("test error: nominal"), "{text}");
    assert!(text.contains(&in_place.display().to_string()), "{text}");
    let backup = in_place.with_file_name("arm1.json.bak");
    assert_eq!(std::fs::read_to_string(&backup).unwrap(), base_text);
    let new_text = std::fs::read_to_string(&in_place).unwrap();
    assert_ne!(new_text, base_text);
    // Without --lerobot-id it says where LeRobot would look.
    let text = run(
        &[
            "export",
            "--format",
            "lerobot",
            "--model",
            &d("cal/model.toml"),
            "--nominal",
            "so101",
            "--lerobot-base",
            &base.display().to_string(),
            "--out",
            &d("new.json"),
        ],
        &root,
    );
    let hint = root.join("robots/so_follower/<id>.json");
    assert!(text.contains(&hint.display().to_string()), "{text}");
    let text = run(
        &[
            "rig",
            "from-lerobot",
            &in_place.display().to_string(),
            "--out",
            &d("rig.toml"),
        ],
        &root,
    );
    assert!(
        text.contains("5 joints") && text.contains("gripper"),
        "{text}"
    );
    let rig = armcal_drivers::rig::RigFile::load(Path::new(&d("rig.toml"))).unwrap();
    assert_eq!(rig.joints.len(), 5);
}
