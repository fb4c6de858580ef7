//! Orifice flow control (issue #13): closed orifices, pockets, check valves, restrictors and
//! pocket continuity, on the LU and SOR backends (and the GPU when an adapter exists), with
//! the tolerances the issue states.
use oilfilm::backend::{CaseFilm, OwnBackend};
use oilfilm::supply::{Idle, Law, SupplyFilm, SupplyModel, capillary_for_ratio, film_conductance};
use oilfilm::{Bearing, CircumferentialBoundary, FilmOptions, FilmProblem, FilmResult, Grid, GridSpec, JournalState, Orifice, SolverKind, SolverParams, make_backend};

mod common;

const SPEC: GridSpec = GridSpec { n_theta: 90, n_z: 21 };

/// The bundled engine bearing with one pair of 3 mm orifices (āb = 0.2) at `angle_deg`.
fn engine(angle_deg: f64) -> Bearing {
    let mut b = Bearing { radius_m: 0.03, width_m: 0.045, clearance_m: 30e-6, viscosity_pa_s: 0.005, orifices: vec![] };
    for zr in [0.2, 0.8] {
        b.orifices.push(Orifice { angle_deg, z_m: zr * b.width_m, diameter_m: 3e-3, length_m: 25e-3, channel: 0 });
    }
    b
}

fn omega() -> f64 {
    3000.0 / 60.0 * 2.0 * std::f64::consts::PI
}

fn backend(kind: SolverKind) -> Option<OwnBackend> {
    // 1e-10 of the film’s flux scale: near f64's floor at the orifice nodes, whose terms
    // are 10³–10⁴× the film's (`Stencil::b_scale`).
    let params = SolverParams { tolerance: 1e-10, max_iterations: 200_000, ..Default::default() };
    match make_backend(kind, params) {
        Ok(b) => Some(OwnBackend(b)),
        Err(e) => {
            eprintln!("SKIP {kind:?}: {e}");
            None
        }
    }
}

fn kinds() -> Vec<SolverKind> {
    vec![SolverKind::Lu, SolverKind::Sor]
}

fn opts(periodic: bool) -> FilmOptions {
    FilmOptions { cavitation: oilfilm::Cavitation::Reynolds, boundary: if periodic { CircumferentialBoundary::Periodic } else { CircumferentialBoundary::MaxGap }, ..Default::default() }
}

fn model(n: usize, idle: Idle, check_valve: bool, law: Law) -> SupplyModel {
    SupplyModel { idle: vec![idle; n], check_valve, laws: vec![law; n] }
}

fn supplied(film: &mut dyn CaseFilm, b: &Bearing, g: &Grid, o: &FilmOptions, s: &JournalState, m: &SupplyModel, p: &[f64]) -> FilmResult {
    SupplyFilm::new(m.clone()).solve(film, 0, b, g, o, s, p).unwrap()
}

/// Flow tolerance of a backend: the issue's 1e-9 on LU (exact up to rounding); SOR stops at
/// 1e-10 of the film's flux scale, which leaves ≈ 1e-8 in a pocket's continuity.
fn tol_q(kind: SolverKind) -> f64 {
    if kind == SolverKind::Lu { 1e-9 } else { 1e-7 }
}

