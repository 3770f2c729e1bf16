//! Axes of the charts: value ranges with a margin, compact tick labels, the x axis of a line chart
//! (integer ticks only when its x values are integers, e.g. stage indices `0..=N`), and the
//! category axis of a bar chart.
use anyhow::{Result, bail};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;

/// Compact tick label of `v` on an axis spanning `span`: `1.5M`, `250k`, `3306`, `0.25`, `3e-4`,
/// `1.25e-4`, with enough decimals for ticks about `span / 10` apart, and rounding noise as `0`.
pub(super) fn fmt_tick(v: f64, span: f64) -> String {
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

/// `[lo, hi]` widened by 5% of its span on both sides (a unit-ish window around a single value),
/// or an error if the values are too large to span.
pub(super) fn padded(lo: f64, hi: f64, what: &str) -> Result<(f64, f64)> {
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
pub(super) fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Whether a tick position computed by plotters is an integer (up to its rounding noise).
fn is_integer_tick(v: f64) -> bool {
    (v - v.round()).abs() <= 1e-9 * v.abs().max(1.0)
}

/// Tick positions on an axis over `[lo, hi]` whose values are integers: `default` (plotters' own
/// choice) if it holds only integers, so that wide axes keep their usual ticks; otherwise the
/// multiples in `[lo, hi]` of the smallest step of 1, 2, 5, 10, 20, 50, … that gives at most
/// `max_points` ticks. If that leaves no tick (no integer in the range), `default` is kept.
pub(super) fn integer_ticks(
    default: Vec<f64>,
    (lo, hi): (f64, f64),
    max_points: usize,
) -> Vec<f64> {
    if max_points == 0 || default.iter().all(|&v| is_integer_tick(v)) {
        return default;
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return default;
    }
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    for exp in 0..=308 {
        for m in [1.0, 2.0, 5.0] {
            let step = m * 10f64.powi(exp);
            let (first, last) = ((lo / step).ceil(), (hi / step).floor());
            if last < first {
                return default; // no multiple of the step (nor of any larger one) in range
            }
            if last - first + 1.0 <= max_points as f64 {
                let n = (last - first) as usize + 1;
                return (0..n).map(|k| (first + k as f64) * step).collect();
            }
        }
    }
    default
}

/// At most this many x tick labels on a line chart (plotters' default, set explicitly so that the
/// tick tests see what the chart asks for).
pub(super) const MAX_X_LABELS: usize = 11;

/// The x axis of a line chart: plotters' f64 axis, whose ticks and grid lines are restricted to
/// integers (see [`integer_ticks`]) when `integer` is set, i.e. when every x value is an integer.
pub(super) struct LineAxis {
    inner: RangedCoordf64,
    integer: bool,
}

impl LineAxis {
    pub(super) fn new((lo, hi): (f64, f64), integer: bool) -> Self {
        Self {
            inner: (lo..hi).into(),
            integer,
        }
    }
}

impl Ranged for LineAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }
    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        let max_points = hint.max_num_points();
        let default = self.inner.key_points(hint);
        if !self.integer {
            return default;
        }
        let r = self.inner.range();
        integer_ticks(default, (r.start, r.end), max_points)
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// The x axis of a bar chart: group `i` spans `[i, i + 1)`, with its tick and label at `i + 0.5`.
/// (plotters' `with_key_points` would do, but its f64 flavour cannot be used with `configure_mesh`.)
pub(super) struct GroupAxis {
    n: usize,
    inner: RangedCoordf64,
}

impl GroupAxis {
    pub(super) fn new(n: usize) -> Self {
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

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::coord::ranged1d::BoldPoints;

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

    /// The x tick labels a line chart over the data range `[lo, hi]` gets, formatted as the chart
    /// formats them.
    fn x_labels(lo: f64, hi: f64, integer: bool) -> Vec<String> {
        let (a, b) = padded(lo, hi, "x").unwrap();
        LineAxis::new((a, b), integer)
            .key_points(BoldPoints(MAX_X_LABELS))
            .into_iter()
            .map(|v| fmt_tick(v, b - a))
            .collect()
    }

    #[test]
    fn stage_axes_get_integer_labels_only() {
        // Without the integer flag, stages 0..=3 get half-stage ticks (the bug this fixes).
        assert_eq!(
            x_labels(0.0, 3.0, false),
            ["0", "0.5", "1", "1.5", "2", "2.5", "3"]
        );
        assert_eq!(x_labels(0.0, 3.0, true), ["0", "1", "2", "3"]);
        // The quick preset's five stages, likewise.
        assert!(x_labels(0.0, 5.0, false).contains(&"4.5".to_string()));
        assert_eq!(x_labels(0.0, 5.0, true), ["0", "1", "2", "3", "4", "5"]);
        assert_eq!(x_labels(0.0, 2.0, true), ["0", "1", "2"]);
        assert_eq!(x_labels(1.0, 5.0, true), ["1", "2", "3", "4", "5"]);
        // A single stage, and π_0 alone (a unit window around 0).
        assert_eq!(x_labels(0.0, 1.0, true), ["0", "1"]);
        assert_eq!(x_labels(0.0, 0.0, true), ["0"]);
        // Many stages: a 1-2-5 step, still integers.
        assert_eq!(
            x_labels(0.0, 30.0, true),
            ["0", "5", "10", "15", "20", "25", "30"]
        );
        for hi in 1..=60 {
            for l in x_labels(0.0, hi as f64, true) {
                assert!(l.parse::<i64>().is_ok(), "stages 0..={hi}: label {l:?}");
            }
        }
    }

    #[test]
    fn integer_flag_leaves_wide_axes_as_they_are() {
        // A learning curve over 0..1M steps: plotters' ticks are integers already and are kept.
        for (lo, hi) in [(2048.0, 1e6), (0.0, 40_960.0), (0.0, 12.0)] {
            assert_eq!(
                x_labels(lo, hi, true),
                x_labels(lo, hi, false),
                "[{lo}, {hi}]"
            );
        }
        assert_eq!(x_labels(0.0, 1e6, true)[..3], ["0", "100k", "200k"]);
    }

    #[test]
    fn integer_ticks_chooser() {
        let half = vec![0.0, 0.5, 1.0, 1.5, 2.0];
        assert_eq!(
            integer_ticks(half.clone(), (-0.1, 2.1), 10),
            [0.0, 1.0, 2.0]
        );
        // Integer defaults are kept as they are, whatever the range.
        assert_eq!(
            integer_ticks(vec![0.0, 10.0], (-0.1, 12.0), 10),
            [0.0, 10.0]
        );
        // At most max_points: 0..=20 with at most 5 ticks takes a step of 5.
        assert_eq!(
            integer_ticks(vec![0.5], (0.0, 20.0), 5),
            [0.0, 5.0, 10.0, 15.0, 20.0]
        );
        assert_eq!(integer_ticks(vec![0.5], (0.0, 20.0), 3), [0.0, 10.0, 20.0]);
        // No integer in range, or no points wanted: the default stays.
        assert_eq!(integer_ticks(vec![0.5], (0.2, 0.8), 10), [0.5]);
        assert!(integer_ticks(vec![], (0.0, 1.0), 0).is_empty());
        assert_eq!(integer_ticks(half.clone(), (f64::NAN, 2.0), 10), half);
    }
}
