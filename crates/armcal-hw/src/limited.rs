//! The safety decorator: every command to an arm goes through [`Limited`].

use std::time::Duration;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::arm::poll_until_settled;
use crate::{Arm, BodyModel, HwError, JointLimits, StopFlag};

/// Longest move, in steps, before a plan is refused: at 20 ms a step this is over three minutes.
pub const MAX_STEPS: usize = 10_000;
/// Most body checks for one move: 2π rad at the default 0.01 rad spacing needs 629.
pub const MAX_CHECKS: usize = 100_000;

/// An axis-aligned box in the robot base frame that every body point must stay inside.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Workspace {
    /// Lowest corner (m).
    pub min_m: Point3<f64>,
    /// Highest corner (m).
    pub max_m: Point3<f64>,
}

/// What [`Limited`] does to the arm after an error or a stop request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum OnFault {
    /// Hold the present position, motors on (the arm cannot fall onto the table).
    #[default]
    Hold,
    /// Switch the motors off (the arm goes limp).
    Relax,
}

/// The safety settings of [`Limited`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SafetyConfig {
    /// Distance kept from each joint limit (rad).
    pub joint_margin_rad: f64,
    /// Height of the table plane in the base frame (m).
    pub table_z_m: f64,
    /// Distance kept from the table and the workspace walls: the nominal model's uncertainty (m).
    pub body_margin_m: f64,
    /// The box the body must stay in.
    pub workspace: Workspace,
    /// Time between two steps of a move; each step moves a joint at most `max_speed · step_period`.
    pub step_period: Duration,
    /// What to do after an error or a stop request.
    pub on_fault: OnFault,
    /// The body is also checked between steps, at points no more than this apart in every joint (rad).
    pub check_step_rad: f64,
}

impl SafetyConfig {
    /// Default joint margin: 3°, more than the backlash and zero error of a hobby servo.
    pub const DEFAULT_JOINT_MARGIN_RAD: f64 = 0.052;
    /// Default body margin: 2 cm, the positional uncertainty of an uncalibrated hobby arm.
    pub const DEFAULT_BODY_MARGIN_M: f64 = 0.02;
    /// Default step period: 50 Hz, what a servo bus sustains for six joints.
    pub const DEFAULT_STEP_PERIOD: Duration = Duration::from_millis(20);
    /// Default check spacing: 0.01 rad moves a point 1 cm at 1 m reach, half the default body margin.
    pub const DEFAULT_CHECK_STEP_RAD: f64 = 0.01;

    /// Settings with the default margins, step period and [`OnFault::Hold`].
    pub fn new(table_z_m: f64, workspace: Workspace) -> Self {
        Self {
            joint_margin_rad: Self::DEFAULT_JOINT_MARGIN_RAD,
            table_z_m,
            body_margin_m: Self::DEFAULT_BODY_MARGIN_M,
            workspace,
            step_period: Self::DEFAULT_STEP_PERIOD,
            on_fault: OnFault::Hold,
            check_step_rad: Self::DEFAULT_CHECK_STEP_RAD,
        }
    }

    fn validate(&self, limits: &JointLimits) -> Result<(), HwError> {
        let bad = |reason: String| Err(HwError::InvalidConfig { reason });
        if !(self.joint_margin_rad.is_finite() && self.joint_margin_rad >= 0.0) {
            return bad(format!(
                "joint margin {} rad must be >= 0",
                self.joint_margin_rad
            ));
        }
        if !(self.body_margin_m.is_finite() && self.body_margin_m >= 0.0) {
            return bad(format!("body margin {} m must be >= 0", self.body_margin_m));
        }
        if !self.table_z_m.is_finite() {
            return bad("table height is not finite".into());
        }
        let (lo, hi) = (self.workspace.min_m, self.workspace.max_m);
        if !(0..3).all(|i| {
            lo[i].is_finite() && hi[i].is_finite() && lo[i] + 2.0 * self.body_margin_m < hi[i]
        }) {
            return bad("workspace box is empty once the body margin is taken off".into());
        }
        if !(self.check_step_rad.is_finite() && self.check_step_rad > 0.0) {
            return bad(format!(
                "check step {} rad must be positive",
                self.check_step_rad
            ));
        }
        if self.step_period.is_zero() {
            return bad("step period must be positive".into());
        }
        for (j, l) in limits.joints().iter().enumerate() {
            if l.min_rad + 2.0 * self.joint_margin_rad >= l.max_rad {
                return bad(format!(
                    "q{}: range is empty once the joint margin is taken off",
                    j + 1
                ));
            }
        }
        Ok(())
    }
}

