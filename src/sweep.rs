//! Sweeps that lose nothing and run past one machine: results written in parts as
//! candidates finish, `--resume` after a crash, deterministic shards, and the union of parts
//! read back (ranking, merge).
//!
//! Layout of a results directory `<out>`:
//!
//! * `<out>/parts/<stem>.summary.parquet` — the raw summary rows (as
//!   [`runner::summary_row`] builds them, plus `backend`) of one batch of finished
//!   candidates; `<stem>.timeseries.parquet` and `<stem>.fields.parquet` beside it. The stem
//!   is `s<i>of<n>-<run id>-<seq>`: shard, the run that wrote it, batch number. A batch is
//!   flushed when `flush_s` seconds (default 10 s: a kill loses at most that much work) have
//!   passed since the last flush or it holds 256 candidates, and at the end. Each file is
//!   written to `<file>.tmp` in the same directory and renamed, and the summary part last,
//!   so its presence marks the batch complete: a timeseries part without one is the orphan
//!   of a kill and is never read.
//! * `<out>/summary.parquet`, `timeseries.parquet`, `fields.parquet` — the merged union,
//!   written at the end of an un-sharded run and by `oilfilm merge <out>`.
//!
//! **Union.** Summary parts are read in file-name order and a candidate is taken from the
//! first part that holds it (it is in two parts only when two processes ran it; every case
//! is deterministic, so both rows agree but for `wall_s`). The union is then sorted by
//! `candidate_id` and the derived columns are computed over it: the power-saving columns
//! ([`runner::add_power_saving`]; the conventional baseline of each speed is one of the
//! union's candidates, whichever shard ran it) and `rank`. They are never stored in parts —
//! computed per part they would depend on which candidates happened to share a part — so
//! `oilfilm rank` and [`crate::results::scan_summaries`] on an un-merged, half-finished or
//! sharded directory derive them the same way `merge` does.
//!
//! **rank.** 1 = best: highest `power_saving_w` in studies with `[hybrid]` designs (when any
//! candidate has a finite one), else thickest lowest film `h_min_um`; ties by
//! `candidate_id`. Only `status = "ok"` rows with a finite key are ranked; failed rows have
//! a null rank. `timeseries_top_k` keeps the timeseries of ranks 1…K in the merged file.
//!
//! **Shards.** Candidate k belongs to shard k mod n (round robin: neighbouring candidates —
//! one layout at rising pressures — cost alike, so shards get similar work). Without
//! `--shard i/n` the shard comes from the environment (see [`Shard::from_env`]).
//!
//! **Resume.** `--resume` reads the existing summary parts, refuses parts of another study
//! (their `study_hash` metadata differs) and runs only the shard's candidates that no part
//! holds — failed candidates included: a failure is a result, deterministic like the rest.
//! A run without `--resume` first removes earlier parts holding its shard's candidates and
//! parts of other studies, then starts afresh. Results are identical whatever the thread
//! count, the shard layout and however often a run was killed and resumed (`wall_s` aside).

