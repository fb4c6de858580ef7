//! Case (III): flexible crankshaft coupled to the slider-crank and to two film bearings
//! (thesis §2.3, §2.3.4, §5.1.4 and Fig. 5.4; papers J1/J2 in App. B).
//!
//! # Model
//!
//! The crankshaft is the Nelson & McVaugh finite-element rotor of [`crate::rotor`]
//! (4 DOF per node: x, y, β, Γ; rotary inertia and gyroscopics), Eq. 2.20:
//!
//! ```text
//!     M q̈ + Ω G q̇ + K q = f_b + f_crank                                (Eq. 2.20)
//! ```
//!
//! * `f_b` — the film force of each bearing, at its node, from the node's position and
//!   velocity (a finite-difference film or a closed-form one; the journal is taken as
//!   aligned in its bearing: node tilts do not enter the film).
//! * `f_crank` — the crank, a rigid body fixed to the crank node C (the case-III coupling
//!   node, q1…q4 of Fig. 5.4): its mass m_c moves with (x_C, y_C), its diametral inertia
//!   I_cd with (β, Γ); it receives the rod force f_A at the crank pin
//!   A = C + (r_c cos θ − h_p Γ, r_c sin θ + h_p β, −h_p) (Eq. 2.12–2.13 linearised in
//!   the small tilts: the exact expressions differ by terms of order r_c β², below
//!   1e-6 of the kinematic ones here), and its mass centre at e_c from C gives the
//!   unbalance m_c e_c Ω² and the gravity moment.
//!
//! The piston and rod rows of A (Eq. 2.16–2.18, rows 1–8 and 15–16 of App. A) are linear
//! in the crank-pin acceleration, so for a given state the rod force is affine in it:
//! `f_A = f_A⁰ + J_A a_A` with `a_A = a_kin + P q̈_C`, P = [[1, 0, 0, −h_p], [0, 1, h_p, 0]].
//! [`pin_load`] evaluates f_A⁰ and J_A from those rows (three solves of the rows: exact,
//! not a finite difference). This is the block elimination of the thesis's global matrix
//! `M̃ b = c` of size ndof + 12 (Fig. 5.4): the 12 mechanism unknowns that are not shared
//! with the rotor are solved for in terms of the 4 shared ones, which leaves the rotor
//! equations with an added mass −Pᵀ J_A P at the crank node and the force Pᵀ f_A⁰ (plus
//! the moments h_p f_A and r_c f_Az). The out-of-plane rows (N, f_Bz, f_Cz) decouple. The
//! crank speed is prescribed (θ̈ = 0, the drive torque is then a reaction).
//!
//! # Time integration
//!
//! The FE system is stiff (the highest element modes of the 20-element compressor shaft
//! lie above 10⁶ Hz) and its high modes must not ring through the periodicity test, so
//! the average-acceleration Newmark of [`crate::cycle`] is replaced by **HHT-α**
//! (Hilber–Hughes–Taylor): unconditionally stable, second-order accurate, and dissipating
//! the modes above the step's Nyquist frequency (spectral radius (1+α)/(1−α) per step;
//! default α = −0.1, i.e. 0.82). Each step is solved by Newton on q_{n+1} with the full
//! ndof×ndof Jacobian: mass, stiffness, gyroscopics and added mass exact, the film part
//! (a 2×2 block per bearing node, along q with q̇ following the Newmark relation) by
//! forward differences — two extra film solves per bearing, refreshed on the first and
//! then every third iteration (modified Newton; the residual is always exact). The crank
//! angle is the independent variable, as in [`crate::cycle::run_cycle`], and cycles are
//! repeated until the orbits of all bearing nodes change by less than `periodic_tol` ×
//! clearance at every step — and with JFO cavitation each film's content ∫θh dA by less
//! than `periodic_tol` of its largest in the cycle. A period-two orbit ends the run as
//! [`CycleError::PeriodTwo`], and one that stops settling as [`CycleError::NotSettling`], as
//! in case II.

use crate::bearing::{Bearing, JournalState};
use crate::cycle::{CycleError, CycleResult, CycleSample, CycleSettings, Periodicity, content_change, fd_step_max, noise_tolerance, orbit_change, unresolved_fd_step};
use crate::film::FilmResult;
use crate::loads::CylinderPressure;
use crate::mechanism::SliderCrank;
use crate::reynolds::FilmError;
use crate::rotor::{Dof, Rotor, RotorError, RotorSpec, dof_index};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::f64::consts::PI;

