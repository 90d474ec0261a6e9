//! The sphere pattern as a printable OpenSCAD model: a plate part (plate, posts, pegs and a mount; one
//! colour) and a spheres part (the spheres, each with a flat seat and a peg socket; the spheres' colour).
//!
//! The model frame is the pattern frame, in millimetres. Each sphere's flat seat sits on its post's
//! shoulder with the post's peg in the sphere's socket, so an assembled sphere's centre is exactly the
//! pattern description's `centres_mm` entry (the offsets the calibration uses): the seat is
//! [`SEAT_DEPTH_FRACTION`] of the radius below the centre, the socket [`PRINT_CLEARANCE_MM`] wider
//! than the peg and that much deeper. The plate lies below the lowest sphere; the mount hangs below the
//! plate, centred under the pattern origin, and [`PatternMount::tool_frame`] says where the pattern
//! frame sits relative to it.

use std::fmt::Write as _;

use crate::pattern::PatternSpec;

mod mount;

use mount::mount_modules;
pub use mount::{PatternMount, SO101_GRIPPER_FRAME_IN_FLANGE_MM};

/// Radial clearance between a peg and its socket, mm (also the socket's extra depth): a usual FDM
/// sliding fit, so a separately printed sphere goes on by hand and is glued.
pub const PRINT_CLEARANCE_MM: f64 = 0.2;
/// The seat (a flat cut off the sphere) lies this fraction of the radius below the centre: an 8.7 mm
/// flat on a 20 mm sphere, a base to print the sphere on and small enough that its post hides it from
/// most views. The band just above it (about 2 mm on a 20 mm sphere) overhangs more than 45°: print
/// it with supports from the bed, or accept a rougher band there, which the post also hides.
pub const SEAT_DEPTH_FRACTION: f64 = 0.9;
/// Peg diameter, mm (at most half the post's).
const PEG_DIAMETER_MM: f64 = 3.0;
/// Peg length, mm (at most half the seat depth).
const PEG_LENGTH_MM: f64 = 5.0;
/// Post diameter, mm (at most the seat's; thin, so posts hide little of the spheres).
const POST_DIAMETER_MM: f64 = 7.0;
/// Plate thickness, mm.
const PLATE_THICKNESS_MM: f64 = 6.0;
/// Gap between the lowest sphere's bottom and the plate, mm.
const PLATE_GAP_MM: f64 = 4.0;
/// Margin of the plate around the outermost post, mm.
const PLATE_MARGIN_MM: f64 = 14.0;
/// Facets around a sphere or post (OpenSCAD `$fn`): a 20 mm sphere's facets then lie within 0.012 mm
/// of the true sphere.
const FACETS: u32 = 64;
/// Extra overlap of touching solids in unions and cuts, mm (so no two faces coincide).
const EPS_MM: f64 = 0.01;

/// Which part of the model the SCAD file shows by default (its `part` variable; OpenSCAD's `-D` or
/// Customizer switches it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PatternPart {
    /// The plate, posts, pegs and mount (one colour).
    Plate,
    /// The spheres with their seats and sockets (the spheres' colour).
    Spheres,
    /// Both, assembled (a two-colour print, or a preview).
    All,
}

impl PatternPart {
    /// The name used in the SCAD file and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Plate => "plate",
            Self::Spheres => "spheres",
            Self::All => "all",
        }
    }
}

/// The sizes of the printed model, mm, in the pattern frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ScadGeometry {
    /// Sphere radius.
    pub radius_mm: f64,
    /// Depth of each sphere's seat below its centre.
    pub seat_depth_mm: f64,
    /// Seat (flat) diameter.
    pub seat_diameter_mm: f64,
    /// Post diameter.
    pub post_diameter_mm: f64,
    /// Peg diameter (the socket is `2 · PRINT_CLEARANCE_MM` wider).
    pub peg_diameter_mm: f64,
    /// Peg length (the socket is `PRINT_CLEARANCE_MM` deeper).
    pub peg_length_mm: f64,
    /// Top of the plate.
    pub plate_top_z: f64,
    /// Underside of the plate.
    pub plate_bottom_z: f64,
    /// Plate corner (x, y) and size (x, y).
    pub plate_xy: [f64; 4],
}

