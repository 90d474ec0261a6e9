//! The sphere pattern fixed to the robot's tool: its geometry, colour and mount, read from TOML.
//!
//! File units are millimetres and degrees (`_mm`, `_deg`); the accessors return metres and radians.
//! The printable model of a pattern is [`crate::pattern_scad`].
//!
//! ```toml
//! name = "armcal-5"
//! sphere_diameter_mm = 20.0
//! centres_mm = [[0, 0, 0], [47, -3, 10], [-1, 51, 22], [-44, -30, 34], [35, 54, 46]]
//! [colour]
//! hue_min_deg = 5.0
//! hue_max_deg = 45.0
//! saturation_min = 0.45
//! value_min = 0.12
//! [flange_from_pattern]
//! xyz_mm = [0, 0, 30]
//! rpy_deg = [0, 0, 0]
//! ```

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::VisionError;

/// Two sphere centres closer than this many diameters would touch or merge in most views.
const MIN_CENTRE_SEPARATION_DIAMETERS: f64 = 1.5;
/// Largest sphere, offset or tool point of a pattern, millimetres (a metre: far beyond a flange's reach).
const MAX_PATTERN_MM: f64 = 1000.0;
/// Most spheres in a pattern (the correspondence search is combinatorial).
const MAX_SPHERES: usize = 16;
/// Pairwise distances closer than this (mm) make the correspondence search ambiguous.
const MIN_DISTANCE_DIFFERENCE_MM: f64 = 3.0;

/// A colour range in HSV (hue in degrees, wrapping through 0; saturation and value in 0..1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HsvRange {
    /// Lowest hue, degrees (may be greater than `hue_max_deg` for a range through red at 0°).
    pub hue_min_deg: f64,
    /// Highest hue, degrees.
    pub hue_max_deg: f64,
    /// Lowest saturation (0..1).
    pub saturation_min: f64,
    /// Lowest value (brightness, 0..1).
    pub value_min: f64,
}

impl HsvRange {
    /// The orange of common PLA filament, under indoor light.
    pub fn orange() -> Self {
        Self {
            hue_min_deg: 5.0,
            hue_max_deg: 45.0,
            saturation_min: 0.45,
            value_min: 0.12,
        }
    }

    /// Whether an HSV colour (hue degrees, saturation and value 0..1) lies in the range.
    pub fn contains(&self, hue_deg: f64, saturation: f64, value: f64) -> bool {
        if saturation < self.saturation_min || value < self.value_min {
            return false;
        }
        if self.hue_min_deg <= self.hue_max_deg {
            hue_deg >= self.hue_min_deg && hue_deg <= self.hue_max_deg
        } else {
            hue_deg >= self.hue_min_deg || hue_deg <= self.hue_max_deg
        }
    }
}

/// A rigid transform as written in files: translation in millimetres, roll–pitch–yaw in degrees
/// (`R = Rz(yaw)·Ry(pitch)·Rx(roll)`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseMmDeg {
    /// Translation, millimetres.
    pub xyz_mm: [f64; 3],
    /// Roll, pitch, yaw, degrees.
    pub rpy_deg: [f64; 3],
}

impl PoseMmDeg {
    /// The transform in SI units.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.xyz_mm;
        let [r, p, yaw] = self.rpy_deg;
        Isometry3::from_parts(
            Translation3::new(x * 1e-3, y * 1e-3, z * 1e-3),
            UnitQuaternion::from_euler_angles(r.to_radians(), p.to_radians(), yaw.to_radians()),
        )
    }
}

/// The sphere pattern: identical spheres at known centres in the pattern frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatternSpec {
    /// A name for reports.
    pub name: String,
    /// Sphere diameter, millimetres.
    pub sphere_diameter_mm: f64,
    /// Sphere centres in the pattern frame, millimetres (their number is the number of spheres).
    pub centres_mm: Vec<[f64; 3]>,
    /// The colour of the spheres.
    pub colour: HsvRange,
    /// Where the pattern frame sits on the robot's flange.
    pub flange_from_pattern: PoseMmDeg,
    /// The tool point (TCP) in the flange frame, millimetres (default: the flange centre).
    #[serde(default)]
    pub tool_point_in_flange_mm: [f64; 3],
}

