//! Integration tests of the slider-crank model against independent physics.

use oilfilm::loads::{CylinderPressure, THESIS_COMPRESSOR_THETA_C_AT_TDC_DEG};
use oilfilm::mechanism::{Case, Drive, ExternalLoads, MechState, SliderCrank};
use proptest::prelude::*;
use std::f64::consts::PI;

fn engine_like() -> SliderCrank {
    let mut m = SliderCrank::thesis_engine();
    m.crank_cm_eccentricity_m = 4e-3;
    m.crank_cm_phase_rad = 2.5; // not aligned with the pin: exercises both unbalance components
    m.crank_pin_axial_offset_m = 0.012;
    m.gravity_m_s2 = [0.0; 3];
    m.crankcase_pressure_pa = 0.0;
    m
}

/// (1) Kinematics: x_B, ẋ_B against the closed form and its numerical derivatives; ẍ_B, α̈ of the
/// solver against second differences of the exact position.
#[test]
fn kinematics_against_closed_form_and_differences() {
    let m = engine_like();
    let (rc, l) = (m.crank_radius_m, m.rod_length_m);
    let w = 250.0;
    let xb = |th: f64| rc * th.cos() + (l * l - rc * rc * th.sin().powi(2)).sqrt();
    let alpha = |th: f64| (rc * th.sin() / l).asin();
    for k in 0..72 {
        let th = k as f64 * 5f64.to_radians() + 0.01;
        let st = MechState::centred(th, w);
        let sol = m.solve(Case::FixedCrank, &st, [0.0; 2], 0.0).unwrap();
        assert!((sol.kin.x_b_m - xb(th)).abs() < 1e-14);
        let h = 1e-5;
        let v_fd = (xb(th + h) - xb(th - h)) / (2.0 * h) * w;
        assert!((sol.kin.x_b_dot_m_s - v_fd).abs() < 1e-6 * rc * w, "θ={th}");
        let ad_fd = (alpha(th + h) - alpha(th - h)) / (2.0 * h) * w;
        assert!((sol.kin.alpha_dot_rad_s - ad_fd).abs() < 1e-6 * w);
        let h = 1e-4;
        let a_fd = (xb(th + h) - 2.0 * xb(th) + xb(th - h)) / (h * h) * w * w;
        assert!((sol.x_b_ddot_m_s2 - a_fd).abs() < 1e-5 * rc * w * w, "θ={th}: {} vs {a_fd}", sol.x_b_ddot_m_s2);
        let add_fd = (alpha(th + h) - 2.0 * alpha(th) + alpha(th - h)) / (h * h) * w * w;
        assert!((sol.alpha_ddot_rad_s2 - add_fd).abs() < 1e-5 * w * w);
    }
}