impl ScadGeometry {
    /// The model's sizes for a pattern.
    pub fn of(spec: &PatternSpec) -> Self {
        let r = spec.sphere_diameter_mm / 2.0;
        let seat_depth = SEAT_DEPTH_FRACTION * r;
        let seat_d = 2.0 * (r * r - seat_depth * seat_depth).sqrt();
        let post_d = POST_DIAMETER_MM.min(seat_d);
        let z_low = spec
            .centres_mm
            .iter()
            .map(|c| c[2])
            .fold(f64::INFINITY, f64::min);
        let plate_top = z_low - r - PLATE_GAP_MM;
        let (mut x0, mut x1, mut y0, mut y1) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for c in &spec.centres_mm {
            x0 = x0.min(c[0]);
            x1 = x1.max(c[0]);
            y0 = y0.min(c[1]);
            y1 = y1.max(c[1]);
        }
        let m = PLATE_MARGIN_MM;
        Self {
            radius_mm: r,
            seat_depth_mm: seat_depth,
            seat_diameter_mm: seat_d,
            post_diameter_mm: post_d,
            peg_diameter_mm: PEG_DIAMETER_MM.min(0.5 * post_d),
            peg_length_mm: PEG_LENGTH_MM.min(0.5 * seat_depth),
            plate_top_z: plate_top,
            plate_bottom_z: plate_top - PLATE_THICKNESS_MM,
            plate_xy: [x0 - m, y0 - m, x1 - x0 + 2.0 * m, y1 - y0 + 2.0 * m],
        }
    }
}

/// The pattern's OpenSCAD model with a flange mount, both parts shown (the model `armcal pattern`
/// wrote before parts and mounts were options).
pub fn pattern_openscad(spec: &PatternSpec) -> String {
    pattern_openscad_parts(spec, PatternPart::All, PatternMount::Flange)
}

/// The pattern's OpenSCAD model: modules `plate()` and `spheres()`, the chosen mount, and a `part`
/// variable (default `part`) choosing what is rendered; `spheres_layout = "print"` lays the spheres
/// seat-down in a row for a separate print.
pub fn pattern_openscad_parts(
    spec: &PatternSpec,
    part: PatternPart,
    mount: PatternMount,
) -> String {
    let g = ScadGeometry::of(spec);
    let mut s = String::new();
    header(&mut s, spec, &g, part, mount);
    spheres_module(&mut s, spec, &g);
    plate_module(&mut s, &g, mount);
    let _ = writeln!(
        s,
        "if (part == \"plate\" || part == \"all\") color(\"dimgray\") plate();"
    );
    let _ = writeln!(
        s,
        "if (part == \"spheres\" || part == \"all\") color(\"orange\") spheres();"
    );
    s
}

