//! The thesis's engine findings on controllable lubrication that oilfilm reproduces
//! (§6.2.2, Fig. 6.21–6.23), asserted on a subset of `studies/ice_hybrid_rules.toml` with
//! its own machine, bearing, grid and scheme; and the coupled injector's step-size
//! independence inside the cycle (§6.2.3). The findings we do *not* reproduce are listed
//! with both numbers in the README ("Controllable lubrication").
use polars::prelude::*;

mod common;

/// Runs `oilfilm run` on `text`; returns (summary, timeseries).
fn run(text: &str, tag: &str) -> (DataFrame, DataFrame) {
    let out = common::run_study(text, &format!("findings-{tag}"));
    let tables = (common::read(&out.join("summary.parquet")), common::read(&out.join("timeseries.parquet")));
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
    tables
}

fn col(df: &DataFrame, c: &str) -> Vec<f64> {
    df.column(c).unwrap().f64().unwrap().into_no_null_iter().collect()
}

fn labels(df: &DataFrame) -> Vec<String> {
    let l = df.column("label").unwrap().str().unwrap().clone();
    (0..l.len()).map(|i| l.get(i).unwrap_or_default().to_string()).collect()
}

/// Machine, bearing, film and integration exactly as the bundled engine study.
fn engine_study() -> String {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/ice_hybrid_rules.toml")).unwrap();
    let head = text.split("[hybrid]").next().unwrap().to_string();
    assert!(head.contains("grid = \"90x21\"") && head.contains("steps_per_cycle = 720"), "bundled study changed: update this test");
    head
}

fn row(layout: &str, angle_deg: f64, rule: &str) -> String {
    format!("  {{ name = \"{layout}\", rows = [ {{ angle_deg = {angle_deg}, rule = {rule} }} ] }},\n")
}

