//! The real serial code against the servo-bus emulator on a pseudo-terminal, byte for byte, with faults.

use std::time::Duration;

use armcal_drivers::bus::{Framing, SerialBus};
use armcal_drivers::dynamixel::{self, DynamixelBus};
use armcal_drivers::emulator::{BusEmulator, DXL_MODEL, Fault, Protocol};
use armcal_drivers::feetech::{self, Family, FeetechBus};
use armcal_drivers::{
    ArmMapping, Direction, DriverError, JointMap, SerialTransport, ServoArm, ServoJoint,
};
use armcal_hw::{
    Arm, FakeBody, JointLimit, JointLimits, Limited, SafetyConfig, StopFlag, Workspace,
};
use nalgebra::Point3;

/// Reply timeout in these tests: the emulator answers within a few ms.
const TIMEOUT: Duration = Duration::from_millis(30);
const ATTEMPTS: usize = 3;
const BAUD: u32 = 1_000_000;

fn feetech_bus(emu: &BusEmulator) -> FeetechBus<SerialTransport> {
    let t = SerialTransport::open(emu.path(), BAUD).expect("open pty");
    FeetechBus::new(t, Family::Sts).with_timing(TIMEOUT, ATTEMPTS)
}

fn dxl_bus(emu: &BusEmulator) -> DynamixelBus<SerialTransport> {
    let t = SerialTransport::open(emu.path(), BAUD).expect("open pty");
    DynamixelBus::new(t).with_timing(TIMEOUT, ATTEMPTS)
}

/// Faults after which one retry must succeed.
const RECOVERABLE: [Fault; 5] = [
    Fault::NoReply,
    Fault::CorruptChecksum,
    Fault::Truncate { keep: 5 },
    Fault::WrongId,
    Fault::LeadingNoise,
];

#[test]
fn feetech_ping_write_read_over_pty() {
    let emu = BusEmulator::start(Protocol::Feetech(Family::Sts), &[1, 2]).unwrap();
    let mut bus = feetech_bus(&emu);
    bus.ping(1).unwrap();
    bus.write_goal_position_ticks(2, 3000).unwrap();
    assert_eq!(emu.registers(2, 42, 2).unwrap(), 3000u16.to_le_bytes());
    assert_eq!(bus.present_position_ticks(2).unwrap(), 3000);
    bus.sync_write_goal_positions_ticks(&[(1, 100), (2, -7)])
        .unwrap();
    assert_eq!(bus.present_position_ticks(1).unwrap(), 100);
    assert_eq!(bus.present_position_ticks(2).unwrap(), -7);
    assert_eq!(emu.bad_requests(), 0);
    // Servo 3 does not exist: no reply, every attempt times out.
    assert!(matches!(
        bus.ping(3),
        Err(DriverError::RetriesExhausted {
            id: 3,
            attempts: ATTEMPTS,
            ..
        })
    ));
}

#[test]
fn emulator_ignores_corrupted_and_partial_requests() {
    use armcal_drivers::Transport;
    let emu = BusEmulator::start(Protocol::Feetech(Family::Sts), &[1]).unwrap();
    let mut t = SerialTransport::open(emu.path(), BAUD).unwrap();
    let mut bad_ping = feetech::encode(1, feetech::instr::PING, &[]).unwrap();
    bad_ping[5] ^= 0xFF;
    t.write_all(&[0x00, 0x42]).unwrap();
    t.write_all(&bad_ping).unwrap();
    t.write_all(&feetech::encode(1, feetech::instr::PING, &[]).unwrap())
        .unwrap();
    let deadline = armcal_drivers::transport::Deadline::after(TIMEOUT);
    let framing = feetech::Feetech {
        family: Family::Sts,
    };
    let (reply, _) = armcal_drivers::bus::read_packet(&framing, &mut t, 1, &deadline).unwrap();
    assert_eq!(
        reply,
        feetech::Packet {
            id: 1,
            code: 0,
            params: vec![]
        }
    );
    assert_eq!((emu.requests(), emu.bad_requests()), (1, 1));
    // Nothing else was sent.
    let mut rest = [0u8; 1];
    assert_eq!(t.read_exact_timeout(&mut rest, TIMEOUT).unwrap(), 0);
}

/// A bus of `framing` on the emulator.
fn bus_on<F: Framing>(emu: &BusEmulator, framing: F) -> SerialBus<SerialTransport, F> {
    let t = SerialTransport::open(emu.path(), BAUD).expect("open pty");
    SerialBus::with_framing(t, framing).with_timing(TIMEOUT, ATTEMPTS)
}

