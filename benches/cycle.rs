//! Engine, conventional, 3000 rpm, 90×21 grid, to a periodic orbit on one core: wall time
//! and film solves per cycle for the thesis's Heun scheme and the Newton scheme (fresh and
//! Broyden Jacobian, adaptive steps, issue #15), in the same run (`cargo bench --bench
//! cycle -- newton` skips Heun), each adaptive and fixed also with the SOR's axial-mode
//! correction (`_axial`; the default on this plain film since session 14, the others run
//! without it, as at the filing); `newton_720_defaults`, the defaults (since session
//! 15 with the end-state periodicity test; the others judge periodicity by a repeated
//! cycle, `periodic_test = "cycles"`, as at the filing); and a hybrid R1 candidate through the run layer, fixed
//! and adaptive, also with the coupled piezo injector (`-- r1`). Figures go to the README.
mod common;
use criterion::{Criterion, criterion_group, criterion_main};
use oilfilm::cycle::{CycleSettings, Jacobian, Scheme, Steps, run_cycle};
use oilfilm::loads::CylinderPressure;
use oilfilm::mechanism::SliderCrank;
use oilfilm::*;
use std::time::Duration;

fn engine(c: &mut Criterion) {
    let b = Bearing { radius_m: 0.03, width_m: 0.045, clearance_m: 30e-6, viscosity_pa_s: 0.005, orifices: vec![] };
    let grid = Grid::new(&b, GridSpec::default()).unwrap();
    let opts = FilmOptions::default();
    let mech = SliderCrank::thesis_engine();
    let p = CylinderPressure::thesis_engine(3000.0);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut g = c.benchmark_group("engine_cycle_3000rpm_90x21");
    g.sample_size(10).measurement_time(Duration::from_secs(20)).warm_up_time(Duration::from_millis(1));
    let fixed = CycleSettings { scheme: Scheme::Newton, steps_per_cycle: 720, ..CycleSettings::fixed_steps() };
    let adaptive = CycleSettings { jacobian: Jacobian::Broyden, steps: Steps::Adaptive, ..fixed };
    // The last field: the SOR's axial-mode correction (`SolverParams::axial_correction`):
    // `Never` is the solver of the filing ("today's" fixed-step Newton), `Auto` the
    // default, which corrects this plain film.
    for (name, settings, axial_correction) in [
        ("newton_720", fixed, AxialMode::Never),
        ("newton_720_broyden", CycleSettings { jacobian: Jacobian::Broyden, ..fixed }, AxialMode::Never),
        ("newton_720_adaptive", adaptive, AxialMode::Never),
        ("newton_720_axial", fixed, AxialMode::Auto),
        ("newton_720_adaptive_axial", adaptive, AxialMode::Auto),
        // The defaults since session 15: the end-state periodicity test too.
        ("newton_720_defaults", CycleSettings { steps_per_cycle: 720, ..Default::default() }, AxialMode::Auto),
        ("heun_48000", CycleSettings { scheme: Scheme::Heun, steps_per_cycle: 48_000, ..Default::default() }, AxialMode::Never),
    ] {
        let mut solves = (0, 0);
        g.bench_function(name, |bench| {
            bench.iter(|| {
                pool.install(|| {
                    let mut sor = make_backend(SolverKind::Sor, SolverParams { axial_correction, ..SolverParams::default() }).unwrap();
                    let mut film = |_d: f64, s: &JournalState| sor.solve_batch(&[FilmProblem { slot: 0, bearing: &b, grid: &grid, options: &opts, state: *s, p_inj_pa: &[] }]).pop().unwrap();
                    let r = run_cycle(&mech, &p, 3000.0, &mut film, &settings, b.clearance_m).unwrap();
                    solves = (r.film_solves, r.cycles);
                })
            })
        });
        if solves.1 == 0 {
            continue;
        }
        eprintln!("{name}: {} film solves over {} cycles = {:.0} per cycle", solves.0, solves.1, solves.0 as f64 / solves.1 as f64);
    }
    g.finish();
}

/// A hybrid candidate of the bundled engine study (layout a, R1 10/5 MPa, 90×21, 720
/// output steps) through the run layer (rule sampling, supply model), at fixed steps with a
/// fresh Jacobian (the former defaults) and with `steps = "adaptive"`, `jacobian = "broyden"`
/// (the defaults); and the same candidate with the coupled piezo injector (`piezo_`: fixed
/// steps with either Jacobian, the former injector runs, and adaptive).
fn hybrid_r1(c: &mut Criterion) {
    use oilfilm::run::{Plan, cases, run_case};
    let designs = "cases = [ { name = \"a\", rows = [ { angle_deg = 180, rule = { kind = \"preset\", name = \"R1\", p_high_mpa = 10, p_low_mpa = 5 } } ] } ]\n";
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut g = c.benchmark_group("engine_hybrid_r1_3000rpm_90x21");
    g.sample_size(10).measurement_time(Duration::from_secs(20)).warm_up_time(Duration::from_millis(1));
    // The last field: the coupled piezo injector on the same candidate (`[hybrid] injector`).
    for (name, extra, solver, piezo) in [
        ("fixed_720", "steps = \"fixed\"\njacobian = \"fresh\"\nperiodic_test = \"cycles\"\n", "", false),
        ("adaptive_720_cycles", "steps = \"adaptive\"\njacobian = \"broyden\"\nperiodic_test = \"cycles\"\n", "", false),
        ("adaptive_720", "steps = \"adaptive\"\njacobian = \"broyden\"\n", "", false),
        ("adaptive_720_axial", "steps = \"adaptive\"\njacobian = \"broyden\"\n", "[film.solver_params]\naxial_correction = true\n", false),
        ("piezo_fixed_720", "steps = \"fixed\"\njacobian = \"fresh\"\nperiodic_test = \"cycles\"\n", "", true),
        ("piezo_fixed_720_broyden", "steps = \"fixed\"\njacobian = \"broyden\"\n", "", true),
        ("piezo_adaptive_720", "steps = \"adaptive\"\njacobian = \"broyden\"\n", "", true),
    ] {
        let designs = if piezo { format!("{designs}injector = {{ model = \"piezo\" }}\n") } else { designs.to_string() };
        let text = common::ice_hybrid_text(extra, &designs).replace("[integration]", &format!("{solver}[integration]"));
        let plan = Plan::from_str_named(&text, "bench_r1.toml").unwrap();
        let cs = cases(&plan);
        assert_eq!(cs.len(), 1);
        let mut solves = (0, 0);
        g.bench_function(name, |bench| {
            bench.iter(|| {
                pool.install(|| {
                    let r = run_case(&plan, &cs[0]).result.unwrap();
                    solves = (r.film_solves, r.cycles);
                })
            })
        });
        eprintln!("r1 {name}: {} film solves over {} cycles = {:.0} per cycle", solves.0, solves.1, solves.0 as f64 / solves.1 as f64);
    }
    g.finish();
}

// No HTML plots: criterion's plotters backend needs system fonts, which a fresh machine lacks.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = engine, hybrid_r1
}
criterion_main!(benches);
