//! Result tables and their Parquet files. This is the only module that touches polars:
//! the physics builds plain rows, this module turns them into data frames and files.
//!
//! Files are written atomically (to `<name>.tmp` in the same directory, then renamed), so a
//! killed run never leaves a truncated table behind. Reading a results directory as the
//! union of its parts is the run layer's (`crate::run::sweep::scan_summaries`), which knows
//! the part layout.

use polars::prelude::*;
use std::fs::File;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a table could not be built, read or written.
#[derive(Debug, Error)]
pub enum ResultsError {
    /// A file or directory could not be read or written.
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// Polars could not read or write a Parquet file.
    #[error("{path}: {source}")]
    Polars { path: PathBuf, source: PolarsError },
    /// Rows or frames that do not fit together (types, columns, query).
    #[error("table: {0}")]
    Shape(String),
}

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A float (units in the column name).
    F64(f64),
    /// An integer (ids, counts).
    I64(i64),
    /// Text (labels, status, errors).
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
    /// An empty row.
    pub fn new() -> Self {
        Row(vec![])
    }
    /// Sets a cell (replacing one of the same name, else appending the column).
    pub fn set(&mut self, name: &str, v: impl Into<Value>) -> &mut Self {
        let v = v.into();
        if let Some(slot) = self.0.iter_mut().find(|(n, _)| n == name) {
            slot.1 = v;
        } else {
            self.0.push((name.to_string(), v));
        }
        self
    }
    /// The cell of a column, if the row has it.
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

/// A candidate's outcome: the `status` column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// It reached its periodic orbit; every result column is filled.
    Ok,
    /// It failed; `error` says why, result columns are NaN.
    Failed,
}

impl Status {
    /// The cell text: `ok` or `failed`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Failed => "failed",
        }
    }

    /// The status of a row (`None` when it has no known `status` cell).
    pub fn of(r: &Row) -> Option<Status> {
        match r.get("status") {
            Some(Value::Str(s)) if s == "ok" => Some(Status::Ok),
            Some(Value::Str(s)) if s == "failed" => Some(Status::Failed),
            _ => None,
        }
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
        // Never pass on a copied `ARROW:schema`: the reader trusts it over the file's own
        // columns (a timeseries written with a summary's metadata read back as the summary).
        .with_key_value_metadata(Some(KeyValueMetadata::from_static(metadata.iter().filter(|(k, _)| !is_writer_key(k)).cloned().collect())))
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

/// Reads a Parquet file's file-level key/value metadata.
pub fn parquet_metadata(path: &Path) -> Result<Vec<(String, String)>, ResultsError> {
    let f = File::open(path).map_err(|source| ResultsError::Io { path: path.to_path_buf(), source })?;
    let mut r = ParquetReader::new(f);
    let md = r.get_metadata().map_err(|source| ResultsError::Polars { path: path.to_path_buf(), source })?;
    Ok(md.key_value_metadata().iter().flatten().filter(|kv| !is_writer_key(&kv.key)).map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default())).collect())
}

/// Metadata keys the Parquet writer owns (the Arrow schema of the file itself).
fn is_writer_key(k: &str) -> bool {
    k == "ARROW:schema"
}

/// The rows of a frame (the inverse of [`to_frame`]): integer columns become `I64`, float
/// columns `F64`, strings `Str`, other types their string form; a null cell is left out.
pub fn frame_to_rows(df: &DataFrame) -> Result<Vec<Row>, ResultsError> {
    let shape = |e: PolarsError| ResultsError::Shape(e.to_string());
    let mut rows = vec![Row::new(); df.height()];
    for c in df.columns() {
        let name = c.name().to_string();
        let s = c.as_materialized_series();
        match s.dtype() {
            DataType::Float64 | DataType::Float32 => {
                let v = s.cast(&DataType::Float64).map_err(shape)?;
                for (r, x) in rows.iter_mut().zip(v.f64().map_err(shape)?.iter()) {
                    if let Some(x) = x {
                        r.0.push((name.clone(), Value::F64(x)));
                    }
                }
            }
            d if d.is_integer() || d.is_bool() => {
                let v = s.cast(&DataType::Int64).map_err(shape)?;
                for (r, x) in rows.iter_mut().zip(v.i64().map_err(shape)?.iter()) {
                    if let Some(x) = x {
                        r.0.push((name.clone(), Value::I64(x)));
                    }
                }
            }
            _ => {
                let v = s.cast(&DataType::String).map_err(shape)?;
                for (r, x) in rows.iter_mut().zip(v.str().map_err(shape)?.iter()) {
                    if let Some(x) = x {
                        r.0.push((name.clone(), Value::Str(x.to_string())));
                    }
                }
            }
        }
    }
    Ok(rows)
}