/// A safety decorator around any [`Arm`]: no command outside the joint limits (less a margin), with a body
/// point below the table (plus a margin) or outside the workspace box ever reaches the inner arm; long moves
/// are split into steps no faster than each joint's top speed; on any error, and when the [`StopFlag`] is
/// raised, the arm is held or relaxed ([`OnFault`]).
///
/// The joint limits used are the intersection of the limits given (the model's) and the range the
/// arm itself allows ([`Arm::joint_ranges`]: a servo's tick range), so a target a servo cannot reach
/// is refused like any other. A refused target is refused whole, before any step is sent: the arm
/// stays where it was.
/// Every step is checked against the joint limits and the body checks; between steps the body is checked
/// too, at points no more than [`SafetyConfig::check_step_rad`] apart, so a straight joint-space path that
/// swings through the table between two steps is refused as well.
pub struct Limited<A: Arm> {
    arm: A,
    limits: JointLimits,
    body: Box<dyn BodyModel + Send>,
    config: SafetyConfig,
    stop: StopFlag,
    sleep: Box<dyn FnMut(Duration) + Send>,
}

impl<A: Arm> Limited<A> {
    /// Wrap `arm`, with `limits` narrowed to the arm's own [`Arm::joint_ranges`]. Refuses limits of
    /// the wrong length, limits the arm's ranges do not overlap, and settings that leave no allowed
    /// range.
    pub fn new(
        arm: A,
        limits: JointLimits,
        body: Box<dyn BodyModel + Send>,
        config: SafetyConfig,
        stop: StopFlag,
    ) -> Result<Self, HwError> {
        if limits.len() != arm.n_joints() {
            return Err(HwError::WrongJointCount {
                expected: arm.n_joints(),
                got: limits.len(),
            });
        }
        let limits = match arm.joint_ranges() {
            Some(ranges) => limits.intersect(&ranges)?,
            None => limits,
        };
        config.validate(&limits)?;
        Ok(Self {
            arm,
            limits,
            body,
            config,
            stop,
            sleep: Box::new(std::thread::sleep),
        })
    }

    /// Replace the pause between steps (default: `std::thread::sleep`); tests pass a recorder.
    pub fn with_sleeper(mut self, sleep: impl FnMut(Duration) + Send + 'static) -> Self {
        self.sleep = Box::new(sleep);
        self
    }

    /// The wrapped arm.
    pub fn inner(&self) -> &A {
        &self.arm
    }

