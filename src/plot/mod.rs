//! PNG charts of training runs: learning curves (with a shaded ±std band over seeds) and grouped
//! bar charts with error whiskers (a Table-1-style comparison of methods per task).
//!
//! Drawing uses `plotters` with its bitmap backend and no system fonts: the text is rendered with
//! the embedded DejaVu Sans (`assets/fonts/DejaVuSans.ttf`, Bitstream Vera licence beside it)
//! through `ab_glyph`, so the charts need neither fontconfig nor freetype. The RGB buffer is encoded
//! with the `png` crate.
//!
//! Input checks: non-finite values (NaN, ±inf) are skipped, not drawn; nothing to draw at all is an
//! error, never a panic or an empty picture.
use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::fmt::Display;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::OnceLock;

/// One curve of a [`line_chart`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// Legend entry (an empty name gets no entry).
    pub name: String,
    /// `(x, y)` points; drawn in increasing `x` order.
    pub points: Vec<(f64, f64)>,
    /// Optional shaded band `(x, lo, hi)`, e.g. mean ± std over seeds (see [`mean_band`]).
    pub band: Option<Vec<(f64, f64, f64)>>,
}

/// Width and height in pixels of a [`line_chart`].
pub const LINE_CHART_SIZE: (u32, u32) = (800, 500);
/// Height in pixels of a [`bar_chart`]; its width grows with the number of bars (at least 800).
pub const BAR_CHART_HEIGHT: u32 = 500;

/// Distinct colours (Tableau 10), cycled when there are more series.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Font family name the embedded font is registered under (plotters' default family).
const FONT_FAMILY: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));

/// Registers the embedded font with plotters, once per process.
fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        bail!("the embedded font assets/fonts/DejaVuSans.ttf could not be parsed")
    }
}

