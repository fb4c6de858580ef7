//! Result tables: every row a run writes, and the columns derived over a union of rows.
//!
//! * [`design_row`](super::plan::design_row) (plan) → [`summary_row`]: one row per case,
//!   with a typed [`Status`]; [`raw_summary_row`] adds the `backend` column as parts store
//!   it; a `[rotor]` study adds the per-bearing columns of case III
//!   ([`rotor_summary_columns`]).
//! * [`timeseries_rows`]: one row per step of a case's final cycle; [`field_rows`]: the
//!   saved pressure fields in long format.
//! * [`derive`] over a union of raw rows: the power saving against the conventional
//!   baseline of the same machine and speed ([`add_power_saving`], thesis W_diff,
//!   Fig. 6.37) and `rank`.
//! * [`metadata`]: what every file carries (version, study text and hash, backend, shard).
//!
//! [`write_results`] (in-memory outcomes) and the sweep's merge write the same tables
//! through the same builders ([`write_summary`], [`timeseries_ids`]).

use super::case::CaseOutcome;
use super::execute::backend_label;
use super::plan::{Shard, design_row};
use crate::cycle::{CycleResult, CycleSample};
use crate::flexible::FlexibleResult;
pub use crate::results::Status;
use crate::results::{ResultsError, Row, Value, to_frame, write_parquet};
use crate::study::{Layout, Study};
use polars::prelude::DataFrame;
use std::collections::HashSet;
use std::path::Path;

/// A case's summary row as a part stores it: [`summary_row`] plus the `backend` column;
/// the derived columns (power saving, rank) come at union time ([`derive`]).
pub fn raw_summary_row(study: &Study, o: &CaseOutcome, backend: &str) -> Row {
    let mut r = summary_row(study, o);
    r.set("backend", backend);
    r
}

/// Long-format rows of a case's saved pressure fields (fields.parquet).
pub fn field_rows(o: &CaseOutcome) -> Vec<Row> {
    let mut rows = vec![];
    for f in &o.fields {
        for (k, zk) in f.z_mm.iter().enumerate() {
            for (j, tj) in f.theta_deg.iter().enumerate() {
                let mut r = Row::new();
                r.set("candidate_id", o.case.candidate_id).set("crank_deg", f.crank_deg).set("theta_deg", *tj).set("z_mm", *zk).set("p_mpa", f.p_mpa[k * f.theta_deg.len() + j]);
                rows.push(r);
            }
        }
    }
    rows
}

