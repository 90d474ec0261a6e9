//! `docs/so101.md` run as a user runs it, and the shipped example rig files loaded and opened.
//!
//! The walkthrough: every command of the page's ```sh blocks, in order, in a folder of
//! its own, through `sh` (so `~`, `$ARMCAL` and `mkdir` mean what they mean to the user), with
//! `HOME` a fresh folder holding a LeRobot calibration where LeRobot keeps it.
//!
//! Where a user has hardware, the test has stand-ins, and it changes the commands only so:
//! - the servo bus is the in-process Feetech emulator on a pseudo-terminal: `/dev/ttyACM0` becomes
//!   its path, and before each command that moves the arm the emulated servos are put back at the
//!   SO-101's rest pose (where a user leaves the arm);
//! - the webcam: `camera grab --device /dev/video0` grabs from a recorded YUYV stream of rendered
//!   board views instead (`--replay <stream> --skip k`), once per view as the page says to repeat
//!   it, into `views/01.png`…; `capture --rig real` and `grasp --rig real` see frames that the
//!   simulated rig rendered for the same plan (or the same grasp run) with the same rig file: the
//!   test runs `capture --rig sim … --save-frames` (or `grasp --rig sim … --save-frames`) first and
//!   points the rig file's `[camera]` at those frames (`frames_dir`) in place of `device`, and
//!   takes the poses the simulated safety layer refused out of the plan (no frame exists for them);
//! - counts are smaller than the page's (`--max-poses 40` → 24, `--max-poses 20` → 6,
//!   `--attempts 10` → 2; `ARMCAL_WALKTHROUGH_FULL=1` keeps the page's), the rig's
//!   `max_speed_rad_s` is raised to 20 rad/s (the emulated servos arrive at once) and
//!   `grasp --rig real` gets `--no-prompt` (nobody places the cube).
//!
//! The test fails when any command fails, when the page's command list differs from [`EXPECTED`]
//! (a command added, removed or reordered without the test knowing), and when a result is not
//! what the page says a good one looks like.

mod views;

use std::path::{Path, PathBuf};
use std::process::Command;

use armcal_drivers::emulator::{BusEmulator, Protocol};
use armcal_drivers::feetech::{Family, reg};
use armcal_drivers::rig::RigFile;

/// The walkthrough's commands, in order, by how each begins. Change it with the page.
const EXPECTED: [&str; 18] = [
    "cp \"$ARMCAL/docs/boards/so101.toml\" board.toml",
    "armcal board --board board.toml",
    "cp \"$ARMCAL/docs/patterns/so101.toml\" pattern.toml",
    "armcal pattern --pattern pattern.toml",
    "armcal camera list",
    "mkdir -p views",
    "armcal camera grab --device /dev/video0",
    "armcal camera calibrate",
    "armcal rig from-lerobot ~/.cache/huggingface/lerobot/calibration/robots/so_follower/my_follower.json",
    "armcal plan --model so101 --rig-file rig.toml",
    "armcal capture --rig real",
    "armcal plan --model so101 --rig-file rig.toml",
    "armcal capture --rig real",
    "armcal calibrate",
    "armcal report calib",
    "armcal export --format lerobot",
    "armcal grasp --rig real",
    "armcal report calib",
];

/// The counts the test runs with instead of the page's (see the module docs). The training plan
/// must still pin down what the calibration fits: with every pose measured it estimates 23
/// parameters of the SO-101, and from 12 poses (36 coordinates) it made a model whose gripper
/// cannot come within 3° of pointing straight down anywhere, so the grasp check had no place to test.
const SMALLER: [(&str, &str); 3] = [
    ("--max-poses 40", "--max-poses 24"),
    ("--max-poses 20", "--max-poses 6"),
    ("--attempts 10", "--attempts 2"),
];

