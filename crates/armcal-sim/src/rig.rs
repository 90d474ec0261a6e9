//! A simulated arm on a simulated clock, implementing [`armcal_hw::Arm`]; and noisy measurements of
//! joint states by the true kinematics (the formula of [`crate::measure`], exposed for planners' tests).
//!
//! The rig knows nothing of kinematics: it is servos. Each `move_to` sets a new target; the servo reaches
//! the target plus a dead-band offset (uniform within ±`deadband_rad`), moving smoothly over
//! `settle_time` of *simulated* time. Time advances only through [`SimClock::advance`], which the
//! [`armcal_hw::Limited`] decorator calls through its sleeper (see [`SimRig::sleeper`]), so a capture
//! on the rig takes no real time. Encoders read the reached position rounded to `encoder_resolution_rad`.
//! A `move_to` fails now and then (`move_failure_probability`), like a servo bus that drops a packet.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use armcal_hw::{Arm, HwError};
use armcal_kinematics::{Dataset, Kinematics, Measurement};
use nalgebra::{Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::measure::{NoiseModel, camera_covariance};

/// Settings of the simulated rig.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RigConfig {
    /// Servo dead band: the reached value is uniform within ±this of the commanded one (rad).
    pub deadband_rad: f64,
    /// Simulated time a servo takes to reach a new target.
    pub settle_time: Duration,
    /// Encoder resolution of the joint read-back (rad).
    pub encoder_resolution_rad: f64,
    /// Probability that one `move_to` call fails with a device error.
    pub move_failure_probability: f64,
    /// Seed of the rig's randomness.
    pub seed: u64,
}

impl RigConfig {
    /// Default dead band: ±0.4°, the seed's hobby servo.
    pub const DEFAULT_DEADBAND_RAD: f64 = 0.4 * std::f64::consts::PI / 180.0;
    /// Default settling: 0.3 s, a hobby servo finishing a short step.
    pub const DEFAULT_SETTLE_TIME: Duration = Duration::from_millis(300);
    /// Default encoder: 4096 counts per turn, as STS/Dynamixel servos.
    pub const DEFAULT_ENCODER_RESOLUTION_RAD: f64 = std::f64::consts::TAU / 4096.0;
    /// Default failure rate per command: with ~50 speed-limited steps per pose, about 1 pose in 100.
    pub const DEFAULT_MOVE_FAILURE_PROBABILITY: f64 = 2e-4;
}

impl Default for RigConfig {
    fn default() -> Self {
        Self {
            deadband_rad: Self::DEFAULT_DEADBAND_RAD,
            settle_time: Self::DEFAULT_SETTLE_TIME,
            encoder_resolution_rad: Self::DEFAULT_ENCODER_RESOLUTION_RAD,
            move_failure_probability: Self::DEFAULT_MOVE_FAILURE_PROBABILITY,
            seed: 1,
        }
    }
}

/// A shared simulated clock (nanoseconds since the rig started).
#[derive(Debug, Clone, Default)]
pub struct SimClock(Arc<AtomicU64>);

impl SimClock {
    /// Advance by `d`.
    pub fn advance(&self, d: Duration) {
        let ns = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        self.0.fetch_add(ns, Ordering::SeqCst);
    }

    /// Simulated time since the start.
    pub fn now(&self) -> Duration {
        Duration::from_nanos(self.0.load(Ordering::SeqCst))
    }
}

#[derive(Debug, Clone)]
struct ServoState {
    /// Where the last motion started.
    from: Vec<f64>,
    /// Where the last motion ends (target plus dead-band offset).
    to: Vec<f64>,
    /// Simulated time at which the last motion started.
    started: Duration,
    torque_on: bool,
}

impl ServoState {
    fn position(&self, now: Duration, settle: Duration) -> Vec<f64> {
        let s = if settle.is_zero() {
            1.0
        } else {
            (now.saturating_sub(self.started).as_secs_f64() / settle.as_secs_f64()).clamp(0.0, 1.0)
        };
        // Smoothstep: starts and ends at rest.
        let w = s * s * (3.0 - 2.0 * s);
        self.from
            .iter()
            .zip(&self.to)
            .map(|(a, b)| a + (b - a) * w)
            .collect()
    }
}

