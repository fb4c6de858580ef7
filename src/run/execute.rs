//! Running cases: each with a backend of its own, in parallel over candidates (rayon), or
//! all in lockstep on one shared backend ([`super::lockstep`]), as the study's
//! `[film] schedule` says. Outcomes reach the caller's sink as they finish; writing them is
//! [`super::tables`]' and [`super::sweep`]'s.
//!
//! Determinism: a case's numbers do not depend on the thread count, the schedule or the
//! order cases start or finish in (each case owns its warm starts; see [`super::lockstep`]).
//! Per candidate, cases start longest expected first ([`expected_cost`]), each worker taking
//! the next as it frees.

use super::case::{CaseError, CaseOutcome, run_case};
use super::lockstep::run_lockstep;
use super::plan::{Case, Plan, cases};
use crate::backend::{SolverKind, make_backend};
use crate::closed_form::FilmModel;
use crate::study::{Schedule, Study};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::time::Instant;

/// Whether this study's cases share one backend in lockstep (see [`super::lockstep`]).
pub fn uses_lockstep(study: &Study) -> bool {
    study.film.model == FilmModel::Finite
        && match study.film.schedule {
            Schedule::Auto => study.film.solver == SolverKind::Gpu,
            Schedule::Lockstep => true,
            Schedule::PerCandidate => false,
        }
}

/// [`run_cases`] in lockstep: all candidates in flight share one backend ([`super::lockstep`]).
fn run_cases_lockstep<E>(study: &Study, cases: &[Case], mut sink: impl FnMut(CaseOutcome) -> Result<(), E>) -> Result<(), E> {
    let mut err = None;
    match make_backend(study.film.solver, study.film.solver_params) {
        Ok(mut backend) => {
            let info = run_lockstep(study, cases, backend.as_mut(), study.film.lockstep_batch, &mut |_, o| {
                if err.is_none()
                    && let Err(e) = sink(o)
                {
                    err = Some(e);
                }
                err.is_none()
            });
            tracing::info!(target: "oilfilm", "lockstep on {}: {} batches, {:.1} solves per batch (largest {})", backend.name(), info.batches, info.mean_batch(), info.max_batch);
        }
        Err(e) => {
            for c in cases {
                sink(CaseOutcome::failed(c, CaseError::Backend(e.clone())))?;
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
            // The expected longest first, each worker taking the next case as it frees: the
            // last cases to finish are then short ones (see [`expected_cost`]).
            let order = longest_first(study, cases);
            let next = std::sync::atomic::AtomicUsize::new(0);
            let workers = rayon::current_num_threads().clamp(1, cases.len().max(1));
            (0..workers).into_par_iter().for_each_with(tx, |tx, _| {
                while let Some(&i) = order.get(next.fetch_add(1, std::sync::atomic::Ordering::Relaxed)) {
                    one(tx, &cases[i]);
                }
            });
        });
        let mut err = None;
        for o in rx {
            if err.is_none()
                && let Err(e) = sink(o)
            {
                err = Some(e);
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
        err.map_or(Ok(()), Err)
    })
}

/// A case's expected cost, relative: the film solves a candidate of its kind took on the
/// bundled engine study (session 15, 90×21, the defaults). An attitude-window rule (R4:
/// 3–4 cycles, ≈ 7 600 solves) about 2.5× a crank-window rule (R1–R3: 2–3 cycles, ≈ 2 000–3
/// 300), an injector model ≈ 3× (more cycles and its probe solves), JFO ≈ 10× (its orbit
/// settles over 5–14 cycles). Only the order cases start in follows it (longest first, so
/// that two cores do not end on one long R4 candidate: that tail was 2–3 s of the study's
/// 33–34 s); every result is the same whatever the order.
fn expected_cost(study: &Study, c: &Case) -> u32 {
    let study = c.study.as_deref().unwrap_or(study);
    let mut w = 2;
    if c.design.switches_on_journal() {
        w += 3;
    }
    if matches!(c.design.injection, crate::study::Injection::Model(_)) {
        w += 4;
    }
    if study.film.cavitation == Some(crate::cavitation::Cavitation::Jfo) {
        w *= 10;
    }
    w
}

/// Indices of `cases`, the highest [`expected_cost`] first, ties in case order.
fn longest_first(study: &Study, cases: &[Case]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..cases.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(expected_cost(study, &cases[i])));
    order
}

/// Runs all cases in memory (no files) and returns their outcomes by candidate_id, with the
/// same progress reporting as `oilfilm run` ([`Progress`]).
pub fn run_all(plan: &Plan) -> Vec<CaseOutcome> {
    let study = &plan.base;
    let cs = cases(plan);
    let mut progress = Progress::new(cs.len(), 10.0, "");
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

/// Which film backend a study's cases run on: `cpu-sor`, `cpu-lu`, `gpu <adapter name>
/// <precision>` (the kernel that runs: `f32`, `f64` or `mixed`; `gpu <precision>` when no
/// adapter can be named), `closed-form-short` / `closed-form-long`.
pub fn backend_label(study: &Study) -> String {
    match study.film.model {
        FilmModel::Finite => match study.film.solver {
            SolverKind::Sor => "cpu-sor".into(),
            SolverKind::Lu => "cpu-lu".into(),
            SolverKind::Gpu => {
                let p = study.film.solver_params.precision;
                match crate::backend::gpu::auto() {
                    Ok(a) => format!("gpu {} {}", a.name, p.resolve(a.shader_f64).unwrap_or(p)),
                    Err(_) => format!("gpu {p}"),
                }
            }
        },
        FilmModel::Short => "closed-form-short".into(),
        FilmModel::Long => "closed-form-long".into(),
    }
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
            b.set_style(indicatif::ProgressStyle::with_template("{prefix}[{elapsed_precise}] {bar:36} {pos}/{len} candidates, {msg} ETA {eta}").expect("static template").progress_chars("=> "));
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

    /// Ends the bar (a no-op for log lines).
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bundled engine study starts its attitude-window (R4) candidates first, the rest
    /// after them, each group in case order; every case exactly once.
    #[test]
    fn longest_first_starts_attitude_windows_then_keeps_case_order() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/ice_hybrid_rules.toml")).unwrap();
        let plan = Plan::from_str_named(&text, "ice_hybrid_rules.toml").unwrap();
        let cs = cases(&plan);
        let order = longest_first(&plan.base, &cs);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..cs.len()).collect::<Vec<_>>(), "a permutation");
        let r4 = cs.iter().filter(|c| c.design.switches_on_journal()).count();
        assert_eq!(r4, 32, "bundled study changed: update this test");
        let (first, rest) = order.split_at(r4);
        assert!(first.iter().all(|&i| cs[i].label.contains("R4")), "{:?}", first.iter().map(|&i| &cs[i].label).collect::<Vec<_>>());
        assert!(first.windows(2).all(|w| w[0] < w[1]) && rest.windows(2).all(|w| w[0] < w[1]), "ties keep case order");
        let with_injector = text.replace("[hybrid]", "[hybrid]\ninjector = { model = \"piezo\" }\ncompare_prescribed = true");
        let plan = Plan::from_str_named(&with_injector, "i.toml").unwrap();
        let cs = cases(&plan);
        let order = longest_first(&plan.base, &cs);
        assert!(matches!(cs[order[0]].design.injection, crate::study::Injection::Model(_)) && cs[order[0]].label.contains("R4"), "{}", cs[order[0]].label);
    }
}