    /// The wrapped arm, mutably (bypasses the checks: for fault injection in tests and for drivers' setup).
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.arm
    }

    /// Unwrap.
    pub fn into_inner(self) -> A {
        self.arm
    }

    /// The joint limits in force (the model's, narrowed to the arm's own ranges).
    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }

    /// The safety settings.
    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// Whether `q` is allowed: inside the joint limits less the margin, every body point above the
    /// table plus the margin and inside the workspace box less the margin.
    pub fn check_target(&self, q: &[f64]) -> Result<(), HwError> {
        self.limits.check(q, self.config.joint_margin_rad)?;
        self.check_body(q)
    }

    /// The table and workspace checks alone.
    fn check_body(&self, q: &[f64]) -> Result<(), HwError> {
        self.check_body_above(q, None)
    }

    /// The table and workspace checks, with each body point allowed down to `floors[point]` instead of
    /// the table plus the margin where that is lower (see [`Limited::plan`]).
    fn check_body_above(&self, q: &[f64], floors: Option<&[f64]>) -> Result<(), HwError> {
        let m = self.config.body_margin_m;
        let table_min_z_m = self.config.table_z_m + m;
        let (lo, hi) = (self.config.workspace.min_m, self.config.workspace.max_m);
        for (point, p) in self.body.body_points(q)?.iter().enumerate() {
            let min_z_m = floors
                .and_then(|f| f.get(point))
                .map_or(table_min_z_m, |&f| f.min(table_min_z_m));
            if p.z.is_nan() || p.z < min_z_m {
                return Err(HwError::BelowTable {
                    point,
                    z_m: p.z,
                    min_z_m,
                });
            }
            if !(0..3).all(|i| p[i] >= lo[i] + m && p[i] <= hi[i] - m) {
                return Err(HwError::OutsideWorkspace {
                    point,
                    x_m: p.x,
                    y_m: p.y,
                    z_m: p.z,
                });
            }
        }
        Ok(())
    }

    /// The steps from `from` to `to` (the last is `to`), each checked, each no faster than the top speeds.
    ///
    /// The target must pass every check. When the arm already is a little below the table margin (a
    /// servo settled within its dead band under a pose planned right at the margin), the path may leave
    /// it: each body point along the path may be as low as it is at `from`, never lower, so the arm is
    /// not trapped where it stands and no point comes nearer the table than it already is.
    pub fn plan(&self, from: &[f64], to: &[f64]) -> Result<Vec<Vec<f64>>, HwError> {
        let n = self.limits.len();
        if from.len() != n || to.len() != n {
            return Err(HwError::WrongJointCount {
                expected: n,
                got: from.len().min(to.len()),
            });
        }
        self.check_target(to)?;
        let period_secs = self.config.step_period.as_secs_f64();
        let mut steps_f = 1.0_f64;
        for (j, l) in self.limits.joints().iter().enumerate() {
            if !from[j].is_finite() {
                return Err(HwError::NotFinite { joint: j });
            }
            steps_f =
                steps_f.max(((to[j] - from[j]).abs() / (l.max_speed_rad_s * period_secs)).ceil());
        }
        if steps_f > MAX_STEPS as f64 {
            return Err(HwError::InvalidConfig {
                reason: format!("move needs {steps_f} steps, more than {MAX_STEPS}"),
            });
        }
        let max_delta = from
            .iter()
            .zip(to)
            .fold(0.0_f64, |m, (a, b)| m.max((b - a).abs()));
        let checks_f = (max_delta / self.config.check_step_rad).ceil();
        if checks_f > MAX_CHECKS as f64 {
            return Err(HwError::InvalidConfig {
                reason: format!("move needs {checks_f} body checks, more than {MAX_CHECKS}"),
            });
        }
        let lerp =
            |t: f64| -> Vec<f64> { from.iter().zip(to).map(|(a, b)| a + (b - a) * t).collect() };
        // Where the body is now, when it is already below the margin.
        let floors: Option<Vec<f64>> = match self.check_body(from) {
            Err(HwError::BelowTable { .. }) => self
                .body
                .body_points(from)
                .ok()
                .map(|pts| pts.iter().map(|p| p.z).collect())
                .filter(|z: &Vec<f64>| z.iter().all(|v| v.is_finite())),
            _ => None,
        };
        let checks = checks_f as usize;
        for i in 1..checks {
            self.check_body_above(&lerp(i as f64 / checks as f64), floors.as_deref())?;
        }
        let steps = steps_f as usize;
        let mut path = Vec::with_capacity(steps);
        for k in 1..=steps {
            let q = if k == steps {
                to.to_vec()
            } else {
                lerp(k as f64 / steps as f64)
            };
            self.limits.check(&q, self.config.joint_margin_rad)?;
            self.check_body_above(&q, floors.as_deref())?;
            path.push(q);
        }
        Ok(path)
    }

    /// Hold or relax the arm after `original`, and return the error to report.
    fn safe_stop(&mut self, original: HwError) -> HwError {
        let result = match self.config.on_fault {
            OnFault::Hold => self.arm.hold(),
            OnFault::Relax => self.arm.relax(),
        };
        match result {
            Ok(()) => original,
            Err(e) => HwError::SafeStopFailed {
                original: Box::new(original),
                safe_stop: Box::new(e),
            },
        }
    }

    fn check_stop(&mut self) -> Result<(), HwError> {
        if self.stop.is_stop_requested() {
            return Err(self.safe_stop(HwError::Stopped));
        }
        Ok(())
    }
}

/// The gripper passes through, unless a stop was requested.
impl<A: Arm + crate::Gripper> crate::Gripper for Limited<A> {
    fn grip(&mut self, grip: crate::Grip) -> Result<(), HwError> {
        self.check_stop()?;
        self.arm.grip(grip)
    }
}

impl<A: Arm> Arm for Limited<A> {
    fn n_joints(&self) -> usize {
        self.arm.n_joints()
    }