/// Force and friction tolerance for two solves of the same system on one backend with
/// different warm starts.
fn tol_f(kind: SolverKind) -> f64 {
    if kind == SolverKind::Lu { 1e-12 } else { 1e-9 }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn assert_same_film(a: &FilmResult, b: &FilmResult, tol: f64, what: &str) {
    let f = a.force_n().max(b.force_n());
    assert!((a.force_x_n - b.force_x_n).abs() <= tol * f && (a.force_y_n - b.force_y_n).abs() <= tol * f, "{what}: forces {:?} vs {:?}", (a.force_x_n, a.force_y_n), (b.force_x_n, b.force_y_n));
    assert!(rel(a.friction_power_w, b.friction_power_w) <= tol, "{what}: friction {} vs {}", a.friction_power_w, b.friction_power_w);
}

fn states() -> Vec<JournalState> {
    vec![JournalState::at_eccentricity(30e-6, 0.6, 0.3, omega()), JournalState { vx_m_s: 1e-3, vy_m_s: -5e-4, ..JournalState::at_eccentricity(30e-6, 0.85, 2.0, omega()) }]
}

#[test]
fn a_closed_orifice_equals_no_orifice_on_every_backend() {
    let b = engine(180.0);
    let g = Grid::new(&b, SPEC).unwrap();
    let plain = Bearing { orifices: vec![], ..b.clone() };
    let mut all = kinds();
    all.push(SolverKind::Gpu);
    for kind in all {
        let Some(mut film) = backend(kind) else { continue };
        // GPU: f32 on the device; the closed orifice still leaves exactly the plain system.
        let tol = if kind == SolverKind::Gpu { 1e-5 } else { tol_f(kind) };
        for periodic in [false, true] {
            for s in states() {
                let o = opts(periodic);
                let closed = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::Bare), &[0.0]);
                // The conventional film on the same (orifice-refined) grid, without orifices.
                let mut gp = g.clone();
                gp.orifice_id.iter_mut().for_each(|i| *i = u32::MAX);
                gp.orifice_weight_m2.iter_mut().for_each(|w| *w = 0.0);
                let conv = film.solve(&FilmProblem { slot: 1, bearing: &plain, grid: &gp, options: &o, state: s, p_inj_pa: &[] }).unwrap();
                assert_same_film(&closed, &conv, tol, &format!("{kind:?} periodic={periodic}"));
                assert!(closed.q_inj_m3_s.iter().all(|q| *q == 0.0));
            }
        }
    }
}

#[test]
fn a_pocket_has_no_net_flow_and_lu_equals_sor() {
    let b = engine(180.0);
    let g = Grid::new(&b, SPEC).unwrap();
    let mut res = vec![];
    for kind in kinds() {
        let mut film = backend(kind).unwrap();
        let s = states()[0];
        let o = opts(true);
        let open = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Drain, false, Law::Bare), &[5e6]);
        let q_open = open.q_inj_m3_s.iter().map(|q| q.abs()).fold(0.0, f64::max);
        let pocket = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Pocket, true, Law::Bare), &[0.0]);
        for q in &pocket.q_inj_m3_s {
            assert!(q.abs() <= tol_q(kind) * q_open, "{kind:?}: pocket flow {q} vs open {q_open}");
        }
        // The pocket sits at the film pressure over it: a loaded film carries it.
        assert!(pocket.p_inj_pa.iter().all(|p| *p > 0.0), "{:?}", pocket.p_inj_pa);
        res.push(pocket);
    }
    assert_same_film(&res[0], &res[1], 1e-6, "pocket LU vs SOR");
}