/// Summary row of a case (thesis crank angle θc in the angle columns).
pub fn summary_row(study: &Study, o: &CaseOutcome) -> Row {
    let mut r = design_row(study, &o.case);
    let study = o.case.study.as_deref().unwrap_or(study);
    let cycle = study.cylinder_pressure(o.case.speed_rpm).cycle_deg();
    let off = study.theta_c_offset_deg();
    match &o.result {
        Ok(c) => {
            let (h, hdeg) = c.h_min();
            let (p, pdeg) = c.p_max();
            r.set("status", Status::Ok.as_str()).set("error", "");
            r.set("h_min_um", h * 1e6).set("h_min_crank_deg", (hdeg + off).rem_euclid(cycle));
            r.set("p_max_mpa", p * 1e-6).set("p_max_crank_deg", (pdeg + off).rem_euclid(cycle));
            r.set("film_force_max_n", c.film_force_max_n()).set("friction_power_w", c.friction_power_avg_w());
            r.set("vrms_mm_s", c.v_rms_m_s() * 1e3).set("cycles", c.cycles).set("film_solves", c.film_solves);
            r.set("injection_power_w", c.cycle_mean(|s| s.film.injection_power_w()));
            r.set("injection_flow_lpm", c.cycle_mean(|s| s.film.q_inj_m3_s.iter().sum::<f64>()) * 6e4);
            if study.hybrid.is_some() {
                let (pump, flow, per_volume) = pump_power(study, &o.case.design, c);
                r.set("pump_power_w", pump).set("supply_flow_lpm", flow * 6e4).set("pump_work_per_volume_mpa", per_volume * 1e-6);
            }
            if jfo(study) {
                let b = CycleBalance::of(c);
                r.set("cavitated_fraction", b.cavitated).set("friction_power_full_film_w", b.friction_full_w);
                r.set("supply_line_flow_lpm", b.supply * 6e4).set("side_flow_lpm", b.side * 6e4);
                r.set("mass_balance_cycle_rel", b.imbalance).set("content_change_cycle_rel", b.content_change);
            }
        }
        Err(e) => {
            r.set("status", Status::Failed.as_str()).set("error", e.to_string());
            // Same columns in the same order as a successful row: tables built from
            // rows take the column order of their first row, failed or not.
            for k in ["h_min_um", "h_min_crank_deg", "p_max_mpa", "p_max_crank_deg", "film_force_max_n", "friction_power_w", "vrms_mm_s"] {
                r.set(k, f64::NAN);
            }
            r.set("cycles", 0usize).set("film_solves", 0usize);
            r.set("injection_power_w", f64::NAN).set("injection_flow_lpm", f64::NAN);
            if study.hybrid.is_some() {
                r.set("pump_power_w", f64::NAN).set("supply_flow_lpm", f64::NAN).set("pump_work_per_volume_mpa", f64::NAN);
            }
            if jfo(study) {
                for k in JFO_SUMMARY_COLUMNS {
                    r.set(k, f64::NAN);
                }
            }
        }
    }
    if study.rotor.is_some() {
        rotor_summary_columns(&mut r, o.result.as_ref().ok().filter(|_| o.flexible.is_none()), o.flexible.as_deref());
    }
    r.set("wall_s", o.wall_s);
    r
}

/// Whether the study's film is JFO (its summary and timeseries get the mass-balance columns;
/// the other models' tables stay as they were).
fn jfo(study: &Study) -> bool {
    study.film_options().cavitation == crate::cavitation::Cavitation::Jfo
}

/// The summary columns a JFO study adds, in their order.
const JFO_SUMMARY_COLUMNS: [&str; 6] = ["cavitated_fraction", "friction_power_full_film_w", "supply_line_flow_lpm", "side_flow_lpm", "mass_balance_cycle_rel", "content_change_cycle_rel"];

/// The final cycle's JFO mass balance, each step weighted by its Δt (∝ 1/Ω).
struct CycleBalance {
    /// Time-mean cavitated area fraction.
    cavitated: f64,
    /// Time-mean friction power with full-film shear, W.
    friction_full_w: f64,
    /// Time-mean inflow of the supply line, m³/s.
    supply: f64,
    /// Time-mean side leakage, m³/s.
    side: f64,
    /// |∫ (Σ Qᵢ + q_supply − q_side − q_storage) dt| / ∫ throughput dt: the per-step
    /// balances summed over the cycle (round-off for JFO).
    imbalance: f64,
    /// ∫ q_storage dt / ∫ throughput dt: the film's net change of oil volume over the cycle
    /// (0 for an exactly periodic film; the product-rule ∂(θh)/∂t leaves O(Δt)).
    content_change: f64,
}

impl CycleBalance {
    fn of(c: &CycleResult) -> CycleBalance {
        let (mut w, mut cav, mut ff, mut sup, mut side, mut net, mut stor, mut through) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for s in &c.samples {
            let dt = 1.0 / s.speed_rad_s.abs();
            let f = &s.film;
            let (qs, qt) = (f.q_supply_m3_s.unwrap_or(f64::NAN), f.q_storage_m3_s.unwrap_or(f64::NAN));
            let qi: f64 = f.q_inj_m3_s.iter().sum();
            w += dt;
            cav += dt * f.cavitated_fraction.unwrap_or(f64::NAN);
            ff += dt * f.friction_power_full_film_w;
            sup += dt * qs;
            side += dt * f.q_side_m3_s;
            net += dt * (qi + qs - f.q_side_m3_s - qt);
            stor += dt * qt;
            through += dt * (f.q_inj_m3_s.iter().map(|q| q.abs()).sum::<f64>() + qs.abs()).max(f.q_side_m3_s.abs() + qt.abs());
        }
        CycleBalance { cavitated: cav / w, friction_full_w: ff / w, supply: sup / w, side: side / w, imbalance: net.abs() / through, content_change: stor / through }
    }
}

