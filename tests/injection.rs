//! Injection rules (thesis Fig. 6.20, Table 6.2) and injector dynamics (Eq. 4.5–4.34).

use oilfilm::injection::*;
use oilfilm::injector::*;
use proptest::prelude::*;

const MPA: f64 = 1e6;
const RPM: f64 = 3000.0;

fn omega() -> f64 {
    RPM * std::f64::consts::PI / 30.0
}

fn at(rule: &InjectionRule, crank: f64) -> f64 {
    rule.pressure_pa(&RuleInput::crank(crank, 720.0)) / MPA
}

fn at_att(rule: &InjectionRule, att: f64) -> f64 {
    rule.pressure_pa(&RuleInput { crank_deg: 0.0, cycle_deg: 720.0, attitude_deg: att, time_s: 0.0 }) / MPA
}

// --------------------------------------------------------------------------------------
// Rules
// --------------------------------------------------------------------------------------

#[test]
fn r1_values() {
    let r = InjectionRule::r1(10.0, 5.0);
    r.validate_for_cycle(720.0).unwrap();
    for (c, p) in [(0.0, 5.0), (319.9, 5.0), (320.0, 10.0), (360.0, 10.0), (420.0, 10.0), (420.1, 5.0), (719.0, 5.0), (720.0 + 360.0, 10.0), (-360.0, 10.0)] {
        assert_eq!(at(&r, c), p, "R1 at {c}");
    }
    assert!(r.is_high(&RuleInput::crank(400.0, 720.0)));
    assert!(!r.is_high(&RuleInput::crank(100.0, 720.0)));
}

#[test]
fn r2_r3_values() {
    let r2 = InjectionRule::r2(12.0);
    for (c, p) in [(269.0, 0.0), (270.0, 12.0), (400.0, 12.0), (540.0, 12.0), (541.0, 0.0), (0.0, 0.0)] {
        assert_eq!(at(&r2, c), p, "R2 at {c}");
    }
    let r3 = InjectionRule::r3(8.0);
    for (c, p) in [(539.0, 0.0), (540.0, 8.0), (700.0, 8.0), (720.0, 8.0), (0.0, 8.0), (0.5, 0.0), (100.0, 0.0)] {
        assert_eq!(at(&r3, c), p, "R3 at {c}");
    }
}

#[test]
fn r4_attitude_values() {
    let r4 = InjectionRule::r4(8.0);
    for (a, p) in [(179.0, 0.0), (180.0, 8.0), (225.0, 8.0), (270.0, 8.0), (271.0, 0.0), (0.0, 0.0), (225.0 + 360.0, 8.0), (-135.0, 8.0)] {
        assert_eq!(at_att(&r4, a), p, "R4 at φ={a}");
    }
    // Crank angle does not matter.
    let inp = RuleInput { crank_deg: 360.0, cycle_deg: 720.0, attitude_deg: 200.0, time_s: 0.0 };
    assert_eq!(r4.pressure_pa(&inp), 8.0 * MPA);
    // Optional low level.
    let r4l = InjectionRule::Preset { name: PresetName::R4, p_high_mpa: Some(8.0), p_low_mpa: Some(2.0) };
    assert_eq!(at_att(&r4l, 90.0), 2.0);
}

#[test]
fn compressor_table_6_2() {
    let c = |r: &InjectionRule, t: f64| r.pressure_pa(&RuleInput::crank(t, 360.0)) / MPA;
    let hrc = InjectionRule::hrc(3.0, 1.8);
    hrc.validate_for_cycle(360.0).unwrap();
    for (t, p) in [(139.0, 1.8), (140.0, 3.0), (190.0, 3.0), (191.0, 1.8), (0.0, 1.8)] {
        assert_eq!(c(&hrc, t), p);
    }
    let expect = [
        ('a', vec![(180.0, 2.0, 2.0)]),
        ('b', vec![(180.0, 3.0, 1.8)]),
        ('c', vec![(165.0, 3.0, 1.8)]),
        ('d', vec![(150.0, 2.8, 1.0), (180.0, 2.8, 1.0)]),
        ('e', vec![(180.0, 1.2, 1.2), (225.0, 2.8, 1.2)]),
    ];
    for (case, rows) in expect {
        let got = table_6_2(case).unwrap();
        assert_eq!(got.len(), rows.len());
        for (g, (th, hi, lo)) in got.iter().zip(rows) {
            assert_eq!(g.theta_o_deg, th);
            g.rule.validate_for_cycle(360.0).unwrap();
            assert_eq!(c(&g.rule, 160.0), hi, "case {case} inside");
            assert_eq!(c(&g.rule, 300.0), lo, "case {case} outside");
        }
    }
    assert!(table_6_2('z').is_none());
}