#[test]
fn check_valves_stop_backflow_and_change_nothing_without_it() {
    // Orifice under the loaded film (line of centres at 180°), supply below the film
    // pressure: without a valve it flows back; with one it shuts, and the orifice is a
    // blind hole full of oil behind it (the idle pocket: no flow, the film's pressure).
    let b = engine(180.0);
    let g = Grid::new(&b, SPEC).unwrap();
    let s = JournalState::at_eccentricity(30e-6, 0.8, std::f64::consts::PI, omega());
    let o = opts(true);
    let mut res = vec![];
    for kind in kinds() {
        let mut film = backend(kind).unwrap();
        let free = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, false, Law::Bare), &[0.2e6]);
        assert!(free.q_inj_m3_s.iter().all(|q| *q < 0.0), "expected backflow: {:?}", free.q_inj_m3_s);
        let valved = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::Bare), &[0.2e6]);
        // Q ≥ 0 up to the continuity error of the pocket it leaves (1e-9 of the backflow).
        let q_back = free.q_inj_m3_s.iter().fold(0.0, |a: f64, q| a.max(q.abs()));
        assert!(valved.q_inj_m3_s.iter().all(|q| *q >= -tol_q(kind) * q_back), "{:?}", valved.q_inj_m3_s);
        assert!(valved.orifice_open.iter().all(|o| !o) && free.orifice_open.iter().all(|o| *o));
        let pocket = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Pocket, true, Law::Bare), &[0.0]);
        // Both iterate a pocket pressure to the supply model’s tolerance: on LU to 1e-9; on
        // SOR the iteration stops at the solver's noise (a non-improving step below 1e-6 of
        // the pressure scale with continuity within 1e-6), 1.3e-9 apart in force here.
        let tol_pocket = if kind == SolverKind::Lu { 1e-9 } else { 1e-8 };
        assert_same_film(&valved, &pocket, tol_pocket, &format!("{kind:?}: shut valve = pocket"));
        assert!(valved.p_inj_pa.iter().all(|p| *p > 0.2e6), "a shut valve's pocket sits above its supply: {:?}", valved.p_inj_pa);
        // Where no backflow occurs (orifice far from the load), the valve changes nothing.
        let s2 = JournalState::at_eccentricity(30e-6, 0.6, 0.0, omega());
        let a = supplied(&mut film, &b, &g, &o, &s2, &model(2, Idle::Closed, false, Law::Bare), &[5e6]);
        let v = supplied(&mut film, &b, &g, &o, &s2, &model(2, Idle::Closed, true, Law::Bare), &[5e6]);
        assert!(a.q_inj_m3_s.iter().all(|q| *q > 0.0));
        assert_same_film(&a, &v, tol_f(kind), &format!("{kind:?}: open valve = no valve"));
        res.push(valved);
    }
    assert_same_film(&res[0], &res[1], 1e-6, "valve LU vs SOR");
}

#[test]
fn capillary_limits_and_continuity() {
    let b = engine(225.0);
    let g = Grid::new(&b, SPEC).unwrap();
    let o = opts(true);
    let s = states()[0];
    let mut res = vec![];
    for kind in kinds() {
        let mut film = backend(kind).unwrap();
        let bare = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::Bare), &[5e6]);
        let closed = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::Bare), &[0.0]);
        // G_c → ∞ (1e6 × the hole's own conductance): no restrictor.
        let g_hole = b.orifices[0].conductance_m3_s_pa(b.viscosity_pa_s);
        let big = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::Linear { g: 1e6 * g_hole }), &[5e6]);
        assert_same_film(&big, &bare, 1e-6, &format!("{kind:?}: G_c → ∞"));
        for (q, qb) in big.q_inj_m3_s.iter().zip(&bare.q_inj_m3_s) {
            assert!(rel(*q, *qb) <= 1e-6, "{kind:?}: flow {q} vs {qb}");
        }
        // G_c → 0 (1e-12 × the hole's): no flow, as closed — but the hole is still there, a
        // blind pocket equalising the film pressure over its footprint, so the film is the
        // pocket's (it differs from ⊙ = 0 by 0.1–0.4 % in force here).
        let tiny = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::Linear { g: 1e-12 * g_hole }), &[5e6]);
        let pocket = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Pocket, true, Law::Bare), &[0.0]);
        assert_same_film(&tiny, &pocket, 1e-6, &format!("{kind:?}: G_c → 0"));
        assert!(tiny.q_inj_m3_s.iter().all(|q| q.abs() <= 1e-6 * bare.q_inj_m3_s[0].abs()), "{:?}", tiny.q_inj_m3_s);
        assert!(closed.q_inj_m3_s.iter().all(|q| *q == 0.0));
        // A real capillary (d 0.25 mm, l 25 mm): Q_capillary = Q_film.
        let gc = std::f64::consts::PI * 0.25e-3f64.powi(4) / (128.0 * b.viscosity_pa_s * 25e-3);
        let cap = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::Linear { g: gc }), &[5e6]);
        for (i, q) in cap.q_inj_m3_s.iter().enumerate() {
            let q_c = gc * (5e6 - cap.p_inj_pa[i]);
            assert!((q_c - q).abs() <= tol_q(kind) * q_c.abs(), "{kind:?}: Q_cap {q_c} vs Q_film {q}");
            assert!(cap.p_inj_pa[i] > 0.0 && cap.p_inj_pa[i] < 5e6);
        }
        // Sharp-edged orifice and constant-flow valve close their continuity too.
        let k = 0.61 * std::f64::consts::PI * 0.1e-3f64.powi(2) / 4.0 * (2.0f64 / 860.0).sqrt();
        let sq = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::SquareRoot { k }), &[5e6]);
        for (i, q) in sq.q_inj_m3_s.iter().enumerate() {
            let q_o = Law::SquareRoot { k }.flow(5e6, sq.p_inj_pa[i]).0;
            assert!((q_o - q).abs() <= tol_q(kind) * q_o.abs(), "{kind:?}: Q_orifice {q_o} vs Q_film {q}");
        }
        let cf = supplied(&mut film, &b, &g, &o, &s, &model(2, Idle::Closed, true, Law::ConstantFlow { q_set: 1e-6, g_open: g_hole }), &[5e6]);
        for q in &cf.q_inj_m3_s {
            assert!((q - 1e-6).abs() <= tol_q(kind) * 1e-6, "{kind:?}: constant flow {q}");
        }
        res.push(cap);
    }
    assert_same_film(&res[0], &res[1], 1e-6, "capillary LU vs SOR");
    for (a, b) in res[0].p_inj_pa.iter().zip(&res[1].p_inj_pa) {
        assert!(rel(*a, *b) <= 1e-6, "pocket LU {a} vs SOR {b}");
    }
}