/// The supply pump of a hybrid case over its final cycle: (pump power ⟨Σ Q⁺ P_pump⟩/η, W;
/// mean delivered flow ⟨Σ Q⁺⟩, m³/s; pump work per delivered volume, Pa = J/m³).
///
/// Only fed orifices (supply pressure > 0) draw from the pump, and only their forward flow
/// Q⁺ = max(Q, 0) costs anything (a pump recovers nothing from backflow). `rail`: every
/// fed orifice's flow is delivered at the rail pressure, the highest pressure any row asks
/// for over the cycle, and throttled down to the row's P_inj (the throttling loss counts);
/// `variable`: each row's pump delivers at that row's own instantaneous supply pressure.
/// With no flow, the work per volume is that of the first unit delivered (P_rail/η, or
/// the highest row pressure/η), so that a break-even flow can still be quoted.
pub fn pump_power(study: &Study, design: &crate::study::Design, c: &CycleResult) -> (f64, f64, f64) {
    let spec = study.hybrid.as_ref().map(|h| h.supply).unwrap_or_default();
    let eta = spec.pump_efficiency;
    let rule_max = design.rows.iter().map(|(_, r)| r.max_pressure_pa()).fold(0.0, f64::max);
    let seen_max = c.samples.iter().flat_map(|s| s.film.p_supply_pa.iter().copied()).fold(0.0, f64::max);
    let p_rail = rule_max.max(seen_max);
    // (pump work rate, delivered flow) of one sample.
    let delivered = |s: &CycleSample| -> (f64, f64) {
        let (mut work, mut flow) = (0.0, 0.0);
        for (q, ps) in s.film.q_inj_m3_s.iter().zip(&s.film.p_supply_pa) {
            if *ps > 0.0 {
                let qp = q.max(0.0);
                let p = match spec.kind {
                    crate::study::SupplyKind::Rail => p_rail,
                    crate::study::SupplyKind::Variable => *ps,
                };
                work += qp * p;
                flow += qp;
            }
        }
        (work, flow)
    };
    let (pump, q) = if c.samples.is_empty() { (0.0, 0.0) } else { (c.cycle_mean(|s| delivered(s).0) / eta, c.cycle_mean(|s| delivered(s).1)) };
    let per_volume = if q > 0.0 { pump / q } else { p_rail / eta };
    (pump, q, per_volume)
}

