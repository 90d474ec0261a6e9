//! The checks of a rig file's driver fields, each error naming the line and the field.

use toml::de::{DeTable, DeValue};

use super::{BusProtocol, FamilyName, RigFile};
use crate::openservo::MAX_POSITION_TICKS;

/// Highest top speed accepted, rad/s: three times the fastest hobby servo (≈ 10 rad/s unloaded); a
/// larger number is a typo, and turns every move into one jump.
pub const MAX_SPEED_RAD_S: f64 = 30.0;
/// Highest top acceleration accepted, rad/s²: a hobby servo reaches its top speed in no less than
/// a tenth of a second.
pub const MAX_ACCEL_RAD_S2: f64 = 100.0;
/// The baud rates of the Feetech STS/SCS baud register (0…7).
const FEETECH_BAUDS: [u32; 8] = [
    1_000_000, 500_000, 250_000, 128_000, 115_200, 76_800, 57_600, 38_400,
];
/// The baud rates of the Dynamixel X series' baud register.
const DYNAMIXEL_BAUDS: [u32; 8] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
];

/// A step of a path into the TOML document.
#[derive(Debug, Clone, Copy)]
pub(super) enum Key<'a> {
    Name(&'a str),
    Index(usize),
}

/// The line (1-based) of the value at `path`, or of the deepest part of it the file has.
pub(super) fn line_of(text: &str, path: &[Key]) -> usize {
    let Ok(doc) = DeTable::parse(text) else {
        return 1;
    };
    let root = DeValue::Table(doc.into_inner());
    let mut node = &root;
    let mut start = 0;
    for k in path {
        let next = match *k {
            Key::Name(n) => node.get(n),
            Key::Index(i) => node.get(i),
        };
        let Some(next) = next else { break };
        start = next.span().start;
        node = next.get_ref();
    }
    text[..start.min(text.len())].matches('\n').count() + 1
}

/// The ids and ticks a bus's servos can take: `(lowest id, highest id, highest ticks)`.
fn bus_ranges(rig: &RigFile) -> (u8, u8, i32) {
    match rig.bus.protocol {
        // 254 is the broadcast id.
        BusProtocol::Feetech => {
            let ticks = match rig.bus.family {
                Some(FamilyName::Scs) => 1023,
                _ => 4095,
            };
            (0, 253, ticks)
        }
        // 253 is reserved, 254 the broadcast id; position mode spans one turn.
        BusProtocol::Dynamixel => (0, 252, 4095),
        // 7-bit I²C addresses without the reserved 0x00–0x07 and 0x78–0x7F; 12-bit positions.
        BusProtocol::Openservo => (0x08, 0x77, i32::from(MAX_POSITION_TICKS)),
    }
}

/// Most ticks per radian of a joint's mapping (a 12-bit servo has ~650–1150; a geared one a few
/// thousand): beyond it one tick is no angle at all.
const MAX_TICKS_PER_RAD: f64 = 100_000.0;

