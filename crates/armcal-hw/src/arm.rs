//! The arm trait and the body model the safety checks use.

use std::time::{Duration, Instant};

use nalgebra::Point3;

use crate::HwError;

/// How often [`Arm::wait_settled`] polls the joints: fast enough to notice arrival, slow enough for a servo bus.
pub const SETTLE_POLL_PERIOD: Duration = Duration::from_millis(20);

/// An arm that can be commanded in joint space. Object-safe: use it as `&mut dyn Arm` or `Box<dyn Arm>`.
///
/// Joint values are radians (or metres for a prismatic joint), in the order of the robot model.
pub trait Arm {
    /// Number of joints.
    fn n_joints(&self) -> usize;

    /// Command a joint target; returns once the command is sent (it does not wait for arrival).
    fn move_to(&mut self, q: &[f64]) -> Result<(), HwError>;

    /// The present joint values.
    fn read_joints(&mut self) -> Result<Vec<f64>, HwError>;

    /// Switch the motors off (the arm goes limp: it may fall under gravity).
    fn relax(&mut self) -> Result<(), HwError>;

    /// Hold the present position with the motors on.
    fn hold(&mut self) -> Result<(), HwError>;

    /// The range each joint can be commanded to, `(lowest, highest)` (rad, or m), where the arm
    /// itself knows it (a servo's tick range through its joint mapping); `None` where it does not.
    /// [`crate::Limited`] keeps every target inside these as well as inside the model's limits.
    fn joint_ranges(&self) -> Option<Vec<(f64, f64)>> {
        None
    }

    /// Poll the joints until every joint is within `tolerance_rad` of `target`, or fail after `timeout`.
    /// Returns the last reading.
    fn wait_settled(
        &mut self,
        target: &[f64],
        tolerance_rad: f64,
        timeout: Duration,
    ) -> Result<Vec<f64>, HwError> {
        poll_until_settled(
            self,
            target,
            tolerance_rad,
            timeout,
            |_| Ok(()),
            |_, period| std::thread::sleep(period),
        )
    }
}

/// The settling loop behind every [`Arm::wait_settled`]: check the joint count, then read the joints every
/// [`SETTLE_POLL_PERIOD`] until each is within `tolerance_rad` of `target` (returns that reading) or `timeout`
/// has passed ([`HwError::NotSettled`]). `before_read` runs before each reading (a decorator checks its stop
/// flag there); `sleep` waits one poll period.
pub(crate) fn poll_until_settled<A: Arm + ?Sized>(
    arm: &mut A,
    target: &[f64],
    tolerance_rad: f64,
    timeout: Duration,
    mut before_read: impl FnMut(&mut A) -> Result<(), HwError>,
    mut sleep: impl FnMut(&mut A, Duration),
) -> Result<Vec<f64>, HwError> {
    if target.len() != arm.n_joints() {
        return Err(HwError::WrongJointCount {
            expected: arm.n_joints(),
            got: target.len(),
        });
    }
    let start = Instant::now();
    loop {
        before_read(arm)?;
        let q = arm.read_joints()?;
        let max_error_rad = max_abs_difference(&q, target);
        if max_error_rad <= tolerance_rad {
            return Ok(q);
        }
        if start.elapsed() >= timeout {
            return Err(HwError::NotSettled {
                timeout,
                max_error_rad,
            });
        }
        sleep(arm, SETTLE_POLL_PERIOD);
    }
}

/// The largest |a_i − b_i| (infinite when lengths differ or a value is NaN).
pub fn max_abs_difference(a: &[f64], b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter().zip(b).fold(0.0, |m, (x, y)| {
        let d = (x - y).abs();
        if d.is_nan() { f64::INFINITY } else { m.max(d) }
    })
}

/// Places the arm's body in space for the geometric safety checks.
///
/// Returns points of the arm in the robot base frame (metres, z up): joint origins and the tool tip,
/// and any other points worth guarding. Leave out points fixed to the base (the first joint's origin
/// usually rests on the table and would always be refused).
pub trait BodyModel {
    /// The body points at joint values `q`.
    fn body_points(&self, q: &[f64]) -> Result<Vec<Point3<f64>>, HwError>;
}

impl<B: BodyModel + ?Sized> BodyModel for &B {
    fn body_points(&self, q: &[f64]) -> Result<Vec<Point3<f64>>, HwError> {
        (**self).body_points(q)
    }
}

impl<B: BodyModel + ?Sized> BodyModel for Box<B> {
    fn body_points(&self, q: &[f64]) -> Result<Vec<Point3<f64>>, HwError> {
        (**self).body_points(q)
    }
}

impl<A: Arm + ?Sized> Arm for Box<A> {
    fn n_joints(&self) -> usize {
        (**self).n_joints()
    }
    fn move_to(&mut self, q: &[f64]) -> Result<(), HwError> {
        (**self).move_to(q)
    }
    fn read_joints(&mut self) -> Result<Vec<f64>, HwError> {
        (**self).read_joints()
    }
    fn relax(&mut self) -> Result<(), HwError> {
        (**self).relax()
    }
    fn hold(&mut self) -> Result<(), HwError> {
        (**self).hold()
    }
    fn joint_ranges(&self) -> Option<Vec<(f64, f64)>> {
        (**self).joint_ranges()
    }
    fn wait_settled(
        &mut self,
        target: &[f64],
        tolerance_rad: f64,
        timeout: Duration,
    ) -> Result<Vec<f64>, HwError> {
        (**self).wait_settled(target, tolerance_rad, timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_abs_difference_handles_nan_and_lengths() {
        assert_eq!(max_abs_difference(&[1.0, 2.0], &[1.5, 1.0]), 1.0);
        assert_eq!(max_abs_difference(&[1.0], &[1.0, 2.0]), f64::INFINITY);
        assert_eq!(max_abs_difference(&[f64::NAN], &[0.0]), f64::INFINITY);
    }
}
