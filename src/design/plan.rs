//! `oilfilm plan`: the cases a study would run, counted and written to
//! `<out>/design.parquet` without running anything.
//!
//! Self-contained on purpose: it calls the runner (case numbering, design rows) and the
//! results writer, not the rest of `design`, so it can move into the run layer as it is.

use crate::study::Study;

/// What `plan` found and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanReport {
    /// Cases with a hybrid design (or every case of a study without `[hybrid]`).
    pub candidates: usize,
    /// Conventional baselines (one per machine and speed).
    pub baselines: usize,
    /// Points the sweep's constraints dropped (0 without a sweep).
    pub dropped: usize,
    /// Cases in all: candidates + baselines.
    pub cases: usize,
    /// The file written (`<out>/design.parquet`).
    pub path: std::path::PathBuf,
    /// Hash of the study file ([`Study::hash`]).
    pub study_hash: String,
    /// The sweep's seed (None without a sweep).
    pub seed: Option<u64>,
}

impl std::fmt::Display for PlanReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} candidates ({} dropped by constraints), {} conventional baseline{}: {} cases", self.candidates, self.dropped, self.baselines, if self.baselines == 1 { "" } else { "s" }, self.cases)
    }
}

/// Counts of a study's cases: (candidates, baselines, dropped).
pub fn counts(study: &Study) -> (usize, usize, usize) {
    let cases = crate::runner::cases(study);
    let baselines = if study.hybrid.is_some() { cases.iter().filter(|c| c.design.rows.is_empty()).count() } else { 0 };
    (cases.len() - baselines, baselines, study.design.as_ref().map_or(0, |d| d.dropped))
}

/// Writes the resolved design — one row per case as `run` would number them, with every
/// parameter — to `<out>/design.parquet` (metadata: study name, hash, sampler, seed,
/// counts), without running anything.
pub fn write_plan(study: &Study, out: &std::path::Path) -> Result<PlanReport, crate::results::ResultsError> {
    use crate::results::{to_frame, write_parquet, ResultsError};
    let cases = crate::runner::cases(study);
    let rows: Vec<crate::results::Row> = cases
        .iter()
        .map(|c| {
            let mut r = crate::runner::design_row(study, c);
            r.set("kind", if study.hybrid.is_some() && c.design.rows.is_empty() { "baseline" } else { "candidate" });
            r
        })
        .collect();
    let (candidates, baselines, dropped) = counts(study);
    let d = study.design.as_deref();
    let meta = vec![
        ("oilfilm_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("study_name".to_string(), study.study.name.clone()),
        ("study_hash".to_string(), study.hash()),
        ("sampler".to_string(), d.map_or("none", |d| d.sampler.as_str()).to_string()),
        ("seed".to_string(), d.map(|d| d.seed.to_string()).unwrap_or_default()),
        ("points".to_string(), d.map_or(cases.len(), |d| d.points).to_string()),
        ("candidates".to_string(), candidates.to_string()),
        ("dropped".to_string(), dropped.to_string()),
        ("baselines".to_string(), baselines.to_string()),
        ("study_toml".to_string(), study.source.as_ref().map(|s| s.1.clone()).unwrap_or_default()),
    ];
    std::fs::create_dir_all(out).map_err(|source| ResultsError::Io { path: out.to_path_buf(), source })?;
    let path = out.join("design.parquet");
    write_parquet(&path, &mut to_frame(&rows)?, &meta)?;
    Ok(PlanReport { candidates, baselines, dropped, cases: cases.len(), path, study_hash: study.hash(), seed: d.map(|d| d.seed) })
}
