//! Orifice flow control around the film solve: closed orifices, drains, blind pockets,
//! check valves and restrictors (capillary, sharp-edged orifice, constant-flow valve) in
//! series with each orifice, with each pocket's pressure closed by continuity.
//!
//! One mechanism for every case. The stencil's orifice term (Eq. 4.1, ⊙ᵢ (p − Pᵢ)) is fed,
//! orifice by orifice, with the pressure `pᵢ` at the inlet of the feed hole — the *pocket*
//! pressure. What lies upstream sets it:
//!
//! * **closed**: the orifice leaves the stencil (⊙ = 0): exactly the conventional film on
//!   the same grid (the thesis's non-operating orifice, text after Eq. 4.1);
//! * **drain**: the hole is open to ambient, pᵢ = 0 (flow may go either way);
//! * **bare supply**: pᵢ = P_supply (the thesis's P_inj);
//! * **pocket** (idle blind hole full of oil): pᵢ is the unknown that makes Qᵢ = 0;
//! * **restrictor**: pᵢ is the unknown of continuity `q(P_supply, pᵢ) = Q_film,ᵢ(p)`, with
//!   `q = G_c (P_s − p)` (capillary, π d⁴/(128 μ l)), `q = C_d A √(2 ΔP/ρ)` (sharp-edged
//!   orifice), or `q = min(Q_set, G_hole (P_s − p))` (a constant-flow valve, saturating
//!   fully open when the supply cannot drive Q_set).
//!
//! The unknown pocket pressures (a few per bearing) are found by a quasi-Newton iteration
//! around the film solve. The film's orifice flows are affine in the pocket pressures
//! (piecewise, where cavitation moves), Q(x) = Q₀ + K x, with K = ∂Q/∂x measured by finite
//! differences (one solve per unknown), kept between calls and corrected by Broyden's
//! update. Each iteration solves the small model q(x′) = Q(x) + K (x′ − x) exactly — the
//! kinks of check valves and constant-flow valves and the square-root law are handled
//! there, by a bracketed scalar root per unknown — so a warm call costs one to three film
//! solves and the iteration does not stall on the laws' corners. Every backend (LU, SOR,
//! GPU) sees the same discrete system — only the orifice pressures and which orifices are
//! in the stencil change — so no solver or shader knows about supplies.
//!
//! **Check valves** (default on) make Qᵢ ≥ 0 at every fed orifice, exactly, as the
//! complementarity Qᵢ ≥ 0, xᵢ ≥ P_s, Qᵢ (xᵢ − P_s) = 0 for a bare hole, and q = max(0,
//! law) for a restricted one. A shut valve leaves a blind hole full of oil behind it: the
//! orifice becomes a pocket (no flow, its pressure the film's), which is what the closed
//! valve upstream of a real feed hole does. Because the film's K is an M-matrix-like
//! diagonally dominant response, the complementarity problem has one solution, and the
//! result depends on the journal state only, not on which valves were shut at the last
//! call (the coupled corrector needs a force that is a function of the state).

use crate::backend::{CaseFilm, FilmProblem};
use crate::bearing::{Bearing, JournalState};
use crate::film::FilmResult;
use crate::grid::Grid;
use crate::reynolds::{CircumferentialBoundary, FilmError, FilmOptions};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::Arc;

/// What an orifice is when its rule gives no pressure (P ≤ 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Idle {
    /// ⊙ = 0: the orifice leaves the film (the thesis's non-operating orifice). Default.
    #[default]
    Closed,
    /// A hole open to ambient pressure (p = 0 at its inlet): the film may drain into it.
    Drain,
    /// A blind hole full of oil: no net flow, its pressure is the film's over it.
    Pocket,
}

/// Supply law of one fed orifice: the restrictor in series with the feed hole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// No restrictor: the pocket is at the supply pressure.
    Bare,
    /// Laminar restrictor (capillary): q = g (P_s − p); g in m³/(s·Pa).
    Linear {
        /// Conductance, m³/(s·Pa).
        g: f64,
    },
    /// Sharp-edged orifice: q = k·sign(ΔP)·√|ΔP| with k = C_d A √(2/ρ), m³/(s·Pa^½).
    SquareRoot {
        /// Flow coefficient C_d A √(2/ρ), m³/(s·Pa^½).
        k: f64,
    },
    /// Constant-flow valve: q = min(q_set, g_open (P_s − p)).
    ConstantFlow {
        /// Set flow, m³/s.
        q_set: f64,
        /// Conductance of the fully open valve, m³/(s·Pa).
        g_open: f64,
    },
}

impl Law {
    /// Flow through the restrictor from the supply `ps` to the pocket `p` (Pa), m³/s, and
    /// its derivative with respect to `p`, m³/(s·Pa).
    pub fn flow(&self, ps: f64, p: f64) -> (f64, f64) {
        let dp = ps - p;
        match *self {
            Law::Bare => (0.0, 0.0),
            Law::Linear { g } => (g * dp, -g),
            Law::SquareRoot { k } => {
                // Regularised below 1 Pa (a laminar tail) so that the derivative stays finite.
                let a = dp.abs() + 1.0;
                (k * dp / a.sqrt(), -k * (dp.abs() + 2.0) / (2.0 * a * a.sqrt()))
            }
            Law::ConstantFlow { q_set, g_open } => {
                let q = g_open * dp;
                if q < q_set { (q, -g_open) } else { (q_set, 0.0) }
            }
        }
    }
}

/// The supply side of a bearing's orifices (per orifice, in `bearing.orifices` order).
#[derive(Debug, Clone, PartialEq)]
pub struct SupplyModel {
    /// What each orifice is while its rule gives no pressure.
    pub idle: Vec<Idle>,
    /// Check valve in every supply line: Qᵢ ≥ 0.
    pub check_valve: bool,
    /// Supply law of each orifice (restrictor in series with the hole).
    pub laws: Vec<Law>,
}

