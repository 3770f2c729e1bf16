//! Reading a run's `metrics.csv` (`global_step,charts/episodic_return,...`, as written by
//! `serl-bench train`) into `(x, y)` points.
use anyhow::{Context, Result, anyhow, bail};
use std::path::Path;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::test_util::tmp_dir;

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
}
