//! Grouped bar charts with ±std whiskers: one group per category (e.g. task), one colour per
//! method, as in the paper's Table 1 comparison (`serl-bench report --plot`).
use super::axis::{GroupAxis, finite_range, fmt_tick};
use super::canvas::{FONT_FAMILY, color, draw_err, render_png};
use anyhow::{Result, bail};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// Height in pixels of a [`bar_chart`]; its width grows with the number of bars (at least 800).
pub const BAR_CHART_HEIGHT: u32 = 500;

/// One category of a [`bar_chart`] (e.g. a task) with one `(method, mean, std)` bar per method.
pub type BarGroup = (String, Vec<(String, f64, f64)>);

/// The methods of all groups, in order of first appearance.
fn methods_in_order(groups: &[BarGroup]) -> Vec<&str> {
    let mut methods: Vec<&str> = Vec::new();
    for (_, bars) in groups {
        for (m, _, _) in bars {
            if !methods.contains(&m.as_str()) {
                methods.push(m);
            }
        }
    }
    methods
}

/// The y range: 0 and every finite mean ± |std|, a little room below negative bars, and the top
/// fraction of the plot kept free for a legend of `n_methods` entries.
fn bar_y_range(title: &str, groups: &[BarGroup], n_methods: usize) -> Result<(f64, f64)> {
    let ends = groups.iter().flat_map(|(_, bars)| {
        bars.iter()
            .filter(|b| b.1.is_finite())
            .flat_map(|&(_, mean, std)| {
                let s = if std.is_finite() { std.abs() } else { 0.0 };
                [mean - s, mean + s]
            })
    });
    let Some((lo, hi)) = finite_range(ends) else {
        bail!(
            "bar chart {title:?}: no finite mean in any of the {} groups",
            groups.len()
        );
    };
    let (lo, hi) = (lo.min(0.0), hi.max(0.0));
    let span = hi - lo;
    // The legend (about 22 px a method in a plot area about 400 px high) sits in the upper right
    // corner: keep that top fraction of the plot free of bars.
    let top = ((22 * n_methods + 20) as f64 / 400.0).clamp(0.08, 0.6);
    let (y0, y1) = if span > 0.0 {
        // No room below a zero baseline; a little below negative bars.
        (
            if lo < 0.0 { lo - 0.05 * span } else { 0.0 },
            hi + span * top / (1.0 - top),
        )
    } else {
        (0.0, 1.0) // every mean is 0
    };
    if !(y0.is_finite() && y1.is_finite() && (y1 - y0).is_finite()) {
        bail!("bar chart {title:?}: the values [{lo}, {hi}] are too large to plot");
    }
    Ok((y0, y1))
}