impl SupplyModel {
    /// The thesis's open holes, as oilfilm had them before flow control: bare supply, idle
    /// orifices drain, no check valve. With this model a solve equals the plain film solve
    /// with the same pressures.
    pub fn open_holes(n_orifices: usize) -> Self {
        SupplyModel { idle: vec![Idle::Drain; n_orifices], check_valve: false, laws: vec![Law::Bare; n_orifices] }
    }
}

/// An orifice's part in one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    /// Out of the stencil (⊙ = 0).
    Closed,
    /// In the stencil at a known pocket pressure, Pa (a drain: 0; a bare hole without a
    /// check valve: its supply).
    Fixed(f64),
    /// In the stencil, its pocket pressure an unknown closed by its supply law.
    Var(Closure),
}

/// How an unknown pocket pressure x is closed: q(x) = Q_film(x).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Closure {
    /// A blind hole: q = 0.
    Pocket,
    /// A bare hole behind a check valve: x = P_s while Q ≥ 0; else the valve shuts and the
    /// hole is a pocket (x > P_s, Q = 0). The complementarity Q ≥ 0, x ≥ P_s, Q (x − P_s) = 0.
    Valve { ps: f64 },
    /// A restrictor from the supply P_s: q = law(P_s, x), clipped at 0 behind a check valve.
    Restricted { ps: f64, law: Law, valve: bool },
}

impl Closure {
    /// The supply's flow into the pocket at pocket pressure `x` and its slope (not for
    /// `Valve`, whose flow is whatever the film takes at x = P_s).
    fn flow(&self, x: f64) -> (f64, f64) {
        match *self {
            Closure::Pocket | Closure::Valve { .. } => (0.0, 0.0),
            Closure::Restricted { ps, law, valve } => {
                let (q, d) = law.flow(ps, x);
                if valve && q < 0.0 { (0.0, 0.0) } else { (q, d) }
            }
        }
    }

    /// The supply pressure, Pa (0 for a pocket).
    fn supply(&self) -> f64 {
        match *self {
            Closure::Pocket => 0.0,
            Closure::Valve { ps } | Closure::Restricted { ps, .. } => ps,
        }
    }

    /// Solves q(x) = c + k x for x (k > 0: the film takes more flow as the pocket pressure
    /// rises; q does not rise with x, so the root is unique). Safeguarded Newton inside a
    /// bracket, to the last bits.
    fn solve(&self, c: f64, k: f64) -> f64 {
        match *self {
            Closure::Pocket => -c / k,
            Closure::Valve { ps } => ps.max(-c / k),
            Closure::Restricted { ps, .. } => {
                let phi = |x: f64| {
                    let (q, d) = self.flow(x);
                    (q - c - k * x, d - k)
                };
                // φ is strictly decreasing; φ(P_s) = −(c + k P_s) (no supply flow at P_s).
                let scale = ps.abs().max((c / k).abs()).max(1.0);
                let (mut lo, mut hi);
                if phi(ps).0 <= 0.0 {
                    hi = ps;
                    let mut d = scale;
                    lo = ps - d;
                    while phi(lo).0 < 0.0 && d < 1e30 * scale {
                        d *= 2.0;
                        lo = ps - d;
                    }
                } else {
                    lo = ps;
                    let mut d = scale;
                    hi = ps + d;
                    while phi(hi).0 > 0.0 && d < 1e30 * scale {
                        d *= 2.0;
                        hi = ps + d;
                    }
                }
                let mut x = 0.5 * (lo + hi);
                for _ in 0..200 {
                    let (f, df) = phi(x);
                    if f == 0.0 {
                        return x;
                    }
                    if f > 0.0 {
                        lo = x
                    } else {
                        hi = x
                    }
                    let nx = x - f / df;
                    x = if df < 0.0 && nx > lo && nx < hi { nx } else { 0.5 * (lo + hi) };
                    if hi - lo <= 1e-15 * scale {
                        break;
                    }
                }
                x
            }
        }
    }
}

/// Memory of one local slot between calls.
#[derive(Debug, Clone, Default)]
struct SlotMemory {
    /// Per orifice: last pocket pressure, Pa (NaN: none yet).
    pocket: Vec<f64>,
    /// Film flow responses over the last unknown sets, the latest first: (orifice indices,
    /// row-major K). A rule that switches rows on and off (R4's window) alternates between
    /// sets, and a call that needs no K (every valve open, or no unknown) keeps them: with
    /// one K for the last set only, g R4 12 MPa measured a fresh K after ≈ 700 of its 19 000
    /// calls that the set before had left behind.
    k: Vec<(Vec<usize>, Vec<f64>)>,
}

/// Film solves with the supply model wrapped around them (see the module docs).
#[derive(Debug, Clone)]
pub struct SupplyFilm {
    model: SupplyModel,
    /// The bearing with one channel per orifice (channel i = orifice i).
    per_orifice: Option<Arc<Bearing>>,
    grids: HashMap<u64, Arc<Grid>>,
    /// The grid `grids` were masked from.
    source_grid: Option<Grid>,
    slots: Vec<SlotMemory>,
    /// The film handle's measured orifice-flow noise on `source_grid`
    /// ([`CaseFilm::flow_noise_rel`]), asked once per grid; `None`: not asked yet.
    flow_noise_rel: Option<f64>,
    /// Film solves done, all calls together.
    pub solves: usize,
    /// Continuity tolerance of blind pockets and shut check valves, fraction of their flow
    /// scale (`TOL_Q` unless [`with_shut_tolerance`](Self::with_shut_tolerance) loosened it).
    shut_tol: f64,
}