impl Default for PatternSpec {
    /// Five 20 mm orange spheres at five heights on a 110 mm plate: every pairwise distance is
    /// different, so the correspondence of identical spheres is unique.
    fn default() -> Self {
        Self {
            name: "armcal-5".to_owned(),
            sphere_diameter_mm: 20.0,
            centres_mm: vec![
                [0.0, 0.0, 0.0],
                [47.0, -3.0, 10.0],
                [-1.0, 51.0, 22.0],
                [-44.0, -30.0, 34.0],
                [35.0, 54.0, 46.0],
            ],
            colour: HsvRange::orange(),
            flange_from_pattern: PoseMmDeg {
                xyz_mm: [0.0, 0.0, 30.0],
                rpy_deg: [0.0, 0.0, 0.0],
            },
            tool_point_in_flange_mm: [0.0, 0.0, 0.0],
        }
    }
}

impl PatternSpec {
    /// Parses a pattern from TOML text; `path` names the source in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, VisionError> {
        let spec: Self = toml::from_str(text).map_err(|e| VisionError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        spec.validate().map_err(|message| VisionError::Parse {
            path: path.to_owned(),
            message,
        })?;
        Ok(spec)
    }

    /// Reads a pattern file.
    pub fn load(path: &Path) -> Result<Self, VisionError> {
        let text = std::fs::read_to_string(path).map_err(VisionError::io(path))?;
        Self::from_toml_str(&text, path)
    }

    /// The pattern as TOML text.
    pub fn to_toml_string(&self) -> Result<String, VisionError> {
        toml::to_string(self).map_err(|e| VisionError::Parse {
            path: Path::new("<pattern>").to_owned(),
            message: e.to_string(),
        })
    }