/// Servo `id` of `emu` at `ticks` in the framing's present-position register.
fn park<F: Framing>(emu: &BusEmulator, framing: &F, id: u8, ticks: i32) {
    let reg = framing.table().present_position;
    let bytes = framing.value_bytes(reg, ticks).unwrap();
    emu.set_registers(id, usize::from(reg.addr), &bytes);
}

/// `body` for both serial protocols: Feetech STS and Dynamixel 2.0.
macro_rules! on_both_buses {
    ($body:ident) => {
        $body(
            Protocol::Feetech(Family::Sts),
            feetech::Feetech {
                family: Family::Sts,
            },
        );
        $body(Protocol::Dynamixel, dynamixel::Dynamixel);
    };
}

fn recovers_from_each_single_fault<F: Framing + Copy>(protocol: Protocol, framing: F) {
    for fault in RECOVERABLE {
        let emu = BusEmulator::start(protocol, &[1]).unwrap();
        park(&emu, &framing, 1, -5);
        let mut bus = bus_on(&emu, framing);
        emu.inject(fault);
        let got = bus.present_position_ticks(1);
        // LeadingNoise is skipped while looking for the header: no retry needed.
        let want_requests = if fault == Fault::LeadingNoise { 1 } else { 2 };
        assert_eq!(got.unwrap(), -5, "{protocol:?} {fault:?}");
        assert_eq!(emu.requests(), want_requests, "{protocol:?} {fault:?}");
    }
}

#[test]
fn both_buses_recover_from_each_single_fault() {
    on_both_buses!(recovers_from_each_single_fault);
}

fn gives_up_after_persistent_faults<F: Framing + Copy>(protocol: Protocol, framing: F) {
    for fault in [
        Fault::NoReply,
        Fault::CorruptChecksum,
        Fault::Truncate { keep: 3 },
    ] {
        let emu = BusEmulator::start(protocol, &[1]).unwrap();
        let mut bus = bus_on(&emu, framing);
        for _ in 0..ATTEMPTS {
            emu.inject(fault);
        }
        match bus.ping(1) {
            Err(DriverError::RetriesExhausted {
                id: 1,
                attempts,
                last,
            }) => {
                assert_eq!(attempts, ATTEMPTS);
                if fault == Fault::CorruptChecksum {
                    assert!(
                        matches!(*last, DriverError::Checksum { id: 1, .. }),
                        "{last:?}"
                    );
                }
            }
            other => panic!("{protocol:?} {fault:?}: {other:?}"),
        }
        assert_eq!(emu.requests(), ATTEMPTS, "{protocol:?} {fault:?}");
        // The bus works again once the faults are spent.
        bus.ping(1).unwrap();
    }
}

#[test]
fn both_buses_give_up_after_persistent_faults() {
    on_both_buses!(gives_up_after_persistent_faults);
}

fn sync_read_retries_when_one_servo_reply_is_bad<F: Framing + Copy>(
    protocol: Protocol,
    framing: F,
) {
    for fault in [
        Fault::NoReply,
        Fault::CorruptChecksum,
        Fault::Truncate {
            keep: F::MIN_PACKET_BYTES - 2,
        },
        Fault::WrongId,
    ] {
        let emu = BusEmulator::start(protocol, &[1, 2, 3]).unwrap();
        park(&emu, &framing, 3, 77);
        let mut bus = bus_on(&emu, framing);
        // First sync read: servo 1 fine, servo 2's reply faulted.
        emu.inject(Fault::None);
        emu.inject(fault);
        assert_eq!(
            bus.present_positions_ticks(&[1, 2, 3]).unwrap(),
            vec![0, 0, 77],
            "{protocol:?} {fault:?}"
        );
        assert_eq!(emu.requests(), 2, "{protocol:?} {fault:?}");
    }
}

#[test]
fn both_buses_retry_a_sync_read_when_one_servo_reply_is_bad() {
    on_both_buses!(sync_read_retries_when_one_servo_reply_is_bad);
}

fn servo_error_byte_is_not_retried<F: Framing + Copy>(protocol: Protocol, framing: F) {
    let emu = BusEmulator::start(protocol, &[1]).unwrap();
    let mut bus = bus_on(&emu, framing);
    emu.inject(Fault::ErrorByte(0x20));
    assert!(matches!(
        bus.set_torque(1, true),
        Err(DriverError::ServoStatus { id: 1, error: 0x20 })
    ));
    assert_eq!(emu.requests(), 1, "{protocol:?}");
}

#[test]
fn both_buses_report_a_servo_error_byte_without_retry() {
    on_both_buses!(servo_error_byte_is_not_retried);
}