/// Converged when the next quasi-Newton step moves no pocket pressure by more than
/// `TOL`·P_ref (P_ref: the largest supply, pocket or film pressure). The film's flow is
/// affine in the pocket pressures (piecewise, with cavitation), so the step is the flow
/// error over the film conductance: 1e-12 leaves continuity errors ≈ 1e-12 of G_film·P_ref
/// (1e-9 of the flow of a pocket at a few per mille of its supply, the sharp-edged law).
const TOL: f64 = 1e-12;
/// A fresh-K step that does not lower the continuity error even when halved down to the
/// solver's noise is accepted below this relative continuity error: the film solver's noise
/// (f32 GPU fields, whose orifice flows carry the rounding of the 10³–10⁴× larger hole
/// terms), or a pocket within a few kPa of ambient over a half-Sommerfeld film, where the
/// film's flow is not differentiable in the pocket pressure (1e-6–1e-5 there).
const ACCEPT: f64 = 1e-3;
/// Converged when every unknown's continuity error |q − Q| is below this fraction of its
/// flow (with a floor for flows near zero, see `flow_scale`).
/// Needed besides the step test: at a kink of Q(x) a 1e-12 step in x still moves Q by the
/// hole's 10³–10⁴× larger conductance.
const TOL_Q: f64 = 1e-11;
/// The shut-pocket tolerance of an iterative film per unit of its relative residual (see
/// [`SupplyFilm::with_shut_tolerance`]): 100, i.e. 10⁻⁶ at SOR's default 1e-8, ≈ 3–10× the
/// 1–3·10⁻⁷ its orifice flows carry there (see `NOISE_STEP`).
pub const SHUT_TOL_PER_RESIDUAL: f64 = 100.0;
/// The line search stops halving a fresh-K step below this (× P_ref): shorter steps than
/// that are below any backend's noise in a pocket pressure.
const NOISE_ACCEPT: f64 = 1e-9;
/// A model step below this (× P_ref) that does not lower a continuity error below
/// `NOISE_F` is the film solver's noise: SOR at 1e-8 of its flux scale leaves orifice flows
/// uncertain to a few 1e-7 (the hole's conductance amplifies the field's error; steps of
/// 0.1–0.5 Pa at 1–10 MPa on the design-space engine), LU to 1e-15.
const NOISE_STEP: f64 = 1e-6;
/// See `NOISE_STEP`.
const NOISE_F: f64 = 1e-6;
const MAX_NEWTON: usize = 60;
/// Halvings of a step whose fresh-K model does not lower the continuity error (a kink of
/// Q(x) between x and the model's root) before x is taken as the solver's noise floor.
const LINE_SEARCH: usize = 12;
/// Continuity error (relative to the flow) accepted from the best iterate when
/// `MAX_NEWTON` iterations did not converge: 1e-4 of the flow is a pocket pressure within
/// tens of Pa of its root. Two coupled capillary rows on a coarse grid (40×9, the design
/// space at 72 steps) stopped at 3.4e-5 on SOR's noise, which 1e-5 failed.
const CAP_ACCEPT: f64 = 1e-4;
/// An iterate is accepted once every unknown's continuity error |q − Q| is within this many
/// times the film's measured flow noise (`CaseFilm::flow_noise_rel` · G_hole · P_ref): below
/// it the film's flows cannot tell one pocket pressure from another. f32 GPU flows carry
/// ~1e-7 of G·P_ref (design-shard candidate `180 R1 8/4 MPa 3000 rpm` at 4° crank: 3–4e-7
/// m³/s off LU on flows of 2.7e-6, which `CAP_ACCEPT` failed); the CPU backends report 0,
/// which leaves them to `TOL_Q`. 8, not 4: the noise is measured at a few states, and the
/// same candidate at 550° (a shut pocket at the film's 18 MPa peak) stalled at 5.7× it.
const NOISE_Q_FACTOR: f64 = 8.0;
/// A column of the measured film response K is resolved when its unknown's own flow change
/// over the difference step is at least this many times the film's flow noise (both ends
/// carry noise: ≲ 4 % error, as `crate::cycle`'s `FD_RESOLVE_FACTOR` for Newton's Jacobian);
/// else the step is redone, grown in proportion, at most `K_STEP_MAX`·P_ref. Without it, the
/// 1e-3·P_ref step of the design-shard candidate above moved its pockets' flows by
/// 3e-7 m³/s against a noise of 2.3e-7: K came out with off-diagonals as large as its
/// diagonal, and the iteration stalled 10× above the noise. Only for a noisy film (a backend
/// reporting flow noise > 0).
const K_RESOLVE_FACTOR: f64 = 50.0;
/// Unknown sets whose K a slot keeps (see `SlotMemory::k`).
const K_SETS: usize = 4;
/// Longest difference step of K on a noisy film, × P_ref (see `K_RESOLVE_FACTOR`).
const K_STEP_MAX: f64 = 0.05;

impl SupplyFilm {
    /// A wrapper for `model` (its `laws` must have one entry per orifice of the bearings
    /// it will be used with).
    pub fn new(model: SupplyModel) -> Self {
        SupplyFilm { model, per_orifice: None, grids: HashMap::new(), source_grid: None, slots: vec![], flow_noise_rel: None, solves: 0, shut_tol: TOL_Q }
    }

    /// This wrapper on an iterative film (SOR, the GPU) with relative residual `residual`: a
    /// call is also converged once every blind pocket and shut check valve (whose flow must
    /// be 0) is within [`SHUT_TOL_PER_RESIDUAL`] × `residual` (at most `CAP_ACCEPT`) of the
    /// flow P_ref drives through the film (`flow_scale`'s floor K_aa·P_ref), its restrictors
    /// still within `TOL_Q` of their flow. Below that the film's flows are its solver's
    /// noise, and the iteration went on measuring K afresh and re-solving until the
    /// warm-started SOR happened to settle further: on the engine's g R4 12 MPa (90×21)
    /// ≈ 1 500 calls took ≈ 15 film solves, 6–9 of them after the error had stalled near
    /// 2·10⁻⁷. A pocket pressure off by 10⁻⁶ of that scale is off by ≈ 10⁻⁶·P_ref (tens of Pa
    /// at tens of MPa). Restrictors keep `TOL_Q`: their scale's floor is the flow at an
    /// ambient pocket, up to 10³× their flow. The full bundled `ice_hybrid_rules` took 10 %
    /// fewer film solves, within 5.7·10⁻⁵ of before in h_min and 5·10⁻⁴ in p_max.
    pub fn with_shut_tolerance(mut self, residual: f64) -> Self {
        self.shut_tol = (SHUT_TOL_PER_RESIDUAL * residual).clamp(TOL_Q, CAP_ACCEPT);
        self
    }

