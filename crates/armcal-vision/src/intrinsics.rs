//! Camera intrinsics files of other tools: OpenCV FileStorage YAML (`%YAML:1.0`, `!!opencv-matrix`) and XML,
//! with either key layout (`camera_matrix`/`distortion_coefficients` or `cameraMatrix`/`dist_coeffs`), the Manus
//! platform's `intrinsic`/`distortion` keys, and ROS `camera_info` YAML (`camera_matrix: {rows, cols, data}`).
//!
//! A small hand parser reads the YAML subset these tools write (block maps, block and flow sequences that may span
//! lines, OpenCV's `%YAML:1.0` header and `!!` tags, which general YAML parsers reject or need patching for) and
//! the flat XML of OpenCV FileStorage. Errors name the file and the line or key.

use std::path::Path;

use crate::camera::CameraModel;
use crate::error::VisionError;

mod document;

use document::{Node, parse_xml, parse_yaml};

/// Skew or last-row entries of a camera matrix larger than this are not a pinhole camera matrix.
const MATRIX_TOLERANCE: f64 = 1e-9;

/// Reads intrinsics from an OpenCV YAML/XML, Manus or ROS `camera_info` file. The image size comes from the file
/// (`image_width`/`image_height`, `width`/`height` or `image_size`) or else from `default_size`.
pub fn load_intrinsics(
    path: &Path,
    default_size: Option<(u32, u32)>,
) -> Result<CameraModel, VisionError> {
    let text = std::fs::read_to_string(path).map_err(VisionError::io(path))?;
    parse_intrinsics(&text, default_size).map_err(|message| VisionError::Parse {
        path: path.to_path_buf(),
        message,
    })
}

/// [`load_intrinsics`] on file content; the error is a message naming the line or key.
pub fn parse_intrinsics(
    text: &str,
    default_size: Option<(u32, u32)>,
) -> Result<CameraModel, String> {
    let root = if text.trim_start().starts_with('<') {
        parse_xml(text)?
    } else {
        parse_yaml(text)?
    };
    let find = |keys: &[&'static str]| find_key(&root, keys);
    let (k_key, k_node) = find(&["camera_matrix", "cameraMatrix", "intrinsic", "K"])
        .ok_or("missing key `camera_matrix` (or `cameraMatrix`, `intrinsic`, `K`)")?;
    let k = k_node.numbers(k_key)?;
    if k.len() != 9 {
        return Err(format!(
            "line {}: key `{k_key}`: expected 9 values, got {}",
            k_node.line(),
            k.len()
        ));
    }
    if k[1].abs() > MATRIX_TOLERANCE
        || k[3].abs() > MATRIX_TOLERANCE
        || k[6].abs() > MATRIX_TOLERANCE
        || k[7].abs() > MATRIX_TOLERANCE
        || (k[8] - 1.0).abs() > MATRIX_TOLERANCE
    {
        return Err(format!(
            "line {}: key `{k_key}`: not a pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1]: {k:?}",
            k_node.line()
        ));
    }
    let mut dist = [0.0; 5];
    if let Some((d_key, d_node)) = find(&[
        "distortion_coefficients",
        "dist_coeffs",
        "distCoeffs",
        "distortion_coeffs",
        "distortion",
        "D",
    ]) {
        let d = d_node.numbers(d_key)?;
        if !matches!(d.len(), 0 | 4 | 5 | 8 | 12 | 14) {
            return Err(format!(
                "line {}: key `{d_key}`: {} coefficients (expected 4, 5, 8, 12 or 14)",
                d_node.line(),
                d.len()
            ));
        }
        if d.iter().skip(5).any(|v| v.abs() > 0.0) {
            return Err(format!(
                "line {}: key `{d_key}`: terms beyond k3 are not supported: {d:?}",
                d_node.line()
            ));
        }
        for (slot, v) in dist.iter_mut().zip(&d) {
            *slot = *v;
        }
    }
    if let Some(model) = root.get("distortion_model").and_then(Node::text)
        && !matches!(model, "plumb_bob" | "rational_polynomial" | "radtan")
    {
        return Err(format!(
            "key `distortion_model`: `{model}` is not the radial-tangential model"
        ));
    }
    let size = image_size(&root)?
        .or(default_size)
        .ok_or("missing `image_width`/`image_height` (and no default size)")?;
    let camera = CameraModel {
        width_px: size.0,
        height_px: size.1,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        dist,
    };
    camera.validate().map_err(|e| e.to_string())?;
    Ok(camera)
}

fn find_key<'a>(root: &'a Node, keys: &[&'static str]) -> Option<(&'static str, &'a Node)> {
    keys.iter().find_map(|k| root.get(k).map(|n| (*k, n)))
}

fn image_size(root: &Node) -> Result<Option<(u32, u32)>, String> {
    let int = |key: &str, node: &Node| -> Result<u32, String> {
        let v = node.numbers(key)?;
        match v.as_slice() {
            [x] if *x >= 1.0 && x.fract() == 0.0 && *x <= f64::from(u32::MAX) => Ok(*x as u32),
            _ => Err(format!(
                "line {}: key `{key}`: expected a positive integer",
                node.line()
            )),
        }
    };
    for (wk, hk) in [
        ("image_width", "image_height"),
        ("width", "height"),
        ("imageWidth", "imageHeight"),
    ] {
        if let (Some(w), Some(h)) = (root.get(wk), root.get(hk)) {
            return Ok(Some((int(wk, w)?, int(hk, h)?)));
        }
    }
    for key in ["image_size", "imageSize", "resolution"] {
        if let Some(node) = root.get(key) {
            let v = node.numbers(key)?;
            return match v.as_slice() {
                [w, h] if *w >= 1.0 && *h >= 1.0 => Ok(Some((*w as u32, *h as u32))),
                _ => Err(format!(
                    "line {}: key `{key}`: expected [width, height]",
                    node.line()
                )),
            };
        }
    }
    Ok(None)
}

/// Which file layout to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntrinsicsFormat {
    /// OpenCV FileStorage YAML, `camera_matrix`/`distortion_coefficients`.
    OpenCvYaml,
    /// OpenCV FileStorage XML, `camera_matrix`/`distortion_coefficients`.
    OpenCvXml,
    /// ROS `camera_info` YAML (plumb_bob).
    RosCameraInfo,
}