/// Which crank model a candidate of a `[rotor]` study runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrankCase {
    /// Case II: rigid crank, centre carried by the upper-bearing film, no tilt ([`crate::cycle`]).
    CaseIi,
    /// Case III: flexible crankshaft on two film bearings (this module).
    CaseIii,
}

impl CrankCase {
    /// The label of the candidate (its `layout` column).
    pub fn label(self) -> &'static str {
        match self {
            CrankCase::CaseIi => "case II",
            CrankCase::CaseIii => "case III",
        }
    }
}

/// Built-in rotors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RotorPreset {
    /// [`RotorSpec::thesis_compressor`]: the J1/J2 compressor shaft (assumptions listed there).
    #[default]
    Compressor,
}

/// Case-III parameters that are not the shaft's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexSettings {
    /// Diametral moment of inertia of the crank about C, kg·m² (the thesis's I_cx = I_cy,
    /// not given for the compressor).
    pub crank_diametral_inertia_kg_m2: f64,
    /// HHT α in [−1/3, 0]; 0 is the average-acceleration Newmark (no dissipation).
    pub hht_alpha: f64,
}

/// Default crank diametral inertia, 1e-5 kg·m²: the crank's 0.1 kg (Table 6.1) at a
/// radius of gyration of 10 mm (a crank web of ≈ r_c + r_b). The papers give none.
pub const DEFAULT_CRANK_DIAMETRAL_INERTIA_KG_M2: f64 = 1e-5;
/// Default HHT α: −0.1 damps the unresolved element modes by 18 % per step while
/// shifting the resolved ones (≤ 1 kHz at 28 µs steps) by < 0.1 %.
pub const DEFAULT_HHT_ALPHA: f64 = -0.1;

impl Default for FlexSettings {
    fn default() -> Self {
        FlexSettings { crank_diametral_inertia_kg_m2: DEFAULT_CRANK_DIAMETRAL_INERTIA_KG_M2, hht_alpha: DEFAULT_HHT_ALPHA }
    }
}

/// The `[rotor]` section of a study: runs case II and/or case III of the same machine.
///
/// ```toml
/// [rotor]
/// preset = "compressor"          # RotorSpec::thesis_compressor (or `spec = { … }`)
/// cases = ["case_ii", "case_iii"]
/// lower_bearing = { radius_m = 0.008, width_m = 0.006, clearance_m = 15e-6, viscosity_pa_s = 0.005 }
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorSection {
    /// The shaft of a thesis machine (default: the compressor's, J1/J2 Table II).
    #[serde(default)]
    pub preset: RotorPreset,
    /// A full shaft description replacing the preset's.
    #[serde(default)]
    pub spec: Option<RotorSpec>,
    /// Candidates, one per crank model (crossed with the speeds). Default both.
    #[serde(default = "d_cases")]
    pub cases: Vec<CrankCase>,
    /// The second (lower) film bearing; default: the same as `[bearing]` (J1/J2 give one
    /// geometry for both bearings).
    #[serde(default)]
    pub lower_bearing: Option<Bearing>,
    /// Diametral moment of inertia of the crank about the crank node, kg·m².
    #[serde(default = "d_icd")]
    pub crank_diametral_inertia_kg_m2: f64,
    /// Multiplies the Young's and shear moduli of every section (1: as given). For
    /// stiffness studies: ×1e3 makes the shaft practically rigid.
    #[serde(default = "d_one")]
    pub youngs_modulus_scale: f64,
    /// HHT-α parameter, −1/3 ≤ α ≤ 0 (default −0.1: spectral radius 0.82 at high frequency).
    #[serde(default = "d_alpha")]
    pub hht_alpha: f64,
}

fn d_cases() -> Vec<CrankCase> {
    vec![CrankCase::CaseIi, CrankCase::CaseIii]
}
fn d_icd() -> f64 {
    DEFAULT_CRANK_DIAMETRAL_INERTIA_KG_M2
}
fn d_one() -> f64 {
    1.0
}
fn d_alpha() -> f64 {
    DEFAULT_HHT_ALPHA
}

/// A range violation in a `[rotor]` section: (field, value, allowed).
pub type RangeViolation = (String, String, String);

