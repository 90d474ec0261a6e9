//! The mounts under the pattern's plate, and where each puts the pattern frame.

use std::fmt::Write as _;

use super::{EPS_MM, ScadGeometry};
use crate::pattern::{PatternSpec, PoseMmDeg};

/// Flange bolt circle (ISO 9409-1-31.5-4-M5 style small flange), mm.
const FLANGE_BOLT_CIRCLE_MM: f64 = 31.5;
/// Bolt hole diameter for M5 with clearance, mm.
const BOLT_HOLE_MM: f64 = 5.5;
/// SO-101 fixed-jaw sleeve: jaw thickness (closing direction) and width at the sleeve, mm. Not measured
/// on an arm: placeholders to set from calipers (the sleeve's pocket adds the clearance and slack).
const SO101_JAW_THICKNESS_MM: f64 = 10.0;
/// See [`SO101_JAW_THICKNESS_MM`].
const SO101_JAW_WIDTH_MM: f64 = 20.0;
/// How far the fixed jaw's tip goes into the sleeve, mm.
const SO101_SLEEVE_DEPTH_MM: f64 = 20.0;
/// Slack of the sleeve's pocket over the jaw on each side, mm: the clamp screws press the jaw against
/// the opposite wall, so a jaw a little off the placeholder size still fits.
const SO101_SLACK_MM: f64 = 1.0;
/// Wall of the sleeve, mm.
const SO101_WALL_MM: f64 = 3.0;
/// Pilot hole for an M3 clamp screw cutting its thread in the plastic, mm.
const M3_PILOT_MM: f64 = 2.5;
/// The SO-101's gripper frame (the URDF's `gripper_frame_joint`, `gripper_frame_link` in
/// `gripper_link`, the model's flange): translation mm, rotation rpy degrees.
pub const SO101_GRIPPER_FRAME_IN_FLANGE_MM: [f64; 3] = [-7.9, -0.218121, -98.1274];
/// Rotation of the SO-101's gripper frame in its flange, rpy degrees (z out of the jaws).
const SO101_GRIPPER_FRAME_RPY_DEG: [f64; 3] = [0.0, 180.0, 0.0];

/// Manus grip tab (held between the gripper's jaws): thickness, width and length, mm. Not measured on
/// an arm: placeholders to set to the jaws' opening and finger size.
const MANUS_TAB_THICKNESS_MM: f64 = 6.0;
/// See [`MANUS_TAB_THICKNESS_MM`].
const MANUS_TAB_WIDTH_MM: f64 = 20.0;
/// See [`MANUS_TAB_THICKNESS_MM`].
const MANUS_TAB_LENGTH_MM: f64 = 15.0;
/// Where the Manus jaws' tips (the tab's stop) are assumed along the flange's z, mm: not measured,
/// chosen so the default pattern's nominal pose is the Manus bench's (30 mm above the flange).
const MANUS_STOP_IN_FLANGE_MM: f64 = 10.0;

/// How the pattern is fixed to the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PatternMount {
    /// Four M5 holes on a 31.5 mm bolt circle and a 20 mm centring recess (a small ISO-style flange).
    Flange,
    /// A sleeve over the SO-101's fixed jaw with two M3 clamp screws (parametric: see the SCAD file).
    So101,
    /// A tab for the Manus gripper to hold, its root a stop for the jaws' tips (parametric).
    Manus,
    /// A plain plate (glue or strap it on).
    None,
}

impl PatternMount {
    /// Every mount, in the order the docs list them.
    pub const ALL: [PatternMount; 4] = [Self::Flange, Self::So101, Self::Manus, Self::None];