/// Set (to anything) to run the page's own counts.
const FULL_COUNTS: &str = "ARMCAL_WALKTHROUGH_FULL";
/// Camera calibration RMS the page calls good, pixels.
const GOOD_CAMERA_RMS_PX: f64 = 0.5;
/// Calibrated focal lengths and principal point within this of the rendering webcam's, pixels.
const INTRINSICS_TOLERANCE_PX: f64 = 2.0;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The commands of the ```sh blocks of a Markdown page: one per line (a trailing `\` continues it),
/// blank lines and `#` comments left out.
fn sh_commands(markdown: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut pending = String::new();
    for line in markdown.lines() {
        let t = line.trim();
        if !in_sh {
            in_sh = t == "```sh";
            continue;
        }
        if t.starts_with("```") {
            in_sh = false;
            continue;
        }
        if let Some(head) = t.strip_suffix('\\') {
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        pending.push_str(t);
        let cmd = std::mem::take(&mut pending).trim().to_string();
        if !cmd.is_empty() && !cmd.starts_with('#') {
            out.push(cmd);
        }
    }
    out
}

/// The folders of one run: the user's working folder, `HOME`, and the test's own stand-ins.
struct Run {
    work: PathBuf,
    home: PathBuf,
    stand_ins: PathBuf,
    bin_dir: PathBuf,
}

impl Run {
    /// Runs `cmd` through `sh` in the working folder; returns stdout, panics with both outputs on failure.
    fn sh(&self, cmd: &str) -> String {
        let path = format!(
            "{}:{}",
            self.bin_dir.display(),
            std::env::var("PATH").unwrap_or_default()
        );
        let out = Command::new("sh")
            .arg("-c")
            .arg(cmd)
            .current_dir(&self.work)
            .env("PATH", path)
            .env("HOME", &self.home)
            .env("ARMCAL", repo_root())
            .env_remove("HF_LEROBOT_CALIBRATION")
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        println!("$ {cmd}\n{stdout}");
        assert!(
            out.status.success(),
            "`{cmd}` failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        stdout
    }

    /// The rig file with its camera replaying `frames` and the test's top speed.
    fn replay_frames(&self, frames: &Path) {
        let path = self.work.join("rig.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut out = String::new();
        for line in text.lines() {
            let t = line.trim_start();
            if t.starts_with("device =") || t.starts_with("frames_dir =") {
                out.push_str(&format!("frames_dir = \"{}\"\n", frames.display()));
            } else if t.starts_with("max_speed_rad_s =") {
                out.push_str("max_speed_rad_s = 20.0\n");
            } else {
                out.push_str(line);
                out.push('\n');
            }
        }
        std::fs::write(&path, out).unwrap();
        RigFile::load(&path).unwrap();
    }
}

/// The value after `flag` in a command line.
fn arg_after<'a>(cmd: &'a str, flag: &str) -> &'a str {
    let words: Vec<&str> = cmd.split_whitespace().collect();
    let at = words.iter().position(|w| *w == flag);
    at.and_then(|k| words.get(k + 1))
        .copied()
        .expect("the command has the flag and a value after it")
}

/// Puts every joint servo of `rig` at the SO-101's rest pose (and the gripper open), as the rig
/// file maps ticks to angles.
fn park(bus: &BusEmulator, rig: &Path) {
    let rig = RigFile::load(rig).unwrap();
    for (j, q_deg) in rig.joints.iter().zip(armcal_sim::bench::SO101_HOME_DEG) {
        let m = &j.map;
        let ticks = m.zero_ticks + m.direction.sign() * q_deg.to_radians() * m.ticks_per_rad;
        let ticks = ticks.round() as u16;
        bus.set_registers(j.id, reg::PRESENT_POSITION as usize, &ticks.to_le_bytes());
    }
    if let Some(g) = rig.gripper {
        let ticks = g.open_ticks as u16;
        bus.set_registers(g.id, reg::PRESENT_POSITION as usize, &ticks.to_le_bytes());
    }
}

/// Takes the poses the simulated capture's safety layer refused out of `plan`: no frame was grabbed
/// for them, so the replayed frames line up with the real capture's poses only without them (the
/// simulated servos stop a little off their goals, so a move that grazes the table's margin there
/// can pass on the emulated bus, whose servos arrive exactly).
fn drop_refused_poses(plan: &Path, sim: &Path) {
    let log = std::fs::read_to_string(sim.join("session.jsonl")).unwrap();
    let refused: Vec<usize> = log
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|r| r["rejection"]["kind"] == "refused")
        .map(|r| r["index"].as_u64().unwrap() as usize)
        .collect();
    if refused.is_empty() {
        return;
    }
    let text = std::fs::read_to_string(plan).unwrap();
    let mut lines = text.lines();
    let mut kept = format!("{}\n", lines.next().unwrap());
    for (i, l) in lines.enumerate() {
        if !refused.contains(&i) {
            kept.push_str(l);
            kept.push('\n');
        }
    }
    std::fs::write(plan, kept).unwrap();
}

fn accepted(session: &Path) -> usize {
    std::fs::read_to_string(session.join("session.jsonl"))
        .unwrap()
        .lines()
        .filter(|l| l.contains("\"status\":\"accepted\""))
        .count()
}

/// The `x,y,z` columns of a measurements file.
fn tool_points(session: &Path) -> Vec<[f64; 3]> {
    let text = std::fs::read_to_string(session.join("measurements.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (x, y, z) = (col("x"), col("y"), col("z"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|s| s.parse().unwrap()).collect();
            [v[x], v[y], v[z]]
        })
        .collect()
}

