//! Where LeRobot keeps a robot's calibration file, as its current source decides it
//! (huggingface/lerobot, read through the project's code search):
//! - `src/lerobot/utils/constants.py`: `HF_LEROBOT_CALIBRATION` = `$HF_LEROBOT_CALIBRATION`, else
//!   `$HF_LEROBOT_HOME/calibration`, else `<HF_HOME>/lerobot/calibration`, with `~` expanded; `HF_HOME`
//!   is huggingface_hub's: `$HF_HOME`, else `$XDG_CACHE_HOME/huggingface`, else `~/.cache/huggingface`;
//! - `src/lerobot/robots/robot.py` (`Robot.__init__`): `calibration_dir = HF_LEROBOT_CALIBRATION /
//!   "robots" / <the robot class's name>` (unless the config gives `calibration_dir`), and the file is
//!   `<calibration_dir>/<id>.json`, loaded with `draccus.load(dict[str, MotorCalibration], f)`;
//! - `src/lerobot/robots/so_follower/so_follower.py`: the SO-100 and SO-101 followers are one class,
//!   `SOFollower`, whose `name` is `"so_follower"` (the `--robot.type` names `so100_follower` and
//!   `so101_follower` are its config's registrations, not folder names; LeRobot releases before the
//!   2026 merge kept `robots/so101_follower/`).

use std::path::PathBuf;

use crate::DriverError;

/// The folder name of LeRobot's SO-100/SO-101 follower calibrations (`SOFollower.name`).
pub const SO_FOLLOWER: &str = "so_follower";

fn no_home() -> DriverError {
    DriverError::Unsupported {
        what: "LeRobot's calibration folder without HOME (set HF_LEROBOT_CALIBRATION)".into(),
    }
}

/// `~` and `~/…` expanded with `HOME` (Python's `Path.expanduser`).
fn expand_user(p: &str, env: &dyn Fn(&str) -> Option<String>) -> Result<PathBuf, DriverError> {
    if p == "~" {
        return env("HOME").map(PathBuf::from).ok_or_else(no_home);
    }
    match p.strip_prefix("~/") {
        Some(rest) => Ok(PathBuf::from(env("HOME").ok_or_else(no_home)?).join(rest)),
        None => Ok(PathBuf::from(p)),
    }
}

/// LeRobot's `HF_LEROBOT_CALIBRATION` for the environment `env` (a variable's value, or `None`; empty
/// values count as set, as in Python).
pub fn lerobot_calibration_root(
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<PathBuf, DriverError> {
    if let Some(c) = env("HF_LEROBOT_CALIBRATION") {
        return expand_user(&c, env);
    }
    let lerobot_home = match env("HF_LEROBOT_HOME") {
        Some(h) => expand_user(&h, env)?,
        None => {
            let hf_home = match (env("HF_HOME"), env("XDG_CACHE_HOME")) {
                (Some(h), _) => expand_user(&h, env)?,
                (None, Some(x)) => expand_user(&x, env)?.join("huggingface"),
                (None, None) => expand_user("~/.cache", env)?.join("huggingface"),
            };
            hf_home.join("lerobot")
        }
    };
    Ok(lerobot_home.join("calibration"))
}

/// The file LeRobot loads for robot `robot` (its class name, e.g. [`SO_FOLLOWER`]) with id `id`:
/// `<HF_LEROBOT_CALIBRATION>/robots/<robot>/<id>.json`. An id that would leave that folder (a path
/// separator, `..`, empty) is refused.
pub fn lerobot_calibration_path(
    env: &dyn Fn(&str) -> Option<String>,
    robot: &str,
    id: &str,
) -> Result<PathBuf, DriverError> {
    for (what, v) in [("robot", robot), ("id", id)] {
        if v.is_empty() || v == "." || v == ".." || v.contains(['/', '\\', '\0']) {
            return Err(DriverError::Unsupported {
                what: format!("LeRobot calibration {what} {v:?}: not a plain file name"),
            });
        }
    }
    Ok(lerobot_calibration_root(env)?
        .join("robots")
        .join(robot)
        .join(format!("{id}.json")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env_of(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let vars: Vec<(String, String)> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| vars.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone())
    }

    #[test]
    fn the_folder_follows_lerobots_variables_in_their_order() {
        let p = |vars: &[(&str, &str)]| {
            lerobot_calibration_path(&env_of(vars), SO_FOLLOWER, "arm1").unwrap()
        };
        let tail = "robots/so_follower/arm1.json";
        assert_eq!(
            p(&[("HOME", "/home/u")]),
            PathBuf::from("/home/u/.cache/huggingface/lerobot/calibration").join(tail)
        );
        assert_eq!(
            p(&[("HOME", "/home/u"), ("XDG_CACHE_HOME", "/c")]),
            PathBuf::from("/c/huggingface/lerobot/calibration").join(tail)
        );
        assert_eq!(
            p(&[
                ("HOME", "/home/u"),
                ("XDG_CACHE_HOME", "/c"),
                ("HF_HOME", "~/hf")
            ]),
            PathBuf::from("/home/u/hf/lerobot/calibration").join(tail)
        );
        assert_eq!(
            p(&[("HF_HOME", "/hf"), ("HF_LEROBOT_HOME", "/lr")]),
            PathBuf::from("/lr/calibration").join(tail)
        );
        assert_eq!(
            p(&[
                ("HF_LEROBOT_HOME", "/lr"),
                ("HF_LEROBOT_CALIBRATION", "/cal")
            ]),
            PathBuf::from("/cal").join(tail)
        );
        assert!(lerobot_calibration_path(&env_of(&[]), SO_FOLLOWER, "a").is_err());
        for bad in ["", "..", "a/b"] {
            assert!(
                lerobot_calibration_path(&env_of(&[("HOME", "/h")]), SO_FOLLOWER, bad).is_err()
            );
        }
    }
}
