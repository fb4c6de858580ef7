//! Injector dynamics (thesis §4.2, Eq. 4.5–4.34; parameters Table 6.5).
//!
//! Four models, all behind the [`Injector`] trait:
//!
//! * [`PiezoInjector`] — full piezo-actuated injector, Eq. 4.23, state
//!   `x = [x_pz, ẋ_pz, x_nv, ẋ_nv, P_cv, P_cc, P_inj]`:
//!   - piezo stack force `F_pz = −k33·x_pz + k33·d33·N_pz·v_pz` (Eq. 4.7), `k33 = E_pz·A_pz/L_pz`;
//!   - valve cluster `m_s1·ẍ = F_pz − k_s1·x − c_s1·ẋ − A_cv·P_cv` (Eq. 4.21);
//!   - needle `m_s2·ẍ_nv = −k_s2·x_nv − c_s2·ẋ_nv − A_p·P_cc + (A_nv − A_ns)·P_s` (Eq. 4.22);
//!   - chamber pressures `dP/dt = −β(P)/V·(dV/dt − Q_in + Q_out)` (Eq. 4.11, 4.14–4.16) with
//!     `β(P) = 1.2e9·(1 + 0.6·(P·1e−5)/600)` Pa (Eq. 4.12);
//!   - orifice flows `Q = sgn(ΔP)·C_d·A·√(2|ΔP|/ρ)` (Eq. 4.13, see "deviations");
//!   - needle-seat area `A(x_nv) = π/4·(d_ns + d_in)·√((d_ns − d_in)² + x_nv²)`,
//!     `d_in = d_ns − 2·x_nv·cos θ_ns·sin θ_ns` (Eq. 4.20, Fig. 4.6);
//!   - outflow to the bearing `Q_inj(P_inj)` supplied by the film solver (Eq. 4.16–4.19).
//! * [`PiezoSimpleInjector`] — Eq. 4.24: one volume,
//!   `dP_inj/dt = β/V_iv·(S_T·C*·sgn(P_s − P_inj)·√|P_s − P_inj| − Q_inj)`, `C* = C_d·A_max·√(2/ρ)`.
//! * [`MechanicalInjector`] — cam-driven unit injector, Eq. 4.25–4.32, state
//!   `x = [x_nv, ẋ_nv, P_cp, P_dv, P_ac, P_inj]`; plunger `V_cp = V⁰_cp − A_cp·z_p(θ_cs)` (4.29),
//!   delivery valve as a check valve with opening pressure `P_op_dv`, needle
//!   `m_s3·ẍ = −k_s3(x + x_pl) − c_s3·ẋ + (A_nv − A_ns)·P_ac` (4.31).
//! * [`MechanicalSimpleInjector`] — Eq. 4.33–4.34, state `[P_cp, P_ac]`.
//!
//! # Coupling to the film
//! Each `step` takes `q_out: &dyn Fn(P_inj) -> Q_inj` — the flow [m³/s] leaving the
//! injector into the bearing orifice as a function of the injection pressure. The film
//! solver's linearisation is `Q_inj = G·(P_inj − P_jb_eff)` with the Hagen–Poiseuille
//! conductance `G = π d⁴/(128 μ l)` (Eq. 4.18 integrated over a round orifice, Eq. 4.17);
//! [`Injector::step_linear`] and [`poiseuille_conductance_m3_s_pa`] cover that case. `q_out`
//! must be non-decreasing in `P_inj` (it is for any physical orifice).
//!
//! # Numerics
//! The systems are stiff (bulk modulus ≈ 1.2 GPa over volumes of tens of mm³ gives
//! eigenvalues up to ~10⁷ s⁻¹; contact stops are stiffer). Each `step(dt)` integrates with
//! TR-BDF2 (L-stable, 2nd order, Bank et al. 1985 / Hosea & Shampine 1996) with adaptive
//! substeps, the Hosea–Shampine embedded error estimate filtered through `(I − d·h·J)⁻¹`
//! (so stiff components do not force tiny steps), simplified Newton with a
//! finite-difference Jacobian (nalgebra LU). Accuracy is set by `rtol` and per-state
//! absolute tolerances, so the trace does not depend on the caller's `dt`.
//!
//! * √|ΔP| regularisation: below the transition pressure `dp_transition_pa` (default
//!   10 kPa) the flow law is the odd cubic `Q = k·√ΔP_t·(5/4·s − 1/4·s³)`, `s = ΔP/ΔP_t`,
//!   which matches value and slope of the √ law at `ΔP_t` and has the finite (laminar)
//!   conductance `5k/(4√ΔP_t)` at zero. Why: `d√ΔP/dΔP → ∞` at 0 makes the Jacobian
//!   singular and the ODE infinitely stiff at every equilibrium; physically the orifice
//!   flow turns laminar below a critical Reynolds number (Re ≈ 10–100, Merritt 1967), which
//!   for oil (μ ≈ 0.01–0.03 Pa·s, ρ = 900 kg/m³) through 0.2–3 mm orifices is at ΔP of order
//!   10²–10⁴ Pa. 10 kPa is 0.1 % of a 10 MPa supply, so the √ law is untouched where it
//!   matters.
//! * Stops: the control valve seats at `x_pz = 0` (closed; pressure pushes it shut) and
//!   the needle seats at `x_nv = 0` and hits its lift stop at `x_nv_max_m`. Stops are stiff
//!   one-sided spring–dampers (penalty contact: stiffness ≫ the parts' own stiffness,
//!   critical damping, damping ramped in over `stop_ramp_m` of penetration so the force is
//!   continuous, never adhesive). Penetration is below 0.5 % of the travel; areas and
//!   volumes use the travel clamped to the stops. A penalty (not a projection) keeps the
//!   right-hand side continuous, which the implicit integrator and its error control need.
//! * Cavitation: below 50 kPa ([`CAVITATION_KNEE_PA`]) the bulk modulus falls linearly to
//!   1e-3 of Eq. 4.12 at 0 Pa ([`effective_bulk_modulus_pa`]), so a chamber expanding
//!   without inflow stays near 0 Pa instead of holding tension. This is smooth (no
//!   clamping: a clamp after each substep ratchets mass into the chamber when parts
//!   oscillate). Pressures may dip a few kPa below 0 (within the knee).
//!
//! # Deviations from the printed equations (see module tests and the report)
//! * Eq. 4.13 prints `√(2ρ|ΔP|)` (a mass flow); Eq. 4.24's `C* = C_d·A·√(2/ρ)` shows the
//!   volumetric `√(2|ΔP|/ρ)` is meant. We use the latter everywhere.
//! * Moving-boundary terms: Eq. 4.23 prints `+A_cv·ẋ_pz` and `+A_cc·ẋ_nv` as `dV/dt`. With
//!   the forces of Eq. 4.21–4.22 (`−A_cv·P_cv`, `−A_p·P_cc`, lift positive) the pressure does
//!   work on those parts only if opening *reduces* the chamber volumes, so we use
//!   `dV_cv/dt = −A_cv·ẋ_pz`, `dV_cc/dt = −A_p·ẋ_nv` (energy-consistent), and
//!   `dV_nv/dt = +A_ns·ẋ_nv` (the needle tip leaves the sac as it lifts).
//! * Eq. 4.25 uses `sgn(P_cp − P_s)` for the pump *inflow*, and 4.30 `dV/dt = +A_cp·ż_p`
//!   against 4.29; we use inflow `∝ sgn(P_s − P_cp)` and `dV_cp/dt = −A_cp·ż_p` (from 4.29).
//! * A constant pump inlet area (4.25) vents the plunger through the feed port for the
//!   whole stroke (≈ 0.3 MPa at 3000 rpm with our sizes); like a real jerk pump the port
//!   here is covered linearly over the first `port_close_lift_m` of plunger lift
//!   (set it to `f64::INFINITY` for the printed model).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