/// Stacks frames whose columns differ (e.g. timeseries of designs with different numbers
/// of orifice rows): columns are the union in first-seen order, missing cells null. A
/// column's type is taken from the first frame that has it.
pub fn concat_diagonal(frames: Vec<DataFrame>) -> Result<DataFrame, ResultsError> {
    let shape = |e: PolarsError| ResultsError::Shape(e.to_string());
    let mut names: Vec<(PlSmallStr, DataType)> = vec![];
    for f in &frames {
        for c in f.columns() {
            if !names.iter().any(|(n, _)| n == c.name()) {
                names.push((c.name().clone(), c.dtype().clone()));
            }
        }
    }
    let mut out: Option<DataFrame> = None;
    for f in frames {
        let h = f.height();
        let mut cols = Vec::with_capacity(names.len());
        for (n, dt) in &names {
            cols.push(match f.column(n.as_str()) {
                Ok(c) if c.dtype() == dt => c.clone(),
                Ok(c) => c.cast(dt).map_err(shape)?,
                Err(_) => Column::full_null(n.clone(), h, dt),
            });
        }
        let f = DataFrame::new(h, cols).map_err(shape)?;
        match &mut out {
            Some(o) => {
                o.vstack_mut(&f).map_err(shape)?;
            }
            None => out = Some(f),
        }
    }
    let mut out = out.unwrap_or_default();
    out.rechunk_mut();
    Ok(out)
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

/// Ranks summaries: optional filter, sort by `by` (descending unless `ascending`; NaN and
/// null last, ties by `candidate_id`), top N, and a 1-based `rank` column in front (any
/// stored `rank` column, e.g. a merged summary's, is replaced).
pub fn rank(lf: LazyFrame, by: &str, ascending: bool, filter: Option<&str>, top: Option<usize>) -> Result<DataFrame, ResultsError> {
    let mut lf = lf;
    let names: Vec<String> = lf.collect_schema().map_err(|e| ResultsError::Shape(e.to_string()))?.iter_names().map(|n| n.to_string()).collect();
    if names.iter().any(|n| n == "rank") {
        lf = lf.select(names.iter().filter(|n| *n != "rank").map(|n| col(n.as_str())).collect::<Vec<_>>());
    }
    if let Some(f) = filter {
        lf = lf.filter(parse_filter(f)?);
    }
    // Polars orders NaN above every number: map it to null so failed rows go last.
    let key = if matches!(lf.collect_schema().map_err(|e| ResultsError::Shape(e.to_string()))?.get(by), Some(DataType::Float64 | DataType::Float32)) {
        col(by).fill_nan(lit(NULL))
    } else {
        col(by)
    };
    let mut keys = vec![key];
    let mut desc = vec![!ascending];
    if names.iter().any(|n| n == "candidate_id") && by != "candidate_id" {
        keys.push(col("candidate_id"));
        desc.push(false);
    }
    lf = lf.sort_by_exprs(keys, SortMultipleOptions::default().with_order_descending_multi(desc).with_nulls_last(true).with_maintain_order(true));
    if let Some(n) = top {
        lf = lf.limit(n as IdxSize);
    }
    let df = lf.collect().map_err(|e| ResultsError::Shape(e.to_string()))?;
    let n = df.height();
    let mut df = df;
    df.insert_column(0, Column::new("rank".into(), (1..=n as i64).collect::<Vec<i64>>())).map_err(|e| ResultsError::Shape(e.to_string()))?;
    Ok(df)
}
