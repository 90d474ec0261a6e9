//! A capture on an emulated Manus arm (OpenServo boards on I²C, a published Manus servo table) survives
//! sporadic NACKs, and a plan's target outside one servo's tick range is refused without a step.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::{Arc, Mutex};
use std::time::Duration;

use armcal_drivers::openservo::{
    OpenServoBus, OpenServoEmulator, reg, servo_table_from_manus_yaml,
};
use armcal_drivers::{DriverError, I2cBus, ServoArm};
use armcal_kinematics::{Kinematics, builtin};
use armcal_pipeline::PipelineError;
use armcal_pipeline::capture::{CaptureConfig, CaptureEnd, MeasureOutcome, run_capture};
use armcal_pipeline::rig::{Rig, RigOptions, Sensor, Tracker, VisionSetup};
use armcal_pipeline::session::{Session, Status};

/// A published Manus servo table (`openservorobot.cpp`), in the layout of Manus's `servos.yaml`.
const MANUS_SERVOS: &str = "motors:
  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}
  - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}
  - {id: 19, min: 184, max: 3906, center: 2836, factor: 0.0009304994}
  - {id: 20, min: 16, max: 3732, center: 1836, factor: 0.0008597145}
  - {id: 21, min: 16, max: 4076, center: 2196, factor: 0.0008597145}
";
/// Every seventh I²C transaction is not acknowledged: far more often than on a real Manus bus.
const NACK_PERIOD: usize = 7;
/// Top joint speed of the test, rad/s (quick moves; the emulated servos follow at once).
const SPEED_RAD_S: f64 = 3.0;

/// The emulated bus, shared with the test so that its log can be read after the capture.
#[derive(Clone)]
struct SharedBus(Arc<Mutex<OpenServoEmulator>>);

impl I2cBus for SharedBus {
    fn write(&mut self, addr: u8, bytes: &[u8]) -> Result<(), DriverError> {
        self.0.lock().unwrap().write(addr, bytes)
    }
    fn write_read(&mut self, addr: u8, bytes: &[u8], buf: &mut [u8]) -> Result<(), DriverError> {
        self.0.lock().unwrap().write_read(addr, bytes, buf)
    }
}

/// A perfect tracker of the nominal arm: the tool where the joints read back put it.
struct NominalTracker(Kinematics);

impl Tracker for NominalTracker {
    fn measure_tool(&mut self, q_read: &[f64]) -> Result<MeasureOutcome, PipelineError> {
        let p = self.0.tool_pose(q_read)?.translation.vector;
        Ok(MeasureOutcome::Accepted {
            position_m: p.into(),
            covariance: None,
            quality: None,
        })
    }
}

#[test]
fn a_capture_on_an_emulated_manus_arm_survives_sporadic_nacks_and_refuses_what_a_servo_cannot_reach()
 {
    let nominal = builtin("manus").unwrap();
    let joints =
        servo_table_from_manus_yaml(MANUS_SERVOS, std::path::Path::new("servos.yaml")).unwrap();
    let ids: Vec<u8> = joints.iter().map(|j| j.id).collect();
    let mut emu = OpenServoEmulator::new(&ids);
    let start = [0.0, 1.4, -0.6, -0.4, 0.0];
    for (j, q) in joints.iter().zip(start) {
        let ticks = j.map.ticks_from_rad(0, q).unwrap();
        emu.set_position_ticks(j.id, u16::try_from(ticks).unwrap());
        emu.set_seek_limits_ticks(j.id, j.map.min_ticks as u16, j.map.max_ticks as u16);
    }
    emu.nack_every(NACK_PERIOD);
    let bus = SharedBus(Arc::new(Mutex::new(emu)));
    let mapping = armcal_drivers::ArmMapping { joints };
    let mut arm = ServoArm::new(OpenServoBus::new(bus.clone()), mapping).unwrap();
    arm.check_seek_limits(false).unwrap();
    let tracker = NominalTracker(Kinematics::new(&nominal).unwrap());
    let vision = VisionSetup::of_bench(&armcal_sim::Bench::default());
    let mut rig = Rig::from_parts(
        Box::new(arm),
        SPEED_RAD_S,
        Sensor::Tracker(Box::new(tracker)),
        vision,
        &RigOptions::capture(&nominal),
    )
    .unwrap();
    // q4's servo reaches only (3732 − 1836) · 0.00086 = 1.63 rad; the model allows π. Pose 3 asks 2.0.
    let plan: Vec<Vec<f64>> = vec![
        vec![0.3, 1.5, -0.8, -0.5, 0.2],
        vec![-0.4, 1.3, -0.5, -0.2, -0.3],
        vec![0.1, 1.7, -1.0, 0.2, 0.4],
        vec![0.0, 1.6, -0.7, 2.0, 0.0],
        vec![0.5, 1.2, -0.4, -0.7, 0.0],
        vec![-0.2, 1.5, -0.9, 0.4, -0.5],
    ];
    let dir = tempfile::tempdir().unwrap();
    let mut session = Session::create(dir.path(), &plan).unwrap();
    let cfg = CaptureConfig {
        settle_timeout: Duration::from_secs(2),
        frames_per_pose: 1,
        ..CaptureConfig::default()
    };
    let summary = run_capture(&mut rig, &mut session, &cfg, &mut |_| {}).unwrap();
    assert_eq!(summary.end, CaptureEnd::Completed);
    assert_eq!(
        (summary.accepted, summary.rejected),
        (5, 1),
        "{:?}",
        session.records()
    );
    let refused = session.records().iter().find(|r| r.index == 3).unwrap();
    assert_eq!(refused.status, Status::Rejected);
    let reason = refused.reason.clone().unwrap_or_default();
    assert!(
        reason.contains("refused") && reason.contains("q4 target"),
        "{reason}"
    );
    // Every accepted pose was reached and read back within the settling tolerance.
    for r in session
        .records()
        .iter()
        .filter(|r| r.status == Status::Accepted)
    {
        let read = r.q_read.as_ref().unwrap();
        for (a, b) in read.iter().zip(&r.q_commanded) {
            assert!(
                (a - b).abs() < CaptureConfig::DEFAULT_SETTLE_TOLERANCE_RAD,
                "{read:?}"
            );
        }
    }
    let emu = bus.0.lock().unwrap();
    assert!(
        emu.nacked() > 20,
        "only {} NACKs were injected",
        emu.nacked()
    );
    // No seek ever left q4's tick range: the refused pose sent no step.
    let q4_seeks: Vec<u16> = emu
        .log()
        .iter()
        .filter(|(a, b)| *a == 20 && b.len() == 3 && b[0] == reg::SEEK_POSITION)
        .map(|(_, b)| u16::from_be_bytes([b[1], b[2]]))
        .collect();
    assert!(!q4_seeks.is_empty());
    assert!(
        q4_seeks.iter().all(|&t| (16..=3732).contains(&t)),
        "{q4_seeks:?}"
    );
}
