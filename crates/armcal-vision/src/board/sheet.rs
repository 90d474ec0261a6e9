//! The printable board sheet: the board at true scale, the robot base's origin and axes, and a
//! caption with a 50 mm scale bar, on a page of a home printer (A4 or US Letter, portrait or
//! landscape, whichever fits) or on a sheet of the drawing's own size.
//!
//! Everything is laid out in board millimetres (x right, y down the page, as the board frame);
//! the page is then centred on the drawing, so the SVG's user unit stays one millimetre.

use nalgebra::{Point3, Vector3};

use super::{BoardSpec, MARKER_BORDER_BITS};
use crate::error::VisionError;

/// Margin of a sheet of the drawing's own size ([`board_svg`]).
const FIT_MARGIN_MM: f64 = 10.0;
/// Unprintable edge of home printers: a quarter inch covers the usual 3–6.35 mm.
pub const PRINT_MARGIN_MM: f64 = 6.35;
/// Length of the base axes drawn.
const AXIS_MM: f64 = 30.0;
/// Radius of the base origin's circle.
const BASE_RADIUS_MM: f64 = 4.0;
/// Caption font size.
const FONT_MM: f64 = 3.0;
/// Width of one character of the caption, as a share of the font size (sans-serif averages about
/// 0.55; the layout counts generously so text never reaches the page edge).
const CHAR_WIDTH: f64 = 0.62;
/// Length of the scale bar.
const SCALE_BAR_MM: f64 = 50.0;

/// The default table board: ChArUco 8×6 squares of 25 mm (200 × 150 mm), which with the base mark
/// fits A4 and US Letter landscape. The robot base's origin is 40 mm left of the board's left edge,
/// level with its middle; base x points along the board's x (to the right on the sheet), base y up
/// the sheet, and base z up out of the table (roll 180°: the board's z points into the table).
pub const DEFAULT_BOARD_TOML: &str = "squares_x = 8\nsquares_y = 6\nsquare_length_m = 0.025\nmarker_length_m = 0.01875\ndictionary = \"DICT_4X4_50\"\n\n[base_from_board]\nxyz_mm = [40.0, 75.0, 0.0]\nrpy_deg = [180.0, 0.0, 0.0]\n";

/// Paper sizes of home printers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Paper {
    /// ISO A4, 210 × 297 mm.
    A4,
    /// US Letter, 8.5 × 11 in (215.9 × 279.4 mm).
    Letter,
}

impl Paper {
    /// Portrait (width, height), millimetres.
    pub fn size_mm(self) -> (f64, f64) {
        match self {
            Self::A4 => (210.0, 297.0),
            Self::Letter => (215.9, 279.4),
        }
    }

    /// The name.
    pub fn name(self) -> &'static str {
        match self {
            Self::A4 => "A4",
            Self::Letter => "US Letter",
        }
    }
}

/// Where the drawing landed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SheetLayout {
    /// Page (width, height) as printed, millimetres.
    pub page_mm: (f64, f64),
    /// Whether the paper is turned to landscape.
    pub landscape: bool,
    /// Top-left of the page in board millimetres.
    pub page_origin_mm: (f64, f64),
    /// The drawing's bounds in board millimetres: (min x, min y, max x, max y).
    pub content_mm: (f64, f64, f64, f64),
    /// The base axes' end points in board millimetres (x, then y).
    pub axis_ends_mm: [(f64, f64); 2],
}

/// A drawing: SVG elements in board millimetres and their bounds.
struct Drawing {
    body: String,
    min: (f64, f64),
    max: (f64, f64),
    axis_ends: [(f64, f64); 2],
}

impl Drawing {
    fn include(&mut self, x: f64, y: f64) {
        self.min = (self.min.0.min(x), self.min.1.min(y));
        self.max = (self.max.0.max(x), self.max.1.max(y));
    }

    /// A caption line whose baseline starts at (x, y).
    fn text(&mut self, x: f64, y: f64, text: &str, colour: &str) {
        let width = CHAR_WIDTH * FONT_MM * text.chars().count() as f64;
        self.include(x, y - FONT_MM);
        self.include(x + width, y + 0.3 * FONT_MM);
        self.body.push_str(&format!(
            "<text x=\"{x:.3}\" y=\"{y:.3}\" font-family=\"sans-serif\" font-size=\"{FONT_MM}\" fill=\"{colour}\">{text}</text>\n"
        ));
    }
}