/// Every driver field of `rig` (read from `text`), or the first wrong one: `(line, message)`.
pub(super) fn check(rig: &RigFile, text: &str) -> Result<(), (usize, String)> {
    use Key::{Index as I, Name as N};
    let at = |path: &[Key]| line_of(text, path);
    let limits = [
        (
            "max_speed_rad_s",
            rig.max_speed_rad_s,
            MAX_SPEED_RAD_S,
            "rad/s",
        ),
        (
            "max_accel_rad_s2",
            rig.max_accel_rad_s2,
            MAX_ACCEL_RAD_S2,
            "rad/s²",
        ),
    ];
    for (field, v, max, unit) in limits {
        if !(v.is_finite() && v > 0.0 && v <= max) {
            return Err((
                at(&[N(field)]),
                format!("{field} = {v}: must be positive and at most {max} {unit}"),
            ));
        }
    }
    let b = &rig.bus;
    let bauds: &[u32] = match b.protocol {
        BusProtocol::Feetech => &FEETECH_BAUDS,
        BusProtocol::Dynamixel => &DYNAMIXEL_BAUDS,
        BusProtocol::Openservo => &[],
    };
    if !bauds.is_empty() && !bauds.contains(&b.baud) {
        return Err((
            at(&[N("bus"), N("baud")]),
            format!(
                "bus.baud = {}: not a rate of this bus (one of {bauds:?})",
                b.baud
            ),
        ));
    }
    if b.family.is_some() && b.protocol != BusProtocol::Feetech {
        return Err((
            at(&[N("bus"), N("family")]),
            "bus.family: only a feetech bus has a family".into(),
        ));
    }
    if b.write_seek_limits && b.protocol != BusProtocol::Openservo {
        return Err((
            at(&[N("bus"), N("write_seek_limits")]),
            "bus.write_seek_limits: only OpenServo boards have seek limits".into(),
        ));
    }
    if rig.servo_table.is_some() && b.protocol != BusProtocol::Openservo {
        return Err((
            at(&[N("servo_table")]),
            "servo_table: a Manus servo table describes OpenServo boards (protocol = \"openservo\")"
                .into(),
        ));
    }
    let (id_lo, id_hi, max_ticks) = bus_ranges(rig);
    for (i, j) in rig.joints.iter().enumerate() {
        let here = |field: &str| at(&[N("joints"), I(i), N(field)]);
        let map = |field: &str| at(&[N("joints"), I(i), N("map"), N(field)]);
        if !(id_lo..=id_hi).contains(&j.id) {
            return Err((
                here("id"),
                format!(
                    "joints[{i}].id = {}: not in {id_lo}..={id_hi} on this bus",
                    j.id
                ),
            ));
        }
        let m = &j.map;
        for (field, v) in [("min_ticks", m.min_ticks), ("max_ticks", m.max_ticks)] {
            if !(0..=max_ticks).contains(&v) {
                return Err((
                    map(field),
                    format!("joints[{i}].map.{field} = {v}: not in 0..={max_ticks} on this bus"),
                ));
            }
        }
        if m.min_ticks >= m.max_ticks {
            return Err((
                map("max_ticks"),
                format!(
                    "joints[{i}].map: min_ticks = {} is not below max_ticks = {}",
                    m.min_ticks, m.max_ticks
                ),
            ));
        }
        let span = f64::from(max_ticks);
        if !(m.zero_ticks.is_finite() && (-span..=2.0 * span).contains(&m.zero_ticks)) {
            return Err((
                map("zero_ticks"),
                format!(
                    "joints[{i}].map.zero_ticks = {}: not in {}..={} on this bus",
                    m.zero_ticks,
                    -span,
                    2.0 * span
                ),
            ));
        }
        if !(m.ticks_per_rad.is_finite()
            && m.ticks_per_rad > 0.0
            && m.ticks_per_rad <= MAX_TICKS_PER_RAD)
        {
            return Err((
                map("ticks_per_rad"),
                format!(
                    "joints[{i}].map.ticks_per_rad = {}: must be positive, at most {MAX_TICKS_PER_RAD}",
                    m.ticks_per_rad
                ),
            ));
        }
        if let Some(k) = rig.joints[..i].iter().position(|o| o.id == j.id) {
            return Err((
                here("id"),
                format!(
                    "joints[{i}].id = {}: servo id used twice (joints[{k}])",
                    j.id
                ),
            ));
        }
    }
    if let Some(g) = &rig.gripper {
        let here = |field: &str| at(&[N("gripper"), N(field)]);
        if !(id_lo..=id_hi).contains(&g.id) || rig.joints.iter().any(|j| j.id == g.id) {
            return Err((
                here("id"),
                format!(
                    "gripper.id = {}: not in {id_lo}..={id_hi}, or a joint's id",
                    g.id
                ),
            ));
        }
        for (field, v) in [
            ("open_ticks", g.open_ticks),
            ("closed_ticks", g.closed_ticks),
        ] {
            if !(0..=max_ticks).contains(&v) {
                return Err((
                    here(field),
                    format!("gripper.{field} = {v}: not in 0..={max_ticks} on this bus"),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn lines_of_nested_fields_and_array_entries() {
        let text = "a = 1\n[bus]\nbaud = 0\n\n[[joints]]\nid = 1\n\n[[joints]]\nid = 2\nmap = { min_ticks = 3 }\n";
        use Key::{Index as I, Name as N};
        assert_eq!(line_of(text, &[N("a")]), 1);
        assert_eq!(line_of(text, &[N("bus"), N("baud")]), 3);
        assert_eq!(line_of(text, &[N("joints"), I(1), N("id")]), 9);
        assert_eq!(
            line_of(text, &[N("joints"), I(1), N("map"), N("min_ticks")]),
            10
        );
        // A field the file does not have: the line of the deepest part it has.
        assert_eq!(
            line_of(text, &[N("joints"), I(1), N("map"), N("max_ticks")]),
            10
        );
    }

    /// Load `text` as `<tmp>/rig.toml` (with a `servos.yaml` beside it); the error message.
    fn load_error(name: &str, text: &str, servos_yaml: &str) -> String {
        let dir =
            std::env::temp_dir().join(format!("armcal-rig-check-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("servos.yaml"), servos_yaml).unwrap();
        let path = dir.join("rig.toml");
        std::fs::write(&path, text).unwrap();
        let r = RigFile::load(&path);
        std::fs::remove_dir_all(&dir).unwrap();
        match r {
            Ok(_) => String::new(),
            Err(e) => e.to_string(),
        }
    }

    const MANUS_SERVOS: &str =
        "motors:\n  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}\n";

    #[test]
    fn bad_driver_fields_are_refused_naming_the_file_the_line_and_the_field() {
        let rig = super::super::tests::RIG;
        let cases: [(&str, String, &str); 11] = [
            (
                "speed",
                format!("max_speed_rad_s = 1e308\n{rig}"),
                "line 1: max_speed_rad_s = 100000000",
            ),
            (
                "nan",
                format!("max_speed_rad_s = nan\n{rig}"),
                "line 1: max_speed_rad_s = NaN",
            ),
            (
                "accel",
                format!("max_accel_rad_s2 = -1.0\n{rig}"),
                "line 1: max_accel_rad_s2 = -1",
            ),
            (
                "baud",
                rig.replace(
                    "port = \"/dev/ttyUSB0\"",
                    "port = \"/dev/ttyUSB0\"\nbaud = 0",
                ),
                "line 5: bus.baud = 0: not a rate",
            ),
            (
                "baud2",
                rig.replace(
                    "port = \"/dev/ttyUSB0\"",
                    "port = \"/dev/ttyUSB0\"\nbaud = 1000001",
                ),
                "bus.baud = 1000001",
            ),
            (
                "id",
                rig.replace("id = 2", "id = 254"),
                "line 19: joints[1].id = 254: not in 0..=253",
            ),
            (
                "ticks",
                rig.replace(
                    "direction = \"reverse\", ticks_per_rad = 651.9, min_ticks = 0",
                    "direction = \"reverse\", ticks_per_rad = 651.9, min_ticks = 4095",
                ),
                "line 20: joints[1].map: min_ticks = 4095 is not below max_ticks = 4095",
            ),
            (
                "range",
                rig.replace(
                    "max_ticks = 4095 }\n\n[[joints]]",
                    "max_ticks = 5000 }\n\n[[joints]]",
                ),
                "line 16: joints[0].map.max_ticks = 5000: not in 0..=4095",
            ),
            (
                "table",
                format!("servo_table = \"servos.yaml\"\n{rig}"),
                "line 1: servo_table: give either",
            ),
            (
                "seek",
                rig.replace(
                    "port = \"/dev/ttyUSB0\"",
                    "port = \"/dev/ttyUSB0\"\nwrite_seek_limits = true",
                ),
                "line 5: bus.write_seek_limits: only OpenServo",
            ),
            (
                "family",
                rig.replace(
                    "protocol = \"feetech\"",
                    "protocol = \"dynamixel\"\nfamily = \"sts\"",
                ),
                "line 4: bus.family",
            ),
        ];
        for (name, text, want) in cases {
            let e = load_error(name, &text, MANUS_SERVOS);
            assert!(e.contains("rig.toml") && e.contains(want), "{name}: {e}");
        }
    }

    #[test]
    fn an_openservo_rig_reads_its_servo_table_from_the_manus_yaml() {
        let rig = super::super::tests::RIG;
        let start = rig.find("[[joints]]").unwrap();
        let manus = format!(
            "servo_table = \"servos.yaml\"\n{}",
            rig[..start].replace("protocol = \"feetech\"", "protocol = \"openservo\"")
        );
        let dir = std::env::temp_dir().join(format!("armcal-rig-manus-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("servos.yaml"), MANUS_SERVOS).unwrap();
        std::fs::write(dir.join("rig.toml"), &manus).unwrap();
        let loaded = RigFile::load(&dir.join("rig.toml")).unwrap();
        assert_eq!(loaded.joints.len(), 1);
        assert_eq!(loaded.joints[0].id, 0x11);
        assert_eq!(loaded.joints[0].map.ticks_from_rad(0, 0.5).unwrap(), 2797);
        // A table entry out of the 12-bit range names the YAML file and its line.
        std::fs::write(
            dir.join("servos.yaml"),
            MANUS_SERVOS.replace("3920", "4200"),
        )
        .unwrap();
        let e = RigFile::load(&dir.join("rig.toml"))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("servos.yaml: line 2: motors[0].max = 4200"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
        // A servo table on a serial bus, and an I²C address out of range inline.
        let e = load_error(
            "serial-table",
            &format!("servo_table = \"servos.yaml\"\n{}", &rig[..start]),
            MANUS_SERVOS,
        );
        assert!(
            e.contains("line 1: servo_table: a Manus servo table describes OpenServo"),
            "{e}"
        );
        let inline = rig.replace("protocol = \"feetech\"", "protocol = \"openservo\"");
        let e = load_error("i2c-id", &inline, MANUS_SERVOS);
        assert!(e.contains("joints[0].id = 1: not in 8..=119"), "{e}");
    }
}
