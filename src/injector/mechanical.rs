//! Cam-driven mechanical unit injector (§4.2.2): the cam profile, the full model of
//! Eq. 4.25–4.32 ([`MechanicalInjector`]) and the two-volume simplification of
//! Eq. 4.33–4.34 ([`MechanicalSimpleInjector`]).

use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use super::tr_bdf2::Stepper;
use super::{
    Injector, InjectorError, InjectorInput, InjectorOutput, SeatAreaLaw, circle_area, effective_bulk_modulus_pa, needle_seat_area_m2, nonneg, orifice_flow_m3_s, pos, signed_sqrt_reg,
    solve_decreasing, stop_force,
};

// ---------------------------------------------------------------------------------------
// Cam profile
// ---------------------------------------------------------------------------------------

/// Plunger lift vs camshaft angle, periodic over 360°, linearly interpolated (§4.2.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CamProfile {
    /// Camshaft angles [deg], strictly increasing, span < 360.
    pub cam_deg: Vec<f64>,
    /// Plunger lift z_p [m], ≥ 0.
    pub lift_m: Vec<f64>,
}

impl CamProfile {
    /// Harmonic (1 − cos) lift of `lift_m` over `[start_deg, start_deg + duration_deg]`,
    /// tabulated every 1°.
    pub fn harmonic(start_deg: f64, duration_deg: f64, lift_m: f64) -> Self {
        let cam_deg: Vec<f64> = (0..360).map(|i| i as f64).collect();
        let lift = cam_deg
            .iter()
            .map(|&a| {
                let u = (a - start_deg).rem_euclid(360.0);
                if u <= duration_deg { 0.5 * lift_m * (1.0 - (2.0 * PI * u / duration_deg).cos()) } else { 0.0 }
            })
            .collect();
        Self { cam_deg, lift_m: lift }
    }

    /// Check the table: at least 2 points, equal lengths, angles finite in [0, 360) and
    /// strictly increasing, lifts finite and ≥ 0.
    pub fn validate(&self) -> Result<(), InjectorError> {
        let n = self.cam_deg.len();
        if n < 2 || n != self.lift_m.len() {
            return Err(InjectorError::BadCam(format!("need >= 2 points and equal lengths (cam_deg {}, lift_m {})", n, self.lift_m.len())));
        }
        for i in 0..n {
            let (a, z) = (self.cam_deg[i], self.lift_m[i]);
            if !(a.is_finite() && (0.0..360.0).contains(&a)) {
                return Err(InjectorError::BadCam(format!("cam_deg[{i}] = {a} must lie in [0, 360)")));
            }
            if !(z.is_finite() && z >= 0.0) {
                return Err(InjectorError::BadCam(format!("lift_m[{i}] = {z} must be finite and >= 0")));
            }
            if i > 0 && a <= self.cam_deg[i - 1] {
                return Err(InjectorError::BadCam(format!("cam_deg[{i}] = {a} must exceed cam_deg[{}] = {}", i - 1, self.cam_deg[i - 1])));
            }
        }
        Ok(())
    }

    /// `(z_p [m], dz_p/dθ_cs [m/rad])` at camshaft angle `cam_deg`.
    pub fn eval(&self, cam_deg: f64) -> (f64, f64) {
        let xs = &self.cam_deg;
        let ys = &self.lift_m;
        let n = xs.len();
        let x = xs[0] + (cam_deg - xs[0]).rem_euclid(360.0);
        let i = xs.partition_point(|&v| v <= x);
        let (x0, y0, x1, y1) = if i >= n { (xs[n - 1], ys[n - 1], xs[0] + 360.0, ys[0]) } else { (xs[i - 1], ys[i - 1], xs[i], ys[i]) };
        let slope = (y1 - y0) / (x1 - x0);
        (y0 + slope * (x - x0), slope * 180.0 / PI)
    }

    /// Largest tabulated plunger lift [m] (0 for an empty table).
    pub fn max_lift_m(&self) -> f64 {
        self.lift_m.iter().cloned().fold(0.0, f64::max)
    }
}