use crate::results::{concat_diagonal, frame_to_rows, parquet_metadata, read_parquet, to_frame, write_parquet, ResultsError, Row, Value};
use crate::runner::{self, Case, CaseOutcome};
use crate::study::Study;
use polars::prelude::*;
use std::collections::{HashMap, HashSet};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SweepError {
    #[error(transparent)]
    Results(#[from] ResultsError),
    #[error("shard '{value}' ({source_name}): {message}")]
    Shard { value: String, source_name: String, message: String },
    #[error("{path}: results of another study (study_hash {found}, this study {expected}); run without --resume to start afresh, or use another --out")]
    OtherStudy { path: PathBuf, found: String, expected: String },
    #[error("{dir}: {have} of {want} candidates present, missing candidate_id {missing}; run the missing shard(s) (with --resume) or merge with --partial")]
    Incomplete { dir: PathBuf, have: usize, want: usize, missing: String },
    #[error("{0}: no parts (parts/*.summary.parquet) to merge")]
    NoParts(PathBuf),
}

/// Which slice of the candidates a process runs: candidate k belongs to shard k mod `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// `i/n` with 0 ≤ i < n.
    pub fn parse(s: &str) -> Result<Shard, SweepError> {
        let bad = |m: &str| SweepError::Shard { value: s.to_string(), source_name: "--shard".into(), message: m.to_string() };
        let (i, n) = s.split_once('/').ok_or_else(|| bad("expected i/n, e.g. 0/4"))?;
        let i: usize = i.trim().parse().map_err(|_| bad("expected i/n with whole numbers, e.g. 0/4"))?;
        let n: usize = n.trim().parse().map_err(|_| bad("expected i/n with whole numbers, e.g. 0/4"))?;
        Shard::new(i, n).map_err(|m| bad(&m))
    }

    fn new(index: usize, count: usize) -> Result<Shard, String> {
        if count == 0 {
            return Err("the shard count n must be ≥ 1".into());
        }
        if index >= count {
            return Err(format!("the shard index must satisfy 0 ≤ i < n = {count}"));
        }
        Ok(Shard { index, count })
    }

    /// The shard from the environment, `None` when no variable names one:
    ///
    /// * Slurm job arrays: `SLURM_ARRAY_TASK_ID` − `SLURM_ARRAY_TASK_MIN` (0 when unset) of
    ///   `SLURM_ARRAY_TASK_COUNT` (the array must be contiguous, e.g. `--array=0-7`);
    /// * Kubernetes Indexed Jobs: `JOB_COMPLETION_INDEX` of `OILFILM_SHARD_COUNT` — Kubernetes
    ///   does not export the completion count, so the manifest sets `OILFILM_SHARD_COUNT` to
    ///   its `completions` (a missing count is an error, not a silent 1).
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, SweepError> {
        let num = |name: &str| -> Result<Option<usize>, SweepError> {
            match get(name) {
                None => Ok(None),
                Some(v) if v.trim().is_empty() => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| SweepError::Shard { value: v.clone(), source_name: name.into(), message: "not a whole number".into() }),
            }
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let src = "SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT";
            let err = |m: String| SweepError::Shard { value: format!("{id}"), source_name: src.into(), message: m };
            let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| err("SLURM_ARRAY_TASK_COUNT is not set".into()))?;
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let index = id.checked_sub(min).ok_or_else(|| err(format!("task id below SLURM_ARRAY_TASK_MIN = {min}")))?;
            return Shard::new(index, count).map(Some).map_err(|m| err(format!("{m} (use a contiguous array such as --array=0-{})", count.saturating_sub(1))));
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let src = "JOB_COMPLETION_INDEX/OILFILM_SHARD_COUNT";
            let err = |m: String| SweepError::Shard { value: format!("{index}"), source_name: src.into(), message: m };
            let count = num("OILFILM_SHARD_COUNT")?.ok_or_else(|| err("OILFILM_SHARD_COUNT is not set (set it to the Job's completions)".into()))?;
            return Shard::new(index, count).map(Some).map_err(err);
        }
        Ok(None)
    }

    pub fn owns(&self, candidate_id: usize) -> bool {
        candidate_id % self.count == self.index
    }
}

/// How `run` goes about a sweep.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub shard: Shard,
    pub resume: bool,
    /// Seconds between part flushes (0: one part per finished candidate).
    pub flush_s: f64,
    /// Most candidates in one part.
    pub batch_max: usize,
    /// Seconds between progress log lines when stderr is not a terminal.
    pub progress_s: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions { shard: Shard::default(), resume: false, flush_s: 10.0, batch_max: 256, progress_s: 10.0 }
    }
}

/// What `run` did.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub shard: Shard,
    /// Candidates of this shard.
    pub owned: usize,
    /// Found finished in existing parts (resume).
    pub skipped: usize,
    pub ran: usize,
    pub failed: usize,
    pub parts_written: usize,
    /// The merged union, for an un-sharded run.
    pub merged: Option<MergeReport>,
}