/// Timeseries rows of a case's final cycle.
pub fn timeseries_rows(study: &Study, o: &CaseOutcome) -> Vec<Row> {
    let Ok(c) = &o.result else { return vec![] };
    let study = o.case.study.as_deref().unwrap_or(study);
    let cycle = study.cylinder_pressure(o.case.speed_rpm).cycle_deg();
    let off = study.theta_c_offset_deg();
    c.samples
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut r = Row::new();
            r.set("candidate_id", o.case.candidate_id)
                .set("crank_deg", (s.crank_deg + off).rem_euclid(cycle))
                .set("speed_rpm", s.speed_rad_s * 60.0 / (2.0 * std::f64::consts::PI))
                .set("x_um", s.x_m * 1e6)
                .set("y_um", s.y_m * 1e6)
                .set("eccentricity_ratio", s.x_m.hypot(s.y_m) / c.clearance_m)
                .set("attitude_deg", s.y_m.atan2(s.x_m).to_degrees().rem_euclid(360.0))
                .set("h_min_um", s.film.h_min_m * 1e6)
                .set("p_max_mpa", s.film.p_max_pa * 1e-6)
                .set("film_force_x_n", s.film.force_x_n)
                .set("film_force_y_n", s.film.force_y_n)
                .set("film_force_n", s.film.force_n())
                .set("friction_power_w", s.film.friction_power_w)
                .set("cylinder_pressure_mpa", s.cylinder_pressure_pa * 1e-6)
                .set("injection_power_w", s.film.injection_power_w());
            if let Some(sig) = o.injector_trace.get(&s.crank_deg.to_bits()) {
                for (row, (lift, pz)) in sig.iter().enumerate() {
                    r.set(&format!("needle_lift_um_{row}"), lift * 1e6).set(&format!("piezo_disp_um_{row}"), pz * 1e6);
                }
                if let Some((lift, pz)) = sig.first() {
                    r.set("needle_lift_um", lift * 1e6).set("piezo_disp_um", pz * 1e6);
                }
            }
            // Orifices 2r and 2r+1 form row r (one pair across the width).
            // p_inj: the row's supply (the rule's P_inj, or the injector's); p_pocket: the
            // mean pressure at the inlets of its feed holes (the film's Pᵢ); orifice_open: the
            // fraction of its orifices fed and in the film (0: idle, closed or valve shut).
            for row in 0..o.case.design.rows.len() {
                let p = s.film.p_supply_pa.get(2 * row).copied().unwrap_or(f64::NAN);
                let q: f64 = s.film.q_inj_m3_s.iter().skip(2 * row).take(2).sum();
                let pocket: f64 = s.film.p_inj_pa.iter().skip(2 * row).take(2).sum::<f64>() / 2.0;
                let open = (2 * row..2 * row + 2).filter(|&i| s.film.orifice_open.get(i).copied().unwrap_or(false)).count() as f64 / 2.0;
                r.set(&format!("p_inj_mpa_{row}"), p * 1e-6).set(&format!("q_inj_lpm_{row}"), q * 6e4).set(&format!("p_pocket_mpa_{row}"), pocket * 1e-6).set(&format!("orifice_open_{row}"), open);
            }
            if jfo(study) {
                let f = &s.film;
                r.set("cavitated_fraction", f.cavitated_fraction.unwrap_or(f64::NAN))
                    .set("friction_power_full_film_w", f.friction_power_full_film_w)
                    .set("supply_line_flow_lpm", f.q_supply_m3_s.unwrap_or(f64::NAN) * 6e4)
                    .set("side_flow_lpm", f.q_side_m3_s * 6e4)
                    .set("storage_flow_lpm", f.q_storage_m3_s.unwrap_or(f64::NAN) * 6e4)
                    .set("mass_imbalance_rel", f.mass_imbalance_rel().unwrap_or(f64::NAN));
            }
            if study.rotor.is_some() {
                rotor_timeseries_columns(&mut r, i, Some(c).filter(|_| o.flexible.is_none()), o.flexible.as_deref());
            }
            r
        })
        .collect()
}

/// Writes `summary.parquet` (derived columns and `rank` included, see `sweep`),
/// `timeseries.parquet` (the best `timeseries_top_k`, or all) and `fields.parquet` of
/// in-memory outcomes into `out` — the tables `oilfilm run` merges from its parts.
pub fn write_results(study: &Study, outcomes: &[CaseOutcome], out: &Path) -> Result<(), ResultsError> {
    std::fs::create_dir_all(out).map_err(|source| ResultsError::Io { path: out.to_path_buf(), source })?;
    let backend = backend_label(study);
    let meta = metadata(study, &backend, Shard::default());
    let mut rows: Vec<Row> = outcomes.iter().map(|o| raw_summary_row(study, o, &backend)).collect();
    derive(study, &mut rows);
    write_summary(out, &rows, &meta)?;
    if study.output.timeseries {
        let top = timeseries_ids(study, &rows);
        let keep = |o: &CaseOutcome| top.as_ref().is_none_or(|t| t.contains(&(o.case.candidate_id as i64)));
        let mut sorted: Vec<&CaseOutcome> = outcomes.iter().filter(|o| keep(o)).collect();
        sorted.sort_by_key(|o| o.case.candidate_id);
        let ts: Vec<Row> = sorted.iter().flat_map(|o| timeseries_rows(study, o)).collect();
        write_parquet(&out.join("timeseries.parquet"), &mut to_frame(&ts)?, &meta)?;
    }
    if !study.output.pressure_fields_deg.is_empty() {
        let rows: Vec<Row> = outcomes.iter().flat_map(field_rows).collect();
        write_parquet(&out.join("fields.parquet"), &mut to_frame(&rows)?, &meta)?;
    }
    Ok(())
}