// ---------------------------------------------------------------------------------------
// Mechanical unit injector, full (Eq. 4.25–4.32)
// ---------------------------------------------------------------------------------------

/// Mechanical unit injector parameters. The thesis gives no values (§4.2.2 was not
/// simulated); defaults are sized for ≈ 10 MPa injection at 3000 rpm from a 0.3 MPa feed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MechParams {
    /// Plunger bore area A_cp: Ø6 mm (28.3 mm²).
    pub a_cp_m2: f64,
    /// Pump volume at zero lift V⁰_cp, 150 mm³ (> A_cp × 3 mm max lift = 85 mm³).
    pub v_cp0_m3: f64,
    /// Feed/spill port Ø1.0 mm.
    pub d_port_m: f64,
    /// Port covered linearly over the first 0.5 mm of lift (module docs: deviation).
    pub port_close_lift_m: f64,
    /// Pump → delivery valve passage Ø1.0 mm.
    pub d_cp_dv_m: f64,
    /// Delivery valve → accumulator passage Ø1.0 mm.
    pub d_dv_ac_m: f64,
    /// Delivery valve opening pressure P_op_dv, 1 MPa.
    pub p_open_dv_pa: f64,
    /// Delivery valve chamber 20 mm³.
    pub v_dv_m3: f64,
    /// Accumulator chamber 500 mm³ (smooths one pump stroke).
    pub v_ac_m3: f64,
    /// Needle chamber/sac + line 50 mm³ (as the piezo injector).
    pub v_nv_m3: f64,
    /// Needle mass m_s3, 5 g.
    pub m_s3_kg: f64,
    /// Needle spring k_s3, 20 kN/m.
    pub k_s3_n_m: f64,
    /// Needle spring preload x_pl, 2.5 mm → 50 N, opening at P_ac = 50 N/17 mm² ≈ 2.9 MPa.
    pub x_pl_m: f64,
    /// Needle friction c_s3, 10 N·s/m (as c_s2 of Table 6.5).
    pub c_s3_n_s_m: f64,
    /// Needle valve cross-section A_nv [m²], 25 mm² (Table 6.5).
    pub a_nv_m2: f64,
    /// Needle seat cross-section A_ns [m²], 8 mm² (Table 6.5).
    pub a_ns_m2: f64,
    /// Needle tip angle θ_ns (Fig. 4.6) [deg], 30° (as the piezo injector).
    pub theta_ns_deg: f64,
    /// Needle-seat area law (Eq. 4.20 by default).
    pub seat_law: SeatAreaLaw,
    /// Needle lift stop 0.3 mm.
    pub x_nv_max_m: f64,
    /// Needle stop stiffness [N/m], 1e8 (as the piezo injector).
    pub k_stop_nv_n_m: f64,
    /// Discharge coefficient `C_d` of every orifice, 0.6 (§4.2.1).
    pub cd: f64,
    /// Oil density [kg/m³], 900 (Table 6.5).
    pub rho_kg_m3: f64,
    /// √-law laminar transition ΔP_t [Pa], 10 kPa (module docs).
    pub dp_transition_pa: f64,
    /// Camshaft angle = ratio × crank angle + phase; 0.5 for a 4-stroke engine.
    pub cam_ratio: f64,
    /// Camshaft phase added after the ratio [deg, camshaft], 0.
    pub cam_phase_deg: f64,
    /// Default: 3 mm harmonic lift over camshaft 150°–210° (crank 300°–420° at ratio 0.5,
    /// around firing TDC like R1).
    pub cam: CamProfile,
    /// Relative tolerance of the integrator, 1e-4.
    pub rtol: f64,
    /// Initial injection pressure [Pa] (line pressure before the first opening), 0.
    pub p_inj_init_pa: f64,
}

