//! The report's plots, drawn with plotters into SVG (inlined in the HTML) and PNG (files beside it).
//! Text uses the vendored DejaVu Sans (`assets/DejaVuSans.ttf`), registered with ab_glyph.

use std::error::Error;
use std::ops::Range;
use std::sync::OnceLock;

use armcal_calib::CurvePoint;
use image::{ExtendedColorType, ImageEncoder, codecs::png::PngEncoder};
use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::calibrate::ParamRow;
use crate::error::PipelineError;
use crate::report::charts::{
    JOINT_COLUMNS, draw_histogram, draw_joints, draw_params, draw_workspace,
};
use crate::report::residuals::Residuals;

/// The vendored font (DejaVu Sans, Bitstream Vera licence: `assets/DejaVuSans-LICENSE.txt`).
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The family name the font is registered under (and that the SVG text asks the browser for).
pub(super) const FONT: &str = "sans-serif";
static FONT_READY: OnceLock<bool> = OnceLock::new();

/// Width of every plot, pixels: narrow enough that the plots' text (`TEXT_PX`) is still about 9 px on a 390 px wide
/// phone, where a plot is shown about 355 px wide.
pub const PLOT_WIDTH: u32 = 600;
/// Size of the plots' titles (plotters writes SVG text at this size / 1.24).
pub(super) const TITLE_PX: u32 = 22;
/// Size of every other text of the plots (ticks, axis names, legends): 20 / 1.24 × 355 / 600 ≈ 9.5 px on a
/// phone.
pub(super) const TEXT_PX: u32 = 20;

/// Colours for arms and series (a colour-blind friendly set).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];
/// Grid lines: light enough not to compete with the data.
pub(super) const LIGHT_GRID: RGBColor = RGBColor(242, 242, 242);
pub(super) const GRID: RGBColor = RGBColor(205, 205, 205);
pub(super) const BEFORE: RGBColor = RGBColor(213, 94, 0);
pub(super) const AFTER: RGBColor = RGBColor(0, 114, 178);

pub(super) type Drawn = Result<(), Box<dyn Error>>;

/// A drawing backend whose errors can be boxed into [`Drawn`]: what every chart of the report draws on.
pub(super) trait Backend: DrawingBackend<ErrorType: 'static> {}
impl<DB: DrawingBackend<ErrorType: 'static>> Backend for DB {}

/// A chart over two `f64` axes.
pub(super) type XyChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The axes of a full-size chart: ranges, names, and the room left of the plot for the y tick labels.
pub(super) struct Axes<'s> {
    pub x: Range<f64>,
    pub y: Range<f64>,
    pub x_desc: &'s str,
    pub y_desc: &'s str,
    pub y_label_px: u32,
}

/// A full-size chart of the report: the title over it, the axes, and the common light grid with tidy ticks.
pub(super) fn xy_chart<'a, DB: Backend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    axes: Axes,
) -> Result<XyChart<'a, DB>, Box<dyn Error>> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, TITLE_PX))
        .margin(10)
        .x_label_area_size(56)
        .y_label_area_size(axes.y_label_px)
        .build_cartesian_2d(axes.x, axes.y)?;
    grid(&mut chart, axes.x_desc, axes.y_desc)
        .label_style((FONT, TEXT_PX))
        .draw()?;
    Ok(chart)
}

/// The mesh of every chart over two `f64` axes: tidy ticks, the light grid, the axes' names.
pub(super) fn grid<'a, 'b, DB: Backend>(
    chart: &'b mut XyChart<'a, DB>,
    x_desc: &str,
    y_desc: &str,
) -> MeshStyle<'a, 'b, RangedCoordf64, RangedCoordf64, DB> {
    let mut mesh = chart.configure_mesh();
    mesh.x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .light_line_style(LIGHT_GRID)
        .bold_line_style(GRID)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style((FONT, TEXT_PX));
    mesh
}

/// The legend box of every chart of the report, at `position`.
pub(super) fn draw_legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Drawn
where
    DB: Backend + 'a,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, TEXT_PX))
        .draw()?;
    Ok(())
}

/// One arm's curve of the seed's method, for Figure 4.
#[derive(Debug, Clone)]
pub struct CurveSeries<'a> {
    /// Legend label (`arm1-paper`).
    pub label: String,
    /// The per-step curve.
    pub curve: &'a [CurvePoint],
}

/// What to draw.
#[derive(Debug, Clone)]
pub enum Plot<'a> {
    /// Figure 4: mean distance per optimisation step, train and test, every arm.
    Curves(&'a [CurveSeries<'a>]),
    /// Figure 5: per-measurement error before and after, sorted by the error before.
    Sorted(&'a Residuals),
    /// Figure 5b: measured positions over the workspace x–y, coloured by the calibrated error.
    Workspace(&'a Residuals),
    /// Error histograms before and after.
    Histogram(&'a Residuals),
    /// Calibrated error against each joint value.
    Joints(&'a Residuals),
    /// Parameter corrections with ± 1 σ bars, all rows of one unit.
    Params {
        /// Display unit (`mm`, `deg`, `ratio`).
        unit: &'a str,
        /// The rows to draw.
        rows: &'a [&'a ParamRow],
    },
}

/// A drawn plot.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem (`figure4`, `arm1-lm-histogram`).
    pub name: String,
    /// SVG text.
    pub svg: String,
    /// PNG bytes.
    pub png: Vec<u8>,
}

fn plot_err(name: &str, e: impl std::fmt::Display) -> PipelineError {
    PipelineError::Report {
        path: name.into(),
        message: e.to_string(),
    }
}

fn ensure_font() -> Result<(), PipelineError> {
    let ok = *FONT_READY.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err(plot_err(
            "font",
            "the vendored DejaVu Sans could not be read",
        ))
    }
}

