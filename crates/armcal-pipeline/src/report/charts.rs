//! The per-calibration charts: workspace map, histograms, error against each joint, parameter corrections.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::calibrate::ParamRow;
use crate::report::plots::{
    AFTER, Axes, BEFORE, Backend, Drawn, FONT, GRID, HISTOGRAM_BINS, LIGHT_GRID, draw_legend, grid,
    max_of, tick, xy_chart,
};
use crate::report::residuals::Residuals;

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

pub(super) fn draw_workspace<DB: Backend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn {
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
    let mut chart = xy_chart(
        &plot,
        &format!(
            "Figure 5b: calibrated error over the workspace ({} set, top view)",
            r.set
        ),
        Axes {
            x: x0..x1,
            y: y0..y1,
            x_desc: "x (mm)",
            y_desc: "y (mm)",
            y_label_px: 60,
        },
    )?;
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
        .y_label_formatter(&tick)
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

pub(super) fn draw_histogram<DB: Backend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn {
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
    let mut chart = xy_chart(
        area,
        &format!(
            "Distribution of the {} errors before and after calibration",
            r.set
        ),
        Axes {
            x: 0f64..xmax,
            y: 0f64..cmax as f64 * 1.08,
            x_desc: "distance (mm)",
            y_desc: "measurements",
            y_label_px: 55,
        },
    )?;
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
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
}

pub(super) fn draw_joints<DB: Backend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn {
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
        grid(&mut chart, &format!("q{} ({unit})", j + 1), "error (mm)")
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

pub(super) fn draw_params<DB: Backend>(
    area: &DrawingArea<DB, Shift>,
    unit: &str,
    rows: &[&ParamRow],
) -> Drawn {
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
    // Row i is drawn at y = n − 1 − i, so the first parameter is at the top.
    let y_of = |i: usize| n - 1 - i as i32;
    let label = |v: &i32| {
        usize::try_from(n - 1 - *v)
            .ok()
            .and_then(|i| names.get(i).cloned())
            .unwrap_or_default()
    };
    chart
        .configure_mesh()
        .x_label_formatter(&tick)
        .light_line_style(LIGHT_GRID)
        .bold_line_style(GRID)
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
                .map(|sd| ((p.correction - sd) * s, (p.correction + sd) * s, y_of(i)))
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
            .map(|(i, p)| Circle::new((p.correction * s, y_of(i)), 4, AFTER.filled())),
    )?;
    Ok(())
}