impl Default for MechParams {
    fn default() -> Self {
        Self {
            a_cp_m2: circle_area(6e-3),
            v_cp0_m3: 150e-9,
            d_port_m: 1.0e-3,
            port_close_lift_m: 0.5e-3,
            d_cp_dv_m: 1.0e-3,
            d_dv_ac_m: 1.0e-3,
            p_open_dv_pa: 1e6,
            v_dv_m3: 20e-9,
            v_ac_m3: 500e-9,
            v_nv_m3: 50e-9,
            m_s3_kg: 0.005,
            k_s3_n_m: 20e3,
            x_pl_m: 2.5e-3,
            c_s3_n_s_m: 10.0,
            a_nv_m2: 25e-6,
            a_ns_m2: 8e-6,
            theta_ns_deg: 30.0,
            seat_law: SeatAreaLaw::Thesis,
            x_nv_max_m: 0.3e-3,
            k_stop_nv_n_m: 1e8,
            cd: 0.6,
            rho_kg_m3: 900.0,
            dp_transition_pa: 1e4,
            cam_ratio: 0.5,
            cam_phase_deg: 0.0,
            cam: CamProfile::harmonic(150.0, 60.0, 3e-3),
            rtol: 1e-4,
            p_inj_init_pa: 0.0,
        }
    }
}

impl MechParams {
    /// Check every field: sizes, volumes, masses, stiffnesses, `C_d`, density and
    /// tolerances > 0 (`port_close_lift_m` may be infinite), preload, damping and pressures
    /// ≥ 0, `A_nv > A_ns`, `θ_ns` in (0°, 90°), a valid cam whose swept volume stays below
    /// `V⁰_cp`, `rtol < 0.1`.
    pub fn validate(&self) -> Result<(), InjectorError> {
        for (f, v) in [
            ("a_cp_m2", self.a_cp_m2),
            ("v_cp0_m3", self.v_cp0_m3),
            ("d_port_m", self.d_port_m),
            ("port_close_lift_m", self.port_close_lift_m),
            ("d_cp_dv_m", self.d_cp_dv_m),
            ("d_dv_ac_m", self.d_dv_ac_m),
            ("v_dv_m3", self.v_dv_m3),
            ("v_ac_m3", self.v_ac_m3),
            ("v_nv_m3", self.v_nv_m3),
            ("m_s3_kg", self.m_s3_kg),
            ("a_ns_m2", self.a_ns_m2),
            ("x_nv_max_m", self.x_nv_max_m),
            ("k_stop_nv_n_m", self.k_stop_nv_n_m),
            ("cd", self.cd),
            ("rho_kg_m3", self.rho_kg_m3),
            ("dp_transition_pa", self.dp_transition_pa),
            ("cam_ratio", self.cam_ratio),
            ("rtol", self.rtol),
        ] {
            if f == "port_close_lift_m" && v == f64::INFINITY {
                continue;
            }
            pos(f, v)?;
        }
        for (f, v) in [
            ("p_open_dv_pa", self.p_open_dv_pa),
            ("k_s3_n_m", self.k_s3_n_m),
            ("x_pl_m", self.x_pl_m),
            ("c_s3_n_s_m", self.c_s3_n_s_m),
            ("p_inj_init_pa", self.p_inj_init_pa),
            ("cam_phase_deg", self.cam_phase_deg.abs()),
        ] {
            nonneg(f, v)?;
        }
        if self.a_nv_m2 <= self.a_ns_m2 || !self.a_nv_m2.is_finite() {
            return Err(InjectorError::BadParameter { field: "a_nv_m2", value: self.a_nv_m2, allowed: "must exceed a_ns_m2" });
        }
        if !(self.theta_ns_deg > 0.0 && self.theta_ns_deg < 90.0) {
            return Err(InjectorError::BadParameter { field: "theta_ns_deg", value: self.theta_ns_deg, allowed: "must lie in (0, 90)" });
        }
        self.cam.validate()?;
        if self.a_cp_m2 * self.cam.max_lift_m() >= self.v_cp0_m3 {
            return Err(InjectorError::BadParameter { field: "v_cp0_m3", value: self.v_cp0_m3, allowed: "must exceed a_cp_m2 * max cam lift" });
        }
        if self.rtol >= 0.1 {
            return Err(InjectorError::BadParameter { field: "rtol", value: self.rtol, allowed: "must be < 0.1" });
        }
        Ok(())
    }
    fn d_ns_m(&self) -> f64 {
        (4.0 * self.a_ns_m2 / PI).sqrt()
    }
    /// Cam lift and plunger speed at time `t` given the step input.
    fn plunger(&self, input: &InjectorInput, t: f64) -> (f64, f64) {
        let crank = input.crank_deg + input.omega_rad_s * (t - input.t_s) * 180.0 / PI;
        let cam = self.cam_ratio * crank + self.cam_phase_deg;
        let (z, dz) = self.cam.eval(cam);
        (z, dz * self.cam_ratio * input.omega_rad_s)
    }
    /// Feed-port area, covered by the plunger over `port_close_lift_m`.
    fn port_area(&self, z: f64) -> f64 {
        circle_area(self.d_port_m) * (1.0 - z / self.port_close_lift_m).clamp(0.0, 1.0)
    }
}

