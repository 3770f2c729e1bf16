//! Line charts: one coloured curve per [`Series`], optional shaded bands (mean ± std over seeds),
//! a legend in the emptiest corner. Used for learning curves (`serl-bench plot`, steps on x) and
//! for the per-stage plots of a SERL run (returns.png, kappa.png: stage indices on x, which get
//! integer ticks).
use super::Series;
use super::axis::{LineAxis, MAX_X_LABELS, finite_range, fmt_tick, padded};
use super::canvas::{FONT_FAMILY, color, draw_err, render_png};
use anyhow::{Result, bail};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// Width and height in pixels of a [`line_chart`].
pub const LINE_CHART_SIZE: (u32, u32) = (800, 500);

/// Series up to this many points also get point markers, so that a single point shows.
const MARKERS_UP_TO: usize = 30;

/// A series with its non-finite points dropped and everything sorted by `x`.
struct CleanSeries<'a> {
    name: &'a str,
    points: Vec<(f64, f64)>,
    band: Vec<(f64, f64, f64)>,
}

fn clean(s: &Series) -> CleanSeries<'_> {
    let mut points: Vec<(f64, f64)> = s
        .points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut band: Vec<(f64, f64, f64)> = s
        .band
        .iter()
        .flatten()
        .copied()
        .filter(|(x, lo, hi)| x.is_finite() && lo.is_finite() && hi.is_finite())
        .map(|(x, lo, hi)| (x, lo.min(hi), lo.max(hi)))
        .collect();
    band.sort_by(|a, b| a.0.total_cmp(&b.0));
    CleanSeries {
        name: &s.name,
        points,
        band,
    }
}

/// Every x of the (cleaned) points and bands.
fn all_x<'a>(series: &'a [CleanSeries]) -> impl Iterator<Item = f64> + 'a {
    series.iter().flat_map(|s| {
        s.points
            .iter()
            .map(|p| p.0)
            .chain(s.band.iter().map(|b| b.0))
    })
}

/// Whether every x is an integer (stage indices, not resampled steps): the x axis then gets
/// integer ticks only.
fn integer_x(series: &[CleanSeries]) -> bool {
    all_x(series).all(|x| x.fract() == 0.0)
}

/// The padded x and y ranges of the chart, or an error naming the series if nothing is finite.
fn chart_ranges(
    title: &str,
    series: &[Series],
    cleaned: &[CleanSeries],
) -> Result<((f64, f64), (f64, f64))> {
    let ys = cleaned.iter().flat_map(|s| {
        s.points
            .iter()
            .map(|p| p.1)
            .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
    });
    let (Some((x0, x1)), Some((y0, y1))) = (finite_range(all_x(cleaned)), finite_range(ys)) else {
        let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
        bail!(
            "line chart {title:?}: all {} series are empty or have only non-finite points ({})",
            series.len(),
            names.join(", ")
        );
    };
    Ok((padded(x0, x1, "x")?, padded(y0, y1, "y")?))
}