    /// The supply model.
    pub fn model(&self) -> &SupplyModel {
        &self.model
    }

    /// Solves the film of `bearing` on `grid` with row (channel) supply pressures
    /// `p_rows_pa` (Pa; ≤ 0: the row is idle), orifice states, check valves and
    /// restrictors applied. The result's `p_inj_pa` are the pocket pressures the film saw,
    /// `p_supply_pa` the supply pressures upstream of each orifice (0 when idle or closed).
    pub fn solve(&mut self, film: &mut dyn CaseFilm, slot: usize, bearing: &Bearing, grid: &Grid, options: &FilmOptions, state: &JournalState, p_rows_pa: &[f64]) -> Result<FilmResult, FilmError> {
        let n = bearing.orifices.len();
        if self.model.laws.len() != n || self.model.idle.len() != n {
            return Err(FilmError::Backend(format!("supply model: {} laws and {} idle states for {n} orifices", self.model.laws.len(), self.model.idle.len())));
        }
        let need = bearing.channels();
        if p_rows_pa.len() < need {
            return Err(FilmError::Channels { expected: need, got: p_rows_pa.len() });
        }
        if let Some(p) = p_rows_pa.iter().find(|p| !p.is_finite()) {
            return Err(FilmError::NonFinite(format!("injection pressure {p}")));
        }
        // The per-orifice bearing and the masked grids follow the caller's bearing and grid
        // (compared by value: cheap next to a film solve).
        let mut b = bearing.clone();
        for (i, o) in b.orifices.iter_mut().enumerate() {
            o.channel = i;
        }
        if self.per_orifice.as_deref() != Some(&b) {
            self.per_orifice = Some(Arc::new(b));
            self.grids.clear();
        }
        if self.source_grid.as_ref() != Some(grid) {
            self.source_grid = Some(grid.clone());
            self.grids.clear();
            self.flow_noise_rel = None;
        }
        if self.slots.len() <= slot {
            self.slots.resize_with(slot + 1, SlotMemory::default);
        }
        if self.slots[slot].pocket.len() != n {
            self.slots[slot] = SlotMemory { pocket: vec![f64::NAN; n], k: vec![] };
        }
        let check = self.model.check_valve;
        let roles: Vec<Role> = bearing
            .orifices
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let ps = p_rows_pa[o.channel];
                if ps > 0.0 {
                    match (self.model.laws[i], check) {
                        (Law::Bare, false) => Role::Fixed(ps),
                        (Law::Bare, true) => Role::Var(Closure::Valve { ps }),
                        (law, valve) => Role::Var(Closure::Restricted { ps, law, valve }),
                    }
                } else {
                    match self.model.idle[i] {
                        Idle::Closed => Role::Closed,
                        Idle::Drain => Role::Fixed(0.0),
                        Idle::Pocket => Role::Var(Closure::Pocket),
                    }
                }
            })
            .collect();
        if self.flow_noise_rel.is_none() {
            // The film's measured flow noise, at the supplies (once per grid: a noisy backend
            // measures it once per grid size anyway).
            let bearing = self.per_orifice.clone().expect("set above");
            let ps: Vec<f64> = roles
                .iter()
                .map(|role| match role {
                    Role::Closed => 0.0,
                    Role::Fixed(p) => *p,
                    Role::Var(c) => c.supply(),
                })
                .collect();
            self.flow_noise_rel = Some(film.flow_noise_rel(&FilmProblem { slot, bearing: &bearing, grid, options, state: *state, p_inj_pa: &ps }));
        }
        let mut r = self.solve_roles(film, slot, grid, options, state, &roles)?;
        r.p_supply_pa = roles
            .iter()
            .map(|role| match role {
                Role::Closed => 0.0,
                Role::Fixed(p) => *p,
                Role::Var(c) => c.supply(),
            })
            .collect();
        // Fed and passing flow from the supply: a bare hole, an open valve, a restrictor
        // with forward flow. A drain, a pocket, a shut valve or a closed orifice is not.
        r.orifice_open = roles
            .iter()
            .zip(&r.p_inj_pa)
            .map(|(role, &x)| match *role {
                Role::Closed => false,
                Role::Fixed(p) => p > 0.0,
                Role::Var(Closure::Pocket) => false,
                Role::Var(Closure::Valve { ps }) => x <= ps,
                Role::Var(c @ Closure::Restricted { .. }) => c.flow(x).0 > 0.0,
            })
            .collect();
        Ok(r)
    }

    /// Film solves for one set of roles: quasi-Newton on the unknown pocket pressures.
    ///
    /// Each iteration solves the film at the current pocket pressures x, takes the film's
    /// flows Q(x) and its response K = ∂Q/∂x (finite differences, one solve per unknown,
    /// kept between calls and corrected by Broyden's update), and solves the small model
    /// q(x′) = Q(x) + K (x′ − x) exactly — every unknown's closure, check valves and the
    /// square-root and saturating laws included (nonlinear Gauss–Seidel with a bracketed
    /// scalar root per unknown; K is diagonally dominant, so it converges) — for the next x.
    /// The step is globalised by a line search on the scaled continuity error: the pockets
    /// are coupled through K's off-diagonal, so no per-pocket bracket stays valid while the
    /// others move (brackets per pocket, the first version, bisected two-row capillary
    /// designs onto stale bounds: 28 of 28 failed at 40×9).
    fn solve_roles(&mut self, film: &mut dyn CaseFilm, slot: usize, grid: &Grid, options: &FilmOptions, state: &JournalState, roles: &[Role]) -> Result<FilmResult, FilmError> {
        let n = roles.len();
        let active: Vec<bool> = roles.iter().map(|r| *r != Role::Closed).collect();
        let mask: u64 = active.iter().enumerate().filter(|(_, a)| **a).map(|(i, _)| 1u64 << (i % 64)).sum();
        let bearing = self.per_orifice.clone().expect("set in solve");
        let g = self.grids.entry(mask).or_insert_with(|| Arc::new(masked_grid(grid, &active))).clone();
        let unknown: Vec<usize> = (0..n).filter(|&i| matches!(roles[i], Role::Var(_))).collect();
        let closures: Vec<Closure> = unknown.iter().map(|&i| if let Role::Var(c) = roles[i] { c } else { unreachable!() }).collect();
        let mut p: Vec<f64> = roles.iter().map(|r| if let Role::Fixed(v) = r { *v } else { 0.0 }).collect();
        let mem = &self.slots[slot];
        for (a, &i) in unknown.iter().enumerate() {
            let last = mem.pocket[i];
            p[i] = match closures[a] {
                // A valve starts open (at its supply) unless it was shut last time.
                Closure::Valve { ps } => {
                    if last.is_finite() {
                        last.max(ps)
                    } else {
                        ps
                    }
                }
                // A restricted pocket starts where it was (behind a shut valve that is above
                // its supply: the film's pressure over it, which moves little between calls).
                Closure::Restricted { ps, .. } => {
                    if last.is_finite() {
                        last
                    } else {
                        0.5 * ps
                    }
                }
                Closure::Pocket => {
                    if last.is_finite() {
                        last
                    } else {
                        0.0
                    }
                }
            };
        }
        let m = unknown.len();
        let flow_noise = self.flow_noise_rel.unwrap_or(0.0);
        let shut_tol = self.shut_tol;
        let mut k: Option<Vec<f64>> = mem.k.iter().find(|(u, _)| *u == unknown).map(|(_, k)| k.clone());
        let kept = k.is_some();
        let mut solves = 0usize;
        let mut run = |p: &[f64]| -> Result<FilmResult, FilmError> {
            solves += 1;
            film.solve(&FilmProblem { slot, bearing: &bearing, grid: &g, options, state: *state, p_inj_pa: p })
        };
        let result = (|| {
            let mut r = run(&p)?;
            if m == 0 {
                return Ok(r);
            }
            let mut fresh = false;
            // The iterate with the smallest continuity error, for the iteration cap.
            let mut best: Option<(f64, FilmResult, Vec<f64>)> = None;
            // On a noisy film, the iterate with the smallest continuity error among those
            // within the film's flow noise (never set on an exact film).
            let mut best_noisy: Option<(f64, FilmResult, Vec<f64>)> = None;
            let mut last_f_rel = f64::INFINITY;
            for it in 0..MAX_NEWTON {
                let x: Vec<f64> = unknown.iter().map(|&i| p[i]).collect();
                let qf: Vec<f64> = unknown.iter().map(|&i| r.q_inj_m3_s[i]).collect();
                let p_ref = closures.iter().map(|c| c.supply()).chain(x.iter().map(|v| v.abs())).fold(r.p_max_pa, f64::max).max(1e5);
                // Open valves that pass forward flow and nothing else unknown: done, no K needed.
                if closures.iter().zip(&x).zip(&qf).all(|((c, &xa), &q)| matches!(*c, Closure::Valve { ps } if xa <= ps && q >= 0.0)) {
                    return Ok(r);
                }
                let k_diag = |k: &Option<Vec<f64>>, a: usize| k.as_ref().map(|kk| kk[a * m + a]).filter(|v| *v > 0.0).unwrap_or(0.0);
                let scales: Vec<f64> = (0..m).map(|a| flow_scale(&closures[a], x[a], qf[a], k_diag(&k, a) * p_ref)).collect();
                let (f_rel, phi) = continuity(&closures, &x, &qf, &scales);
                // Or, on an iterative film, its shut pockets within the film's flow floor (and
                // its restrictors within `TOL_Q`): see `SupplyFilm::with_shut_tolerance`.
                if f_rel <= TOL_Q || (shut_tol > TOL_Q && shut_within(&closures, &x, &qf, &scales, shut_tol)) {
                    return Ok(r);
                }
                // On a noisy film, an iterate whose continuity errors are all within a small
                // multiple of the film's flow noise is as good as its flows can tell
                // (`NOISE_Q_FACTOR`): accepted where the iteration stalls or stops.
                let noisy_ok = flow_noise > 0.0 && within_flow_noise(&closures, &x, &qf, &unknown, &r.orifice_conductance_m3_s_pa, NOISE_Q_FACTOR * flow_noise * p_ref);
                if noisy_ok && best_noisy.as_ref().is_none_or(|b| f_rel < b.0) {
                    best_noisy = Some((f_rel, r.clone(), p.clone()));
                }
                if best.as_ref().is_none_or(|b| f_rel < b.0) {
                    best = Some((f_rel, r.clone(), p.clone()));
                }
                if !fresh && it > 0 && f_rel > 0.25 * last_f_rel {
                    // A kept K that no longer cuts the error fourfold per step: measure it here.
                    k = None;
                }
                last_f_rel = f_rel;
                if k.as_ref().is_some_and(|kk| (0..m).any(|a| !(kk[a * m + a] > 0.0))) {
                    // A kept or updated K that lost its positive diagonal: measure it again.
                    k = None;
                }
                if k.is_none() {
                    // The flow noise of each unknown (m³/s): 0 on an exact film.
                    let noise_q: Vec<f64> = unknown.iter().map(|&i| flow_noise * r.orifice_conductance_m3_s_pa.get(i).copied().unwrap_or(0.0) * p_ref).collect();
                    let mut kk = film_response(&mut run, &p, &unknown, &qf, 1e-3 * p_ref, &noise_q, K_STEP_MAX * p_ref)?;
                    // A measured response without a positive diagonal is the film solver's
                    // noise (f32 GPU flows carry the rounding of the hole terms): that pocket
                    // is decoupled and given 1e-3 of its hole's conductance (the film's is
                    // 10⁻³–10⁻⁴ of it), and the iteration goes on to its noise acceptance.
                    for a in 0..m {
                        if !(kk[a * m + a] > 0.0) {
                            for b in (0..m).filter(|&b| b != a) {
                                kk[a * m + b] = 0.0;
                                kk[b * m + a] = 0.0;
                            }
                            kk[a * m + a] = 1e-3 * r.orifice_conductance_m3_s_pa.get(unknown[a]).copied().unwrap_or(0.0);
                        }
                    }
                    k = Some(kk);
                    fresh = true;
                }
                let kk = k.as_ref().expect("set above");
                let Some(mut xn) = model_solve(&closures, kk, &x, &qf) else {
                    return Err(FilmError::Backend(format!("pocket pressures: film response without positive diagonal: {kk:?}")));
                };
                if xn.iter().any(|v| !(v.abs() <= 2.0 * p_ref)) {
                    // A step beyond any pressure in the bearing (a K whose diagonal a Broyden
                    // update or a kink left near zero): measure K here; a fresh K that still
                    // asks for it is clamped, and the line search takes over.
                    if !fresh {
                        k = None;
                        continue;
                    }
                    for v in xn.iter_mut() {
                        *v = if v.is_nan() { 0.0 } else { v.clamp(-2.0 * p_ref, 2.0 * p_ref) };
                    }
                }
                let step = xn.iter().zip(&x).fold(0.0, |a: f64, (u, v)| a.max((u - v).abs()));
                if step <= TOL * p_ref {
                    return Ok(r);
                }
                // Line search on the scaled continuity error along the model's step. The
                // pockets are coupled (K's off-diagonal), so no per-pocket bracket holds; the
                // merit φ = Σ (F/scale)² falls along the step for small t wherever K is
                // the film's response, also across a kink of Q(x) (a pocket over the p = 0
                // line of a Swift–Stieber film), where the full step overshoots.
                let mut t = 1.0;
                let mut accepted = None;
                let mut trial_error = None;
                for _ in 0..LINE_SEARCH {
                    for (a, &i) in unknown.iter().enumerate() {
                        p[i] = x[a] + t * (xn[a] - x[a]);
                    }
                    // A trial the film solver cannot solve (an iterative solver stalling on a
                    // pocket pressure far from the last field) is a rejected trial, not a
                    // failed call: the step is shortened, or K measured afresh at x.
                    let rt = match run(&p) {
                        Ok(rt) => rt,
                        Err(e @ (FilmError::NoConvergence { .. } | FilmError::NonFinite(_))) => {
                            trial_error = Some(e);
                            if !fresh {
                                break;
                            }
                            t *= 0.5;
                            continue;
                        }
                        Err(e) => return Err(e),
                    };
                    let xt: Vec<f64> = unknown.iter().map(|&i| p[i]).collect();
                    let qt: Vec<f64> = unknown.iter().map(|&i| rt.q_inj_m3_s[i]).collect();
                    let (_, phi_t) = continuity(&closures, &xt, &qt, &scales);
                    if phi_t <= (1.0 - 1e-4 * t) * phi {
                        accepted = Some((rt, xt, qt));
                        break;
                    }
                    if !fresh || t * step <= NOISE_ACCEPT * p_ref {
                        break;
                    }
                    t *= 0.5;
                }
                let Some((rt, xt, qt)) = accepted else {
                    for (a, &i) in unknown.iter().enumerate() {
                        p[i] = x[a];
                    }
                    if step <= NOISE_STEP * p_ref && f_rel <= NOISE_F {
                        // A step this small that does not lower an error this small is the
                        // film solver's noise, whatever K: no new K would help.
                        return Ok(r);
                    }
                    if !fresh {
                        // A kept K whose step does not lower the error: measure K at x.
                        k = None;
                        continue;
                    }
                    // A fresh K whose step does not lower the error down to the solver's noise
                    // (or after `LINE_SEARCH` halvings): x is as close as the film's noise
                    // lets the pockets get (SOR at 1e-8 of its flux scale; f32 GPU flows).
                    if f_rel <= ACCEPT || noisy_ok {
                        return Ok(r);
                    }
                    if let Some(e) = trial_error {
                        return Err(e);
                    }
                    break;
                };
                // Secant information from steps near the solver's noise is noise: only steps
                // above 1e-6 of the pressure scale update K.
                if t * step >= 1e-6 * p_ref {
                    broyden(k.as_mut().expect("set above"), &xt, &qt, &x, &qf, m);
                }
                fresh = false;
                r = rt;
            }
            // The iteration cap, or a fresh K that could not lower a large error: the best
            // iterate is kept if its continuity holds to `CAP_ACCEPT`, else (a noisy film) the
            // best one within the film's flow noise; else the solve fails, reporting that error.
            match best {
                Some((f, r_best, p_best)) if f <= CAP_ACCEPT => {
                    p.copy_from_slice(&p_best);
                    Ok(r_best)
                }
                _ if best_noisy.is_some() => {
                    let (_, r_best, p_best) = best_noisy.expect("checked");
                    p.copy_from_slice(&p_best);
                    Ok(r_best)
                }
                b => Err(FilmError::NoConvergence { iterations: MAX_NEWTON, residual: b.map_or(f64::INFINITY, |b| b.0), tolerance: CAP_ACCEPT }),
            }
        })();
        self.solves += solves;
        let r = result?;
        let mem = &mut self.slots[slot];
        for &i in &unknown {
            mem.pocket[i] = p[i];
        }
        // This set's K goes first; a kept K this call dropped without measuring another is
        // forgotten; the other sets' stay.
        let had = mem.k.iter().position(|(u, _)| *u == unknown);
        match (k, had) {
            (Some(k), h) => {
                if let Some(h) = h {
                    mem.k.remove(h);
                }
                mem.k.insert(0, (unknown, k));
                mem.k.truncate(K_SETS);
            }
            (None, Some(h)) if kept => {
                mem.k.remove(h);
            }
            (None, _) => {}
        }
        Ok(r)
    }
}