/// Read access to the rig's true joint values, for a simulated camera (see [`SimRig::probe`]).
#[derive(Debug, Clone)]
pub struct RigProbe {
    state: Arc<Mutex<ServoState>>,
    clock: SimClock,
    settle: Duration,
}

fn lock(m: &Mutex<ServoState>) -> MutexGuard<'_, ServoState> {
    // A poisoned lock only means another thread panicked mid-update of plain numbers: keep going.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl RigProbe {
    /// The true (unrounded) joint values now.
    pub fn true_joints(&self) -> Vec<f64> {
        lock(&self.state).position(self.clock.now(), self.settle)
    }
}

/// The simulated arm.
#[derive(Debug)]
pub struct SimRig {
    cfg: RigConfig,
    state: Arc<Mutex<ServoState>>,
    clock: SimClock,
    rng: ChaCha8Rng,
    moves: usize,
}

impl SimRig {
    /// A rig resting at `q0`, motors on.
    pub fn new(q0: Vec<f64>, cfg: RigConfig) -> Self {
        let state = ServoState {
            from: q0.clone(),
            to: q0,
            started: Duration::ZERO,
            torque_on: true,
        };
        Self {
            cfg,
            state: Arc::new(Mutex::new(state)),
            clock: SimClock::default(),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            moves: 0,
        }
    }

    /// The rig's clock.
    pub fn clock(&self) -> SimClock {
        self.clock.clone()
    }

    /// A sleeper for [`armcal_hw::Limited::with_sleeper`] that advances the simulated clock instead of sleeping.
    pub fn sleeper(&self) -> impl FnMut(Duration) + Send + 'static {
        let clock = self.clock.clone();
        move |d| clock.advance(d)
    }

    /// A handle on the true joint values, for a simulated camera.
    pub fn probe(&self) -> RigProbe {
        RigProbe {
            state: Arc::clone(&self.state),
            clock: self.clock.clone(),
            settle: self.cfg.settle_time,
        }
    }

    /// Whether the motors are on.
    pub fn torque_on(&self) -> bool {
        lock(&self.state).torque_on
    }

    fn freeze(&mut self, torque_on: bool) {
        let now = self.clock.now();
        let mut s = lock(&self.state);
        let here = s.position(now, self.cfg.settle_time);
        s.from = here.clone();
        s.to = here;
        s.started = now;
        s.torque_on = torque_on;
    }
}

impl Arm for SimRig {
    fn n_joints(&self) -> usize {
        lock(&self.state).to.len()
    }

