//! The plots' access to a results directory: the Parquet tables an `oilfilm run` writes
//! (`summary.parquet`, `timeseries.parquet`, `fields.parquet`), their columns, the
//! candidates and their selection, the study text stored in the summary's metadata, and the
//! orifices a pressure map marks.

use super::{PlotError, PlotKind};
use crate::results::{parquet_metadata, read_parquet};
use polars::prelude::{DataFrame, DataType};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Whether `df` has a column `name`.
pub(super) fn has(df: &DataFrame, name: &str) -> bool {
    df.get_column_names().iter().any(|c| c.as_str() == name)
}

fn column_names(df: &DataFrame) -> Vec<String> {
    df.get_column_names().iter().map(|c| c.to_string()).collect()
}

/// Column `name` of `table` as f64 (nulls: NaN).
pub(super) fn f64_col(df: &DataFrame, table: &str, name: &str) -> Result<Vec<f64>, PlotError> {
    let err = |message: String| PlotError::Column { table: table.to_string(), column: name.to_string(), message };
    let c = df.column(name).map_err(|e| err(e.to_string()))?;
    let c = c.cast(&DataType::Float64).map_err(|e| err(format!("not numeric ({e})")))?;
    let ca = c.f64().map_err(|e| err(e.to_string()))?;
    Ok(ca.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

/// Column `name` of `table` as text (nulls: empty).
pub(super) fn str_col(df: &DataFrame, table: &str, name: &str) -> Result<Vec<String>, PlotError> {
    let err = |message: String| PlotError::Column { table: table.to_string(), column: name.to_string(), message };
    let c = df.column(name).map_err(|e| err(e.to_string()))?;
    let c = c.cast(&DataType::String).map_err(|e| err(e.to_string()))?;
    let ca = c.str().map_err(|e| err(e.to_string()))?;
    Ok(ca.iter().map(|v| v.unwrap_or("").to_string()).collect())
}

/// Fails with the columns of `cols` that `table` lacks, naming the plot `kind` that needs them.
pub(super) fn require(df: &DataFrame, table: &str, kind: &str, cols: &[&str], hint: &str) -> Result<(), PlotError> {
    let missing: Vec<&str> = cols.iter().copied().filter(|c| !has(df, c)).collect();
    if missing.is_empty() { Ok(()) } else { Err(PlotError::MissingColumns { kind: kind.to_string(), table: table.to_string(), missing: missing.join(", "), hint: hint.to_string() }) }
}

/// Numeric summary columns a sweep can put on its x axis (design parameters and results).
pub(super) fn numeric_columns(df: &DataFrame) -> Vec<String> {
    df.columns().iter().filter(|c| c.dtype().is_primitive_numeric()).map(|c| c.name().to_string()).collect()
}

/// One candidate of the summary table.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// The candidate's id (`candidate_id`).
    pub id: i64,
    /// Its label (`label`; "candidate <id>" when the run wrote none).
    pub label: String,
    /// Whether it succeeded (`status` "ok" or absent).
    pub ok: bool,
    /// Why it failed (`error`; empty when it succeeded).
    pub error: String,
    /// Lowest minimum film thickness over the cycle, µm (`h_min_um`; NaN when absent).
    pub h_min_um: f64,
    /// Friction power saved against the conventional bearing, W (`power_saving_w`; `None`
    /// when the summary has no such column).
    pub power_saving_w: Option<f64>,
    /// Orifice layout name (`layout`; `None` when the summary has no such column).
    pub layout: Option<String>,
    /// Crank angle of the largest film pressure, ° (`p_max_crank_deg`; NaN when absent).
    pub p_max_crank_deg: f64,
}

/// The candidates of a summary table, in its row order.
pub(super) fn candidates(summary: &DataFrame) -> Result<Vec<Candidate>, PlotError> {
    const T: &str = "summary.parquet";
    require(summary, T, "any", &["candidate_id"], "")?;
    let n = summary.height();
    let ids = f64_col(summary, T, "candidate_id")?;
    let get_s = |c: &str| -> Result<Vec<String>, PlotError> { if has(summary, c) { str_col(summary, T, c) } else { Ok(vec![String::new(); n]) } };
    let get_f = |c: &str| -> Result<Vec<f64>, PlotError> { if has(summary, c) { f64_col(summary, T, c) } else { Ok(vec![f64::NAN; n]) } };
    let (labels, status, errors, layouts) = (get_s("label")?, get_s("status")?, get_s("error")?, get_s("layout")?);
    let (hmin, pdeg) = (get_f("h_min_um")?, get_f("p_max_crank_deg")?);
    let saving = if has(summary, "power_saving_w") { Some(f64_col(summary, T, "power_saving_w")?) } else { None };
    Ok((0..n)
        .map(|i| Candidate {
            id: ids[i] as i64,
            label: if labels[i].is_empty() { format!("candidate {}", ids[i] as i64) } else { labels[i].clone() },
            ok: status[i].is_empty() || status[i] == crate::results::Status::Ok.as_str(),
            error: errors[i].clone(),
            h_min_um: hmin[i],
            power_saving_w: saving.as_ref().map(|s| s[i]),
            layout: has(summary, "layout").then(|| layouts[i].clone()),
            p_max_crank_deg: pdeg[i],
        })
        .collect())
}

/// Candidates best first: by power saving when the summary has it, else by h_min (the
/// thicker the lowest film, the better); failed candidates last.
pub fn ranked(cands: &[Candidate]) -> Vec<Candidate> {
    let key = |c: &Candidate| {
        let v = c.power_saving_w.unwrap_or(c.h_min_um);
        if c.ok && v.is_finite() { v } else { f64::NEG_INFINITY }
    };
    let mut v = cands.to_vec();
    v.sort_by(|a, b| key(b).total_cmp(&key(a)).then(a.id.cmp(&b.id)));
    v
}

/// Most candidates a plot overlays by default; a larger run shows its best six.
const MAX_DEFAULT: usize = 8;

/// The candidates a plot shows: the `requested` ids (each must exist and have succeeded),
/// or, when none are requested, all successful ones (the best six of more than eight).
pub(super) fn select(cands: &[Candidate], requested: &[i64]) -> Result<Vec<Candidate>, PlotError> {
    if requested.is_empty() {
        let ok: Vec<Candidate> = cands.iter().filter(|c| c.ok).cloned().collect();
        if ok.is_empty() {
            return Err(PlotError::BadRequest("no candidate of this run succeeded: nothing to plot (see the error column of summary.parquet)".into()));
        }
        if ok.len() <= MAX_DEFAULT {
            return Ok(ok);
        }
        let mut best = ranked(&ok);
        best.truncate(6);
        return Ok(best);
    }
    let mut out = vec![];
    for &id in requested {
        let Some(c) = cands.iter().find(|c| c.id == id) else {
            let mut ids: Vec<i64> = cands.iter().map(|c| c.id).collect();
            ids.sort_unstable();
            let available = if ids.len() > 20 { format!("{}..{} ({} candidates)", ids[0], ids[ids.len() - 1], ids.len()) } else { ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ") };
            return Err(PlotError::UnknownCandidate { id, table: "summary.parquet".into(), available });
        };
        if !c.ok {
            return Err(PlotError::CandidateFailed { id, label: c.label.clone(), error: c.error.clone() });
        }
        if !out.iter().any(|o: &Candidate| o.id == id) {
            out.push(c.clone());
        }
    }
    Ok(out)
}

/// A candidate's time series, sorted by crank angle.
#[derive(Debug, Clone)]
pub(super) struct Trace {
    pub cand: Candidate,
    /// Crank angle of each row, °.
    pub crank: Vec<f64>,
    pub cols: BTreeMap<String, Vec<f64>>,
}

impl Trace {
    /// Column `name` (empty when not loaded).
    pub fn col(&self, name: &str) -> &[f64] {
        self.cols.get(name).map(|v| v.as_slice()).unwrap_or(&[])
    }
}

/// The open results directory of an `oilfilm run`: its summary, read at once, and its time
/// series, read when a plot first needs them.
pub struct Results {
    /// The results directory.
    pub dir: PathBuf,
    /// `summary.parquet`: one row per candidate.
    pub summary: DataFrame,
    /// The candidates of the summary, in its row order.
    pub candidates: Vec<Candidate>,
    timeseries: Option<DataFrame>,
}

impl Results {
    /// Opens `dir`, reading its `summary.parquet`; fails when the file is absent.
    pub fn open(dir: &Path) -> Result<Results, PlotError> {
        let p = dir.join("summary.parquet");
        if !p.is_file() {
            return Err(PlotError::MissingFile { path: p, hint: "is this an `oilfilm run` output directory?".into() });
        }
        let summary = read_parquet(&p)?;
        let candidates = candidates(&summary)?;
        Ok(Results { dir: dir.to_path_buf(), summary, candidates, timeseries: None })
    }

    fn timeseries(&mut self) -> Result<&DataFrame, PlotError> {
        if self.timeseries.is_none() {
            let p = self.dir.join("timeseries.parquet");
            if !p.is_file() {
                return Err(PlotError::MissingFile { path: p, hint: "time series were not saved for this run (study setting output.timeseries)".into() });
            }
            self.timeseries = Some(read_parquet(&p)?);
        }
        Ok(self.timeseries.as_ref().expect("just loaded"))
    }

    /// The time series of `cands` with the given columns.
    pub(super) fn traces(&mut self, cands: &[Candidate], kind: PlotKind, cols: &[&str]) -> Result<Vec<Trace>, PlotError> {
        const T: &str = "timeseries.parquet";
        let ts = self.timeseries()?;
        let mut need = vec!["candidate_id", "crank_deg"];
        need.extend_from_slice(cols);
        require(ts, T, kind.name(), &need, "")?;
        let ids = f64_col(ts, T, "candidate_id")?;
        let crank = f64_col(ts, T, "crank_deg")?;
        let data: Vec<Vec<f64>> = cols.iter().map(|c| f64_col(ts, T, c)).collect::<Result<_, _>>()?;
        let mut out = vec![];
        for c in cands {
            let mut rows: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] as i64 == c.id).collect();
            if rows.is_empty() {
                return Err(PlotError::BadRequest(format!("candidate {} ({}) has no rows in {}", c.id, c.label, self.dir.join(T).display())));
            }
            rows.sort_by(|&a, &b| crank[a].total_cmp(&crank[b]));
            out.push(Trace {
                cand: c.clone(),
                crank: rows.iter().map(|&i| crank[i]).collect(),
                cols: cols.iter().zip(&data).map(|(n, d)| (n.to_string(), rows.iter().map(|&i| d[i]).collect())).collect(),
            });
        }
        Ok(out)
    }

    /// Length of the machine cycle, 360° or 720°, from the crank angles written.
    pub(super) fn cycle_deg(&mut self) -> Result<f64, PlotError> {
        let ts = self.timeseries()?;
        let c = f64_col(ts, "timeseries.parquet", "crank_deg")?;
        Ok(if c.iter().any(|&v| v > 360.0 + 1e-6) { 720.0 } else { 360.0 })
    }

    /// Columns of the time series table.
    pub(super) fn timeseries_columns(&mut self) -> Result<Vec<String>, PlotError> {
        Ok(column_names(self.timeseries()?))
    }

    /// The successful candidates whose time series carry injector signals (a needle lift
    /// in some row), in summary order.
    pub fn injector_candidates(&mut self) -> Result<Vec<Candidate>, PlotError> {
        const T: &str = "timeseries.parquet";
        let ic = injector_columns(&self.timeseries_columns()?)?;
        let ts = self.timeseries()?;
        let ids = f64_col(ts, T, "candidate_id")?;
        let mut with = std::collections::BTreeSet::new();
        for c in &ic.needle {
            for (id, v) in ids.iter().zip(f64_col(ts, T, c)?) {
                if v.is_finite() {
                    with.insert(*id as i64);
                }
            }
        }
        Ok(self.candidates.iter().filter(|c| c.ok && with.contains(&c.id)).cloned().collect())
    }

    /// Orifice row angles of a candidate (summary column `orifice_angles_deg`); empty when
    /// the run did not write it.
    pub(super) fn orifice_angles(&self, id: i64) -> Vec<f64> {
        const T: &str = "summary.parquet";
        let (Ok(ids), Ok(cells)) = (f64_col(&self.summary, T, "candidate_id"), str_col(&self.summary, T, "orifice_angles_deg")) else { return vec![] };
        ids.iter().position(|&v| v as i64 == id).and_then(|i| parse_angles(&cells[i]).ok()).unwrap_or_default()
    }

    /// The film pressure saved for `cand` at the saved crank angle nearest `want_deg`
    /// (default: the first saved), from `fields.parquet`.
    pub(super) fn field_rows(&self, cand: &Candidate, want_deg: Option<f64>) -> Result<FieldRows, PlotError> {
        const T: &str = "fields.parquet";
        let path = self.dir.join(T);
        let df = read_parquet(&path)?;
        require(&df, T, "pressure", &["candidate_id", "crank_deg", "theta_deg", "z_mm", "p_mpa"], "")?;
        let ids = f64_col(&df, T, "candidate_id")?;
        let crank = f64_col(&df, T, "crank_deg")?;
        let rows: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] as i64 == cand.id).collect();
        if rows.is_empty() {
            return Err(PlotError::BadRequest(format!("candidate {} ({}) has no pressure field in {}", cand.id, cand.label, path.display())));
        }
        let want = want_deg.unwrap_or(crank[rows[0]]);
        let at = rows.iter().map(|&i| crank[i]).min_by(|a, b| (a - want).abs().total_cmp(&(b - want).abs())).expect("rows is not empty");
        let rows: Vec<usize> = rows.into_iter().filter(|&i| crank[i] == at).collect();
        let (theta, z, p) = (f64_col(&df, T, "theta_deg")?, f64_col(&df, T, "z_mm")?, f64_col(&df, T, "p_mpa")?);
        let pick = |v: &[f64]| rows.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        Ok(FieldRows { crank_deg: at, theta_deg: pick(&theta), z_mm: pick(&z), p_mpa: pick(&p) })
    }
}

