//! The simulated servos on a simulated clock, implementing [`armcal_hw::Arm`].
//!
//! The rig knows nothing of kinematics: it is servos ([`ServoModel`], from the bench). Each `move_to` sets a new target; the servo reaches
//! the target plus a dead-band offset (uniform within ±`deadband_rad`), moving smoothly over
//! `settle_time` of *simulated* time. Time advances only through [`SimClock::advance`], which the
//! [`armcal_hw::Limited`] decorator calls through its sleeper (see [`SimRig::sleeper`]), so a capture
//! on the rig takes no real time. Encoders read the reached position rounded to `encoder_resolution_rad`.
//! A `move_to` fails now and then (`move_failure_probability`), like a servo bus that drops a packet.
//! The rig follows the direction from which each joint approached its last target (from the commanded
//! targets, as a capture does), for the true arm's backlash ([`RigProbe::approach_dirs`]).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use armcal_hw::{Arm, HwError};
use armcal_kinematics::ApproachTracker;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bench::ServoModel;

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
    /// The approach direction of each joint to its last commanded target.
    approach: ApproachTracker,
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

    /// Whether the motors are on.
    pub fn torque_on(&self) -> bool {
        lock(&self.state).torque_on
    }

    /// The direction from which each joint approached its last commanded target (+1, −1, or 0 before
    /// its first move).
    pub fn approach_dirs(&self) -> Vec<f64> {
        lock(&self.state).approach.dirs().to_vec()
    }

    /// The rig's clock.
    pub fn clock(&self) -> &SimClock {
        &self.clock
    }
}

/// The simulated servos.
#[derive(Debug)]
pub struct SimRig {
    cfg: ServoModel,
    state: Arc<Mutex<ServoState>>,
    clock: SimClock,
    rng: ChaCha8Rng,
    moves: usize,
}

impl SimRig {
    /// Servos resting at `q0`, motors on; `seed` drives the dead band and the failed commands.
    pub fn new(q0: Vec<f64>, cfg: ServoModel, seed: u64) -> Self {
        let state = ServoState {
            approach: ApproachTracker::new(Some(q0.clone())),
            from: q0.clone(),
            to: q0,
            started: Duration::ZERO,
            torque_on: true,
        };
        Self {
            cfg,
            state: Arc::new(Mutex::new(state)),
            clock: SimClock::default(),
            rng: ChaCha8Rng::seed_from_u64(seed),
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

    /// Where the servos end up for the command `q`: within the dead band of it. (Servo effects such as
    /// backlash or a scale error belong here.)
    fn reached(&mut self, q: &[f64]) -> Vec<f64> {
        let band = self.cfg.deadband_rad;
        q.iter()
            .map(|&v| {
                if band > 0.0 {
                    v + self.rng.random_range(-band..=band)
                } else {
                    v
                }
            })
            .collect()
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
        let to = self.reached(q);
        let now = self.clock.now();
        let mut s = lock(&self.state);
        let here = s.position(now, self.cfg.settle_time);
        s.from = here;
        s.to = to;
        s.started = now;
        s.torque_on = true;
        s.approach.move_to(q);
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn rig_settles_in_simulated_time_within_the_dead_band() {
        let cfg = ServoModel {
            move_failure_probability: 0.0,
            ..ServoModel::default()
        };
        let mut rig = SimRig::new(vec![0.0; 3], cfg, 1);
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
        let cfg = ServoModel {
            move_failure_probability: 0.1,
            ..ServoModel::default()
        };
        let mut rig = SimRig::new(vec![0.0], cfg, 1);
        let failures = (0..1000).filter(|_| rig.move_to(&[0.1]).is_err()).count();
        assert!((50..150).contains(&failures), "{failures} failures of 1000");
    }
}