// ---------------------------------------------------------------------------------------
// Errors, input, output
// ---------------------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq, Error)]
pub enum InjectorError {
    #[error("{field} = {value}: {allowed}")]
    BadParameter { field: &'static str, value: f64, allowed: &'static str },
    #[error("{field} = {value}: {allowed}")]
    BadInput { field: &'static str, value: f64, allowed: &'static str },
    #[error("injector integration failed at t = {t_s} s: step {h_s} s below minimum ({reason})")]
    StepTooSmall { t_s: f64, h_s: f64, reason: &'static str },
    #[error("cam profile: {0}")]
    BadCam(String),
}

/// Per-step input from the time integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InjectorInput {
    /// Time at the start of the step [s].
    pub t_s: f64,
    /// Square drive (piezo at `v_pz_max_v`, or `S_T = 1`); held constant over the step.
    /// Sample the rule at the step *midpoint* (`θc + Δθ/2`): then window edges lying on
    /// the step grid switch at the same instant for every `dt` (sampling at the step start
    /// with inclusive windows delays the closing by one step).
    pub drive_open: bool,
    /// Supply (rail) pressure `P_s` [Pa]; for the mechanical injector the feed pressure.
    pub p_supply_pa: f64,
    /// Crank angle at the start of the step [deg] (mechanical injector cam drive).
    pub crank_deg: f64,
    /// Crank speed [rad/s]; the crank angle advances as `θc + ω·(t − t_s)` inside the step.
    pub omega_rad_s: f64,
}

