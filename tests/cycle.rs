//! Coupled cycle (case II, prescribed speed) with the thesis's engine and compressor.
use oilfilm::closed_form::{self, FilmModel};
use oilfilm::cycle::{CycleError, CycleSettings, run_cycle};
use oilfilm::loads::CylinderPressure;
use oilfilm::mechanism::SliderCrank;
use oilfilm::*;

fn engine_bearing() -> Bearing {
    // Table 6.3: r = 30 mm (45 mm width, λ = 0.75), c = 30 µm, μ = 0.05 Pa·s.
    Bearing { radius_m: 0.03, width_m: 0.045, clearance_m: 30e-6, viscosity_pa_s: 0.05, orifices: vec![] }
}

#[test]
fn engine_cycle_with_short_bearing_film_reaches_a_periodic_orbit() {
    let b = engine_bearing();
    let mech = SliderCrank::thesis_engine();
    let p = CylinderPressure::thesis_engine(3000.0);
    let mut film = |_deg: f64, s: &JournalState| closed_form::solve(FilmModel::Short, &b, s);
    // The short-bearing film is lightly damped at λ = 0.75: its orbit settles slowly, so
    // periodicity is judged at 1 % of the clearance here.
    let settings = CycleSettings { steps_per_cycle: 1440, periodic_tol: 1e-2, ..CycleSettings::fixed_steps() };
    let r = run_cycle(&mech, &p, 3000.0, &mut film, &settings, b.clearance_m).unwrap();
    let (h, hdeg) = r.h_min();
    println!(
        "short: cycles {} solves {} h_min {:.2} µm at {hdeg}°, F_max {:.0} N, P_f {:.1} W, v_rms {:.2} mm/s",
        r.cycles,
        r.film_solves,
        h * 1e6,
        r.film_force_max_n(),
        r.friction_power_avg_w(),
        r.v_rms_m_s() * 1e3
    );
    assert!(h > 0.0 && h < b.clearance_m);
    // The film carries the peak combustion load (≈ 15.2 kN at firing TDC, case I).
    assert!(r.film_force_max_n() > 10e3 && r.film_force_max_n() < 25e3, "{}", r.film_force_max_n());
}

#[test]
fn engine_cycle_with_finite_film_reaches_a_periodic_orbit() {
    let b = engine_bearing();
    let grid = Grid::new(&b, GridSpec { n_theta: 60, n_z: 13 }).unwrap();
    let opts = FilmOptions::default();
    let mut sor = make_backend(SolverKind::Sor, SolverParams::default()).unwrap();
    let mech = SliderCrank::thesis_engine();
    let p = CylinderPressure::thesis_engine(3000.0);
    let mut film = |_deg: f64, s: &JournalState| sor.solve_batch(&[FilmProblem { slot: 0, bearing: &b, grid: &grid, options: &opts, state: *s, p_inj_pa: &[] }]).pop().unwrap();
    let settings = CycleSettings { steps_per_cycle: 720, ..Default::default() };
    let t = std::time::Instant::now();
    let r = run_cycle(&mech, &p, 3000.0, &mut film, &settings, b.clearance_m).unwrap();
    let (h, hdeg) = r.h_min();
    let (pm, pdeg) = r.p_max();
    println!(
        "finite: cycles {} solves {} in {:?}: h_min {:.2} µm at {hdeg}°, p_max {:.1} MPa at {pdeg}°, F_max {:.0} N, P_f {:.1} W, v_rms {:.2} mm/s",
        r.cycles,
        r.film_solves,
        t.elapsed(),
        h * 1e6,
        pm * 1e-6,
        r.film_force_max_n(),
        r.friction_power_avg_w(),
        r.v_rms_m_s() * 1e3
    );
    assert!(h > 0.0 && h < b.clearance_m);
}

