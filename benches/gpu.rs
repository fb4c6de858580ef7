//! Grids solved per second, GPU backend vs the CPU `sor` backend, 90×21 grids
//! (Swift–Stieber cavitation, ε 0.3–0.8), cold (zero start) and warm (re-solve after a
//! 0.5 % change of the journal position, from the slot's stored field).
//!
//! `OILFILM_BENCH_SIZES=1,64,1024,4096` selects the batch sizes (default: all four on a
//! hardware GPU, 1,64,1024 on a software adapter such as lavapipe, where 4096 cold grids
//! take tens of seconds per sample). `OILFILM_BENCH_BACKENDS=gpu,sor` selects backends.
//! Samples are few (10) and short: this is a throughput figure, not a micro-benchmark.
//! `OILFILM_BENCH_ONESHOT=1` skips criterion and prints one timed cold and warm batch per
//! size and backend (for large batches on slow adapters).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use oilfilm::backend::{FilmBackend, FilmProblem, SolverKind, SolverParams, make_backend};
use oilfilm::statics::unit_bearing;
use oilfilm::{Bearing, Cavitation, FilmOptions, Grid, GridSpec, JournalState};
use std::time::{Duration, Instant};

fn env_list(name: &str) -> Option<Vec<String>> {
    std::env::var(name).ok().map(|v| v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect())
}

fn states(b: &Bearing, n: usize, wiggle: f64) -> Vec<JournalState> {
    (0..n)
        .map(|i| {
            let eps = 0.3 + 0.5 * (i as f64 * 0.618_033_988_75).fract();
            let psi = 2.0 * std::f64::consts::PI * (i as f64 * 0.414_213_562).fract();
            JournalState::at_eccentricity(b.clearance_m, eps * (1.0 + wiggle), psi, 200.0)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let bearing = unit_bearing(0.5);
    let grid = Grid::new(&bearing, GridSpec::default()).unwrap();
    let opts = FilmOptions { cavitation: Cavitation::Reynolds, ..Default::default() };
    let params = SolverParams::default();
    let software = oilfilm::backend::gpu::auto().map(|a| a.software).unwrap_or(true);
    if let Ok(a) = oilfilm::backend::gpu::auto() {
        eprintln!("GPU adapter: {a}");
    }
    let sizes: Vec<usize> =
        env_list("OILFILM_BENCH_SIZES").map(|v| v.iter().filter_map(|s| s.parse().ok()).collect()).unwrap_or_else(|| if software { vec![1, 64, 1024] } else { vec![1, 64, 1024, 4096] });
    let backends = env_list("OILFILM_BENCH_BACKENDS").unwrap_or_else(|| vec!["gpu".into(), "sor".into()]);

    let oneshot = std::env::var("OILFILM_BENCH_ONESHOT").is_ok_and(|v| v == "1");
    let mut group = c.benchmark_group("film_90x21");
    group.sample_size(10).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(2));
    for name in &backends {
        let kind: SolverKind = name.parse().expect("backend name");
        let mut be: Box<dyn FilmBackend> = match make_backend(kind, params) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("skipping {name}: {e}");
                continue;
            }
        };
        for &n in &sizes {
            let base = states(&bearing, n, 0.0);
            let moved = states(&bearing, n, 0.005);
            let mk = |s: &[JournalState]| -> Vec<FilmProblem<'_>> {
                s.iter().enumerate().map(|(i, &state)| FilmProblem { slot: i, bearing: &bearing, grid: &grid, options: &opts, state, p_inj_pa: &[] }).collect()
            };
            let (pa, pb) = (mk(&base), mk(&moved));
            if oneshot {
                let s = Instant::now();
                let r = be.solve_batch(&pa);
                let cold = s.elapsed().as_secs_f64();
                let sweeps: usize = r.iter().map(|x| x.as_ref().map(|f| f.iterations).unwrap_or(0)).sum();
                let s = Instant::now();
                let r2 = be.solve_batch(&pb);
                let warm = s.elapsed().as_secs_f64();
                let sweeps2: usize = r2.iter().map(|x| x.as_ref().map(|f| f.iterations).unwrap_or(0)).sum();
                println!(
                    "{name:>4} n={n:>5}: cold {:>9.1} grids/s ({:.0} sweeps/grid), warm {:>9.1} grids/s ({:.0} sweeps/grid)",
                    n as f64 / cold,
                    sweeps as f64 / n as f64,
                    n as f64 / warm,
                    sweeps2 as f64 / n as f64
                );
                for i in 0..n {
                    be.release(i);
                }
                continue;
            }
            group.throughput(Throughput::Elements(n as u64));
            group.bench_function(BenchmarkId::new(format!("{name}/cold"), n), |bch| {
                bch.iter_custom(|iters| {
                    let mut t = Duration::ZERO;
                    for _ in 0..iters {
                        for i in 0..n {
                            be.release(i);
                        }
                        let s = Instant::now();
                        let r = be.solve_batch(&pa);
                        t += s.elapsed();
                        assert!(r.iter().all(|x| x.is_ok()));
                    }
                    t
                })
            });
            // Prime the slots, then alternate between the two nearby states.
            be.solve_batch(&pa);
            let mut flip = false;
            group.bench_function(BenchmarkId::new(format!("{name}/warm"), n), |bch| {
                bch.iter_custom(|iters| {
                    let mut t = Duration::ZERO;
                    for _ in 0..iters {
                        flip = !flip;
                        let s = Instant::now();
                        let r = be.solve_batch(if flip { &pb } else { &pa });
                        t += s.elapsed();
                        assert!(r.iter().all(|x| x.is_ok()));
                    }
                    t
                })
            });
            for i in 0..n {
                be.release(i);
            }
        }
    }
    group.finish();
}

// No HTML plots: criterion's plotters backend needs system fonts, which a fresh machine lacks.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