fn header(
    s: &mut String,
    spec: &PatternSpec,
    g: &ScadGeometry,
    part: PatternPart,
    m: PatternMount,
) {
    let _ = writeln!(
        s,
        "// armcal sphere pattern \"{}\" (generated; units mm), mount \"{}\"",
        spec.name,
        m.name()
    );
    let _ = writeln!(
        s,
        "// Parts: \"plate\" (plate, posts, pegs, mount: any dark colour) and \"spheres\" (the spheres' colour)."
    );
    let _ = writeln!(
        s,
        "// Two-colour print: export both parts in this frame and load them as one object; otherwise"
    );
    let _ = writeln!(
        s,
        "// print the spheres with spheres_layout = \"print\" and glue each on its post's peg."
    );
    let _ = writeln!(
        s,
        "// Pattern frame = model frame: an assembled sphere's centre is its centres_mm entry."
    );
    let _ = writeln!(s, "// Pattern frame and mount: {}.", m.tool_frame(spec));
    if let Some((pose, tool)) = m.nominal_pose(spec) {
        let [x, y, z] = pose.xyz_mm;
        let [r, p, w] = pose.rpy_deg;
        let [tx, ty, tz] = tool;
        let _ = writeln!(
            s,
            "// Nominal pattern file entries: flange_from_pattern = {{ xyz_mm = [{x:.3}, {y:.3}, {z:.3}], \
             rpy_deg = [{r:.1}, {p:.1}, {w:.1}] }}, tool_point_in_flange_mm = [{tx:.3}, {ty:.3}, {tz:.3}]"
        );
    }
    let _ = writeln!(
        s,
        "part = \"{}\"; // \"plate\", \"spheres\" or \"all\"",
        part.name()
    );
    let _ = writeln!(
        s,
        "spheres_layout = \"assembled\"; // or \"print\": seats down in a row"
    );
    let _ = writeln!(
        s,
        "clearance = {PRINT_CLEARANCE_MM:.3}; // radial peg clearance and extra socket depth"
    );
    let _ = writeln!(s, "sphere_d = {};", spec.sphere_diameter_mm);
    let _ = writeln!(
        s,
        "seat_depth = {}; // seat below each centre ({SEAT_DEPTH_FRACTION} r)",
        g.seat_depth_mm
    );
    let _ = writeln!(s, "post_d = {:.3};", g.post_diameter_mm);
    let _ = writeln!(s, "peg_d = {:.3};", g.peg_diameter_mm);
    let _ = writeln!(s, "peg_len = {:.3};", g.peg_length_mm);
    let _ = writeln!(s, "plate_top = {:.3};", g.plate_top_z);
    let _ = writeln!(s, "plate_bottom = {:.3};", g.plate_bottom_z);
    let centres: Vec<String> = spec
        .centres_mm
        .iter()
        .map(|c| format!("[{}, {}, {}]", c[0], c[1], c[2]))
        .collect();
    let _ = writeln!(s, "centres = [{}];", centres.join(", "));
    let _ = writeln!(s, "$fn = {FACETS};");
}

fn spheres_module(s: &mut String, spec: &PatternSpec, g: &ScadGeometry) {
    let r = g.radius_mm;
    let _ = writeln!(
        s,
        "// A sphere centred at the origin, its seat flat and peg socket below."
    );
    let _ = writeln!(s, "module seated_sphere() {{");
    let _ = writeln!(s, "  difference() {{");
    let _ = writeln!(s, "    sphere(d = sphere_d);");
    let _ = writeln!(
        s,
        "    translate([-{0:.3}, -{0:.3}, -{0:.3}]) cube([{1:.3}, {1:.3}, {0:.3} - seat_depth]);",
        r + 1.0,
        2.0 * r + 2.0
    );
    let _ = writeln!(
        s,
        "    translate([0, 0, -seat_depth - {EPS_MM}]) cylinder(d = peg_d + 2 * clearance, h = peg_len + clearance + {EPS_MM});"
    );
    let _ = writeln!(s, "  }}");
    let _ = writeln!(s, "}}");
    let spacing = spec.sphere_diameter_mm + 5.0;
    let _ = writeln!(s, "module spheres() {{");
    let _ = writeln!(s, "  for (i = [0 : len(centres) - 1])");
    let _ = writeln!(s, "    if (spheres_layout == \"print\")");
    let _ = writeln!(
        s,
        "      translate([i * {spacing:.3}, 0, seat_depth]) seated_sphere();"
    );
    let _ = writeln!(s, "    else");
    let _ = writeln!(s, "      translate(centres[i]) seated_sphere();");
    let _ = writeln!(s, "}}");
}