/// Fig. 6.21–6.23: R3 raises p_max above the conventional bearing; layout e with R1 and R2
/// lowers the lowest film thickness below conventional; a higher P_high gives lower
/// friction; injection lowers friction below the conventional bearing.
#[test]
fn engine_r3_raises_pmax_e_lowers_hmin_and_higher_p_high_lowers_friction() {
    let mut text = engine_study();
    text.push_str("[hybrid]\nland_ratio = 0.2\norifice_diameter_m = 3e-3\norifice_length_m = 25e-3\ninclude_conventional = true\ncases = [\n");
    text += &row("a", 180.0, r#"{ kind = "preset", name = "R3", p_high_mpa = 10 }"#);
    text += &row("e", 270.0, r#"{ kind = "preset", name = "R1", p_high_mpa = 10, p_low_mpa = 5 }"#);
    text += &row("e", 270.0, r#"{ kind = "preset", name = "R2", p_high_mpa = 10 }"#);
    text += &row("a", 180.0, r#"{ kind = "preset", name = "R1", p_high_mpa = 6, p_low_mpa = 5 }"#);
    text += &row("a", 180.0, r#"{ kind = "preset", name = "R1", p_high_mpa = 12, p_low_mpa = 5 }"#);
    text.push_str("]\n[output]\ntimeseries = true\n");
    let (s, _) = run(&text, "engine");
    let l = labels(&s);
    assert_eq!(l.len(), 6, "{l:?}");
    assert!(l[0].starts_with("conventional") && l[1].starts_with("a R3") && l[2].starts_with("e R1") && l[3].starts_with("e R2"), "{l:?}");
    let status = s.column("status").unwrap().str().unwrap().clone();
    assert!((0..6).all(|i| status.get(i) == Some("ok")), "{s}");
    let (h, p, w) = (col(&s, "h_min_um"), col(&s, "p_max_mpa"), col(&s, "friction_power_w"));
    println!("{l:?}\nh_min {h:?}\np_max {p:?}\nfriction {w:?}");
    // Margins: the full study gives p_max 18.7 vs 15.4 MPa, h_min 5.84 and 5.30 vs 6.64 µm,
    // friction 152.9 vs 161.4 vs 171.7 W; each assertion keeps a margin of several percent.
    assert!(p[1] > 1.05 * p[0], "a-R3 p_max {} not above conventional {}", p[1], p[0]);
    assert!(h[2] < 0.95 * h[0], "e-R1 h_min {} not below conventional {}", h[2], h[0]);
    assert!(h[3] < 0.95 * h[0], "e-R2 h_min {} not below conventional {}", h[3], h[0]);
    assert!(w[5] < 0.99 * w[4], "friction with P_high 12 MPa ({}) not below 6 MPa ({})", w[5], w[4]);
    assert!(w[4] < 0.97 * w[0], "a-R1 friction {} not below conventional {}", w[4], w[0]);
    // Thesis: friction power 172 W for the conventional bearing (Eq. 3.14–3.15).
    assert!((w[0] / 172.0 - 1.0).abs() < 0.02, "conventional friction {} W vs thesis 172 W", w[0]);
}

/// Coupled piezo injector (§6.2.3): the staggered injector–film coupling converges with
/// the step: halving the crank-angle step shrinks the change of the injection-pressure
/// trace and of the lowest film thickness, and the two finest runs agree closely.
#[test]
fn coupled_injector_results_converge_with_the_step() {
    let text = |steps: usize| {
        common::engine_head("inj_steps", "3000")
            + &format!(
                r#"grid = "40x9"
[integration]
scheme = "newton"
steps_per_cycle = {steps}
periodic_tol = 0.01
[hybrid]
land_ratio = 0.2
orifice_diameter_m = 3e-3
orifice_length_m = 25e-3
include_conventional = false
layouts = [ {{ name = "a", angles_deg = [180] }} ]
rules = [ {{ kind = "preset", name = "R1", p_high_mpa = 10, p_low_mpa = 5 }} ]
injector = {{ model = "piezo" }}
"#
            )
    };
    // (lowest h_min, P_inj trace of the final cycle at every 10°)
    let mut runs = vec![];
    for steps in [360usize, 720, 1440] {
        let (s, t) = run(&text(steps), &format!("inj{steps}"));
        assert_eq!(s.column("status").unwrap().str().unwrap().get(0), Some("ok"), "{s}");
        let deg = col(&t, "crank_deg");
        let p = col(&t, "p_inj_mpa_0");
        // Every run has a step end at each multiple of 10°.
        let mut trace: Vec<(f64, f64)> = deg.iter().zip(&p).filter(|(d, _)| (*d / 10.0 - (*d / 10.0).round()).abs() < 1e-9).map(|(d, p)| (*d, *p)).collect();
        trace.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_eq!(trace.len(), 72, "{steps} steps");
        // Adaptive steps (the default) fill the needle trace between step ends too.
        let lift = t.column("needle_lift_um_0").unwrap();
        assert_eq!(lift.null_count(), 0, "{steps} steps: needle lift missing at some output steps");
        assert!(lift.f64().unwrap().into_no_null_iter().all(|x| x.is_finite() && x >= 0.0), "{steps} steps: needle lift");
        runs.push((col(&s, "h_min_um")[0], trace));
    }
    let diff = |a: &Vec<(f64, f64)>, b: &Vec<(f64, f64)>| -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| {
                assert!((x.0 - y.0).abs() < 1e-9, "sample angles differ: {} vs {}", x.0, y.0);
                (x.1 - y.1).abs()
            })
            .fold(0.0, f64::max)
    };
    let d1 = diff(&runs[0].1, &runs[1].1);
    let d2 = diff(&runs[1].1, &runs[2].1);
    let (h0, h1, h2) = (runs[0].0, runs[1].0, runs[2].0);
    println!("P_inj max change 360→720 {d1:.4} MPa, 720→1440 {d2:.4} MPa; h_min {h0:.4} {h1:.4} {h2:.4} µm");
    assert!(d2 < d1, "P_inj trace does not converge with the step: {d1} then {d2} MPa");
    // Regression: with the bare orifice conductance handed to the injector, P_inj changed by
    // 0.18 then 0.63 MPa and h_min by 0.03 then 0.09 µm — diverging with refinement.
    assert!(d2 < 0.02, "P_inj still changes by {d2} MPa between 720 and 1440 steps");
    assert!((h2 - h1).abs() < 0.01 * h1, "h_min {h0} {h1} {h2}");
    // The coupled injector tracks the rule (Fig. 6.34): ≈ P_high inside R1's window, ≈ P_low
    // elsewhere away from the high-flow part of the cycle.
    let at = |deg: f64| runs[2].1.iter().find(|x| (x.0 - deg).abs() < 1e-9).unwrap().1;
    assert!((at(360.0) - 10.0).abs() < 0.2 && (at(400.0) - 10.0).abs() < 0.2, "P_inj in the window {} {}", at(360.0), at(400.0));
    assert!((at(240.0) - 5.0).abs() < 0.1 && (at(560.0) - 5.0).abs() < 0.1, "P_inj outside {} {}", at(240.0), at(560.0));
}

/// Issue #15, "no spurious failures": the design space a new user tried — layout a, R1
/// 10/5 MPa, clearance 20–40 µm × viscosity 4–6 mPa·s (6 × 6 levels plus their conventional
/// baselines), 40×9 grid, 360 steps. 15 of its 72 cases failed with "corrector did not
/// converge" at R1's pressure steps (θc ≈ 320–336°, 420°), the last change 2e-9 to 4e-7 m:
/// the corrector tolerance sat below the film's noise. At the defaults every case converges:
/// a step that starts at a pressure step is backward Euler (`CycleSettings::jump_min_pa`),
/// which damps the stiff film mode the trapezoidal rule rang on; the test runs fixed steps
/// as the user had them and the adaptive default, both without `step_splits`.
#[test]
fn new_user_design_space_has_no_spurious_corrector_failures() {
    for steps in ["fixed", "adaptive"] {
        new_user_design_space(steps);
    }
}

fn new_user_design_space(steps: &str) {
    let text = common::engine_head("newuser_space", "3000")
        + r#"model = "finite"
cavitation = "gumbel"
grid = "40x9"
solver = "sor"
[integration]
scheme = "newton"
steps_per_cycle = 360
steps = "STEPS"
[hybrid]
land_ratio = 0.2
orifice_diameter_m = 3e-3
orifice_length_m = 25e-3
include_conventional = true
layouts = [ { name = "a", angles_deg = [180] } ]
rules = [ { kind = "preset", name = "R1", p_high_mpa = 10, p_low_mpa = 5 } ]
[sweep]
sampler = "factorial"
[sweep.parameters]
clearance_m = { min = 20e-6, max = 40e-6, step = 4e-6 }
viscosity_pa_s = { min = 0.004, max = 0.006, step = 0.0004 }
"#;
    let text = text.replace("STEPS", steps);
    let (s, _) = run(&text, &format!("newuser-{steps}"));
    assert_eq!(s.height(), 72);
    let status = s.column("status").unwrap().str().unwrap().clone();
    let err = s.column("error").unwrap().str().unwrap().clone();
    let failed: Vec<String> = (0..s.height()).filter(|&i| status.get(i) != Some("ok")).map(|i| err.get(i).unwrap_or_default().to_string()).collect();
    assert!(failed.is_empty(), "{steps} steps: {} of 72 failed: {failed:?}", failed.len());
}

/// Issue #15, accuracy of the defaults (`steps = "adaptive"`, `jacobian = "broyden"`), of
/// Broyden at fixed steps and of the former default (fixed steps, fresh Jacobian) on the
/// bundled 720-step output grid against a 2880-step fixed-step reference (fresh Jacobian), 40×9
/// grid: lowest h_min, highest p_max, friction power and injection flow within 0.5 % for
/// the engine (conventional, a-R1, a-R3, a-R4), the compressor (conventional, Table 6.2
/// a) and the engine with the coupled piezo injector (a-R1, f-R1), with fewer film solves
/// per cycle.
#[test]
fn broyden_jacobian_matches_a_2880_step_reference_with_fewer_solves() {
    // The engine on a 40×9 SOR film with the study's orifices; `hybrid` is the rest of `[hybrid]`.
    let engine_40x9 = |name: &str, steps: usize, integ: &str, hybrid: &str| {
        common::engine_head(name, "3000")
            + &format!(
                r#"model = "finite"
grid = "40x9"
solver = "sor"
[integration]
steps_per_cycle = {steps}
{integ}
[hybrid]
land_ratio = 0.2
orifice_diameter_m = 3e-3
orifice_length_m = 25e-3
"#
            )
            + hybrid
    };
    let engine_cases = "include_conventional = true\ncases = [\n".to_string()
        + &row("a", 180.0, r#"{ kind = "preset", name = "R1", p_high_mpa = 10, p_low_mpa = 5 }"#)
        + &row("a", 180.0, r#"{ kind = "preset", name = "R3", p_high_mpa = 10 }"#)
        + &row("a", 180.0, r#"{ kind = "preset", name = "R4", p_high_mpa = 10 }"#)
        + "]\n";
    let engine = |steps: usize, integ: &str| engine_40x9("acc_engine", steps, integ, &engine_cases);
    let compressor = |steps: usize, integ: &str| {
        format!(
            r#"[study]
name = "acc_comp"
[machine]
preset = "compressor"
speed_rpm = 2980
[bearing]
radius_m = 0.008
width_m = 0.012
clearance_m = 15e-6
viscosity_pa_s = 0.005
[film]
model = "finite"
grid = "40x9"
solver = "sor"
[integration]
steps_per_cycle = {steps}
{integ}
[hybrid]
land_ratio = 0.2
orifice_diameter_m = 1.5e-3
orifice_length_m = 20e-3
include_conventional = true
cases = [ {{ name = "a", table_6_2 = "a" }} ]
"#
        )
    };
    // The coupled piezo injector (layouts a and f, R1 10/5 MPa): its state is rewound for
    // rejected steps (issue #15).
    let injector_cases = r#"include_conventional = false
layouts = [ { name = "a", angles_deg = [180] }, { name = "f", angles_deg = [180, 225] } ]
rules = [ { kind = "preset", name = "R1", p_high_mpa = 10, p_low_mpa = 5 } ]
injector = { model = "piezo" }
"#;
    let injector = |steps: usize, integ: &str| engine_40x9("acc_injector", steps, integ, injector_cases);
    // The former default: fixed steps and a fresh Jacobian.
    // (And the periodicity test before session 15: the reference's orbit is then the one a
    // further cycle repeats.)
    let former = "jacobian = \"fresh\"\nsteps = \"fixed\"\nperiodic_test = \"cycles\"";
    let mut injector_runs = None;
    for (name, study) in [("engine", &engine as &dyn Fn(usize, &str) -> String), ("compressor", &compressor), ("injector", &injector)] {
        let (reference, _) = run(&study(2880, former), &format!("{name}-ref"));
        let (fresh, _) = run(&study(720, former), &format!("{name}-fresh"));
        let (broyden, _) = run(&study(720, "jacobian = \"broyden\"\nsteps = \"fixed\""), &format!("{name}-broyden"));
        let (adaptive, _) = run(&study(720, "jacobian = \"broyden\"\nsteps = \"adaptive\""), &format!("{name}-adaptive"));
        for (label, df) in [("reference", &reference), ("fresh", &fresh), ("broyden", &broyden), ("adaptive", &adaptive)] {
            let status = df.column("status").unwrap().str().unwrap().clone();
            let errors = df.column("error").unwrap().str().unwrap().clone();
            assert!((0..df.height()).all(|i| status.get(i) == Some("ok")), "{name} {label}: {:?}", (0..df.height()).map(|i| errors.get(i).unwrap_or_default().to_string()).collect::<Vec<_>>());
            if label == "reference" {
                continue;
            }
            for c in ["h_min_um", "p_max_mpa", "friction_power_w", "injection_flow_lpm"] {
                for (i, (r, b)) in col(&reference, c).iter().zip(col(df, c)).enumerate() {
                    println!("{name} {i} {c}: reference {r:.4}, {label} {b:.4} ({:+.3} %)", 100.0 * (b / r - 1.0));
                    // Adaptive p_max is held to 0.5 % by its p_max control (`p_max_tol_rel`):
                    // without it the compressor's peak fell between two step ends (−0.83 %).
                    // Injection flow: a-R3 was +0.61 % and a-R4 +0.96 % at 720 fixed steps
                    // before the cycle means took the rules' jumps at their right limits and
                    // a step at a switch became backward Euler (issue #15).
                    if r.abs() > 0.0 {
                        assert!((b / r - 1.0).abs() < 5e-3, "{name} candidate {i} {c}: {label} {b} vs reference {r}");
                    } else {
                        assert_eq!(b, 0.0, "{name} candidate {i} {c}: {label}");
                    }
                }
            }
        }
        let per_cycle = |df: &DataFrame| -> f64 {
            let s = df.column("film_solves").unwrap().cast(&DataType::Float64).unwrap();
            let c = df.column("cycles").unwrap().cast(&DataType::Float64).unwrap();
            s.f64().unwrap().into_no_null_iter().zip(c.f64().unwrap().into_no_null_iter()).map(|(s, c)| s / c).sum()
        };
        let (pf, pb, pa) = (per_cycle(&fresh), per_cycle(&broyden), per_cycle(&adaptive));
        println!("{name}: film solves per cycle, summed over candidates: fresh {pf:.0}, broyden {pb:.0} (×{:.2}), adaptive {pa:.0} (×{:.2})", pf / pb, pf / pa);
        assert!(pb < 0.8 * pf, "{name}: broyden {pb} vs fresh {pf} solves per cycle");
        assert!(pa < 0.5 * pf, "{name}: adaptive {pa} vs fresh {pf} solves per cycle");
        if name == "injector" {
            injector_runs = Some((reference, pa));
        }
    }
    // `[hybrid] injector_conductance_refresh_deg = 5` at the defaults: b kept over 5° buckets
    // holds the same 0.5 % against the reference, in as many cycles, with fewer solves.
    let (reference, pa) = injector_runs.expect("the injector ran");
    let kept = engine_40x9("acc_injector", 720, "", &format!("{injector_cases}injector_conductance_refresh_deg = 5\n"));
    let (kept, _) = run(&kept, "injector-kept-b");
    for c in ["h_min_um", "p_max_mpa", "friction_power_w", "injection_flow_lpm"] {
        for (i, (r, b)) in col(&reference, c).iter().zip(col(&kept, c)).enumerate() {
            println!("injector {i} {c}: reference {r:.4}, b kept over 5° {b:.4} ({:+.3} %)", 100.0 * (b / r - 1.0));
            assert!((b / r - 1.0).abs() < 5e-3, "injector candidate {i} {c}: b kept {b} vs reference {r}");
        }
    }
    let pk = {
        let s = kept.column("film_solves").unwrap().cast(&DataType::Float64).unwrap();
        let c = kept.column("cycles").unwrap().cast(&DataType::Float64).unwrap();
        s.f64().unwrap().into_no_null_iter().zip(c.f64().unwrap().into_no_null_iter()).map(|(s, c)| s / c).sum::<f64>()
    };
    println!("injector: film solves per cycle with b kept over 5°: {pk:.0} against {pa:.0}");
    assert!(pk < 0.95 * pa, "b kept over 5°: {pk} vs {pa} solves per cycle");
}

/// The bundled engine study's g R4 8 MPa candidate on `head` (the study's text before
/// `[hybrid]`), which must fail as a subharmonic whose error starts with `"orbit has period
/// {period}"`, found within 10 cycles, and whose error's numbers (cycles, consecutive
/// change, change between cycles a period apart) show consecutive cycles failing the
/// periodicity test (1e-3 c by default) by a wide margin and cycles a period apart passing
/// it by a wide margin: a subharmonic, not a slow approach.
fn g_r4_8mpa_subharmonic(mut head: String, period: &str) {
    head.push_str("[hybrid]\nland_ratio = 0.2\norifice_diameter_m = 3e-3\norifice_length_m = 25e-3\ninclude_conventional = false\n");
    head.push_str("layouts = [ { name = \"g\", angles_deg = [225, 270] } ]\nrule_grid = { presets = [\"R4\"], p_high_mpa = [8], p_low_mpa = 5 }\n");
    let (s, _) = run(&head, &format!("period-{period}"));
    assert_eq!(s.height(), 1);
    assert_eq!(s.column("status").unwrap().str().unwrap().get(0), Some("failed"), "{s}");
    let err = s.column("error").unwrap().str().unwrap().get(0).unwrap_or_default().to_string();
    // "orbit has period two cycles after N cycles: consecutive cycles differ by A of the
    // clearance, every second cycle repeats within B" (three: "cycles three apart repeat")
    let nums: Vec<f64> = err.split(|c: char| c.is_whitespace() || c == ',' || c == ':').filter_map(|w| w.parse().ok()).collect();
    assert!(err.starts_with(&format!("orbit has period {period}")) && nums.len() == 3, "{err}");
    assert!(nums[0] <= 10.0, "period {period} found only after {} cycles: {err}", nums[0]);
    assert!(nums[1] > 2e-3 && nums[2] < 1e-4, "{err}");
}

/// Regression (session 14): the same g R4 8 MPa candidate with the SOR's axial-mode
/// correction forced on (`axial_correction = true`; a noise-level change of its film
/// solves) settles on a period-three orbit instead: its cycle changes ran 1.490·10⁻²,
/// 1.498·10⁻², 5.106·10⁻³ of c over and over to the 30-cycle cap (16 s; the period-two
/// test does not see it, and the settling test leaves changes this close to 10 ×
/// `periodic_tol` alone). The run now ends once three consecutive cycles repeat the ones
/// three before, with that finding as its error.
#[test]
fn g_r4_8mpa_period_three_orbit_ends_the_run_early() {
    let head = engine_study().replace("solver = \"sor\"", "solver = \"sor\"\n[film.solver_params]\naxial_correction = true");
    assert!(head.contains("axial_correction = true"), "bundled study changed: update this test");
    g_r4_8mpa_subharmonic(head, "three");
}

/// Regression (issue #15): the bundled engine study's g R4 8 MPa candidate settles on a
/// period-two orbit — its cycles alternate between two paths along the R4 window's edge,
/// 5·10⁻³ c apart, each repeating every second cycle to 10⁻⁵ c. It ran all 30 cycles to
/// "orbit not periodic" (103 s of the study's 454 core-seconds); the run now ends as soon as
/// two consecutive cycles repeat the ones two before, with that finding as its error.
#[test]
fn g_r4_8mpa_period_two_orbit_ends_the_run_early() {
    g_r4_8mpa_subharmonic(engine_study(), "two");
}