/// Turns a plotters error (whose types borrow the backend) into an `anyhow::Error`.
fn draw_err(e: impl Display) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Draws into an in-memory RGB canvas of `size`, then writes it to `path` as PNG (creating the
/// parent folder if needed).
fn render_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    ensure_font()?;
    let (w, h) = size;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        draw(&root)?;
        root.present().map_err(draw_err)?;
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc
        .write_header()
        .with_context(|| format!("writing {}", path.display()))?;
    writer
        .write_image_data(&buf)
        .with_context(|| format!("writing {}", path.display()))?;
    writer
        .finish()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Compact tick label of `v` on an axis spanning `span`: `1.5M`, `250k`, `3306`, `0.25`, `3e-4`,
/// `1.25e-4`, with enough decimals for ticks about `span / 10` apart, and rounding noise as `0`.
fn fmt_tick(v: f64, span: f64) -> String {
    fn trim(s: String) -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
    let (a, step) = (v.abs(), (span / 10.0).abs());
    if a == 0.0 || a <= step * 1e-9 || !v.is_finite() {
        return if v.is_finite() {
            "0".into()
        } else {
            v.to_string()
        };
    }
    // Suffixes from 10000 on (`3306` stays `3306`), and only where one decimal is enough.
    let (scale, suffix) = [(1e9, "G", 1e9), (1e6, "M", 1e6), (1e3, "k", 1e4)]
        .into_iter()
        .find(|&(sc, _, from)| a >= from && step >= sc / 10.0)
        .map(|(sc, suffix, _)| (sc, suffix))
        .unwrap_or((1.0, ""));
    if scale == 1.0 && a < 1e-3 {
        let sci = format!("{v:.2e}");
        return match sci.split_once('e') {
            Some((mantissa, exp)) => format!("{}e{exp}", trim(mantissa.to_string())),
            None => sci,
        };
    }
    // One decimal more than ticks `step` apart need; `trim` drops the zeros that are not needed.
    let digits = if step > 0.0 && step.is_finite() {
        (1.0 - (step / scale).log10().floor()).clamp(0.0, 7.0) as usize
    } else {
        3
    };
    format!("{}{suffix}", trim(format!("{:.*}", digits, v / scale)))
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

/// `[lo, hi]` widened by 5% of its span on both sides (a unit-ish window around a single value),
/// or an error if the values are too large to span.
fn padded(lo: f64, hi: f64, what: &str) -> Result<(f64, f64)> {
    let span = hi - lo;
    let margin = if span > 0.0 {
        0.05 * span
    } else {
        (0.05 * lo.abs()).max(0.5)
    };
    let (a, b) = (lo - margin, hi + margin);
    if !(a.is_finite() && b.is_finite() && (b - a).is_finite() && b > a) {
        bail!("the {what} values [{lo}, {hi}] are too large to plot");
    }
    Ok((a, b))
}

/// Min and max of finite values; `None` if there are none.
fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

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

/// Writes a line chart of `series` to `path` as an 800×500 PNG: one colour per series, a legend,
/// axis labels, and a shaded band where a series has one.
///
/// Non-finite points are skipped; a series left with nothing is skipped too (it keeps its colour,
/// so colours stay stable across plots). Sparse series (≤ 30 points) also get point markers, so a
/// single point shows. The axis ranges cover all points and bands plus a 5% margin.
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
    let xs = cleaned.iter().flat_map(|s| {
        s.points
            .iter()
            .map(|p| p.0)
            .chain(s.band.iter().map(|b| b.0))
    });
    let ys = cleaned.iter().flat_map(|s| {
        s.points
            .iter()
            .map(|p| p.1)
            .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
    });
    let (Some((x0, x1)), Some((y0, y1))) = (finite_range(xs), finite_range(ys)) else {
        let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
        bail!(
            "line chart {title:?}: all {} series are empty or have only non-finite points ({})",
            series.len(),
            names.join(", ")
        );
    };
    let (x0, x1) = padded(x0, x1, "x")?;
    let (y0, y1) = padded(y0, y1, "y")?;

    render_png(path, LINE_CHART_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(62)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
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
            if s.points.len() <= 30 {
                chart
                    .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(draw_err)?;
            }
        }
        if any_label {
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

/// The x axis of a [`bar_chart`]: group `i` spans `[i, i + 1)`, with its tick and label at `i + 0.5`.
/// (plotters' `with_key_points` would do, but its f64 flavour cannot be used with `configure_mesh`.)
struct GroupAxis {
    n: usize,
    inner: RangedCoordf64,
}

impl GroupAxis {
    fn new(n: usize) -> Self {
        Self {
            n,
            inner: (0.0..n as f64).into(),
        }
    }
}

impl Ranged for GroupAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }
    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            (0..self.n).map(|i| i as f64 + 0.5).collect()
        }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// One category of a [`bar_chart`] (e.g. a task) with one `(method, mean, std)` bar per method.
pub type BarGroup = (String, Vec<(String, f64, f64)>);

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
    let mut methods: Vec<&str> = Vec::new();
    for (_, bars) in groups {
        for (m, _, _) in bars {
            if !methods.contains(&m.as_str()) {
                methods.push(m);
            }
        }
    }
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
    let top = ((22 * methods.len() + 20) as f64 / 400.0).clamp(0.08, 0.6);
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

    let n_groups = groups.len();
    let n_methods = methods.len().max(1);
    let width = (120 + n_groups * (n_methods * 34 + 40)).clamp(800, 2400) as u32;
    let labels: Vec<&str> = groups.iter().map(|g| g.0.as_str()).collect();
    // Bars fill the middle 80% of each unit-wide group.
    let slot = 0.8 / n_methods as f64;
    let bar_x = |g: usize, m: usize| g as f64 + 0.1 + m as f64 * slot;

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
            let c = color(m);
            let mut bars = Vec::new();
            let mut whiskers = Vec::new();
            for (g, (_, entries)) in groups.iter().enumerate() {
                for &(_, mean, std) in entries.iter().filter(|e| e.0 == method) {
                    if !mean.is_finite() {
                        continue;
                    }
                    let (xa, xb) = (bar_x(g, m) + 0.1 * slot, bar_x(g, m) + 0.9 * slot);
                    bars.push(Rectangle::new([(xa, 0.0), (xb, mean)], c.filled()));
                    if std.is_finite() && std != 0.0 {
                        let (s, xm, cap) = (std.abs(), 0.5 * (xa + xb), 0.2 * (xb - xa));
                        let style = BLACK.stroke_width(1);
                        whiskers.push(PathElement::new(
                            vec![(xm, mean - s), (xm, mean + s)],
                            style,
                        ));
                        for y in [mean - s, mean + s] {
                            whiskers
                                .push(PathElement::new(vec![(xm - cap, y), (xm + cap, y)], style));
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

/// Reads the `(x_col, y_col)` pairs of a CSV file with a header row, such as a run's
/// `metrics.csv` (`global_step,charts/episodic_return,...`).
///
/// A tiny parser for plain cells: fields are split on `,` and trimmed, and surrounding double
/// quotes are removed (no quoted commas). Rows whose x or y cell is empty, absent, or not finite
/// (`nan`, `inf`) are skipped, as are blank lines.
///
/// Errors: unreadable file, no header, a column not in the header (the message lists the
/// available ones), a cell that is not a number (with its line number).
pub fn read_csv_column(path: &Path, x_col: &str, y_col: &str) -> Result<Vec<(f64, f64)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let cells = |line: &str| -> Vec<String> {
        line.split(',')
            .map(|c| {
                let c = c.trim();
                c.strip_prefix('"')
                    .and_then(|c| c.strip_suffix('"'))
                    .unwrap_or(c)
                    .to_string()
            })
            .collect()
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        bail!("{}: empty file, expected a header row", path.display());
    };
    let header = cells(header);
    let find = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            anyhow!(
                "{}: no column {name:?}; available columns: {}",
                path.display(),
                header.join(", ")
            )
        })
    };
    let (xi, yi) = (find(x_col)?, find(y_col)?);
    let mut out = Vec::new();
    for (n, line) in lines {
        let row = cells(line);
        let parse = |i: usize, col: &str| -> Result<Option<f64>> {
            match row.get(i).map(String::as_str) {
                None | Some("") => Ok(None),
                Some(c) => c.parse::<f64>().map(Some).map_err(|_| {
                    anyhow!(
                        "{}:{}: column {col:?}: {c:?} is not a number",
                        path.display(),
                        n + 1
                    )
                }),
            }
        };
        if let (Some(x), Some(y)) = (parse(xi, x_col)?, parse(yi, y_col)?)
            && x.is_finite()
            && y.is_finite()
        {
            out.push((x, y));
        }
    }
    Ok(out)
}

/// Above this many distinct x values the common grid of [`mean_band`] is resampled uniformly.
const MAX_GRID: usize = 1000;
/// Number of points of the uniform grid used then.
const UNIFORM_GRID: usize = 500;

/// Merges several runs of the same curve (e.g. seeds) into one [`Series`] named `name`: the mean
/// over runs with a ±std band (population std, as `np.std`).
///
/// Each run is cleaned (non-finite points dropped, sorted by x, repeated x averaged) and linearly
/// interpolated onto a common grid over the x range that *all* runs cover: the union of their x
/// values in that range (so runs logged at the same steps are averaged without interpolation), or
/// a uniform grid of 500 points if the union has more than 1000 values. Runs left empty are
/// ignored; a single run comes back cleaned, without band.
///
/// Errors: no non-empty run, or runs whose x ranges do not overlap.
pub fn mean_band(name: impl Into<String>, runs: &[Vec<(f64, f64)>]) -> Result<Series> {
    let name = name.into();
    let runs: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| dedup_sorted(r))
        .filter(|r| !r.is_empty())
        .collect();
    match runs.len() {
        0 => bail!("{name}: no run has a finite point"),
        1 => {
            return Ok(Series {
                name,
                points: runs.into_iter().next().unwrap_or_default(),
                band: None,
            });
        }
        _ => {}
    }
    let lo = runs
        .iter()
        .map(|r| r[0].0)
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = runs
        .iter()
        .map(|r| r[r.len() - 1].0)
        .fold(f64::INFINITY, f64::min);
    if lo > hi {
        bail!(
            "{name}: the {} runs cover no common x range (latest start {lo}, earliest end {hi})",
            runs.len()
        );
    }
    let mut grid: Vec<f64> = runs
        .iter()
        .flatten()
        .map(|p| p.0)
        .filter(|&x| x >= lo && x <= hi)
        .collect();
    grid.sort_by(f64::total_cmp);
    grid.dedup();
    if grid.len() > MAX_GRID {
        let step = (hi - lo) / (UNIFORM_GRID - 1) as f64;
        grid = (0..UNIFORM_GRID).map(|i| lo + step * i as f64).collect();
        if let Some(last) = grid.last_mut() {
            *last = hi;
        }
    }
    let n = runs.len() as f64;
    let mut points = Vec::with_capacity(grid.len());
    let mut band = Vec::with_capacity(grid.len());
    for x in grid {
        let ys: Vec<f64> = runs.iter().map(|r| interp(r, x)).collect();
        let mean = ys.iter().sum::<f64>() / n;
        let std = (ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / n).sqrt();
        points.push((x, mean));
        band.push((x, mean - std, mean + std));
    }
    Ok(Series {
        name,
        points,
        band: Some(band),
    })
}

