//! The hardware commands without hardware: `capture --rig real` and `grasp --rig real` drive an
//! emulated Feetech bus on a pseudo-terminal with replayed frames; `camera list`, `camera grab` and
//! `camera record` go through the webcam decoding of recorded streams.

use std::path::Path;

use super::{armcal, captured_sim_session, ok};

/// An emulated Feetech STS bus with one servo per value of `q_rad`, each at `2048 + 651.9·q` ticks.
fn parked_feetech_bus(q_rad: &[f64]) -> armcal_drivers::emulator::BusEmulator {
    use armcal_drivers::emulator::{BusEmulator, Protocol};
    use armcal_drivers::feetech::{Family, reg};
    let ids: Vec<u8> = (1..=q_rad.len() as u8).collect();
    let bus = BusEmulator::start(Protocol::Feetech(Family::Sts), &ids).unwrap();
    for (id, q) in ids.iter().zip(q_rad) {
        let ticks = (2048.0 + 651.9 * q).round() as u16;
        bus.set_registers(*id, reg::PRESENT_POSITION as usize, &ticks.to_le_bytes());
    }
    bus
}

/// `<dir>/rig.toml`: the bus at `port`, frames replayed from `<dir>/<frames>`, the vision files in
/// `<dir>/<vision>`, `joints` servos (ids 1..) on the STS tick scale, and `extra` tables.
fn write_rig(dir: &Path, port: &str, frames: &str, vision: &str, joints: u8, extra: &str) {
    let mut rig = format!(
        "max_speed_rad_s = 20.0\n[bus]\nprotocol = \"feetech\"\nport = \"{port}\"\n\n[camera]\nframes_dir = \"{frames}\"\n\n\
         [vision]\nintrinsics = \"{vision}/camera.yaml\"\nboard = \"{vision}/board.toml\"\npattern = \"{vision}/pattern.toml\"\n\n{extra}"
    );
    for id in 1..=joints {
        rig.push_str(&format!(
            "\n[[joints]]\nid = {id}\nmap = {{ zero_ticks = 2048.0, direction = \"forward\", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }}\n"
        ));
    }
    std::fs::write(dir.join("rig.toml"), rig).unwrap();
}

/// `capture --rig real` end to end without hardware: the real Feetech serial code talks to the
/// emulated bus on a pseudo-terminal, and the camera replays frames rendered by a simulated capture.
#[test]
fn real_rig_capture_drives_an_emulated_bus_and_measures_replayed_frames() {
    use armcal_drivers::feetech::reg;
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    let plan = captured_sim_session(dir.path(), "sim");
    let start_rad = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let bus = parked_feetech_bus(&start_rad);
    write_rig(dir.path(), bus.path(), "sim/frames", "sim", 5, "");
    let text = ok(&[
        "capture",
        "--rig",
        "real",
        "--rig-file",
        &d("rig.toml"),
        "--plan",
        &plan.display().to_string(),
        "--session",
        &d("real"),
    ]);
    assert!(text.contains("Completed"), "{text}");
    let log = std::fs::read_to_string(dir.path().join("real/session.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3, "{log}");
    assert!(bus.requests() > 10 && bus.bad_requests() == 0);
    // The arm ended at the plan's last pose: servo 2's goal holds its ticks.
    let goal = bus.registers(2, reg::GOAL_POSITION as usize, 2).unwrap();
    let goal = u16::from_le_bytes([goal[0], goal[1]]);
    let plan_text = std::fs::read_to_string(&plan).unwrap();
    let last_q2: f64 = plan_text
        .lines()
        .last()
        .and_then(|l| l.split(',').nth(1))
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        (f64::from(goal) - (2048.0 + 651.9 * last_q2)).abs() <= 1.0,
        "goal {goal}, plan's last q2 {last_q2}"
    );
    // The replayed frames are the simulated capture's renders: the real capture measures every pose
    // the simulated one did, and the bench sees all three poses well.
    let accepted = |log: &str| log.lines().filter(|l| l.contains("\"accepted\"")).count();
    let sim_log = std::fs::read_to_string(dir.path().join("sim/session.jsonl")).unwrap();
    assert_eq!(accepted(&sim_log), 3, "{sim_log}");
    assert_eq!(accepted(&log), 3, "{log}");
}

/// `grasp --rig real` without hardware: the loop drives the emulated Feetech bus (five joints and a
/// gripper servo) and judges with replayed frames of the cube rendered by `grasp --rig sim`.
#[test]
fn real_rig_grasp_loop_drives_joints_and_gripper_on_an_emulated_bus() {
    use armcal_drivers::feetech::reg;
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).display().to_string();
    ok(&["simulate", "--robots", "1", "--n", "50", "--out", &d("sim")]);
    ok(&[
        "grasp",
        "--calibrated",
        &d("sim/robot1/truth.toml"),
        "--truth",
        &d("sim/robot1/truth.toml"),
        "--attempts",
        "2",
        "--save-frames",
        &d("cube"),
    ]);
    // Parked as the simulated frames show it: turned away, upper arm up (servo 6 is the gripper).
    let bus = parked_feetech_bus(&[3.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0]);
    let gripper = "[gripper]\nid = 6\nopen_ticks = 2600\nclosed_ticks = 1900\n";
    write_rig(dir.path(), bus.path(), "cube", "cube", 5, gripper);
    let text = ok(&[
        "grasp",
        "--rig",
        "real",
        "--rig-file",
        &d("rig.toml"),
        "--calibrated",
        &d("sim/robot1/truth.toml"),
        "--attempts",
        "2",
        "--no-prompt",
    ]);
    assert!(text.contains("Table 2") && text.contains("/2"), "{text}");
    assert_eq!(text.matches("placement ").count(), 4, "{text}");
    assert!(bus.bad_requests() == 0 && bus.requests() > 20);
    // The gripper servo was opened last (the cube put back).
    let g = bus.registers(6, reg::GOAL_POSITION as usize, 2).unwrap();
    assert_eq!(u16::from_le_bytes([g[0], g[1]]), 2600, "{text}");
}