/// Writes a line chart of `series` to `path` as an 800×500 PNG: one colour per series, a legend,
/// axis labels, and a shaded band where a series has one.
///
/// Non-finite points are skipped; a series left with nothing is skipped too (it keeps its colour,
/// so colours stay stable across plots). Sparse series (≤ 30 points) also get point markers, so a
/// single point shows. The axis ranges cover all points and bands plus a 5% margin. If every x is
/// an integer (e.g. stage indices `0..=N`), the x axis has integer ticks only (never `0.5`); axes
/// where plotters' ticks are integers anyway (steps of a learning curve) are drawn as before.
///
/// Errors: no series, or no finite point in any series; values too large to span; I/O.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<()> {
    if series.is_empty() {
        bail!("line chart {title:?}: no series to plot");
    }
    let cleaned: Vec<CleanSeries> = series.iter().map(clean).collect();
    let ((x0, x1), (y0, y1)) = chart_ranges(title, series, &cleaned)?;
    let x_axis = LineAxis::new((x0, x1), integer_x(&cleaned));

    render_png(path, LINE_CHART_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(62)
            .build_cartesian_2d(x_axis, y0..y1)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_labels(MAX_X_LABELS)
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style((FONT_FAMILY, 14))
            .axis_desc_style((FONT_FAMILY, 16))
            .x_label_formatter(&|v| fmt_tick(*v, x1 - x0))
            .y_label_formatter(&|v| fmt_tick(*v, y1 - y0))
            .max_light_lines(1)
            .light_line_style(RGBColor(242, 242, 242))
            .bold_line_style(RGBColor(210, 210, 210))
            .draw()
            .map_err(draw_err)?;
        // Bands first, so that every line is drawn on top of every band.
        draw_bands(&mut chart, &cleaned)?;
        if draw_lines(&mut chart, &cleaned)? {
            chart
                .configure_series_labels()
                .position(legend_corner(&cleaned, (x0, x1), (y0, y1)))
                .label_font((FONT_FAMILY, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(160, 160, 160))
                .draw()
                .map_err(draw_err)?;
        }
        Ok(())
    })
}

type LineContext<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<LineAxis, RangedCoordf64>>;

/// The shaded band of every series that has one (at least two points), in the series' colour.
fn draw_bands(chart: &mut LineContext<'_, '_>, cleaned: &[CleanSeries]) -> Result<()> {
    for (i, s) in cleaned.iter().enumerate() {
        if s.band.len() >= 2 {
            let outline: Vec<(f64, f64)> = s
                .band
                .iter()
                .map(|b| (b.0, b.2))
                .chain(s.band.iter().rev().map(|b| (b.0, b.1)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    color(i).mix(0.22).filled(),
                )))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// The line (and, for sparse series, the markers) of every non-empty series, with a legend entry
/// for each named one. Returns whether there is any legend entry.
fn draw_lines(chart: &mut LineContext<'_, '_>, cleaned: &[CleanSeries]) -> Result<bool> {
    let mut any_label = false;
    for (i, s) in cleaned.iter().enumerate() {
        if s.points.is_empty() {
            continue;
        }
        let c = color(i);
        let drawn = chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
            .map_err(draw_err)?;
        if !s.name.is_empty() {
            any_label = true;
            drawn.label(s.name).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
            });
        }
        if s.points.len() <= MARKERS_UP_TO {
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(draw_err)?;
        }
    }
    Ok(any_label)
}