/// An unknown's flow scale for its continuity error: its larger of the supply's and the
/// film's flow, with a floor for flows near zero — the restrictor's flow into an ambient
/// pocket, or for a pocket or a valve (q = 0) the flow P_ref drives through the film,
/// `k_p_ref` = K_aa·P_ref (an iterative film's noise in a shut pocket's flow is ~1e-6 of it).
fn flow_scale(c: &Closure, x: f64, q_film: f64, k_p_ref: f64) -> f64 {
    let floor = match *c {
        Closure::Restricted { ps, law, .. } => law.flow(ps, 0.0).0.abs(),
        _ => k_p_ref,
    };
    c.flow(x).0.abs().max(q_film.abs()).max(floor)
}

/// One unknown's continuity error q(x) − Q at pocket pressure `x` with film flow `q_film`,
/// m³/s: 0 for an open valve passing forward flow; an open valve with backflow, or a shut
/// one, must have Q = 0 (its error is the film's flow).
fn continuity_error(c: &Closure, x: f64, q_film: f64) -> f64 {
    match *c {
        Closure::Valve { ps } if x <= ps && q_film >= 0.0 => 0.0,
        _ => c.flow(x).0 - q_film,
    }
}

/// Continuity errors at pocket pressures `x` with film flows `q_film`: the largest relative
/// error |q − Q|/scale, and the merit Σ ((q − Q)/scale)² of the line search. An open valve
/// passing forward flow is satisfied; an open valve with backflow, or a shut one, must have
/// Q = 0 (its error is the film's flow).
fn continuity(closures: &[Closure], x: &[f64], q_film: &[f64], scales: &[f64]) -> (f64, f64) {
    let (mut f_rel, mut phi) = (0.0_f64, 0.0);
    for (a, c) in closures.iter().enumerate() {
        let f = continuity_error(c, x[a], q_film[a]);
        let e = if f == 0.0 {
            0.0
        } else if scales[a] > 0.0 {
            f.abs() / scales[a]
        } else {
            f64::INFINITY
        };
        f_rel = f_rel.max(e);
        phi += e * e;
    }
    (f_rel, phi)
}