#[test]
fn too_coarse_time_step_fails_with_a_reason_not_a_panic() {
    let b = engine_bearing();
    let mech = SliderCrank::thesis_engine();
    let p = CylinderPressure::thesis_engine(3000.0);
    let mut film = |_deg: f64, s: &JournalState| closed_form::solve(FilmModel::Short, &b, s);
    let settings = CycleSettings { steps_per_cycle: 36, ..CycleSettings::fixed_steps() };
    match run_cycle(&mech, &p, 3000.0, &mut film, &settings, b.clearance_m) {
        Err(CycleError::Corrector { .. }) | Err(CycleError::Film { .. }) => {}
        other => panic!("expected a corrector or film failure, got {other:?}"),
    }
}

fn finite_cycle(bearing: &Bearing, mech: &SliderCrank, p: &CylinderPressure, speed_rpm: f64, settings: CycleSettings) -> oilfilm::cycle::CycleResult {
    let grid = Grid::new(bearing, GridSpec { n_theta: 30, n_z: 9 }).unwrap();
    let opts = FilmOptions::default();
    let mut sor = make_backend(SolverKind::Sor, SolverParams::default()).unwrap();
    let mut film = |_deg: f64, s: &JournalState| sor.solve_batch(&[FilmProblem { slot: 0, bearing, grid: &grid, options: &opts, state: *s, p_inj_pa: &[] }]).pop().unwrap();
    run_cycle(mech, p, speed_rpm, &mut film, &settings, bearing.clearance_m).unwrap()
}

