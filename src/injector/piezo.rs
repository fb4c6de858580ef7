//! Piezo-actuated injector: the full model of Eq. 4.23 ([`PiezoInjector`]) and the
//! single-volume simplification of Eq. 4.24 ([`PiezoSimpleInjector`]), parameters Table 6.5.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use super::tr_bdf2::Stepper;
use super::{
    Injector, InjectorError, InjectorInput, InjectorOutput, SeatAreaLaw, circle_area, effective_bulk_modulus_pa, needle_seat_area_m2, nonneg, orifice_flow_m3_s, pos, signed_sqrt_reg,
    solve_decreasing, stop_force,
};

// ---------------------------------------------------------------------------------------
// Piezo-actuated injector, full model (Eq. 4.23)
// ---------------------------------------------------------------------------------------

/// Parameters of the piezo-actuated injector. Table 6.5 values where the thesis gives
/// them; the rest (volumes, orifices, servo piston, seat geometry, stops) are not in the
/// thesis and are sized as documented so that the injector opens at 200 V for rail
/// pressures up to ≈ 20 MPa and reaches full lift at 5 MPa.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PiezoParams {
    /// Table 6.5: area of piezo stack, 30 mm².
    pub a_pz_m2: f64,
    /// Table 6.5: stack length, 40 mm.
    pub l_pz_m: f64,
    /// Table 6.5: number of layers, 100.
    pub n_pz: f64,
    /// Table 6.5 / §6.2.3: drive voltage of the square signal, 200 V (0 V when off).
    pub v_pz_max_v: f64,
    /// Table 6.5: elastic modulus, 44 GPa.
    pub e_pz_pa: f64,
    /// Table 6.5: d33 = 650 pC/N (= m/V). Free stroke d33·N·v = 13 µm (Eq. 4.9).
    pub d33_m_v: f64,
    /// Table 6.5: ε33 = 6200 pF/m; enters only the charge (Eq. 4.8), kept for completeness.
    pub eps33_f_m: f64,
    /// Table 6.5: push rod + valve springs, 46 kN/m.
    pub k_s1_n_m: f64,
    /// Table 6.5: servo piston spring, 30 kN/m.
    pub k_s2_n_m: f64,
    /// Table 6.5: valve-piston friction, 60 N·s/m.
    pub c_s1_n_s_m: f64,
    /// Table 6.5: needle friction, 10 N·s/m.
    pub c_s2_n_s_m: f64,
    /// Table 6.5: control valve cross-section, 20 mm².
    pub a_cv_m2: f64,
    /// Table 6.5: equivalent mass of the control valve cluster, 10 g.
    pub m_s1_kg: f64,
    /// Table 6.5: needle valve + control piston, 11.2 g.
    pub m_s2_kg: f64,
    /// Table 6.5: needle seat cross-section, 8 mm² (→ d_ns = 3.19 mm).
    pub a_ns_m2: f64,
    /// Table 6.5: needle valve cross-section, 25 mm².
    pub a_nv_m2: f64,
    /// Table 6.5: oil density, 900 kg/m³.
    pub rho_kg_m3: f64,
    /// Assumed: servo (control) piston area 20 mm². Must exceed A_nv − A_ns = 17 mm² so
    /// the needle stays shut at P_cc = P_s (Eq. 4.22); 3 mm² closing margin.
    pub a_p_m2: f64,
    /// §4.2.1: discharge coefficient 0.6 for short sharp-edged orifices (Merritt 1967).
    pub cd: f64,
    /// Assumed: inlet (Z) orifice supply → control chamber, Ø0.40 mm. Sets the closing
    /// speed of the needle (`A_p·ẋ_nv ≈ Q_Z` at `P_cc ≈ 0.85·P_s`): ≈ 0.2 m/s at 10 MPa.
    pub d_z_m: f64,
    /// Assumed: outlet (A) orifice control chamber → control valve, Ø0.50 mm. Larger than
    /// Z so that with the valve open P_cc falls to ≈ 0.34·P_s, well below the opening
    /// threshold (17/20)·P_s; opening speed ≈ 0.5 m/s at 10 MPa.
    pub d_a_m: f64,
    /// Assumed: control valve seat diameter 10 mm; curtain area π·d·x_pz (0.38 mm² at the
    /// 12 µm stroke, larger than the A orifice so P_cv stays ≈ 0.07·P_s and the piezo
    /// keeps the valve open up to ≈ 20 MPa), capped at A_cv.
    pub d_cv_seat_m: f64,
    /// Assumed: control valve chamber volume, 50 mm³. The valve displaces A_cv × 13 µm =
    /// 0.26 mm³ per stroke, so a smaller chamber makes the displacement term of Eq. 4.14
    /// dominate (0.5 % volume change ≈ 6 MPa).
    pub v_cv_m3: f64,
    /// Assumed: control chamber volume at closed needle, 30 mm³.
    pub v_cc_m3: f64,
    /// Assumed: needle chamber/sac + line to the bearing orifice, 50 mm³.
    pub v_nv_m3: f64,
    /// Assumed: needle tip angle θ_ns (Fig. 4.6), 30°.
    pub theta_ns_deg: f64,
    /// Needle-seat area law (Eq. 4.20 by default).
    pub seat_law: SeatAreaLaw,
    /// Assumed: needle lift stop 0.3 mm (typical injector lift; Fig. 6.34 plots x_iv on a
    /// 0–1 mm axis without a legible value).
    pub x_nv_max_m: f64,
    /// Return (tank) pressure P_t, 0 Pa gauge.
    pub p_tank_pa: f64,
    /// √-law laminar transition ΔP_t, 10 kPa (module docs).
    pub dp_transition_pa: f64,
    /// Valve seat stop stiffness 3.3e9 N/m = 100 × k33 (penetration < 0.1 µm at 300 N).
    pub k_stop_cv_n_m: f64,
    /// Needle stop stiffness 1e8 N/m (≈ 3000 × k_s2; < 2 µm at 200 N, 0.4 % of lift).
    pub k_stop_nv_n_m: f64,
    /// Relative tolerance of the integrator (1e-4: P_inj to ~1 kPa at 10 MPa).
    pub rtol: f64,
    /// Initial injection pressure [Pa] (line pressure before the first opening).
    pub p_inj_init_pa: f64,
}