/// Whether every restricted unknown's continuity error is within `TOL_Q` of its flow scale,
/// and every blind pocket's or shut valve's (its target flow 0, its scale the flow P_ref
/// drives through the film) within `tol_shut`.
fn shut_within(closures: &[Closure], x: &[f64], q_film: &[f64], scales: &[f64], tol_shut: f64) -> bool {
    closures.iter().enumerate().all(|(a, c)| {
        let f = continuity_error(c, x[a], q_film[a]);
        let tol = match *c {
            Closure::Pocket | Closure::Valve { .. } => tol_shut,
            Closure::Restricted { .. } => TOL_Q,
        };
        f == 0.0 || (scales[a] > 0.0 && f.abs() <= tol * scales[a])
    })
}

/// Whether every unknown's continuity error |q − Q| (as in [`continuity`]) is at most
/// `noise_p` (Pa) times its hole's conductance `g_hole[unknown[a]]`: the film's flow noise.
fn within_flow_noise(closures: &[Closure], x: &[f64], q_film: &[f64], unknown: &[usize], g_hole: &[f64], noise_p: f64) -> bool {
    closures.iter().enumerate().all(|(a, c)| {
        let f = continuity_error(c, x[a], q_film[a]);
        f.abs() <= noise_p * g_hole.get(unknown[a]).copied().unwrap_or(0.0)
    })
}

