//! The report's plots, drawn with plotters into SVG (inlined in the HTML) and PNG (files beside it).
//! Text uses the vendored DejaVu Sans (`assets/DejaVuSans.ttf`), registered with ab_glyph.

use std::error::Error;
use std::sync::OnceLock;

use armcal_calib::CurvePoint;
use image::{ExtendedColorType, ImageEncoder, codecs::png::PngEncoder};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::calibrate::ParamRow;
use crate::error::PipelineError;
use crate::report::residuals::Residuals;

/// The vendored font (DejaVu Sans, Bitstream Vera licence: `assets/DejaVuSans-LICENSE.txt`).
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The family name the font is registered under (and that the SVG text asks the browser for).
const FONT: &str = "sans-serif";
static FONT_READY: OnceLock<bool> = OnceLock::new();

/// Bins of the error histograms.
const HISTOGRAM_BINS: usize = 30;
/// Width of every plot, pixels.
pub const PLOT_WIDTH: u32 = 900;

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
const BEFORE: RGBColor = RGBColor(213, 94, 0);
const AFTER: RGBColor = RGBColor(0, 114, 178);

type Drawn = Result<(), Box<dyn Error>>;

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
            Plot::Joints(r) => 260 * (r.joints.len().div_ceil(3).max(1) as u32) + 40,
            Plot::Params { rows, .. } => 110 + 22 * rows.len() as u32,
            _ => 420,
        }
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static,
    {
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

fn max_of(v: impl Iterator<Item = f64>) -> f64 {
    v.filter(|x| x.is_finite()).fold(0.0, f64::max)
}

fn legend_line(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
}

fn legend_dot(c: RGBColor) -> impl Fn((i32, i32)) -> Circle<(i32, i32), i32> {
    move |(x, y)| Circle::new((x + 10, y), 4, c.filled())
}

fn draw_curves<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, series: &[CurveSeries]) -> Drawn
where
    DB::ErrorType: 'static,
{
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
    let mut chart = ChartBuilder::on(area)
        .caption(
            "Figure 4: mean distance per step of the seed's method (solid train, dashed test)",
            (FONT, 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..steps as f64, 0f64..(ymax * 1.05).max(1.0))?;
    chart
        .configure_mesh()
        .x_desc("optimisation step")
        .y_desc("mean distance (mm)")
        .label_style((FONT, 13))
        .draw()?;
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
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()?;
    Ok(())
}

fn draw_sorted<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn
where
    DB::ErrorType: 'static,
{
    let mut order: Vec<usize> = (0..r.len()).collect();
    order.sort_by(|&a, &b| r.before_mm[a].total_cmp(&r.before_mm[b]));
    let ymax = max_of(r.before_mm.iter().chain(&r.after_mm).copied());
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "Figure 5: error of each {} measurement before and after calibration",
                r.set
            ),
            (FONT, 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..r.len().max(1) as f64, 0f64..(ymax * 1.05).max(1.0))?;
    chart
        .configure_mesh()
        .x_desc("measurement, sorted by the uncalibrated error")
        .y_desc("distance (mm)")
        .label_style((FONT, 13))
        .draw()?;
    chart
        .draw_series(
            order
                .iter()
                .enumerate()
                .map(|(i, &k)| Circle::new((i as f64, r.before_mm[k]), 2, BEFORE.filled())),
        )?
        .label("uncalibrated")
        .legend(legend_dot(BEFORE));
    chart
        .draw_series(
            order
                .iter()
                .enumerate()
                .map(|(i, &k)| Circle::new((i as f64, r.after_mm[k]), 2, AFTER.filled())),
        )?
        .label("calibrated")
        .legend(legend_dot(AFTER));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()?;
    Ok(())
}

/// Blue (0) → yellow (0.5) → red (1).
fn heat(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let lerp = |a: u8, b: u8, s: f64| (a as f64 + (b as f64 - a as f64) * s).round() as u8;
    if t < 0.5 {
        let s = t * 2.0;
        RGBColor(lerp(0, 240, s), lerp(114, 200, s), lerp(178, 0, s))
    } else {
        let s = (t - 0.5) * 2.0;
        RGBColor(lerp(240, 200, s), lerp(200, 30, s), 0)
    }
}