/// The engine (μ = 5 mPa·s, 3000 rpm) and the compressor (constant 2980 rpm) of the thesis,
/// each with its bearing, mechanism and cylinder pressure.
fn thesis_machines() -> [(&'static str, Bearing, SliderCrank, CylinderPressure, f64); 2] {
    let engine = Bearing { viscosity_pa_s: 0.005, ..engine_bearing() };
    let compressor = Bearing { radius_m: 0.008, width_m: 0.012, clearance_m: 15e-6, viscosity_pa_s: 0.005, orifices: vec![] };
    let mut mech_c = SliderCrank::thesis_compressor();
    mech_c.drive = oilfilm::mechanism::Drive::ConstantSpeed;
    [("engine", engine, SliderCrank::thesis_engine(), CylinderPressure::thesis_engine(3000.0), 3000.0), ("compressor", compressor, mech_c, CylinderPressure::thesis_compressor(), 2980.0)]
}

#[test]
fn thesis_heun_scheme_and_newton_scheme_agree_within_2pct_with_10x_fewer_solves() {
    use oilfilm::cycle::Scheme;
    let machines = thesis_machines();
    for (name, b, mech, p, rpm) in machines {
        // The fixed-point corrector needs Δt below the film's damping time 2m/c_film
        // (≈ 2.5 µs for the engine, 1.2 µs for the compressor) — and near it the fixed point contracts slowly: 48 000 steps per cycle.
        let heun = finite_cycle(&b, &mech, &p, rpm, CycleSettings { scheme: Scheme::Heun, steps_per_cycle: 48_000, ..Default::default() });
        let newton = finite_cycle(&b, &mech, &p, rpm, CycleSettings { scheme: Scheme::Newton, steps_per_cycle: 720, ..CycleSettings::fixed_steps() });
        let (hh, _) = heun.h_min();
        let (hn, _) = newton.h_min();
        let (ph, _) = heun.p_max();
        let (pn, _) = newton.p_max();
        let per_cycle = |r: &oilfilm::cycle::CycleResult| r.film_solves as f64 / r.cycles as f64;
        println!(
            "{name}: h_min heun {:.3} µm newton {:.3} µm ({:+.2} %), p_max heun {:.3} newton {:.3} MPa ({:+.2} %), solves/cycle heun {:.0} newton {:.0} (×{:.1})",
            hh * 1e6,
            hn * 1e6,
            100.0 * (hn / hh - 1.0),
            ph * 1e-6,
            pn * 1e-6,
            100.0 * (pn / ph - 1.0),
            per_cycle(&heun),
            per_cycle(&newton),
            per_cycle(&heun) / per_cycle(&newton)
        );
        assert!((hn / hh - 1.0).abs() < 0.02, "{name}: h_min {hn} vs {hh}");
        assert!((pn / ph - 1.0).abs() < 0.02, "{name}: p_max {pn} vs {ph}");
        assert!(per_cycle(&heun) >= 10.0 * per_cycle(&newton), "{name}: not 10x fewer solves");
    }
}

/// Issue #15: adaptive steps on the output grid of 720 steps against a 2880-step fixed
/// reference, finite film (30×9, as the Heun comparison above), engine and compressor:
/// lowest h_min, highest p_max, friction power within 0.5 %, with fewer than half the film
/// solves per cycle of 720 fixed steps and a timeseries on the 720-point grid.
#[test]
fn adaptive_steps_match_a_2880_step_reference_on_the_output_grid() {
    use oilfilm::cycle::{CycleResult, Jacobian, Steps};
    let machines = thesis_machines();
    for (name, b, mech, p, rpm) in machines {
        let reference = finite_cycle(&b, &mech, &p, rpm, CycleSettings { steps_per_cycle: 2880, ..CycleSettings::fixed_steps() });
        let fixed = finite_cycle(&b, &mech, &p, rpm, CycleSettings { steps_per_cycle: 720, ..CycleSettings::fixed_steps() });
        let adaptive = finite_cycle(&b, &mech, &p, rpm, CycleSettings { steps_per_cycle: 720, steps: Steps::Adaptive, jacobian: Jacobian::Broyden, ..Default::default() });
        assert_eq!(adaptive.samples.len(), 720);
        let dth = p.cycle_deg() / 720.0;
        assert!(adaptive.samples.iter().enumerate().all(|(i, s)| (s.crank_deg - (i + 1) as f64 * dth).abs() < 1e-9));
        let per_cycle = |r: &CycleResult| r.film_solves as f64 / r.cycles as f64;
        for (q, a, r) in
            [("h_min", adaptive.h_min().0, reference.h_min().0), ("p_max", adaptive.p_max().0, reference.p_max().0), ("friction", adaptive.friction_power_avg_w(), reference.friction_power_avg_w())]
        {
            println!("{name} {q}: adaptive {a:.6e}, reference {r:.6e} ({:+.3} %)", 100.0 * (a / r - 1.0));
            assert!((a / r - 1.0).abs() < 5e-3, "{name} {q}: {a} vs {r}");
        }
        println!("{name}: solves per cycle fixed {:.0}, adaptive {:.0}; cycles {} vs {}", per_cycle(&fixed), per_cycle(&adaptive), fixed.cycles, adaptive.cycles);
        assert!(per_cycle(&adaptive) < 0.5 * per_cycle(&fixed), "{name}");
        // The cycle from rest at 2× longer steps (the default) reaches the same orbit as at
        // the settings' own steps, for fewer solves: h_min and friction within 1e-4, three
        // times the Broyden end tolerance (0.3 × 1e-4 of the clearance) at which each step's
        // end point is left — the two runs take different steps, and the cubic Newton start
        // leaves each step after fewer updates (5e-8 with the quadratic start; 1.8–3.1e-5
        // with the cubic). p_max within 5e-4: the compressor's peak (ε ≈ 0.74) moves ≈ 7.5×
        // faster than ε, so that end tolerance alone allows 2.3e-4. Measured: 1.0e-8 with the
        // plain SOR, whose two runs took the same steps after the first cycle, and 2.9e-4
        // since its axial correction is the default on this plain film (session 14: the same
        // linear systems, other rounding, and the peak's steps placed elsewhere).
        let even = finite_cycle(&b, &mech, &p, rpm, CycleSettings { steps_per_cycle: 720, steps: Steps::Adaptive, jacobian: Jacobian::Broyden, first_cycle_step_factor: 1.0, ..Default::default() });
        let d = [(adaptive.h_min().0, even.h_min().0), (adaptive.p_max().0, even.p_max().0), (adaptive.friction_power_avg_w(), even.friction_power_avg_w())].map(|(a, e)| (a / e - 1.0).abs());
        println!("{name}: first cycle at 2× steps: {} solves against {}, results within {d:?}", adaptive.film_solves, even.film_solves);
        assert!(
            adaptive.film_solves < even.film_solves && adaptive.cycles == even.cycles && d[0] < 1e-4 && d[1] < 5e-4 && d[2] < 1e-4,
            "{name}: {} vs {} solves, {d:?}",
            adaptive.film_solves,
            even.film_solves
        );
    }
}

/// A film with a state of its own (like JFO's content): the short-bearing forces, and a
/// content that relaxes by 3 % per cycle towards its periodic value, counted in accepted
/// steps (`FilmForce::accept`), so trial solves and rejected steps must not advance it.
struct DrainingFilm<'a> {
    bearing: &'a Bearing,
    steps_per_cycle: usize,
    accepted: usize,
    /// Whether the content is reported (JFO) or not (the other models).
    report: bool,
}