fn late_reply_is_discarded<F: Framing + Copy>(protocol: Protocol, framing: F) {
    let emu = BusEmulator::start(protocol, &[1, 2]).unwrap();
    // Servo 1's position reply comes 80 ms late, after the 30 ms timeout of the only attempt.
    emu.inject(Fault::Late { ms: 80 });
    let mut bus = bus_on(&emu, framing).with_timing(TIMEOUT, 1);
    let first = bus.present_position_ticks(1);
    assert!(
        matches!(first, Err(DriverError::RetriesExhausted { id: 1, .. })),
        "{protocol:?}: {first:?}"
    );
    // The late reply of servo 1 arrives while we wait for servo 2: discarded, no retry.
    let mut bus = bus.with_timing(Duration::from_millis(300), ATTEMPTS);
    bus.set_torque(2, true).unwrap();
    assert_eq!(emu.requests(), 2, "{protocol:?}");
}

#[test]
fn a_late_reply_to_an_earlier_request_is_discarded_not_taken_as_the_next_answer() {
    // Regression: "asked servo 2, servo 1 answered" — a reply arriving after its request gave up
    // was read as the answer to the next request.
    on_both_buses!(late_reply_is_discarded);
}

#[test]
fn scs_big_endian_over_pty() {
    let emu = BusEmulator::start(Protocol::Feetech(Family::Scs), &[5]).unwrap();
    let mut bus = FeetechBus::new(
        SerialTransport::open(emu.path(), BAUD).unwrap(),
        Family::Scs,
    )
    .with_timing(TIMEOUT, ATTEMPTS);
    bus.write_goal_position_ticks(5, 0x0123).unwrap();
    assert_eq!(emu.registers(5, 42, 2).unwrap(), vec![0x01, 0x23]);
    assert_eq!(bus.present_position_ticks(5).unwrap(), 0x0123);
    // SCS reads one servo at a time.
    assert_eq!(bus.present_positions_ticks(&[5]).unwrap(), vec![0x0123]);
    assert_eq!(emu.requests(), 3);
}

#[test]
fn dynamixel_ping_write_read_sync_over_pty() {
    let emu = BusEmulator::start(Protocol::Dynamixel, &[1, 2, 3]).unwrap();
    let mut bus = dxl_bus(&emu);
    assert_eq!(bus.model(2).unwrap().0, DXL_MODEL);
    // Torque off: the goal is stored, the servo does not move.
    bus.write(
        1,
        dynamixel::XM430.goal_position.addr,
        &1000i32.to_le_bytes(),
    )
    .unwrap();
    assert_eq!(
        bus.read(1, dynamixel::XM430.present_position.addr, 4)
            .unwrap(),
        vec![0; 4]
    );
    for id in [1, 2, 3] {
        bus.set_torque(id, true).unwrap();
    }
    bus.write_value(1, bus.framing().table().speed.unwrap().reg, 50)
        .unwrap();
    assert_eq!(emu.registers(1, 112, 4).unwrap(), 50u32.to_le_bytes());
    bus.sync_write_goal_positions_ticks(&[(1, 1000), (2, -2000), (3, 0x00FD_FFFF)])
        .unwrap();
    // 0x00FDFFFF is FF FF FD 00 little-endian: the sync write and servo 3's status are byte-stuffed.
    assert_eq!(
        bus.present_positions_ticks(&[1, 2, 3]).unwrap(),
        vec![1000, -2000, 0x00FD_FFFF]
    );
    assert_eq!(emu.bad_requests(), 0);
}

fn so101_like_mapping(ids: &[u8]) -> ArmMapping {
    let map = JointMap {
        zero_ticks: 2048.0,
        direction: Direction::Forward,
        ticks_per_rad: 4096.0 / std::f64::consts::TAU,
        min_ticks: 0,
        max_ticks: 4095,
    };
    ArmMapping {
        joints: ids.iter().map(|&id| ServoJoint { id, map }).collect(),
    }
}