impl Default for PiezoParams {
    fn default() -> Self {
        let a_cv = 20e-6;
        Self {
            a_pz_m2: 30e-6,
            l_pz_m: 0.040,
            n_pz: 100.0,
            v_pz_max_v: 200.0,
            e_pz_pa: 44e9,
            d33_m_v: 650e-12,
            eps33_f_m: 6200e-12,
            k_s1_n_m: 46e3,
            k_s2_n_m: 30e3,
            c_s1_n_s_m: 60.0,
            c_s2_n_s_m: 10.0,
            a_cv_m2: a_cv,
            m_s1_kg: 0.010,
            m_s2_kg: 0.0112,
            a_ns_m2: 8e-6,
            a_nv_m2: 25e-6,
            rho_kg_m3: 900.0,
            a_p_m2: 20e-6,
            cd: 0.6,
            d_z_m: 0.40e-3,
            d_a_m: 0.50e-3,
            d_cv_seat_m: 10e-3,
            v_cv_m3: 50e-9,
            v_cc_m3: 30e-9,
            v_nv_m3: 50e-9,
            theta_ns_deg: 30.0,
            seat_law: SeatAreaLaw::Thesis,
            x_nv_max_m: 0.3e-3,
            p_tank_pa: 0.0,
            dp_transition_pa: 1e4,
            k_stop_cv_n_m: 3.3e9,
            k_stop_nv_n_m: 1e8,
            rtol: 1e-4,
            p_inj_init_pa: 0.0,
        }
    }
}