impl RotorSection {
    /// Checks every field; the error names the field (dotted, under `rotor.`), its value
    /// and the allowed range, for `StudyError::Range`.
    pub fn validate(&self) -> Result<(), RangeViolation> {
        let bad = |f: &str, v: String, a: &str| Err((format!("rotor.{f}"), v, a.to_string()));
        if self.cases.is_empty() {
            return bad("cases", "[]".into(), "at least one of \"case_ii\", \"case_iii\"");
        }
        let icd = self.crank_diametral_inertia_kg_m2;
        if !(icd.is_finite() && icd > 0.0 && icd < 1.0) {
            return bad("crank_diametral_inertia_kg_m2", icd.to_string(), "0 < crank_diametral_inertia_kg_m2 < 1");
        }
        let s = self.youngs_modulus_scale;
        if !(s.is_finite() && s > 0.0 && s <= 1e6) {
            return bad("youngs_modulus_scale", s.to_string(), "0 < youngs_modulus_scale ≤ 1e6");
        }
        let a = self.hht_alpha;
        if !(a.is_finite() && (-1.0 / 3.0..=0.0).contains(&a)) {
            return bad("hht_alpha", a.to_string(), "-1/3 ≤ hht_alpha ≤ 0");
        }
        if let Some(b) = &self.lower_bearing {
            if let Err(crate::bearing::GeometryError::OutOfRange { field, value, allowed }) = b.validate() {
                return bad(&format!("lower_bearing.{field}"), value.to_string(), &allowed);
            }
            if !b.orifices.is_empty() {
                return bad("lower_bearing.orifices", format!("{} orifices", b.orifices.len()), "none (case III runs conventional bearings)");
            }
        }
        let spec = self.rotor_spec();
        if let Err(e) = spec.validate() {
            return match e {
                RotorError::OutOfRange { field, value, range } => bad(&format!("spec.{field}"), value.to_string(), range),
                RotorError::CountOutOfRange { field, count, range } => bad(&format!("spec.{field}"), count.to_string(), range),
                RotorError::NotOnNode { field, position_m, nearest_m } => bad(&format!("spec.{field}"), position_m.to_string(), &format!("at a node (nearest node at {nearest_m} m)")),
                other => bad("spec", "-".into(), &other.to_string()),
            };
        }
        if spec.bearing_positions_m.len() != 2 {
            return bad("spec.bearing_positions_m", format!("{} positions", spec.bearing_positions_m.len()), "exactly 2 (upper, lower bearing)");
        }
        Ok(())
    }

    /// The shaft (preset or `spec`) with the modulus scale applied.
    pub fn rotor_spec(&self) -> RotorSpec {
        let mut s = self.spec.clone().unwrap_or_else(|| match self.preset {
            RotorPreset::Compressor => RotorSpec::thesis_compressor(),
        });
        scale_moduli(&mut s, self.youngs_modulus_scale);
        s
    }

    /// The integrator settings of case III.
    pub fn settings(&self) -> FlexSettings {
        FlexSettings { crank_diametral_inertia_kg_m2: self.crank_diametral_inertia_kg_m2, hht_alpha: self.hht_alpha }
    }
}

/// Multiplies E and G of every section by `k` (Poisson ratio kept).
pub fn scale_moduli(spec: &mut RotorSpec, k: f64) {
    for s in &mut spec.sections {
        s.youngs_modulus_pa *= k;
        if let Some(g) = s.shear_modulus_pa.as_mut() {
            *g *= k;
        }
    }
}

/// Rod force on the crank at the crank pin, affine in the pin acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinLoad {
    /// In-plane f_A (N) at zero extra pin acceleration (a_A = a_kin).
    pub f0_n: [f64; 2],
    /// ∂f_A/∂a_A (kg; negative definite-ish: the rod and piston resist the pin's motion).
    pub jac_kg: [[f64; 2]; 2],
    /// Axial f_Az (N), row 7 of App. A: l f_Az = r_cr m_cr g_z.
    pub f_az_n: f64,
}