/// Smooth 0→1 ramp over `[0, w]` (check-valve opening regularisation).
fn ramp01(u: f64, w: f64) -> f64 {
    let s = (u / w).clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// Full mechanical unit injector (Eq. 4.32).
#[derive(Debug, Clone)]
pub struct MechanicalInjector {
    p: MechParams,
    /// `[x_nv, ẋ_nv, P_cp, P_dv, P_ac, P_inj]`.
    x: DVector<f64>,
    stepper: Stepper,
}

impl MechanicalInjector {
    /// At rest: needle seated, pump/delivery/accumulator at the feed pressure.
    pub fn new(p: MechParams, p_feed_pa: f64) -> Result<Self, InjectorError> {
        p.validate()?;
        nonneg("p_feed_pa", p_feed_pa)?;
        let x = DVector::from_vec(vec![0.0, 0.0, p_feed_pa, p_feed_pa, p_feed_pa, p.p_inj_init_pa]);
        let stepper = Stepper::new(p.rtol, vec![3e-8, 1e-3, 1e3, 1e3, 1e3, 1e3], 1e-7);
        Ok(Self { p, x, stepper })
    }
    /// The parameters it was built with.
    pub fn params(&self) -> &MechParams {
        &self.p
    }
    /// `[x_nv, ẋ_nv, P_cp, P_dv, P_ac, P_inj]`.
    pub fn state(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.x[i])
    }

    fn rhs(p: &MechParams, input: &InjectorInput, t: f64, x: &DVector<f64>, q_out: &dyn Fn(f64) -> f64) -> DVector<f64> {
        let (x1, x2) = (x[0], x[1]);
        let (pcp, pdv, pac, pinj) = (x[2], x[3], x[4], x[5]);
        let (rho, dpt, ps) = (p.rho_kg_m3, p.dp_transition_pa, input.p_supply_pa);
        // Needle, Eq. 4.31.
        let c_nv = 2.0 * (p.k_stop_nv_n_m * p.m_s3_kg).sqrt();
        let f_st = stop_force(x1, x2, 0.0, p.x_nv_max_m, p.k_stop_nv_n_m, c_nv, 1e-8);
        let a = (-p.k_s3_n_m * (x1 + p.x_pl_m) - p.c_s3_n_s_m * x2 + (p.a_nv_m2 - p.a_ns_m2) * pac + f_st) / p.m_s3_kg;
        // Pump, Eq. 4.25, 4.29.
        let (z, zdot) = p.plunger(input, t);
        let v_cp = p.v_cp0_m3 - p.a_cp_m2 * z;
        let q_cp_in = orifice_flow_m3_s(p.cd * p.port_area(z), ps - pcp, rho, dpt);
        // Delivery valve as a check valve (forward flow only), opening above P_op_dv
        // (regularised over dp_t so the right-hand side stays continuous).
        let q_cp_dv = orifice_flow_m3_s(p.cd * circle_area(p.d_cp_dv_m), pcp - pdv, rho, dpt).max(0.0);
        let q_dv_ac = orifice_flow_m3_s(p.cd * circle_area(p.d_dv_ac_m), pdv - pac, rho, dpt).max(0.0) * ramp01(pdv - p.p_open_dv_pa, dpt);
        // Needle seat and bearing orifice, Eq. 4.28.
        let lift = x1.clamp(0.0, p.x_nv_max_m);
        let a_seat = needle_seat_area_m2(lift, p.d_ns_m(), p.theta_ns_deg.to_radians(), p.seat_law);
        let q_nv = orifice_flow_m3_s(p.cd * a_seat, pac - pinj, rho, dpt);
        let q_inj = q_out(pinj);
        let v_nv = p.v_nv_m3 + p.a_ns_m2 * lift;
        let dpcp = effective_bulk_modulus_pa(pcp) / v_cp * (p.a_cp_m2 * zdot + q_cp_in - q_cp_dv);
        let dpdv = effective_bulk_modulus_pa(pdv) / p.v_dv_m3 * (q_cp_dv - q_dv_ac);
        let dpac = effective_bulk_modulus_pa(pac) / p.v_ac_m3 * (q_dv_ac - q_nv);
        let dpinj = effective_bulk_modulus_pa(pinj) / v_nv * (-p.a_ns_m2 * x2 + q_nv - q_inj);
        DVector::from_vec(vec![x2, a, dpcp, dpdv, dpac, dpinj])
    }
}