/// K = ∂Q/∂x over the unknowns by forward differences of `d`, Pa (one solve per unknown).
/// On a noisy film (`noise_q`: each unknown's flow noise, m³/s; all 0 on an exact one) a
/// column whose own flow change is under `K_RESOLVE_FACTOR` × its noise is measured again
/// at a step grown in proportion, at most `d_max`.
#[allow(clippy::too_many_arguments)]
fn film_response(run: &mut dyn FnMut(&[f64]) -> Result<FilmResult, FilmError>, p: &[f64], unknown: &[usize], qf: &[f64], d: f64, noise_q: &[f64], d_max: f64) -> Result<Vec<f64>, FilmError> {
    let m = unknown.len();
    let mut kk = vec![0.0; m * m];
    for b in 0..m {
        let mut pp = p.to_vec();
        pp[unknown[b]] += d;
        let mut rb = run(&pp)?;
        let mut db = d;
        let floor = K_RESOLVE_FACTOR * noise_q[b];
        let dq = (rb.q_inj_m3_s[unknown[b]] - qf[b]).abs();
        if floor > 0.0 && dq < floor && d < d_max {
            db = (d * floor / dq.max(1e-3 * floor)).min(d_max);
            pp[unknown[b]] = p[unknown[b]] + db;
            rb = run(&pp)?;
        }
        for a in 0..m {
            kk[a * m + b] = (rb.q_inj_m3_s[unknown[a]] - qf[a]) / db;
        }
    }
    Ok(kk)
}

/// Broyden's update of K with the step (x − xp, Q − Qp).
fn broyden(kk: &mut [f64], x: &[f64], q: &[f64], xp: &[f64], qp: &[f64], m: usize) {
    let dp: Vec<f64> = (0..m).map(|a| x[a] - xp[a]).collect();
    let dd: f64 = dp.iter().map(|v| v * v).sum();
    if dd > 0.0 {
        for a in 0..m {
            let kd: f64 = (0..m).map(|b| kk[a * m + b] * dp[b]).sum();
            let c = (q[a] - qp[a] - kd) / dd;
            for b in 0..m {
                kk[a * m + b] += c * dp[b];
            }
        }
    }
}

/// The pocket pressures x′ that close every unknown on the affine film model
/// Q(x′) = Q(x) + K (x′ − x): nonlinear Gauss–Seidel, each unknown by its exact scalar
/// closure. None if K has a non-positive diagonal (no film response to a pocket).
fn model_solve(closures: &[Closure], kk: &[f64], x: &[f64], qf: &[f64]) -> Option<Vec<f64>> {
    let m = x.len();
    if (0..m).any(|a| !(kk[a * m + a] > 0.0)) {
        return None;
    }
    let scale = x.iter().map(|v| v.abs()).chain(closures.iter().map(|c| c.supply())).fold(1.0, f64::max);
    let mut xn = x.to_vec();
    for _ in 0..1000 {
        let mut change: f64 = 0.0;
        for a in 0..m {
            let kaa = kk[a * m + a];
            // Q_a(x′) = c + K_aa x′_a with the other unknowns at their current x′.
            let c = qf[a] - kaa * x[a] + (0..m).filter(|&b| b != a).map(|b| kk[a * m + b] * (xn[b] - x[b])).sum::<f64>();
            let v = closures[a].solve(c, kaa);
            change = change.max((v - xn[a]).abs());
            xn[a] = v;
        }
        if change <= 1e-14 * scale {
            break;
        }
    }
    Some(xn)
}