#[test]
fn a_capillary_fed_pocket_follows_the_design_pressure_ratio() {
    // Centred, non-rotating journal, one capillary-fed pocket.
    let mut b = engine(90.0);
    b.orifices.truncate(1);
    let g = Grid::new(&b, SPEC).unwrap();
    let o = opts(true);
    let s = JournalState::default();
    for kind in kinds() {
        let mut film = backend(kind).unwrap();
        // G_film measured with the pocket held at a fixed pressure.
        let g_film = film_conductance(&mut film, 0, &b, &g).unwrap()[0];
        for beta in [0.3, 0.5, 0.7] {
            let gc = capillary_for_ratio(g_film, beta);
            let r = supplied(&mut film, &b, &g, &o, &s, &model(1, Idle::Closed, true, Law::Linear { g: gc }), &[4e6]);
            let ratio = r.p_inj_pa[0] / 4e6;
            let expect = 1.0 / (1.0 + g_film / gc);
            assert!((ratio - expect).abs() <= 0.01 * expect, "{kind:?}: β = {ratio} vs {expect}");
        }
    }
}

/// The power put into the film — journal friction plus the hydraulic power at the orifice
/// inlets, Σ Qᵢ pᵢ — is at least the viscous dissipation ∫ μU²/h + h³|∇p|²/(12μ) dA, which is
/// at least the Petroff floor μ(Ωr)²·2πrL/c (the mean of 1/h is ≥ 1/c). The journal's
/// friction alone is *not* bounded by Petroff once a pump feeds the film: pressure-driven
/// flow shears the journal too, and at 12 MPa it drives it (asserted below, so that a
/// reader knows it is physics and not a bug).
#[test]
fn full_films_stay_above_the_petroff_floor() {
    let mut below = 0;
    for angle in [90.0, 180.0, 270.0] {
        let b = engine(angle);
        let g = Grid::new(&b, SPEC).unwrap();
        let petroff = b.viscosity_pa_s * (omega() * b.radius_m).powi(2) * 2.0 * std::f64::consts::PI * b.radius_m * b.width_m / b.clearance_m;
        let mut film = backend(SolverKind::Lu).unwrap();
        for eps in [0.0, 0.3, 0.6, 0.9] {
            for p in [0.0, 5e6, 12e6] {
                let s = JournalState::at_eccentricity(30e-6, eps, 1.0, omega());
                let r = supplied(&mut film, &b, &g, &opts(true), &s, &model(2, Idle::Closed, true, Law::Bare), &[p]);
                let w_in = r.friction_power_w + r.injection_power_w();
                assert!(w_in >= petroff * (1.0 - 1e-9), "angle {angle} ε {eps} P {p}: {} W + {} W < Petroff {petroff} W", r.friction_power_w, r.injection_power_w());
                if p == 0.0 {
                    assert!(r.friction_power_w >= petroff * (1.0 - 1e-9), "angle {angle} ε {eps}: closed orifices, {} W < Petroff {petroff} W", r.friction_power_w);
                }
                below += usize::from(r.friction_power_w < petroff);
            }
        }
    }
    assert!(below > 0, "no fed film drove the journal below Petroff: update the doc comment");
}