impl Injector for MechanicalInjector {
    fn step(&mut self, dt_s: f64, input: &InjectorInput, q_out: &dyn Fn(f64) -> f64) -> Result<InjectorOutput, InjectorError> {
        input.validate(dt_s)?;
        let p = self.p.clone();
        let inp = *input;
        let f = |t: f64, x: &DVector<f64>| Self::rhs(&p, &inp, t, x, q_out);
        let st = self.stepper.advance(input.t_s, dt_s, &mut self.x, &f, &|_, _| {})?;
        let pinj = self.x[5];
        Ok(InjectorOutput {
            p_inj_pa: pinj,
            q_inj_m3_s: q_out(pinj),
            needle_lift_m: self.x[0].clamp(0.0, self.p.x_nv_max_m),
            piezo_disp_m: 0.0,
            p_control_pa: self.x[4],
            substeps: st.accepted,
            rejected: st.rejected,
        })
    }
    fn p_inj_pa(&self) -> f64 {
        self.x[5]
    }
    fn label(&self) -> &'static str {
        "mechanical"
    }
    fn boxed_clone(&self) -> Box<dyn Injector + Send> {
        Box::new(self.clone())
    }
}

// ---------------------------------------------------------------------------------------
// Mechanical unit injector, simplified (Eq. 4.33–4.34)
// ---------------------------------------------------------------------------------------

/// Eq. 4.33–4.34 parameters (defaults as [`MechParams`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MechSimpleParams {
    /// Plunger bore area A_cp [m²], Ø6 mm (28.3 mm²).
    pub a_cp_m2: f64,
    /// Pump volume at zero lift V⁰_cp [m³], 150 mm³.
    pub v_cp0_m3: f64,
    /// Feed/spill port diameter [m], Ø1.0 mm.
    pub d_port_m: f64,
    /// Plunger lift over which the feed port is covered [m], 0.5 mm (module docs:
    /// deviation; `f64::INFINITY` for the printed model).
    pub port_close_lift_m: f64,
    /// Delivery-valve passage, two-way as printed in Eq. 4.33–4.34, Ø1.0 mm.
    pub d_dv_m: f64,
    /// Accumulator chamber volume V_ac [m³], 500 mm³.
    pub v_ac_m3: f64,
    /// Discharge coefficient `C_d`, 0.6 (§4.2.1).
    pub cd: f64,
    /// Maximum needle-seat area A_max (Eq. 4.20 at the 0.3 mm stop, Table 6.5 seat).
    pub a_max_m2: f64,
    /// Oil density [kg/m³], 900 (Table 6.5).
    pub rho_kg_m3: f64,
    /// √-law laminar transition ΔP_t [Pa], 10 kPa (module docs).
    pub dp_transition_pa: f64,
    /// Camshaft angle = ratio × crank angle + phase; 0.5 for a 4-stroke engine.
    pub cam_ratio: f64,
    /// Camshaft phase added after the ratio [deg, camshaft], 0.
    pub cam_phase_deg: f64,
    /// Plunger lift table (default as [`MechParams::cam`]).
    pub cam: CamProfile,
    /// Relative tolerance of the integrator, 1e-4.
    pub rtol: f64,
}

