//! Orchestration: turns a study into cases, runs each case's coupled cycle, and writes the
//! result tables. No physics here — it wires `mechanism`, `loads`, `cycle` and a film
//! backend together and records failures as rows.
//!
//! Cases are independent and each owns its film backend, so they run in parallel (rayon)
//! and every case's numbers are the same whatever the thread count.

use crate::backend::{make_backend, FilmProblem, SolverKind};
use crate::bearing::JournalState;
use crate::closed_form::{self, FilmModel};
use crate::cycle::{run_cycle, CycleResult};
use crate::grid::Grid;
use crate::mechanism::Drive;
use crate::reynolds::{FilmError, FilmOptions};
use crate::results::{to_frame, write_parquet, ResultsError, Row};
use crate::study::Study;
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

/// One case of a study.
#[derive(Debug, Clone)]
pub struct Case {
    pub candidate_id: usize,
    pub label: String,
    pub speed_rpm: f64,
}

/// What a case produced.
#[derive(Debug, Clone)]
pub struct CaseOutcome {
    pub case: Case,
    pub result: Result<CycleResult, String>,
    pub wall_s: f64,
}

pub fn cases(study: &Study) -> Vec<Case> {
    study
        .machine
        .speed_rpm
        .values()
        .into_iter()
        .enumerate()
        .map(|(i, speed_rpm)| Case { candidate_id: i, label: format!("{} {} rpm", study.study.name, speed_rpm), speed_rpm })
        .collect()
}

/// Runs one case to its periodic orbit.
pub fn run_case(study: &Study, case: &Case) -> CaseOutcome {
    let t0 = Instant::now();
    let result = (|| -> Result<CycleResult, String> {
        let mut mech = study.mechanism();
        // The cycle integrator prescribes the crank speed (the thesis's engine runs at fixed
        // speeds; the compressor at its 2980 rpm operating point).
        mech.drive = Drive::ConstantSpeed;
        let pressure = study.cylinder_pressure(case.speed_rpm);
        let bearing = &study.bearing;
        let opts = FilmOptions { cavitation: study.film.cavitation, boundary: study.film.boundary };
        match study.film.model {
            FilmModel::Finite => {
                let grid = Grid::new(bearing, study.grid_spec().map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
                let mut backend = make_backend(study.film.solver, study.film.solver_params).map_err(|e| e.to_string())?;
                let mut film = |s: &JournalState| -> Result<_, FilmError> {
                    backend
                        .solve_batch(&[FilmProblem { slot: 0, bearing, grid: &grid, options: &opts, state: *s, p_inj_pa: &[] }])
                        .pop()
                        .expect("one result per problem")
                };
                run_cycle(&mech, &pressure, case.speed_rpm, &mut film, &study.integration, bearing.clearance_m).map_err(|e| e.to_string())
            }
            m => {
                let mut film = |s: &JournalState| closed_form::solve(m, bearing, s);
                run_cycle(&mech, &pressure, case.speed_rpm, &mut film, &study.integration, bearing.clearance_m).map_err(|e| e.to_string())
            }
        }
    })();
    CaseOutcome { case: case.clone(), result, wall_s: t0.elapsed().as_secs_f64() }
}

/// Runs all cases (in parallel on the CPU; one after the other when the film runs on the GPU).
pub fn run_all(study: &Study) -> Vec<CaseOutcome> {
    let cs = cases(study);
    if study.film.solver == SolverKind::Gpu {
        cs.iter().map(|c| run_case(study, c)).collect()
    } else {
        cs.par_iter().map(|c| run_case(study, c)).collect()
    }
}

/// Summary row of a case (thesis crank angle θc in the angle columns).
pub fn summary_row(study: &Study, o: &CaseOutcome) -> Row {
    let mut r = Row::new();
    r.set("candidate_id", o.case.candidate_id).set("label", o.case.label.as_str()).set("speed_rpm", o.case.speed_rpm);
    let cycle = study.cylinder_pressure(o.case.speed_rpm).cycle_deg();
    let off = study.theta_c_offset_deg();
    match &o.result {
        Ok(c) => {
            let (h, hdeg) = c.h_min();
            let (p, pdeg) = c.p_max();
            r.set("status", "ok").set("error", "");
            r.set("h_min_um", h * 1e6).set("h_min_crank_deg", (hdeg + off).rem_euclid(cycle));
            r.set("p_max_mpa", p * 1e-6).set("p_max_crank_deg", (pdeg + off).rem_euclid(cycle));
            r.set("film_force_max_n", c.film_force_max_n()).set("friction_power_w", c.friction_power_avg_w());
            r.set("vrms_mm_s", c.v_rms_m_s() * 1e3).set("cycles", c.cycles).set("film_solves", c.film_solves);
        }
        Err(e) => {
            r.set("status", "failed").set("error", e.as_str());
            for k in ["h_min_um", "h_min_crank_deg", "p_max_mpa", "p_max_crank_deg", "film_force_max_n", "friction_power_w", "vrms_mm_s"] {
                r.set(k, f64::NAN);
            }
            r.set("cycles", 0usize).set("film_solves", 0usize);
        }
    }
    r.set("wall_s", o.wall_s);
    r
}

/// Timeseries rows of a case's final cycle.
pub fn timeseries_rows(study: &Study, o: &CaseOutcome) -> Vec<Row> {
    let Ok(c) = &o.result else { return vec![] };
    let cycle = study.cylinder_pressure(o.case.speed_rpm).cycle_deg();
    let off = study.theta_c_offset_deg();
    c.samples
        .iter()
        .map(|s| {
            let mut r = Row::new();
            r.set("candidate_id", o.case.candidate_id)
                .set("crank_deg", (s.crank_deg + off).rem_euclid(cycle))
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
                .set("cylinder_pressure_mpa", s.cylinder_pressure_pa * 1e-6);
            r
        })
        .collect()
}

/// Writes `summary.parquet` and `timeseries.parquet` into `out`.
pub fn write_results(study: &Study, outcomes: &[CaseOutcome], out: &Path) -> Result<(), ResultsError> {
    std::fs::create_dir_all(out).map_err(|source| ResultsError::Io { path: out.to_path_buf(), source })?;
    let meta = vec![
        ("oilfilm_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("study_name".to_string(), study.study.name.clone()),
        ("study_hash".to_string(), study.hash()),
        ("study_toml".to_string(), study.source.as_ref().map(|s| s.1.clone()).unwrap_or_default()),
    ];
    let rows: Vec<Row> = outcomes.iter().map(|o| summary_row(study, o)).collect();
    write_parquet(&out.join("summary.parquet"), &mut to_frame(&rows)?, &meta)?;
    if study.output.timeseries {
        let ts: Vec<Row> = outcomes.iter().flat_map(|o| timeseries_rows(study, o)).collect();
        write_parquet(&out.join("timeseries.parquet"), &mut to_frame(&ts)?, &meta)?;
    }
    Ok(())
}