#[test]
fn crank_window_wrap_and_multi() {
    let r = InjectionRule::CrankWindow { p_high_mpa: 4.0, p_low_mpa: 1.0, windows_deg: vec![[690.0, 30.0], [100.0, 110.0]] };
    r.validate().unwrap();
    for (c, p) in [(689.9, 1.0), (690.0, 4.0), (719.9, 4.0), (0.0, 4.0), (30.0, 4.0), (30.1, 1.0), (105.0, 4.0), (111.0, 1.0), (720.0 + 10.0, 4.0)] {
        assert_eq!(at(&r, c), p, "at {c}");
    }
    // 360° cycle: the same wrap logic over 360.
    let r = InjectionRule::CrankWindow { p_high_mpa: 4.0, p_low_mpa: 0.0, windows_deg: vec![[350.0, 10.0]] };
    r.validate_for_cycle(360.0).unwrap();
    assert_eq!(r.pressure_pa(&RuleInput::crank(355.0, 360.0)), 4.0 * MPA);
    assert_eq!(r.pressure_pa(&RuleInput::crank(365.0, 360.0)), 4.0 * MPA);
    assert_eq!(r.pressure_pa(&RuleInput::crank(180.0, 360.0)), 0.0);
    // Attitude window wrapping through 0.
    let a = InjectionRule::AttitudeWindow { p_high_mpa: 5.0, p_low_mpa: 0.0, window_deg: [315.0, 45.0] };
    assert_eq!(at_att(&a, 0.0), 5.0);
    assert_eq!(at_att(&a, 90.0), 0.0);
}

#[test]
fn table_rule_periodic() {
    let r = InjectionRule::Table { crank_deg: vec![0.0, 360.0, 540.0], p_mpa: vec![2.0, 10.0, 4.0] };
    r.validate_for_cycle(720.0).unwrap();
    assert!((at(&r, 180.0) - 6.0).abs() < 1e-12);
    assert!((at(&r, 450.0) - 7.0).abs() < 1e-12);
    assert!((at(&r, 630.0) - 3.0).abs() < 1e-12); // wrap 540 → 720 (=0)
    assert!((at(&r, 630.0 + 720.0) - 3.0).abs() < 1e-12);
    assert!(r.is_high(&RuleInput::crank(360.0, 720.0)));
    assert_eq!(r.label(), "table");
}

#[test]
fn none_and_constant() {
    assert_eq!(at(&InjectionRule::None, 123.0), 0.0);
    let d = InjectionRule::None.injector_drive(&RuleInput::crank(0.0, 720.0));
    assert!(!d.open);
    assert_eq!(at(&InjectionRule::Constant { p_mpa: 2.0 }, 500.0), 2.0);
    assert_eq!(InjectionRule::Constant { p_mpa: 2.0 }.label(), "constant");
}

#[test]
fn injector_drive_follows_rule() {
    let r2 = InjectionRule::r2(10.0);
    let d_in = r2.injector_drive(&RuleInput::crank(300.0, 720.0));
    let d_out = r2.injector_drive(&RuleInput::crank(100.0, 720.0));
    assert!(d_in.open && d_in.p_supply_pa == 10.0 * MPA);
    assert!(!d_out.open && d_out.p_supply_pa == 10.0 * MPA, "rail kept at P_high while closed");
    let r1 = InjectionRule::r1(10.0, 5.0);
    let d = r1.injector_drive(&RuleInput::crank(100.0, 720.0));
    assert!(d.open && d.p_supply_pa == 5.0 * MPA);
}