impl Default for MechSimpleParams {
    fn default() -> Self {
        let m = MechParams::default();
        Self {
            a_cp_m2: m.a_cp_m2,
            v_cp0_m3: m.v_cp0_m3,
            d_port_m: m.d_port_m,
            port_close_lift_m: m.port_close_lift_m,
            d_dv_m: m.d_cp_dv_m,
            v_ac_m3: m.v_ac_m3,
            cd: m.cd,
            a_max_m2: needle_seat_area_m2(m.x_nv_max_m, m.d_ns_m(), m.theta_ns_deg.to_radians(), m.seat_law),
            rho_kg_m3: m.rho_kg_m3,
            dp_transition_pa: m.dp_transition_pa,
            cam_ratio: m.cam_ratio,
            cam_phase_deg: m.cam_phase_deg,
            cam: m.cam,
            rtol: m.rtol,
        }
    }
}

impl MechSimpleParams {
    /// Check every field: sizes, volumes, `C_d`, area, density, cam ratio and tolerance
    /// positive (`port_close_lift_m` may be infinite), a valid cam whose swept volume stays below
    /// `V⁰_cp`, `rtol < 0.1`.
    pub fn validate(&self) -> Result<(), InjectorError> {
        for (f, v) in [
            ("a_cp_m2", self.a_cp_m2),
            ("v_cp0_m3", self.v_cp0_m3),
            ("d_port_m", self.d_port_m),
            ("d_dv_m", self.d_dv_m),
            ("v_ac_m3", self.v_ac_m3),
            ("cd", self.cd),
            ("a_max_m2", self.a_max_m2),
            ("rho_kg_m3", self.rho_kg_m3),
            ("dp_transition_pa", self.dp_transition_pa),
            ("cam_ratio", self.cam_ratio),
            ("rtol", self.rtol),
        ] {
            pos(f, v)?;
        }
        if !(self.port_close_lift_m > 0.0) {
            return Err(InjectorError::BadParameter { field: "port_close_lift_m", value: self.port_close_lift_m, allowed: "must be > 0 (may be inf)" });
        }
        nonneg("cam_phase_deg", self.cam_phase_deg.abs())?;
        self.cam.validate()?;
        if self.a_cp_m2 * self.cam.max_lift_m() >= self.v_cp0_m3 {
            return Err(InjectorError::BadParameter { field: "v_cp0_m3", value: self.v_cp0_m3, allowed: "must exceed a_cp_m2 * max cam lift" });
        }
        if self.rtol >= 0.1 {
            return Err(InjectorError::BadParameter { field: "rtol", value: self.rtol, allowed: "must be < 0.1" });
        }
        Ok(())
    }
}

/// Simplified mechanical unit injector, Eq. 4.33–4.34. The needle (`C*`, switched by
/// `S_T` = `drive_open`) and the bearing orifice (`q_out`) are in series without volume
/// between them, so `P_inj` is the algebraic solution of `C*·√(P_ac − P_inj) = q_out(P_inj)`
/// (for an ideal orifice `q_out` this is Eq. 4.34 with `P_inj → P_jb`).
#[derive(Debug, Clone)]
pub struct MechanicalSimpleInjector {
    p: MechSimpleParams,
    /// `[P_cp, P_ac]`.
    x: DVector<f64>,
    stepper: Stepper,
    p_inj: f64,
}

impl MechanicalSimpleInjector {
    /// At rest: pump and accumulator at the feed pressure `p_feed_pa` [Pa], `P_inj = 0`.
    pub fn new(p: MechSimpleParams, p_feed_pa: f64) -> Result<Self, InjectorError> {
        p.validate()?;
        nonneg("p_feed_pa", p_feed_pa)?;
        let x = DVector::from_vec(vec![p_feed_pa, p_feed_pa]);
        let stepper = Stepper::new(p.rtol, vec![1e3, 1e3], 1e-7);
        Ok(Self { p, x, stepper, p_inj: 0.0 })
    }
    /// `[P_cp, P_ac]`.
    pub fn state(&self) -> [f64; 2] {
        [self.x[0], self.x[1]]
    }

