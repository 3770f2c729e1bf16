//! PNG charts of training runs: learning curves (with a shaded ±std band over seeds) and grouped
//! bar charts with error whiskers (a Table-1-style comparison of methods per task).
//!
//! Files:
//! - `csv.rs`: reading `(x, y)` columns of a run's `metrics.csv` ([`read_csv_column`]);
//! - `stats.rs`: smoothing ([`smooth`]) and merging seeds into mean ± std ([`mean_band`],
//!   [`mean_std`]);
//! - `line_chart.rs`, `bar_chart.rs`: the two kinds of chart ([`line_chart()`], [`bar_chart()`]);
//! - `axis.rs`: tick choice and labels (integer ticks on stage axes), axis ranges;
//! - `canvas.rs`: the PNG canvas, the embedded font and the palette.
//!
//! Drawing uses `plotters` with its bitmap backend and no system fonts: the text is rendered with
//! the embedded DejaVu Sans (`assets/fonts/DejaVuSans.ttf`, Bitstream Vera licence beside it)
//! through `ab_glyph`, so the charts need neither fontconfig nor freetype. The RGB buffer is encoded
//! with the `png` crate.
//!
//! Input checks: non-finite values (NaN, ±inf) are skipped, not drawn; nothing to draw at all is an
//! error, never a panic or an empty picture.
mod axis;
mod bar_chart;
mod canvas;
mod csv;
mod line_chart;
mod stats;
#[cfg(test)]
mod test_util;

pub use bar_chart::{BAR_CHART_HEIGHT, BarGroup, bar_chart};
pub use canvas::write_png;
pub use csv::read_csv_column;
pub use line_chart::{LINE_CHART_SIZE, line_chart};
pub use stats::{mean_band, mean_std, smooth};

/// One curve of a [`line_chart()`].
///
/// A series whose x values are all integers (e.g. stage indices `0..=N`) gets integer x ticks
/// only; see [`line_chart()`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// Legend entry (an empty name gets no entry).
    pub name: String,
    /// `(x, y)` points; drawn in increasing `x` order.
    pub points: Vec<(f64, f64)>,
    /// Optional shaded band `(x, lo, hi)`, e.g. mean ± std over seeds (see [`mean_band`]).
    pub band: Option<Vec<(f64, f64, f64)>>,
}