/// A centred moving average of `points` (finite ones, sorted by x) over `window` points, the
/// window shrinking at both ends so that the curve keeps its x range; `window <= 1` only cleans.
/// Smooth each seed before [`mean_band`] so that the band shows the spread between seeds, not the
/// noise within a run.
pub fn smooth(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let pts = dedup_sorted(points);
    if window <= 1 || pts.len() < 2 {
        return pts;
    }
    let (before, after) = ((window - 1) / 2, window / 2);
    let mut prefix = Vec::with_capacity(pts.len() + 1);
    prefix.push(0.0);
    for p in &pts {
        prefix.push(prefix[prefix.len() - 1] + p.1);
    }
    (0..pts.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(before), (i + after + 1).min(pts.len()));
            (pts[i].0, (prefix[b] - prefix[a]) / (b - a) as f64)
        })
        .collect()
}

/// Finite points sorted by x, points with the same x replaced by their mean.
fn dedup_sorted(run: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = run
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
    let mut count = 0usize;
    for (x, y) in pts {
        match out.last_mut() {
            Some(last) if last.0 == x => {
                count += 1;
                last.1 += (y - last.1) / count as f64;
            }
            _ => {
                out.push((x, y));
                count = 1;
            }
        }
    }
    out
}

/// Linear interpolation in a non-empty run sorted by x with distinct x (clamped at the ends).
fn interp(run: &[(f64, f64)], x: f64) -> f64 {
    let i = run.partition_point(|p| p.0 < x);
    if i == 0 {
        return run[0].1;
    }
    if i == run.len() {
        return run[run.len() - 1].1;
    }
    let (a, b) = (run[i - 1], run[i]);
    if b.0 == x {
        return b.1;
    }
    a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A fresh folder under the system temp dir for one test, removed when dropped.
    struct TmpDir(PathBuf);
    impl TmpDir {
        fn join(&self, p: &str) -> PathBuf {
            self.0.join(p)
        }
    }
    impl Drop for TmpDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    fn tmp_dir(test: &str) -> TmpDir {
        let d = std::env::temp_dir().join(format!("serl-plot-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TmpDir(d)
    }

    /// Decodes a PNG and checks it is a real, non-blank picture of the expected size: at least
    /// 5 kB, with many non-white pixels and several colours.
    fn check_png(path: &Path, size: Option<(u32, u32)>) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
        assert!(
            bytes.len() > 5_000,
            "suspiciously small PNG: {} B",
            bytes.len()
        );
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut img = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut img).unwrap();
        if let Some(size) = size {
            assert_eq!((info.width, info.height), size);
        }
        let px: Vec<&[u8]> = img[..info.buffer_size()].chunks(3).collect();
        let non_white = px.iter().filter(|p| **p != [255, 255, 255]).count();
        assert!(
            non_white > px.len() / 100,
            "almost blank: {non_white} non-white pixels"
        );
        let mut colours: Vec<&[u8]> = px.clone();
        colours.sort();
        colours.dedup();
        assert!(colours.len() > 10, "only {} colours", colours.len());
    }

    fn noisy_curve(seed: u64, n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let x = (i + 1) as f64 * 2048.0;
                let wobble = ((i as u64 * 7919 + seed * 104_729) % 1000) as f64 / 1000.0 - 0.5;
                (x, 3000.0 * (1.0 - (-x / 3e5).exp()) + 200.0 * wobble)
            })
            .collect()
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
            Series {
                name: "raw".into(),
                points: raw,
                band: None,
            },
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
        let one = [Series {
            name: "one".into(),
            points: vec![(5.0, 1.0)],
            band: None,
        }];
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
        let huge = [Series {
            name: "huge".into(),
            points: vec![(0.0, -f64::MAX), (1.0, f64::MAX)],
            band: None,
        }];
        let e = line_chart(&p, "t", "x", "y", &huge).unwrap_err();
        assert!(e.to_string().contains("too large"), "{e}");
        assert!(!p.exists());
    }

    #[test]
    fn bar_chart_writes_grouped_bars() {
        let d = tmp_dir("bar");
        let m = |n: &str, mean: f64, std: f64| (n.to_string(), mean, std);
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

    #[test]
    fn read_csv_column_reads_and_skips_missing_cells() {
        let d = tmp_dir("csv");
        let p = d.join("metrics.csv");
        std::fs::write(
            &p,
            "\u{feff}global_step,charts/episodic_return,losses/entropy\r\n\
             2048,15.5,4.2\r\n\
             4096,,4.1\r\n\
             \r\n\
             6144,36.25\n\
             8192,nan,4.0\n\
             10240, 1e3 ,3.9\n",
        )
        .unwrap();
        let v = read_csv_column(&p, "global_step", "charts/episodic_return").unwrap();
        assert_eq!(v, vec![(2048.0, 15.5), (6144.0, 36.25), (10240.0, 1000.0)]);
        // The short row has no entropy cell: skipped too.
        let v = read_csv_column(&p, "global_step", "losses/entropy").unwrap();
        assert_eq!(
            v.iter().map(|p| p.0).collect::<Vec<_>>(),
            [2048.0, 4096.0, 8192.0, 10240.0]
        );
    }

    #[test]
    fn read_csv_column_errors() {
        let d = tmp_dir("csv-err");
        let p = d.join("m.csv");
        std::fs::write(&p, "a,b\n1,2\n").unwrap();
        let e = read_csv_column(&p, "a", "c").unwrap_err().to_string();
        assert!(
            e.contains("no column \"c\"") && e.contains("available columns: a, b"),
            "{e}"
        );
        std::fs::write(&p, "a,b\n1,2\n3,x\n").unwrap();
        let e = read_csv_column(&p, "a", "b").unwrap_err().to_string();
        assert!(
            e.contains(":3:") && e.contains("\"x\" is not a number"),
            "{e}"
        );
        std::fs::write(&p, "\n\n").unwrap();
        assert!(
            read_csv_column(&p, "a", "b")
                .unwrap_err()
                .to_string()
                .contains("empty file")
        );
        assert!(read_csv_column(&d.join("missing.csv"), "a", "b").is_err());
    }

    #[test]
    fn mean_band_aligns_runs() {
        // Same grid: exact mean and population std.
        let a = vec![(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)];
        let b = vec![(0.0, 3.0), (1.0, 4.0), (2.0, 5.0)];
        let s = mean_band("m", &[a.clone(), b]).unwrap();
        assert_eq!(s.points, vec![(0.0, 2.0), (1.0, 3.0), (2.0, 4.0)]);
        assert_eq!(s.band.as_ref().unwrap()[0], (0.0, 1.0, 3.0));
        // Different grids: interpolated onto the union within the common range [0.5, 2].
        let c = vec![(0.5, 10.0), (2.5, 30.0), (f64::NAN, 0.0)];
        let s = mean_band("m", &[a.clone(), c]).unwrap();
        let xs: Vec<f64> = s.points.iter().map(|p| p.0).collect();
        assert_eq!(xs, vec![0.5, 1.0, 2.0]);
        assert!((s.points[0].1 - (1.5 + 10.0) / 2.0).abs() < 1e-12);
        assert!((s.points[2].1 - (3.0 + 25.0) / 2.0).abs() < 1e-12);
        // Unsorted input and a duplicated x are handled.
        let d = vec![(2.0, 3.0), (0.0, 1.0), (1.0, 1.0), (1.0, 3.0)];
        let s = mean_band("m", &[d, a.clone()]).unwrap();
        assert_eq!(s.points[1], (1.0, 2.0));
        // A single (non-empty) run comes back as it is.
        let s = mean_band("m", &[a.clone(), vec![]]).unwrap();
        assert_eq!((s.points, s.band), (a.clone(), None));
        // Long runs are resampled onto a uniform grid.
        let long: Vec<(f64, f64)> = (0..3000).map(|i| (i as f64 * 0.5, i as f64)).collect();
        let shifted: Vec<(f64, f64)> = (0..3000)
            .map(|i| (i as f64 * 0.5 + 0.25, i as f64))
            .collect();
        let s = mean_band("m", &[long, shifted]).unwrap();
        assert_eq!(s.points.len(), UNIFORM_GRID);
        assert_eq!(s.points.first().unwrap().0, 0.25);
        assert_eq!(s.points.last().unwrap().0, 1499.5);
    }

    #[test]
    fn smooth_averages_a_centred_window() {
        let pts: Vec<(f64, f64)> = (0..6).map(|i| (i as f64, (i * i) as f64)).collect();
        assert_eq!(smooth(&pts, 1), pts);
        let s = smooth(&pts, 3);
        let ys: Vec<f64> = s.iter().map(|p| p.1).collect();
        assert_eq!(
            ys,
            [0.5, 5.0 / 3.0, 14.0 / 3.0, 29.0 / 3.0, 50.0 / 3.0, 20.5]
        );
        assert_eq!(
            s.iter().map(|p| p.0).collect::<Vec<_>>(),
            [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        );
        // A window wider than the run averages everything; non-finite points are dropped.
        let s = smooth(&[(1.0, 2.0), (0.0, 4.0), (2.0, f64::NAN)], 100);
        assert_eq!(s, [(0.0, 3.0), (1.0, 3.0)]);
        assert!(smooth(&[], 5).is_empty());
    }

    #[test]
    fn mean_band_errors() {
        assert!(mean_band("m", &[]).is_err());
        assert!(mean_band("m", &[vec![], vec![(f64::NAN, 1.0)]]).is_err());
        let e = mean_band(
            "m",
            &[vec![(0.0, 1.0), (1.0, 1.0)], vec![(2.0, 1.0), (3.0, 1.0)]],
        )
        .unwrap_err();
        assert!(e.to_string().contains("no common x range"), "{e}");
    }

    #[test]
    fn tick_labels_are_compact() {
        let steps = 1e6; // an x axis of 0..1M steps
        assert_eq!(fmt_tick(0.0, steps), "0");
        assert_eq!(fmt_tick(1_000_000.0, steps), "1M");
        assert_eq!(fmt_tick(1_500_000.0, 2e6), "1.5M");
        assert_eq!(fmt_tick(250_000.0, steps), "250k");
        assert_eq!(fmt_tick(3306.0, 4000.0), "3306");
        assert_eq!(fmt_tick(-1500.0, 4000.0), "-1500");
        assert_eq!(fmt_tick(12_000.0, 400.0), "12000"); // no "12k" when ticks are 40 apart
        assert_eq!(fmt_tick(3306.25, 0.5), "3306.25");
        assert_eq!(fmt_tick(0.25, 1.0), "0.25");
        assert_eq!(fmt_tick(0.0003, 3e-4), "3e-4");
        assert_eq!(fmt_tick(0.000125, 3e-4), "1.25e-4");
        assert_eq!(fmt_tick(-6.8e-21, 3e-4), "0"); // rounding noise of a tick at zero
    }
}