/// Independent reference: every body's Newton–Euler law in vector form, accelerations by
/// central differences of exact positions at constant speed, solved body by body.
/// Returns (f_C crank→bearing [x, y], f_A rod→crank [x, y], τ drive, N_y).
fn newton_reference(m: &SliderCrank, th: f64, w: f64, p_pa: f64) -> ([f64; 2], [f64; 2], f64, f64) {
    let (rc, l, rcr) = (m.crank_radius_m, m.rod_length_m, m.rod_cm_from_piston_pin_m);
    let [gx, gy, _] = m.gravity_m_s2;
    let pos = |t: f64| {
        let a = [rc * t.cos(), rc * t.sin()];
        let b = [m.piston_position_m(t), 0.0];
        let u = [(a[0] - b[0]) / l, (a[1] - b[1]) / l];
        let cm = [b[0] + rcr * u[0], b[1] + rcr * u[1]];
        let ang = (a[1] - b[1]).atan2(a[0] - b[0]);
        let ps = t + m.crank_cm_phase_rad;
        let ccm = [m.crank_cm_eccentricity_m * ps.cos(), m.crank_cm_eccentricity_m * ps.sin()];
        (a, b, cm, ang, ccm)
    };
    let h = 2e-4; // in θ; the time step is h/ω
    let (p0, pp, pm) = (pos(th), pos(th + h), pos(th - h));
    let dd = |f0: f64, fp: f64, fm: f64| (fp - 2.0 * f0 + fm) / (h * h) * w * w;
    let a_b = dd(p0.1[0], pp.1[0], pm.1[0]);
    let a_cr = [dd(p0.2[0], pp.2[0], pm.2[0]), dd(p0.2[1], pp.2[1], pm.2[1])];
    let ang_dd = dd(p0.3, pp.3, pm.3);
    let a_cc = [dd(p0.4[0], pp.4[0], pm.4[0]), dd(p0.4[1], pp.4[1], pm.4[1])];
    let (a_pt, b_pt, cm) = (p0.0, p0.1, p0.2);
    let gas = (p_pa - m.crankcase_pressure_pa) * m.piston_area_m2;
    // piston, X: m_p a_B = −f_Bx − gas + m_p g_x
    let fbx = -gas + m.piston_mass_kg * gx - m.piston_mass_kg * a_b;
    // rod: force on rod at A is −f_A, so f_A = f_B + m g − m a_cr; moment about its cm:
    // (B−cm)×f_B + (A−cm)×(−f_A) = I ang_dd  ⇒  (B−A)×f_B = I ang_dd + (A−cm)×(m g − m a_cr)
    let mcr = m.rod_mass_kg;
    let q = [mcr * gx - mcr * a_cr[0], mcr * gy - mcr * a_cr[1]];
    let cross = |r: [f64; 2], f: [f64; 2]| r[0] * f[1] - r[1] * f[0];
    let rhs = m.rod_inertia_cm_kg_m2 * ang_dd + cross([a_pt[0] - cm[0], a_pt[1] - cm[1]], q);
    let ba = [b_pt[0] - a_pt[0], b_pt[1] - a_pt[1]];
    let fby = (rhs + ba[1] * fbx) / ba[0];
    let fa = [fbx + q[0], fby + q[1]];
    // piston, Y: 0 = −f_By + N_y + m_p g_y
    let ny = fby - m.piston_mass_kg * gy;
    // crank: m_c a_cm = f_A − f_C + m_c g
    let mc = m.crank_mass_kg;
    let fc = [fa[0] + mc * gx - mc * a_cc[0], fa[1] + mc * gy - mc * a_cc[1]];
    // crank moment about C (fixed, constant speed): 0 = A×f_A + τ + cm_c × m_c g
    let tau = -cross(a_pt, fa) - cross(p0.4, [mc * gx, mc * gy]);
    (fc, fa, tau, ny)
}