impl oilfilm::cycle::FilmForce for DrainingFilm<'_> {
    fn solve(&mut self, _deg: f64, s: &JournalState) -> Result<FilmResult, FilmError> {
        let mut r = closed_form::solve(FilmModel::Short, self.bearing, s)?;
        let cycles = self.accepted as f64 / self.steps_per_cycle as f64;
        r.content_m3 = self.report.then(|| 1e-7 * (1.0 + 10.0 * 0.97f64.powf(cycles)));
        Ok(r)
    }
    fn accept(&mut self) {
        self.accepted += 1;
    }
}

/// Issue #16: the film content joins the orbit in the periodicity test. The orbit of this
/// film repeats to 1 % of the clearance, but its content still changes by 3 % of its excess
/// per cycle (2.4 % of the content in cycle 30): periodic on the orbit alone, not periodic
/// with the content. Every accepted step, and
/// only those, advances the content — at 1 accept per output step plus one for the start.
#[test]
fn film_content_must_repeat_for_a_periodic_cycle() {
    let b = engine_bearing();
    let mech = SliderCrank::thesis_engine();
    let p = CylinderPressure::thesis_engine(3000.0);
    // The short-bearing orbit at λ = 0.75 settles to 1 % of the clearance (as above).
    let settings = CycleSettings { steps_per_cycle: 1440, periodic_tol: 1e-2, ..CycleSettings::fixed_steps() };
    let mut orbit_only = DrainingFilm { bearing: &b, steps_per_cycle: 1440, accepted: 0, report: false };
    let r = run_cycle(&mech, &p, 3000.0, &mut orbit_only, &settings, b.clearance_m).unwrap();
    println!("orbit only: periodic after {} cycles, {} accepted steps", r.cycles, orbit_only.accepted);
    assert_eq!(orbit_only.accepted, 1 + 1440 * r.cycles, "one accept per step and one for the initial state");
    assert!(r.film_solves > orbit_only.accepted, "the Newton trials and probes are not accepted");
    let mut with_content = DrainingFilm { bearing: &b, steps_per_cycle: 1440, accepted: 0, report: true };
    match run_cycle(&mech, &p, 3000.0, &mut with_content, &settings, b.clearance_m) {
        Err(CycleError::NotPeriodic { cycles, change }) => {
            println!("with content: not periodic after {cycles} cycles, change {change:.3e}");
            assert!(change > 1e-2 && change < 0.1, "{change}");
        }
        other => panic!("a draining content must keep the cycle from being periodic: {other:?}"),
    }
}

