//! The per-calibration charts: workspace map, histograms, error against each joint, parameter corrections.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::calibrate::ParamRow;
use crate::report::plots::{
    AFTER, Axes, BEFORE, Backend, Drawn, FONT, GRID, LIGHT_GRID, TEXT_PX, TITLE_PX, draw_legend,
    grid, max_of, tick, xy_chart,
};
use crate::report::residuals::Residuals;

/// Panels per row of the error-against-joint plot (two keep the text legible on a phone).
pub(super) const JOINT_COLUMNS: usize = 2;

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
    let (plot, bar) = area.split_horizontally(w.saturating_sub(130));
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
        &format!("Figure 5b: calibrated error, top view ({} set)", r.set),
        Axes {
            x: x0..x1,
            y: y0..y1,
            x_desc: "x (mm)",
            y_desc: "y (mm)",
            y_label_px: 80,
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
        .margin_bottom(66)
        .margin_right(6)
        .y_label_area_size(68)
        .build_cartesian_2d(0f64..1f64, 0f64..emax)?;
    cb.configure_mesh()
        .y_label_formatter(&tick)
        .disable_x_mesh()
        .disable_y_mesh()
        .x_labels(0)
        .y_desc("calibrated error (mm)")
        .label_style((FONT, TEXT_PX))
        .axis_desc_style((FONT, TEXT_PX))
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

/// Fewest bars of a histogram (below this the shape is lost).
const MIN_BINS: usize = 5;
/// Most bars of a histogram (above this each bar holds too few measurements to read).
const MAX_BINS: usize = 40;

/// The bins of one histogram: bars `[i·width, (i+1)·width)` from 0 mm, and how many values fall in each.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Bins {
    /// Width of every bar, mm.
    pub width_mm: f64,
    /// Values per bar.
    pub counts: Vec<usize>,
}

/// Rounds a positive width down to 1, 2 or 5 × 10ᵏ, so bar edges fall on readable ticks.
fn nice_down(w: f64) -> f64 {
    let p = 10f64.powf(w.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * p)
        .find(|c| *c <= w * (1.0 + 1e-12))
        .unwrap_or(p)
}

/// The next 1–2–5 step above a 1–2–5 width.
fn nice_next(w: f64) -> f64 {
    let p = 10f64.powf(w.log10().floor());
    let m = w / p;
    if m < 1.5 {
        2.0 * p
    } else if m < 3.5 {
        5.0 * p
    } else {
        10.0 * p
    }
}

/// Histogram bins that follow the data: the Freedman–Diaconis width `2·IQR/∛n` (Sturges' rule when the
/// quartiles coincide), kept between [`MIN_BINS`] and [`MAX_BINS`] bars over `[0, max]` and rounded down to
/// a 1–2–5 step. Non-finite values are left out.
pub(super) fn histogram_bins(values_mm: &[f64]) -> Bins {
    let mut v: Vec<f64> = values_mm
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    v.sort_by(f64::total_cmp);
    let Some(&max) = v.last() else {
        return Bins {
            width_mm: 1.0,
            counts: Vec::new(),
        };
    };
    let max = max.max(0.0);
    let n = v.len() as f64;
    let quantile = |q: f64| {
        let k = q * (n - 1.0);
        let (lo, hi) = (k.floor() as usize, k.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (k - k.floor())
    };
    let iqr = quantile(0.75) - quantile(0.25);
    let fd = 2.0 * iqr / n.cbrt();
    let width = if fd > 0.0 && fd.is_finite() {
        fd
    } else {
        max / (n.log2() + 1.0)
    };
    let width = if max > 0.0 {
        width.clamp(max / MAX_BINS as f64, max / MIN_BINS as f64)
    } else {
        1.0
    };
    let mut width_mm = nice_down(width);
    while max / width_mm >= MAX_BINS as f64 {
        width_mm = nice_next(width_mm);
    }
    let bins = (max / width_mm).floor() as usize + 1;
    let mut counts = vec![0usize; bins];
    for x in &v {
        let i = ((x / width_mm).floor().max(0.0) as usize).min(bins - 1);
        counts[i] += 1;
    }
    Bins { width_mm, counts }
}

/// Two histograms one above the other, each on its own axis: the uncalibrated errors are often ten times
/// the calibrated ones, which would fit one or two bars of a shared axis.
pub(super) fn draw_histogram<DB: Backend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn {
    let titled = area.titled(
        &format!("Histograms of the {} errors", r.set),
        (FONT, TITLE_PX),
    )?;
    let panels = titled.split_evenly((2, 1));
    for (panel, (c, errors_mm, label)) in panels.iter().zip([
        (BEFORE, &r.before_mm, "uncalibrated"),
        (AFTER, &r.after_mm, "calibrated"),
    ]) {
        let bins = histogram_bins(errors_mm);
        let w = bins.width_mm;
        let xmax = (bins.counts.len().max(1) as f64) * w;
        let cmax = bins.counts.iter().copied().max().unwrap_or(1).max(1);
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .x_label_area_size(52)
            .y_label_area_size(72)
            .build_cartesian_2d(0f64..xmax, 0f64..cmax as f64 * 1.12)?;
        grid(
            &mut chart,
            &format!("{label} distance (mm), bars of {} mm", tick(&w)),
            "measurements",
        )
        .label_style((FONT, TEXT_PX))
        .draw()?;
        chart
            .draw_series(
                bins.counts
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| **n > 0)
                    .map(|(i, n)| {
                        Rectangle::new(
                            [(i as f64 * w, 0.0), ((i + 1) as f64 * w, *n as f64)],
                            c.mix(0.6).filled(),
                        )
                    }),
            )?
            .label(label)
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.mix(0.6).filled())
            });
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