fn drawing(spec: &BoardSpec) -> Result<Drawing, VisionError> {
    let layout = spec.layout()?;
    let (w_m, h_m) = spec.size_m();
    let (w, h) = (w_m * 1e3, h_m * 1e3);
    let mut d = Drawing {
        body: String::new(),
        min: (0.0, 0.0),
        max: (w, h),
        axis_ends: [(0.0, 0.0); 2],
    };
    // Sample each marker cell / square at its centre; the layout is piecewise constant on this grid.
    let s = spec.square_length_m;
    let bits = layout.dictionary.marker_size() + 2 * MARKER_BORDER_BITS;
    let cell = spec.marker_length_m / bits as f64;
    let offset = 0.5 * (s - spec.marker_length_m);
    for j in 0..spec.squares_y {
        for i in 0..spec.squares_x {
            let (x0, y0) = (f64::from(i) * s, f64::from(j) * s);
            if spec.marker_id_at(i, j).is_none() {
                d.body.push_str(&rect_mm(x0, y0, s, s));
                continue;
            }
            for cy in 0..bits {
                for cx in 0..bits {
                    let (x, y) = (
                        x0 + offset + cx as f64 * cell,
                        y0 + offset + cy as f64 * cell,
                    );
                    let centre = nalgebra::Point2::new(x + 0.5 * cell, y + 0.5 * cell);
                    if layout.intensity_at(centre) == Some(0.0) {
                        d.body.push_str(&rect_mm(x, y, cell, cell));
                    }
                }
            }
        }
    }
    // The base: its origin, x and y axes (projected onto the board plane) and which way z points.
    let board_from_base = spec.base_from_board.inverse();
    let base = board_from_base * Point3::origin();
    let end = |v: Vector3<f64>| {
        let p = board_from_base * Point3::from(v * (AXIS_MM * 1e-3));
        (p.x * 1e3, p.y * 1e3)
    };
    let (bx, by) = (base.x * 1e3, base.y * 1e3);
    let (ax, ay) = (end(Vector3::x()), end(Vector3::y()));
    d.axis_ends = [ax, ay];
    d.include(bx - BASE_RADIUS_MM, by - BASE_RADIUS_MM);
    d.include(bx + BASE_RADIUS_MM, by + BASE_RADIUS_MM);
    d.include(ax.0, ax.1);
    d.include(ay.0, ay.1);
    d.body.push_str(&format!(
        "<g stroke=\"red\" stroke-width=\"0.5\" fill=\"none\">\n<circle cx=\"{bx:.3}\" cy=\"{by:.3}\" r=\"{BASE_RADIUS_MM}\"/>\n\
         <line x1=\"{bx:.3}\" y1=\"{by:.3}\" x2=\"{:.3}\" y2=\"{:.3}\"/>\n<line x1=\"{bx:.3}\" y1=\"{by:.3}\" x2=\"{:.3}\" y2=\"{:.3}\" stroke-dasharray=\"1,1\"/>\n</g>\n",
        ax.0, ax.1, ay.0, ay.1
    ));
    // Axis names just beyond their ends.
    for ((x, y), name) in [(ax, "x"), (ay, "y")] {
        let (dx, dy) = (x - bx, y - by);
        let n = dx.hypot(dy).max(f64::EPSILON);
        let (lx, ly) = (
            x + 2.0 * dx / n - 0.5 * FONT_MM * CHAR_WIDTH,
            y + 2.0 * dy / n + 0.4 * FONT_MM,
        );
        d.text(lx, ly, name, "red");
    }
    // z of the base in the board frame: the board's z points into the table.
    let z_up = (board_from_base.rotation * Vector3::z()).z < 0.0;
    let z = if z_up {
        "z up"
    } else {
        "z INTO the table: check rpy_deg"
    };
    for (k, line) in ["robot base", "x solid, y dashed", z]
        .into_iter()
        .enumerate()
    {
        d.text(
            bx - BASE_RADIUS_MM,
            by + 2.0 * BASE_RADIUS_MM + 1.5 + 4.0 * k as f64,
            line,
            "red",
        );
    }
    // The caption and the scale bar under the board.
    let caption = format!(
        "{}x{} squares of {:.2} mm, markers {:.2} mm, {}{}",
        spec.squares_x,
        spec.squares_y,
        s * 1e3,
        spec.marker_length_m * 1e3,
        spec.dictionary,
        if spec.legacy { " legacy" } else { "" }
    );
    d.text(0.0, h + 5.0, &caption, "black");
    d.text(
        0.0,
        h + 9.0,
        "print at 100 % (no fit to page); the bar below is 50 mm:",
        "black",
    );
    let bar_y = h + 11.0;
    d.include(SCALE_BAR_MM, bar_y + 0.5);
    d.body.push_str(&format!(
        "<line x1=\"0\" y1=\"{bar_y:.3}\" x2=\"{SCALE_BAR_MM}\" y2=\"{bar_y:.3}\" stroke=\"black\" stroke-width=\"0.5\"/>\n"
    ));
    Ok(d)
}