    /// Checks the geometry; the message says what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let d = self.sphere_diameter_mm;
        if !(d.is_finite() && d > 0.0) {
            return Err(format!("sphere_diameter_mm must be positive, got {d}"));
        }
        if self.centres_mm.len() < 4 {
            return Err(format!(
                "need at least 4 spheres, got {}",
                self.centres_mm.len()
            ));
        }
        if d > MAX_PATTERN_MM {
            return Err(format!(
                "sphere_diameter_mm = {d} is out of range (at most {MAX_PATTERN_MM})"
            ));
        }
        if self.centres_mm.len() > MAX_SPHERES {
            return Err(format!(
                "centres_mm: {} spheres (at most {MAX_SPHERES})",
                self.centres_mm.len()
            ));
        }
        let within = |key: &str, values: &[f64], max: f64| -> Result<(), String> {
            match values.iter().find(|v| !(v.is_finite() && v.abs() <= max)) {
                Some(v) => Err(format!(
                    "{key} = {v} is out of range (a finite number, at most ±{max})"
                )),
                None => Ok(()),
            }
        };
        let centres: Vec<f64> = self.centres_mm.iter().flatten().copied().collect();
        within("centres_mm", &centres, MAX_PATTERN_MM)?;
        within(
            "tool_point_in_flange_mm",
            &self.tool_point_in_flange_mm,
            MAX_PATTERN_MM,
        )?;
        within(
            "flange_from_pattern.xyz_mm",
            &self.flange_from_pattern.xyz_mm,
            MAX_PATTERN_MM,
        )?;
        within(
            "flange_from_pattern.rpy_deg",
            &self.flange_from_pattern.rpy_deg,
            360.0,
        )?;
        let c = &self.colour;
        for (key, v, max) in [
            ("colour.hue_min_deg", c.hue_min_deg, 360.0),
            ("colour.hue_max_deg", c.hue_max_deg, 360.0),
            ("colour.saturation_min", c.saturation_min, 1.0),
            ("colour.value_min", c.value_min, 1.0),
        ] {
            if !(0.0..=max).contains(&v) {
                return Err(format!("{key} = {v} is out of range (0 to {max})"));
            }
        }
        let c = self.centres();
        let mut distances = Vec::new();
        for i in 0..c.len() {
            for j in i + 1..c.len() {
                let dist_mm = (c[i] - c[j]).norm() * 1e3;
                if dist_mm < MIN_CENTRE_SEPARATION_DIAMETERS * d {
                    return Err(format!(
                        "spheres {i} and {j} are only {dist_mm:.1} mm apart"
                    ));
                }
                distances.push(dist_mm);
            }
        }
        distances.sort_by(f64::total_cmp);
        if distances
            .windows(2)
            .any(|w| w[1] - w[0] < MIN_DISTANCE_DIFFERENCE_MM)
        {
            return Err(
                "two pairwise sphere distances are (nearly) equal: the pattern is \
                        symmetric and the correspondence ambiguous"
                    .to_owned(),
            );
        }
        Ok(())
    }

    /// Number of spheres.
    pub fn sphere_count(&self) -> usize {
        self.centres_mm.len()
    }

    /// Sphere radius, metres.
    pub fn radius(&self) -> f64 {
        self.sphere_diameter_mm * 0.5e-3
    }

    /// Sphere centres in the pattern frame, metres.
    pub fn centres(&self) -> Vec<Point3<f64>> {
        self.centres_mm
            .iter()
            .map(|&[x, y, z]| Point3::new(x, y, z) * 1e-3)
            .collect()
    }

    /// The pattern frame in the flange frame.
    pub fn flange_from_pattern(&self) -> Isometry3<f64> {
        self.flange_from_pattern.to_isometry()
    }

    /// The tool point in the flange frame, metres.
    pub fn tool_point_in_flange(&self) -> Point3<f64> {
        let [x, y, z] = self.tool_point_in_flange_mm;
        Point3::new(x, y, z) * 1e-3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_pattern_is_valid_and_round_trips_through_toml() {
        let spec = PatternSpec::default();
        assert_eq!(spec.validate(), Ok(()));
        let text = spec.to_toml_string().unwrap_or_default();
        let back = PatternSpec::from_toml_str(&text, Path::new("mem")).ok();
        assert_eq!(back, Some(spec));
    }

    #[test]
    fn symmetric_pattern_is_refused() {
        let spec = PatternSpec {
            centres_mm: vec![
                [0.0, 0.0, 0.0],
                [50.0, 0.0, 0.0],
                [50.0, 50.0, 0.0],
                [0.0, 50.0, 0.0],
            ],
            ..PatternSpec::default()
        };
        let err = spec.validate();
        assert!(
            err.as_ref().is_err_and(|m| m.contains("symmetric")),
            "{err:?}"
        );
    }

    #[test]
    fn toml_errors_name_the_file() {
        let err = PatternSpec::from_toml_str("sphere_diameter_mm = 'x'", Path::new("p.toml"));
        assert!(
            matches!(err, Err(VisionError::Parse { ref path, .. }) if path == Path::new("p.toml"))
        );
    }

    #[test]
    fn hue_range_wraps_through_red() {
        let r = HsvRange {
            hue_min_deg: 350.0,
            hue_max_deg: 10.0,
            saturation_min: 0.3,
            value_min: 0.1,
        };
        assert!(
            r.contains(355.0, 0.8, 0.8) && r.contains(5.0, 0.8, 0.8) && !r.contains(30.0, 0.8, 0.8)
        );
    }

    #[test]
    fn module_doc_example_parses_to_the_default_pattern() {
        let text = r#"
            name = "armcal-5"
            sphere_diameter_mm = 20.0
            centres_mm = [[0, 0, 0], [47, -3, 10], [-1, 51, 22], [-44, -30, 34], [35, 54, 46]]
            [colour]
            hue_min_deg = 5.0
            hue_max_deg = 45.0
            saturation_min = 0.45
            value_min = 0.12
            [flange_from_pattern]
            xyz_mm = [0, 0, 30]
            rpy_deg = [0, 0, 0]
        "#;
        let spec = PatternSpec::from_toml_str(text, Path::new("doc"));
        assert!(
            matches!(&spec, Ok(s) if *s == PatternSpec::default()),
            "{spec:?}"
        );
    }
}