/// The file content for `camera` in `format` (`%.17g`-equivalent precision: round trips exactly).
pub fn format_intrinsics(camera: &CameraModel, format: IntrinsicsFormat) -> String {
    let c = camera;
    let k = [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0];
    let list = |v: &[f64], sep: &str| {
        v.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(sep)
    };
    match format {
        IntrinsicsFormat::OpenCvYaml => format!(
            "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {} ]\n\
             distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ {} ]\n",
            c.width_px,
            c.height_px,
            list(&k, ", "),
            list(&c.dist, ", ")
        ),
        IntrinsicsFormat::OpenCvXml => format!(
            "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>{}</image_width>\n<image_height>{}</image_height>\n\
             <camera_matrix type_id=\"opencv-matrix\">\n  <rows>3</rows>\n  <cols>3</cols>\n  <dt>d</dt>\n  <data>\n    {}</data></camera_matrix>\n\
             <distortion_coefficients type_id=\"opencv-matrix\">\n  <rows>1</rows>\n  <cols>5</cols>\n  <dt>d</dt>\n  <data>\n    {}</data></distortion_coefficients>\n</opencv_storage>\n",
            c.width_px,
            c.height_px,
            list(&k, " "),
            list(&c.dist, " ")
        ),
        IntrinsicsFormat::RosCameraInfo => {
            let ros_list = |v: &[f64]| {
                v.iter()
                    .map(|&x| ros_number(x))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            format!(
                "image_width: {}\nimage_height: {}\ncamera_name: armcal\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\n\
                 distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]\n\
                 rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
                c.width_px,
                c.height_px,
                ros_list(&k),
                ros_list(&c.dist),
                ros_list(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
                ros_list(&[
                    c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0
                ])
            )
        }
    }
}

/// A matrix entry of a ROS `camera_info` file: the shortest decimal that reads back as exactly `v`,
/// never in exponent form and always with a decimal point, so that PyYAML (YAML 1.1, which ROS's Python
/// camera tools read it with) takes it as a float: YAML 1.1 reads `2.851307159855629e3` and `0e0` as
/// strings (its float needs a `.` and a signed exponent) and `0` as an integer, which ROS 2's float64
/// arrays refuse. Non-finite values are written as YAML's `.nan`, `.inf` and `-.inf`.
pub fn ros_number(v: f64) -> String {
    if v.is_nan() {
        return ".nan".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { ".inf" } else { "-.inf" }.into();
    }
    // `Display` of an f64 is the shortest round-trip decimal and never uses an exponent.
    let s = format!("{v}");
    if s.contains('.') { s } else { s + ".0" }
}

/// Writes `camera` to `path` in `format`.
pub fn save_intrinsics(
    path: &Path,
    camera: &CameraModel,
    format: IntrinsicsFormat,
) -> Result<(), VisionError> {
    std::fs::write(path, format_intrinsics(camera, format)).map_err(VisionError::io(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_written_format_reads_back_exactly() -> Result<(), String> {
        let mut cam = CameraModel::manus_default();
        cam.dist = [-0.41, 0.2, 1e-3, -2.5e-4, -0.0512345678901234];
        cam.fx = 657.123_456_789_012_3;
        for format in [
            IntrinsicsFormat::OpenCvYaml,
            IntrinsicsFormat::OpenCvXml,
            IntrinsicsFormat::RosCameraInfo,
        ] {
            let back = parse_intrinsics(&format_intrinsics(&cam, format), None)?;
            assert_eq!(back, cam, "{format:?}");
        }
        Ok(())
    }

    /// Whether PyYAML (YAML 1.1 resolver, `yaml.safe_load`) reads `s` as a float: an optional sign,
    /// digits with one `.`, an optional exponent with a sign (its `tag:yaml.org,2002:float` pattern
    /// without the sexagesimal and `_` forms, which this writer never makes).
    fn pyyaml_reads_as_float(s: &str) -> bool {
        if matches!(s, ".nan" | ".inf" | "-.inf" | "+.inf") {
            return true;
        }
        let body = s.strip_prefix(['-', '+']).unwrap_or(s);
        let (mantissa, exponent) = match body.find(['e', 'E']) {
            Some(i) => (&body[..i], Some(&body[i + 1..])),
            None => (body, None),
        };
        let mantissa_ok = mantissa.matches('.').count() == 1
            && mantissa.chars().all(|c| c.is_ascii_digit() || c == '.')
            && mantissa.chars().any(|c| c.is_ascii_digit());
        let exponent_ok = exponent.is_none_or(|e| {
            e.len() > 1 && e.starts_with(['-', '+']) && e[1..].chars().all(|c| c.is_ascii_digit())
        });
        mantissa_ok && exponent_ok
    }

    #[test]
    fn ros_numbers_have_no_exponent_and_a_decimal_point_for_pyyaml() -> Result<(), String> {
        let mut cam = CameraModel::manus_default();
        cam.fx = 2851.307159855629;
        cam.dist = [0.0, -1e-7, 3.25e-12, -0.0, 1250.0];
        cam.cy = 240.0;
        let text = format_intrinsics(&cam, IntrinsicsFormat::RosCameraInfo);
        let mut numbers = 0;
        for line in text.lines().filter(|l| l.trim_start().starts_with("data:")) {
            let inner = line
                .split_once('[')
                .and_then(|(_, r)| r.strip_suffix(']'))
                .ok_or(format!("not a flow list: {line}"))?;
            for n in inner.split(',').map(str::trim) {
                numbers += 1;
                assert!(!n.contains(['e', 'E']), "exponent in {n:?}: {line}");
                assert!(
                    pyyaml_reads_as_float(n),
                    "PyYAML reads {n:?} as a string or an int"
                );
            }
        }
        assert_eq!(numbers, 9 + 5 + 9 + 12);
        // The old writer's forms are what the check catches.
        for bad in ["2.851307159855629e3", "0e0", "0", "1e-7"] {
            assert!(!pyyaml_reads_as_float(bad), "{bad}");
        }
        assert_eq!(parse_intrinsics(&text, None)?, cam);
        Ok(())
    }

    #[test]
    fn wrong_sizes_name_the_key_and_line() -> Result<(), String> {
        let text = "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 2, 0, 1, 2, 0, 0]\n";
        let err = parse_intrinsics(text, None).err().ok_or("must fail")?;
        assert!(
            err.contains("camera_matrix") && err.contains("line 6"),
            "{err}"
        );
        let err = parse_intrinsics("camera_matrix: [1, 0, 2, 0, 1, 2, 0, 0, 1]\n", None)
            .err()
            .ok_or("must fail")?;
        assert!(err.contains("image_width"), "{err}");
        Ok(())
    }
}