fn study(restrictor: &str, supply: &str) -> String {
    format!(
        "[study]\nname = \"t\"\n[machine]\npreset = \"engine\"\nspeed_rpm = 3000\n[bearing]\nradius_m = 0.03\nwidth_m = 0.045\nclearance_m = 30e-6\nviscosity_pa_s = 0.005\n[hybrid]\nland_ratio = 0.2\norifice_diameter_m = 3e-3\norifice_length_m = 25e-3\nlayouts = [{{ name = \"a\", angles_deg = [180] }}]\nrules = [{{ kind = \"constant\", p_mpa = 5 }}]\n{restrictor}\n{supply}\n"
    )
}

#[test]
fn bad_supply_input_names_field_value_and_range() {
    let cases = [
        (study("restrictor = { kind = \"capillary\" }", ""), "hybrid.restrictor.diameter_m", "(missing)"),
        (study("restrictor = { kind = \"capillary\", diameter_m = 2.5e-4 }", ""), "hybrid.restrictor.length_m", "(missing)"),
        (study("restrictor = { kind = \"orifice\" }", ""), "hybrid.restrictor.diameter_m", "(missing)"),
        (study("restrictor = { kind = \"constant_flow\" }", ""), "hybrid.restrictor.flow_lpm", "(missing)"),
        (study("restrictor = { kind = \"capillary\", diameter_m = -1e-4, length_m = 0.02 }", ""), "hybrid.restrictor.diameter_m", "-0.0001"),
        (study("restrictor = { kind = \"capillary\", diameter_m = 2e-4, length_m = 0 }", ""), "hybrid.restrictor.length_m", "0"),
        (study("restrictor = { kind = \"orifice\", diameter_m = 1e-4, discharge_coefficient = 1.2 }", ""), "hybrid.restrictor.discharge_coefficient", "1.2"),
        (study("restrictor = { kind = \"orifice\", diameter_m = 1e-4, discharge_coefficient = 0 }", ""), "hybrid.restrictor.discharge_coefficient", "0"),
        (study("restrictor = { kind = \"capillary\", length_m = 0.02, design_pressure_ratio = 1.0 }", ""), "hybrid.restrictor.design_pressure_ratio", "1"),
        (study("restrictor = { kind = \"capillary\", length_m = 0.02, design_pressure_ratio = 0 }", ""), "hybrid.restrictor.design_pressure_ratio", "0"),
        (study("", "[hybrid.supply]\npump_efficiency = 1.5"), "hybrid.supply.pump_efficiency", "1.5"),
        (study("", "[hybrid.supply]\npump_efficiency = 0"), "hybrid.supply.pump_efficiency", "0"),
    ];
    for (text, field, value) in cases {
        let e = oilfilm::study::Study::from_str_named(&text, "t.toml").unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(value) && !e.contains('\n'), "{field}: {e}");
        assert!(e.contains('<') || e.contains('>') || e.contains("needs"), "no allowed range in: {e}");
    }
    // And good input parses, with the hybrid film defaults.
    let s =
        oilfilm::study::Study::from_str_named(&study("restrictor = { kind = \"capillary\", length_m = 0.02, design_pressure_ratio = 0.5 }", "[hybrid.supply]\nkind = \"variable\""), "t.toml").unwrap();
    let o = s.film_options();
    assert_eq!((o.cavitation, o.boundary), (oilfilm::Cavitation::Reynolds, CircumferentialBoundary::Periodic));
}