#[test]
fn serde_forms() {
    #[derive(serde::Deserialize)]
    struct Doc {
        rule: Vec<InjectionRule>,
    }
    let doc: Doc = toml::from_str(
        r#"
        rule = [
          { kind = "preset", name = "R1", p_high_mpa = 10, p_low_mpa = 5 },
          { kind = "preset", name = "R4", p_high_mpa = 8 },
          { kind = "preset", name = "HRC-b" },
          { kind = "none" },
          { kind = "constant", p_mpa = 2.0 },
          { kind = "crank_window", p_high_mpa = 3, p_low_mpa = 1.8, windows_deg = [[140, 190]] },
          { kind = "attitude_window", p_high_mpa = 8, window_deg = [180, 270] },
          { kind = "table", crank_deg = [0, 360], p_mpa = [1, 2] },
        ]"#,
    )
    .unwrap();
    assert_eq!(doc.rule[0], InjectionRule::r1(10.0, 5.0));
    assert_eq!(doc.rule[1], InjectionRule::r4(8.0));
    let labels: Vec<_> = doc.rule.iter().map(|r| r.label()).collect();
    assert_eq!(labels, ["R1", "R4", "HRC-b", "none", "constant", "crank_window", "attitude_window", "table"]);
    for r in &doc.rule {
        r.validate().unwrap();
        let s = serde_json::to_string(r).unwrap();
        let back: InjectionRule = serde_json::from_str(&s).unwrap();
        assert_eq!(&back, r);
    }
    // Unknown fields and wrong unit names are rejected.
    assert!(toml::from_str::<InjectionRule>("kind = \"constant\"\np_pa = 2e6").is_err());
    assert!(toml::from_str::<InjectionRule>("kind = \"preset\"\nname = \"R1\"\np_high_pa = 1e7").is_err());
    assert!(toml::from_str::<InjectionRule>("kind = \"preset\"\nname = \"R9\"").is_err());
}

#[test]
fn validation_errors() {
    let e = InjectionRule::r1(5.0, 10.0).validate().unwrap_err();
    assert!(matches!(e, RuleError::HighNotAboveLow { high: 5.0, low: 10.0 }), "{e}");
    let e = InjectionRule::r2(-1.0).validate().unwrap_err();
    assert!(matches!(e, RuleError::BadPressure { field: "p_high_mpa", .. }), "{e}");
    let e = InjectionRule::Constant { p_mpa: f64::NAN }.validate().unwrap_err();
    assert!(e.to_string().contains("p_mpa"), "{e}");
    let e = InjectionRule::Preset { name: PresetName::R1, p_high_mpa: Some(10.0), p_low_mpa: None }.validate().unwrap_err();
    assert_eq!(e, RuleError::MissingPressure { name: "R1", field: "p_low_mpa" });
    // R1's window 320–420 does not fit a 360° cycle.
    let e = InjectionRule::r1(10.0, 5.0).validate_for_cycle(360.0).unwrap_err();
    assert!(matches!(e, RuleError::AngleOutOfRange { value: 420.0, max: 360.0, .. }), "{e}");
    assert!(matches!(InjectionRule::r1(10.0, 5.0).validate_for_cycle(500.0), Err(RuleError::BadCycle { .. })));
    let w = InjectionRule::CrankWindow { p_high_mpa: 2.0, p_low_mpa: 0.0, windows_deg: vec![] };
    assert!(matches!(w.validate(), Err(RuleError::Empty { field: "windows_deg" })));
    let w = InjectionRule::CrankWindow { p_high_mpa: 2.0, p_low_mpa: 0.0, windows_deg: vec![[10.0, 800.0]] };
    assert!(matches!(w.validate(), Err(RuleError::AngleOutOfRange { value: 800.0, .. })));
    let a = InjectionRule::AttitudeWindow { p_high_mpa: 2.0, p_low_mpa: 0.0, window_deg: [10.0, 400.0] };
    assert!(matches!(a.validate(), Err(RuleError::AngleOutOfRange { max: 360.0, .. })));
    let t = InjectionRule::Table { crank_deg: vec![0.0, 200.0, 100.0], p_mpa: vec![1.0, 2.0, 3.0] };
    let e = t.validate().unwrap_err();
    assert!(matches!(e, RuleError::TableNotSorted { index: 2, .. }), "{e}");
    assert!(e.to_string().contains("crank_deg[2] = 100"));
    let t = InjectionRule::Table { crank_deg: vec![0.0, 100.0], p_mpa: vec![1.0] };
    assert!(matches!(t.validate(), Err(RuleError::TableLength { angles: 2, pressures: 1 })));
    let t = InjectionRule::Table { crank_deg: vec![0.0, 360.0], p_mpa: vec![1.0, 1.0] };
    assert!(matches!(t.validate_for_cycle(360.0), Err(RuleError::TableSpan { .. })));
}