    fn p_inj_of(p: &MechSimpleParams, open: bool, pac: f64, q_out: &dyn Fn(f64) -> f64) -> f64 {
        let cs = p.cd * p.a_max_m2 * (2.0 / p.rho_kg_m3).sqrt();
        let s = if open { 1.0 } else { 0.0 };
        let g = |pi: f64| s * cs * signed_sqrt_reg(pac - pi, p.dp_transition_pa) - q_out(pi);
        solve_decreasing(&g, pac, 1e5 + 0.1 * pac.abs())
    }

    fn rhs(p: &MechSimpleParams, input: &InjectorInput, t: f64, x: &DVector<f64>, q_out: &dyn Fn(f64) -> f64) -> DVector<f64> {
        let (pcp, pac) = (x[0], x[1]);
        let (rho, dpt, ps) = (p.rho_kg_m3, p.dp_transition_pa, input.p_supply_pa);
        let crank = input.crank_deg + input.omega_rad_s * (t - input.t_s) * 180.0 / PI;
        let (z, dz) = p.cam.eval(p.cam_ratio * crank + p.cam_phase_deg);
        let zdot = dz * p.cam_ratio * input.omega_rad_s;
        let port = circle_area(p.d_port_m) * (1.0 - z / p.port_close_lift_m).clamp(0.0, 1.0);
        let q_in = orifice_flow_m3_s(p.cd * port, ps - pcp, rho, dpt);
        let q_dv = orifice_flow_m3_s(p.cd * circle_area(p.d_dv_m), pcp - pac, rho, dpt);
        let q_inj = if input.drive_open { q_out(Self::p_inj_of(p, true, pac, q_out)) } else { 0.0 };
        let v_cp = p.v_cp0_m3 - p.a_cp_m2 * z;
        let dpcp = effective_bulk_modulus_pa(pcp) / v_cp * (p.a_cp_m2 * zdot + q_in - q_dv);
        let dpac = effective_bulk_modulus_pa(pac) / p.v_ac_m3 * (q_dv - q_inj);
        DVector::from_vec(vec![dpcp, dpac])
    }
}

impl Injector for MechanicalSimpleInjector {
    fn step(&mut self, dt_s: f64, input: &InjectorInput, q_out: &dyn Fn(f64) -> f64) -> Result<InjectorOutput, InjectorError> {
        input.validate(dt_s)?;
        let p = self.p.clone();
        let inp = *input;
        let f = |t: f64, x: &DVector<f64>| Self::rhs(&p, &inp, t, x, q_out);
        let st = self.stepper.advance(input.t_s, dt_s, &mut self.x, &f, &|_, _| {})?;
        let pac = self.x[1];
        self.p_inj = if input.drive_open {
            Self::p_inj_of(&self.p, true, pac, q_out)
        } else {
            // Needle shut: the orifice side relaxes to where q_out = 0.
            Self::p_inj_of(&self.p, false, pac, q_out)
        };
        Ok(InjectorOutput {
            p_inj_pa: self.p_inj,
            q_inj_m3_s: if input.drive_open { q_out(self.p_inj) } else { 0.0 },
            needle_lift_m: 0.0,
            piezo_disp_m: 0.0,
            p_control_pa: pac,
            substeps: st.accepted,
            rejected: st.rejected,
        })
    }
    fn p_inj_pa(&self) -> f64 {
        self.p_inj
    }
    fn label(&self) -> &'static str {
        "mechanical_simple"
    }
    fn boxed_clone(&self) -> Box<dyn Injector + Send> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cam_eval_periodic() {
        let c = CamProfile::harmonic(150.0, 60.0, 3e-3);
        let (z, _) = c.eval(180.0);
        assert!((z - 3e-3).abs() < 1e-12);
        let (z2, _) = c.eval(180.0 + 720.0);
        assert!((z2 - z).abs() < 1e-15);
        assert_eq!(c.eval(0.0).0, 0.0);
    }
}
