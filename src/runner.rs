//! Orchestration: turns a study into cases, runs each case's coupled cycle, and writes the
//! result tables. No physics here — it wires `mechanism`, `loads`, `cycle` and a film
//! backend together and records failures as rows.
//!
//! Cases are independent and each owns its film backend, so they run in parallel (rayon)
//! and every case's numbers are the same whatever the thread count. Writing results in
//! parts, resuming and sharding are `sweep`'s; this module turns outcomes into rows.

use crate::backend::{make_backend, FilmProblem, SolverKind};
use crate::bearing::JournalState;
use crate::closed_form::{self, FilmModel};
use crate::cycle::{run_cycle, CycleResult};
use crate::grid::Grid;
use crate::mechanism::Drive;
use crate::reynolds::{FilmError, FilmOptions};
use crate::results::{to_frame, write_parquet, ResultsError, Row, Value};
use std::sync::Arc;
use crate::injection::RuleInput;
use crate::study::{Design, Study};
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

/// One case of a study.
#[derive(Debug, Clone)]
pub struct Case {
    pub candidate_id: usize,
    pub label: String,
    pub speed_rpm: f64,
    pub design: Design,
    /// The candidate's own study when a `[sweep]` made it (run and tabulated with it);
    /// `None`: the study the case came from.
    pub study: Option<Arc<Study>>,
    /// Swept parameter values, one summary column each (unit in the name).
    pub params: Vec<(String, Value)>,
    /// Key of the machine (`Study::machine_key`): the power-saving columns compare each
    /// case with the conventional baseline of the same key and speed.
    pub machine_key: String,
}