/// Regression (the `ice_restrictors` sweep, R1 6/5 MPa, β = 0.1–0.2, first step): over a
/// half-Sommerfeld (Gumbel) film the orifice flow was taken from the clipped field, so at a
/// pocket near ambient Q(P) had a kink (its slope jumping from the film's conductance to the
/// hole's) and the pocket iteration overshot back and forth across it until it gave up.
/// The flow is now the solved system's own (`film::integrate`): affine in the pocket
/// pressure, and a capillary-fed row at every angle round the loaded bearing closes its
/// continuity to the usual tolerance (LU and SOR; two eccentric states; β = 0.1, 0.2, 0.5).
#[test]
fn capillary_pockets_converge_across_the_half_sommerfeld_kink() {
    let o = FilmOptions { cavitation: oilfilm::Cavitation::Gumbel, boundary: CircumferentialBoundary::Periodic, ..Default::default() };
    for kind in kinds() {
        let mut film = backend(kind).unwrap();
        for angle in (0..360).step_by(30) {
            let b = engine(angle as f64);
            let g = Grid::new(&b, SPEC).unwrap();
            let mut lu = backend(SolverKind::Lu).unwrap();
            let g_film = film_conductance(&mut lu, 0, &b, &g).unwrap();
            for beta in [0.1, 0.2, 0.5] {
                let gc = capillary_for_ratio(g_film[0], beta);
                for s in states() {
                    let r = SupplyFilm::new(model(2, Idle::Closed, true, Law::Linear { g: gc })).solve(&mut film, 0, &b, &g, &o, &s, &[5e6]);
                    let r = r.unwrap_or_else(|e| panic!("{kind:?} angle {angle} β {beta}: {e}"));
                    for (i, q) in r.q_inj_m3_s.iter().enumerate() {
                        let q_c = (gc * (5e6 - r.p_inj_pa[i])).max(0.0);
                        // SOR: a few pockets here stop on its noise at ≈ 1e-5 of their flow
                        // (bracket pinned to 1e-9 of the pressure, continuity no longer falling).
                        let tol = if kind == SolverKind::Lu { tol_q(kind) } else { 3e-5 };
                        assert!((q_c - q).abs() <= tol * q_c.max(gc * 5e6), "{kind:?} angle {angle} β {beta}: pocket {} Pa, Q_cap {q_c} vs Q_film {q}", r.p_inj_pa[i]);
                    }
                }
            }
        }
    }
}

/// Regression (issue #13's open item: `ice_design_space` with a β = 0.3 capillary, two rows
/// = four coupled pockets, 40×9 grid, 72 steps, R1 6/3 MPa, land ratio 0.3): every one of
/// its 28 two-row candidates failed the pocket iteration ("no convergence", continuity
/// errors 4e-3–3e-2 at θc = 10–40°). Each pocket kept its own bracket of its root, which
/// stops being one as soon as the other pockets move, and the iteration bisected onto stale
/// bounds. The step is now globalised by a line search on the continuity error of all the
/// pockets together; these four (of the 28) run to their periodic orbit.
#[test]
fn two_row_capillary_designs_run_their_cycle() {
    let text = common::engine_head("two_row_capillaries", "3000")
        + r#"model = "finite"
cavitation = "gumbel"
grid = "40x9"
solver = "sor"
[integration]
scheme = "newton"
steps_per_cycle = 72
[hybrid]
land_ratio = 0.3
orifice_diameter_m = 3e-3
orifice_length_m = 25e-3
include_conventional = false
restrictor = { kind = "capillary", length_m = 25e-3, design_pressure_ratio = 0.3 }
[sweep]
sampler = "factorial"
zip = [["orifice_angle_1_deg", "orifice_angle_2_deg"]]
[sweep.parameters]
orifice_angle_1_deg = { values = [150, 180, 210, 225] }
orifice_angle_2_deg = { values = [180, 225, 270, 270] }
rule = { values = ["R1"] }
p_high_mpa = { values = [6] }
p_low_mpa = { values = [3] }
"#;
    let out = common::run_study(&text, "two-row-capillaries");
    let s = common::read(&out.join("summary.parquet"));
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
    let status = s.column("status").unwrap().str().unwrap().clone();
    let errors = s.column("error").unwrap().str().unwrap().clone();
    assert_eq!(s.height(), 4, "{s}");
    for i in 0..4 {
        assert_eq!(status.get(i), Some("ok"), "candidate {i}: {:?}", errors.get(i));
    }
    // The pockets carry flow: a capillary-fed row passes less than a bare hole would, and
    // continuity holds in every step (a failed pocket iteration fails the candidate).
    let q: Vec<f64> = s.column("supply_flow_lpm").unwrap().f64().unwrap().into_no_null_iter().collect();
    assert!(q.iter().all(|&v| v > 0.0 && v.is_finite()), "{q:?}");
}