/// `[film.solver_params] warm_start = "extrapolated"` (issue #15): the CPU SOR starts each
/// solve from the field extrapolated in the journal state through the slot's last three,
/// not from the last field. On the thesis engine's conventional cycle (3000 rpm, 60×15, the
/// defaults) it must take fewer sweeps to the same orbit — the fixed point is the same
/// linear system, so the cycle's figures agree to the corrector's resolution — and the key
/// parses from a study's `[film.solver_params]`.
#[test]
fn extrapolated_warm_start_takes_fewer_sweeps_to_the_same_orbit() {
    let [(_, b, mech, p, rpm), _] = thesis_machines();
    let grid = Grid::new(&b, GridSpec { n_theta: 60, n_z: 15 }).unwrap();
    let opts = FilmOptions::default();
    let run = |warm_start: WarmStart| {
        let mut sor = make_backend(SolverKind::Sor, SolverParams { warm_start, ..Default::default() }).unwrap();
        let mut sweeps = 0usize;
        let mut film = |_deg: f64, s: &JournalState| {
            let r = sor.solve_batch(&[FilmProblem { slot: 0, bearing: &b, grid: &grid, options: &opts, state: *s, p_inj_pa: &[] }]).pop().unwrap();
            if let Ok(f) = &r {
                sweeps += f.iterations;
            }
            r
        };
        let r = run_cycle(&mech, &p, rpm, &mut film, &CycleSettings::default(), b.clearance_m).unwrap();
        (r.h_min().0, r.p_max().0, r.friction_power_avg_w(), r.film_solves, sweeps)
    };
    let (prev, extr) = (run(WarmStart::Previous), run(WarmStart::Extrapolated));
    println!("previous: {prev:?}\nextrapolated: {extr:?}; sweeps per solve {:.1} → {:.1}", prev.4 as f64 / prev.3 as f64, extr.4 as f64 / extr.3 as f64);
    assert!((extr.4 as f64 / extr.3 as f64) < 0.97 * prev.4 as f64 / prev.3 as f64, "sweeps per solve {prev:?} → {extr:?}");
    for (what, a, e, tol) in [("h_min", prev.0, extr.0, 2e-4), ("p_max", prev.1, extr.1, 2e-3), ("friction", prev.2, extr.2, 1e-4)] {
        assert!(((e - a) / a).abs() < tol, "{what}: {a} → {e}");
    }
    #[derive(serde::Deserialize, Debug)]
    struct Key {
        warm_start: WarmStart,
    }
    assert_eq!(toml::from_str::<Key>("warm_start = \"extrapolated\"").unwrap().warm_start, WarmStart::Extrapolated);
    assert_eq!(toml::from_str::<Key>("warm_start = \"previous\"").unwrap().warm_start, WarmStart::Previous);
    let e = toml::from_str::<Key>("warm_start = \"linear\"").unwrap_err().to_string();
    assert!(e.contains("previous") && e.contains("extrapolated"), "{e}");
    assert_eq!(SolverParams::default().warm_start, WarmStart::Previous);
}