fn draw_workspace<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn
where
    DB::ErrorType: 'static,
{
    let (w, _) = area.dim_in_pixel();
    let (plot, bar) = area.split_horizontally(w.saturating_sub(110));
    let xs = r.position_mm.iter().map(|p| p[0]);
    let ys = r.position_mm.iter().map(|p| p[1]);
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let pad = |a: f64, b: f64| {
        if a.is_finite() && b > a {
            (a - 0.05 * (b - a), b + 0.05 * (b - a))
        } else {
            (-1.0, 1.0)
        }
    };
    let ((x0, x1), (y0, y1)) = (pad(x0, x1), pad(y0, y1));
    let emax = max_of(r.after_mm.iter().copied()).max(1e-9);
    let mut chart = ChartBuilder::on(&plot)
        .caption(
            format!(
                "Figure 5b: calibrated error over the workspace ({} set, top view)",
                r.set
            ),
            (FONT, 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("x (mm)")
        .y_desc("y (mm)")
        .label_style((FONT, 13))
        .draw()?;
    chart.draw_series(
        r.position_mm
            .iter()
            .zip(&r.after_mm)
            .map(|(p, e)| Circle::new((p[0], p[1]), 3, heat(e / emax).filled())),
    )?;
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(50)
        .margin_bottom(52)
        .margin_right(10)
        .y_label_area_size(45)
        .build_cartesian_2d(0f64..1f64, 0f64..emax)?;
    cb.configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .x_labels(0)
        .y_desc("calibrated error (mm)")
        .label_style((FONT, 12))
        .draw()?;
    let n = 50;
    cb.draw_series((0..n).map(|i| {
        let (a, b) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
        Rectangle::new(
            [(0.0, a * emax), (1.0, b * emax)],
            heat((a + b) / 2.0).filled(),
        )
    }))?;
    Ok(())
}

fn counts(v: &[f64], width: f64) -> Vec<usize> {
    let mut c = vec![0usize; HISTOGRAM_BINS];
    for x in v.iter().filter(|x| x.is_finite()) {
        let i = ((x / width).floor().max(0.0) as usize).min(HISTOGRAM_BINS - 1);
        c[i] += 1;
    }
    c
}

fn draw_histogram<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn
where
    DB::ErrorType: 'static,
{
    let xmax = max_of(r.before_mm.iter().chain(&r.after_mm).copied()).max(1e-6) * 1.0001;
    let width = xmax / HISTOGRAM_BINS as f64;
    let (before, after) = (counts(&r.before_mm, width), counts(&r.after_mm, width));
    let cmax = before
        .iter()
        .chain(&after)
        .copied()
        .max()
        .unwrap_or(1)
        .max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "Distribution of the {} errors before and after calibration",
                r.set
            ),
            (FONT, 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..xmax, 0f64..cmax as f64 * 1.08)?;
    chart
        .configure_mesh()
        .x_desc("distance (mm)")
        .y_desc("measurements")
        .label_style((FONT, 13))
        .draw()?;
    for (c, counts, label) in [
        (BEFORE, &before, "uncalibrated"),
        (AFTER, &after, "calibrated"),
    ] {
        chart
            .draw_series(
                counts
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| **n > 0)
                    .map(|(i, n)| {
                        Rectangle::new(
                            [(i as f64 * width, 0.0), ((i + 1) as f64 * width, *n as f64)],
                            c.mix(0.55).filled(),
                        )
                    }),
            )?
            .label(label)
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.mix(0.55).filled())
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()?;
    Ok(())
}

fn draw_joints<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn
where
    DB::ErrorType: 'static,
{
    let n = r.joints.len().max(1);
    let cols = n.min(3);
    let rows = n.div_ceil(cols);
    let titled = area.titled(
        &format!("Calibrated error against each joint ({} set)", r.set),
        (FONT, 18),
    )?;
    let panels = titled.split_evenly((rows, cols));
    let emax = (max_of(r.after_mm.iter().copied()) * 1.05).max(1e-3);
    for (j, (panel, joint)) in panels.iter().zip(&r.joints).enumerate() {
        let scale = if joint.revolute {
            180.0 / std::f64::consts::PI
        } else {
            1000.0
        };
        let unit = if joint.revolute { "deg" } else { "mm" };
        let vals: Vec<f64> =
            r.q.iter()
                .map(|q| q.get(j).copied().unwrap_or(f64::NAN) * scale)
                .collect();
        let lo = vals
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
        let hi = vals
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (-1.0, 1.0)
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("joint {} ({})", j + 1, joint.name), (FONT, 14))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(45)
            .build_cartesian_2d(lo..hi, 0f64..emax)?;
        chart
            .configure_mesh()
            .x_desc(format!("q{} ({unit})", j + 1))
            .y_desc("error (mm)")
            .x_labels(5)
            .y_labels(5)
            .label_style((FONT, 11))
            .draw()?;
        chart.draw_series(
            vals.iter()
                .zip(&r.after_mm)
                .filter(|(v, _)| v.is_finite())
                .map(|(v, e)| Circle::new((*v, *e), 2, AFTER.mix(0.7).filled())),
        )?;
    }
    Ok(())
}

fn draw_params<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    unit: &str,
    rows: &[&ParamRow],
) -> Drawn
where
    DB::ErrorType: 'static,
{
    let (shown_unit, s) = if unit == "ratio" {
        ("%", 100.0)
    } else {
        (unit, 1.0)
    };
    let n = rows.len() as i32;
    let half = max_of(
        rows.iter()
            .map(|p| (p.correction.abs() + p.std.unwrap_or(0.0)) * s),
    )
    .max(1e-6)
        * 1.15;
    let names: Vec<String> = rows.iter().map(|p| p.name.clone()).collect();
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("Parameter corrections ({shown_unit}) with ± 1 σ"),
            (FONT, 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(100)
        .build_cartesian_2d(-half..half, -1i32..n)?;
    let label = |v: &i32| {
        usize::try_from(*v)
            .ok()
            .and_then(|i| names.get(i).cloned())
            .unwrap_or_default()
    };
    chart
        .configure_mesh()
        .x_desc(format!("calibrated − nominal ({shown_unit})"))
        .y_labels(rows.len() + 2)
        .y_label_formatter(&label)
        .disable_y_mesh()
        .label_style((FONT, 12))
        .draw()?;
    chart.draw_series(LineSeries::new([(0.0, -1), (0.0, n)], BLACK.mix(0.5)))?;
    let bars: Vec<(f64, f64, i32)> = rows
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            p.std
                .map(|sd| ((p.correction - sd) * s, (p.correction + sd) * s, i as i32))
        })
        .collect();
    chart.draw_series(
        bars.iter()
            .map(|&(a, b, i)| PathElement::new(vec![(a, i), (b, i)], BLACK.stroke_width(1))),
    )?;
    for &(a, b, i) in &bars {
        chart.draw_series([a, b].into_iter().map(|x| {
            EmptyElement::at((x, i))
                + PathElement::new(vec![(0, -5), (0, 5)], BLACK.stroke_width(1))
        }))?;
    }
    chart.draw_series(
        rows.iter()
            .enumerate()
            .map(|(i, p)| Circle::new((p.correction * s, i as i32), 4, AFTER.filled())),
    )?;
    Ok(())
}