/// An exact film (LU) whose orifice flows carry noise like an f32 GPU's: each solve adds a
/// pseudo-random error of up to `noise`·Gᵢ·P_ref to Qᵢ (P_ref: the larger of p_max and the
/// orifice's pressure), a fresh draw per solve, and the handle reports that noise as its
/// measured `flow_noise_rel` when `report` is set.
struct NoisyFlows {
    film: OwnBackend,
    noise: f64,
    report: bool,
    seed: u64,
}

impl CaseFilm for NoisyFlows {
    fn solve(&mut self, problem: &FilmProblem<'_>) -> Result<FilmResult, oilfilm::FilmError> {
        let mut r = self.film.solve(problem)?;
        for i in 0..r.q_inj_m3_s.len() {
            self.seed = self.seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = 2.0 * ((self.seed >> 11) as f64 / (1u64 << 53) as f64) - 1.0;
            r.q_inj_m3_s[i] += u * self.noise * r.orifice_conductance_m3_s_pa[i] * r.p_max_pa.max(r.p_inj_pa[i].abs());
        }
        Ok(r)
    }
    fn pressure_field(&mut self, slot: usize) -> Option<Vec<f64>> {
        self.film.pressure_field(slot)
    }
    fn flow_noise_rel(&mut self, _: &FilmProblem<'_>) -> f64 {
        if self.report { self.noise } else { 0.0 }
    }
}

/// Regression (issue #14): design-shard candidate `180 R1 8/4 MPa 3000 rpm` lost on the f32
/// GPU at 4° crank — both check valves shut, the pockets at ≈ 40 MPa over a 4 MPa supply,
/// and f32 orifice flows 3e-7 of G·P_ref (measured) off the exact ones. The pocket
/// iteration's 1e-3·P_ref difference step for K moved the flows by about their noise, and
/// it ended at a continuity error 5e-3 against its 1e-4 cap. Here an exact film carries
/// that noise: told the noise, the iteration measures K over a resolved step and accepts
/// continuity within 8× the noise where it stalls; the pocket pressures land within what
/// that noise allows of the noise-free ones.
#[test]
fn shut_valve_pockets_close_on_flows_with_f32_noise() {
    let b = engine(180.0);
    let g = Grid::new(&b, GridSpec { n_theta: 40, n_z: 9 }).unwrap();
    let o = FilmOptions::default();
    let s = JournalState { x_m: -3.4466288026803558e-6, y_m: -1.6608175857608056e-6, vx_m_s: -0.1126141923596699, vy_m_s: -0.04165662285388315, omega_rad_s: omega() };
    let m = model(2, Idle::Closed, true, Law::Bare);
    let p = [4e6];
    let exact = supplied(&mut backend(SolverKind::Lu).unwrap(), &b, &g, &o, &s, &m, &p);
    assert!(exact.p_inj_pa.iter().all(|x| *x > 10e6), "the regression's state: both valves shut, pockets {:?}", exact.p_inj_pa);
    let noise = 3e-7;
    let run = |report: bool| {
        let mut film = NoisyFlows { film: backend(SolverKind::Lu).unwrap(), noise, report, seed: 1 };
        SupplyFilm::new(m.clone()).solve(&mut film, 0, &b, &g, &o, &s, &p)
    };
    // Not told the noise, the iteration fails as the GPU candidate did.
    let blind = run(false);
    assert!(matches!(blind, Err(oilfilm::FilmError::NoConvergence { .. })), "{blind:?}");
    let r = run(true).expect("told the noise, the pocket iteration closes");
    // The exact film at the accepted pockets: continuity within the noise acceptance plus
    // the noise of the accepted solve (9× the noise), pockets within 1 % (measured 0.53 %).
    let mut per = b.clone();
    for (i, o) in per.orifices.iter_mut().enumerate() {
        o.channel = i;
    }
    let check = backend(SolverKind::Lu).unwrap().solve(&FilmProblem { slot: 0, bearing: &per, grid: &g, options: &o, state: s, p_inj_pa: &r.p_inj_pa }).unwrap();
    for i in 0..2 {
        let allowed = 9.0 * noise * check.orifice_conductance_m3_s_pa[i] * check.p_max_pa.max(r.p_inj_pa[i]);
        eprintln!("pocket {i}: {:.4} MPa (exact {:.4}), exact flow there {:.2e} m³/s (allowed {allowed:.2e})", r.p_inj_pa[i] * 1e-6, exact.p_inj_pa[i] * 1e-6, check.q_inj_m3_s[i]);
        assert!(check.q_inj_m3_s[i].abs() <= allowed, "pocket {i}: flow {:e} > {allowed:e}", check.q_inj_m3_s[i]);
        assert!(rel(r.p_inj_pa[i], exact.p_inj_pa[i]) < 1e-2, "pocket {i}: {} vs {}", r.p_inj_pa[i], exact.p_inj_pa[i]);
    }
}