    fn move_to(&mut self, q: &[f64]) -> Result<(), HwError> {
        let n = self.n_joints();
        if q.len() != n {
            return Err(HwError::WrongJointCount {
                expected: n,
                got: q.len(),
            });
        }
        if let Some(joint) = q.iter().position(|v| !v.is_finite()) {
            return Err(HwError::NotFinite { joint });
        }
        let call = self.moves;
        self.moves += 1;
        let p = self.cfg.move_failure_probability.clamp(0.0, 1.0);
        if p > 0.0 && self.rng.random_bool(p) {
            return Err(HwError::Device {
                source: Box::new(std::io::Error::other(format!(
                    "simulated servo bus: no status packet for command {call}"
                ))),
            });
        }
        let band = self.cfg.deadband_rad;
        let to: Vec<f64> = q
            .iter()
            .map(|&v| {
                if band > 0.0 {
                    v + self.rng.random_range(-band..=band)
                } else {
                    v
                }
            })
            .collect();
        let now = self.clock.now();
        let mut s = lock(&self.state);
        let here = s.position(now, self.cfg.settle_time);
        s.from = here;
        s.to = to;
        s.started = now;
        s.torque_on = true;
        Ok(())
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, HwError> {
        let q = lock(&self.state).position(self.clock.now(), self.cfg.settle_time);
        let r = self.cfg.encoder_resolution_rad;
        Ok(if r > 0.0 {
            q.iter().map(|v| (v / r).round() * r).collect()
        } else {
            q
        })
    }

    fn relax(&mut self) -> Result<(), HwError> {
        self.freeze(false);
        Ok(())
    }

    fn hold(&mut self) -> Result<(), HwError> {
        self.freeze(true);
        Ok(())
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Camera noise at the true point `p`: `σ_along` along the view ray, `σ_across` across it.
pub fn camera_noise(p: &Point3<f64>, noise: &NoiseModel, rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let u = (p - Point3::from(noise.camera_position)).normalize();
    let t = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let a = u.cross(&t).normalize();
    let b = u.cross(&a);
    u * (noise.sigma_along_m * gauss(rng))
        + (a * gauss(rng) + b * gauss(rng)) * noise.sigma_across_m
}

/// Noisy measurements at the commanded `states` by the true kinematics, as [`crate::simulate_robot`] makes
/// them (dead band on the joints, anisotropic camera noise, covariance of both; no outliers).
/// Returns the noisy dataset and the noise-free truth at the commanded states.
pub fn measure_states(
    truth: &Kinematics,
    states: &[Vec<f64>],
    noise: &NoiseModel,
    rng: &mut ChaCha8Rng,
) -> Result<(Dataset, Dataset), SimError> {
    let mut noisy = Dataset::default();
    let mut clean = Dataset::default();
    let band = noise.joint_deadband_rad;
    // Variance of a uniform dead band, for the covariance written with each measurement.
    let deadband_var = band.powi(2) / 3.0;
    for q in states {
        clean
            .measurements
            .push(Measurement::position(q.clone(), truth.tool_position(q)?));
        let reached: Vec<f64> = q
            .iter()
            .map(|&v| {
                if band > 0.0 {
                    v + rng.random_range(-band..=band)
                } else {
                    v
                }
            })
            .collect();
        let jac = truth.jacobians(&reached)?;
        let p = Point3::from(jac.world_from_tool.translation.vector);
        let measured = p + camera_noise(&p, noise, rng);
        let jq = &jac.d_position_d_joints;
        let joint_cov = Matrix3::from_fn(|r, c| {
            (0..jq.ncols())
                .map(|j| jq[(r, j)] * jq[(c, j)])
                .sum::<f64>()
                * deadband_var
        });
        let mut m = Measurement::position(q.clone(), measured);
        m.covariance = Some(camera_covariance(&p, noise) + joint_cov);
        noisy.measurements.push(m);
    }
    Ok((noisy, clean))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn rig_settles_in_simulated_time_within_the_dead_band() {
        let cfg = RigConfig {
            move_failure_probability: 0.0,
            ..RigConfig::default()
        };
        let mut rig = SimRig::new(vec![0.0; 3], cfg);
        let mut sleep = rig.sleeper();
        rig.move_to(&[0.5, -0.2, 0.1]).unwrap();
        let mid = rig.read_joints().unwrap();
        assert!(mid.iter().all(|v| v.abs() < 1e-3), "not moved yet at t = 0");
        sleep(cfg.settle_time / 2);
        let half = rig.read_joints().unwrap();
        assert!(half[0] > 0.1 && half[0] < 0.4);
        sleep(cfg.settle_time);
        let end = rig.read_joints().unwrap();
        let truth = rig.probe().true_joints();
        for (e, t) in end.iter().zip([0.5, -0.2, 0.1]) {
            assert!((e - t).abs() <= cfg.deadband_rad + cfg.encoder_resolution_rad);
        }
        for (e, t) in end.iter().zip(&truth) {
            assert!((e - t).abs() <= cfg.encoder_resolution_rad / 2.0 + 1e-12);
        }
        rig.relax().unwrap();
        assert!(!rig.torque_on());
    }

    #[test]
    fn rig_fails_some_moves() {
        let cfg = RigConfig {
            move_failure_probability: 0.1,
            ..RigConfig::default()
        };
        let mut rig = SimRig::new(vec![0.0], cfg);
        let failures = (0..1000).filter(|_| rig.move_to(&[0.1]).is_err()).count();
        assert!((50..150).contains(&failures), "{failures} failures of 1000");
    }
}