/// `[integration] start = "quasi_static"` (issue #15): the cycle starts at rest at the
/// film's static equilibrium under the first load, not near the centre. On the thesis
/// engine (3000 rpm, 36×9, the defaults) it reaches the same orbit in as many cycles: the
/// start moves only the transient (the reason `rest` stays the default).
#[test]
fn quasi_static_start_reaches_the_same_orbit_from_the_static_equilibrium() {
    use oilfilm::cycle::{FilmForce, Start};
    let [(_, b, mech, p, rpm), _] = thesis_machines();
    let grid = Grid::new(&b, GridSpec { n_theta: 36, n_z: 9 }).unwrap();
    let opts = FilmOptions::default();
    /// Records the state of the first accepted solve: the cycle's start.
    struct First<'a> {
        sor: Box<dyn FilmBackend>,
        b: &'a Bearing,
        grid: &'a Grid,
        opts: &'a FilmOptions,
        last: Option<JournalState>,
        start: Option<JournalState>,
    }
    impl FilmForce for First<'_> {
        fn solve(&mut self, _deg: f64, s: &JournalState) -> Result<FilmResult, FilmError> {
            self.last = Some(*s);
            self.sor.solve_batch(&[FilmProblem { slot: 0, bearing: self.b, grid: self.grid, options: self.opts, state: *s, p_inj_pa: &[] }]).pop().unwrap()
        }
        fn accept(&mut self) {
            self.start = self.start.or(self.last);
        }
    }
    let run = |start: Start| {
        let mut f = First { sor: make_backend(SolverKind::Sor, SolverParams::default()).unwrap(), b: &b, grid: &grid, opts: &opts, last: None, start: None };
        let r = run_cycle(&mech, &p, rpm, &mut f, &CycleSettings { start, steps_per_cycle: 720, ..Default::default() }, b.clearance_m).unwrap();
        (r, f.start.unwrap())
    };
    let ((rest, s0), (qs, s1)) = (run(Start::Rest), run(Start::QuasiStatic));
    let eps = |s: &JournalState| s.x_m.hypot(s.y_m) / b.clearance_m;
    println!(
        "rest: start ε {:.4}, {} cycles, {} solves; quasi-static: start ε {:.4} at {:.1}°, {} cycles, {} solves",
        eps(&s0),
        rest.cycles,
        rest.film_solves,
        eps(&s1),
        s1.y_m.atan2(s1.x_m).to_degrees(),
        qs.cycles,
        qs.film_solves
    );
    assert!((eps(&s0) - 1e-3).abs() < 1e-12 && s0.vx_m_s == 0.0);
    assert!(eps(&s1) > 0.05 && eps(&s1) < 0.95 && s1.vx_m_s == 0.0 && s1.vy_m_s == 0.0, "{s1:?}");
    assert_eq!(qs.cycles, rest.cycles);
    for (what, a, e) in [("h_min", rest.h_min().0, qs.h_min().0), ("p_max", rest.p_max().0, qs.p_max().0), ("friction", rest.friction_power_avg_w(), qs.friction_power_avg_w())] {
        assert!(((e - a) / a).abs() < 2e-3, "{what}: {a} → {e}");
    }
}

/// `[integration] periodic_test = "end_state"` (the default since session 15, issue #15)
/// ends a run one cycle earlier than `"cycles"` — when the cycle's end position repeats its
/// start closely enough that the next cycle would repeat it — and the orbit it reports must
/// be the one `"cycles"` would have compared next: both runs are the same trajectory up to
/// the end-state verdict, so the cycle after it, which `"cycles"` computes, must repeat the
/// reported orbit within `periodic_tol` at every output step. Thesis engine and compressor,
/// 30×9, 720 steps.
#[test]
fn end_state_periodicity_reports_the_orbit_the_next_cycle_repeats() {
    use oilfilm::cycle::PeriodicTest;
    for (name, b, mech, p, rpm) in thesis_machines() {
        let run = |periodic_test: PeriodicTest| finite_cycle(&b, &mech, &p, rpm, CycleSettings { steps_per_cycle: 720, periodic_test, ..Default::default() });
        let (es, cy) = (run(PeriodicTest::EndState), run(PeriodicTest::Cycles));
        let c = b.clearance_m;
        let change = es.samples.iter().zip(&cy.samples).map(|(a, z)| (a.x_m - z.x_m).hypot(a.y_m - z.y_m) / c).fold(0.0, f64::max);
        println!("{name}: end_state {} cycles, {} solves; cycles {} cycles, {} solves; next cycle's change {change:.2e} c", es.cycles, es.film_solves, cy.cycles, cy.film_solves);
        assert_eq!(es.cycles + 1, cy.cycles, "{name}: one cycle fewer");
        assert!(es.film_solves < cy.film_solves, "{name}");
        assert!(change < CycleSettings::default().periodic_tol, "{name}: the next cycle changes the orbit by {change:.2e} c");
        for (what, a, z) in [("h_min", es.h_min().0, cy.h_min().0), ("p_max", es.p_max().0, cy.p_max().0), ("friction", es.friction_power_avg_w(), cy.friction_power_avg_w())] {
            assert!(((a - z) / z).abs() < 5e-3, "{name} {what}: {a} against {z}");
        }
    }
}