    /// The name used in the SCAD file and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Flange => "flange",
            Self::So101 => "so101",
            Self::Manus => "manus",
            Self::None => "none",
        }
    }

    /// Where the pattern frame sits relative to the mount, in words (for the SCAD file and the CLI).
    pub fn tool_frame(self, spec: &PatternSpec) -> String {
        let g = ScadGeometry::of(spec);
        let stop = -g.plate_bottom_z;
        match self {
            Self::Flange => format!(
                "the flange face is the plate's underside, z = {:.3} mm in the pattern frame; the \
                 flange centre is the pattern's z axis, pattern x and y along the bolt-circle diagonals",
                g.plate_bottom_z
            ),
            Self::So101 => format!(
                "the fixed jaw's tip touches the sleeve's floor (the plate's underside) at pattern \
                 (0, 0, {:.3}) mm; pattern +z points out of the jaw along the gripper, x across the jaw \
                 (the closing direction), y along its width. Nominally the pattern frame is the \
                 gripper frame moved {stop:.1} mm along its z; the fixed jaw's centre lies a few mm \
                 to its side of the gripper frame (not measured: the calibration's tool parameters \
                 take it up)",
                g.plate_bottom_z
            ),
            Self::Manus => format!(
                "the gripper holds the tab with its jaws' tips against the tab's root (the plate's \
                 underside, pattern z = {:.3} mm); pattern +z points out of the gripper, x across the \
                 tab (the closing direction). Nominally the jaws' tips are {MANUS_STOP_IN_FLANGE_MM:.0} mm \
                 along the flange's z (not measured)",
                g.plate_bottom_z
            ),
            Self::None => format!(
                "no mount: the plate's underside is z = {:.3} mm in the pattern frame",
                g.plate_bottom_z
            ),
        }
    }

    /// The nominal `flange_from_pattern` and tool point (in the flange frame, mm) this mount gives the
    /// pattern on its arm's built-in model; `None` for a flange or no mount (it depends on the arm).
    pub fn nominal_pose(self, spec: &PatternSpec) -> Option<(PoseMmDeg, [f64; 3])> {
        let stop = -ScadGeometry::of(spec).plate_bottom_z;
        match self {
            Self::So101 => {
                let [x, y, z] = SO101_GRIPPER_FRAME_IN_FLANGE_MM;
                // The gripper frame's z is the flange's −z (rpy 0, 180°, 0).
                Some((
                    PoseMmDeg {
                        xyz_mm: [x, y, z - stop],
                        rpy_deg: SO101_GRIPPER_FRAME_RPY_DEG,
                    },
                    SO101_GRIPPER_FRAME_IN_FLANGE_MM,
                ))
            }
            Self::Manus => Some((
                PoseMmDeg {
                    xyz_mm: [0.0, 0.0, MANUS_STOP_IN_FLANGE_MM + stop],
                    rpy_deg: [0.0, 0.0, 0.0],
                },
                [0.0, 0.0, 0.0],
            )),
            Self::Flange | Self::None => None,
        }
    }
}