/// Rod force f_A for a crank-pin state: `y_a_m`, `vy_a_m_s` the pin's Y position and
/// velocity, `a_kin` its acceleration without the crank node's, `gas_n` = (P − P_case) A_p.
/// Rows 1, 4 and 8 of App. A with the constraint rows 15–16 (Eq. 2.11/2.13).
pub fn pin_load(m: &SliderCrank, y_a_m: f64, vy_a_m_s: f64, a_kin: [f64; 2], gas_n: f64) -> Result<PinLoad, crate::mechanism::MechError> {
    let l = m.rod_length_m;
    let sa = y_a_m / l;
    if !(sa.abs() < 1.0) {
        return Err(crate::mechanism::MechError::Lockup { sin_alpha: sa });
    }
    let ca = (1.0 - sa * sa).sqrt();
    let ad = vy_a_m_s / (l * ca);
    let (mp, mcr, rcr) = (m.piston_mass_kg, m.rod_mass_kg, m.rod_cm_from_piston_pin_m);
    let i_b = m.rod_inertia_cm_kg_m2 + mcr * rcr * rcr;
    let [gx, gy, gz] = m.gravity_m_s2;
    let f = |ax: f64, ay: f64| -> [f64; 2] {
        // Constraints (rows 15–16): l cα α̈ − l sα α̇² = ÿ_A, ẍ_B = ẍ_A − l (sα α̈ + cα α̇²).
        let add = (ay + l * sa * ad * ad) / (l * ca);
        let xbdd = ax - l * (sa * add + ca * ad * ad);
        let fbx = -gas_n + mp * gx - mp * xbdd; // row 1
        let fax = fbx - mcr * (xbdd + rcr * (sa * add + ad * ad * ca)) + mcr * gx; // row 4
        let fay = (mcr * rcr * (ca * gy + sa * gx) - l * sa * fax - mcr * rcr * sa * xbdd - i_b * add) / (l * ca); // row 8
        [fax, fay]
    };
    let f0 = f(a_kin[0], a_kin[1]);
    let fx1 = f(a_kin[0] + 1.0, a_kin[1]);
    let fy1 = f(a_kin[0], a_kin[1] + 1.0);
    // Affine in (ẍ_A, ÿ_A): unit differences are exact up to round-off.
    let jac = [[fx1[0] - f0[0], fy1[0] - f0[0]], [fx1[1] - f0[1], fy1[1] - f0[1]]];
    Ok(PinLoad { f0_n: f0, jac_kg: jac, f_az_n: rcr * mcr * gz / l })
}

/// Film solves for the bearings of the rotor: `bearing` indexes the rotor's bearing
/// nodes (0 = upper, 1 = lower).
pub trait BearingFilms {
    /// The film of bearing `bearing` at mechanism angle `crank_deg` (degrees) and state `state`.
    fn solve(&mut self, bearing: usize, crank_deg: f64, state: &JournalState) -> Result<FilmResult, FilmError>;
}

impl<F: FnMut(usize, f64, &JournalState) -> Result<FilmResult, FilmError>> BearingFilms for F {
    fn solve(&mut self, bearing: usize, crank_deg: f64, state: &JournalState) -> Result<FilmResult, FilmError> {
        self(bearing, crank_deg, state)
    }
}

/// The final periodic cycle of case III.
#[derive(Debug, Clone, PartialEq)]
pub struct FlexibleResult {
    /// One cycle result per bearing (samples: that node's position, velocity and film).
    pub bearings: Vec<CycleResult>,
    /// Crank-node (x_C, y_C, β, Γ) at each step of the final cycle (m, m, rad, rad).
    pub crank_node: Vec<[f64; 4]>,
    /// Cycles run to reach the periodic orbit.
    pub cycles: usize,
    /// Film solves over all cycles and both bearings.
    pub film_solves: usize,
}

impl FlexibleResult {
    /// The upper bearing's cycle (the one case II models), with the total solve count.
    pub fn upper(&self) -> CycleResult {
        let mut c = self.bearings[0].clone();
        c.film_solves = self.film_solves;
        c
    }
    /// Largest crank tilt √(β² + Γ²) over the cycle, rad.
    pub fn max_tilt_rad(&self) -> f64 {
        self.crank_node.iter().map(|c| c[2].hypot(c[3])).fold(0.0, f64::max)
    }
}

/// Everything fixed during a cycle.
struct Model<'a> {
    rotor: &'a Rotor,
    mech: &'a SliderCrank,
    pressure: &'a CylinderPressure,
    omega: f64,
    /// M of the shaft plus the crank's mass and diametral inertia at C.
    m: DMatrix<f64>,
    /// Shaft gravity as a consistent nodal load M_r·g (lateral components only).
    f_grav: DVector<f64>,
    crank: [usize; 4],
    bearings: Vec<usize>,
}