impl InjectorInput {
    pub fn new(t_s: f64, drive_open: bool, p_supply_pa: f64) -> Self {
        Self { t_s, drive_open, p_supply_pa, crank_deg: 0.0, omega_rad_s: 0.0 }
    }
    /// From a rule's [`crate::injection::InjectorDrive`].
    pub fn from_drive(t_s: f64, d: crate::injection::InjectorDrive, crank_deg: f64, omega_rad_s: f64) -> Self {
        Self { t_s, drive_open: d.open, p_supply_pa: d.p_supply_pa, crank_deg, omega_rad_s }
    }
    fn validate(&self, dt_s: f64) -> Result<(), InjectorError> {
        let bad = |field, value, allowed| Err(InjectorError::BadInput { field, value, allowed });
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return bad("dt_s", dt_s, "must be finite and > 0");
        }
        if !self.t_s.is_finite() {
            return bad("t_s", self.t_s, "must be finite");
        }
        if !(self.p_supply_pa.is_finite() && self.p_supply_pa >= 0.0) {
            return bad("p_supply_pa", self.p_supply_pa, "must be finite and >= 0");
        }
        if !self.crank_deg.is_finite() {
            return bad("crank_deg", self.crank_deg, "must be finite");
        }
        if !self.omega_rad_s.is_finite() {
            return bad("omega_rad_s", self.omega_rad_s, "must be finite");
        }
        Ok(())
    }
}

/// State after a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InjectorOutput {
    /// Injection pressure `P_inj` at the end of the step [Pa].
    pub p_inj_pa: f64,
    /// Flow into the bearing orifice `Q_inj = q_out(P_inj)` at the end of the step [m³/s].
    pub q_inj_m3_s: f64,
    /// Needle lift `x_nv` [m] (clamped to the stops).
    pub needle_lift_m: f64,
    /// Piezo stack / control valve displacement `x_pz` [m] (0 for mechanical injectors).
    pub piezo_disp_m: f64,
    /// Control chamber `P_cc` (piezo) or accumulator `P_ac` (mechanical) pressure [Pa].
    pub p_control_pa: f64,
    /// Accepted / rejected internal substeps in this step.
    pub substeps: u32,
    pub rejected: u32,
}

/// Common interface of the injector models.
pub trait Injector {
    /// Advance by `dt_s` from `input.t_s`. `q_out(P_inj)` is the outflow into the bearing
    /// orifice [m³/s], non-decreasing in `P_inj` [Pa].
    fn step(&mut self, dt_s: f64, input: &InjectorInput, q_out: &dyn Fn(f64) -> f64) -> Result<InjectorOutput, InjectorError>;

    /// [`step`](Self::step) with the linear orifice law `Q = G·(P_inj − P_jb)`.
    fn step_linear(&mut self, dt_s: f64, input: &InjectorInput, g_m3_s_pa: f64, p_jb_pa: f64) -> Result<InjectorOutput, InjectorError> {
        if !(g_m3_s_pa.is_finite() && g_m3_s_pa >= 0.0) {
            return Err(InjectorError::BadInput { field: "g_m3_s_pa", value: g_m3_s_pa, allowed: "must be finite and >= 0" });
        }
        if !p_jb_pa.is_finite() {
            return Err(InjectorError::BadInput { field: "p_jb_pa", value: p_jb_pa, allowed: "must be finite" });
        }
        self.step(dt_s, input, &|p| g_m3_s_pa * (p - p_jb_pa))
    }

    /// Current injection pressure [Pa].
    fn p_inj_pa(&self) -> f64;

    /// Model name.
    fn label(&self) -> &'static str;
}

/// Hagen–Poiseuille conductance of a round orifice, `G = π d⁴/(128 μ l)` [m³/(s·Pa)]
/// (Eq. 4.18 integrated over the cross-section, Eq. 4.17).
pub fn poiseuille_conductance_m3_s_pa(d_m: f64, l_m: f64, mu_pa_s: f64) -> f64 {
    PI * d_m.powi(4) / (128.0 * mu_pa_s * l_m)
}

// ---------------------------------------------------------------------------------------
// Physics helpers
// ---------------------------------------------------------------------------------------

/// Bulk modulus, Eq. 4.12: `β = 1.2e9·(1 + 0.6·(P·1e−5)/600)` [Pa] (P in Pa, the 1e−5
/// converts to bar). Negative pressures use β(0).
pub fn bulk_modulus_pa(p_pa: f64) -> f64 {
    1.2e9 * (1.0 + 0.6 * (p_pa.max(0.0) * 1e-5) / 600.0)
}

/// Pressure below which the lumped oil is treated as gas-laden [Pa] (module docs).
pub const CAVITATION_KNEE_PA: f64 = 5e4;