/// One saved film pressure field in long format, one row per node.
pub(super) struct FieldRows {
    /// The crank angle it was saved at, °.
    pub crank_deg: f64,
    pub theta_deg: Vec<f64>,
    pub z_mm: Vec<f64>,
    pub p_mpa: Vec<f64>,
}

/// Columns `<prefix><n>`, ordered by n.
fn numbered(cols: &[String], prefix: &str) -> Vec<String> {
    let mut v: Vec<(usize, String)> = cols.iter().filter_map(|c| c.strip_prefix(prefix).and_then(|n| n.parse::<usize>().ok()).map(|n| (n, c.clone()))).collect();
    v.sort();
    v.into_iter().map(|(_, c)| c).collect()
}

/// The time-series columns of an `injector` plot, one per orifice row where the run wrote
/// them per row (`needle_lift_um_<row>`, as the runner does), else the single column.
pub(super) struct InjectorColumns {
    pub needle: Vec<String>,
    pub piezo: Vec<String>,
    pub p: Vec<String>,
    pub q: Vec<String>,
}

/// The injector columns among the time-series columns `all`; fails naming those missing.
pub(super) fn injector_columns(all: &[String]) -> Result<InjectorColumns, PlotError> {
    let per_row = |stem: &str| {
        let v = numbered(all, &format!("{stem}_"));
        if v.is_empty() && all.iter().any(|c| c == stem) { vec![stem.to_string()] } else { v }
    };
    let ic = InjectorColumns { needle: per_row("needle_lift_um"), piezo: per_row("piezo_disp_um"), p: numbered(all, "p_inj_mpa_"), q: numbered(all, "q_inj_lpm_") };
    let mut missing = vec![];
    for (v, name) in [(&ic.needle, "needle_lift_um"), (&ic.piezo, "piezo_disp_um"), (&ic.p, "p_inj_mpa_<row>")] {
        if v.is_empty() {
            missing.push(name);
        }
    }
    if !missing.is_empty() {
        return Err(PlotError::MissingColumns {
            kind: "injector".into(),
            table: "timeseries.parquet".into(),
            missing: missing.join(", "),
            hint: " (a run without an injector model has no needle or piezo signals: set [hybrid] injector)".into(),
        });
    }
    Ok(ic)
}