// --------------------------------------------------------------------------------------
// Injectors
// --------------------------------------------------------------------------------------

/// Test load: bearing-orifice conductance chosen so that the open injector sits mid-way
/// between P_s and P_jb (a 3 mm × 25 mm orifice alone would be ~4e-9 with μ = 0.02 Pa·s;
/// the film solver's effective G includes the film resistance and is much smaller).
const G: f64 = 1.5e-11;
const P_JB: f64 = 1.0e6;

/// Run `cycles` engine cycles of a rule at 3000 rpm with outer step `dt_deg`, sampling the
/// drive at the step midpoint (so window edges on the step grid switch at the same time
/// for every `dt`). Returns P_inj at every whole degree.
fn run_rule(inj: &mut dyn Injector, rule: &InjectionRule, dt_deg: f64, cycles: usize) -> Vec<(f64, InjectorOutput)> {
    let w = omega();
    let n_per_deg = (1.0 / dt_deg).round() as usize;
    let dt = dt_deg.to_radians() / w;
    let mut out = Vec::new();
    for k in 0..720 * cycles * n_per_deg {
        let crank = k as f64 * dt_deg;
        let d = rule.injector_drive(&RuleInput::crank(crank + 0.5 * dt_deg, 720.0));
        let inp = InjectorInput::from_drive(k as f64 * dt, d, crank, w);
        let o = inj.step_linear(dt, &inp, G, P_JB).unwrap();
        if (k + 1) % n_per_deg == 0 {
            out.push((crank + dt_deg, o));
        }
    }
    out
}

fn max_rel_diff(a: &[(f64, InjectorOutput)], b: &[(f64, InjectorOutput)]) -> f64 {
    let scale = a.iter().map(|x| x.1.p_inj_pa.abs()).fold(0.0, f64::max);
    a.iter().zip(b).map(|(x, y)| (x.1.p_inj_pa - y.1.p_inj_pa).abs()).fold(0.0, f64::max) / scale
}

#[test]
fn piezo_full_step_size_independent() {
    for rule in [InjectionRule::r2(10.0), InjectionRule::r1(10.0, 5.0)] {
        let mut a = PiezoInjector::new(PiezoParams::default(), 10.0 * MPA).unwrap();
        let mut b = PiezoInjector::new(PiezoParams::default(), 10.0 * MPA).unwrap();
        let ta = run_rule(&mut a, &rule, 1.0, 2);
        let tb = run_rule(&mut b, &rule, 0.25, 2);
        let e = max_rel_diff(&ta, &tb);
        let steps: u32 = ta.iter().map(|x| x.1.substeps).sum();
        println!("piezo full {}: max |ΔP_inj| (dt = 1° vs 0.25°) = {:.3e} of max P_inj; {} substeps/2 cycles", rule.label(), e, steps);
        assert!(e < 0.01, "{e}");
        for (_, o) in ta.iter().chain(&tb) {
            assert!(o.p_inj_pa.is_finite() && o.needle_lift_m.is_finite() && o.piezo_disp_m.is_finite());
        }
        // The injection events are synchronised with the rule (Fig. 6.34).
        if rule.label() == "R2" {
            let lift = |c: f64| ta.iter().find(|x| x.0 == c + 720.0).unwrap().1.needle_lift_m;
            assert!(lift(200.0) < 1e-6, "closed before the window");
            assert!(lift(400.0) > 0.29e-3, "at the stop inside the window");
            assert!(lift(700.0) < 1e-6, "closed after the window");
        }
    }
}

#[test]
fn piezo_simple_step_size_independent() {
    let rule = InjectionRule::r2(10.0);
    let mut a = PiezoSimpleInjector::new(PiezoSimpleParams::default()).unwrap();
    let mut b = PiezoSimpleInjector::new(PiezoSimpleParams::default()).unwrap();
    let e = max_rel_diff(&run_rule(&mut a, &rule, 1.0, 1), &run_rule(&mut b, &rule, 0.25, 1));
    println!("piezo simple R2: max |ΔP_inj| (dt = 1° vs 0.25°) = {e:.3e} of max P_inj");
    assert!(e < 0.01, "{e}");
}

