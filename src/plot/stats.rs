//! Statistics of curves: smoothing one run (a centred moving average), and merging runs of the
//! same curve (seeds) into mean ± std over a common x grid, with linear interpolation.
use super::Series;
use anyhow::{Result, anyhow, bail};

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
    let grid = common_grid(&runs).map_err(|(lo, hi)| {
        anyhow!(
            "{name}: the {} runs cover no common x range (latest start {lo}, earliest end {hi})",
            runs.len()
        )
    })?;
    let mut points = Vec::with_capacity(grid.len());
    let mut band = Vec::with_capacity(grid.len());
    for x in grid {
        let ys: Vec<f64> = runs.iter().map(|r| interp(r, x)).collect();
        let Some((mean, std)) = mean_std(&ys) else {
            continue; // not reached: there are at least two runs
        };
        points.push((x, mean));
        band.push((x, mean - std, mean + std));
    }
    Ok(Series {
        name,
        points,
        band: Some(band),
    })
}

/// The x grid [`mean_band`] averages non-empty, cleaned `runs` on: their x values inside the range
/// all of them cover, or a uniform grid of [`UNIFORM_GRID`] points over it if there are more than
/// [`MAX_GRID`]. Errors with `(latest start, earliest end)` if the runs share no x range.
fn common_grid(runs: &[Vec<(f64, f64)>]) -> std::result::Result<Vec<f64>, (f64, f64)> {
    let lo = runs
        .iter()
        .map(|r| r[0].0)
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = runs
        .iter()
        .map(|r| r[r.len() - 1].0)
        .fold(f64::INFINITY, f64::min);
    if lo > hi {
        return Err((lo, hi));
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
    Ok(grid)
}

/// Mean and population standard deviation (as `np.std`, dividing by n) of `values`, e.g. one
/// score over seeds; `None` if there are none. Non-finite values are not filtered out.
pub fn mean_std(values: &[f64]) -> Option<(f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = (values.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / n).sqrt();
    Some((mean, std))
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
    fn mean_std_by_hand() {
        // The textbook example: mean 5, population std 2.
        assert_eq!(
            mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]),
            Some((5.0, 2.0))
        );
        assert_eq!(mean_std(&[1.0, 2.0]), Some((1.5, 0.5)));
        assert_eq!(mean_std(&[3.0]), Some((3.0, 0.0)));
        assert_eq!(mean_std(&[]), None);
        // (10 + 10 + 10 + 14) / 4 = 11; ((1 + 1 + 1 + 9) / 4)^½ = √3.
        let (m, s) = mean_std(&[10.0, 10.0, 14.0, 10.0]).unwrap();
        assert_eq!(m, 11.0);
        assert!((s - 3f64.sqrt()).abs() < 1e-15, "{s}");
    }

    #[test]
    fn mean_band_over_eight_seeds_by_hand() {
        // Eight seeds logged at x = 0, 1, 2: at x = 0 the textbook values (mean 5, std 2), at
        // x = 1 all equal (std 0), at x = 2 four 0s and four 2s (mean 1, std 1).
        let at0 = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let seeds: Vec<Vec<(f64, f64)>> = (0..8)
            .map(|i| {
                vec![
                    (0.0, at0[i]),
                    (1.0, 3.0),
                    (2.0, if i % 2 == 0 { 0.0 } else { 2.0 }),
                ]
            })
            .collect();
        let s = mean_band("8 seeds", &seeds).unwrap();
        assert_eq!(s.name, "8 seeds");
        assert_eq!(s.points, [(0.0, 5.0), (1.0, 3.0), (2.0, 1.0)]);
        assert_eq!(
            s.band.unwrap(),
            [(0.0, 3.0, 7.0), (1.0, 3.0, 3.0), (2.0, 0.0, 2.0)]
        );
        // Smoothing each seed first (window 3) and then merging: at x = 0 each seed becomes the
        // mean of its first two points, (y0 + 3) / 2, so mean (5 + 3) / 2 = 4 and std 2 / 2 = 1.
        let smoothed: Vec<Vec<(f64, f64)>> = seeds.iter().map(|r| smooth(r, 3)).collect();
        let s = mean_band("smoothed", &smoothed).unwrap();
        assert_eq!(s.points[0], (0.0, 4.0));
        assert_eq!(s.band.unwrap()[0], (0.0, 3.0, 5.0));
    }

    #[test]
    fn smooth_even_windows_and_duplicates_by_hand() {
        let pts: Vec<(f64, f64)> = (0..6).map(|i| (i as f64, (i * i) as f64)).collect();
        // Window 2: the point and the next one.
        let ys: Vec<f64> = smooth(&pts, 2).iter().map(|p| p.1).collect();
        assert_eq!(ys, [0.5, 2.5, 6.5, 12.5, 20.5, 25.0]);
        // Window 4: one point before, two after, shrinking at the ends.
        let ys: Vec<f64> = smooth(&pts, 4).iter().map(|p| p.1).collect();
        assert_eq!(ys, [5.0 / 3.0, 3.5, 7.5, 13.5, 50.0 / 3.0, 20.5]);
        // Points with the same x are averaged first: (1 + 3) / 2 = 2.
        assert_eq!(
            smooth(&[(0.0, 1.0), (1.0, 5.0), (0.0, 3.0)], 1),
            [(0.0, 2.0), (1.0, 5.0)]
        );
        // Window 0 behaves as 1.
        assert_eq!(smooth(&pts, 0), pts);
    }
}