/// The legend corner of a line chart that covers the fewest data points: the corner boxes are 40%
/// of the x range wide and 30% of the y range high; ties go to upper left, upper right, lower
/// right, lower left, in that order.
fn legend_corner(
    series: &[CleanSeries],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> SeriesLabelPosition {
    let pts = series.iter().flat_map(|s| {
        s.points
            .iter()
            .copied()
            .chain(s.band.iter().flat_map(|b| [(b.0, b.1), (b.0, b.2)]))
    });
    // upper left, upper right, lower right, lower left
    let mut count = [0usize; 4];
    for (x, y) in pts {
        let (u, v) = ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0));
        let (left, right, top, bottom) = (u < 0.4, u > 0.6, v > 0.7, v < 0.3);
        count[0] += (left && top) as usize;
        count[1] += (right && top) as usize;
        count[2] += (right && bottom) as usize;
        count[3] += (left && bottom) as usize;
    }
    match (0..4).min_by_key(|&i| count[i]) {
        Some(1) => SeriesLabelPosition::UpperRight,
        Some(2) => SeriesLabelPosition::LowerRight,
        Some(3) => SeriesLabelPosition::LowerLeft,
        _ => SeriesLabelPosition::UpperLeft,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::mean_band;
    use crate::plot::test_util::{check_png, tmp_dir};

    fn noisy_curve(seed: u64, n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let x = (i + 1) as f64 * 2048.0;
                let wobble = ((i as u64 * 7919 + seed * 104_729) % 1000) as f64 / 1000.0 - 0.5;
                (x, 3000.0 * (1.0 - (-x / 3e5).exp()) + 200.0 * wobble)
            })
            .collect()
    }

    fn series(name: &str, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            band: None,
        }
    }

    #[test]
    fn line_chart_writes_a_png_with_bands_and_skips_non_finite() {
        let d = tmp_dir("line");
        let seeds = [noisy_curve(1, 300), noisy_curve(2, 300)];
        let mut raw = noisy_curve(3, 100);
        raw[5].1 = f64::NAN;
        raw[9].0 = f64::INFINITY;
        raw[20].1 = f64::NEG_INFINITY;
        let series = [
            mean_band("ppo (2 seeds)", &seeds).unwrap(),
            series("raw", raw),
        ];
        let path = d.join("sub/line.png"); // parent folder is created
        line_chart(
            &path,
            "Hopper-v5",
            "global_step",
            "episodic return",
            &series,
        )
        .unwrap();
        check_png(&path, Some(LINE_CHART_SIZE));
    }

    #[test]
    fn line_chart_single_point_and_constant_series() {
        let d = tmp_dir("single");
        let one = [series("one", vec![(5.0, 1.0)])];
        line_chart(&d.join("one.png"), "single point", "x", "y", &one).unwrap();
        check_png(&d.join("one.png"), Some(LINE_CHART_SIZE));
        let flat = [Series {
            name: "flat".into(),
            points: (0..10).map(|i| (i as f64, 0.0)).collect(),
            band: Some((0..10).map(|i| (i as f64, 0.0, 0.0)).collect()),
        }];
        line_chart(&d.join("flat.png"), "constant", "x", "y", &flat).unwrap();
        check_png(&d.join("flat.png"), None);
    }

    #[test]
    fn line_chart_rejects_empty_input() {
        let d = tmp_dir("empty");
        let p = d.join("x.png");
        let e = line_chart(&p, "t", "x", "y", &[]).unwrap_err();
        assert!(e.to_string().contains("no series"), "{e}");
        let empty = [
            Series::default(),
            Series {
                name: "nan".into(),
                points: vec![(f64::NAN, 1.0), (1.0, f64::INFINITY)],
                band: Some(vec![(f64::NAN, 0.0, 1.0)]),
            },
        ];
        let e = line_chart(&p, "t", "x", "y", &empty).unwrap_err();
        assert!(
            e.to_string().contains("empty or have only non-finite"),
            "{e}"
        );
        let huge = [series("huge", vec![(0.0, -f64::MAX), (1.0, f64::MAX)])];
        let e = line_chart(&p, "t", "x", "y", &huge).unwrap_err();
        assert!(e.to_string().contains("too large"), "{e}");
        assert!(!p.exists());
    }

    #[test]
    fn stage_indices_are_detected_as_integer_x() {
        let stages = Series {
            name: "J_n".into(),
            points: vec![(0.0, 1.0), (1.0, 2.0), (2.0, f64::NAN)],
            band: Some(vec![(0.0, 0.5, 1.5), (1.0, 1.0, 3.0)]),
        };
        let steps = series("steps", vec![(2048.0, 1.0), (4096.0, 2.0)]);
        let resampled = series("grid", vec![(2048.0, 1.0), (3070.5, 2.0)]);
        let is_int = |s: &[Series]| integer_x(&s.iter().map(clean).collect::<Vec<_>>());
        assert!(is_int(std::slice::from_ref(&stages)));
        assert!(is_int(&[stages.clone(), steps]));
        assert!(!is_int(&[stages.clone(), resampled]));
        // A non-finite x is dropped before the check, a half-integer band x is not.
        let mut odd = stages.clone();
        odd.points.push((f64::INFINITY, 1.0));
        assert!(is_int(std::slice::from_ref(&odd)));
        odd.band.as_mut().unwrap().push((1.5, 0.0, 1.0));
        assert!(!is_int(&[odd]));
    }
}