/// Steady flow balance of the orifice chain P_s → needle seat (√ law) → G → P_jb:
/// `C_d·A·√(2/ρ)·√(P_s − P) = G·(P − P_jb)`, a quadratic in `s = √(P_s − P)`.
fn hand_steady(ps: f64, k: f64, g: f64, pjb: f64) -> f64 {
    let s = (-k + (k * k + 4.0 * g * g * (ps - pjb)).sqrt()) / (2.0 * g);
    ps - s * s
}

#[test]
fn steady_state_matches_hand_calculation() {
    let ps = 10.0 * MPA;
    let pp = PiezoParams::default();
    let k = pp.cd * pp.seat_area_max_m2() * (2.0 / pp.rho_kg_m3).sqrt();
    let expect = hand_steady(ps, k, G, P_JB);
    // Full model: needle at its lift stop after 20 ms open.
    let mut full = PiezoInjector::new(pp.clone(), ps).unwrap();
    let mut o = InjectorOutput::default();
    for i in 0..200 {
        o = full.step_linear(1e-4, &InjectorInput::new(i as f64 * 1e-4, true, ps), G, P_JB).unwrap();
    }
    assert!((o.needle_lift_m - pp.x_nv_max_m).abs() < 1e-12);
    let rel = (o.p_inj_pa - expect).abs() / expect;
    println!("steady P_inj: hand {:.4} MPa, full {:.4} MPa (rel {:.1e})", expect / MPA, o.p_inj_pa / MPA, rel);
    assert!(rel < 1e-3, "{rel}");
    assert!((o.q_inj_m3_s - G * (expect - P_JB)).abs() / o.q_inj_m3_s < 2e-3);
    // Simplified model, same A_max.
    let mut s = PiezoSimpleInjector::new(PiezoSimpleParams::default()).unwrap();
    for i in 0..20 {
        o = s.step_linear(1e-3, &InjectorInput::new(i as f64 * 1e-3, true, ps), G, P_JB).unwrap();
    }
    let rel = (o.p_inj_pa - expect).abs() / expect;
    println!("steady P_inj: simplified {:.4} MPa (rel {:.1e})", o.p_inj_pa / MPA, rel);
    assert!(rel < 1e-4, "{rel}");
}

/// 10 %→90 % rise time [s] of P_inj after opening at t = 0 (fine outer steps).
fn rise_time(inj: &mut dyn Injector, ps: f64, dt: f64, t_end: f64) -> (f64, f64) {
    let n = (t_end / dt).round() as usize;
    let mut tr = Vec::with_capacity(n);
    let p0 = inj.p_inj_pa();
    for i in 0..n {
        let o = inj.step_linear(dt, &InjectorInput::new(i as f64 * dt, true, ps), G, P_JB).unwrap();
        tr.push(((i + 1) as f64 * dt, o.p_inj_pa));
    }
    let pf = tr.last().unwrap().1;
    let peak = tr.iter().map(|x| x.1).fold(0.0, f64::max);
    let cross = |f: f64| tr.iter().find(|x| x.1 >= p0 + f * (pf - p0)).unwrap().0;
    (cross(0.9) - cross(0.1), (peak - pf) / (pf - p0))
}

#[test]
fn simplified_tracks_rule_with_short_transient() {
    let ps = 10.0 * MPA;
    // Start at the line pressure where the closed injector sits (P_jb).
    let par = PiezoSimpleParams { p_inj_init_pa: P_JB, ..Default::default() };
    let (tr_s, os_s) = rise_time(&mut PiezoSimpleInjector::new(par).unwrap(), ps, 1e-7, 2e-4);
    let deg = |t: f64| t * omega().to_degrees();
    println!("rise time 10-90 %: simplified {:.2} µs ({:.3}° crank at 3000 rpm), overshoot {:.1e}", tr_s * 1e6, deg(tr_s), os_s);
    let par = PiezoParams { p_inj_init_pa: P_JB, ..Default::default() };
    let (tr_f, os_f) = rise_time(&mut PiezoInjector::new(par, ps).unwrap(), ps, 1e-6, 5e-3);
    println!("rise time 10-90 %: full {:.3} ms ({:.1}° crank at 3000 rpm), overshoot {:.1e}", tr_f * 1e3, deg(tr_f), os_f);
    assert!(deg(tr_s) < 0.1 && os_s < 1e-3);
    assert!(deg(tr_f) < 20.0 && os_f < 0.05);

    // Tracking over a cycle: inside R2 the simplified P_inj is the steady value; outside it
    // relaxes to P_jb (no backflow source, needle shut).
    let mut s = PiezoSimpleInjector::new(PiezoSimpleParams::default()).unwrap();
    let tr = run_rule(&mut s, &InjectionRule::r2(10.0), 1.0, 1);
    let sp = PiezoSimpleParams::default();
    let expect = hand_steady(ps, sp.c_star(), G, P_JB);
    for (c, o) in &tr {
        if (*c >= 272.0) && (*c <= 540.0) {
            assert!((o.p_inj_pa - expect).abs() / expect < 1e-3, "at {c}: {}", o.p_inj_pa);
        } else if *c >= 545.0 {
            assert!((o.p_inj_pa - P_JB).abs() < 0.01 * MPA, "at {c}: {}", o.p_inj_pa);
        }
    }
}