pub(super) fn draw_joints<DB: Backend>(area: &DrawingArea<DB, Shift>, r: &Residuals) -> Drawn {
    let n = r.joints.len().max(1);
    let cols = n.min(JOINT_COLUMNS);
    let rows = n.div_ceil(cols);
    let titled = area.titled(
        &format!("Calibrated error against each joint ({} set)", r.set),
        (FONT, TITLE_PX),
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
            .caption(format!("joint {} ({})", j + 1, joint.name), (FONT, TEXT_PX))
            .margin(8)
            .x_label_area_size(52)
            .y_label_area_size(70)
            .build_cartesian_2d(lo..hi, 0f64..emax)?;
        grid(&mut chart, &format!("q{} ({unit})", j + 1), "error (mm)")
            .x_labels(5)
            .y_labels(5)
            .label_style((FONT, TEXT_PX))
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
            (FONT, TITLE_PX),
        )
        .margin(10)
        .x_label_area_size(56)
        .y_label_area_size(140)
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
        .label_style((FONT, TEXT_PX))
        .axis_desc_style((FONT, TEXT_PX))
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Evenly spread values in `[lo, hi]`.
    fn spread(lo: f64, hi: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect()
    }

    #[test]
    fn sub_millimetre_errors_get_sub_millimetre_bins() {
        // After calibration: 0–0.4 mm, which 1 mm bars would show as a single bar.
        let after = spread(0.0, 0.4, 500);
        let b = histogram_bins(&after);
        assert!(b.width_mm <= 0.05 + 1e-12, "{b:?}");
        assert!(
            b.counts.iter().filter(|c| **c > 0).count() >= MIN_BINS,
            "{b:?}"
        );
        assert_eq!(b.counts.iter().sum::<usize>(), 500);
        assert!(b.counts.len() <= MAX_BINS, "{b:?}");
        // Before calibration: 10–40 mm gets millimetre bars.
        let before = spread(10.0, 40.0, 500);
        let b = histogram_bins(&before);
        assert!((1.0..=5.0).contains(&b.width_mm), "{b:?}");
        assert_eq!(b.counts.iter().sum::<usize>(), 500);
    }

    #[test]
    fn bins_are_1_2_5_steps_and_survive_odd_data() {
        for w in [0.013, 0.2, 0.7, 3.0, 40.0] {
            let n = nice_down(w);
            let m = n / 10f64.powf(n.log10().floor());
            assert!(n <= w && n > w / 2.5, "{w} → {n}");
            assert!(nice_next(n) > n && nice_next(n) <= 2.5 * n, "{w} → {n}");
            assert!(
                [1.0, 2.0, 5.0].iter().any(|k| (m - k).abs() < 1e-9),
                "{w} → {n}"
            );
        }
        assert!(histogram_bins(&[]).counts.is_empty());
        let same = histogram_bins(&[0.3; 20]);
        assert_eq!(same.counts.iter().sum::<usize>(), 20);
        let zeros = histogram_bins(&[0.0, 0.0, f64::NAN]);
        assert_eq!(zeros.counts, vec![2]);
    }
}