/// The study's name as the run stored it, else the directory's name.
pub(super) fn study_name(dir: &Path) -> String {
    parquet_metadata(&dir.join("summary.parquet"))
        .ok()
        .and_then(|md| md.into_iter().find(|(k, v)| k == "study_name" && !v.is_empty()).map(|(_, v)| v))
        .unwrap_or_else(|| dir.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default())
}

/// The study that produced `dir`, from the study text the run stored in the summary's
/// metadata; `None` when absent or unreadable (results written by other tools).
pub(super) fn stored_study(dir: &Path) -> Option<crate::study::Study> {
    let md = parquet_metadata(&dir.join("summary.parquet")).ok()?;
    let (_, text) = md.into_iter().find(|(k, v)| k == "study_toml" && !v.is_empty())?;
    crate::study::Study::from_str_named(&text, "study_toml").ok()
}

/// An orifice drawn on a pressure map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrificeMark {
    /// Bearing angle Θ of its centre, °.
    pub theta_deg: f64,
    /// Axial position z of its centre, mm.
    pub z_mm: f64,
    /// Its diameter, mm.
    pub diameter_mm: f64,
}

/// The orifices of a hybrid design's rows, in the convention of `Study::hybrid_bearing`:
/// each row at bearing angle Θ is a pair of orifices symmetric across the width, at
/// z = āb·L and (1 − āb)·L (āb the land ratio, L the bearing width). Angles in °,
/// lengths in mm.
pub fn hybrid_orifice_marks(angles_deg: &[f64], land_ratio: f64, diameter_mm: f64, width_mm: f64) -> Vec<OrificeMark> {
    angles_deg.iter().flat_map(|&a| [land_ratio, 1.0 - land_ratio].map(|zr| OrificeMark { theta_deg: a, z_mm: zr * width_mm, diameter_mm })).collect()
}