impl PiezoParams {
    /// Check every field: sizes, masses, areas, volumes and tolerances > 0, stiffnesses,
    /// dampings and pressures ≥ 0, `A_nv > A_ns`, `θ_ns` in (0°, 90°), `V_cc` larger than
    /// the servo piston's swept volume, `rtol < 0.1`.
    pub fn validate(&self) -> Result<(), InjectorError> {
        for (f, v) in [
            ("a_pz_m2", self.a_pz_m2),
            ("l_pz_m", self.l_pz_m),
            ("n_pz", self.n_pz),
            ("e_pz_pa", self.e_pz_pa),
            ("d33_m_v", self.d33_m_v),
            ("m_s1_kg", self.m_s1_kg),
            ("m_s2_kg", self.m_s2_kg),
            ("a_cv_m2", self.a_cv_m2),
            ("a_ns_m2", self.a_ns_m2),
            ("a_p_m2", self.a_p_m2),
            ("rho_kg_m3", self.rho_kg_m3),
            ("cd", self.cd),
            ("d_z_m", self.d_z_m),
            ("d_a_m", self.d_a_m),
            ("d_cv_seat_m", self.d_cv_seat_m),
            ("v_cv_m3", self.v_cv_m3),
            ("v_cc_m3", self.v_cc_m3),
            ("v_nv_m3", self.v_nv_m3),
            ("x_nv_max_m", self.x_nv_max_m),
            ("dp_transition_pa", self.dp_transition_pa),
            ("k_stop_cv_n_m", self.k_stop_cv_n_m),
            ("k_stop_nv_n_m", self.k_stop_nv_n_m),
            ("rtol", self.rtol),
        ] {
            pos(f, v)?;
        }
        for (f, v) in [
            ("v_pz_max_v", self.v_pz_max_v),
            ("eps33_f_m", self.eps33_f_m),
            ("k_s1_n_m", self.k_s1_n_m),
            ("k_s2_n_m", self.k_s2_n_m),
            ("c_s1_n_s_m", self.c_s1_n_s_m),
            ("c_s2_n_s_m", self.c_s2_n_s_m),
            ("p_tank_pa", self.p_tank_pa),
            ("p_inj_init_pa", self.p_inj_init_pa),
        ] {
            nonneg(f, v)?;
        }
        if self.a_nv_m2 <= self.a_ns_m2 || !self.a_nv_m2.is_finite() {
            return Err(InjectorError::BadParameter { field: "a_nv_m2", value: self.a_nv_m2, allowed: "must exceed a_ns_m2" });
        }
        if !(self.theta_ns_deg > 0.0 && self.theta_ns_deg < 90.0) {
            return Err(InjectorError::BadParameter { field: "theta_ns_deg", value: self.theta_ns_deg, allowed: "must lie in (0, 90)" });
        }
        if self.a_p_m2 * self.x_nv_max_m >= self.v_cc_m3 {
            return Err(InjectorError::BadParameter { field: "v_cc_m3", value: self.v_cc_m3, allowed: "must exceed a_p_m2 * x_nv_max_m (piston swept volume)" });
        }
        if self.rtol >= 0.1 {
            return Err(InjectorError::BadParameter { field: "rtol", value: self.rtol, allowed: "must be < 0.1" });
        }
        Ok(())
    }

    /// Piezo stack stiffness `k33 = E_pz·A_pz/L_pz` [N/m] (33 MN/m with Table 6.5).
    pub fn k33_n_m(&self) -> f64 {
        self.e_pz_pa * self.a_pz_m2 / self.l_pz_m
    }
    /// Needle seat diameter from `A_ns` [m].
    pub fn d_ns_m(&self) -> f64 {
        (4.0 * self.a_ns_m2 / PI).sqrt()
    }
    /// Seat flow area at full lift [m²] — `A_max` of Eq. 4.24.
    pub fn seat_area_max_m2(&self) -> f64 {
        needle_seat_area_m2(self.x_nv_max_m, self.d_ns_m(), self.theta_ns_deg.to_radians(), self.seat_law)
    }
}

/// Full piezo-actuated injector (Eq. 4.23).
#[derive(Debug, Clone)]
pub struct PiezoInjector {
    p: PiezoParams,
    /// `[x_pz, ẋ_pz, x_nv, ẋ_nv, P_cv, P_cc, P_inj]`.
    x: DVector<f64>,
    stepper: Stepper,
    last_open: Option<bool>,
}