fn rect_mm(x_m: f64, y_m: f64, w_m: f64, h_m: f64) -> String {
    format!(
        "<rect x=\"{:.4}\" y=\"{:.4}\" width=\"{:.4}\" height=\"{:.4}\" fill=\"black\"/>\n",
        x_m * 1e3,
        y_m * 1e3,
        w_m * 1e3,
        h_m * 1e3
    )
}

fn svg(d: &Drawing, origin: (f64, f64), page: (f64, f64)) -> String {
    let ((x, y), (w, h)) = (origin, page);
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.3}mm\" height=\"{h:.3}mm\" viewBox=\"{x:.3} {y:.3} {w:.3} {h:.3}\" shape-rendering=\"crispEdges\">\n\
         <rect x=\"{x:.3}\" y=\"{y:.3}\" width=\"{w:.3}\" height=\"{h:.3}\" fill=\"white\"/>\n{}</svg>\n",
        d.body
    )
}

fn layout(d: &Drawing, origin: (f64, f64), page: (f64, f64), landscape: bool) -> SheetLayout {
    SheetLayout {
        page_mm: page,
        landscape,
        page_origin_mm: origin,
        content_mm: (d.min.0, d.min.1, d.max.0, d.max.1),
        axis_ends_mm: d.axis_ends,
    }
}

/// A printable SVG of the board at true scale (millimetres) on a sheet of the drawing's own size,
/// with the robot base origin and axes marked (projected onto the board plane). Print at 100 %
/// and check the scale bar.
pub fn board_svg(spec: &BoardSpec) -> Result<String, VisionError> {
    let d = drawing(spec)?;
    let origin = (d.min.0 - FIT_MARGIN_MM, d.min.1 - FIT_MARGIN_MM);
    let page = (
        d.max.0 - d.min.0 + 2.0 * FIT_MARGIN_MM,
        d.max.1 - d.min.1 + 2.0 * FIT_MARGIN_MM,
    );
    Ok(svg(&d, origin, page))
}

/// [`board_svg`] on a page of `paper`, turned to landscape if that is where the drawing fits
/// (landscape first for a wide drawing), centred, at least [`PRINT_MARGIN_MM`] from every edge. A
/// drawing that fits neither way is an error giving the size it needs.
pub fn board_sheet_svg(
    spec: &BoardSpec,
    paper: Paper,
) -> Result<(String, SheetLayout), VisionError> {
    let d = drawing(spec)?;
    let (cw, ch) = (d.max.0 - d.min.0, d.max.1 - d.min.1);
    let (pw, ph) = paper.size_mm();
    let fits =
        |(w, h): (f64, f64)| cw + 2.0 * PRINT_MARGIN_MM <= w && ch + 2.0 * PRINT_MARGIN_MM <= h;
    let orientations = if cw > ch {
        [((ph, pw), true), ((pw, ph), false)]
    } else {
        [((pw, ph), false), ((ph, pw), true)]
    };
    let Some(&(page, landscape)) = orientations.iter().find(|(p, _)| fits(*p)) else {
        return Err(VisionError::InvalidBoard {
            key: "squares_x, squares_y, square_length_m".into(),
            reason: format!(
                "the sheet needs {:.1} × {:.1} mm with {PRINT_MARGIN_MM} mm margins, more than {} ({pw} × {ph} mm) either way: use smaller or fewer squares, move the base closer, or draw a sheet of its own size for a print shop",
                cw + 2.0 * PRINT_MARGIN_MM,
                ch + 2.0 * PRINT_MARGIN_MM,
                paper.name()
            ),
        });
    };
    let origin = (d.min.0 - 0.5 * (page.0 - cw), d.min.1 - 0.5 * (page.1 - ch));
    Ok((svg(&d, origin, page), layout(&d, origin, page, landscape)))
}
