//! The printable board sheet: the default board on A4 and US Letter, as OpenCV's CharucoDetector
//! read it after rasterising at 200 dpi (`tools/opencv/board_sheet_check.py`, figures in
//! `fixtures/opencv/board_sheet.json`).

use super::*;
use armcal_vision::board::{DEFAULT_BOARD_TOML, PRINT_MARGIN_MM, Paper, board_sheet_svg};

fn default_board() -> Result<BoardSpec, VisionError> {
    BoardSpec::from_toml_str(DEFAULT_BOARD_TOML, Path::new("default board"))
}

/// The bound on the printed scale the board must meet (half a millimetre in 100 mm).
const MAX_SCALE_ERROR_PCT: f64 = 0.5;

#[test]
fn the_default_sheet_is_the_one_opencv_found_whole_at_true_scale() -> TestResult {
    let spec = default_board()?;
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fixture(
        "opencv/board_sheet.json",
    ))?)?;
    for (paper, name) in [(Paper::A4, "a4"), (Paper::Letter, "letter")] {
        // The library still draws exactly the SVG that was checked.
        let (svg, _) = board_sheet_svg(&spec, paper)?;
        let checked = std::fs::read_to_string(fixture(&format!("opencv/board_sheet_{name}.svg")))?;
        assert!(
            svg == checked,
            "{name}: the sheet changed since OpenCV checked it: run tools/opencv/board_sheet_check.py"
        );
        let r = report["sheets"]
            .as_array()
            .and_then(|a| a.iter().find(|s| s["paper"] == name))
            .ok_or("paper missing from the report")?;
        let n = ((spec.squares_x - 1) * (spec.squares_y - 1)) as u64;
        assert_eq!(r["corners_found"].as_u64(), Some(n), "{name}");
        assert_eq!(r["corners_expected"].as_u64(), Some(n), "{name}");
        assert_eq!(r["markers_found"], r["markers_expected"], "{name}");
        assert_eq!(
            r["markers_expected"].as_u64(),
            Some(u64::from(spec.squares_x * spec.squares_y / 2))
        );
        assert_eq!(r["marker_ids_right"], true, "{name}");
        assert_eq!(r["corner_ids_in_board_order"], true, "{name}");
        for axis in ["x", "y"] {
            let e = r["scale_error_pct"][axis].as_f64().ok_or("scale")?;
            assert!(
                e.abs() < MAX_SCALE_ERROR_PCT,
                "{name} {axis}: scale off by {e} %"
            );
        }
        let ink = r["ink_margin_mm"].as_f64().ok_or("margin")?;
        let red = r["red_axes_margin_mm"].as_f64().ok_or("margin")?;
        assert!(
            ink >= PRINT_MARGIN_MM && red >= PRINT_MARGIN_MM,
            "{name}: ink {ink} mm, axes {red} mm from the edge"
        );
    }
    Ok(())
}

#[test]
fn the_default_sheet_fits_a4_and_letter_with_the_base_axes_inside_and_z_up() -> TestResult {
    let spec = default_board()?;
    for paper in [Paper::A4, Paper::Letter] {
        let (svg, l) = board_sheet_svg(&spec, paper)?;
        let (pw, ph) = paper.size_mm();
        assert_eq!(l.page_mm, (ph, pw), "{}: landscape", paper.name());
        assert!(svg.starts_with(&format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{ph:.3}mm\" height=\"{pw:.3}mm\""
        )));
        let (x0, y0) = l.page_origin_mm;
        let inside = |x: f64, y: f64| {
            x >= x0 + PRINT_MARGIN_MM
                && y >= y0 + PRINT_MARGIN_MM
                && x <= x0 + l.page_mm.0 - PRINT_MARGIN_MM
                && y <= y0 + l.page_mm.1 - PRINT_MARGIN_MM
        };
        let (a, b, c, d) = l.content_mm;
        assert!(inside(a, b) && inside(c, d), "{}: {l:?}", paper.name());
        for (x, y) in l.axis_ends_mm {
            assert!(inside(x, y), "{}: axis end ({x}, {y})", paper.name());
        }
    }
    // Upright: the base's z is the board's −z, out of the table (the board's z points into it).
    let z = spec.base_from_board.inverse().rotation * Vector3::z();
    assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12, "{z:?}");
    let (svg, _) = board_sheet_svg(&spec, Paper::A4)?;
    assert!(svg.contains(">z up<"));
    Ok(())
}

#[test]
fn a_board_too_large_for_the_paper_says_what_it_needs() -> TestResult {
    let big = DEFAULT_BOARD_TOML
        .replace("square_length_m = 0.025", "square_length_m = 0.04")
        .replace("marker_length_m = 0.01875", "marker_length_m = 0.03");
    let spec = BoardSpec::from_toml_str(&big, Path::new("big.toml"))?;
    let e = board_sheet_svg(&spec, Paper::Letter)
        .err()
        .ok_or("a 320 mm board fitted Letter")?
        .to_string();
    assert!(e.contains("US Letter") && e.contains("needs"), "{e}");
    // The sheet of its own size still draws it.
    assert!(board_svg(&spec)?.contains("8x6 squares of 40.00 mm"));
    Ok(())
}