impl Plot<'_> {
    /// Height in pixels that suits the content.
    pub fn height(&self) -> u32 {
        match self {
            Plot::Joints(r) => 300 * (r.joints.len().div_ceil(JOINT_COLUMNS).max(1) as u32) + 40,
            Plot::Params { rows, .. } => 130 + 28 * rows.len() as u32,
            Plot::Histogram(_) => 600,
            _ => 420,
        }
    }

    fn draw<DB: Backend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn {
        area.fill(&WHITE)?;
        match self {
            Plot::Curves(s) => draw_curves(area, s),
            Plot::Sorted(r) => draw_sorted(area, r),
            Plot::Workspace(r) => draw_workspace(area, r),
            Plot::Histogram(r) => draw_histogram(area, r),
            Plot::Joints(r) => draw_joints(area, r),
            Plot::Params { unit, rows } => draw_params(area, unit, rows),
        }
    }

    /// Draws into SVG and PNG.
    pub fn render(&self, name: &str) -> Result<Figure, PipelineError> {
        ensure_font()?;
        let size = (PLOT_WIDTH, self.height());
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            self.draw(&root).map_err(|e| plot_err(name, e))?;
            root.present().map_err(|e| plot_err(name, e))?;
        }
        let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
            self.draw(&root).map_err(|e| plot_err(name, e))?;
            root.present().map_err(|e| plot_err(name, e))?;
        }
        let mut png = Vec::new();
        PngEncoder::new(&mut png)
            .write_image(&rgb, size.0, size.1, ExtendedColorType::Rgb8)
            .map_err(|e| plot_err(name, e))?;
        Ok(Figure {
            name: name.to_string(),
            svg,
            png,
        })
    }
}

/// Tick labels without needless decimals (`100`, `2.5`, `0.25`).
pub(super) fn tick(v: &f64) -> String {
    let a = v.abs();
    if (v - v.round()).abs() < 1e-9 * a.max(1.0) {
        format!("{v:.0}")
    } else if a >= 10.0 || (v * 10.0 - (v * 10.0).round()).abs() < 1e-9 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

pub(super) fn max_of(v: impl Iterator<Item = f64>) -> f64 {
    v.filter(|x| x.is_finite()).fold(0.0, f64::max)
}

pub(super) fn legend_line(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
}

pub(super) fn legend_dot(c: RGBColor) -> impl Fn((i32, i32)) -> Circle<(i32, i32), i32> {
    move |(x, y)| Circle::new((x + 10, y), 4, c.filled())
}

fn draw_curves<DB: Backend>(area: &DrawingArea<DB, Shift>, series: &[CurveSeries]) -> Drawn {
    let steps = series
        .iter()
        .filter_map(|s| s.curve.last())
        .map(|p| p.step)
        .max()
        .unwrap_or(1)
        .max(1);
    let ymax = max_of(
        series
            .iter()
            .flat_map(|s| s.curve.iter())
            .flat_map(|p| [Some(p.train_mean_mm), p.test_mean_mm])
            .flatten(),
    );
    let mut chart = xy_chart(
        area,
        "Figure 4: mean distance per step",
        Axes {
            x: 0f64..steps as f64,
            y: 0f64..(ymax * 1.05).max(1.0),
            x_desc: "optimisation step",
            y_desc: "mean distance (mm)",
            y_label_px: 72,
        },
    )?;
    for (i, s) in series.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                s.curve.iter().map(|p| (p.step as f64, p.train_mean_mm)),
                c.stroke_width(2),
            ))?
            .label(format!("{} train", s.label))
            .legend(legend_line(c));
        let test: Vec<(f64, f64)> = s
            .curve
            .iter()
            .filter_map(|p| p.test_mean_mm.map(|t| (p.step as f64, t)))
            .collect();
        if !test.is_empty() {
            chart
                .draw_series(DashedLineSeries::new(test, 6, 4, c.stroke_width(2)))?
                .label(format!("{} test", s.label))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(2))
                });
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn draw_sorted<DB: Backend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn {
    let mut order: Vec<usize> = (0..r.len()).collect();
    order.sort_by(|&a, &b| r.before_mm[a].total_cmp(&r.before_mm[b]));
    let ymax = max_of(r.before_mm.iter().chain(&r.after_mm).copied());
    let mut chart = xy_chart(
        area,
        &format!("Figure 5: error of each {} measurement", r.set),
        Axes {
            x: 0f64..r.len().max(1) as f64,
            y: 0f64..(ymax * 1.05).max(1.0),
            x_desc: "measurement (sorted by uncalibrated error)",
            y_desc: "distance (mm)",
            y_label_px: 72,
        },
    )?;
    for (c, errors_mm, label) in [
        (BEFORE, &r.before_mm, "uncalibrated"),
        (AFTER, &r.after_mm, "calibrated"),
    ] {
        chart
            .draw_series(
                order
                    .iter()
                    .enumerate()
                    .map(|(i, &k)| Circle::new((i as f64, errors_mm[k]), 2, c.filled())),
            )?
            .label(label)
            .legend(legend_dot(c));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)
}