/// The recorded webcam streams of armcal-drivers' tests (raw MJPEG and YUYV frames as a webcam sends
/// them, with OpenCV's decoding beside them).
fn webcam_fixtures() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../armcal-drivers/tests/fixtures/webcam")
}

/// `armcal camera list` is in the default build and ends cleanly: on a machine without webcams (as
/// CI) it prints "no video devices (/dev/video*): plug in a webcam …" and exits 0; with webcams,
/// one line per node.
#[test]
fn camera_list_runs_in_the_default_build_and_exits_cleanly() {
    let out = ok(&["camera", "list"]);
    let has_nodes = std::fs::read_dir("/dev").unwrap().any(|e| {
        let name = e.unwrap().file_name();
        let name = name.to_string_lossy();
        name.strip_prefix("video")
            .is_some_and(|n| n.parse::<u32>().is_ok())
    });
    if has_nodes {
        assert!(out.lines().any(|l| l.starts_with("/dev/video")), "{out}");
    } else {
        assert!(out.starts_with("no video devices (/dev/video*)"), "{out}");
    }
}

/// Mean absolute difference of two RGB images' channel values.
fn mean_abs_difference(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let sum: u64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| u64::from(x.abs_diff(*y)))
        .sum();
    sum as f64 / a.as_raw().len() as f64
}

#[test]
fn camera_grab_and_record_go_through_the_webcam_decoding_of_a_recorded_stream() {
    let dir = tempfile::tempdir().unwrap();
    let fixtures = webcam_fixtures();
    // An MJPEG frame without Huffman tables, grabbed to a PNG: as OpenCV decodes it.
    let png = dir.path().join("grab.png");
    let stream = fixtures.join("mjpeg_no_dht");
    let out = ok(&[
        "camera",
        "grab",
        "--replay",
        stream.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(out.contains("160×120 mjpeg"), "{out}");
    let ours = image::open(&png).unwrap().into_rgb8();
    let opencv = image::open(stream.join("expected/frame000000.png"))
        .unwrap()
        .into_rgb8();
    let d = mean_abs_difference(&ours, &opencv);
    assert!(d < 1.0, "mean difference {d}");
    // Recording a YUYV stream keeps the raw frames and the format; the copy replays the same frames.
    let rec = dir.path().join("rec");
    let source = fixtures.join("yuyv_padded");
    let out = ok(&[
        "camera",
        "record",
        "--replay",
        source.to_str().unwrap(),
        "--frames",
        "2",
        "--out",
        rec.to_str().unwrap(),
    ]);
    assert!(out.contains("wrote 2 frames"), "{out}");
    for f in ["frame000000.raw", "frame000001.raw"] {
        assert_eq!(
            std::fs::read(rec.join(f)).unwrap(),
            std::fs::read(source.join(f)).unwrap()
        );
    }
    let toml = std::fs::read_to_string(rec.join("stream.toml")).unwrap();
    assert!(toml.contains("format = \"yuyv\"") && toml.contains("bytes_per_line = 336"));
    let png2 = dir.path().join("second.png");
    ok(&[
        "camera",
        "grab",
        "--replay",
        rec.to_str().unwrap(),
        "--skip",
        "1",
        "--out",
        png2.to_str().unwrap(),
    ]);
    let second = image::open(&png2).unwrap().into_rgb8();
    let opencv = image::open(source.join("expected/frame000001.png"))
        .unwrap()
        .into_rgb8();
    assert!(mean_abs_difference(&second, &opencv) < 0.1);
    // A second recording into the same folder is refused; a missing webcam is named.
    let again = armcal(&[
        "camera",
        "record",
        "--replay",
        source.to_str().unwrap(),
        "--out",
        rec.to_str().unwrap(),
    ]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("not empty"));
    let missing = dir.path().join("video9");
    let e = armcal(&[
        "camera",
        "grab",
        "--device",
        missing.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(!e.status.success());
    let msg = String::from_utf8_lossy(&e.stderr);
    assert!(
        msg.contains("video9") && msg.contains("no such device"),
        "{msg}"
    );
}
