//! The `simulate` stage: simulated robots written as dataset folders.

use std::path::{Path, PathBuf};

use armcal_calib::{ErrorStats, evaluate};
use armcal_kinematics::{Kinematics, Model, dataset_to_csv, model_to_toml};
use armcal_sim::{SimConfig, SimulatedRobot, simulate_robot};

use crate::error::{PipelineError, io_err};

/// What was written for one robot.
#[derive(Debug, Clone)]
pub struct RobotFiles {
    /// The folder.
    pub dir: PathBuf,
    /// The simulated robot.
    pub robot: SimulatedRobot,
    /// The nominal model on its test set.
    pub uncalibrated: ErrorStats,
    /// The true model on its test set: the noise floor.
    pub noise_floor: ErrorStats,
}

/// Simulates `n_robots` robots and writes `<out>/robot<i>/{train,test,train_truth,test_truth}.csv`,
/// `truth.toml` (the true model) and `<out>/nominal.toml`.
pub fn simulate_to_dir(
    nominal: &Model,
    cfg: &SimConfig,
    n_robots: usize,
    out: &Path,
) -> Result<Vec<RobotFiles>, PipelineError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    // Every file is staged and renamed at the end: a failure leaves the earlier outputs as they were.
    let mut staged = crate::atomic::Staged::new();
    staged.add(&out.join("nominal.toml"), model_to_toml(nominal).as_bytes())?;
    let k_nom = Kinematics::new(nominal)?;
    let mut all = Vec::with_capacity(n_robots);
    for i in 0..n_robots {
        let robot = simulate_robot(nominal, cfg, i as u64)?;
        let dir = out.join(format!("robot{}", i + 1));
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        for (name, data) in [
            ("train.csv", &robot.train),
            ("test.csv", &robot.test),
            ("train_truth.csv", &robot.train_truth),
            ("test_truth.csv", &robot.test_truth),
        ] {
            staged.add(&dir.join(name), dataset_to_csv(data).as_bytes())?;
        }
        staged.add(
            &dir.join("truth.toml"),
            model_to_toml(&robot.truth).as_bytes(),
        )?;
        let uncalibrated = evaluate(&k_nom, &robot.test)?;
        let noise_floor = evaluate(&Kinematics::new(&robot.truth)?, &robot.test)?;
        all.push(RobotFiles {
            dir,
            robot,
            uncalibrated,
            noise_floor,
        });
    }
    staged.commit()?;
    Ok(all)
}