#[test]
fn walkthrough_so101_commands_all_run_in_order() {
    let doc = std::fs::read_to_string(repo_root().join("docs/so101.md")).unwrap();
    let commands = sh_commands(&doc);
    let begins: Vec<String> = commands
        .iter()
        .zip(EXPECTED)
        .map(|(c, e)| {
            if c.starts_with(e) {
                e.to_string()
            } else {
                c.clone()
            }
        })
        .collect();
    assert_eq!(
        begins, EXPECTED,
        "docs/so101.md's commands changed: update EXPECTED and what the test does for them"
    );

    for (page, _) in SMALLER {
        assert!(
            commands.iter().any(|c| c.contains(page)),
            "docs/so101.md no longer has `{page}`: update SMALLER"
        );
    }

    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let run = Run {
        work: dir.join("my-arm"),
        home: dir.join("home"),
        stand_ins: dir.join("stand-ins"),
        bin_dir: Path::new(env!("CARGO_BIN_EXE_armcal"))
            .parent()
            .unwrap()
            .to_owned(),
    };
    for d in [&run.work, &run.home, &run.stand_ins] {
        std::fs::create_dir_all(d).unwrap();
    }
    // The arm's LeRobot calibration, where LeRobot keeps it.
    let lerobot = run
        .home
        .join(".cache/huggingface/lerobot/calibration/robots/so_follower/my_follower.json");
    std::fs::create_dir_all(lerobot.parent().unwrap()).unwrap();
    let original = repo_root()
        .join("crates/armcal-drivers/tests/fixtures/exports/so101_lerobot_calibration.json");
    std::fs::copy(&original, &lerobot).unwrap();
    let original = std::fs::read_to_string(original).unwrap();
    let bus = BusEmulator::start(Protocol::Feetech(Family::Sts), &[1, 2, 3, 4, 5, 6]).unwrap();
    let mut sim_sessions: Vec<PathBuf> = Vec::new();

    for cmd in &commands {
        let mut cmd = cmd.replace("/dev/ttyACM0", bus.path());
        if std::env::var_os(FULL_COUNTS).is_none() {
            for (page, test) in SMALLER {
                cmd = cmd.replace(page, test);
            }
        }
        let rig = run.work.join("rig.toml");
        if cmd.starts_with("armcal camera grab") {
            let stream = run.stand_ins.join("board-views");
            views::write_board_stream(&run.work.join("board.toml"), &stream);
            for k in 0..views::VIEWS {
                let one = cmd
                    .replace(
                        "--device /dev/video0",
                        &format!("--replay {} --skip {k}", stream.display()),
                    )
                    .replace("views/01.png", &format!("views/{:02}.png", k + 1));
                run.sh(&one);
            }
            continue;
        }
        if cmd.starts_with("armcal capture --rig real") {
            // The frames the webcam would see: the simulated rig with this rig file's bench and vision files.
            let session = arg_after(&cmd, "--session");
            let sim = run.stand_ins.join(format!("sim-{session}"));
            run.sh(&format!(
                "{} --save-frames",
                cmd.replace("--rig real", "--rig sim").replace(
                    &format!("--session {session}"),
                    &format!("--session {}", sim.display())
                )
            ));
            drop_refused_poses(&run.work.join(arg_after(&cmd, "--plan")), &sim);
            run.replay_frames(&sim.join("frames"));
            park(&bus, &rig);
            sim_sessions.push(sim);
        }
        if cmd.starts_with("armcal grasp --rig real") {
            let cube = run.stand_ins.join("cube");
            let truth = sim_sessions[0].join("truth.toml");
            run.sh(&format!(
                "{} --truth {} --save-frames {}",
                cmd.replace("--rig real", "--rig sim")
                    .replace(&format!("--out {}", arg_after(&cmd, "--out")), ""),
                truth.display(),
                cube.display()
            ));
            run.replay_frames(&cube);
            park(&bus, &rig);
            cmd.push_str(" --no-prompt");
        }
        let out = run.sh(&cmd);
        check(&run, &cmd, &out, &sim_sessions, &original, &lerobot);
    }
    assert!(bus.requests() > 100 && bus.bad_requests() == 0);
}