impl PiezoInjector {
    /// At rest: valve and needle seated, control volumes at `p_supply_pa`, line at
    /// `p_inj_init_pa`.
    pub fn new(p: PiezoParams, p_supply_pa: f64) -> Result<Self, InjectorError> {
        p.validate()?;
        nonneg("p_supply_pa", p_supply_pa)?;
        let x = DVector::from_vec(vec![0.0, 0.0, 0.0, 0.0, p_supply_pa, p_supply_pa, p.p_inj_init_pa]);
        // atol: 0.01 % of the strokes (13 µm, 0.5 mm), velocities 1 mm/s, pressures 1 kPa.
        let atol = vec![1e-9, 1e-3, 5e-8, 1e-3, 1e3, 1e3, 1e3];
        let stepper = Stepper::new(p.rtol, atol, 1e-7);
        Ok(Self { p, x, stepper, last_open: None })
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &PiezoParams {
        &self.p
    }
    /// State `[x_pz, ẋ_pz, x_nv, ẋ_nv, P_cv, P_cc, P_inj]`.
    pub fn state(&self) -> [f64; 7] {
        std::array::from_fn(|i| self.x[i])
    }

    fn rhs(p: &PiezoParams, x: &DVector<f64>, v_pz: f64, ps: f64, q_out: &dyn Fn(f64) -> f64) -> DVector<f64> {
        let (x1, x2, x3, x4) = (x[0], x[1], x[2], x[3]);
        let (pcv, pcc, pinj) = (x[4], x[5], x[6]);
        let k33 = p.k33_n_m();
        let rho = p.rho_kg_m3;
        let dpt = p.dp_transition_pa;
        // Mechanics, Eq. 4.7 + 4.21 and 4.22, with stops.
        let f_pz = -k33 * x1 + k33 * p.d33_m_v * p.n_pz * v_pz;
        let c_cv = 2.0 * (p.k_stop_cv_n_m * p.m_s1_kg).sqrt();
        let f_st1 = stop_force(x1, x2, 0.0, f64::INFINITY, p.k_stop_cv_n_m, c_cv, 1e-9);
        let a1 = (f_pz - p.k_s1_n_m * x1 - p.c_s1_n_s_m * x2 - p.a_cv_m2 * pcv + f_st1) / p.m_s1_kg;
        let c_nv = 2.0 * (p.k_stop_nv_n_m * p.m_s2_kg).sqrt();
        let f_st2 = stop_force(x3, x4, 0.0, p.x_nv_max_m, p.k_stop_nv_n_m, c_nv, 1e-8);
        let a2 = (-p.k_s2_n_m * x3 - p.c_s2_n_s_m * x4 - p.a_p_m2 * pcc + (p.a_nv_m2 - p.a_ns_m2) * ps + f_st2) / p.m_s2_kg;
        // Hydraulics, Eq. 4.13–4.16 / 4.20.
        let lift_cv = x1.max(0.0);
        let lift_nv = x3.clamp(0.0, p.x_nv_max_m);
        let a_cv_seat = (PI * p.d_cv_seat_m * lift_cv).min(p.a_cv_m2);
        let a_nv_seat = needle_seat_area_m2(lift_nv, p.d_ns_m(), p.theta_ns_deg.to_radians(), p.seat_law);
        let q_z = orifice_flow_m3_s(p.cd * circle_area(p.d_z_m), ps - pcc, rho, dpt);
        let q_a = orifice_flow_m3_s(p.cd * circle_area(p.d_a_m), pcc - pcv, rho, dpt);
        let q_t = orifice_flow_m3_s(p.cd * a_cv_seat, pcv - p.p_tank_pa, rho, dpt);
        let q_nv = orifice_flow_m3_s(p.cd * a_nv_seat, ps - pinj, rho, dpt);
        let q_inj = q_out(pinj);
        let v_cc = p.v_cc_m3 - p.a_p_m2 * lift_nv;
        let v_nv = p.v_nv_m3 + p.a_ns_m2 * lift_nv;
        // dP/dt = −β/V (dV/dt − Q_in + Q_out), dV/dt signs: see module docs.
        let dpcv = effective_bulk_modulus_pa(pcv) / p.v_cv_m3 * (p.a_cv_m2 * x2 + q_a - q_t);
        let dpcc = effective_bulk_modulus_pa(pcc) / v_cc * (p.a_p_m2 * x4 + q_z - q_a);
        let dpinj = effective_bulk_modulus_pa(pinj) / v_nv * (-p.a_ns_m2 * x4 + q_nv - q_inj);
        DVector::from_vec(vec![x2, a1, x4, a2, dpcv, dpcc, dpinj])
    }
}

impl Injector for PiezoInjector {
    fn step(&mut self, dt_s: f64, input: &InjectorInput, q_out: &dyn Fn(f64) -> f64) -> Result<InjectorOutput, InjectorError> {
        input.validate(dt_s)?;
        if self.last_open.is_some_and(|o| o != input.drive_open) {
            // Voltage step: restart with a small substep instead of paying rejections.
            self.stepper.h_s = self.stepper.h_s.min(1e-7);
        }
        self.last_open = Some(input.drive_open);
        let v_pz = if input.drive_open { self.p.v_pz_max_v } else { 0.0 };
        let ps = input.p_supply_pa;
        let p = self.p.clone();
        let f = |_t: f64, x: &DVector<f64>| Self::rhs(&p, x, v_pz, ps, q_out);
        let st = self.stepper.advance(input.t_s, dt_s, &mut self.x, &f, &|_, _| {})?;
        let pinj = self.x[6];
        Ok(InjectorOutput {
            p_inj_pa: pinj,
            q_inj_m3_s: q_out(pinj),
            needle_lift_m: self.x[2].clamp(0.0, self.p.x_nv_max_m),
            piezo_disp_m: self.x[0],
            p_control_pa: self.x[5],
            substeps: st.accepted,
            rejected: st.rejected,
        })
    }
    fn p_inj_pa(&self) -> f64 {
        self.x[6]
    }
    fn label(&self) -> &'static str {
        "piezo"
    }
    fn boxed_clone(&self) -> Box<dyn Injector + Send> {
        Box::new(self.clone())
    }
}