    /// Checks the target and the whole path, then sends the steps one by one, pausing one step period
    /// between them. Returns after the last step is sent.
    fn move_to(&mut self, q: &[f64]) -> Result<(), HwError> {
        self.check_stop()?;
        self.check_target(q)?;
        let from = match self.arm.read_joints() {
            Ok(from) => from,
            Err(e) => return Err(self.safe_stop(e)),
        };
        let path = self.plan(&from, q)?;
        let last = path.len().saturating_sub(1);
        for (k, step) in path.iter().enumerate() {
            self.check_stop()?;
            if let Err(e) = self.arm.move_to(step) {
                return Err(self.safe_stop(e));
            }
            if k < last {
                (self.sleep)(self.config.step_period);
            }
        }
        Ok(())
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, HwError> {
        match self.arm.read_joints() {
            Ok(q) => Ok(q),
            Err(e) => Err(self.safe_stop(e)),
        }
    }

    fn relax(&mut self) -> Result<(), HwError> {
        self.arm.relax()
    }

    fn hold(&mut self) -> Result<(), HwError> {
        self.arm.hold()
    }

    /// The limits in force.
    fn joint_ranges(&self) -> Option<Vec<(f64, f64)>> {
        Some(
            self.limits
                .joints()
                .iter()
                .map(|l| (l.min_rad, l.max_rad))
                .collect(),
        )
    }

    fn wait_settled(
        &mut self,
        target: &[f64],
        tolerance_rad: f64,
        timeout: Duration,
    ) -> Result<Vec<f64>, HwError> {
        let result = poll_until_settled(
            self,
            target,
            tolerance_rad,
            timeout,
            |s| s.check_stop(),
            |s, period| (s.sleep)(period),
        );
        match result {
            Err(e @ HwError::NotSettled { .. }) => Err(self.safe_stop(e)),
            other => other,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::{ArmCommand, FakeArm, FakeBody, JointLimit};

    fn limited(arm: FakeArm) -> Limited<FakeArm> {
        let l = JointLimit {
            min_rad: -2.0,
            max_rad: 2.0,
            max_speed_rad_s: 1.0,
        };
        let body = FakeBody {
            shoulder_height_m: 0.1,
            upper_arm_m: 0.12,
            forearm_m: 0.12,
        };
        let ws = Workspace {
            min_m: Point3::new(-0.5, -0.5, -0.1),
            max_m: Point3::new(0.5, 0.5, 0.5),
        };
        let cfg = SafetyConfig::new(0.0, ws);
        Limited::new(
            arm,
            JointLimits::new(vec![l; 3]).unwrap(),
            Box::new(body),
            cfg,
            StopFlag::new(),
        )
        .unwrap()
        .with_sleeper(|_| {})
    }

    #[test]
    fn a_valid_move_arrives_in_speed_limited_steps() {
        let mut a = limited(FakeArm::new(vec![0.0, 1.0, 0.0]));
        a.move_to(&[1.0, 1.0, -0.5]).unwrap();
        let targets = a.inner().move_targets();
        // 1 rad at 1 rad/s with 20 ms steps: 50 steps.
        assert_eq!(targets.len(), 50);
        assert_eq!(a.inner().position(), &[1.0, 1.0, -0.5]);
    }

    #[test]
    fn refuses_outside_limits_and_below_table_without_moving() {
        let mut a = limited(FakeArm::new(vec![0.0, 1.0, 0.0]));
        assert!(matches!(
            a.move_to(&[1.97, 1.0, 0.0]),
            Err(HwError::OutsideLimits { joint: 0, .. })
        ));
        // Shoulder pointing down: the tip goes below the table.
        assert!(matches!(
            a.move_to(&[0.0, -1.5, 0.0]),
            Err(HwError::BelowTable { .. })
        ));
        assert!(a.inner().commands().is_empty());
    }

    #[test]
    fn refuses_a_path_that_leaves_the_workspace_between_valid_ends() {
        // A narrow box in x: both ends (yaw ±1.9) are inside, the yaw sweep through 0 is not.
        let mut a = limited(FakeArm::new(vec![-1.9, 0.5, 0.0]));
        a.config.workspace.max_m.x = 0.22;
        let target = [1.9, 0.5, 0.0];
        assert!(a.check_target(&target).is_ok());
        assert!(a.check_target(&[0.0, 0.5, 0.0]).is_err());
        assert!(matches!(
            a.move_to(&target),
            Err(HwError::OutsideWorkspace { .. })
        ));
        assert!(a.inner().commands().is_empty());
    }

    #[test]
    fn an_arm_a_little_below_the_margin_may_leave_but_not_go_lower() {
        // The shoulder lowered until the body is just below the table margin, as a servo settling
        // within its dead band under a pose planned at the margin leaves it.
        let probe = limited(FakeArm::new(vec![0.0, 1.0, 0.0]));
        let mut s = 1.0;
        while probe.check_target(&[0.0, s, 0.0]).is_ok() {
            s -= 0.001;
        }
        assert!(matches!(
            probe.check_target(&[0.0, s, 0.0]),
            Err(HwError::BelowTable { .. })
        ));
        let mut a = limited(FakeArm::new(vec![0.0, s, 0.0]));
        // Lower still: refused, nothing sent.
        assert!(a.move_to(&[0.0, s - 0.05, 0.0]).is_err());
        assert!(a.inner().commands().is_empty());
        // Up and away: allowed, although the path starts below the margin.
        a.move_to(&[0.5, 1.0, 0.0]).unwrap();
        assert_eq!(a.inner().position(), &[0.5, 1.0, 0.0]);
    }

    #[test]
    fn refuses_a_swing_through_the_wall_between_two_steps() {
        // 0.9 s steps at 1 rad/s: the sweep from yaw −1 to 1 takes ⌈2 / 0.9⌉ = 3 steps, −1/3, 1/3, 1, all
        // inside the narrow box; the body at yaw 0, between two steps, is not.
        let mut a = limited(FakeArm::new(vec![-1.0, 0.5, 0.0]));
        a.config.workspace.max_m.x = 0.22;
        a.config.step_period = Duration::from_millis(900);
        for q in [
            [-1.0 / 3.0, 0.5, 0.0],
            [1.0 / 3.0, 0.5, 0.0],
            [1.0, 0.5, 0.0],
        ] {
            assert!(a.check_target(&q).is_ok());
        }
        assert!(matches!(
            a.move_to(&[1.0, 0.5, 0.0]),
            Err(HwError::OutsideWorkspace { .. })
        ));
        assert!(a.inner().commands().is_empty());
        // Control: with checks only at the steps, the same move goes through.
        a.config.check_step_rad = 10.0;
        assert!(a.move_to(&[1.0, 0.5, 0.0]).is_ok());
        assert_eq!(a.inner().move_targets().len(), 3);
    }

    #[test]
    fn stop_flag_holds_the_arm_mid_move() {
        let stop = StopFlag::new();
        let s2 = stop.clone();
        let mut n = 0;
        let arm = FakeArm::new(vec![0.0, 1.0, 0.0]);
        let mut a = limited(arm).with_sleeper(move |_| {
            n += 1;
            if n == 10 {
                s2.request_stop();
            }
        });
        a.stop = stop;
        assert!(matches!(a.move_to(&[1.0, 1.0, 0.0]), Err(HwError::Stopped)));
        assert_eq!(a.inner().move_targets().len(), 10);
        assert_eq!(a.inner().commands().last(), Some(&ArmCommand::Hold));
    }

    #[test]
    fn driver_error_relaxes_when_configured_and_reports_failed_hold() {
        let mut arm = FakeArm::new(vec![0.0, 1.0, 0.0]);
        arm.fail_move_on_call(3);
        let mut a = limited(arm);
        a.config.on_fault = OnFault::Relax;
        assert!(matches!(
            a.move_to(&[0.5, 1.0, 0.0]),
            Err(HwError::Injected { call: 3, .. })
        ));
        assert_eq!(a.inner().commands().last(), Some(&ArmCommand::Relax));

        let mut arm = FakeArm::new(vec![0.0, 1.0, 0.0]);
        arm.fail_read_on_call(0);
        arm.fail_every_hold();
        let mut a = limited(arm);
        assert!(matches!(
            a.move_to(&[0.5, 1.0, 0.0]),
            Err(HwError::SafeStopFailed { .. })
        ));
    }

    #[test]
    fn refuses_settings_without_room() {
        let l = JointLimit {
            min_rad: -0.01,
            max_rad: 0.01,
            max_speed_rad_s: 1.0,
        };
        let ws = Workspace {
            min_m: Point3::new(-0.5, -0.5, -0.1),
            max_m: Point3::new(0.5, 0.5, 0.5),
        };
        let body = FakeBody {
            shoulder_height_m: 0.1,
            upper_arm_m: 0.12,
            forearm_m: 0.12,
        };
        let r = Limited::new(
            FakeArm::new(vec![0.0; 3]),
            JointLimits::new(vec![l; 3]).unwrap(),
            Box::new(body),
            SafetyConfig::new(0.0, ws),
            StopFlag::new(),
        );
        assert!(matches!(r, Err(HwError::InvalidConfig { .. })));
    }
}
