//! The bad-input corpus: several hundred generated bad inputs over every `armcal` command (mutated
//! CSV, TOML, YAML, URDF/XML and image files, absurd option values), each run through the built
//! binary under a memory limit and a timeout, with sentinel files in its output folder.
//!
//! A case passes when the command exits non-zero without a panic, a signal or a hang, its error
//! names what the case expects (the option, or the file and its field), and every file that was in
//! its output folder before is byte for byte unchanged. The summary table counts crashes, hangs,
//! accepted invalid inputs, unclear errors and clobbered outputs.
//!
//! Test helpers: a failed setup step panics with its reason.
//!
//! `ARMCAL_BADINPUTS_FILTER=<text>[,<text>…]` runs only the cases whose name contains one of the texts.

#![allow(clippy::unwrap_used, clippy::panic)]

mod camera;
mod devices;
mod files;
mod mutate;
mod options;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Longest a bad input may take before it counts as a hang (debug build, loaded machine).
const TIMEOUT: Duration = Duration::from_secs(60);
/// Address-space limit of each run, KiB: a multi-gigabyte allocation fails instead of swapping.
const MEMORY_LIMIT_KIB: u64 = 4 * 1024 * 1024;
/// Files put into every case's output folder `o/` before the run; none may change.
const SENTINELS: &[&str] = &[
    "model.toml",
    "report.json",
    "residuals.json",
    "plan.csv",
    "plan.json",
    "pred.csv",
    "export.out",
    "board.svg",
    "board.toml",
    "pattern.scad",
    "pattern.toml",
    "cam.yaml",
    "detections.jsonl",
    "grasp.json",
    "sim/nominal.toml",
    "sim/robot1/train.csv",
    "sim/robot1/truth.toml",
];

/// What a case expects of the command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Expect {
    /// A non-zero exit with an error naming every `mentions` entry; outputs untouched.
    Fail,
    /// Standard output closed by the reader (`| head -1`): no panic, no signal but SIGPIPE.
    ClosedStdout,
}

/// One bad input.
#[derive(Clone, Debug)]
pub struct Case {
    /// Unique name (the family, the field, the value).
    pub name: String,
    /// Arguments; `{C}` is the case's folder, `{B}` the folder of the valid base files.
    pub args: Vec<String>,
    /// Files to write into the case's folder first (relative path, bytes).
    pub files: Vec<(String, Vec<u8>)>,
    /// Folders to make in the case's folder first (an empty image folder, an output that is a folder).
    pub dirs: Vec<String>,
    /// Texts the error must contain (case-insensitive; `a|b` is either).
    pub mentions: Vec<String>,
    /// What is expected.
    pub expect: Expect,
}

impl Case {
    /// A case that must fail naming `mentions`.
    pub fn fail(name: impl Into<String>, args: &[&str], mentions: &[&str]) -> Self {
        Self {
            name: name.into(),
            args: args.iter().map(|s| s.to_string()).collect(),
            files: Vec::new(),
            dirs: Vec::new(),
            mentions: mentions.iter().map(|s| s.to_string()).collect(),
            expect: Expect::Fail,
        }
    }

    /// Adds a file to write before the run.
    pub fn file(mut self, rel: &str, bytes: impl Into<Vec<u8>>) -> Self {
        self.files.push((rel.to_string(), bytes.into()));
        self
    }

    /// Adds a folder to make before the run.
    pub fn dir(mut self, rel: &str) -> Self {
        self.dirs.push(rel.to_string());
        self
    }
}

/// The outcome of one case.
#[derive(Debug, Default, Clone)]
struct Outcome {
    crash: bool,
    hang: bool,
    accepted: bool,
    unclear: bool,
    clobber: bool,
    detail: String,
}

/// The valid inputs every mutation starts from (made once by the binary itself).
pub struct Base {
    /// The folder holding them.
    pub dir: PathBuf,
}

