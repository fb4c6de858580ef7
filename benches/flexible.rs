//! Compressor cycle (J1/J2 Table II bearings, 90×21 finite film, 720 steps) to a periodic
//! orbit on one core: case II (rigid crank, one film) and case III (flexible crankshaft,
//! 20 elements, two films) in the same run; wall time and film solves. Figures go to the
//! README.
use criterion::{Criterion, criterion_group, criterion_main};
use oilfilm::cycle::{CycleSettings, run_cycle};
use oilfilm::flexible::{FlexSettings, run_flexible_cycle};
use oilfilm::loads::CylinderPressure;
use oilfilm::mechanism::{Drive, SliderCrank};
use oilfilm::rotor::Rotor;
use oilfilm::*;
use std::time::Duration;

fn compressor(c: &mut Criterion) {
    let b = Bearing { radius_m: 0.008, width_m: 0.006, clearance_m: 15e-6, viscosity_pa_s: 0.005, orifices: vec![] };
    let grid = Grid::new(&b, GridSpec::default()).unwrap();
    let opts = FilmOptions::default();
    let mut mech = SliderCrank::thesis_compressor();
    mech.drive = Drive::ConstantSpeed;
    let p = CylinderPressure::thesis_compressor();
    let rotor = Rotor::thesis_compressor();
    let bearings = [b.clone(), b.clone()];
    let settings = CycleSettings { steps_per_cycle: 720, ..CycleSettings::fixed_steps() };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let secs = std::env::var("OILFILM_BENCH_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let mut g = c.benchmark_group("compressor_cycle_2980rpm_90x21");
    g.sample_size(10).measurement_time(Duration::from_secs(secs)).warm_up_time(Duration::from_millis(1));
    let mut solves = (0, 0);
    g.bench_function("case_ii", |bench| {
        bench.iter(|| {
            pool.install(|| {
                let mut sor = make_backend(SolverKind::Sor, SolverParams::default()).unwrap();
                let mut film = |_d: f64, s: &JournalState| sor.solve_batch(&[FilmProblem { slot: 0, bearing: &b, grid: &grid, options: &opts, state: *s, p_inj_pa: &[] }]).pop().unwrap();
                let r = run_cycle(&mech, &p, 2980.0, &mut film, &settings, b.clearance_m).unwrap();
                solves = (r.film_solves, r.cycles);
            })
        })
    });
    eprintln!("case_ii: {} film solves over {} cycles = {:.0} per cycle", solves.0, solves.1, solves.0 as f64 / solves.1 as f64);
    g.bench_function("case_iii", |bench| {
        bench.iter(|| {
            pool.install(|| {
                let mut sor = make_backend(SolverKind::Sor, SolverParams::default()).unwrap();
                let mut film =
                    |i: usize, _d: f64, s: &JournalState| sor.solve_batch(&[FilmProblem { slot: i, bearing: &bearings[i], grid: &grid, options: &opts, state: *s, p_inj_pa: &[] }]).pop().unwrap();
                let r = run_flexible_cycle(&mech, &p, 2980.0, &rotor, &bearings, &mut film, &settings, &FlexSettings::default()).unwrap();
                solves = (r.film_solves, r.cycles);
            })
        })
    });
    eprintln!("case_iii: {} film solves over {} cycles = {:.0} per cycle", solves.0, solves.1, solves.0 as f64 / solves.1 as f64);
    g.finish();
}

// No HTML plots: criterion's plotters backend needs system fonts, which a fresh machine lacks.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = compressor
}
criterion_main!(benches);