/// What one evaluation of the non-inertial terms yields.
struct Eval {
    /// N = Ω G q̇ + K q − f_ext (including the rod's added-mass force −J_A P q̈_C).
    n: DVector<f64>,
    films: Vec<FilmResult>,
    p_cyl: f64,
    /// Added mass −Pᵀ J_A P at the crank DOFs (4×4).
    added: [[f64; 4]; 4],
}

impl Model<'_> {
    fn p_matrix(&self) -> [[f64; 4]; 2] {
        let hp = self.mech.crank_pin_axial_offset_m;
        [[1.0, 0.0, 0.0, -hp], [0.0, 1.0, hp, 0.0]]
    }

    fn eval(&self, deg: f64, q: &DVector<f64>, v: &DVector<f64>, a: &DVector<f64>, films: &mut dyn BearingFilms, solves: &mut usize) -> Result<Eval, CycleError> {
        let w = self.omega;
        let mut n = self.rotor.stiffness() * q;
        n.gemv(w, self.rotor.gyroscopic(), v, 1.0);
        n -= &self.f_grav;
        let mut out = Vec::with_capacity(self.bearings.len());
        for (i, &node) in self.bearings.iter().enumerate() {
            let (ix, iy) = (dof_index(node, Dof::X), dof_index(node, Dof::Y));
            let js = JournalState { x_m: q[ix], y_m: q[iy], vx_m_s: v[ix], vy_m_s: v[iy], omega_rad_s: w };
            *solves += 1;
            let f = films.solve(i, deg, &js).map_err(|source| CycleError::Film { crank_deg: deg, source })?;
            n[ix] -= f.force_x_n;
            n[iy] -= f.force_y_n;
            out.push(f);
        }
        // Crank pin (Eq. 2.12–2.13 linearised in β, Γ).
        let m = self.mech;
        let th = deg.to_radians();
        let (st, ct) = th.sin_cos();
        let (rc, hp) = (m.crank_radius_m, m.crank_pin_axial_offset_m);
        let [cx, cy, cb, cg] = self.crank;
        let y_a = q[cy] + rc * st + hp * q[cb];
        let vy_a = v[cy] + rc * w * ct + hp * v[cb];
        let a_kin = [-rc * w * w * ct, -rc * w * w * st];
        let cycle_deg = self.pressure.cycle_deg();
        let p_cyl = self.pressure.pressure_pa(deg.rem_euclid(cycle_deg), m);
        let gas = (p_cyl - m.crankcase_pressure_pa) * m.piston_area_m2;
        let pl = pin_load(m, y_a, vy_a, a_kin, gas).map_err(|source| CycleError::Mechanism { crank_deg: deg, source })?;
        let p = self.p_matrix();
        let ac = [a[cx], a[cy], a[cb], a[cg]];
        let da = [0, 1].map(|r| (0..4).map(|c| p[r][c] * ac[c]).sum::<f64>());
        let fa = [0, 1].map(|r| pl.f0_n[r] + pl.jac_kg[r][0] * da[0] + pl.jac_kg[r][1] * da[1]);
        // Crank: unbalance m_c e_c Ω² along its mass centre (θ̈ = 0), weight moment.
        let mc = m.crank_mass_kg;
        let ec = m.crank_cm_eccentricity_m;
        let (sp, cp) = (th + m.crank_cm_phase_rad).sin_cos();
        let [gx, gy, gz] = m.gravity_m_s2;
        let fc = [
            fa[0] + mc * ec * w * w * cp + mc * gx,
            fa[1] + mc * ec * w * w * sp + mc * gy,
            hp * fa[1] + rc * st * pl.f_az_n + mc * ec * sp * gz,
            -hp * fa[0] - rc * ct * pl.f_az_n - mc * ec * cp * gz,
        ];
        for (k, &d) in self.crank.iter().enumerate() {
            n[d] -= fc[k];
        }
        let mut added = [[0.0; 4]; 4];
        for (r, row) in added.iter_mut().enumerate() {
            for (c, cell) in row.iter_mut().enumerate() {
                let mut s = 0.0;
                for i in 0..2 {
                    for j in 0..2 {
                        s += p[i][r] * pl.jac_kg[i][j] * p[j][c];
                    }
                }
                *cell = -s;
            }
        }
        Ok(Eval { n, films: out, p_cyl, added })
    }
}