/// What `merge` wrote.
#[derive(Debug, Clone)]
pub struct MergeReport {
    pub dir: PathBuf,
    pub candidates: usize,
    pub failed: usize,
    pub missing: Vec<i64>,
    /// The merged summary rows (derived columns included), by candidate_id.
    pub rows: Vec<Row>,
}

const SUMMARY: &str = "summary";
const TIMESERIES: &str = "timeseries";
const FIELDS: &str = "fields";

fn part_path(stem: &Path, kind: &str) -> PathBuf {
    let name = format!("{}.{kind}.parquet", stem.file_name().and_then(|s| s.to_str()).unwrap_or_default());
    stem.with_file_name(name)
}

/// The summary part files of a results directory, in file-name order.
pub fn summary_parts(dir: &Path) -> Result<Vec<PathBuf>, ResultsError> {
    let parts = dir.join("parts");
    let rd = match std::fs::read_dir(&parts) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(source) => return Err(ResultsError::Io { path: parts, source }),
    };
    let mut out = vec![];
    for e in rd {
        let e = e.map_err(|source| ResultsError::Io { path: parts.clone(), source })?;
        let name = e.file_name().to_string_lossy().to_string();
        if name.ends_with(".summary.parquet") {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

fn stem_of(summary_part: &Path) -> PathBuf {
    let name = summary_part.file_name().and_then(|s| s.to_str()).unwrap_or_default();
    summary_part.with_file_name(name.trim_end_matches(".summary.parquet"))
}

fn meta_get<'a>(meta: &'a [(String, String)], key: &str) -> Option<&'a str> {
    meta.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

fn cid(r: &Row) -> i64 {
    match r.get("candidate_id") {
        Some(Value::I64(v)) => *v,
        Some(Value::F64(v)) => *v as i64,
        _ => -1,
    }
}

fn f64_of(r: &Row, k: &str) -> f64 {
    match r.get(k) {
        Some(Value::F64(v)) => *v,
        Some(Value::I64(v)) => *v as f64,
        _ => f64::NAN,
    }
}

/// File metadata of every table a run writes: version, study text and its hash, backend.
pub fn metadata(study: &Study, backend: &str, shard: Shard) -> Vec<(String, String)> {
    vec![
        ("oilfilm_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("study_name".to_string(), study.study.name.clone()),
        ("study_hash".to_string(), study.hash()),
        ("study_toml".to_string(), study.source.as_ref().map(|s| s.1.clone()).unwrap_or_default()),
        ("backend".to_string(), backend.to_string()),
        ("shard".to_string(), shard.to_string()),
    ]
}

/// Adds the derived columns to a union of raw summary rows: sorts by candidate_id, the
/// power-saving columns (studies with `[hybrid]`) and `rank` (see the module docs).
pub fn derive(study: &Study, rows: &mut Vec<Row>) {
    rows.sort_by_key(cid);
    if study.hybrid.is_some() {
        runner::add_power_saving(rows);
    }
    let ok = |r: &Row| r.get("status") == Some(&Value::Str("ok".into()));
    let key = if study.hybrid.is_some() && rows.iter().any(|r| ok(r) && f64_of(r, "power_saving_w").is_finite()) { "power_saving_w" } else { "h_min_um" };
    let mut order: Vec<(f64, i64, usize)> = rows.iter().enumerate().filter(|(_, r)| ok(r) && f64_of(r, key).is_finite()).map(|(i, r)| (f64_of(r, key), cid(r), i)).collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    for (k, (_, _, i)) in order.into_iter().enumerate() {
        rows[i].set("rank", (k + 1) as i64);
    }
}

/// A frame of derived summary rows with `rank` as the first column.
pub fn summary_frame(rows: &[Row]) -> Result<DataFrame, ResultsError> {
    let df = to_frame(rows)?;
    let mut names: Vec<String> = df.get_column_names().iter().map(|s| s.to_string()).collect();
    if let Some(i) = names.iter().position(|n| n == "rank") {
        let r = names.remove(i);
        names.insert(0, r);
    }
    df.select(names).map_err(|e| ResultsError::Shape(e.to_string()))
}

/// The union of the parts of one study.
pub struct Union {
    pub study: Study,
    /// Metadata of the first part (version, study text and hash).
    pub meta: Vec<(String, String)>,
    /// Derived summary rows by candidate_id.
    pub rows: Vec<Row>,
    /// Each part's stem with the candidate ids taken from it.
    sources: Vec<(PathBuf, HashSet<i64>)>,
}

impl Union {
    pub fn summary_frame(&self) -> Result<DataFrame, ResultsError> {
        summary_frame(&self.rows)
    }

    /// The union of the parts' `kind` tables (timeseries, fields), rows of `only` ids when
    /// given, sorted by candidate_id (each candidate's own row order kept), columns in a
    /// canonical order; `None` when no part has such a table.
    fn table(&self, kind: &str, only: Option<&HashSet<i64>>) -> Result<Option<DataFrame>, ResultsError> {
        let shape = |e: PolarsError| ResultsError::Shape(e.to_string());
        let mut frames = vec![];
        for (stem, ids) in &self.sources {
            let p = part_path(stem, kind);
            if !p.exists() {
                continue;
            }
            let df = read_parquet(&p)?;
            let c = df.column("candidate_id").map_err(shape)?.i64().map_err(shape)?.clone();
            let mask: Vec<bool> = c.iter().map(|v| v.is_some_and(|v| ids.contains(&v) && only.is_none_or(|o| o.contains(&v)))).collect();
            frames.push(df.filter(&BooleanChunked::from_slice("keep".into(), &mask)).map_err(shape)?);
        }
        if frames.is_empty() {
            return Ok(None);
        }
        let df = concat_diagonal(frames)?;
        let df = df.sort(["candidate_id"], SortMultipleOptions::default().with_maintain_order(true)).map_err(shape)?;
        // Column order by first non-null row, so it does not depend on how candidates
        // happened to be batched into parts (a resumed run batches differently).
        let mut order: Vec<(usize, usize, String)> = vec![];
        for (pos, c) in df.columns().iter().enumerate() {
            let first = c.as_materialized_series().is_not_null().iter().position(|v| v == Some(true)).unwrap_or(usize::MAX);
            order.push((first, pos, c.name().to_string()));
        }
        order.sort();
        df.select(order.into_iter().map(|o| o.2)).map(Some).map_err(shape)
    }
}

/// The unions of the given summary part files, one per study (by `study_hash`), in the order
/// their studies first appear.
pub fn unions(parts: &[PathBuf]) -> Result<Vec<Union>, ResultsError> {
    let mut groups: Vec<(String, Vec<(PathBuf, Vec<(String, String)>)>)> = vec![];
    for p in parts {
        let meta = parquet_metadata(p)?;
        let h = meta_get(&meta, "study_hash").unwrap_or_default().to_string();
        match groups.iter_mut().find(|g| g.0 == h) {
            Some(g) => g.1.push((p.clone(), meta)),
            None => groups.push((h, vec![(p.clone(), meta)])),
        }
    }
    let mut out = vec![];
    for (_, mut files) in groups {
        files.sort_by(|a, b| a.0.cmp(&b.0));
        let meta = files[0].1.clone();
        let text = meta_get(&meta, "study_toml").unwrap_or_default();
        let study = Study::from_str_named(text, &format!("{} (study_toml metadata)", files[0].0.display())).map_err(|e| ResultsError::Shape(e.to_string()))?;
        let mut seen: HashSet<i64> = HashSet::new();
        let mut rows = vec![];
        let mut sources = vec![];
        for (p, _) in &files {
            let mut ids = HashSet::new();
            for r in frame_to_rows(&read_parquet(p)?)? {
                let id = cid(&r);
                if seen.insert(id) {
                    ids.insert(id);
                    rows.push(r);
                }
            }
            sources.push((stem_of(p), ids));
        }
        derive(&study, &mut rows);
        out.push(Union { study, meta, rows, sources });
    }
    Ok(out)
}

/// The union of one results directory's parts (`None` without parts); parts of several
/// studies in one directory are an error.
pub fn dir_union(dir: &Path) -> Result<Option<Union>, ResultsError> {
    let parts = summary_parts(dir)?;
    if parts.is_empty() {
        return Ok(None);
    }
    let mut u = unions(&parts)?;
    if u.len() > 1 {
        return Err(ResultsError::Shape(format!(
            "{}: parts of {} different studies ({}); move them to separate directories",
            dir.display(),
            u.len(),
            u.iter().map(|u| u.study.study.name.clone()).collect::<Vec<_>>().join(", ")
        )));
    }
    Ok(u.pop())
}

/// Writes the union of `dir`'s parts as `<dir>/summary.parquet` (ranked, derived columns),
/// `timeseries.parquet` (the best `timeseries_top_k`, or all) and `fields.parquet`. Fails
/// when candidates of the study are missing, unless `partial`.
pub fn merge(dir: &Path, partial: bool) -> Result<MergeReport, SweepError> {
    let u = dir_union(dir)?.ok_or_else(|| SweepError::NoParts(dir.to_path_buf()))?;
    let have: HashSet<i64> = u.rows.iter().map(cid).collect();
    let want: Vec<i64> = runner::cases(&u.study).iter().map(|c| c.candidate_id as i64).collect();
    let missing: Vec<i64> = want.iter().copied().filter(|i| !have.contains(i)).collect();
    if !missing.is_empty() && !partial {
        let mut m: Vec<String> = missing.iter().take(10).map(|i| i.to_string()).collect();
        if missing.len() > 10 {
            m.push(format!("… ({} in all)", missing.len()));
        }
        return Err(SweepError::Incomplete { dir: dir.to_path_buf(), have: have.len(), want: want.len(), missing: m.join(", ") });
    }
    let mut meta = u.meta.clone();
    meta.retain(|(k, _)| k != "shard");
    write_parquet(&dir.join("summary.parquet"), &mut u.summary_frame()?, &meta)?;
    if u.study.output.timeseries {
        let top: Option<HashSet<i64>> = u.study.output.timeseries_top_k.map(|k| {
            u.rows.iter().filter(|r| matches!(r.get("rank"), Some(Value::I64(n)) if (*n as usize) <= k)).map(cid).collect()
        });
        let mut ts = u.table(TIMESERIES, top.as_ref())?.unwrap_or_default();
        write_parquet(&dir.join("timeseries.parquet"), &mut ts, &meta)?;
    }
    if let Some(mut f) = u.table(FIELDS, None)? {
        write_parquet(&dir.join("fields.parquet"), &mut f, &meta)?;
    }
    let failed = u.rows.iter().filter(|r| r.get("status") != Some(&Value::Str("ok".into()))).count();
    Ok(MergeReport { dir: dir.to_path_buf(), candidates: u.rows.len(), failed, missing, rows: u.rows })
}

/// Progress of a sweep: a bar (done, failures, ETA) on a terminal, a log line every
/// `every_s` seconds otherwise (CI, Slurm and Kubernetes logs); failures are reported as
/// they happen either way.
pub struct Progress {
    total: usize,
    done: usize,
    failed: usize,
    t0: Instant,
    last: Instant,
    every_s: f64,
    bar: Option<indicatif::ProgressBar>,
    tag: String,
}

impl Progress {
    /// `total` candidates to run now, `tag` prefixes the log lines (e.g. the shard).
    pub fn new(total: usize, every_s: f64, tag: &str) -> Progress {
        let bar = if std::io::stderr().is_terminal() && total > 0 {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template("{prefix}[{elapsed_precise}] {bar:36} {pos}/{len} candidates, {msg} ETA {eta}")
                    .expect("static template")
                    .progress_chars("=> "),
            );
            b.set_prefix(tag.to_string());
            b.set_message("0 failed,");
            Some(b)
        } else {
            None
        };
        let now = Instant::now();
        Progress { total, done: 0, failed: 0, t0: now, last: now, every_s, bar, tag: tag.to_string() }
    }

    fn eta_s(&self) -> f64 {
        let el = self.t0.elapsed().as_secs_f64();
        if self.done == 0 { f64::NAN } else { el / self.done as f64 * (self.total - self.done) as f64 }
    }

    /// One candidate finished.
    pub fn finished(&mut self, o: &CaseOutcome) {
        self.done += 1;
        if let Err(e) = &o.result {
            self.failed += 1;
            let line = format!("{}candidate {} ({}) failed: {e}", self.tag, o.case.candidate_id, o.case.label);
            match &self.bar {
                Some(b) => b.println(line),
                None => eprintln!("{line}"),
            }
        }
        match &self.bar {
            Some(b) => {
                b.set_message(format!("{} failed,", self.failed));
                b.inc(1);
            }
            None => {
                if self.last.elapsed().as_secs_f64() >= self.every_s || self.done == self.total {
                    self.last = Instant::now();
                    self.log();
                }
            }
        }
    }

    fn log(&self) {
        eprintln!(
            "{}progress: {}/{} candidates done, {} failed, elapsed {:.0} s, ETA {:.0} s",
            self.tag,
            self.done,
            self.total,
            self.failed,
            self.t0.elapsed().as_secs_f64(),
            if self.done == self.total { 0.0 } else { self.eta_s() }
        );
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}

/// Everything a part holds for a batch: raw summary rows (+ `backend`), timeseries, fields.
fn write_part(study: &Study, stem: &Path, batch: &[CaseOutcome], backend: &str, meta: &[(String, String)]) -> Result<(), SweepError> {
    if study.output.timeseries {
        let ts: Vec<Row> = batch.iter().flat_map(|o| runner::timeseries_rows(study, o)).collect();
        if !ts.is_empty() {
            write_parquet(&part_path(stem, TIMESERIES), &mut to_frame(&ts)?, meta)?;
        }
    }
    let fields: Vec<Row> = batch.iter().flat_map(runner::field_rows).collect();
    if !fields.is_empty() {
        write_parquet(&part_path(stem, FIELDS), &mut to_frame(&fields)?, meta)?;
    }
    // Last: the summary part's presence marks the batch complete.
    let rows: Vec<Row> = batch.iter().map(|o| runner::raw_summary_row(study, o, backend)).collect();
    write_parquet(&part_path(stem, SUMMARY), &mut to_frame(&rows)?, meta)?;
    Ok(())
}

fn remove_part(summary_part: &Path) -> Result<(), ResultsError> {
    let stem = stem_of(summary_part);
    for kind in [SUMMARY, TIMESERIES, FIELDS] {
        let p = part_path(&stem, kind);
        match std::fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(ResultsError::Io { path: p, source }),
        }
    }
    Ok(())
}

/// Runs the shard's candidates of a study into `out` (see the module docs): parts as they
/// finish, resume, and for an un-sharded run the merged tables at the end.
pub fn run(study: &Study, out: &Path, opts: &RunOptions) -> Result<RunReport, SweepError> {
    let parts_dir = out.join("parts");
    std::fs::create_dir_all(&parts_dir).map_err(|source| ResultsError::Io { path: parts_dir.clone(), source })?;
    let shard = opts.shard;
    let mine: Vec<Case> = runner::cases(study).into_iter().filter(|c| shard.owns(c.candidate_id)).collect();
    let my_ids: HashSet<i64> = mine.iter().map(|c| c.candidate_id as i64).collect();
    let hash = study.hash();
    let mut done: HashSet<i64> = HashSet::new();
    for p in summary_parts(out)? {
        let meta = parquet_metadata(&p)?;
        let found = meta_get(&meta, "study_hash").unwrap_or_default().to_string();
        if found != hash {
            if opts.resume {
                return Err(SweepError::OtherStudy { path: p, found, expected: hash });
            }
            remove_part(&p)?;
            continue;
        }
        let ids: Vec<i64> = frame_to_rows(&read_parquet(&p)?)?.iter().map(cid).collect();
        if opts.resume {
            done.extend(ids.into_iter().filter(|i| my_ids.contains(i)));
        } else if ids.iter().any(|i| my_ids.contains(i)) {
            remove_part(&p)?;
        }
    }
    let todo: Vec<Case> = mine.iter().filter(|c| !done.contains(&(c.candidate_id as i64))).cloned().collect();
    let backend = runner::backend_label(study);
    let meta = metadata(study, &backend, shard);
    let run_id = format!(
        "{:011x}{:05x}",
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis()).unwrap_or(0),
        std::process::id() & 0xfffff
    );
    let tag = if shard.count > 1 { format!("shard {shard}: ") } else { String::new() };
    if !done.is_empty() {
        eprintln!("{tag}resume: {} of {} candidates already in {}, {} to run", done.len(), mine.len(), parts_dir.display(), todo.len());
    }
    let mut progress = Progress::new(todo.len(), opts.progress_s, &tag);
    let mut batch: Vec<CaseOutcome> = vec![];
    let mut seq = 0usize;
    let mut last_flush = Instant::now();
    let mut failed = 0usize;
    let flush = |batch: &mut Vec<CaseOutcome>, seq: &mut usize| -> Result<(), SweepError> {
        if batch.is_empty() {
            return Ok(());
        }
        let stem = parts_dir.join(format!("s{:04}of{:04}-{run_id}-{:06}", shard.index, shard.count, *seq));
        write_part(study, &stem, batch, &backend, &meta)?;
        *seq += 1;
        batch.clear();
        Ok(())
    };
    runner::run_cases(study, &todo, |o| {
        progress.finished(&o);
        failed += o.result.is_err() as usize;
        batch.push(o);
        if batch.len() >= opts.batch_max || last_flush.elapsed().as_secs_f64() >= opts.flush_s {
            flush(&mut batch, &mut seq)?;
            last_flush = Instant::now();
        }
        Ok::<(), SweepError>(())
    })?;
    flush(&mut batch, &mut seq)?;
    progress.finish();
    let merged = if shard.count == 1 { Some(merge(out, false)?) } else { None };
    Ok(RunReport { shard, owned: mine.len(), skipped: done.len(), ran: todo.len(), failed, parts_written: seq, merged })
}