#[test]
fn servo_arm_over_both_emulated_buses() {
    let q = [0.3, 1.0, -0.4];
    let fee = BusEmulator::start(Protocol::Feetech(Family::Sts), &[1, 2, 3]).unwrap();
    let dxl = BusEmulator::start(Protocol::Dynamixel, &[11, 12, 13]).unwrap();
    let mut arms: Vec<Box<dyn Arm>> = vec![
        Box::new(ServoArm::new(feetech_bus(&fee), so101_like_mapping(&[1, 2, 3])).unwrap()),
        Box::new(ServoArm::new(dxl_bus(&dxl), so101_like_mapping(&[11, 12, 13])).unwrap()),
    ];
    // Reading all joints is one sync read on both buses.
    for (arm, emu) in arms.iter_mut().zip([&fee, &dxl]) {
        let before = emu.requests();
        arm.read_joints().unwrap();
        assert_eq!(emu.requests(), before + 1);
    }
    for arm in &mut arms {
        arm.move_to(&q).unwrap();
        let got = arm
            .wait_settled(&q, 0.002, Duration::from_millis(500))
            .unwrap();
        for (a, b) in got.iter().zip(&q) {
            assert!((a - b).abs() < 0.002, "{got:?}");
        }
        arm.relax().unwrap();
    }
    for id in [1, 2, 3] {
        assert_eq!(
            fee.registers(id, usize::from(feetech::STS3215.torque_enable.addr), 1)
                .unwrap(),
            vec![0]
        );
    }
    for id in [11, 12, 13] {
        assert_eq!(
            dxl.registers(id, usize::from(dynamixel::XM430.torque_enable.addr), 1)
                .unwrap(),
            vec![0]
        );
    }
}

#[test]
fn servo_speed_limits_are_written_and_never_unlimited() {
    let fee = BusEmulator::start(Protocol::Feetech(Family::Sts), &[1, 2]).unwrap();
    let mut arm = ServoArm::new(feetech_bus(&fee), so101_like_mapping(&[1, 2])).unwrap();
    // 1 rad/s = 651.9 ticks/s → 651 steps/s; a tiny speed still writes 1, never 0 (= unlimited).
    arm.limit_speeds(&[1.0, 1e-6]).unwrap();
    assert_eq!(
        fee.registers(1, usize::from(feetech::STS3215.speed.unwrap().reg.addr), 2)
            .unwrap(),
        651u16.to_le_bytes()
    );
    assert_eq!(
        fee.registers(2, usize::from(feetech::STS3215.speed.unwrap().reg.addr), 2)
            .unwrap(),
        1u16.to_le_bytes()
    );
    assert!(arm.limit_speeds(&[1.0, 0.0]).is_err());
    assert!(arm.limit_speeds(&[1.0]).is_err());
    // 2 rad/s² = 1303.8 ticks/s² → 13 units of 100 steps/s² (register 41); never 0 (= no limit).
    arm.limit_accelerations(&[2.0, 1e-9]).unwrap();
    let accel = |id| {
        fee.registers(
            id,
            usize::from(feetech::STS3215.acceleration.unwrap().reg.addr),
            1,
        )
        .unwrap()
    };
    assert_eq!((accel(1), accel(2)), (vec![13], vec![1]));

    let dxl = BusEmulator::start(Protocol::Dynamixel, &[1]).unwrap();
    let mut arm = ServoArm::new(dxl_bus(&dxl), so101_like_mapping(&[1])).unwrap();
    // 1 rad/s = 9.549 rpm = 41.7 units of 0.229 rpm → 41.
    arm.limit_speeds(&[1.0]).unwrap();
    assert_eq!(
        dxl.registers(1, usize::from(dynamixel::XM430.speed.unwrap().reg.addr), 4)
            .unwrap(),
        41u32.to_le_bytes()
    );
    // 2 rad/s² = 1303.8 ticks/s² = 5.3 units of 214.577 rev/min² (register 108) → 5.
    arm.limit_accelerations(&[2.0]).unwrap();
    assert_eq!(
        dxl.registers(
            1,
            usize::from(dynamixel::XM430.acceleration.unwrap().reg.addr),
            4
        )
        .unwrap(),
        5u32.to_le_bytes()
    );
}

