//! The current SO-101 URDF read unmodified as a model, its tip chosen with `--tip`.

use std::path::Path;

use crate::{armcal, ok};

#[test]
fn the_current_so101_urdf_imports_unmodified_with_tip() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/so101/so101_new_calib.urdf")
        .display()
        .to_string();
    std::fs::write(
        d("q.csv"),
        "q1,q2,q3,q4,q5\n0,0,0,0,0\n0.3,-0.5,0.7,0.2,-1.0\n-1.2,0.4,-0.3,1.1,2.0\n",
    )
    .unwrap();
    // Two leaves: without --tip the error says which option chooses one.
    let out = armcal(&[
        "predict",
        "--model",
        &urdf,
        "--joints",
        &d("q.csv"),
        "--out",
        &d("u.csv"),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--tip") && err.contains("gripper_frame_link"),
        "{err}"
    );
    ok(&[
        "predict",
        "--model",
        &urdf,
        "--tip",
        "gripper_frame_link",
        "--joints",
        &d("q.csv"),
        "--out",
        &d("u.csv"),
    ]);
    ok(&[
        "predict",
        "--model",
        "so101",
        "--joints",
        &d("q.csv"),
        "--out",
        &d("b.csv"),
    ]);
    // Joints and tool positions (the URDF's tip is a frame, so its predictions add an orientation).
    let read = |p: &str| -> Vec<f64> {
        let text = std::fs::read_to_string(d(p)).unwrap();
        let header = text.lines().next().unwrap();
        let n = header.split(',').position(|h| h == "z").unwrap() + 1;
        text.lines()
            .skip(1)
            .flat_map(|l| {
                l.split(',')
                    .take(n)
                    .map(|v| v.trim().parse::<f64>().unwrap())
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let (u, b) = (read("u.csv"), read("b.csv"));
    assert_eq!(u.len(), b.len());
    let worst = u
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "URDF vs built-in so101: {worst} m");
}