/// Bulk modulus used in the chamber equations: Eq. 4.12 above [`CAVITATION_KNEE_PA`],
/// falling linearly to 1e-3 of it at 0 Pa and below (entrained air/vapour make the
/// mixture soft at low pressure, Merritt 1967 §2.2). An expanding chamber with no
/// inflow then approaches 0 Pa asymptotically instead of going to large tension.
pub fn effective_bulk_modulus_pa(p_pa: f64) -> f64 {
    bulk_modulus_pa(p_pa) * (p_pa / CAVITATION_KNEE_PA).clamp(1e-3, 1.0)
}

/// Regularised `sgn(Δ)·√|Δ|` [√Pa]: exact for `|Δ| ≥ dp_t`, odd cubic below (value and
/// slope continuous at `dp_t`, finite slope `5/(4√dp_t)` at 0).
pub fn signed_sqrt_reg(dp_pa: f64, dp_t_pa: f64) -> f64 {
    let a = dp_pa.abs();
    if a >= dp_t_pa {
        dp_pa.signum() * a.sqrt()
    } else {
        let s = dp_pa / dp_t_pa;
        dp_t_pa.sqrt() * (1.25 * s - 0.25 * s * s * s)
    }
}

/// Orifice flow, Eq. 4.13 (volumetric form): `Q = C_d·A·√(2/ρ)·sgn(ΔP)√|ΔP|` [m³/s].
pub fn orifice_flow_m3_s(cd_area_m2: f64, dp_pa: f64, rho_kg_m3: f64, dp_t_pa: f64) -> f64 {
    if cd_area_m2 <= 0.0 {
        return 0.0;
    }
    cd_area_m2 * (2.0 / rho_kg_m3).sqrt() * signed_sqrt_reg(dp_pa, dp_t_pa)
}

/// Needle-seat flow area law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SeatAreaLaw {
    /// Eq. 4.20 as printed.
    #[default]
    Thesis,
    /// Conical-frustum curtain area `π·x·sin θ·(d_ns − x·sin θ·cos θ)` (textbook form; used
    /// to quantify the difference, see report).
    Frustum,
}

/// Needle-seat flow area [m²] at lift `x_m` (clamped ≥ 0).
pub fn needle_seat_area_m2(x_m: f64, d_ns_m: f64, theta_ns_rad: f64, law: SeatAreaLaw) -> f64 {
    let x = x_m.max(0.0);
    let (s, c) = theta_ns_rad.sin_cos();
    match law {
        SeatAreaLaw::Thesis => {
            let d_in = (d_ns_m - 2.0 * x * c * s).max(0.0);
            PI / 4.0 * (d_ns_m + d_in) * ((d_ns_m - d_in).powi(2) + x * x).sqrt()
        }
        SeatAreaLaw::Frustum => PI * x * s * (d_ns_m - x * s * c).max(0.0),
    }
}

/// One-sided penalty stop force on a part at `x` moving at `v`, travel `[lo, hi]`.
fn stop_force(x: f64, v: f64, lo: f64, hi: f64, k: f64, c: f64, ramp: f64) -> f64 {
    let mut f = 0.0;
    if x < lo {
        let pen = lo - x;
        f += (k * pen - c * v * (pen / ramp).min(1.0)).max(0.0);
    }
    if x > hi {
        let pen = x - hi;
        f -= (k * pen + c * v * (pen / ramp).min(1.0)).max(0.0);
    }
    f
}

fn circle_area(d_m: f64) -> f64 {
    PI / 4.0 * d_m * d_m
}

fn pos(field: &'static str, v: f64) -> Result<(), InjectorError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(InjectorError::BadParameter { field, value: v, allowed: "must be finite and > 0" }) }
}
fn nonneg(field: &'static str, v: f64) -> Result<(), InjectorError> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(InjectorError::BadParameter { field, value: v, allowed: "must be finite and >= 0" }) }
}

// ---------------------------------------------------------------------------------------
// Stiff integrator: adaptive TR-BDF2
// ---------------------------------------------------------------------------------------

const GAMMA: f64 = 2.0 - std::f64::consts::SQRT_2; // TR stage fraction
const D: f64 = GAMMA / 2.0; // implicit coefficient of both stages
const W: f64 = std::f64::consts::SQRT_2 / 4.0;

/// Adaptive TR-BDF2 state carried between outer steps (last good substep size).
#[derive(Debug, Clone)]
struct Stepper {
    h_s: f64,
    rtol: f64,
    atol: DVector<f64>,
}

#[derive(Debug, Clone, Copy, Default)]
struct StepStats {
    accepted: u32,
    rejected: u32,
}

impl Stepper {
    fn new(rtol: f64, atol: Vec<f64>, h0_s: f64) -> Self {
        Self { h_s: h0_s, rtol, atol: DVector::from_vec(atol) }
    }