/// Writes a grouped bar chart to `path` as PNG: one group of bars per category (e.g. task), one
/// colour per method (in order of first appearance, with a legend), a whisker of ±std on each bar.
///
/// Every group reserves a slot for every method, so a method keeps its position; a method missing
/// from a group, or with a non-finite mean, leaves a gap. A non-finite std draws no whisker; a
/// negative one counts as its absolute value. Bars start at 0; the y range covers 0 and every
/// mean ± std, plus a margin. The width grows with the number of bars (at least 800 px).
///
/// Errors: no groups, or no finite mean anywhere; I/O.
pub fn bar_chart(path: &Path, title: &str, y_label: &str, groups: &[BarGroup]) -> Result<()> {
    if groups.is_empty() {
        bail!("bar chart {title:?}: no groups to plot");
    }
    let methods = methods_in_order(groups);
    let (y0, y1) = bar_y_range(title, groups, methods.len())?;
    let n_groups = groups.len();
    let width = (120 + n_groups * (methods.len().max(1) * 34 + 40)).clamp(800, 2400) as u32;
    let labels: Vec<&str> = groups.iter().map(|g| g.0.as_str()).collect();

    render_png(path, (width, BAR_CHART_HEIGHT), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(62)
            .build_cartesian_2d(GroupAxis::new(n_groups), y0..y1)
            .map_err(draw_err)?;
        let label_of = |v: &f64| {
            let i = v.floor();
            if i >= 0.0 && (i as usize) < labels.len() {
                labels[i as usize].to_string()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .y_desc(y_label)
            .label_style((FONT_FAMILY, 14))
            .axis_desc_style((FONT_FAMILY, 16))
            .x_label_style((FONT_FAMILY, 15))
            .x_label_formatter(&label_of)
            .y_label_formatter(&|v| fmt_tick(*v, y1 - y0))
            .max_light_lines(1)
            .light_line_style(RGBColor(242, 242, 242))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(draw_err)?;
        for (m, &method) in methods.iter().enumerate() {
            draw_method(&mut chart, groups, (m, method), methods.len())?;
        }
        if !methods.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font((FONT_FAMILY, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(160, 160, 160))
                .draw()
                .map_err(draw_err)?;
        }
        Ok(())
    })
}

type BarContext<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<GroupAxis, RangedCoordf64>>;

/// The bars and whiskers of the `m`-th method, with its legend entry. Bars fill the middle 80% of
/// each unit-wide group, one slot per method.
fn draw_method(
    chart: &mut BarContext<'_, '_>,
    groups: &[BarGroup],
    (m, method): (usize, &str),
    n_methods: usize,
) -> Result<()> {
    let c = color(m);
    let slot = 0.8 / n_methods.max(1) as f64;
    let mut bars = Vec::new();
    let mut whiskers = Vec::new();
    for (g, (_, entries)) in groups.iter().enumerate() {
        for &(_, mean, std) in entries.iter().filter(|e| e.0 == method) {
            if !mean.is_finite() {
                continue;
            }
            let left = g as f64 + 0.1 + m as f64 * slot;
            let (xa, xb) = (left + 0.1 * slot, left + 0.9 * slot);
            bars.push(Rectangle::new([(xa, 0.0), (xb, mean)], c.filled()));
            if std.is_finite() && std != 0.0 {
                let (s, xm, cap) = (std.abs(), 0.5 * (xa + xb), 0.2 * (xb - xa));
                let style = BLACK.stroke_width(1);
                whiskers.push(PathElement::new(
                    vec![(xm, mean - s), (xm, mean + s)],
                    style,
                ));
                for y in [mean - s, mean + s] {
                    whiskers.push(PathElement::new(vec![(xm - cap, y), (xm + cap, y)], style));
                }
            }
        }
    }
    chart
        .draw_series(bars)
        .map_err(draw_err)?
        .label(method)
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], c.filled()));
    chart.draw_series(whiskers).map_err(draw_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::test_util::{check_png, tmp_dir};

    fn m(n: &str, mean: f64, std: f64) -> (String, f64, f64) {
        (n.to_string(), mean, std)
    }

    #[test]
    fn bar_chart_writes_grouped_bars() {
        let d = tmp_dir("bar");
        let groups: Vec<BarGroup> = vec![
            (
                "Hopper".into(),
                vec![
                    m("Lapse", 3100.0, 150.0),
                    m("PPO", 2500.0, 300.0),
                    m("TD3+BC", 1800.0, f64::NAN),
                ],
            ),
            (
                "HalfCheetah".into(),
                vec![m("Lapse", 4200.0, 400.0), m("PPO", 3900.0, -250.0)],
            ),
            (
                "Walker2d".into(),
                vec![m("PPO", f64::NAN, 1.0), m("TD3+BC", -200.0, 100.0)],
            ),
        ];
        let path = d.join("bars.png");
        bar_chart(&path, "Table 1", "return", &groups).unwrap();
        check_png(&path, Some((800, BAR_CHART_HEIGHT)));
        assert_eq!(methods_in_order(&groups), ["Lapse", "PPO", "TD3+BC"]);
        // Many groups widen the picture.
        let many: Vec<BarGroup> = (0..30)
            .map(|i| {
                (
                    format!("t{i}"),
                    vec![m("a", i as f64, 1.0), m("b", 2.0, 0.5)],
                )
            })
            .collect();
        bar_chart(&d.join("many.png"), "many", "y", &many).unwrap();
        check_png(&d.join("many.png"), Some((2400, BAR_CHART_HEIGHT)));
    }

    #[test]
    fn bar_y_range_covers_whiskers_and_leaves_legend_room() {
        // One method: the top 10.5% ((22 + 20) / 400) is left free above 100 + 20.
        let g: Vec<BarGroup> = vec![("a".into(), vec![m("x", 100.0, -20.0)])];
        let (y0, y1) = bar_y_range("t", &g, 1).unwrap();
        assert_eq!(y0, 0.0);
        assert!((y1 - 120.0 / (1.0 - 0.105)).abs() < 1e-9, "{y1}");
        // A negative bar: 5% of the span below it.
        let g: Vec<BarGroup> = vec![("a".into(), vec![m("x", -10.0, 0.0), m("y", 10.0, 0.0)])];
        let (y0, _) = bar_y_range("t", &g, 2).unwrap();
        assert!((y0 - (-11.0)).abs() < 1e-12, "{y0}");
        // Every mean 0: a unit range.
        let g: Vec<BarGroup> = vec![("a".into(), vec![m("x", 0.0, f64::NAN)])];
        assert_eq!(bar_y_range("t", &g, 1).unwrap(), (0.0, 1.0));
    }

    #[test]
    fn bar_chart_rejects_empty_input() {
        let d = tmp_dir("bar-empty");
        let p = d.join("x.png");
        assert!(
            bar_chart(&p, "t", "y", &[])
                .unwrap_err()
                .to_string()
                .contains("no groups")
        );
        let nan: Vec<BarGroup> = vec![
            ("a".into(), vec![]),
            ("b".into(), vec![("m".into(), f64::NAN, 1.0)]),
        ];
        let e = bar_chart(&p, "t", "y", &nan).unwrap_err();
        assert!(e.to_string().contains("no finite mean"), "{e}");
        assert!(!p.exists());
    }
}