/// What the page says a good result of `cmd` looks like, on the stand-ins.
fn check(run: &Run, cmd: &str, out: &str, sims: &[PathBuf], original: &str, lerobot: &Path) {
    let w = |p: &str| run.work.join(p);
    if cmd.starts_with("armcal camera calibrate") {
        // "…; RMS 0.123 px over 15 of 15 views"
        let tail = out.split("; RMS ").nth(1).unwrap();
        let rms: f64 = tail.split_whitespace().next().unwrap().parse().unwrap();
        assert!(rms < GOOD_CAMERA_RMS_PX, "{out}");
        assert!(
            tail.contains(&format!("over {0} of {0} views", views::VIEWS)),
            "{out}"
        );
        // "fx 658.00 fy 661.14 cx 315.60 cy 227.62 dist …": the rendering webcam's, within 2 px.
        let line = out.lines().find(|l| l.starts_with("fx ")).unwrap();
        let w: Vec<&str> = line.split_whitespace().collect();
        let truth = views::webcam();
        for (k, t) in [truth.fx, truth.fy, truth.cx, truth.cy].iter().enumerate() {
            let v: f64 = w[2 * k + 1].parse().unwrap();
            assert!((v - t).abs() < INTRINSICS_TOLERANCE_PX, "{line}");
        }
    } else if cmd.starts_with("armcal capture --rig real") {
        // The real capture measures every pose the simulated one did, from the same frames.
        let session = w(arg_after(cmd, "--session"));
        let sim = sims.last().unwrap();
        assert!(accepted(sim) >= 4, "{out}");
        assert_eq!(accepted(&session), accepted(sim), "{out}");
        let (real, simulated) = (tool_points(&session), tool_points(sim));
        assert_eq!(real.len(), simulated.len());
        for (a, b) in real.iter().zip(&simulated) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-6, "{a:?} vs {b:?}");
            }
        }
    } else if cmd.starts_with("armcal calibrate") {
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(w("calib/report.json")).unwrap())
                .unwrap();
        let rms = |set: &str, when: &str| report[set][when]["rms_mm"].as_f64().unwrap();
        assert!(rms("test", "after") < 0.5 * rms("test", "before"), "{out}");
        assert!(out.contains("Table 1"), "{out}");
    } else if cmd.starts_with("armcal report") {
        assert!(w("calib/report.html").is_file(), "{out}");
    } else if cmd.starts_with("armcal export --format lerobot") {
        let new = std::fs::read_to_string(lerobot).unwrap();
        assert_ne!(new, original, "{out}");
        let bak = lerobot.with_file_name("my_follower.json.bak");
        assert_eq!(std::fs::read_to_string(bak).unwrap(), original);
    } else if cmd.starts_with("armcal grasp --rig real") {
        // Table 2's row: "1   0/2   1/2   …": the calibrated model grasps at least as often.
        let table = out.split("Table 2").nth(1).unwrap();
        let row: Vec<&str> = table.lines().nth(2).unwrap().split_whitespace().collect();
        let grasped = |cell: &str| -> u32 { cell.split('/').next().unwrap().parse().unwrap() };
        assert!(grasped(row[2]) >= grasped(row[1]), "{out}");
        assert!(w("calib/grasp.json").is_file(), "{out}");
    }
}

/// Every shipped example rig file loads with the real loader.
#[test]
fn shipped_example_rig_files_load() {
    let dir = repo_root().join("docs/rigs");
    let mut loaded = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let rig = RigFile::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            loaded.push((
                path.file_name().unwrap().to_string_lossy().into_owned(),
                rig,
            ));
        }
    }
    loaded.sort_by(|a, b| a.0.cmp(&b.0));
    let names: Vec<&str> = loaded.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "dynamixel.toml",
            "manus-openservo.toml",
            "so101-feetech.toml"
        ]
    );
    let joints: Vec<usize> = loaded.iter().map(|(_, r)| r.joints.len()).collect();
    // OpenManipulator-X: 4 joints; Manus and SO-101: 5 (the built-in models' joint counts).
    assert_eq!(joints, [4, 5, 5]);
    // The serial ones open on an emulated bus of their protocol with the real drivers and read
    // each joint at its zero where the servos stand at their zero ticks.
    for (name, protocol) in [
        ("dynamixel.toml", Protocol::Dynamixel),
        ("so101-feetech.toml", Protocol::Feetech(Family::Sts)),
    ] {
        let mut rig = loaded.iter().find(|(n, _)| n == name).unwrap().1.clone();
        let mut ids: Vec<u8> = rig.joints.iter().map(|j| j.id).collect();
        ids.extend(rig.gripper.map(|g| g.id));
        let bus = BusEmulator::start(protocol, &ids).unwrap();
        let present = match protocol {
            Protocol::Dynamixel => {
                usize::from(armcal_drivers::dynamixel::XM430.present_position.addr)
            }
            Protocol::Feetech(_) => reg::PRESENT_POSITION as usize,
        };
        for j in &rig.joints {
            let zero = (j.map.zero_ticks.round() as u32).to_le_bytes();
            let width = if matches!(protocol, Protocol::Dynamixel) {
                4
            } else {
                2
            };
            bus.set_registers(j.id, present, &zero[..width]);
        }
        rig.bus.port = bus.path().to_owned();
        let mut arm = rig.open_arm().unwrap_or_else(|e| panic!("{name}: {e}"));
        let q = arm.read_joints().unwrap();
        assert_eq!(q.len(), rig.joints.len(), "{name}");
        assert!(q.iter().all(|v| v.abs() < 1e-3), "{name}: {q:?}");
        assert_eq!(bus.bad_requests(), 0, "{name}");
    }
}