impl Base {
    /// Text of a base file (relative to the base folder).
    pub fn text(&self, rel: &str) -> String {
        std::fs::read_to_string(self.dir.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
    }

    /// Bytes of the first saved frame.
    pub fn first_frame(&self) -> Vec<u8> {
        let mut frames: Vec<PathBuf> = std::fs::read_dir(self.dir.join("s/frames"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        frames.sort();
        std::fs::read(&frames[0]).unwrap()
    }
}

fn run_ok(bin: &Path, args: &[String]) {
    let out = Command::new(bin).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "base fixture: armcal {args:?}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Makes the valid base files: a simulated robot's datasets and models, a plan, a simulated
/// capture's saved frames with the camera, board, pattern and bench files, a calibrated model, a URDF.
pub fn make_base(bin: &Path, dir: &Path) -> Base {
    let d = |p: &str| dir.join(p).display().to_string();
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    run_ok(
        bin,
        &s(&["simulate", "--robots", "1", "--n", "40", "--out", &d("sim")]),
    );
    run_ok(
        bin,
        &s(&[
            "plan",
            "--max-poses",
            "3",
            "--no-early-stop",
            "--candidates",
            "300",
            "--out",
            &d("p"),
        ]),
    );
    run_ok(
        bin,
        &s(&[
            "capture",
            "--plan",
            &d("p/plan.csv"),
            "--session",
            &d("s"),
            "--save-frames",
        ]),
    );
    run_ok(
        bin,
        &s(&[
            "calibrate",
            "--model",
            "manus",
            "--train",
            &d("sim/robot1/train.csv"),
            "--out",
            &d("cal"),
        ]),
    );
    run_ok(
        bin,
        &s(&[
            "export",
            "--model",
            &d("sim/nominal.toml"),
            "--format",
            "urdf",
            "--out",
            &d("manus.urdf"),
        ]),
    );
    Base {
        dir: dir.to_path_buf(),
    }
}

/// Every case of the corpus.
pub fn corpus(base: &Base) -> Vec<Case> {
    let mut cases = files::cases(base);
    cases.extend(options::cases(base));
    let filter = std::env::var("ARMCAL_BADINPUTS_FILTER").unwrap_or_default();
    cases.retain(|c| filter.split(',').any(|f| c.name.contains(f)));
    cases
}

fn snapshot(dir: &Path) -> Vec<(PathBuf, Option<Vec<u8>>)> {
    SENTINELS
        .iter()
        .map(|s| {
            let p = dir.join(s);
            let bytes = std::fs::read(&p).ok();
            (p, bytes)
        })
        .collect()
}

fn subst(s: &str, c: &Path, base: &Path) -> String {
    s.replace("{C}", &c.display().to_string())
        .replace("{B}", &base.display().to_string())
}

fn prepare(case: &Case, root: &Path, base: &Path) -> PathBuf {
    let c = root.to_path_buf();
    std::fs::create_dir_all(c.join("o")).unwrap();
    for s in SENTINELS {
        let p = c.join("o").join(s);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, format!("sentinel {s}\n")).unwrap();
    }
    for d in &case.dirs {
        // An output that is a folder where a sentinel file was: nothing can be written there.
        std::fs::remove_file(c.join(d)).ok();
        std::fs::create_dir_all(c.join(d)).unwrap();
        std::fs::write(c.join(d).join("keep"), "sentinel folder\n").unwrap();
    }
    for (rel, bytes) in &case.files {
        let p = c.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        match std::str::from_utf8(bytes) {
            Ok(t) => std::fs::write(&p, subst(t, &c, base)).unwrap(),
            Err(_) => std::fs::write(&p, bytes).unwrap(),
        }
    }
    c
}

fn run_case(bin: &Path, base: &Path, case: &Case, root: &Path) -> Outcome {
    use std::os::unix::process::ExitStatusExt;
    let c = prepare(case, root, base);
    let before = snapshot(&c.join("o"));
    let args: Vec<String> = case.args.iter().map(|a| subst(a, &c, base)).collect();
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg(format!(
            "ulimit -v {MEMORY_LIMIT_KIB} && exec \"$0\" \"$@\""
        ))
        .arg(bin)
        .args(&args)
        .current_dir(&c)
        .stdin(Stdio::null())
        .stderr(Stdio::piped());
    cmd.stdout(if case.expect == Expect::ClosedStdout {
        Stdio::piped()
    } else {
        Stdio::null()
    });
    let mut child = cmd.spawn().unwrap();
    // The reader goes away at once, as `| head -0` would.
    drop(child.stdout.take());
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = Vec::new();
        std::io::Read::read_to_end(&mut stderr, &mut s).ok();
        s
    });
    let t0 = Instant::now();
    let mut o = Outcome::default();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break Some(st);
        }
        if t0.elapsed() > TIMEOUT {
            child.kill().ok();
            child.wait().ok();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = String::from_utf8_lossy(&reader.join().unwrap_or_default()).into_owned();
    let first = err.lines().take(3).collect::<Vec<_>>().join(" | ");
    match status {
        None => {
            o.hang = true;
            o.detail = format!("timeout after {TIMEOUT:?}");
        }
        Some(st) => {
            let panicked = st.code() == Some(101)
                || err.contains("panicked")
                || err.contains("memory allocation of");
            let signal = st.signal().filter(|&s| {
                !(case.expect == Expect::ClosedStdout && s == 13) // SIGPIPE is the usual end there
            });
            if panicked || signal.is_some() {
                o.crash = true;
                o.detail = format!("status {st:?}: {first}");
            } else if case.expect == Expect::Fail {
                if st.success() {
                    o.accepted = true;
                    o.detail = "exit 0".into();
                } else {
                    let low = err.to_lowercase();
                    let missing: Vec<&String> = case
                        .mentions
                        .iter()
                        .filter(|m| !m.split('|').any(|alt| low.contains(&alt.to_lowercase())))
                        .collect();
                    if !missing.is_empty() {
                        o.unclear = true;
                        o.detail = format!("no {missing:?} in: {first}");
                    }
                }
            }
        }
    }
    if case.expect == Expect::Fail {
        let after = snapshot(&c.join("o"));
        let changed: Vec<String> = before
            .iter()
            .zip(&after)
            .filter(|(a, b)| a.1 != b.1)
            .map(|(a, _)| a.0.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        if !changed.is_empty() {
            o.clobber = true;
            o.detail = format!("{} changed {changed:?}", o.detail);
        }
    }
    o
}

/// Runs every case (two at a time) and returns the summary table and the number of failures.
pub fn run_all(bin: &Path, base: &Base, cases: &[Case], work: &Path) -> (String, usize) {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Outcome)>> = Mutex::new(Vec::new());
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(case) = cases.get(i) else { break };
                    let o = run_case(bin, &base.dir, case, &work.join(format!("case{i}")));
                    std::fs::remove_dir_all(work.join(format!("case{i}"))).ok();
                    results.lock().unwrap().push((i, o));
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|r| r.0);
    let mut table = String::new();
    let cats: [(&str, fn(&Outcome) -> bool); 5] = [
        ("crashes", |o| o.crash),
        ("hangs", |o| o.hang),
        ("accepted-invalid", |o| o.accepted),
        ("unclear errors", |o| o.unclear),
        ("clobbers", |o| o.clobber),
    ];
    let mut bad = 0;
    for (_, o) in &results {
        if o.crash || o.hang || o.accepted || o.unclear || o.clobber {
            bad += 1;
        }
    }
    table.push_str(&format!(
        "bad-input corpus: {} cases in {:.1} s, {} failing\n",
        results.len(),
        t0.elapsed().as_secs_f64(),
        bad
    ));
    for (label, pick) in cats {
        let hits: Vec<&(usize, Outcome)> = results.iter().filter(|(_, o)| pick(o)).collect();
        table.push_str(&format!("{label:>18}: {}\n", hits.len()));
        for (i, o) in hits {
            table.push_str(&format!("      {}: {}\n", cases[*i].name, o.detail));
        }
    }
    (table, bad)
}