#[test]
fn nothing_nan_at_zero_pressure_difference() {
    let ps = 5.0 * MPA;
    // ΔP = 0 across every orifice: needle open, P_inj = P_s = P_jb, no outflow.
    let mut s = PiezoSimpleInjector::new(PiezoSimpleParams { p_inj_init_pa: ps, ..Default::default() }).unwrap();
    for i in 0..10 {
        let o = s.step(1e-4, &InjectorInput::new(i as f64 * 1e-4, true, ps), &|_| 0.0).unwrap();
        assert!(o.p_inj_pa.is_finite());
        assert!((o.p_inj_pa - ps).abs() < 1.0);
    }
    let mut f = PiezoInjector::new(PiezoParams { p_inj_init_pa: ps, ..Default::default() }, ps).unwrap();
    for i in 0..50 {
        let o = f.step_linear(1e-4, &InjectorInput::new(i as f64 * 1e-4, i % 20 < 10, ps), G, ps).unwrap();
        assert!(f.state().iter().all(|v| v.is_finite()), "{:?}", f.state());
        assert!(o.p_inj_pa.is_finite() && o.q_inj_m3_s.is_finite());
    }
    // Zero supply, zero everything.
    let mut f = PiezoInjector::new(PiezoParams::default(), 0.0).unwrap();
    let o = f.step_linear(1e-3, &InjectorInput::new(0.0, true, 0.0), 0.0, 0.0).unwrap();
    assert!(o.p_inj_pa.is_finite() && o.p_inj_pa.abs() < 1e3, "{}", o.p_inj_pa);
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let mut s = PiezoSimpleInjector::new(PiezoSimpleParams::default()).unwrap();
    let inp = InjectorInput::new(0.0, true, 1e6);
    assert!(matches!(s.step_linear(0.0, &inp, G, 0.0), Err(InjectorError::BadInput { field: "dt_s", .. })));
    assert!(matches!(s.step_linear(1e-4, &InjectorInput::new(0.0, true, f64::NAN), G, 0.0), Err(InjectorError::BadInput { field: "p_supply_pa", .. })));
    assert!(matches!(s.step_linear(1e-4, &inp, -1.0, 0.0), Err(InjectorError::BadInput { field: "g_m3_s_pa", .. })));
    // A non-finite outflow law is reported, not propagated.
    assert!(s.step(1e-4, &inp, &|_| f64::NAN).is_err());
    let e = PiezoInjector::new(PiezoParams { a_p_m2: -1.0, ..Default::default() }, 1e6).unwrap_err();
    assert!(e.to_string().contains("a_p_m2"), "{e}");
    let e = PiezoSimpleInjector::new(PiezoSimpleParams { v_iv_m3: 0.0, ..Default::default() }).unwrap_err();
    assert!(matches!(e, InjectorError::BadParameter { field: "v_iv_m3", .. }));
    let cam = CamProfile { cam_deg: vec![0.0, 10.0, 5.0], lift_m: vec![0.0, 1e-3, 0.0] };
    let e = MechanicalInjector::new(MechParams { cam, ..Default::default() }, 3e5).unwrap_err();
    assert!(matches!(e, InjectorError::BadCam(_)), "{e}");
}

#[test]
fn poiseuille_conductance() {
    // 3 mm × 25 mm orifice (Table 6.4 text), μ = 0.02 Pa·s.
    let g = poiseuille_conductance_m3_s_pa(3e-3, 25e-3, 0.02);
    let hand = std::f64::consts::PI * 81e-12 / (128.0 * 0.02 * 25e-3);
    assert!((g - hand).abs() / hand < 1e-12);
}