// ---------------------------------------------------------------------------------------
// Piezo-actuated injector, simplified (Eq. 4.24)
// ---------------------------------------------------------------------------------------

/// Eq. 4.24 parameters. Defaults are consistent with [`PiezoParams::default`] so both
/// models have the same steady state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PiezoSimpleParams {
    /// Injector chamber volume V_iv, 50 mm³ (= `PiezoParams::v_nv_m3`).
    pub v_iv_m3: f64,
    /// `C_d` 0.6 (§4.2.1).
    pub cd: f64,
    /// Maximum needle-seat area A_max [m²]: Eq. 4.20 at the 0.3 mm lift stop with the
    /// Table 6.5 seat (≈ 1.9 mm²).
    pub a_max_m2: f64,
    /// Table 6.5: 900 kg/m³.
    pub rho_kg_m3: f64,
    /// √-law transition, 10 kPa (module docs).
    pub dp_transition_pa: f64,
    /// Relative tolerance of the integrator, 1e-4 (as [`PiezoParams::rtol`]).
    pub rtol: f64,
    /// Initial injection pressure [Pa], 0.
    pub p_inj_init_pa: f64,
}

impl Default for PiezoSimpleParams {
    fn default() -> Self {
        let full = PiezoParams::default();
        Self { v_iv_m3: full.v_nv_m3, cd: full.cd, a_max_m2: full.seat_area_max_m2(), rho_kg_m3: full.rho_kg_m3, dp_transition_pa: full.dp_transition_pa, rtol: full.rtol, p_inj_init_pa: 0.0 }
    }
}