/// Orifice row angles of a summary's `orifice_angles_deg` cell ("180;225"; empty: none).
fn parse_angles(cell: &str) -> Result<Vec<f64>, String> {
    cell.split(';').map(str::trim).filter(|t| !t.is_empty()).map(|t| t.parse::<f64>().map_err(|_| format!("'{t}' in '{cell}' is not an angle"))).collect()
}

/// Orifices of one candidate: the study's fixed `bearing.orifices` plus, for a hybrid
/// design, its rows from the summary (`orifice_angles_deg`, `land_ratio`,
/// `orifice_diameter_mm`, falling back to the study's `[hybrid]` values). `width_mm`
/// stands in for the bearing width when the study text is not stored.
pub(super) fn orifice_marks(summary: &DataFrame, study: Option<&crate::study::Study>, id: i64, width_mm: Option<f64>) -> Result<Vec<OrificeMark>, PlotError> {
    const T: &str = "summary.parquet";
    let mut out: Vec<OrificeMark> =
        study.map(|s| s.bearing.orifices.iter().map(|o| OrificeMark { theta_deg: o.angle_deg, z_mm: o.z_m * 1e3, diameter_mm: o.diameter_m * 1e3 }).collect()).unwrap_or_default();
    if !has(summary, "orifice_angles_deg") {
        return Ok(out);
    }
    let ids = f64_col(summary, T, "candidate_id")?;
    let Some(i) = ids.iter().position(|&v| v as i64 == id) else {
        return Err(PlotError::UnknownCandidate { id, table: T.into(), available: ids.iter().map(|v| (*v as i64).to_string()).collect::<Vec<_>>().join(", ") });
    };
    let cells = str_col(summary, T, "orifice_angles_deg")?;
    let angles = parse_angles(&cells[i]).map_err(|message| PlotError::Column { table: T.into(), column: "orifice_angles_deg".into(), message })?;
    if angles.is_empty() {
        return Ok(out);
    }
    let hybrid = study.and_then(|s| s.hybrid.as_ref());
    let value = |col: &str, fallback: Option<f64>| -> Result<f64, PlotError> {
        let v = if has(summary, col) { f64_col(summary, T, col)?[i] } else { f64::NAN };
        v.is_finite().then_some(v).or(fallback).ok_or_else(|| PlotError::MissingColumns {
            kind: "pressure".into(),
            table: T.into(),
            missing: col.into(),
            hint: " (needed to place the orifices of a hybrid design)".into(),
        })
    };
    let land = value("land_ratio", hybrid.map(|h| h.land_ratio))?;
    let diameter_mm = value("orifice_diameter_mm", hybrid.map(|h| h.orifice_diameter_m * 1e3))?;
    let Some(width_mm) = study.map(|s| s.bearing.width_m * 1e3).or(width_mm) else {
        return Err(PlotError::BadRequest(format!("candidate {id}: the bearing width is unknown (no study text in {T}'s metadata), so its orifices cannot be placed")));
    };
    out.extend(hybrid_orifice_marks(&angles, land, diameter_mm, width_mm));
    Ok(out)
}

/// The orifices a `pressure` map of candidate `id` draws: the study's `bearing.orifices`
/// and, for a hybrid design, the pair of orifices of each of its rows (see
/// [`hybrid_orifice_marks`]).
pub fn candidate_orifices(dir: &Path, id: i64) -> Result<Vec<OrificeMark>, PlotError> {
    let res = Results::open(dir)?;
    orifice_marks(&res.summary, stored_study(dir).as_ref(), id, None)
}