/// A row's `candidate_id` (-1 when absent).
pub fn cid(r: &Row) -> i64 {
    match r.get("candidate_id") {
        Some(Value::I64(v)) => *v,
        Some(Value::F64(v)) => *v as i64,
        _ => -1,
    }
}

/// Power saving versus the conventional bearing of the same machine and speed. The
/// baseline of a row is the `conventional` row with the same `machine_key` (absent: "")
/// and `speed_rpm`.
///
/// * `power_saving_w = W_vf,CHL − W_vf − W_pump` (the net saving: friction saved minus the
///   supply pump's power, `pump_power_w`; ranked by default), `power_saving_pct` of it;
/// * `power_saving_thesis_w = W_vf,CHL − W_vf − W_inj` (the thesis's W_diff, Fig. 6.37,
///   with W_inj = ⟨Σ Q P_inj⟩ crediting backflow and no pump loss), for comparison;
/// * `break_even_flow_lpm`: the mean pump flow at which the friction saved would pay for
///   the pump at this design's work per volume (`pump_work_per_volume_mpa`); NaN when the
///   design saves no friction;
/// * `friction_saving_pct`, `h_min_gain_pct`.
///
/// Rows without `pump_power_w` (parts written before it) are charged W_inj.
pub fn add_power_saving(rows: &mut [Row]) {
    let key = |r: &Row| match r.get("machine_key") {
        Some(Value::Str(s)) => s.clone(),
        _ => String::new(),
    };
    let base: Vec<(String, f64, f64, f64)> = rows
        .iter()
        .filter(|r| r.get("layout") == Some(&Value::Str(Layout::Conventional.as_str().into())))
        .map(|r| (key(r), r.f64("speed_rpm"), r.f64("friction_power_w"), r.f64("h_min_um")))
        .collect();
    for r in rows.iter_mut() {
        let speed = r.f64("speed_rpm");
        let k = key(r);
        let (w0, h0) = base.iter().find(|b| b.0 == k && b.1 == speed).map(|b| (b.2, b.3)).unwrap_or((f64::NAN, f64::NAN));
        let w = r.f64("friction_power_w");
        let wi = r.f64("injection_power_w");
        let pump = if r.get("pump_power_w").is_some() { r.f64("pump_power_w") } else { wi };
        let h = r.f64("h_min_um");
        let saving = w0 - w - pump;
        r.set("power_saving_w", saving);
        r.set("power_saving_thesis_w", w0 - w - wi);
        r.set("power_saving_pct", 100.0 * saving / w0);
        let per_volume = if r.get("pump_work_per_volume_mpa").is_some() { r.f64("pump_work_per_volume_mpa") * 1e6 } else { f64::NAN };
        let saved = w0 - w;
        r.set("break_even_flow_lpm", if saved > 0.0 && per_volume > 0.0 { saved / per_volume * 6e4 } else { f64::NAN });
        r.set("friction_saving_pct", 100.0 * (w0 - w) / w0);
        r.set("h_min_gain_pct", 100.0 * (h - h0) / h0);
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
pub fn derive(study: &Study, rows: &mut [Row]) {
    rows.sort_by_key(cid);
    if study.hybrid.is_some() {
        add_power_saving(rows);
    }
    let ok = |r: &Row| Status::of(r) == Some(Status::Ok);
    let key = if study.hybrid.is_some() && rows.iter().any(|r| ok(r) && r.f64("power_saving_w").is_finite()) { "power_saving_w" } else { "h_min_um" };
    let mut order: Vec<(f64, i64, usize)> = rows.iter().enumerate().filter(|(_, r)| ok(r) && r.f64(key).is_finite()).map(|(i, r)| (r.f64(key), cid(r), i)).collect();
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

/// Writes derived summary rows as `<dir>/summary.parquet` (`rank` first).
pub fn write_summary(dir: &Path, rows: &[Row], meta: &[(String, String)]) -> Result<(), ResultsError> {
    write_parquet(&dir.join("summary.parquet"), &mut summary_frame(rows)?, meta)
}

/// Candidates whose timeseries the merged file keeps: ranked within the study's
/// `timeseries_top_k` (`None`: every candidate).
pub fn timeseries_ids(study: &Study, rows: &[Row]) -> Option<HashSet<i64>> {
    study.output.timeseries_top_k.map(|k| rows.iter().filter(|r| matches!(r.get("rank"), Some(Value::I64(n)) if (*n as usize) <= k)).map(cid).collect())
}

const SIDES: [&str; 2] = ["upper", "lower"];

/// Per-bearing summary columns of a `[rotor]` study row: `h_min_um_upper`, `…_lower`,
/// `p_max_mpa_*`, `film_force_max_n_*`, `friction_power_w_*`, and `crank_tilt_max_mrad`.
/// Case II has only the upper bearing (lower columns NaN, tilt 0).
pub fn rotor_summary_columns(r: &mut Row, case_ii: Option<&CycleResult>, case_iii: Option<&FlexibleResult>) {
    let per: Vec<Option<&CycleResult>> = match (case_iii, case_ii) {
        (Some(f), _) => f.bearings.iter().map(Some).collect(),
        (None, Some(c)) => vec![Some(c), None],
        (None, None) => vec![None, None],
    };
    for (k, side) in SIDES.iter().enumerate() {
        let c = per.get(k).copied().flatten();
        let v = |f: &dyn Fn(&CycleResult) -> f64| c.map(f).unwrap_or(f64::NAN);
        r.set(&format!("h_min_um_{side}"), v(&|c| c.h_min().0 * 1e6));
        r.set(&format!("p_max_mpa_{side}"), v(&|c| c.p_max().0 * 1e-6));
        r.set(&format!("film_force_max_n_{side}"), v(&|c| c.film_force_max_n()));
        r.set(&format!("friction_power_w_{side}"), v(&|c| c.friction_power_avg_w()));
    }
    let tilt = match (case_iii, case_ii) {
        (Some(f), _) => f.max_tilt_rad() * 1e3,
        (None, Some(_)) => 0.0,
        _ => f64::NAN,
    };
    r.set("crank_tilt_max_mrad", tilt);
}

/// Per-bearing timeseries columns for step `i` of the final cycle (`x_um_lower`, …,
/// `beta_mrad`, `gamma_mrad`).
pub fn rotor_timeseries_columns(r: &mut Row, i: usize, case_ii: Option<&CycleResult>, case_iii: Option<&FlexibleResult>) {
    let per: Vec<Option<&CycleResult>> = match (case_iii, case_ii) {
        (Some(f), _) => f.bearings.iter().map(Some).collect(),
        (None, Some(c)) => vec![Some(c), None],
        (None, None) => vec![None, None],
    };
    for (k, side) in SIDES.iter().enumerate() {
        let s = per.get(k).copied().flatten().and_then(|c| c.samples.get(i));
        let v = |f: &dyn Fn(&CycleSample) -> f64| s.map(f).unwrap_or(f64::NAN);
        r.set(&format!("x_um_{side}"), v(&|s| s.x_m * 1e6));
        r.set(&format!("y_um_{side}"), v(&|s| s.y_m * 1e6));
        r.set(&format!("h_min_um_{side}"), v(&|s| s.film.h_min_m * 1e6));
        r.set(&format!("p_max_mpa_{side}"), v(&|s| s.film.p_max_pa * 1e-6));
        r.set(&format!("film_force_n_{side}"), v(&|s| s.film.force_n()));
        r.set(&format!("friction_power_w_{side}"), v(&|s| s.film.friction_power_w));
    }
    let c = case_iii.and_then(|f| f.crank_node.get(i));
    r.set("beta_mrad", c.map(|c| c[2] * 1e3).unwrap_or(if case_ii.is_some() { 0.0 } else { f64::NAN }));
    r.set("gamma_mrad", c.map(|c| c[3] * 1e3).unwrap_or(if case_ii.is_some() { 0.0 } else { f64::NAN }));
}