/// Per-candidate lookup of derived rows (e.g. for printing).
pub fn by_id(rows: &[Row]) -> HashMap<i64, &Row> {
    rows.iter().map(|r| (cid(r), r)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    }

    #[test]
    fn shard_parse_accepts_i_of_n_and_names_bad_values() {
        assert_eq!(Shard::parse("2/3").unwrap(), Shard { index: 2, count: 3 });
        for (s, needle) in [("3/3", "0 ≤ i < n = 3"), ("1/0", "n must be ≥ 1"), ("a/2", "whole numbers"), ("2", "expected i/n")] {
            let e = Shard::parse(s).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains(s), "{s}: {e}");
        }
    }

    #[test]
    fn shard_from_slurm_and_kubernetes_environment() {
        assert_eq!(Shard::from_env(env(&[])).unwrap(), None);
        let s = Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "5"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_MIN", "3")])).unwrap();
        assert_eq!(s, Some(Shard { index: 2, count: 4 }));
        let s = Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "1"), ("OILFILM_SHARD_COUNT", "3")])).unwrap();
        assert_eq!(s, Some(Shard { index: 1, count: 3 }));
        let e = Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "1")])).unwrap_err().to_string();
        assert!(e.contains("OILFILM_SHARD_COUNT is not set"), "{e}");
        let e = Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_COUNT", "4")])).unwrap_err().to_string();
        assert!(e.contains("contiguous array"), "{e}");
    }

    #[test]
    fn shards_partition_the_candidates() {
        for n in 1..6 {
            for k in 0..50 {
                assert_eq!((0..n).filter(|&i| Shard { index: i, count: n }.owns(k)).count(), 1);
            }
        }
    }
}