impl PiezoSimpleParams {
    /// Check every field: volume, `C_d`, area, density, transition and tolerance > 0,
    /// initial pressure ≥ 0, `rtol < 0.1`.
    pub fn validate(&self) -> Result<(), InjectorError> {
        for (f, v) in [("v_iv_m3", self.v_iv_m3), ("cd", self.cd), ("a_max_m2", self.a_max_m2), ("rho_kg_m3", self.rho_kg_m3), ("dp_transition_pa", self.dp_transition_pa), ("rtol", self.rtol)] {
            pos(f, v)?;
        }
        nonneg("p_inj_init_pa", self.p_inj_init_pa)?;
        if self.rtol >= 0.1 {
            return Err(InjectorError::BadParameter { field: "rtol", value: self.rtol, allowed: "must be < 0.1" });
        }
        Ok(())
    }
    /// `C* = C_d·A_max·√(2/ρ)` [m³/(s·√Pa)].
    pub fn c_star(&self) -> f64 {
        self.cd * self.a_max_m2 * (2.0 / self.rho_kg_m3).sqrt()
    }
}

/// Simplified piezo injector, Eq. 4.24.
#[derive(Debug, Clone)]
pub struct PiezoSimpleInjector {
    p: PiezoSimpleParams,
    x: DVector<f64>,
    stepper: Stepper,
    last_open: Option<bool>,
}

impl PiezoSimpleInjector {
    /// At rest with `P_inj = p_inj_init_pa`; fails if the parameters do not validate.
    pub fn new(p: PiezoSimpleParams) -> Result<Self, InjectorError> {
        p.validate()?;
        let x = DVector::from_vec(vec![p.p_inj_init_pa]);
        let stepper = Stepper::new(p.rtol, vec![1e3], 1e-7);
        Ok(Self { p, x, stepper, last_open: None })
    }
    /// The parameters it was built with.
    pub fn params(&self) -> &PiezoSimpleParams {
        &self.p
    }
}

impl Injector for PiezoSimpleInjector {
    fn step(&mut self, dt_s: f64, input: &InjectorInput, q_out: &dyn Fn(f64) -> f64) -> Result<InjectorOutput, InjectorError> {
        input.validate(dt_s)?;
        if self.last_open.is_some_and(|o| o != input.drive_open) {
            self.stepper.h_s = self.stepper.h_s.min(1e-7);
        }
        self.last_open = Some(input.drive_open);
        let st_sig = if input.drive_open { 1.0 } else { 0.0 };
        let ps = input.p_supply_pa;
        let (v, cs, dpt) = (self.p.v_iv_m3, self.p.c_star(), self.p.dp_transition_pa);
        let f = |_t: f64, x: &DVector<f64>| {
            let pinj = x[0];
            let q_in = st_sig * cs * signed_sqrt_reg(ps - pinj, dpt);
            DVector::from_element(1, effective_bulk_modulus_pa(pinj) / v * (q_in - q_out(pinj)))
        };
        // Scalar monotone ODE (dP/dt decreasing in P): the exact solution moves towards the
        // equilibrium P* without crossing it. TR-BDF2 can overshoot P* by up to the
        // tolerance; clamp each substep to [P_old, P*] so the bound (e.g. P_inj ≤ P_s when
        // P_jb ≤ P_s) holds exactly.
        let g = |pi: f64| st_sig * cs * signed_sqrt_reg(ps - pi, dpt) - q_out(pi);
        let p_eq = solve_decreasing(&g, self.x[0], 1e5 + 0.1 * ps);
        let proj = |y0: &DVector<f64>, y1: &mut DVector<f64>| {
            let (lo, hi) = if y0[0] <= p_eq { (y0[0], p_eq) } else { (p_eq, y0[0]) };
            y1[0] = y1[0].clamp(lo, hi);
        };
        let st = self.stepper.advance(input.t_s, dt_s, &mut self.x, &f, &proj)?;
        let pinj = self.x[0];
        Ok(InjectorOutput { p_inj_pa: pinj, q_inj_m3_s: q_out(pinj), needle_lift_m: 0.0, piezo_disp_m: 0.0, p_control_pa: pinj, substeps: st.accepted, rejected: st.rejected })
    }
    fn p_inj_pa(&self) -> f64 {
        self.x[0]
    }
    fn label(&self) -> &'static str {
        "piezo_simple"
    }
    fn boxed_clone(&self) -> Box<dyn Injector + Send> {
        Box::new(self.clone())
    }
}