fn plate_module(s: &mut String, g: &ScadGeometry, mount: PatternMount) {
    let [px, py, sx, sy] = g.plate_xy;
    let _ = writeln!(
        s,
        "// A post from the plate up to the seat of the sphere centred at c, with its peg."
    );
    let _ = writeln!(s, "module post(c) {{");
    let _ = writeln!(
        s,
        "  translate([c[0], c[1], plate_top - {EPS_MM}]) cylinder(d = post_d, h = c[2] - seat_depth - plate_top + {EPS_MM});"
    );
    let _ = writeln!(
        s,
        "  translate([c[0], c[1], c[2] - seat_depth - {EPS_MM}]) cylinder(d = peg_d, h = peg_len + {EPS_MM});"
    );
    let _ = writeln!(s, "}}");
    mount_modules(s, mount);
    let _ = writeln!(s, "module plate() {{");
    let _ = writeln!(s, "  difference() {{");
    let _ = writeln!(s, "    union() {{");
    let _ = writeln!(
        s,
        "      translate([{px:.3}, {py:.3}, plate_bottom]) cube([{sx:.3}, {sy:.3}, plate_top - plate_bottom]);"
    );
    let _ = writeln!(s, "      for (c = centres) post(c);");
    let _ = writeln!(s, "      mount_body();");
    let _ = writeln!(s, "    }}");
    let _ = writeln!(s, "    mount_cut();");
    let _ = writeln!(s, "  }}");
    let _ = writeln!(s, "}}");
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The numbers of a SCAD assignment `name = [..];` or `name = x;` (brackets dropped).
    fn scad_numbers(scad: &str, name: &str) -> Vec<f64> {
        let key = format!("\n{name} = ");
        let Some(start) = scad.find(&key).map(|i| i + key.len()) else {
            return Vec::new();
        };
        let end = scad[start..].find(';').map_or(scad.len(), |e| start + e);
        scad[start..end]
            .split(|c: char| c == ',' || c == '[' || c == ']' || c.is_whitespace())
            .filter(|t| !t.is_empty())
            .map(|t| t.parse::<f64>().unwrap_or(f64::NAN))
            .collect()
    }

    /// A pattern unlike the default: other sizes, negative heights, more spheres.
    fn other_pattern() -> PatternSpec {
        PatternSpec {
            sphere_diameter_mm: 16.5,
            centres_mm: vec![
                [0.0, 0.0, -5.25],
                [41.125, 3.0, 12.0],
                [-7.0, 47.5, 27.0],
                [-39.0, -28.0, 3.5],
                [30.0, 58.0, 44.0],
                [66.0, 40.0, 20.0],
            ],
            ..PatternSpec::default()
        }
    }

    #[test]
    fn scad_sphere_centres_are_the_pattern_offsets() {
        for spec in [PatternSpec::default(), other_pattern()] {
            for mount in PatternMount::ALL {
                let scad = pattern_openscad_parts(&spec, PatternPart::All, mount);
                let flat: Vec<f64> = spec.centres_mm.iter().flatten().copied().collect();
                // Written exactly (shortest round-trip decimals), not rounded.
                assert_eq!(scad_numbers(&scad, "centres"), flat, "{}", mount.name());
                assert_eq!(
                    scad_numbers(&scad, "sphere_d"),
                    vec![spec.sphere_diameter_mm]
                );
                // Each sphere is placed at its centre, its seat `seat_depth` below it, and each post's
                // shoulder (the seat it carries) at the centre's height less the same `seat_depth`.
                assert!(scad.contains("translate(centres[i]) seated_sphere();"));
                assert!(scad.contains("cube([pocket") || mount != PatternMount::So101);
                assert!(
                    scad.contains("cylinder(d = post_d, h = c[2] - seat_depth - plate_top + 0.01)")
                );
                let r = spec.sphere_diameter_mm / 2.0;
                let seat = scad_numbers(&scad, "seat_depth");
                assert_eq!(seat, vec![SEAT_DEPTH_FRACTION * r]);
                let plate_top = scad_numbers(&scad, "plate_top");
                let lowest = spec
                    .centres_mm
                    .iter()
                    .map(|c| c[2])
                    .fold(f64::MAX, f64::min);
                assert!(plate_top.len() == 1 && plate_top[0] < lowest - seat[0]);
                assert_eq!(scad.matches('{').count(), scad.matches('}').count());
                assert_eq!(scad.matches('(').count(), scad.matches(')').count());
            }
        }
    }

    #[test]
    fn pattern_peg_fits_its_socket_with_the_clearance_inside_the_sphere() {
        for spec in [PatternSpec::default(), other_pattern()] {
            let g = ScadGeometry::of(&spec);
            let r = g.radius_mm;
            // The seat is a flat the post covers, the peg is thinner than the post, and the socket
            // (clearance deeper) stays inside the sphere, short of its centre.
            assert!(g.post_diameter_mm <= g.seat_diameter_mm + 1e-12);
            assert!(g.peg_diameter_mm + 2.0 * PRINT_CLEARANCE_MM < g.post_diameter_mm);
            let socket_top = -g.seat_depth_mm + g.peg_length_mm + PRINT_CLEARANCE_MM;
            assert!(socket_top < 0.0 && g.seat_depth_mm < r, "{g:?}");
            let scad = pattern_openscad(&spec);
            assert_eq!(scad_numbers(&scad, "clearance"), vec![PRINT_CLEARANCE_MM]);
            assert!(scad.contains("cylinder(d = peg_d + 2 * clearance, h = peg_len + clearance"));
        }
    }

    #[test]
    fn pattern_part_variable_and_mount_are_the_chosen_ones() {
        let spec = PatternSpec::default();
        for (part, name) in [
            (PatternPart::Plate, "plate"),
            (PatternPart::Spheres, "spheres"),
            (PatternPart::All, "all"),
        ] {
            let scad = pattern_openscad_parts(&spec, part, PatternMount::So101);
            assert!(scad.contains(&format!("\npart = \"{name}\";")), "{name}");
            assert!(scad.contains("module plate()") && scad.contains("module spheres()"));
        }
        let flange = pattern_openscad_parts(&spec, PatternPart::All, PatternMount::Flange);
        assert_eq!(flange.matches("cylinder(d = 5.500").count(), 4);
        let so101 = pattern_openscad_parts(&spec, PatternPart::All, PatternMount::So101);
        assert!(so101.contains("jaw_width = ") && !so101.contains("5.500"));
        let manus = pattern_openscad_parts(&spec, PatternPart::All, PatternMount::Manus);
        assert!(manus.contains("tab_thickness = "));
        assert_eq!(pattern_openscad(&spec), flange);
    }

    #[test]
    fn pattern_so101_mount_nominal_pose_is_the_gripper_frame_moved_out() {
        let spec = PatternSpec::default();
        assert_eq!(
            SO101_GRIPPER_FRAME_IN_FLANGE_MM,
            armcal_sim::bench::SO101_TIP_IN_FLANGE_MM
        );
        let Some((pose, tool)) = PatternMount::So101.nominal_pose(&spec) else {
            panic!("so101 has a nominal pose");
        };
        assert_eq!(tool, SO101_GRIPPER_FRAME_IN_FLANGE_MM);
        // The sleeve's floor (pattern z = plate_bottom) is the jaw's tip: the gripper frame.
        let g = ScadGeometry::of(&spec);
        let tip = pose.to_isometry() * nalgebra::Point3::new(0.0, 0.0, g.plate_bottom_z * 1e-3);
        let [x, y, z] = SO101_GRIPPER_FRAME_IN_FLANGE_MM;
        assert!((tip.coords * 1e3 - nalgebra::Vector3::new(x, y, z)).norm() < 1e-9);
        let Some((manus, _)) = PatternMount::Manus.nominal_pose(&spec) else {
            panic!("manus has a nominal pose");
        };
        assert_eq!(manus.xyz_mm, [0.0, 0.0, 30.0]);
        assert!(PatternMount::Flange.nominal_pose(&spec).is_none());
    }
}