    fn jacobian(f: &dyn Fn(f64, &DVector<f64>) -> DVector<f64>, t: f64, y: &DVector<f64>, fy: &DVector<f64>, atol: &DVector<f64>) -> DMatrix<f64> {
        let n = y.len();
        let mut j = DMatrix::zeros(n, n);
        let mut yp = y.clone();
        for k in 0..n {
            let dy = 1e-7 * y[k].abs().max(atol[k] * 1e3);
            yp[k] = y[k] + dy;
            let fp = f(t, &yp);
            yp[k] = y[k];
            for i in 0..n {
                j[(i, k)] = (fp[i] - fy[i]) / dy;
            }
        }
        j
    }

    fn wnorm(&self, e: &DVector<f64>, y0: &DVector<f64>, y1: &DVector<f64>) -> f64 {
        let n = e.len();
        let mut s = 0.0;
        for i in 0..n {
            let w = self.atol[i] + self.rtol * y0[i].abs().max(y1[i].abs());
            s += (e[i] / w).powi(2);
        }
        (s / n as f64).sqrt()
    }

    /// Solve `z − D·h·f(t, z) = rhs` by simplified Newton with `lu` of `I − D·h·J`.
    fn newton(
        &self,
        f: &dyn Fn(f64, &DVector<f64>) -> DVector<f64>,
        t: f64,
        h: f64,
        rhs: &DVector<f64>,
        z0: DVector<f64>,
        lu: &nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
        yref: &DVector<f64>,
    ) -> Option<DVector<f64>> {
        let mut z = z0;
        let mut prev = f64::INFINITY;
        for _ in 0..12 {
            let fz = f(t, &z);
            if fz.iter().any(|v| !v.is_finite()) {
                return None;
            }
            let res = rhs - &z + fz * (D * h);
            let dz = lu.solve(&res)?;
            z += &dz;
            let nd = self.wnorm(&dz, yref, &z);
            if !nd.is_finite() || nd > 2.0 * prev {
                return None;
            }
            if nd < 1e-3 {
                return Some(z);
            }
            prev = nd;
        }
        None
    }