/// What a case produced.
#[derive(Debug, Clone)]
pub struct CaseOutcome {
    pub case: Case,
    pub result: Result<CycleResult, String>,
    pub wall_s: f64,
    /// Saved pressure fields: (θc deg, Θ nodes deg, z nodes mm, p MPa row-major k·Nθ + j).
    pub fields: Vec<(f64, Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// Injector signals per step of the final cycle (mechanism deg → per row: needle lift m,
    /// piezo displacement m), when an injector model runs.
    pub injector_trace: std::collections::HashMap<u64, Vec<(f64, f64)>>,
    /// Case III (`[rotor]` studies): both bearings and the crank tilts; `result` then holds
    /// the upper bearing's cycle.
    pub flexible: Option<std::sync::Arc<crate::flexible::FlexibleResult>>,
}

/// The label of a design at a speed (as the tables and progress lines show it).
fn case_label(study: &Study, d: &Design, speed_rpm: f64) -> String {
    if study.hybrid.is_some() {
        let p = if d.rows.is_empty() {
            String::new()
        } else if d.p_low_mpa > 0.0 && d.p_low_mpa != d.p_high_mpa {
            format!(" {}/{} MPa", d.p_high_mpa, d.p_low_mpa)
        } else {
            format!(" {} MPa", d.p_high_mpa)
        };
        let inj = if d.injection == "prescribed" || d.injection == "none" { String::new() } else { format!(" {}", d.injection) };
        format!("{} {}{p}{inj} {} rpm", d.layout, d.rule, speed_rpm)
    } else if study.rotor.is_some() {
        format!("{} {} rpm", d.layout, speed_rpm)
    } else {
        format!("{} {} rpm", study.study.name, speed_rpm)
    }
}

/// Every case of a study. Without `[sweep]`: speeds × designs (conventional first when
/// included). With `[sweep]`: first one conventional baseline per distinct machine and
/// speed (when `[hybrid]` includes the conventional bearing), then every candidate's
/// speeds × hybrid designs; `candidate_id` numbers them in that order.
pub fn cases(study: &Study) -> Vec<Case> {
    if let Some(d) = &study.design {
        return sweep_cases(study, d);
    }
    let designs = study.designs();
    let key = study.machine_key();
    let mut out = vec![];
    for speed_rpm in study.machine.speed_rpm.values() {
        for d in &designs {
            let label = case_label(study, d, speed_rpm);
            out.push(Case { candidate_id: out.len(), label, speed_rpm, design: d.clone(), study: None, params: vec![], machine_key: key.clone() });
        }
    }
    out
}

fn sweep_cases(study: &Study, d: &crate::design::ResolvedDesign) -> Vec<Case> {
    let with_baseline = study.hybrid.as_ref().is_some_and(|h| h.include_conventional);
    let (mut baselines, mut out): (Vec<Case>, Vec<Case>) = (vec![], vec![]);
    let fmt = |v: &Value| match v {
        Value::F64(x) => format!("{x}"),
        Value::I64(x) => format!("{x}"),
        Value::Str(s) => s.clone(),
    };
    for c in &d.candidates {
        let cs = Arc::new(d.candidate_study(study, c));
        let params = d.columns(c, false);
        let machine = d.columns(c, true);
        // Label suffix: the machine parameters, and the hybrid settings the design label
        // does not show (land ratio, orifice size…).
        let suffix: String = d
            .params
            .iter()
            .zip(&params)
            .filter(|(p, _)| !p.design_level || p.name.contains('.') || matches!(p.name.as_str(), "land_ratio" | "orifice_diameter_m" | "orifice_length_m"))
            .filter(|(p, _)| p.column != "speed_rpm")
            .map(|(p, (_, v))| format!(" {}={}", p.column, fmt(v)))
            .collect();
        let msuffix: String = d.params.iter().zip(&machine).filter(|(p, _)| !p.design_level && p.column != "speed_rpm").map(|(p, (_, v))| format!(" {}={}", p.column, fmt(v))).collect();
        let designs: Vec<Design> = cs.designs().into_iter().filter(|x| cs.hybrid.is_none() || !x.rows.is_empty()).collect();
        for speed_rpm in cs.machine.speed_rpm.values() {
            if with_baseline && cs.hybrid.is_some() && !baselines.iter().any(|b| b.machine_key == c.machine_key && b.speed_rpm == speed_rpm) {
                let conv = Design::conventional();
                let label = format!("{}{msuffix}", case_label(&cs, &conv, speed_rpm));
                baselines.push(Case { candidate_id: 0, label, speed_rpm, design: conv, study: Some(cs.clone()), params: machine.clone(), machine_key: c.machine_key.clone() });
            }
            for des in &designs {
                let label = format!("{}{suffix}", case_label(&cs, des, speed_rpm));
                out.push(Case { candidate_id: 0, label, speed_rpm, design: des.clone(), study: Some(cs.clone()), params: params.clone(), machine_key: c.machine_key.clone() });
            }
        }
    }
    baselines.extend(out);
    for (i, c) in baselines.iter_mut().enumerate() {
        c.candidate_id = i;
    }
    baselines
}

/// A case's finite-film solver: one grid, one warm start (the problem's `slot` is the
/// solver's business).
pub trait CaseFilm {
    fn solve(&mut self, problem: &FilmProblem<'_>) -> Result<crate::film::FilmResult, FilmError>;
    /// The last solve's pressure field (Pa, `k·Nθ + j`).
    fn pressure_field(&mut self) -> Option<Vec<f64>>;
}

/// A backend of the case's own, slot 0.
pub struct OwnBackend(pub Box<dyn crate::backend::FilmBackend>);

impl CaseFilm for OwnBackend {
    fn solve(&mut self, problem: &FilmProblem<'_>) -> Result<crate::film::FilmResult, FilmError> {
        self.0.solve_one(&FilmProblem { slot: 0, ..*problem })
    }
    fn pressure_field(&mut self) -> Option<Vec<f64>> {
        self.0.pressure_field(0)
    }
}

/// Runs one case to its periodic orbit with a film backend of its own.
pub fn run_case(study: &Study, case: &Case) -> CaseOutcome {
    run_case_with(study, case, None)
}

/// Runs one case to its periodic orbit; its finite-film solves go to `film` (e.g. a
/// lockstep handle of [`crate::scheduler`]), or to a backend of its own when `None`.
pub fn run_case_with(study: &Study, case: &Case, film: Option<&mut dyn CaseFilm>) -> CaseOutcome {
    // A sweep candidate runs with its own study.
    let study = case.study.as_deref().unwrap_or(study);
    let t0 = Instant::now();
    let mut film_solver = film;
    if crate::flexible::is_case_iii(study, &case.design) {
        let r = crate::flexible::run_study_case(study, case.speed_rpm);
        let result = r.as_ref().map(|f| f.upper()).map_err(|e| e.clone());
        let flexible = r.ok().map(std::sync::Arc::new);
        return CaseOutcome { case: case.clone(), result, wall_s: t0.elapsed().as_secs_f64(), fields: vec![], injector_trace: Default::default(), flexible };
    }
    let mut fields: Vec<(f64, Vec<f64>, Vec<f64>, Vec<f64>)> = vec![];
    let mut injector_trace: std::collections::HashMap<u64, Vec<(f64, f64)>> = Default::default();
    let result = (|| -> Result<CycleResult, String> {
        let mut mech = study.mechanism();
        // Prescribed speed unless the study asks the crank to follow its drive torque.
        if study.machine.speed_control == crate::study::SpeedControl::Prescribed {
            mech.drive = Drive::ConstantSpeed;
        }
        let pressure = study.cylinder_pressure(case.speed_rpm);
        let bearing = &study.hybrid_bearing(&case.design);
        let opts = FilmOptions { cavitation: study.film.cavitation, boundary: study.film.boundary };
        let cycle_deg = pressure.cycle_deg();
        let off = study.theta_c_offset_deg();
        let omega = case.speed_rpm / 60.0 * 2.0 * std::f64::consts::PI;
        let rows = &case.design.rows;
        // Injection pressure of each row from its rule at the thesis crank angle θc and the
        // journal's attitude angle (thesis §6.2.2, Fig. 6.20). State-dependent rules
        // (attitude windows) are sampled once per time step — at the step's first film
        // call, the predictor — and held, like a digital controller: evaluated inside the
        // implicit corrector they make the film force discontinuous in the unknowns and
        // stall Newton on the switching line (all R4 candidates did).
        let mut held: Option<(f64, f64)> = None;
        let mut p_inj = move |deg: f64, s: &JournalState| -> Vec<f64> {
            let attitude = match held {
                Some((d, a)) if d == deg => a,
                _ => {
                    let a = s.y_m.atan2(s.x_m).to_degrees().rem_euclid(360.0);
                    held = Some((deg, a));
                    a
                }
            };
            let input = RuleInput { crank_deg: (deg + off).rem_euclid(cycle_deg), cycle_deg, attitude_deg: attitude, time_s: deg.to_radians() / omega };
            rows.iter().map(|(_, r)| r.pressure_pa(&input)).collect()
        };
        // Injector dynamics (thesis §5.1.5): one injector per row, advanced once per time step
        // (at the step's first film call, the predictor) with the drive sampled at the step
        // midpoint; its P_inj then feeds every film solve of the step. The injector sees the
        // row's outflow as the affine law Q = b·(P_inj − P_eff) linearised at the predictor
        // state: two film solves (P_inj and P_inj + δ) give the slope b = ∂Q/∂P_inj of the
        // orifice *and* film in series, and P_eff = P_inj − Q/b. Handing the injector the bare
        // orifice conductance G with the last film's P_jb instead (Eq. 4.18 as written) makes
        // the staggered coupling add a spurious capacity G·Δt — 10⁴× the injector's own V/β at
        // 1° steps — so results drifted with the step; with b (film-limited, ~10³× smaller
        // than G) the coupling is consistent and converges (tests/hybrid_findings.rs).
        let spec = study.hybrid.as_ref().and_then(|h| h.injector.clone()).filter(|_| case.design.injection != "prescribed" && !rows.is_empty());
        let mut injectors: Vec<Box<dyn crate::injector::Injector + Send>> = match &spec {
            Some(sp) => rows.iter().map(|(_, r)| sp.build(r.max_pressure_pa())).collect::<Result<_, _>>().map_err(|e| format!("injector: {e}"))?,
            None => vec![],
        };
        let mut settings = study.integration;
        settings.periodic_injection = !injectors.is_empty();
        let mut inj_step: Option<f64> = None;
        let mut inj_p: Vec<f64> = vec![0.0; rows.len()];
        let mut probes = 0usize;
        let trace = &mut injector_trace;
        let row_flow = |f: &crate::film::FilmResult, i: usize| -> f64 { f.q_inj_m3_s.iter().skip(2 * i).take(2).sum() };
        let mut pressures = |deg: f64,
                             s: &JournalState,
                             p_rule: &mut dyn FnMut(f64, &JournalState) -> Vec<f64>,
                             probe: &mut dyn FnMut(&[f64]) -> Result<crate::film::FilmResult, FilmError>|
         -> Result<Vec<f64>, FilmError> {
            if injectors.is_empty() {
                return Ok(p_rule(deg, s));
            }
            if inj_step != Some(deg) {
                let dth = cycle_deg / study.integration.steps_per_cycle as f64;
                // Step length in crank angle; the angle restarts each cycle.
                let dd = inj_step.map(|p| (deg - p).rem_euclid(cycle_deg)).filter(|d| *d > 0.0).unwrap_or(dth);
                let prev = deg - dd;
                let dt = dd.to_radians() / omega;
                let mid = deg - 0.5 * dd;
                let input_rule = RuleInput { crank_deg: (mid + off).rem_euclid(cycle_deg), cycle_deg, attitude_deg: s.y_m.atan2(s.x_m).to_degrees().rem_euclid(360.0), time_s: mid.to_radians() / omega };
                let base = probe(&inj_p)?;
                let mut sig = vec![];
                for (i, inj) in injectors.iter_mut().enumerate() {
                    // δ: 0.1 % of the pressure (≥ 10 kPa) — well inside the film's linear range.
                    let d = (1e-3 * inj_p[i].abs()).max(1e4);
                    let mut pp = inj_p.clone();
                    pp[i] += d;
                    let q0 = row_flow(&base, i);
                    let b = (row_flow(&probe(&pp)?, i) - q0) / d;
                    probes += 2;
                    let (g, p_eff) = if b.is_finite() && b > 0.0 {
                        (b, inj_p[i] - q0 / b)
                    } else {
                        // No film response (orifice fully cavitated): the bare orifice law.
                        let g: f64 = base.orifice_conductance_m3_s_pa.iter().skip(2 * i).take(2).sum();
                        (g, if g > 0.0 { inj_p[i] - q0 / g } else { 0.0 })
                    };
                    let drive = rows[i].1.injector_drive(&input_rule);
                    let input = crate::injector::InjectorInput::from_drive(prev.to_radians() / omega, drive, (mid + off).rem_euclid(cycle_deg), omega);
                    let out = inj.step_linear(dt, &input, g, p_eff).map_err(|e| FilmError::Backend(format!("injector row {i}: {e}")))?;
                    inj_p[i] = out.p_inj_pa;
                    sig.push((out.needle_lift_m, out.piezo_disp_m));
                }
                trace.insert(deg.to_bits(), sig);
                inj_step = Some(deg);
            }
            Ok(inj_p.clone())
        };
        match study.film.model {
            FilmModel::Finite => {
                let grid = Grid::new(bearing, study.grid_spec().map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
                let mut own;
                let backend: &mut dyn CaseFilm = match film_solver.take() {
                    Some(f) => f,
                    None => {
                        own = OwnBackend(make_backend(study.film.solver, study.film.solver_params).map_err(|e| e.to_string())?);
                        &mut own
                    }
                };
                let dth = cycle_deg / study.integration.steps_per_cycle as f64;
                let want = &study.output.pressure_fields_deg;
                let theta_deg: Vec<f64> = grid.theta.iter().map(|t| t.to_degrees()).collect();
                let z_mm: Vec<f64> = grid.z.iter().map(|z| z * 1e3).collect();
                let fields = &mut fields;
                let mut film = |deg: f64, s: &JournalState| -> Result<_, FilmError> {
                    let p = pressures(deg, s, &mut p_inj, &mut |pv: &[f64]| {
                        backend.solve(&FilmProblem { slot: 0, bearing, grid: &grid, options: &opts, state: *s, p_inj_pa: pv })
                    })?;
                    let r = backend.solve(&FilmProblem { slot: 0, bearing, grid: &grid, options: &opts, state: *s, p_inj_pa: &p });
                    // Keep the field of the step nearest each requested angle; the last
                    // solve of a step is its accepted state, and the last cycle overwrites
                    // earlier ones, so the final cycle's field remains.
                    let tc = (deg + off).rem_euclid(cycle_deg);
                    for &w in want {
                        let d = (tc - w).rem_euclid(cycle_deg);
                        if (d.min(cycle_deg - d)) <= 0.5 * dth && r.is_ok() {
                            if let Some(f) = backend.pressure_field() {
                                let pm: Vec<f64> = f.iter().map(|v| v * 1e-6).collect();
                                match fields.iter_mut().find(|e| e.0 == w) {
                                    Some(e) => e.3 = pm,
                                    None => fields.push((w, theta_deg.clone(), z_mm.clone(), pm)),
                                }
                            }
                        }
                    }
                    r
                };
                let mut c = run_cycle(&mech, &pressure, case.speed_rpm, &mut film, &settings, bearing.clearance_m).map_err(|e| e.to_string())?;
                // The injector's linearisation solves are film solves too.
                c.film_solves += probes;
                Ok(c)
            }
            m => {
                if !rows.is_empty() {
                    return Err(format!("film model {m:?} has no injection term; hybrid designs need model = \"finite\""));
                }
                let mut film = |_deg: f64, s: &JournalState| closed_form::solve(m, bearing, s);
                run_cycle(&mech, &pressure, case.speed_rpm, &mut film, &study.integration, bearing.clearance_m).map_err(|e| e.to_string())
            }
        }
    })();
    if result.is_err() {
        fields.clear();
    }
    CaseOutcome { case: case.clone(), result, wall_s: t0.elapsed().as_secs_f64(), fields, injector_trace, flexible: None }
}

/// Whether this study's cases share one backend in lockstep (see [`crate::scheduler`]).
pub fn uses_lockstep(study: &Study) -> bool {
    use crate::study::Schedule;
    study.film.model == FilmModel::Finite
        && match study.film.schedule {
            Schedule::Auto => study.film.solver == SolverKind::Gpu,
            Schedule::Lockstep => true,
            Schedule::PerCandidate => false,
        }
}

/// [`run_cases`] in lockstep: all candidates in flight share one backend (`crate::scheduler`).
fn run_cases_lockstep<E>(study: &Study, cases: &[Case], mut sink: impl FnMut(CaseOutcome) -> Result<(), E>) -> Result<(), E> {
    let mut err = None;
    match make_backend(study.film.solver, study.film.solver_params) {
        Ok(mut backend) => {
            let info = crate::scheduler::run_lockstep(study, cases, backend.as_mut(), study.film.lockstep_batch, &mut |_, o| {
                if err.is_none() {
                    if let Err(e) = sink(o) {
                        err = Some(e);
                    }
                }
                err.is_none()
            });
            tracing::info!(target: "oilfilm", "lockstep on {}: {} batches, {:.1} solves per batch (largest {})", backend.name(), info.batches, info.mean_batch(), info.max_batch);
        }
        Err(e) => {
            for c in cases {
                let o = CaseOutcome { case: c.clone(), result: Err(e.to_string()), wall_s: 0.0, fields: vec![], injector_trace: Default::default(), flexible: None };
                if let Err(e) = sink(o) {
                    return Err(e);
                }
            }
        }
    }
    err.map_or(Ok(()), Err)
}

/// Runs `cases` — each with its own backend in parallel over candidates, or in lockstep on
/// one shared backend ([`uses_lockstep`]) — and hands each outcome to `sink` on the calling thread as it finishes, in finishing
/// order. An error from `sink` stops the cases not yet started and is returned.
pub fn run_cases<E: Send>(study: &Study, cases: &[Case], mut sink: impl FnMut(CaseOutcome) -> Result<(), E>) -> Result<(), E> {
    if uses_lockstep(study) {
        return run_cases_lockstep(study, cases, sink);
    }
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<CaseOutcome>();
    std::thread::scope(|s| {
        let stop = &stop;
        s.spawn(move || {
            let one = |tx: &mut std::sync::mpsc::Sender<CaseOutcome>, c: &Case| {
                if !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    // The receiver only goes away after an error; the outcome is then unwanted.
                    let _ = tx.send(run_case(study, c));
                }
            };
            cases.par_iter().for_each_with(tx, one);
        });
        let mut err = None;
        for o in rx {
            if err.is_none() {
                if let Err(e) = sink(o) {
                    err = Some(e);
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
        }
        err.map_or(Ok(()), Err)
    })
}

/// Runs all cases in memory (no files) and returns their outcomes by candidate_id, with the
/// same progress reporting as `oilfilm run` (`sweep::Progress`).
pub fn run_all(study: &Study) -> Vec<CaseOutcome> {
    let cs = cases(study);
    let mut progress = crate::sweep::Progress::new(cs.len(), 10.0, "");
    let mut out = Vec::with_capacity(cs.len());
    let r: Result<(), std::convert::Infallible> = run_cases(study, &cs, |o| {
        progress.finished(&o);
        out.push(o);
        Ok(())
    });
    r.unwrap_or_else(|e| match e {});
    progress.finish();
    out.sort_by_key(|o| o.case.candidate_id);
    out
}

/// Which film backend a study's cases run on: `cpu-sor`, `cpu-lu`, `gpu <adapter name>`
/// (`gpu` when no adapter can be named), `closed-form-short` / `closed-form-long`.
pub fn backend_label(study: &Study) -> String {
    match study.film.model {
        FilmModel::Finite => match study.film.solver {
            SolverKind::Sor => "cpu-sor".into(),
            SolverKind::Lu => "cpu-lu".into(),
            SolverKind::Gpu => match crate::backend::gpu::auto() {
                Ok(a) => format!("gpu {}", a.name),
                Err(_) => "gpu".into(),
            },
        },
        FilmModel::Short => "closed-form-short".into(),
        FilmModel::Long => "closed-form-long".into(),
    }
}

/// A case's summary row as a part stores it: [`summary_row`] plus the `backend` column;
/// the derived columns (power saving, rank) come at union time (`sweep::derive`).
pub fn raw_summary_row(study: &Study, o: &CaseOutcome, backend: &str) -> Row {
    let mut r = summary_row(study, o);
    r.set("backend", backend);
    r
}

/// Long-format rows of a case's saved pressure fields (fields.parquet).
pub fn field_rows(o: &CaseOutcome) -> Vec<Row> {
    let mut rows = vec![];
    for (w, th, z, p) in &o.fields {
        for (k, zk) in z.iter().enumerate() {
            for (j, tj) in th.iter().enumerate() {
                let mut r = Row::new();
                r.set("candidate_id", o.case.candidate_id).set("crank_deg", *w).set("theta_deg", *tj).set("z_mm", *zk).set("p_mpa", p[k * th.len() + j]);
                rows.push(r);
            }
        }
    }
    rows
}

/// Design columns of a case: id, label, speed, layout, rule, orifice rows, hybrid
/// settings, machine key and every swept parameter (the part of the summary row known
/// before running; `oilfilm plan` writes these).
pub fn design_row(study: &Study, case: &Case) -> Row {
    let study = case.study.as_deref().unwrap_or(study);
    let mut r = Row::new();
    r.set("candidate_id", case.candidate_id).set("label", case.label.as_str()).set("speed_rpm", case.speed_rpm);
    let d = &case.design;
    r.set("layout", d.layout.as_str()).set("rule", d.rule.as_str()).set("injection", d.injection.as_str());
    r.set("orifice_angles_deg", d.rows.iter().map(|(a, _)| format!("{a}")).collect::<Vec<_>>().join(";"));
    if let Some(h) = &study.hybrid {
        r.set("land_ratio", h.land_ratio).set("orifice_diameter_mm", h.orifice_diameter_m * 1e3);
    }
    r.set("p_inj_high_mpa", d.p_high_mpa).set("p_inj_low_mpa", d.p_low_mpa);
    r.set("machine_key", case.machine_key.as_str());
    for (k, v) in &case.params {
        r.set(k, v.clone());
    }
    r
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
            r.set("status", "ok").set("error", "");
            r.set("h_min_um", h * 1e6).set("h_min_crank_deg", (hdeg + off).rem_euclid(cycle));
            r.set("p_max_mpa", p * 1e-6).set("p_max_crank_deg", (pdeg + off).rem_euclid(cycle));
            r.set("film_force_max_n", c.film_force_max_n()).set("friction_power_w", c.friction_power_avg_w());
            r.set("vrms_mm_s", c.v_rms_m_s() * 1e3).set("cycles", c.cycles).set("film_solves", c.film_solves);
            let n = c.samples.len() as f64;
            r.set("injection_power_w", c.samples.iter().map(|s| s.film.injection_power_w()).sum::<f64>() / n);
            r.set("injection_flow_lpm", c.samples.iter().map(|s| s.film.q_inj_m3_s.iter().sum::<f64>()).sum::<f64>() / n * 6e4);
        }
        Err(e) => {
            r.set("status", "failed").set("error", e.as_str());
            // Same columns in the same order as a successful row: tables built from
            // rows take the column order of their first row, failed or not.
            for k in ["h_min_um", "h_min_crank_deg", "p_max_mpa", "p_max_crank_deg", "film_force_max_n", "friction_power_w", "vrms_mm_s"] {
                r.set(k, f64::NAN);
            }
            r.set("cycles", 0usize).set("film_solves", 0usize);
            r.set("injection_power_w", f64::NAN).set("injection_flow_lpm", f64::NAN);
        }
    }
    if study.rotor.is_some() {
        crate::flexible::summary_columns(&mut r, o.result.as_ref().ok().filter(|_| o.flexible.is_none()), o.flexible.as_deref());
    }
    r.set("wall_s", o.wall_s);
    r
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
            for row in 0..o.case.design.rows.len() {
                let p = s.film.p_inj_pa.get(2 * row).copied().unwrap_or(f64::NAN);
                let q: f64 = s.film.q_inj_m3_s.iter().skip(2 * row).take(2).sum();
                r.set(&format!("p_inj_mpa_{row}"), p * 1e-6).set(&format!("q_inj_lpm_{row}"), q * 6e4);
            }
            if study.rotor.is_some() {
                crate::flexible::timeseries_columns(&mut r, i, Some(c).filter(|_| o.flexible.is_none()), o.flexible.as_deref());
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
    let meta = crate::sweep::metadata(study, &backend, crate::sweep::Shard::default());
    let mut rows: Vec<Row> = outcomes.iter().map(|o| raw_summary_row(study, o, &backend)).collect();
    crate::sweep::derive(study, &mut rows);
    write_parquet(&out.join("summary.parquet"), &mut crate::sweep::summary_frame(&rows)?, &meta)?;
    if study.output.timeseries {
        // Candidates ranked within the top K (all when unset), looked up once.
        let top: Option<std::collections::HashSet<i64>> = study.output.timeseries_top_k.map(|k| {
            rows.iter()
                .filter(|r| matches!(r.get("rank"), Some(Value::I64(n)) if (*n as usize) <= k))
                .filter_map(|r| match r.get("candidate_id") {
                    Some(Value::I64(id)) => Some(*id),
                    _ => None,
                })
                .collect()
        });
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

fn f64_of(r: &Row, k: &str) -> f64 {
    match r.get(k) {
        Some(Value::F64(v)) => *v,
        Some(Value::I64(v)) => *v as f64,
        _ => f64::NAN,
    }
}

/// Power saving versus the conventional bearing of the same machine and speed (thesis
/// W_diff, Fig. 6.37): `power_saving_w = W_vf,CHL − W_vf − W_inj`. The baseline of a row is
/// the `conventional` row with the same `machine_key` (absent: "") and `speed_rpm`.
pub fn add_power_saving(rows: &mut [Row]) {
    let key = |r: &Row| match r.get("machine_key") {
        Some(Value::Str(s)) => s.clone(),
        _ => String::new(),
    };
    let base: Vec<(String, f64, f64, f64)> = rows
        .iter()
        .filter(|r| r.get("layout") == Some(&Value::Str("conventional".into())))
        .map(|r| (key(r), f64_of(r, "speed_rpm"), f64_of(r, "friction_power_w"), f64_of(r, "h_min_um")))
        .collect();
    for r in rows.iter_mut() {
        let speed = f64_of(r, "speed_rpm");
        let k = key(r);
        let (w0, h0) = base.iter().find(|b| b.0 == k && b.1 == speed).map(|b| (b.2, b.3)).unwrap_or((f64::NAN, f64::NAN));
        let w = f64_of(r, "friction_power_w");
        let wi = f64_of(r, "injection_power_w");
        let h = f64_of(r, "h_min_um");
        let saving = w0 - w - wi;
        r.set("power_saving_w", saving);
        r.set("power_saving_pct", 100.0 * saving / w0);
        r.set("friction_saving_pct", 100.0 * (w0 - w) / w0);
        r.set("h_min_gain_pct", 100.0 * (h - h0) / h0);
    }
}