/// The check of the generated SCAD by OpenSCAD itself (`tools/openscad/check.sh`): its committed
/// summary must describe what the generator writes today.
#[cfg(test)]
mod openscad_fixture {
    use super::*;

    /// How far a sphere centre measured in OpenSCAD's STL may lie from the description, mm: the
    /// sphere's vertices lie on the true sphere and STL keeps about 7 significant digits, so a few
    /// micrometres is rounding; anything more is a misplaced sphere or seat.
    const CENTRE_TOLERANCE_MM: f64 = 0.005;

    fn fnv1a64(bytes: &[u8]) -> String {
        let h = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        format!("{h:016x}")
    }

    fn points(v: &serde_json::Value) -> Vec<[f64; 3]> {
        v.as_array()
            .map(|a| {
                a.iter()
                    .map(|p| {
                        let c = |i: usize| p.get(i).and_then(serde_json::Value::as_f64);
                        [
                            c(0).unwrap_or(f64::NAN),
                            c(1).unwrap_or(f64::NAN),
                            c(2).unwrap_or(f64::NAN),
                        ]
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    fn max_error(measured: &[[f64; 3]], expected: &[[f64; 3]]) -> f64 {
        assert_eq!(measured.len(), expected.len());
        measured
            .iter()
            .zip(expected)
            .map(|(m, e)| {
                let d: f64 = (0..3).map(|i| (m[i] - e[i]).powi(2)).sum();
                d.sqrt()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn pattern_openscad_check_fixture_matches_the_generator() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/openscad/check.json"
        );
        let text = std::fs::read_to_string(path).unwrap_or_default();
        let summary: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        let files = summary["files"].as_array().cloned().unwrap_or_default();
        let spec = PatternSpec::default();
        for mount in PatternMount::ALL {
            let entry = files
                .iter()
                .find(|f| f["mount"] == mount.name())
                .unwrap_or_else(|| panic!("{path}: no entry for mount {}", mount.name()));
            let scad = pattern_openscad_parts(&spec, PatternPart::All, mount);
            assert_eq!(
                entry["scad_fnv1a64"].as_str(),
                Some(fnv1a64(scad.as_bytes()).as_str()),
                "the SCAD generator for mount {} changed since tools/openscad/check.sh last ran: re-run it",
                mount.name()
            );
            for part in ["plate", "spheres", "all"] {
                let p = &entry["parts"][part];
                assert_eq!(p["exit_code"], 0, "{} {part}", mount.name());
                assert_eq!(p["warnings_and_errors"].as_array().map(Vec::len), Some(0));
                // CGAL's own verdict on the rendered polyhedron: a 2-manifold.
                assert_eq!(p["cgal_simple"], "yes", "{} {part}", mount.name());
                assert_eq!(
                    p["is_volume"],
                    true,
                    "{} {part} is not a closed solid",
                    mount.name()
                );
                assert!(p["volume_mm3"].as_f64().is_some_and(|v| v > 0.0));
            }
            // The two parts share no volume: assembled, their volumes add up (to the STL's rounding).
            let volume = |part: &str| {
                entry["parts"][part]["volume_mm3"]
                    .as_f64()
                    .unwrap_or(f64::NAN)
            };
            let overlap_mm3 = volume("plate") + volume("spheres") - volume("all");
            assert!(
                overlap_mm3.abs() < 0.01,
                "{}: parts overlap by {overlap_mm3} mm³",
                mount.name()
            );
            let print = &entry["parts"]["spheres_print"];
            assert_eq!(
                print["is_volume"],
                true,
                "{} spheres (print layout)",
                mount.name()
            );
            assert_eq!(
                print["warnings_and_errors"].as_array().map(Vec::len),
                Some(0)
            );
            let bottoms: Vec<f64> = print["body_bottoms_z_mm"]
                .as_array()
                .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
                .unwrap_or_default();
            assert_eq!(bottoms.len(), spec.centres_mm.len());
            assert!(
                bottoms.iter().all(|z| z.abs() < CENTRE_TOLERANCE_MM),
                "{bottoms:?}"
            );
            let spheres = &entry["parts"]["spheres"];
            assert_eq!(
                spheres["bodies"].as_u64(),
                Some(spec.centres_mm.len() as u64)
            );
            let measured = points(&spheres["centres_mm"]);
            let err = max_error(&measured, &spec.centres_mm);
            assert!(
                err < CENTRE_TOLERANCE_MM,
                "{}: sphere centres off by {err} mm",
                mount.name()
            );
            let seats = points(&entry["parts"]["plate"]["seat_implied_centres_mm"]);
            let err = max_error(&seats, &spec.centres_mm);
            assert!(
                err < CENTRE_TOLERANCE_MM,
                "{}: seats off by {err} mm",
                mount.name()
            );
            assert_eq!(entry["parts"]["plate"]["bodies"].as_u64(), Some(1));
        }
    }
}