#[test]
fn spec_builds_from_toml() {
    let s: InjectorSpec = toml::from_str("model = \"piezo\"\n[params]\nd_z_m = 0.35e-3\n").unwrap();
    let mut inj = s.build(10e6).unwrap();
    assert_eq!(inj.label(), "piezo");
    inj.step_linear(1e-4, &InjectorInput::new(0.0, true, 10e6), G, P_JB).unwrap();
    assert!(toml::from_str::<InjectorSpec>("model = \"piezo\"\n[params]\nbogus = 1\n").is_err());
    let s: InjectorSpec = toml::from_str("model = \"mechanical_simple\"").unwrap();
    assert_eq!(s.build(3e5).unwrap().label(), "mechanical_simple");
}

// --------------------------------------------------------------------------------------
// Mechanical unit injector
// --------------------------------------------------------------------------------------

fn run_cam(inj: &mut dyn Injector, dt_deg: f64, cycles: usize, p_feed: f64, st: &dyn Fn(f64) -> bool) -> Vec<(f64, InjectorOutput)> {
    let w = omega();
    let n_per_deg = (1.0 / dt_deg).round() as usize;
    let dt = dt_deg.to_radians() / w;
    let mut out = Vec::new();
    for k in 0..720 * cycles * n_per_deg {
        let crank = k as f64 * dt_deg;
        let inp = InjectorInput { t_s: k as f64 * dt, drive_open: st(crank + 0.5 * dt_deg), p_supply_pa: p_feed, crank_deg: crank, omega_rad_s: w };
        let o = inj.step_linear(dt, &inp, G, P_JB).unwrap();
        if (k + 1) % n_per_deg == 0 {
            out.push((crank + dt_deg, o));
        }
    }
    out
}

#[test]
fn mechanical_full_pumps_and_is_step_independent() {
    let feed = 0.3 * MPA;
    let mut a = MechanicalInjector::new(MechParams::default(), feed).unwrap();
    let mut b = MechanicalInjector::new(MechParams::default(), feed).unwrap();
    let ta = run_cam(&mut a, 1.0, 3, feed, &|_| true);
    let tb = run_cam(&mut b, 0.25, 3, feed, &|_| true);
    let e = max_rel_diff(&ta, &tb);
    let last: Vec<_> = ta.iter().filter(|x| x.0 > 1440.0).collect();
    let pmax = last.iter().map(|x| x.1.p_inj_pa).fold(0.0, f64::max);
    let lmax = last.iter().map(|x| x.1.needle_lift_m).fold(0.0, f64::max);
    let pac = last.iter().map(|x| x.1.p_control_pa).fold(0.0, f64::max);
    for c in (1440..2160).step_by(30) {
        let o = ta[c - 1].1;
        println!("mech full θc={:4} P_inj={:7.3} MPa P_ac={:7.3} MPa lift={:.3} mm", c - 1440, o.p_inj_pa / MPA, o.p_control_pa / MPA, o.needle_lift_m * 1e3);
    }
    println!("mech full: peak P_inj {:.2} MPa, peak P_ac {:.2} MPa, peak lift {:.3} mm, dt-independence {:.2e}", pmax / MPA, pac / MPA, lmax * 1e3, e);
    assert!(e < 0.01, "{e}");
    assert!(pmax > 2.0 * MPA, "the cam stroke must lift the injection pressure");
    assert!(lmax > 0.0);
    assert!(ta.iter().all(|x| x.1.p_inj_pa.is_finite() && x.1.p_control_pa.is_finite()));
}

#[test]
fn mechanical_simple_runs() {
    let feed = 0.3 * MPA;
    let mut a = MechanicalSimpleInjector::new(MechSimpleParams::default(), feed).unwrap();
    let mut b = MechanicalSimpleInjector::new(MechSimpleParams::default(), feed).unwrap();
    // S_T = 1 while the cam lifts (crank 300°–420° with the default cam).
    let st = |c: f64| in_window(c, 300.0, 420.0, 720.0);
    let ta = run_cam(&mut a, 1.0, 2, feed, &st);
    let tb = run_cam(&mut b, 0.25, 2, feed, &st);
    let e = max_rel_diff(&ta, &tb);
    let pmax = ta.iter().map(|x| x.1.p_inj_pa).fold(0.0, f64::max);
    println!("mech simple: peak P_inj {:.2} MPa, dt-independence {:.2e}", pmax / MPA, e);
    assert!(e < 0.01, "{e}");
    assert!(pmax > 2.0 * MPA);
    assert!(ta.iter().all(|x| x.1.p_inj_pa.is_finite()));
}