/// `SupplyFilm::with_shut_tolerance` (the run layer's choice on SOR and the GPU): a blind
/// pocket on an SOR film at its default 1e-8 residual closes within the film's flow noise,
/// in no more film solves than at the exact-film tolerance, and at the pocket pressure the
/// LU reference finds to 1e-5 of the film's p_max (session 13: 9 against 17 film solves at
/// ε 0.6, the pocket within 0.6 Pa of LU's 8 519 Pa on a 3.6 MPa film).
#[test]
fn shut_pockets_on_an_iterative_film_close_at_its_noise() {
    let b = engine(180.0);
    let g = Grid::new(&b, SPEC).unwrap();
    let o = opts(true);
    let pocket = model(2, Idle::Pocket, true, Law::Bare);
    let mut lu = backend(SolverKind::Lu).unwrap();
    let sor = || OwnBackend(make_backend(SolverKind::Sor, SolverParams::default()).unwrap());
    for s in states() {
        let reference = supplied(&mut lu, &b, &g, &o, &s, &pocket, &[0.0]);
        let q_open = supplied(&mut lu, &b, &g, &o, &s, &model(2, Idle::Drain, false, Law::Bare), &[5e6]).q_inj_m3_s.iter().map(|q| q.abs()).fold(0.0, f64::max);
        let run = |loose: bool| {
            let mut f = SupplyFilm::new(pocket.clone());
            if loose {
                f = f.with_shut_tolerance(SolverParams::default().tolerance);
            }
            let r = f.solve(&mut sor(), 0, &b, &g, &o, &s, &[0.0]).unwrap();
            (r, f.solves)
        };
        let ((strict, n_strict), (loose, n_loose)) = (run(false), run(true));
        println!(
            "state {:?}: film p_max {:.0} Pa; pocket pressures LU {:?}, SOR strict {:?} ({n_strict} solves), SOR at its noise {:?} ({n_loose} solves)",
            (s.x_m, s.y_m),
            reference.p_max_pa,
            reference.p_inj_pa,
            strict.p_inj_pa,
            loose.p_inj_pa
        );
        assert!(n_loose <= n_strict, "{n_loose} film solves at the film's noise against {n_strict}");
        for (r, name) in [(&strict, "strict"), (&loose, "at its noise")] {
            for (p, p_lu) in r.p_inj_pa.iter().zip(&reference.p_inj_pa) {
                assert!((p - p_lu).abs() < 1e-5 * reference.p_max_pa, "SOR {name}: pocket {p} Pa against LU {p_lu} Pa (film p_max {} Pa)", reference.p_max_pa);
            }
            for q in &r.q_inj_m3_s {
                assert!(q.abs() <= 1e-5 * q_open, "SOR {name}: pocket flow {q} against an open hole's {q_open}");
            }
        }
    }
}
