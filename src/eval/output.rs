//! Writing the evaluation results: CSV (comma-separated, a header line, `.`
//! decimals, empty cell = no value) and pretty JSON, each written atomically
//! (`io::atomic::write_atomic`) into the output folder.

use super::EvalError;
use crate::io::atomic::write_atomic;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A CSV table: a header and rows of cells, all as text.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows (each as long as the header).
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    /// A table with these column names.
    pub fn new(header: &[&str]) -> Csv {
        Csv {
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row.
    pub fn push(&mut self, row: Vec<String>) {
        self.rows.push(row);
    }

    /// The text: header line, one line per row, `\n` line ends.
    pub fn to_text(&self) -> String {
        let mut s = self.header.join(",");
        s.push('\n');
        for r in &self.rows {
            s.push_str(&r.join(","));
            s.push('\n');
        }
        s
    }

    /// Parses text written by [`Csv::to_text`] (no quoting); `source`
    /// names the data in errors.
    pub fn parse(text: &str, source: &str) -> Result<Csv, EvalError> {
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| super::bad(source, "header", "empty CSV"))?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (n, line) in lines.enumerate() {
            let row: Vec<String> = line.split(',').map(str::to_string).collect();
            if row.len() != header.len() {
                return Err(super::bad(
                    source,
                    format!("line {}", n + 2),
                    format!("expected {} cells, found {}", header.len(), row.len()),
                ));
            }
            rows.push(row);
        }
        Ok(Csv { header, rows })
    }

    /// The column named `name` parsed as numbers (empty cells → `None`).
    pub fn column_f64(&self, name: &str) -> Option<Vec<Option<f64>>> {
        let c = self.header.iter().position(|h| h == name)?;
        Some(
            self.rows
                .iter()
                .map(|r| r.get(c).and_then(|x| x.parse().ok()))
                .collect(),
        )
    }
}

/// Text for a CSV cell (the tables are not quoted: commas and line breaks
/// become `;` and spaces).
pub fn text(s: &str) -> String {
    s.replace(',', ";").replace(['\n', '\r'], " ")
}

/// A number for a CSV cell (`{:.6}`; NaN or infinity → empty).
pub fn cell(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6}")
    } else {
        String::new()
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<PathBuf, EvalError> {
    write_atomic(path, bytes).map_err(|source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(path.to_path_buf())
}

/// Writes `dir/name.csv`.
pub fn write_csv(dir: &Path, name: &str, csv: &Csv) -> Result<PathBuf, EvalError> {
    write(&dir.join(format!("{name}.csv")), csv.to_text().as_bytes())
}

/// Writes `dir/name.md`.
pub fn write_markdown(dir: &Path, name: &str, text: &str) -> Result<PathBuf, EvalError> {
    write(&dir.join(format!("{name}.md")), text.as_bytes())
}

/// Writes `dir/name.json` (pretty).
pub fn write_json<T: Serialize>(dir: &Path, name: &str, value: &T) -> Result<PathBuf, EvalError> {
    let path = dir.join(format!("{name}.json"));
    let text = serde_json::to_string_pretty(value).map_err(|e| EvalError::Io {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    write(&path, text.as_bytes())
}

/// Creates the output folder (and parents) if needed.
pub fn ensure_dir(dir: &Path) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        path: dir.to_path_buf(),
        source,
    })
}

/// The files one evaluation wrote.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Written {
    /// `name.csv`.
    pub csv: PathBuf,
    /// `name.json`.
    pub json: PathBuf,
    /// `name.png` and whether it has text.
    pub png: super::plot::PlotOutcome,
}

/// Writes `dir/name.{csv,json,png}` (the folder is created if needed).
pub fn write_all<T: Serialize>(
    dir: &Path,
    name: &str,
    report: &T,
    csv: &Csv,
    chart: &super::plot::Chart,
) -> Result<Written, EvalError> {
    ensure_dir(dir)?;
    Ok(Written {
        csv: write_csv(dir, name, csv)?,
        json: write_json(dir, name, report)?,
        png: super::plot::save_png(dir, name, chart)?,
    })
}