    /// Integrate `y' = f(t, y)` from `t0` over `dt`; `project(y_old, y_new)` is applied
    /// after every accepted substep (bounds known a priori).
    fn advance(
        &mut self,
        t0: f64,
        dt: f64,
        y: &mut DVector<f64>,
        f: &dyn Fn(f64, &DVector<f64>) -> DVector<f64>,
        project: &dyn Fn(&DVector<f64>, &mut DVector<f64>),
    ) -> Result<StepStats, InjectorError> {
        let n = y.len();
        let t_end = t0 + dt;
        let mut t = t0;
        let mut st = StepStats::default();
        let h_min = 1e-15_f64.max(dt * 1e-12);
        let mut h = self.h_s.min(dt);
        let eye = DMatrix::<f64>::identity(n, n);
        while t < t_end {
            let last = t + h >= t_end - 1e-12 * dt;
            if last {
                h = t_end - t;
            }
            let fy = f(t, y);
            if fy.iter().any(|v| !v.is_finite()) {
                return Err(InjectorError::StepTooSmall { t_s: t, h_s: h, reason: "non-finite right-hand side" });
            }
            let jac = Self::jacobian(f, t, y, &fy, &self.atol);
            let mut reason = "Newton did not converge";
            let result = loop {
                let m = &eye - &jac * (D * h);
                let lu = m.lu();
                // Stage 1 (trapezoid to t + γh).
                let rhs1 = &*y + &fy * (D * h);
                let Some(zg) = self.newton(f, t + GAMMA * h, h, &rhs1, y.clone(), &lu, y) else {
                    break None;
                };
                let fg = f(t + GAMMA * h, &zg);
                // Stage 2 (BDF2 to t + h).
                let rhs2 = &*y + (&fy + &fg) * (W * h);
                let pred = &zg + (&zg - &*y) * ((1.0 - GAMMA) / GAMMA);
                let Some(y1) = self.newton(f, t + h, h, &rhs2, pred, &lu, y) else {
                    break None;
                };
                let f1 = f(t + h, &y1);
                // Hosea–Shampine estimate, filtered by (I − D h J)^{-1}.
                let est_raw = (&fy * ((1.0 - 4.0 * W) / 3.0) + &fg * (1.0 / 3.0) - &f1 * (2.0 * D / 3.0)) * h;
                let est = lu.solve(&est_raw).unwrap_or(est_raw);
                let err = self.wnorm(&est, y, &y1);
                if !err.is_finite() {
                    reason = "non-finite error estimate";
                    break None;
                }
                break Some((y1, err));
            };
            match result {
                Some((mut y1, err)) if err <= 1.0 => {
                    project(y, &mut y1);
                    *y = y1;
                    t = if last { t_end } else { t + h };
                    st.accepted += 1;
                    let fac = (0.9 * err.max(1e-10).powf(-1.0 / 3.0)).clamp(0.2, 4.0);
                    if !last {
                        h *= fac;
                        self.h_s = h;
                    } else {
                        // Remember the controller's choice, not the truncated last piece.
                        self.h_s = self.h_s.max(h * fac).min(dt.max(self.h_s));
                    }
                }
                Some((_, err)) => {
                    st.rejected += 1;
                    h *= (0.9 * err.powf(-1.0 / 3.0)).clamp(0.1, 0.9);
                }
                None => {
                    st.rejected += 1;
                    h *= 0.25;
                }
            }
            if h < h_min {
                return Err(InjectorError::StepTooSmall { t_s: t, h_s: h, reason });
            }
        }
        Ok(st)
    }
}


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
    pub fn validate(&self) -> Result<(), InjectorError> {
        for (f, v) in [
            ("a_pz_m2", self.a_pz_m2), ("l_pz_m", self.l_pz_m), ("n_pz", self.n_pz), ("e_pz_pa", self.e_pz_pa),
            ("d33_m_v", self.d33_m_v), ("m_s1_kg", self.m_s1_kg), ("m_s2_kg", self.m_s2_kg), ("a_cv_m2", self.a_cv_m2),
            ("a_ns_m2", self.a_ns_m2), ("a_p_m2", self.a_p_m2), ("rho_kg_m3", self.rho_kg_m3), ("cd", self.cd),
            ("d_z_m", self.d_z_m), ("d_a_m", self.d_a_m), ("d_cv_seat_m", self.d_cv_seat_m), ("v_cv_m3", self.v_cv_m3),
            ("v_cc_m3", self.v_cc_m3), ("v_nv_m3", self.v_nv_m3), ("x_nv_max_m", self.x_nv_max_m),
            ("dp_transition_pa", self.dp_transition_pa), ("k_stop_cv_n_m", self.k_stop_cv_n_m),
            ("k_stop_nv_n_m", self.k_stop_nv_n_m), ("rtol", self.rtol),
        ] {
            pos(f, v)?;
        }
        for (f, v) in [
            ("v_pz_max_v", self.v_pz_max_v), ("eps33_f_m", self.eps33_f_m), ("k_s1_n_m", self.k_s1_n_m),
            ("k_s2_n_m", self.k_s2_n_m), ("c_s1_n_s_m", self.c_s1_n_s_m), ("c_s2_n_s_m", self.c_s2_n_s_m),
            ("p_tank_pa", self.p_tank_pa), ("p_inj_init_pa", self.p_inj_init_pa),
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
    pub rtol: f64,
    pub p_inj_init_pa: f64,
}

impl Default for PiezoSimpleParams {
    fn default() -> Self {
        let full = PiezoParams::default();
        Self {
            v_iv_m3: full.v_nv_m3,
            cd: full.cd,
            a_max_m2: full.seat_area_max_m2(),
            rho_kg_m3: full.rho_kg_m3,
            dp_transition_pa: full.dp_transition_pa,
            rtol: full.rtol,
            p_inj_init_pa: 0.0,
        }
    }
}

impl PiezoSimpleParams {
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
    pub fn new(p: PiezoSimpleParams) -> Result<Self, InjectorError> {
        p.validate()?;
        let x = DVector::from_vec(vec![p.p_inj_init_pa]);
        let stepper = Stepper::new(p.rtol, vec![1e3], 1e-7);
        Ok(Self { p, x, stepper, last_open: None })
    }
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
        Ok(InjectorOutput {
            p_inj_pa: pinj,
            q_inj_m3_s: q_out(pinj),
            needle_lift_m: 0.0,
            piezo_disp_m: 0.0,
            p_control_pa: pinj,
            substeps: st.accepted,
            rejected: st.rejected,
        })
    }
    fn p_inj_pa(&self) -> f64 {
        self.x[0]
    }
    fn label(&self) -> &'static str {
        "piezo_simple"
    }
}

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
    /// Table 6.5 needle and seat areas (25, 8 mm²).
    pub a_nv_m2: f64,
    pub a_ns_m2: f64,
    pub theta_ns_deg: f64,
    pub seat_law: SeatAreaLaw,
    /// Needle lift stop 0.3 mm.
    pub x_nv_max_m: f64,
    pub k_stop_nv_n_m: f64,
    pub cd: f64,
    pub rho_kg_m3: f64,
    pub dp_transition_pa: f64,
    /// Camshaft angle = ratio × crank angle + phase; 0.5 for a 4-stroke engine.
    pub cam_ratio: f64,
    pub cam_phase_deg: f64,
    /// Default: 3 mm harmonic lift over camshaft 150°–210° (crank 300°–420° at ratio 0.5,
    /// around firing TDC like R1).
    pub cam: CamProfile,
    pub rtol: f64,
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
    pub fn validate(&self) -> Result<(), InjectorError> {
        for (f, v) in [
            ("a_cp_m2", self.a_cp_m2), ("v_cp0_m3", self.v_cp0_m3), ("d_port_m", self.d_port_m),
            ("port_close_lift_m", self.port_close_lift_m), ("d_cp_dv_m", self.d_cp_dv_m), ("d_dv_ac_m", self.d_dv_ac_m),
            ("v_dv_m3", self.v_dv_m3), ("v_ac_m3", self.v_ac_m3), ("v_nv_m3", self.v_nv_m3), ("m_s3_kg", self.m_s3_kg),
            ("a_ns_m2", self.a_ns_m2), ("x_nv_max_m", self.x_nv_max_m), ("k_stop_nv_n_m", self.k_stop_nv_n_m),
            ("cd", self.cd), ("rho_kg_m3", self.rho_kg_m3), ("dp_transition_pa", self.dp_transition_pa),
            ("cam_ratio", self.cam_ratio), ("rtol", self.rtol),
        ] {
            if f == "port_close_lift_m" && v == f64::INFINITY {
                continue;
            }
            pos(f, v)?;
        }
        for (f, v) in [("p_open_dv_pa", self.p_open_dv_pa), ("k_s3_n_m", self.k_s3_n_m), ("x_pl_m", self.x_pl_m), ("c_s3_n_s_m", self.c_s3_n_s_m), ("p_inj_init_pa", self.p_inj_init_pa), ("cam_phase_deg", self.cam_phase_deg.abs())] {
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
        let q_dv_ac = orifice_flow_m3_s(p.cd * circle_area(p.d_dv_ac_m), pdv - pac, rho, dpt).max(0.0)
            * ramp01(pdv - p.p_open_dv_pa, dpt);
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
}

// ---------------------------------------------------------------------------------------
// Mechanical unit injector, simplified (Eq. 4.33–4.34)
// ---------------------------------------------------------------------------------------

/// Solve the decreasing scalar equation `g(p) = 0` near `p0` (bracket expansion, then
/// bisection/secant). Used for the series needle + bearing orifice of Eq. 4.34.
fn solve_decreasing(g: &dyn Fn(f64) -> f64, p0: f64, scale: f64) -> f64 {
    let (mut lo, mut hi) = (p0 - scale, p0 + scale);
    let mut it = 0;
    while g(lo) < 0.0 && it < 60 {
        lo -= (hi - lo).max(scale);
        it += 1;
    }
    while g(hi) > 0.0 && it < 120 {
        hi += (hi - lo).max(scale);
        it += 1;
    }
    let (mut glo, mut ghi) = (g(lo), g(hi));
    for _ in 0..200 {
        let mid = if glo.is_finite() && ghi.is_finite() && glo != ghi {
            let s = lo + (hi - lo) * glo / (glo - ghi);
            if s > lo && s < hi { 0.5 * (s + 0.5 * (lo + hi)) } else { 0.5 * (lo + hi) }
        } else {
            0.5 * (lo + hi)
        };
        let gm = g(mid);
        if gm > 0.0 {
            lo = mid;
            glo = gm;
        } else {
            hi = mid;
            ghi = gm;
        }
        if hi - lo <= 1e-12 * (1.0 + mid.abs()) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Eq. 4.33–4.34 parameters (defaults as [`MechParams`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MechSimpleParams {
    pub a_cp_m2: f64,
    pub v_cp0_m3: f64,
    pub d_port_m: f64,
    pub port_close_lift_m: f64,
    /// Delivery-valve passage, two-way as printed in Eq. 4.33–4.34, Ø1.0 mm.
    pub d_dv_m: f64,
    pub v_ac_m3: f64,
    pub cd: f64,
    /// Maximum needle-seat area A_max (Eq. 4.20 at the 0.3 mm stop, Table 6.5 seat).
    pub a_max_m2: f64,
    pub rho_kg_m3: f64,
    pub dp_transition_pa: f64,
    pub cam_ratio: f64,
    pub cam_phase_deg: f64,
    pub cam: CamProfile,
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
    pub fn validate(&self) -> Result<(), InjectorError> {
        for (f, v) in [("a_cp_m2", self.a_cp_m2), ("v_cp0_m3", self.v_cp0_m3), ("d_port_m", self.d_port_m), ("d_dv_m", self.d_dv_m), ("v_ac_m3", self.v_ac_m3), ("cd", self.cd), ("a_max_m2", self.a_max_m2), ("rho_kg_m3", self.rho_kg_m3), ("dp_transition_pa", self.dp_transition_pa), ("cam_ratio", self.cam_ratio), ("rtol", self.rtol)] {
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
}

// ---------------------------------------------------------------------------------------
// Serde spec
// ---------------------------------------------------------------------------------------

/// Injector model as written in a study file (`model = "piezo"`, parameters optional,
/// each defaulting as documented on the parameter structs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum InjectorSpec {
    Piezo {
        #[serde(default)]
        params: PiezoParams,
    },
    PiezoSimple {
        #[serde(default)]
        params: PiezoSimpleParams,
    },
    Mechanical {
        #[serde(default)]
        params: MechParams,
    },
    MechanicalSimple {
        #[serde(default)]
        params: MechSimpleParams,
    },
}

impl InjectorSpec {
    /// Build the injector at rest; `p_supply_pa` is the initial rail/feed pressure.
    pub fn build(&self, p_supply_pa: f64) -> Result<Box<dyn Injector + Send>, InjectorError> {
        Ok(match self {
            InjectorSpec::Piezo { params } => Box::new(PiezoInjector::new(params.clone(), p_supply_pa)?),
            InjectorSpec::PiezoSimple { params } => Box::new(PiezoSimpleInjector::new(params.clone())?),
            InjectorSpec::Mechanical { params } => Box::new(MechanicalInjector::new(params.clone(), p_supply_pa)?),
            InjectorSpec::MechanicalSimple { params } => Box::new(MechanicalSimpleInjector::new(params.clone(), p_supply_pa)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bulk_modulus_eq_4_12() {
        assert_eq!(bulk_modulus_pa(0.0), 1.2e9);
        // 10 MPa = 100 bar: 1 + 0.6·100/600 = 1.1
        assert!((bulk_modulus_pa(10e6) - 1.32e9).abs() < 1.0);
    }

    #[test]
    fn sqrt_reg_continuous_and_finite() {
        let t = 1e4;
        for &d in &[0.0, 1e-300, -1e-300, 1.0, -1.0, t, -t, 2.0 * t] {
            assert!(signed_sqrt_reg(d, t).is_finite());
        }
        assert_eq!(signed_sqrt_reg(0.0, t), 0.0);
        let (a, b) = (signed_sqrt_reg(t * (1.0 - 1e-9), t), signed_sqrt_reg(t * (1.0 + 1e-9), t));
        assert!((a - b).abs() < 1e-6);
        // slope continuity at dp_t
        let h = 1e-3;
        let sl = (signed_sqrt_reg(t, t) - signed_sqrt_reg(t - h, t)) / h;
        let sr = (signed_sqrt_reg(t + h, t) - signed_sqrt_reg(t, t)) / h;
        assert!((sl - sr).abs() / sr < 1e-3);
        // monotone
        let mut prev = f64::NEG_INFINITY;
        for i in -200..=200 {
            let v = signed_sqrt_reg(i as f64 * 100.0, t);
            assert!(v > prev);
            prev = v;
        }
    }

    #[test]
    fn seat_area_laws() {
        let d = (4.0 * 8e-6 / PI).sqrt();
        let th = 30f64.to_radians();
        assert_eq!(needle_seat_area_m2(0.0, d, th, SeatAreaLaw::Frustum), 0.0);
        // Eq. 4.20 at zero lift is exactly zero too (d_in = d_ns).
        assert_eq!(needle_seat_area_m2(0.0, d, th, SeatAreaLaw::Thesis), 0.0);
        assert!(needle_seat_area_m2(-1e-3, d, th, SeatAreaLaw::Thesis) == 0.0);
        let a = needle_seat_area_m2(0.5e-3, d, th, SeatAreaLaw::Thesis);
        assert!(a > 2e-6 && a < 4e-6, "{a}");
    }

    #[test]
    fn trbdf2_order_and_stiff_decay() {
        // y' = -y, y(0) = 1 → e^{-1}; with rtol tight the result is accurate.
        let mut st = Stepper::new(1e-8, vec![1e-12], 1e-3);
        let mut y = DVector::from_element(1, 1.0);
        st.advance(0.0, 1.0, &mut y, &|_t, y| -y.clone(), &|_, _| {}).unwrap();
        assert!((y[0] - (-1.0f64).exp()).abs() < 1e-6, "{}", y[0]);
        // Very stiff: y' = -1e9 (y - cos t): follows cos t without tiny steps.
        let mut st = Stepper::new(1e-5, vec![1e-8], 1e-3);
        let mut y = DVector::from_element(1, 0.0);
        let stats = st.advance(0.0, 1.0, &mut y, &|t, y| DVector::from_element(1, -1e9 * (y[0] - t.cos())), &|_, _| {}).unwrap();
        assert!((y[0] - 1f64.cos()).abs() < 1e-5);
        assert!(stats.accepted < 2000, "{stats:?}");
    }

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