/// (2) Case I, constant speed: the bearing reaction equals (a) the body-by-body Newton
/// reference (tolerance 1e-6 of the peak force: finite-difference error) with gas, gravity
/// and unbalance, and (b) with P = 0, g = 0 the classical primary/secondary inertia force
/// m_rec rc Ω² (cos θ + λ cos 2θ) + rotating unbalance, to 1 % of its peak (the series omits
/// λ³ harmonics; the rod inertia is set so the two-mass model is exact).
#[test]
fn case_one_reaction_equals_newton_reference_and_classical_inertia_forces() {
    let mut m = engine_like();
    m.gravity_m_s2 = [-9.81, 3.0, -9.81];
    m.crankcase_pressure_pa = 1e5;
    let w = 3000.0 * PI / 30.0;
    for k in 0..36 {
        let th = k as f64 * 10f64.to_radians() + 0.05;
        let p = 1e5 + 2e6 * (th.cos() + 1.0);
        let sol = m.solve(Case::FixedCrank, &MechState::centred(th, w), [0.0; 2], p).unwrap();
        let (fc, fa, tau, ny) = newton_reference(&m, th, w, p);
        let scale = 2.0e4;
        for i in 0..2 {
            assert!((sol.f_c_n[i] - fc[i]).abs() < 1e-6 * scale, "θ={th} fC[{i}] {} vs {}", sol.f_c_n[i], fc[i]);
            assert!((sol.f_a_n[i] - fa[i]).abs() < 1e-6 * scale, "θ={th} fA[{i}]");
        }
        assert!((sol.drive_torque_n_m - tau).abs() < 1e-6 * scale * m.crank_radius_m, "θ={th} τ {} vs {tau}", sol.drive_torque_n_m);
        assert!((sol.piston_normal_yz_n[0] - ny).abs() < 1e-6 * scale);
        // moments at C (crank → support): r_A × f_A + r_cm × m_c g, with the rod's axial pin
        // force from its out-of-plane moment balance, f_Az = r_cr m_cr g_z / l
        let (rc, hp, gz) = (m.crank_radius_m, m.crank_pin_axial_offset_m, m.gravity_m_s2[2]);
        let faz = m.rod_cm_from_piston_pin_m * m.rod_mass_kg * gz / m.rod_length_m;
        let ps = th + m.crank_cm_phase_rad;
        let (mue, r_a) = (m.crank_mass_kg * m.crank_cm_eccentricity_m, [rc * th.cos(), rc * th.sin(), -hp]);
        let mcx = r_a[1] * faz - r_a[2] * fa[1] + mue * ps.sin() * gz;
        let mcy = r_a[2] * fa[0] - r_a[0] * faz - mue * ps.cos() * gz;
        assert!((sol.f_a_n[2] - faz).abs() < 1e-12);
        assert!((sol.m_c_n_m[0] - mcx).abs() < 1e-6 * scale * rc && (sol.m_c_n_m[1] - mcy).abs() < 1e-6 * scale * rc, "θ={th} M_C");
        // axial: the supports carry the total weight
        let wsum = (m.piston_mass_kg + m.rod_mass_kg + m.crank_mass_kg) * m.gravity_m_s2[2];
        assert!((sol.piston_normal_yz_n[1] - sol.f_c_n[2] + wsum).abs() < 1e-9, "axial balance");
    }

    // classical inertia forces
    let mut m = engine_like();
    m.rod_inertia_cm_kg_m2 = m.rod_mass_kg * m.rod_cm_from_piston_pin_m * (m.rod_length_m - m.rod_cm_from_piston_pin_m);
    let (rc, l, rcr) = (m.crank_radius_m, m.rod_length_m, m.rod_cm_from_piston_pin_m);
    let lam = rc / l;
    let m_rec = m.piston_mass_kg + m.rod_mass_kg * (l - rcr) / l;
    let m_rot = m.rod_mass_kg * rcr / l;
    let mu = m.crank_mass_kg * m.crank_cm_eccentricity_m;
    let peak = (m_rec * (1.0 + lam) + m_rot) * rc * w * w + mu * w * w;
    for k in 0..72 {
        let th = k as f64 * 5f64.to_radians();
        let sol = m.solve(Case::FixedCrank, &MechState::centred(th, w), [0.0; 2], 0.0).unwrap();
        let ps = th + m.crank_cm_phase_rad;
        let fx = m_rec * rc * w * w * (th.cos() + lam * (2.0 * th).cos()) + m_rot * rc * w * w * th.cos() + mu * w * w * ps.cos();
        // y: the rotating part, plus the reaction of the piston side thrust N_y (exact).
        let fy = m_rot * rc * w * w * th.sin() + mu * w * w * ps.sin() + sol.piston_normal_yz_n[0];
        assert!((sol.f_c_n[0] - fx).abs() < 0.01 * peak, "θ={th}: {} vs {fx}", sol.f_c_n[0]);
        assert!((sol.f_c_n[1] - fy).abs() < 1e-9 * peak, "θ={th}: {} vs {fy}", sol.f_c_n[1]);
    }
}

/// Drive work per cycle (∮ τ dθ) at constant speed versus gas work −∮ (P − P_case) dV, both by
/// the trapezoidal rule on the same 0.1° grid. Relative tolerance 1e-6: the inertia and gravity
/// terms integrate to zero over a period.
fn work_check(m: &SliderCrank, p: &CylinderPressure) -> (f64, f64) {
    let n = (p.cycle_deg() * 10.0) as usize;
    let w = 300.0;
    let dth = p.cycle_deg().to_radians() / n as f64;
    let (mut wt, mut wg) = (0.0, 0.0);
    for k in 0..n {
        let th = k as f64 * dth;
        let pr = p.pressure_pa(th.to_degrees(), m);
        let sol = m.solve(Case::FixedCrank, &MechState::centred(th, w), [0.0; 2], pr).unwrap();
        wt += sol.drive_torque_n_m * dth;
        let dv = m.piston_area_m2 * m.piston_displacement_rate_m_per_rad(th);
        wg -= (pr - m.crankcase_pressure_pa) * dv * dth;
    }
    (wt, wg)
}

/// (3) Energy: ⟨τ Ω⟩ over a cycle equals the gas power, for both thesis machines.
#[test]
fn drive_work_equals_gas_work() {
    let mut mc = SliderCrank::thesis_compressor();
    mc.drive = Drive::ConstantSpeed;
    let (wt, wg) = work_check(&mc, &CylinderPressure::thesis_compressor());
    assert!(wg > 0.0, "a compressor absorbs work: {wg}");
    assert!((wt - wg).abs() < 1e-6 * wg.abs(), "compressor: {wt} vs {wg}");
    let me = SliderCrank::thesis_engine();
    let (wt, wg) = work_check(&me, &CylinderPressure::thesis_engine(3000.0));
    assert!((wt - wg).abs() < 1e-6 * wg.abs(), "engine: {wt} vs {wg}");
    println!("drive work per cycle: compressor {:.4} J, engine {:.2} J (negative: net output)", work_check(&mc, &CylinderPressure::thesis_compressor()).0, wt);
}