/// Runs the case-III cycle (prescribed speed) to a periodic orbit. `bearings` are the film
/// geometries of the rotor's bearing nodes, in order (their clearances set the
/// periodicity and corrector tolerances).
#[allow(clippy::too_many_arguments)]
pub fn run_flexible_cycle(
    mech: &SliderCrank,
    pressure: &CylinderPressure,
    speed_rpm: f64,
    rotor: &Rotor,
    bearings: &[Bearing],
    films: &mut dyn BearingFilms,
    settings: &CycleSettings,
    flex: &FlexSettings,
) -> Result<FlexibleResult, CycleError> {
    if settings.steps_per_cycle < 36 || settings.max_cycles < 2 || !(speed_rpm > 0.0) {
        return Err(CycleError::Settings(format!("steps_per_cycle = {} (≥ 36), max_cycles = {} (≥ 2), speed_rpm = {speed_rpm} (> 0)", settings.steps_per_cycle, settings.max_cycles)));
    }
    if bearings.len() != rotor.bearing_nodes().len() || bearings.is_empty() {
        return Err(CycleError::Settings(format!("{} film bearings for {} rotor bearing nodes", bearings.len(), rotor.bearing_nodes().len())));
    }
    let alpha = flex.hht_alpha;
    if !(-1.0 / 3.0..=0.0).contains(&alpha) {
        return Err(CycleError::Settings(format!("hht_alpha = {alpha} (−1/3 … 0)")));
    }
    let (beta, gamma) = ((1.0 - alpha).powi(2) / 4.0, 0.5 - alpha);
    let omega = speed_rpm / 60.0 * 2.0 * PI;
    let ndof = rotor.ndof();
    let crank = rotor.crank_dofs();
    let mut mtot = rotor.mass().clone();
    let mc = mech.crank_mass_kg;
    let icd = flex.crank_diametral_inertia_kg_m2;
    for (k, add) in [mc, mc, icd, icd].iter().enumerate() {
        mtot[(crank[k], crank[k])] += add;
    }
    let mut gvec = DVector::zeros(ndof);
    for node in 0..rotor.n_nodes() {
        gvec[dof_index(node, Dof::X)] = mech.gravity_m_s2[0];
        gvec[dof_index(node, Dof::Y)] = mech.gravity_m_s2[1];
    }
    let f_grav = rotor.mass() * gvec;
    let model = Model { rotor, mech, pressure, omega, m: mtot, f_grav, crank, bearings: rotor.bearing_nodes().to_vec() };
    let c_min = bearings.iter().map(|b| b.clearance_m).fold(f64::INFINITY, f64::min);
    let cycle_deg = pressure.cycle_deg();
    let n_steps = settings.steps_per_cycle;
    let dth = cycle_deg / n_steps as f64;
    let dt = dth.to_radians() / omega;
    let (c0, c1) = (1.0 / (beta * dt * dt), gamma / (beta * dt));
    let mut solves = 0usize;

    // Start at rest, displaced rigidly by 1e-3 c along X (a centred journal has no line of
    // centres); consistent initial acceleration from (M + M_add) a = −N(a = 0).
    let mut q = DVector::zeros(ndof);
    for node in 0..rotor.n_nodes() {
        q[dof_index(node, Dof::X)] = 1e-3 * c_min;
    }
    let mut v = DVector::zeros(ndof);
    let zero = DVector::zeros(ndof);
    let e0 = model.eval(0.0, &q, &v, &zero, films, &mut solves)?;
    let mut m0 = model.m.clone();
    add_block(&mut m0, &crank, &e0.added, 1.0);
    let mut a = m0.lu().solve(&(-&e0.n)).ok_or_else(|| CycleError::Settings("singular initial mass matrix".into()))?;
    let mut n_prev = model.eval(0.0, &q, &v, &a, films, &mut solves)?.n;

    let track: Vec<[usize; 2]> = model.bearings.iter().map(|&b| [dof_index(b, Dof::X), dof_index(b, Dof::Y)]).collect();
    let mut periodicity = Periodicity::new();
    // Noise-aware Newton, as case II (`CycleSettings::force_noise_rel`, `cycle::newton`): the
    // corrector tolerance rises to `noise_tolerance` of each bearing's film block, and the
    // difference step stays 1e-5 c unless its force change is not resolved above the noise
    // (`unresolved_fd_step`); only then does it grow, at most to `fd_step_max`.
    // Not a fixed √noise step: a position step h also moves the squeeze velocity by c1·h,
    // and near ε 0.93 the film's response bends within 2 nm (hrc_flexible at f32: the
    // forward 1.9 nm quotient was 20–45 % off the 0.15 nm one, the backward one 0.3 %; the
    // Newton step overshot and the corrector stalled at 304° — with exact LU forces too,
    // `tests/noisy_newton.rs`).
    let noise = settings.force_noise_rel;
    let h_fd = 1e-5 * c_min;
    let h_max = fd_step_max(noise, c_min);
    let tol0 = settings.corrector_tol * c_min;
    for cycle in 1..=settings.max_cycles {
        let mut samples: Vec<Vec<CycleSample>> = vec![Vec::with_capacity(n_steps); bearings.len()];
        let mut crank_trace = Vec::with_capacity(n_steps);
        let mut orbit: Vec<Vec<[f64; 2]>> = vec![Vec::with_capacity(n_steps); bearings.len()];
        for step in 0..n_steps {
            let deg = (step + 1) as f64 * dth;
            let vel = |x: &DVector<f64>| -> DVector<f64> { (x - &q) * c1 - &v * (gamma / beta - 1.0) - &a * (dt * (gamma / (2.0 * beta) - 1.0)) };
            let acc = |x: &DVector<f64>| -> DVector<f64> { (x - &q - &v * dt) * c0 - &a * (1.0 / (2.0 * beta) - 1.0) };
            // Predictor: constant acceleration, the increment shrunk until every bearing
            // node lies inside 0.98 of its clearance.
            let mut dx = &v * dt + &a * (0.5 * dt * dt);
            for (i, t) in track.iter().enumerate() {
                let r = (q[t[0]] + dx[t[0]]).hypot(q[t[1]] + dx[t[1]]);
                let lim = 0.98 * bearings[i].clearance_m;
                if r > lim {
                    let r0 = q[t[0]].hypot(q[t[1]]);
                    let k = ((lim - r0) / (r - r0)).clamp(0.0, 1.0);
                    dx *= k;
                }
            }
            let mut x = &q + dx;
            let resid = |e: &Eval, x: &DVector<f64>| -> DVector<f64> { &model.m * acc(x) + &e.n * (1.0 + alpha) - &n_prev * alpha };
            let mut ev = model.eval(deg, &x, &vel(&x), &acc(&x), films, &mut solves)?;
            let mut r = resid(&ev, &x);
            let mut lu: Option<nalgebra::linalg::LU<f64, nalgebra::Dyn, nalgebra::Dyn>> = None;
            let mut converged = false;
            let mut last = f64::NAN;
            // This step's tolerance: raised to the position noise at each Jacobian refresh.
            let mut tol_m = tol0;
            for it in 1..=settings.max_correctors {
                if lu.is_none() || it % 3 == 1 {
                    // J = M c0 + (1+α)(K + c1 Ω G + c0 M_add − ∂f_b/∂q|_{q̇ = Newmark}).
                    let mut j = &model.m * c0 + (rotor.stiffness() + rotor.gyroscopic() * (c1 * omega)) * (1.0 + alpha);
                    add_block(&mut j, &crank, &ev.added, (1.0 + alpha) * c0);
                    for (i, t) in track.iter().enumerate() {
                        let mut kf = [[0.0; 2]; 2];
                        for d in 0..2 {
                            let mut perturbed = |h: f64| {
                                let mut xp = x.clone();
                                xp[t[d]] += h;
                                let vp = vel(&xp);
                                let node_state = JournalState { x_m: xp[t[0]], y_m: xp[t[1]], vx_m_s: vp[t[0]], vy_m_s: vp[t[1]], omega_rad_s: omega };
                                solves += 1;
                                films.solve(i, deg, &node_state).map_err(|source| CycleError::Film { crank_deg: deg, source })
                            };
                            let f0 = &ev.films[i];
                            let mut h = h_fd;
                            let mut fp = perturbed(h)?;
                            if let Some(longer) = unresolved_fd_step(h, h_max, noise, f0, &fp) {
                                h = longer;
                                fp = perturbed(h)?;
                            }
                            kf[0][d] = (fp.force_x_n - f0.force_x_n) / h;
                            kf[1][d] = (fp.force_y_n - f0.force_y_n) / h;
                            // Same operation order as before kf existed (bit-identical results).
                            j[(t[0], t[d])] -= (1.0 + alpha) * (fp.force_x_n - f0.force_x_n) / h;
                            j[(t[1], t[d])] -= (1.0 + alpha) * (fp.force_y_n - f0.force_y_n) / h;
                        }
                        if noise > 0.0 {
                            tol_m = noise_tolerance(tol_m, &kf, noise, &ev.films[i]);
                        }
                    }
                    lu = Some(j.lu());
                }
                let mut d = lu.as_ref().expect("set above").solve(&(-&r)).ok_or(CycleError::Corrector { crank_deg: deg, iterations: it, change_m: f64::NAN })?;
                let step_m = track.iter().map(|t| d[t[0]].hypot(d[t[1]])).fold(0.0, f64::max).max(d[crank[0]].hypot(d[crank[1]]));
                last = step_m;
                if !step_m.is_finite() {
                    return Err(CycleError::Corrector { crank_deg: deg, iterations: it, change_m: step_m });
                }
                // Damped update: halve while a trial point is in contact or raises the
                // force residual at the bearing nodes.
                let rn = force_norm(&r, &track);
                let mut tries = 0;
                loop {
                    let xt = &x + &d;
                    match model.eval(deg, &xt, &vel(&xt), &acc(&xt), films, &mut solves) {
                        Ok(e2) => {
                            let r2 = resid(&e2, &xt);
                            if force_norm(&r2, &track) <= rn || tries >= 20 {
                                x = xt;
                                ev = e2;
                                r = r2;
                                break;
                            }
                        }
                        Err(CycleError::Film { source: FilmError::Contact { .. }, .. }) if tries < 20 => {}
                        Err(e) => return Err(e),
                    }
                    d *= 0.5;
                    tries += 1;
                }
                if step_m < tol_m {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return Err(CycleError::Corrector { crank_deg: deg, iterations: settings.max_correctors, change_m: last });
            }
            let vn = vel(&x);
            let an = acc(&x);
            q = x;
            v = vn;
            a = an;
            n_prev = ev.n;
            for (i, t) in track.iter().enumerate() {
                orbit[i].push([q[t[0]], q[t[1]]]);
                samples[i].push(CycleSample {
                    crank_deg: deg,
                    x_m: q[t[0]],
                    y_m: q[t[1]],
                    vx_m_s: v[t[0]],
                    vy_m_s: v[t[1]],
                    speed_rad_s: omega,
                    film: ev.films[i].clone(),
                    cylinder_pressure_pa: ev.p_cyl,
                });
            }
            crank_trace.push([q[crank[0]], q[crank[1]], q[crank[2]], q[crank[3]]]);
        }
        // With JFO cavitation the films' contents ∫θh dA per output step, per bearing (as
        // case II: a ruptured zone can still fill or drain while the orbit repeats).
        let content: Vec<Option<Vec<f64>>> = samples.iter().map(|s| s.iter().map(|x| x.film.content_m3).collect()).collect();
        let now: FlexTrace = (orbit, content);
        // The largest change over the bearings: orbit × each bearing's clearance, content
        // relative to the bearing's largest in the cycle.
        let distance = |a: &FlexTrace, b: &FlexTrace| {
            let orbit = a.0.iter().zip(&b.0).zip(bearings).map(|((o, p), b)| orbit_change(o, p, b.clearance_m)).fold(0.0, f64::max);
            let content = a.1.iter().zip(&b.1).filter_map(|(x, y)| content_change(x.as_deref()?, y.as_deref()?));
            content.fold(orbit, f64::max)
        };
        if periodicity.push(now, cycle, settings, distance)? {
            let results = samples.into_iter().zip(bearings).map(|(s, b)| CycleResult { samples: s, cycles: cycle, film_solves: solves, clearance_m: b.clearance_m, jumps: vec![] }).collect();
            return Ok(FlexibleResult { bearings: results, crank_node: crank_trace, cycles: cycle, film_solves: solves });
        }
    }
    Err(CycleError::NotPeriodic { cycles: settings.max_cycles, change: periodicity.change })
}

/// One cycle as the periodicity test sees it: per bearing, the orbit at every output step,
/// and with JFO cavitation the film's content there.
type FlexTrace = (Vec<Vec<[f64; 2]>>, Vec<Option<Vec<f64>>>);

fn add_block(m: &mut DMatrix<f64>, dofs: &[usize; 4], b: &[[f64; 4]; 4], k: f64) {
    for r in 0..4 {
        for c in 0..4 {
            m[(dofs[r], dofs[c])] += k * b[r][c];
        }
    }
}

fn force_norm(r: &DVector<f64>, track: &[[usize; 2]]) -> f64 {
    track.iter().map(|t| r[t[0]].hypot(r[t[1]])).fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------
