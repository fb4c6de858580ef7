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
//!
//! # Layout
//! * `tr_bdf2`: the adaptive TR-BDF2 stepper shared by all four models (crate-private);
//! * `piezo`: [`PiezoInjector`], [`PiezoSimpleInjector`] and their parameters;
//! * `mechanical`: [`CamProfile`], [`MechanicalInjector`], [`MechanicalSimpleInjector`]
//!   and their parameters;
//! * this file: the [`Injector`] trait, its input/output and error types, the shared
//!   hydraulics (bulk modulus, orifice and seat laws) and the study-file [`InjectorSpec`].
//!
//! Everything public is re-exported here, so paths are `crate::injector::X`.

mod mechanical;
mod piezo;
mod tr_bdf2;

pub use mechanical::{CamProfile, MechParams, MechSimpleParams, MechanicalInjector, MechanicalSimpleInjector};
pub use piezo::{PiezoInjector, PiezoParams, PiezoSimpleInjector, PiezoSimpleParams};

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

// ---------------------------------------------------------------------------------------
// Errors, input, output
// ---------------------------------------------------------------------------------------

/// Why an injector could not be built or stepped.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InjectorError {
    /// A model parameter lies outside its allowed range.
    #[error("{field} = {value}: {allowed}")]
    BadParameter {
        /// Parameter (struct field) name.
        field: &'static str,
        /// Offending value, in the parameter's own units.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// A per-step input (step size, time, supply pressure, crank angle or speed, orifice
    /// law) is out of range.
    #[error("{field} = {value}: {allowed}")]
    BadInput {
        /// Input name.
        field: &'static str,
        /// Offending value, in the input's own units.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// The adaptive integrator shrank its substep below the minimum.
    #[error("injector integration failed at t = {t_s} s: step {h_s} s below minimum ({reason})")]
    StepTooSmall {
        /// Time reached when it gave up [s].
        t_s: f64,
        /// Substep size at that point [s].
        h_s: f64,
        /// What kept failing (Newton, non-finite right-hand side or error estimate).
        reason: &'static str,
    },
    /// The cam profile table is malformed (the message says how).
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
    /// Input at time `t_s` [s] with drive state `drive_open` and supply pressure
    /// `p_supply_pa` [Pa]; crank angle and speed 0 (enough for the piezo models).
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
    /// Accepted internal substeps in this step.
    pub substeps: u32,
    /// Rejected internal substeps (error too large or Newton failure) in this step.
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

    /// A copy of the injector in its current state: the cycle's adaptive steps and step
    /// splits rewind an injector advanced by a rejected try to the last accepted state
    /// (issue #15).
    fn boxed_clone(&self) -> Box<dyn Injector + Send>;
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

/// Solve the decreasing scalar equation `g(p) = 0` near `p0` (bracket expansion, then
/// bisection/secant). Used for the series needle + bearing orifice of Eq. 4.34 and for
/// the equilibrium bound of Eq. 4.24.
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

// ---------------------------------------------------------------------------------------
// Serde spec
// ---------------------------------------------------------------------------------------

/// Injector model as written in a study file (`model = "piezo"`, parameters optional,
/// each defaulting as documented on the parameter structs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum InjectorSpec {
    /// Full piezo-actuated injector, Eq. 4.23 ([`PiezoInjector`]).
    Piezo {
        /// Model parameters (defaults: [`PiezoParams::default`]).
        #[serde(default)]
        params: PiezoParams,
    },
    /// Simplified piezo injector, Eq. 4.24 ([`PiezoSimpleInjector`]).
    PiezoSimple {
        /// Model parameters (defaults: [`PiezoSimpleParams::default`]).
        #[serde(default)]
        params: PiezoSimpleParams,
    },
    /// Full mechanical unit injector, Eq. 4.25–4.32 ([`MechanicalInjector`]).
    Mechanical {
        /// Model parameters (defaults: [`MechParams::default`]).
        #[serde(default)]
        params: MechParams,
    },
    /// Simplified mechanical unit injector, Eq. 4.33–4.34
    /// ([`MechanicalSimpleInjector`]).
    MechanicalSimple {
        /// Model parameters (defaults: [`MechSimpleParams::default`]).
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
}