/// `grid` with the orifices not in `active` removed (⊙ = 0 on their nodes).
fn masked_grid(grid: &Grid, active: &[bool]) -> Grid {
    let mut g = grid.clone();
    for (id, w) in g.orifice_id.iter_mut().zip(g.orifice_weight_m2.iter_mut()) {
        if *id != u32::MAX && !active.get(*id as usize).copied().unwrap_or(false) {
            *id = u32::MAX;
            *w = 0.0;
        }
    }
    g
}

/// Film conductance of each orifice of `bearing`, m³/(s·Pa): the flow into a centred,
/// non-rotating film per unit pocket pressure, every orifice held at the same pressure
/// (periodic film). This is what a designer sizes a restrictor against: with a capillary of
/// conductance G_c, the pocket pressure ratio is β = p/P_s = 1/(1 + G_film/G_c).
pub fn film_conductance(film: &mut dyn CaseFilm, slot: usize, bearing: &Bearing, grid: &Grid) -> Result<Vec<f64>, FilmError> {
    let p0 = 1e6;
    let mut b = bearing.clone();
    for (i, o) in b.orifices.iter_mut().enumerate() {
        o.channel = i;
    }
    let opts = FilmOptions { cavitation: crate::cavitation::Cavitation::Gumbel, boundary: CircumferentialBoundary::Periodic, ..Default::default() };
    let p = vec![p0; b.orifices.len()];
    let r = film.solve(&FilmProblem { slot, bearing: &b, grid, options: &opts, state: JournalState::default(), p_inj_pa: &p })?;
    Ok(r.q_inj_m3_s.iter().map(|q| q / p0).collect())
}

/// Capillary conductance that gives the design pressure ratio β against a film of
/// conductance `g_film`: G_c = G_film·β/(1 − β), m³/(s·Pa).
pub fn capillary_for_ratio(g_film: f64, beta: f64) -> f64 {
    g_film * beta / (1.0 - beta)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laws_and_their_slopes() {
        let l = Law::Linear { g: 2e-12 };
        assert_eq!(l.flow(5e6, 1e6), (8e-6, -2e-12));
        let s = Law::SquareRoot { k: 1e-9 };
        let (q, d) = s.flow(4e6, 0.0);
        assert!((q - 1e-9 * 2e3).abs() < 1e-9 * 1e-3 && d < 0.0);
        let (q1, _) = s.flow(4e6, 1.0);
        assert!(((q1 - q) / 1.0 - d).abs() < 1e-3 * d.abs());
        let c = Law::ConstantFlow { q_set: 1e-6, g_open: 1e-8 };
        assert_eq!(c.flow(5e6, 1e6).0, 1e-6);
        assert_eq!(c.flow(5e6, 5e6 - 10.0).0, 1e-7);
    }

    #[test]
    fn scalar_closures_hit_their_roots() {
        let (c, k) = (-2e-7, 1e-13);
        // Capillary: g (P_s − x) = c + k x ⇒ x = (g P_s − c)/(g + k).
        let (g, ps) = (3e-13, 5e6);
        let x = Closure::Restricted { ps, law: Law::Linear { g }, valve: true }.solve(c, k);
        assert!((x - (g * ps - c) / (g + k)).abs() <= 1e-9 * ps, "{x}");
        // Sharp-edged orifice: the residual vanishes at the root.
        let cl = Closure::Restricted { ps, law: Law::SquareRoot { k: 1e-10 }, valve: true };
        let x = cl.solve(c, k);
        assert!((cl.flow(x).0 - c - k * x).abs() <= 1e-12 * (k * ps), "{x}");
        // Backflow: behind a valve the pocket floats (q = 0), without one the restrictor
        // carries the backflow.
        let c2 = -k * 8e6;
        assert_eq!(Closure::Restricted { ps, law: Law::Linear { g }, valve: true }.solve(c2, k), 8e6);
        let x = Closure::Restricted { ps, law: Law::Linear { g }, valve: false }.solve(c2, k);
        assert!((x - (g * ps - c2) / (g + k)).abs() <= 1e-9 * ps && x > ps);
        // Bare hole behind a valve: at its supply while the film takes flow, else a pocket.
        assert_eq!(Closure::Valve { ps }.solve(c, k), ps);
        assert_eq!(Closure::Valve { ps }.solve(c2, k), 8e6);
        assert_eq!(Closure::Pocket.solve(c2, k), 8e6);
    }

    #[test]
    fn the_model_solve_closes_coupled_pockets() {
        // Two capillary pockets on a diagonally dominant film response.
        let kk = [2e-13, -0.5e-13, -0.4e-13, 1.5e-13];
        let (x, q) = ([1e6, 2e6], [1e-7, 3e-7]);
        let cl = [Closure::Restricted { ps: 5e6, law: Law::Linear { g: 1e-13 }, valve: true }, Closure::Restricted { ps: 4e6, law: Law::Linear { g: 2e-13 }, valve: true }];
        let xn = model_solve(&cl, &kk, &x, &q).unwrap();
        for a in 0..2 {
            let qm = q[a] + (0..2).map(|b| kk[a * 2 + b] * (xn[b] - x[b])).sum::<f64>();
            assert!((cl[a].flow(xn[a]).0 - qm).abs() <= 1e-12 * 1e-7, "{a}: {xn:?}");
        }
        assert!(model_solve(&cl, &[0.0, 0.0, 0.0, 1.0], &x, &q).is_none());
    }
}