/// A three-joint servo arm behind the safety layer: ±2 rad at 2 rad/s, the toy body above a table
/// at z = 0, 5 ms steps.
fn guarded_three_joints<A: Arm>(arm: A) -> Limited<A> {
    let limit = JointLimit {
        min_rad: -2.0,
        max_rad: 2.0,
        max_speed_rad_s: 2.0,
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
    let mut cfg = SafetyConfig::new(0.0, ws);
    cfg.step_period = Duration::from_millis(5);
    let limits = JointLimits::new(vec![limit; 3]).unwrap();
    Limited::new(arm, limits, Box::new(body), cfg, StopFlag::new()).unwrap()
}

#[test]
fn limited_servo_arm_refuses_below_table_and_holds_on_bus_failure() {
    let emu = BusEmulator::start(Protocol::Dynamixel, &[1, 2, 3]).unwrap();
    for id in [1, 2, 3] {
        // Present position 2048 ticks: every joint at zero.
        emu.set_registers(
            id,
            usize::from(dynamixel::XM430.present_position.addr),
            &2048i32.to_le_bytes(),
        );
    }
    let arm = ServoArm::new(dxl_bus(&emu), so101_like_mapping(&[1, 2, 3])).unwrap();
    let mut arm = guarded_three_joints(arm);
    // From all zeros (shoulder level, above the table): 0.2 rad at 2 rad/s in 5 ms steps is 20 steps.
    arm.move_to(&[0.0, 0.2, 0.0]).unwrap();
    let got = arm
        .wait_settled(&[0.0, 0.2, 0.0], 0.002, Duration::from_millis(500))
        .unwrap();
    assert!((got[1] - 0.2).abs() < 0.002, "{got:?}");
    let before = emu.requests();
    assert!(matches!(
        arm.move_to(&[0.0, -1.2, 0.0]),
        Err(armcal_hw::HwError::BelowTable { .. })
    ));
    assert_eq!(emu.requests(), before, "a refused move sends nothing");
    // One sync read (3 replies) lost on every attempt: reading the start fails, then the arm is held
    // (goal = present position, torque on), and the read error is reported.
    for _ in 0..(3 * ATTEMPTS) {
        emu.inject(Fault::NoReply);
    }
    let goal_before = emu
        .registers(2, usize::from(dynamixel::XM430.goal_position.addr), 4)
        .unwrap();
    emu.set_registers(2, usize::from(dynamixel::XM430.goal_position.addr), &[0; 4]);
    let r = arm.move_to(&[0.0, 0.3, 0.0]);
    assert!(
        matches!(&r, Err(armcal_hw::HwError::Device { .. })),
        "{r:?}"
    );
    assert_eq!(emu.pending_faults(), 0);
    assert_eq!(
        emu.registers(2, usize::from(dynamixel::XM430.goal_position.addr), 4)
            .unwrap(),
        goal_before,
        "held"
    );
    // Every reply lost: the hold fails as well, and both errors are reported.
    for _ in 0..(10 * ATTEMPTS) {
        emu.inject(Fault::NoReply);
    }
    let r = arm.move_to(&[0.0, 0.3, 0.0]);
    assert!(
        matches!(r, Err(armcal_hw::HwError::SafeStopFailed { .. })),
        "{r:?}"
    );
}

#[test]
fn a_target_outside_one_servo_s_tick_range_is_refused_before_any_step() {
    // Regression: q3 went from 2634 towards 1004 ticks (servo range 1400–2700) in steps until the
    // servo layer refused at 1395 ticks. The guarded arm knows the servos' ranges now.
    let emu = BusEmulator::start(Protocol::Feetech(Family::Sts), &[1, 2, 3]).unwrap();
    let mut mapping = so101_like_mapping(&[1, 2, 3]);
    mapping.joints[2].map.min_ticks = 1400;
    mapping.joints[2].map.max_ticks = 2700;
    for (id, ticks) in [(1u8, 2048u16), (2, 2048 + 652), (3, 2634)] {
        emu.set_registers(
            id,
            usize::from(feetech::reg::PRESENT_POSITION),
            &ticks.to_le_bytes(),
        );
        emu.set_registers(
            id,
            usize::from(feetech::reg::GOAL_POSITION),
            &ticks.to_le_bytes(),
        );
    }
    let arm = ServoArm::new(feetech_bus(&emu), mapping).unwrap();
    // The model allows ±2 rad on every joint; servo 3 allows only [−0.994, 1.0] rad.
    let mut arm = guarded_three_joints(arm);
    let (lo, hi) = (
        arm.limits().joints()[2].min_rad,
        arm.limits().joints()[2].max_rad,
    );
    assert!(
        (lo + 0.994).abs() < 1e-3 && (hi - 1.0).abs() < 1e-3,
        "{lo} {hi}"
    );
    let q = arm.read_joints().unwrap();
    let before = emu.requests();
    // 1004 ticks for q3, inside the model's limits.
    let target = [
        q[0],
        q[1],
        (1004.0 - 2048.0) / (4096.0 / std::f64::consts::TAU),
    ];
    let r = arm.move_to(&target);
    let text = format!("{}", r.as_ref().unwrap_err());
    assert!(
        matches!(r, Err(armcal_hw::HwError::OutsideLimits { joint: 2, .. })),
        "{text}"
    );
    assert!(text.starts_with("q3 target"), "{text}");
    assert_eq!(emu.requests(), before, "no step, not even a read, was sent");
    assert_eq!(
        emu.registers(3, usize::from(feetech::reg::GOAL_POSITION), 2)
            .unwrap(),
        2634u16.to_le_bytes()
    );
}