/// (4) Case II with a stiff, damped linear film (F = −k x − c v) tracks the case-I reaction.
/// Engine at 3000 rpm with the thesis pressure; k = 1e10 N/m, damping ratio ≈ 0.5; RK4 with 5 µs steps over one
/// 720° cycle after starting at the static deflection; tolerance 1 % of the peak load
/// (the difference is the journal's own inertia m_c ẍ_C plus residual ringing).
#[test]
fn case_two_with_stiff_film_reproduces_case_one() {
    let m = SliderCrank::thesis_engine();
    let p = CylinderPressure::thesis_engine(3000.0);
    let w = 3000.0 * PI / 30.0;
    let (k, c) = (1.0e10, 2.0 * 0.5 * (1.0e10_f64 * 6.0).sqrt());
    let accel = |t: f64, y: [f64; 4]| -> ([f64; 4], [f64; 2]) {
        let th = w * t;
        let st = MechState { theta_rad: th, theta_dot_rad_s: w, x_c_m: y[0], y_c_m: y[1], x_c_dot_m_s: y[2], y_c_dot_m_s: y[3] };
        let f = [-k * y[0] - c * y[2], -k * y[1] - c * y[3]];
        let s = m.solve(Case::FloatingCrank, &st, f, p.pressure_pa(th.to_degrees(), &m)).unwrap();
        ([y[2], y[3], s.x_c_ddot_m_s2, s.y_c_ddot_m_s2], [-f[0], -f[1]])
    };
    let s0 = m.solve(Case::FixedCrank, &MechState::centred(0.0, w), [0.0; 2], p.pressure_pa(0.0, &m)).unwrap();
    let mut y = [s0.f_c_n[0] / k, s0.f_c_n[1] / k, 0.0, 0.0];
    let dt = 5e-6;
    let n = (4.0 * PI / w / dt).round() as usize;
    let mut max_err: f64 = 0.0;
    let mut peak: f64 = 0.0;
    for i in 0..n {
        let t = i as f64 * dt;
        let add = |y: [f64; 4], d: [f64; 4], h: f64| [y[0] + h * d[0], y[1] + h * d[1], y[2] + h * d[2], y[3] + h * d[3]];
        let (k1, load) = accel(t, y);
        if i % 20 == 0 && t > 0.002 {
            let th = w * t;
            let s1 = m.solve(Case::FixedCrank, &MechState::centred(th, w), [0.0; 2], p.pressure_pa(th.to_degrees(), &m)).unwrap();
            let e = (load[0] - s1.f_c_n[0]).hypot(load[1] - s1.f_c_n[1]);
            max_err = max_err.max(e);
            peak = peak.max(s1.bearing_load_n());
        }
        let (k2, _) = accel(t + dt / 2.0, add(y, k1, dt / 2.0));
        let (k3, _) = accel(t + dt / 2.0, add(y, k2, dt / 2.0));
        let (k4, _) = accel(t + dt, add(y, k3, dt));
        for j in 0..4 {
            y[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
    }
    println!("case II stiff film: max |F_II − F_I| = {max_err:.1} N, peak load {peak:.0} N");
    assert!(max_err < 0.01 * peak, "{max_err} vs peak {peak}");
}

/// Case II with the film force set equal to the case-I support reaction, C at rest at O:
/// the crank-centre accelerations vanish and all other unknowns agree (exact consistency).
#[test]
fn case_two_balanced_by_case_one_reaction_is_at_rest() {
    let m = engine_like();
    for drive in [Drive::ConstantSpeed, Drive::ConstantTorque { torque_n_m: 40.0 }] {
        let mut m = m.clone();
        m.drive = drive;
        for k in 0..12 {
            let th = k as f64 * 0.5;
            let st = MechState::centred(th, 280.0);
            let s1 = m.solve(Case::FixedCrank, &st, [0.0; 2], 3e6).unwrap();
            let s2 = m.solve(Case::FloatingCrank, &st, [-s1.f_c_n[0], -s1.f_c_n[1]], 3e6).unwrap();
            assert!(s2.x_c_ddot_m_s2.abs() < 1e-6 && s2.y_c_ddot_m_s2.abs() < 1e-6, "{s2:?}");
            assert!((s1.drive_torque_n_m - s2.drive_torque_n_m).abs() < 1e-7);
            assert!((s1.theta_ddot_rad_s2 - s2.theta_ddot_rad_s2).abs() < 1e-7);
            for i in 0..3 {
                assert!((s1.f_a_n[i] - s2.f_a_n[i]).abs() < 1e-6);
                assert!((s1.f_c_n[i] - s2.f_c_n[i]).abs() < 1e-6);
            }
        }
    }
}

/// Motor-driven crank: θ̈ agrees with the power balance d(KE)/dt = τ θ̇ − gas power, checked
/// through the generalised mass: at θ̇ = 0 the system is τ = J(θ) θ̈ + gas term.
#[test]
fn motor_drive_accelerates_consistently() {
    let mut m = engine_like();
    m.drive = Drive::ConstantTorque { torque_n_m: 50.0 };
    // From rest, no gas, no gravity: θ̈ = τ / J(θ), J = Σ generalised inertia.
    for k in 0..8 {
        let th = 0.3 + k as f64 * 0.7;
        let s = m.solve(Case::FixedCrank, &MechState::centred(th, 0.0), [0.0; 2], 0.0).unwrap();
        // J(θ) from velocities of the exact kinematics at unit speed
        let kin = m.kinematics(Case::FixedCrank, &MechState::centred(th, 1.0)).unwrap();
        let rcr = m.rod_cm_from_piston_pin_m;
        let (sa, ca) = kin.alpha_rad.sin_cos();
        let ad = kin.alpha_dot_rad_s;
        let v_cr = [kin.x_b_dot_m_s + rcr * ad * sa, rcr * ad * ca];
        let i_b = m.rod_inertia_cm_kg_m2;
        let j = m.crank_inertia_kg_m2 + m.piston_mass_kg * kin.x_b_dot_m_s.powi(2) + m.rod_mass_kg * (v_cr[0].powi(2) + v_cr[1].powi(2)) + i_b * ad * ad;
        assert!((s.theta_ddot_rad_s2 - 50.0 / j).abs() < 1e-9 * (50.0 / j), "θ={th}: {} vs {}", s.theta_ddot_rad_s2, 50.0 / j);
    }
}

/// (6) Bearing loads of the two thesis machines (case I, constant speed) at the crank angles
/// where the thesis quotes them. Prints the values; asserts the calibrated defaults are
/// within 10 % of the targets.
#[test]
fn thesis_bearing_loads() {
    let mut mc = SliderCrank::thesis_compressor();
    mc.drive = Drive::ConstantSpeed;
    let pc = CylinderPressure::thesis_compressor();
    let targets_c = [(180.0, 213.0), (270.0, 53.0), (360.0, 118.0)];
    println!("compressor (Ω = 312 rad/s), θc = θ + {THESIS_COMPRESSOR_THETA_C_AT_TDC_DEG}°:");
    for (thc, target) in targets_c {
        let th = thc - THESIS_COMPRESSOR_THETA_C_AT_TDC_DEG;
        let pr = pc.pressure_pa(th, &mc);
        let s = mc.solve(Case::FixedCrank, &MechState::centred(th.to_radians(), 312.0), [0.0; 2], pr).unwrap();
        let f = s.bearing_load_n();
        println!("  θc = {thc:5.0}°: |F| = {f:8.1} N (thesis {target} N, {:+.1} %), P = {:.2} bar, F = ({:.1}, {:.1})", 100.0 * (f / target - 1.0), pr / 1e5, s.f_c_n[0], s.f_c_n[1]);
        assert!((f / target - 1.0).abs() < 0.10);
    }
    let me = SliderCrank::thesis_engine();
    let pe = CylinderPressure::thesis_engine(3000.0);
    let w = 3000.0 * PI / 30.0;
    println!("engine (3000 rpm):");
    for (th, target) in [(180.0, 5840.0), (360.0, 15198.0), (540.0, 6570.0)] {
        let pr = pe.pressure_pa(th, &me);
        let s = me.solve(Case::FixedCrank, &MechState::centred(f64::to_radians(th), w), [0.0; 2], pr).unwrap();
        let f = s.bearing_load_n();
        println!("  θc = {th:5.0}°: |F| = {f:8.1} N (thesis {target} N, {:+.1} %), P = {:.2} bar, F = ({:.1}, {:.1})", 100.0 * (f / target - 1.0), pr / 1e5, s.f_c_n[0], s.f_c_n[1]);
        assert!((f / target - 1.0).abs() < 0.10);
    }
    let peak = (0..720).map(|k| pe.pressure_pa(k as f64, &me)).fold(0.0, f64::max);
    println!("  engine peak cylinder pressure {:.2} MPa", peak / 1e6);
}

/// Solve with the thesis compressor under its motor curve: mean torque required at 312 rad/s
/// and the speed where the Fig. 6.3 curve delivers it (printed; sanity-asserted).
#[test]
fn compressor_motor_operating_point() {
    let mut m = SliderCrank::thesis_compressor();
    m.drive = Drive::ConstantSpeed;
    let (wt, _) = work_check(&m, &CylinderPressure::thesis_compressor());
    let mean_tau = wt / (2.0 * PI);
    let curve = oilfilm::mechanism::TorqueSpeedCurve::thesis_compressor_motor();
    let mut rpm = 2500.0;
    while rpm < 3000.0 && curve.torque_n_m(rpm * PI / 30.0) > mean_tau {
        rpm += 0.5;
    }
    println!("compressor mean drive torque {mean_tau:.3} N·m; Fig. 6.3 curve delivers it at {rpm:.0} rpm (thesis: 2980 rpm)");
    assert!(mean_tau > 0.0 && (rpm - 2980.0).abs() < 30.0);
}

fn arb_mech() -> impl Strategy<Value = (SliderCrank, f64, f64, f64, bool, bool, f64)> {
    (
        (0.005f64..0.1, 2.0f64..6.0, 0.0f64..1.0, 0.01f64..10.0, 0.01f64..10.0, 0.01f64..10.0),
        (0.0f64..0.02, -3.0f64..3.0, -0.02f64..0.02, -10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0),
        (0.0f64..(2.0 * PI), -500.0f64..500.0, 0.0f64..5e6, any::<bool>(), any::<bool>(), -0.5f64..0.5),
    )
        .prop_map(|((rc, lr, fr, mp, mcr, mc), (ec, ph, hp, gx, gy, gz), (th, w, p, floating, motor, yfrac))| {
            let l = rc * lr;
            let m = SliderCrank {
                crank_radius_m: rc,
                rod_length_m: l,
                rod_cm_from_piston_pin_m: fr * l,
                rod_mass_kg: mcr,
                rod_inertia_cm_kg_m2: 0.05 * mcr * l * l,
                piston_mass_kg: mp,
                piston_area_m2: 3.0 * rc * rc,
                crank_mass_kg: mc,
                crank_cm_eccentricity_m: ec,
                crank_cm_phase_rad: ph,
                crank_inertia_kg_m2: mc * rc * rc + 1e-4,
                crank_pin_axial_offset_m: hp,
                gravity_m_s2: [gx, gy, gz],
                crankcase_pressure_pa: 1e5,
                drive: if motor { Drive::ConstantTorque { torque_n_m: 10.0 } } else { Drive::ConstantSpeed },
            };
            (m, th, w, p, floating, motor, yfrac * (l - rc))
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    /// (5) A is non-singular and the residual ‖A b − c‖ is at round-off level.
    #[test]
    fn system_nonsingular_small_residual((m, th, w, p, floating, _motor, yc) in arb_mech()) {
        m.validate().unwrap();
        let case = if floating { Case::FloatingCrank } else { Case::FixedCrank };
        let st = MechState { theta_rad: th, theta_dot_rad_s: w, x_c_m: 1e-5, y_c_m: if floating { yc } else { 0.0 }, x_c_dot_m_s: 0.01, y_c_dot_m_s: -0.02 };
        let loads = ExternalLoads { film_force_xy_n: [123.0, -456.0], film_torque_n_m: -0.3, cylinder_pressure_pa: p };
        let (a, c, _) = m.assemble(case, &st, &loads).unwrap();
        let sv = a.singular_values();
        let cond = sv.max() / sv.min();
        prop_assert!(sv.min() > 0.0 && cond < 1e14, "cond {}", cond);
        let b = a.lu().solve(&c).unwrap();
        let r = (a * b - c).norm();
        prop_assert!(r <= 1e-12 * (a.norm() * b.norm() + c.norm()), "residual {}", r);
        prop_assert!(m.solve_with(case, &st, &loads).is_ok());
    }
}