/// The SCAD modules `mount_body()` (added to the plate) and `mount_cut()` (cut from it).
pub(super) fn mount_modules(s: &mut String, mount: PatternMount) {
    match mount {
        PatternMount::Flange => {
            let _ = writeln!(
                s,
                "// Flange mount: four M5 holes on a {FLANGE_BOLT_CIRCLE_MM} mm bolt circle and a centring recess."
            );
            let _ = writeln!(s, "module mount_body() {{}}");
            let _ = writeln!(s, "module mount_cut() {{");
            for k in 0..4 {
                let a = (45.0 + 90.0 * f64::from(k)).to_radians();
                let (bx, by) = (
                    0.5 * FLANGE_BOLT_CIRCLE_MM * a.cos(),
                    0.5 * FLANGE_BOLT_CIRCLE_MM * a.sin(),
                );
                let _ = writeln!(
                    s,
                    "  translate([{bx:.3}, {by:.3}, plate_bottom - 1]) cylinder(d = {BOLT_HOLE_MM:.3}, h = plate_top - plate_bottom + 2);"
                );
            }
            let _ = writeln!(
                s,
                "  translate([0, 0, plate_bottom - {EPS_MM}]) cylinder(d = 20.0, h = 2.0);"
            );
            let _ = writeln!(s, "}}");
        }
        PatternMount::So101 => {
            let _ = writeln!(
                s,
                "// SO-101 mount: a sleeve over the fixed jaw's tip, two M3 screws clamp it. The jaw sizes are"
            );
            let _ = writeln!(
                s,
                "// placeholders, not measured: set them from calipers where the sleeve sits."
            );
            let _ = writeln!(
                s,
                "jaw_thickness = {SO101_JAW_THICKNESS_MM:.3}; // along pattern x (the closing direction)"
            );
            let _ = writeln!(s, "jaw_width = {SO101_JAW_WIDTH_MM:.3}; // along pattern y");
            let _ = writeln!(s, "sleeve_depth = {SO101_SLEEVE_DEPTH_MM:.3};");
            let _ = writeln!(
                s,
                "sleeve_slack = {SO101_SLACK_MM:.3}; // per side, taken up by the clamp screws"
            );
            let _ = writeln!(s, "sleeve_wall = {SO101_WALL_MM:.3};");
            let _ = writeln!(
                s,
                "pocket = [jaw_thickness + 2 * (clearance + sleeve_slack), jaw_width + 2 * (clearance + sleeve_slack)];"
            );
            let _ = writeln!(s, "module mount_body() {{");
            let _ = writeln!(
                s,
                "  translate([-pocket[0] / 2 - sleeve_wall, -pocket[1] / 2 - sleeve_wall, plate_bottom - sleeve_depth])"
            );
            let _ = writeln!(
                s,
                "    cube([pocket[0] + 2 * sleeve_wall, pocket[1] + 2 * sleeve_wall, sleeve_depth + {EPS_MM}]);"
            );
            let _ = writeln!(s, "}}");
            let _ = writeln!(s, "module mount_cut() {{");
            let _ = writeln!(
                s,
                "  translate([-pocket[0] / 2, -pocket[1] / 2, plate_bottom - sleeve_depth - 1]) cube([pocket[0], pocket[1], sleeve_depth + 1]);"
            );
            let _ = writeln!(s, "  for (f = [1 / 3, 2 / 3])");
            let _ = writeln!(
                s,
                "    translate([-pocket[0] / 2 - sleeve_wall - 1, 0, plate_bottom - f * sleeve_depth]) rotate([0, 90, 0]) cylinder(d = {M3_PILOT_MM:.3}, h = sleeve_wall + 2);"
            );
            let _ = writeln!(s, "}}");
        }
        PatternMount::Manus => {
            let _ = writeln!(
                s,
                "// Manus mount: a tab the gripper holds, its root a stop for the jaws' tips. The sizes are"
            );
            let _ = writeln!(
                s,
                "// placeholders, not measured: the jaws' opening, the fingers' width and length."
            );
            let _ = writeln!(
                s,
                "tab_thickness = {MANUS_TAB_THICKNESS_MM:.3}; // along pattern x (the closing direction)"
            );
            let _ = writeln!(s, "tab_width = {MANUS_TAB_WIDTH_MM:.3}; // along pattern y");
            let _ = writeln!(s, "tab_length = {MANUS_TAB_LENGTH_MM:.3};");
            let _ = writeln!(s, "module mount_body() {{");
            let _ = writeln!(
                s,
                "  translate([-tab_thickness / 2, -tab_width / 2, plate_bottom - tab_length]) cube([tab_thickness, tab_width, tab_length + {EPS_MM}]);"
            );
            let _ = writeln!(s, "}}");
            let _ = writeln!(s, "module mount_cut() {{}}");
        }
        PatternMount::None => {
            let _ = writeln!(s, "// No mount: a plain plate.");
            let _ = writeln!(s, "module mount_body() {{}}");
            let _ = writeln!(s, "module mount_cut() {{}}");
        }
    }
}