// --------------------------------------------------------------------------------------
// Bounds (proptest)
// --------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, .. ProptestConfig::default() })]

    /// Simplified model: with P_jb ≤ P_s the injection pressure never exceeds P_s
    /// (discrete maximum principle: all flows point away from pressures above P_s).
    #[test]
    fn simplified_never_exceeds_supply(
        ps_mpa in 0.1f64..30.0, pjb_frac in 0.0f64..1.0, p0_frac in 0.0f64..1.0,
        lg in -14.0f64..-8.0, v_mm3 in 1.0f64..500.0, a_mm2 in 0.05f64..5.0,
        dt_log in -7.0f64..-3.0, drive in proptest::collection::vec(any::<bool>(), 20),
    ) {
        let ps = ps_mpa * MPA;
        let g = 10f64.powf(lg);
        let p = PiezoSimpleParams { v_iv_m3: v_mm3 * 1e-9, a_max_m2: a_mm2 * 1e-6, p_inj_init_pa: p0_frac * ps, ..Default::default() };
        let mut inj = PiezoSimpleInjector::new(p).unwrap();
        let dt = 10f64.powf(dt_log);
        for (i, &d) in drive.iter().enumerate() {
            let o = inj.step_linear(dt, &InjectorInput::new(i as f64 * dt, d, ps), g, pjb_frac * ps).unwrap();
            prop_assert!(o.p_inj_pa.is_finite());
            prop_assert!(o.p_inj_pa <= ps, "P_inj {} > P_s {}", o.p_inj_pa, ps);
            prop_assert!(o.p_inj_pa >= 0.0);
        }
    }

    /// Full piezo model, P_jb ≤ P_s: the injection pressure exceeds P_s only by the sac
    /// compression when the needle seats (Eq. 4.23 row 7's dV_nv/dt = A_ns·ẋ_nv, relieved
    /// only through the closing seat and G; seen up to 2.8 % with G ≈ 4e-13 and
    /// P_jb ≈ P_s), bounded by β·A_ns·x_max/V_nv. The control
    /// volumes can, transiently: opening the valve displaces A_cv·x_pz (0.26 mm³) into
    /// V_cv (Eq. 4.14's dV/dt term), bounded by β·A_cv·x_free/V_cv. Tension stays within
    /// the cavitation knee.
    #[test]
    fn full_never_exceeds_supply(
        ps_mpa in 1.0f64..18.0, pjb_frac in 0.0f64..1.0, lg in -13.0f64..-9.0,
        dt_log in -6.0f64..-3.5, drive in proptest::collection::vec(any::<bool>(), 12),
    ) {
        let ps = ps_mpa * MPA;
        let g = 10f64.powf(lg);
        let par = PiezoParams { p_inj_init_pa: pjb_frac * ps, ..Default::default() };
        let x_free = par.d33_m_v * par.n_pz * par.v_pz_max_v;
        let dp_disp = bulk_modulus_pa(2.0 * ps) * par.a_cv_m2 * x_free / par.v_cv_m3;
        let dp_sac = bulk_modulus_pa(2.0 * ps) * par.a_ns_m2 * par.x_nv_max_m / par.v_nv_m3;
        let mut inj = PiezoInjector::new(par, ps).unwrap();
        let dt = 10f64.powf(dt_log);
        for (i, &d) in drive.iter().enumerate() {
            let o = inj.step_linear(dt, &InjectorInput::new(i as f64 * dt, d, ps), g, pjb_frac * ps).unwrap();
            let s = inj.state();
            prop_assert!(s.iter().all(|v| v.is_finite()));
            prop_assert!(o.p_inj_pa <= ps + dp_sac, "P_inj {} > P_s {} + {}", o.p_inj_pa, ps, dp_sac);
            prop_assert!(s[4] <= ps + dp_disp && s[5] <= ps + dp_disp, "P_cv {} P_cc {} P_s {}", s[4], s[5], ps);
            for &pr in &s[4..7] {
                prop_assert!(pr >= -0.2 * CAVITATION_KNEE_PA, "tension {}", pr);
            }
        }
    }
}
