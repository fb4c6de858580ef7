//! Result tables and their Parquet files. This is the only module that touches polars:
//! the physics builds plain rows, this module turns them into data frames and files.
//!
//! Files are written atomically (to `<name>.tmp`, then renamed), so a killed run never
//! leaves a truncated table behind.

use polars::prelude::*;
use std::fs::File;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ResultsError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Polars { path: PathBuf, source: PolarsError },
    #[error("table: {0}")]
    Shape(String),
}

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    F64(f64),
    I64(i64),
    Str(String),
}

impl From<f64> for Value {
    fn from(v: f64) -> Self {
        Value::F64(v)
    }
}
impl From<i64> for Value {
    fn from(v: i64) -> Self {
        Value::I64(v)
    }
}
impl From<usize> for Value {
    fn from(v: usize) -> Self {
        Value::I64(v as i64)
    }
}
impl From<&str> for Value {
    fn from(v: &str) -> Self {
        Value::Str(v.to_string())
    }
}
impl From<String> for Value {
    fn from(v: String) -> Self {
        Value::Str(v)
    }
}

/// A row: ordered (column name, value) pairs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Row(pub Vec<(String, Value)>);

impl Row {
    pub fn new() -> Self {
        Row(vec![])
    }
    pub fn set(&mut self, name: &str, v: impl Into<Value>) -> &mut Self {
        let v = v.into();
        if let Some(slot) = self.0.iter_mut().find(|(n, _)| n == name) {
            slot.1 = v;
        } else {
            self.0.push((name.to_string(), v));
        }
        self
    }
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

/// Builds a data frame from rows. Columns are the union of the rows' names in first-seen
/// order; a missing cell is null. A column's type is that of its first non-null value;
/// integers in a float column are widened.
pub fn to_frame(rows: &[Row]) -> Result<DataFrame, ResultsError> {
    let mut names: Vec<String> = vec![];
    for r in rows {
        for (n, _) in &r.0 {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
    }
    let mut cols = Vec::with_capacity(names.len());
    for n in &names {
        let cells: Vec<Option<&Value>> = rows.iter().map(|r| r.get(n)).collect();
        let kind = cells.iter().flatten().next().cloned();
        let col = match kind {
            Some(Value::Str(_)) => {
                let v: Vec<Option<String>> = cells
                    .iter()
                    .map(|c| match c {
                        Some(Value::Str(s)) => Some(s.clone()),
                        Some(Value::F64(x)) => Some(x.to_string()),
                        Some(Value::I64(x)) => Some(x.to_string()),
                        None => None,
                    })
                    .collect();
                Column::new(n.as_str().into(), v)
            }
            Some(Value::I64(_)) if cells.iter().flatten().all(|c| matches!(c, Value::I64(_))) => {
                let v: Vec<Option<i64>> = cells.iter().map(|c| if let Some(Value::I64(x)) = c { Some(*x) } else { None }).collect();
                Column::new(n.as_str().into(), v)
            }
            _ => {
                let v: Vec<Option<f64>> = cells
                    .iter()
                    .map(|c| match c {
                        Some(Value::F64(x)) => Some(*x),
                        Some(Value::I64(x)) => Some(*x as f64),
                        _ => None,
                    })
                    .collect();
                Column::new(n.as_str().into(), v)
            }
        };
        cols.push(col);
    }
    DataFrame::new(rows.len(), cols).map_err(|e| ResultsError::Shape(e.to_string()))
}

/// Writes a frame as Parquet with file-level key/value metadata, atomically.
pub fn write_parquet(path: &Path, df: &mut DataFrame, metadata: &[(String, String)]) -> Result<(), ResultsError> {
    let tmp = path.with_extension("parquet.tmp");
    let io = |source| ResultsError::Io { path: tmp.clone(), source };
    let f = File::create(&tmp).map_err(io)?;
    ParquetWriter::new(f)
        .with_key_value_metadata(Some(KeyValueMetadata::from_static(metadata.to_vec())))
        .finish(df)
        .map_err(|source| ResultsError::Polars { path: tmp.clone(), source })?;
    std::fs::rename(&tmp, path).map_err(|source| ResultsError::Io { path: path.to_path_buf(), source })?;
    Ok(())
}

/// Reads a Parquet file into a frame.
pub fn read_parquet(path: &Path) -> Result<DataFrame, ResultsError> {
    let f = File::open(path).map_err(|source| ResultsError::Io { path: path.to_path_buf(), source })?;
    ParquetReader::new(f).finish().map_err(|source| ResultsError::Polars { path: path.to_path_buf(), source })
}

/// The summaries of one or many result directories (or summary files) as one LazyFrame.
pub fn scan_summaries(paths: &[PathBuf]) -> Result<LazyFrame, ResultsError> {
    let mut frames = vec![];
    for p in paths {
        let f = if p.is_dir() { p.join("summary.parquet") } else { p.clone() };
        frames.push(read_parquet(&f)?);
    }
    let mut it = frames.into_iter();
    let mut df = it.next().ok_or_else(|| ResultsError::Shape("no result directory given".into()))?;
    for other in it {
        df.vstack_mut(&other).map_err(|e| ResultsError::Shape(format!("summaries do not share columns: {e}")))?;
    }
    Ok(df.lazy())
}

/// Parses a filter such as `h_min_um > 6 and status == "ok"`: comparisons of a column with
/// a number or a quoted string, joined by `and`.
pub fn parse_filter(text: &str) -> Result<Expr, ResultsError> {
    let mut out: Option<Expr> = None;
    for clause in text.split(" and ") {
        let clause = clause.trim();
        let op = ["<=", ">=", "==", "!=", "<", ">"]
            .into_iter()
            .find(|op| clause.contains(op))
            .ok_or_else(|| ResultsError::Shape(format!("filter '{clause}': expected <column> <op> <value> with op one of < <= > >= == !=")))?;
        let (name, value) = clause.split_once(op).expect("op found above");
        let (name, value) = (name.trim(), value.trim());
        if name.is_empty() || value.is_empty() {
            return Err(ResultsError::Shape(format!("filter '{clause}': expected <column> <op> <value>")));
        }
        let rhs = if let Ok(v) = value.parse::<f64>() { lit(v) } else { lit(value.trim_matches('"').trim_matches('\'').to_string()) };
        let c = col(name);
        let e = match op {
            "<=" => c.lt_eq(rhs),
            ">=" => c.gt_eq(rhs),
            "==" => c.eq(rhs),
            "!=" => c.neq(rhs),
            "<" => c.lt(rhs),
            _ => c.gt(rhs),
        };
        out = Some(match out {
            Some(prev) => prev.and(e),
            None => e,
        });
    }
    out.ok_or_else(|| ResultsError::Shape("empty filter".into()))
}

/// Ranks summaries: optional filter, sort by `by` (descending unless `ascending`), top N, and
/// a 1-based `rank` column.
pub fn rank(lf: LazyFrame, by: &str, ascending: bool, filter: Option<&str>, top: Option<usize>) -> Result<DataFrame, ResultsError> {
    let mut lf = lf;
    if let Some(f) = filter {
        lf = lf.filter(parse_filter(f)?);
    }
    lf = lf.sort([by], SortMultipleOptions::default().with_order_descending(!ascending).with_nulls_last(true));
    if let Some(n) = top {
        lf = lf.limit(n as IdxSize);
    }
    let df = lf.collect().map_err(|e| ResultsError::Shape(e.to_string()))?;
    let n = df.height();
    let mut df = df;
    df.insert_column(0, Column::new("rank".into(), (1..=n as i64).collect::<Vec<i64>>())).map_err(|e| ResultsError::Shape(e.to_string()))?;
    Ok(df)
}
