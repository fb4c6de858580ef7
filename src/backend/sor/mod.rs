//! Red-black SOR on the CPU; rayon runs the grids of a batch in parallel, each grid on
//! one thread, so a grid's result is bit-identical whatever the thread count.
//!
//! Over-relaxation factor: the optimum for consistently ordered matrices,
//! ω = 2 / (1 + √(1 − ρ_J²)) (Young), with the Jacobi spectral radius ρ_J estimated from the
//! stencil itself: for each column j the lowest mode of the local coefficients,
//! ρⱼ = (A_θ cos(π/Nθ) + A_z cos(π/(Nz−1))) / (A_θ + A_z), and ρ_J = meanⱼ ρⱼ. (The
//! maximum over j over-estimated ω by ≈ 0.07 at L/D = 1 and cost 40 % more sweeps; the
//! mean lands within 0.02 of the measured optimum for L/D 0.25–1, see README.) On a
//! periodic film (no cut) the lowest Θ-mode is constant, cos(0) = 1. Swift–Stieber
//! (projected) solves cap ω at 1.9: near the free boundary the projection makes large ω
//! oscillate.
//!
//! Axial-mode correction (Gumbel, `SolverParams::axial_correction`; by default on films
//! without orifices): the film
//! operator is separable — aE, aW = w_z(k)·f(j), aN, aS = wθ(j)H³(j)·g(k) — so its slowest
//! error modes are each column's lowest axial mode φ(z) (the generalised eigenvector of the
//! axial operator against w_z, found by inverse iteration) times a smooth function of Θ. SOR
//! needs ≈ 11 sweeps per decade of residual for them on the engine's 90×21 grid. Before the
//! first sweep and after every [`CORRECT_EVERY`] sweeps the field is corrected by
//! p += φ(z)·c(Θ), with c from the Galerkin system (Pᵀ A P) c = Pᵀ r of the columns
//! (P = φ per column: a cyclic tridiagonal system of Nθ unknowns), and ω is Young's value
//! for the next axial mode (cos(2π/(Nz−1)) in the estimate below). The fixed point is the
//! same linear system. Orifices, grooves and the film-start cut enter through the
//! coefficients (the coarse system is built from them), so only the speed depends on the
//! separability. Swift–Stieber (projected) and JFO solves are not corrected: the correction
//! would ignore their complementarity.
//!
//! Convergence: the residual of each node is computed as it is updated (for the red
//! half it is exact, for the black half it already sees the new red values), so the
//! stopping test costs nothing extra; the solve stops when ‖r‖∞/‖b‖∞ < tolerance.
//!
//! Layout (see [`Layout`]): the field and the coefficients are split by colour into
//! contiguous, 64-byte aligned rows with a ghost slot for the periodic wrap, so a colour's
//! update is a loop of whole 8-lane chunks that the compiler vectorises (compiled for
//! AVX-512F / AVX2 where the CPU has them; no FMA contraction, so every ISA gives the same
//! bits). Only 1/aP, b and aP (f32, for the residual) are stored per node; the separable
//! aE, aW, aN, aS are rebuilt from per-row and per-column factors with the very products of
//! `Stencil::coeffs`. Each node sees exactly the operations of the scalar natural-order
//! implementation ([`sor_solve_reference`]): the iterates are bit-identical to it (tests/
//! sor_perf.rs); only the residual differs, by the f32 rounding of aP (~1e-7 relative).
//! The JFO p–θ solve ([`jfo_sor_solve`]) runs on the same layout, with θ split like p and
//! its per-node terms (aP, d, a_in, the known right-hand side) built once per solve; its
//! iterates, residual and sweep count are bit-identical to the scalar loop
//! ([`jfo_sor_solve_reference`], which recomputed every coefficient at every sweep).

mod axial;
mod jfo;

use axial::AxialCorrection;
use jfo::solve_one_jfo;
pub use jfo::{jfo_sor_solve, jfo_sor_solve_reference};

use super::{ContentStep, Fields, FilmBackend, FilmProblem, JfoSlots, SolverParams, WARM_START_FIELDS, WarmStart};
use crate::backend::jfo_slot_state;
use crate::cavitation::Cavitation;
use crate::film::{FilmResult, integrate};
use crate::reynolds::{FilmContent, FilmError, Stencil};
use rayon::prelude::*;
use std::f64::consts::PI;

/// Outcome of one SOR solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SorInfo {
    /// Sweeps performed.
    pub iterations: usize,
    /// Relative residual ‖b − A p‖∞ / ‖b‖∞ at the end (dimensionless).
    pub residual: f64,
    /// Over-relaxation factor ω used (dimensionless; the given one or the estimate).
    pub omega: f64,
}

/// Estimated optimal ω for a stencil (see module docs): the mean of the columns' local
/// Jacobi factors.
pub fn auto_omega(s: &Stencil) -> f64 {
    omega_estimate(s, false)
}

/// Sweeps between two axial-mode corrections of a Gumbel solve (see module docs). The
/// lowest mode comes back only through the coefficients' departure from separability
/// (orifices, the cut), slowly.
pub const CORRECT_EVERY: usize = 16;

/// The ω a solve uses: the given one, else the estimate — for the next axial mode when the
/// axial correction runs (its lowest mode is removed by the correction).
fn solve_omega(s: &Stencil, params: &SolverParams) -> f64 {
    params.omega.unwrap_or_else(|| if corrects(s, params) { omega_for_mode(s, false, 2.0) } else { auto_omega(s) })
}

/// Whether a solve gets the axial-mode correction.
fn corrects(s: &Stencil, params: &SolverParams) -> bool {
    params.axial_correction.applies(!s.p_orifice.is_empty()) && s.cavitation == Cavitation::Gumbel && s.nz >= 5
}

/// Young's ω from the columns' local lowest-mode Jacobi factors, reduced by their mean
/// (`use_max = false`, the CPU default) or their maximum (larger ω; the GPU's f32
/// stopping test was validated with it).
pub fn omega_estimate(s: &Stencil, use_max: bool) -> f64 {
    omega_for_mode(s, use_max, 1.0)
}

/// [`omega_estimate`] for the `mode`-th axial mode (1: the lowest; 2 once the axial-mode
/// correction removes the lowest).
fn omega_for_mode(s: &Stencil, use_max: bool, mode: f64) -> f64 {
    let kmid = s.nz / 2;
    let ct = if s.cut.is_some() || !s.groove_edges.is_empty() { (PI / s.nt as f64).cos() } else { 1.0 };
    let cz = (mode * PI / (s.nz - 1) as f64).cos();
    let mut rho: f64 = 0.0;
    for j in 0..s.nt {
        let at = s.wz[kmid] * (s.ae[j] + s.aw[j]);
        let az = s.wth[j] * s.h3[j] * (s.an[kmid] + s.as_[kmid]);
        let r = (at * ct + az * cz) / (at + az);
        rho = if use_max { rho.max(r) } else { rho + r };
    }
    if !use_max {
        rho /= s.nt as f64;
    }
    let w = 2.0 / (1.0 + (1.0 - rho * rho).max(0.0).sqrt());
    match s.cavitation {
        Cavitation::Gumbel => w.min(1.98),
        Cavitation::Reynolds | Cavitation::Jfo => w.min(1.9),
    }
}

/// Storage of the colour-split field and coefficients.
///
/// The unknowns are split by the parity q of j (j = 2i + q) into two arrays, and within
/// each array the even rows k come first (block A), then the odd rows (block B). Each row
/// holds m = Nθ/2 nodes and one ghost slot for the periodic wrap, padded to a multiple of
/// 8 slots: node (2i + q, k) lives at slot `OFF + pos(k)·rs + i + q`; the ghost of a q = 0
/// row (a copy of its node 0) follows its last node, that of a q = 1 row (a copy of its
/// node m−1) precedes its first.
///
/// Colour c is {q = 0, k ≡ c} ∪ {q = 1, k ≡ c + 1} (mod 2): two whole blocks. Every
/// neighbour is at a constant offset — N/S in the other block of the same array, E/W in the
/// same row of the other array, the wrap-around one read from the ghost — so a row's update
/// is a contiguous loop of whole 8-lane chunks. Ghost and pad slots carry zero coefficients
/// (harmless updates, zero residual); ghosts are refreshed after each block.
#[derive(Debug, Clone, Copy)]
struct Layout {
    m: usize,
    /// Row stride: m + 1 rounded up to a multiple of [`LANES`].
    rs: usize,
    nz: usize,
    /// Rows in block A (even k).
    na: usize,
}

/// Vector lanes of a chunk (8 × f64 = one AVX-512 register, two AVX2 ones).
const LANES: usize = 8;
/// Leading slack of every array, so that reads at slot −1 of the first row stay inside.
const OFF: usize = LANES;

impl Layout {
    fn new(nt: usize, nz: usize) -> Layout {
        let m = nt / 2;
        Layout { m, rs: (m + 1).div_ceil(LANES) * LANES, nz, na: nz.div_ceil(2) }
    }
    /// Array length: slack, rows, trailing slack (reads at slot rs of the last row).
    fn len(&self) -> usize {
        OFF + self.nz * self.rs + LANES
    }
    fn pos(&self, k: usize) -> usize {
        if k.is_multiple_of(2) { k / 2 } else { self.na + k / 2 }
    }
    fn row_of(&self, pos: usize) -> usize {
        if pos < self.na { 2 * pos } else { 2 * (pos - self.na) + 1 }
    }
    fn slot(&self, q: usize, k: usize, i: usize) -> usize {
        OFF + self.pos(k) * self.rs + i + q
    }
    /// Positions (rows of the array) of the interior rows k ≡ par (mod 2).
    fn interior(&self, par: usize) -> std::ops::Range<usize> {
        let first = if par == 0 { 2 } else { 1 };
        let last = if (self.nz - 2) % 2 == par { self.nz - 2 } else { self.nz - 3 };
        if last < first {
            return 0..0;
        }
        self.pos(first)..self.pos(last) + 1
    }
}

/// A zeroed buffer aligned to 64 bytes (a cache line, one AVX-512 register): rows start
/// on a line (the row stride is a multiple of 8), so the chunk loads of the target, N/S and
/// coefficient streams never straddle two lines.
#[derive(Debug, Clone)]
struct AVec<T: bytemuck::Pod> {
    lines: Vec<Line>,
    len: usize,
    _t: std::marker::PhantomData<T>,
}

#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(64))]
struct Line([u8; 64]);

thread_local! {
    /// Buffers of finished solves (up to 16, what a JFO solve holds), reused by the next
    /// solve on the same thread (saves the allocator ~2 µs a solve; every buffer is zeroed
    /// before reuse).
    static POOL: std::cell::RefCell<Vec<Vec<Line>>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl<T: bytemuck::Pod> AVec<T> {
    fn zeros(len: usize) -> Self {
        let n = (len * std::mem::size_of::<T>()).div_ceil(64);
        let mut lines = POOL.try_with(|p| p.borrow_mut().pop()).ok().flatten().unwrap_or_default();
        lines.clear();
        lines.resize(n, Line([0; 64]));
        AVec { lines, len, _t: std::marker::PhantomData }
    }
}

impl<T: bytemuck::Pod> Drop for AVec<T> {
    fn drop(&mut self) {
        let lines = std::mem::take(&mut self.lines);
        let _ = POOL.try_with(|p| {
            let mut p = p.borrow_mut();
            if p.len() < 16 {
                p.push(lines);
            }
        });
    }
}

impl<T: bytemuck::Pod> std::ops::Deref for AVec<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &bytemuck::cast_slice(&self.lines)[..self.len]
    }
}

impl<T: bytemuck::Pod> std::ops::DerefMut for AVec<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut bytemuck::cast_slice_mut(&mut self.lines)[..self.len]
    }
}

/// Coefficients of one parity array. The stencil is separable except for the diagonal and
/// the orifice terms (see `reynolds`): aE·open = wz_k · (ae_j·open_j), aW likewise,
/// aN = (wθ_j H³_j) · an_k, aS = (wθ_j H³_j) · as_k — the same products as
/// [`Stencil::coeffs`], so bit for bit the same values — so only 1/aP, b (f64) and aP (f32,
/// for the residual only) are stored per node: 20 bytes instead of 56, and the working set
/// of a 90×21 grid fits the L1 cache.
#[derive(Debug, Clone)]
struct Half {
    inv: AVec<f64>,
    b: AVec<f64>,
    ap: AVec<f32>,
    /// Per slot of a row (rs long, 0 at ghost and pads): ae·open, aw·open, wθ·H³.
    ae: Vec<f64>,
    aw: Vec<f64>,
    t: Vec<f64>,
}

impl Half {
    /// Builds the arrays with the operations of [`Stencil::coeffs`] (so the same bits): a
    /// vectorisable pass for the nodes without an orifice term (aO = 0, b = 0·0 − wz·src),
    /// then `coeffs` itself for the few orifice nodes.
    #[inline(always)]
    fn new(s: &Stencil, l: &Layout, q: usize) -> Half {
        let (n, rs, m) = (l.len(), l.rs, l.m);
        let mut h = Half { inv: AVec::zeros(n), b: AVec::zeros(n), ap: AVec::zeros(n), ae: vec![0.0; rs], aw: vec![0.0; rs], t: vec![0.0; rs] };
        // Raw per-slot column data of this parity (slot i + q holds j = 2i + q).
        let (mut cae, mut caw, mut csrc) = (vec![0.0; rs], vec![0.0; rs], vec![0.0; rs]);
        for i in 0..m {
            let j = 2 * i + q;
            cae[i + q] = s.ae[j];
            caw[i + q] = s.aw[j];
            csrc[i + q] = s.src[j];
            h.ae[i + q] = s.ae[j] * s.east_open[j];
            h.aw[i + q] = s.aw[j] * s.west_open[j];
            h.t[i + q] = s.wth[j] * s.h3[j];
        }
        let (cae, caw, csrc, ct) = (&cae[q..m + q], &caw[q..m + q], &csrc[q..m + q], &h.t[q..m + q]);
        for k in 1..s.nz - 1 {
            let (wz, an, as_) = (s.wz[k], s.an[k], s.as_[k]);
            let lo = l.slot(q, k, 0);
            let (inv, b, ap) = (&mut h.inv[lo..lo + m], &mut h.b[lo..lo + m], &mut h.ap[lo..lo + m]);
            for x in 0..m {
                let a_p = wz * cae[x] + wz * caw[x] + ct[x] * an + ct[x] * as_ + 0.0;
                inv[x] = 1.0 / a_p;
                b[x] = 0.0 * 0.0 - wz * csrc[x];
                ap[x] = a_p as f32;
            }
            // Orifice nodes (rare; most rows have none).
            let orow = &s.ocoef[k * s.nt..(k + 1) * s.nt];
            if !orow.iter().fold(false, |a, &v| a | (v != 0.0)) {
                continue;
            }
            for i in 0..m {
                let j = 2 * i + q;
                if orow[j] != 0.0 {
                    let (_, _, _, _, a_p, bb) = s.coeffs(j, k);
                    h.inv[lo + i] = 1.0 / a_p;
                    h.b[lo + i] = bb;
                    h.ap[lo + i] = a_p as f32;
                }
            }
        }
        h
    }
}

/// Relaxes whole rows (`t`, a multiple of rs slots) from their east/west/north/south
/// neighbour runs and folds |residual| into `acc`; `rows[r]` = (wz, an, as) of row r. Per
/// node: the same operations, in the same order, as the scalar reference, so the iterates
/// are bit-identical; the residual is |gs − old|·aP (= |b − A p| before the update; 0 for
/// a node the projection holds at 0 that wants no pressure). Chunks of [`LANES`] with
/// per-lane maxima: vector code.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn relax_rows<const PROJ: bool>(t: &mut [f64], e: &[f64], w: &[f64], n: &[f64], s: &[f64], inv: &[f64], b: &[f64], ap: &[f32], h: &Half, rows: &[[f64; 3]], omega: f64, acc: &mut [f64; LANES]) {
    let rs = h.ae.len();
    let len = rows.len() * rs;
    let (t, e, w, n, s, inv, b, ap) = (&mut t[..len], &e[..len], &w[..len], &n[..len], &s[..len], &inv[..len], &b[..len], &ap[..len]);
    let (ce, cw, ct) = (&h.ae[..rs], &h.aw[..rs], &h.t[..rs]);
    for (r, &[wz, an, as_]) in rows.iter().enumerate() {
        for c in 0..rs / LANES {
            let cr = c * LANES..(c + 1) * LANES;
            let x = r * rs + c * LANES..r * rs + (c + 1) * LANES;
            let tt: &mut [f64; LANES] = (&mut t[x.clone()]).try_into().unwrap();
            let arr = |v: &[f64]| -> [f64; LANES] { v[x.clone()].try_into().unwrap() };
            let col = |v: &[f64]| -> [f64; LANES] { v[cr.clone()].try_into().unwrap() };
            let (ee, ww, nn, ss, iv, bb) = (arr(e), arr(w), arr(n), arr(s), arr(inv), arr(b));
            let (ce, cw, ct) = (col(ce), col(cw), col(ct));
            let aa: [f32; LANES] = ap[x.clone()].try_into().unwrap();
            for l in 0..LANES {
                let old = tt[l];
                let rhs = bb[l] + (wz * ce[l]) * ee[l] + (wz * cw[l]) * ww[l] + (ct[l] * an) * nn[l] + (ct[l] * as_) * ss[l];
                let gs = rhs * iv[l];
                let d = gs - old;
                let mut new = old + omega * d;
                let mut res = d.abs() * aa[l] as f64;
                if PROJ {
                    new = if new > 0.0 { new } else { 0.0 };
                    if old <= 0.0 && gs <= 0.0 {
                        res = 0.0;
                    }
                }
                tt[l] = new;
                // max ignoring NaN, as f64::max in the reference.
                acc[l] = if res > acc[l] { res } else { acc[l] };
            }
        }
    }
}

/// The target run of rows `lo..hi` (slots) of a parity array whose rows have parity `par`,
/// and its north and south neighbour runs in the same array: N/S of a block-A row (k = 2r)
/// are rows 2r + 1 and 2r − 1, at + d and + d − rs; those of a block-B row (k = 2r + 1)
/// rows 2r + 2 and 2r, at − d + rs and − d.
#[inline(always)]
fn target_and_ns(xq: &mut [f64], par: usize, lo: usize, hi: usize, rs: usize, d: usize) -> (&mut [f64], &[f64], &[f64]) {
    let (a, bb) = xq.split_at_mut(OFF + d);
    if par == 0 { (&mut a[lo..hi], &bb[lo - OFF..hi - OFF], &bb[lo - OFF - rs..hi - OFF - rs]) } else { (&mut bb[lo - OFF - d..hi - OFF - d], &a[lo - d + rs..hi - d + rs], &a[lo - d..hi - d]) }
}

/// Copies the periodic wrap into the ghost slots of rows `rows` of parity array `q`, after
/// their half-sweep.
#[inline(always)]
fn refresh_ghosts(xq: &mut [f64], rows: std::ops::Range<usize>, q: usize, rs: usize, m: usize) {
    for p in rows {
        let r0 = OFF + p * rs;
        if q == 0 {
            xq[r0 + m] = xq[r0];
        } else {
            xq[r0] = xq[r0 + m];
        }
    }
}

/// One red-black sweep; returns the largest |residual|. `rows[pos]` = (wz, an, as) of the
/// row at array position pos.
#[inline(always)]
fn sweep<const PROJ: bool>(x: &mut [AVec<f64>; 2], h: &[Half; 2], l: &Layout, rows: &[[f64; 3]], omega: f64) -> f64 {
    let (rs, m) = (l.rs, l.m);
    // Slot distance between row 2r (block A) and row 2r + 1 (block B).
    let d = l.na * rs;
    let mut acc = [0.0f64; LANES];
    // The colour/parity loops are written out here and in `jfo::jfo_sweep`: a shared
    // iterator over the four half-sweeps was measured 40 % slower per solve (90×21 Gumbel
    // warm 78 against 56 µs; JFO 106 against 86 µs), so the skeleton stays duplicated.
    for color in 0..2 {
        for (q, hq) in h.iter().enumerate() {
            // Rows of parity array q in colour `color`: k ≡ color + q (mod 2).
            let par = (color + q) % 2;
            let pr = l.interior(par);
            if pr.is_empty() {
                continue;
            }
            let (x0, x1) = x.split_at_mut(1);
            let (xq, xo) = if q == 0 { (&mut x0[0], &x1[0]) } else { (&mut x1[0], &x0[0]) };
            let (lo, hi) = (OFF + pr.start * rs, OFF + pr.end * rs);
            let (t, nn, ss) = target_and_ns(xq, par, lo, hi, rs, d);
            // E/W: for q = 0 (j = 2i) the odd nodes i and i − 1 are at the other array's
            // same slot + 1 and + 0; for q = 1 (j = 2i + 1) the even nodes i + 1 and i at
            // + 0 and − 1.
            let (ee, ww) = if q == 0 { (&xo[lo + 1..hi + 1], &xo[lo..hi]) } else { (&xo[lo..hi], &xo[lo - 1..hi - 1]) };
            relax_rows::<PROJ>(t, ee, ww, nn, ss, &hq.inv[lo..hi], &hq.b[lo..hi], &hq.ap[lo..hi], hq, &rows[pr.clone()], omega, &mut acc);
            refresh_ghosts(xq, pr, q, rs, m);
        }
    }
    acc.iter().fold(0.0, |a: f64, &v| if v > a { v } else { a })
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn iterate<const PROJ: bool>(
    x: &mut [AVec<f64>; 2],
    h: &[Half; 2],
    l: &Layout,
    s: &Stencil,
    omega: f64,
    params: &SolverParams,
    corr: Option<&AxialCorrection>,
    p: &mut [f64],
) -> Result<SorInfo, FilmError> {
    let inv_scale = 1.0 / s.b_scale;
    let rows: Vec<[f64; 3]> = (0..l.nz).map(|p| l.row_of(p)).map(|k| [s.wz[k], s.an[k], s.as_[k]]).collect();
    let mut residual = f64::INFINITY;
    for it in 1..=params.max_iterations {
        residual = sweep::<PROJ>(x, h, l, &rows, omega) * inv_scale;
        if !residual.is_finite() {
            return Err(FilmError::NonFinite(format!("SOR residual {residual} at sweep {it}")));
        }
        if residual < params.tolerance.max(s.residual_floor) {
            return Ok(SorInfo { iterations: it, residual, omega });
        }
        if let Some(c) = corr.filter(|_| it % CORRECT_EVERY == 0) {
            store(x, l, p);
            c.apply(p, s);
            load(p, l, x);
        }
    }
    Err(FilmError::NoConvergence { iterations: params.max_iterations, residual, tolerance: params.tolerance })
}

/// Everything after ω: build the split arrays, iterate, write the field back. Generic so
/// that the coefficient build is vectorised with the same instruction set as the sweeps.
#[inline(always)]
fn solve_split(s: &Stencil, p: &mut [f64], omega: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    let l = Layout::new(s.nt, s.nz);
    let h = [Half::new(s, &l, 0), Half::new(s, &l, 1)];
    let corr = corrects(s, params).then(|| AxialCorrection::new(s));
    if let Some(c) = &corr {
        c.apply(p, s);
    }
    let mut x = [AVec::zeros(l.len()), AVec::zeros(l.len())];
    load(p, &l, &mut x);
    let info = if s.cavitation == Cavitation::Reynolds { iterate::<true>(&mut x, &h, &l, s, omega, params, None, p) } else { iterate::<false>(&mut x, &h, &l, s, omega, params, corr.as_ref(), p) };
    // The field is written back even on failure, as the reference does.
    store(&x, &l, p);
    info
}

/// The full-grid field `p` into the colour-split arrays (ghosts refreshed).
#[inline(always)]
fn load(p: &[f64], l: &Layout, x: &mut [AVec<f64>; 2]) {
    let nt = 2 * l.m;
    for k in 0..l.nz {
        let row = &p[k * nt..(k + 1) * nt];
        let (x0, x1) = x.split_at_mut(1);
        let (a, b) = (&mut x0[0][l.slot(0, k, 0)..][..l.m], &mut x1[0][l.slot(1, k, 0)..][..l.m]);
        for i in 0..l.m {
            a[i] = row[2 * i];
            b[i] = row[2 * i + 1];
        }
        x[0][l.slot(0, k, l.m)] = x[0][l.slot(0, k, 0)];
        x[1][l.slot(1, k, 0) - 1] = x[1][l.slot(1, k, l.m - 1)];
    }
}

/// The colour-split arrays back into the full-grid field `p`.
#[inline(always)]
fn store(x: &[AVec<f64>; 2], l: &Layout, p: &mut [f64]) {
    let nt = 2 * l.m;
    for k in 0..l.nz {
        let row = &mut p[k * nt..(k + 1) * nt];
        let (a, b) = (&x[0][l.slot(0, k, 0)..][..l.m], &x[1][l.slot(1, k, 0)..][..l.m]);
        for i in 0..l.m {
            row[2 * i] = a[i];
            row[2 * i + 1] = b[i];
        }
    }
}

/// The same loop compiled for AVX2 / AVX-512F. No FMA contraction happens (Rust never
/// fuses a·b + c), so the arithmetic, hence every bit of the result, is the baseline's.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn solve_avx2(s: &Stencil, p: &mut [f64], omega: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    solve_split(s, p, omega, params)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn solve_avx512(s: &Stencil, p: &mut [f64], omega: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    solve_split(s, p, omega, params)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    Base,
    Avx2,
    Avx512,
}

/// Widest vector unit of this CPU; `OILFILM_SOR_ISA=base|avx2` caps it (for benches).
/// All three give bit-identical results.
fn isa() -> Isa {
    static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            let cap = std::env::var("OILFILM_SOR_ISA").unwrap_or_default();
            if cap != "base" && cap != "avx2" && is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if cap != "base" && is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Base
    })
}

/// Solves `s` in place on the full-grid field `p` (edges are kept as they are, 0).
pub fn sor_solve(s: &Stencil, p: &mut [f64], params: &SolverParams) -> Result<SorInfo, FilmError> {
    let (nt, nz) = (s.nt, s.nz);
    debug_assert_eq!(p.len(), nt * nz);
    assert!(nt % 2 == 0 && nt >= 4 && nz >= 3, "red-black SOR needs an even Nθ ≥ 4 and Nz ≥ 3");
    let omega = solve_omega(s, params);
    if s.b_scale == 0.0 {
        p.iter_mut().for_each(|v| *v = 0.0);
        return Ok(SorInfo { iterations: 0, residual: 0.0, omega });
    }
    #[cfg(target_arch = "x86_64")]
    match isa() {
        // SAFETY: the features were detected at run time.
        Isa::Avx512 => unsafe { solve_avx512(s, p, omega, params) },
        Isa::Avx2 => unsafe { solve_avx2(s, p, omega, params) },
        Isa::Base => solve_split(s, p, omega, params),
    }
    #[cfg(not(target_arch = "x86_64"))]
    solve_split(s, p, omega, params)
}

/// The previous scalar implementation (natural layout, packed per-node coefficients),
/// kept as the oracle that [`sor_solve`] is checked against (identical iterates) and as the
/// bench baseline.
#[doc(hidden)]
pub fn sor_solve_reference(s: &Stencil, p: &mut [f64], params: &SolverParams) -> Result<SorInfo, FilmError> {
    let (nt, nz) = (s.nt, s.nz);
    debug_assert_eq!(p.len(), nt * nz);
    let omega = solve_omega(s, params);
    if s.b_scale == 0.0 {
        p.iter_mut().for_each(|v| *v = 0.0);
        return Ok(SorInfo { iterations: 0, residual: 0.0, omega });
    }
    // The axial-mode correction at the same points as `sor_solve`'s (identical iterates).
    let corr = corrects(s, params).then(|| AxialCorrection::new(s));
    if let Some(c) = &corr {
        c.apply(p, s);
    }
    // Per-node coefficients [aE·open, aW·open, aN, aS, 1/aP, b], packed so one node's
    // stencil is one 48-byte load; built once per solve (≈ the cost of one sweep).
    let mut coef = vec![[0.0f64; 6]; nt * nz];
    for k in 1..nz - 1 {
        for j in 0..nt {
            let (a_e, a_w, a_n, a_s, a_p, b) = s.coeffs(j, k);
            coef[k * nt + j] = [a_e * s.east_open[j], a_w * s.west_open[j], a_n, a_s, 1.0 / a_p, b];
        }
    }
    let inv_scale = 1.0 / s.b_scale;
    let proj = s.cavitation == Cavitation::Reynolds;
    let mut residual = f64::INFINITY;
    // One node update; returns |residual| before the update (a node held at 0 by the
    // projection only counts if it wants pressure).
    #[inline(always)]
    fn update(p: &mut [f64], c: &[f64; 6], idx: usize, ie: usize, iw: usize, nt: usize, omega: f64, proj: bool) -> f64 {
        let rhs = c[5] + c[0] * p[ie] + c[1] * p[iw] + c[2] * p[idx + nt] + c[3] * p[idx - nt];
        let old = p[idx];
        let gs = rhs * c[4];
        let mut new = old + omega * (gs - old);
        if proj {
            new = new.max(0.0);
            if old <= 0.0 && gs <= 0.0 {
                p[idx] = new;
                return 0.0;
            }
        }
        p[idx] = new;
        ((gs - old) / c[4]).abs()
    }
    for it in 1..=params.max_iterations {
        let mut rmax: f64 = 0.0;
        for color in 0..2 {
            for k in 1..nz - 1 {
                let row = k * nt;
                let j0 = (color + k) % 2;
                // Wrap-around node first (j = 0 or the last odd/even one), then the interior
                // without index arithmetic for the periodic neighbours.
                if j0 == 0 {
                    rmax = rmax.max(update(p, &coef[row], row, row + 1, row + nt - 1, nt, omega, proj));
                }
                let mut j = if j0 == 0 { 2 } else { 1 };
                while j + 1 < nt {
                    let idx = row + j;
                    rmax = rmax.max(update(p, &coef[idx], idx, idx + 1, idx - 1, nt, omega, proj));
                    j += 2;
                }
                if j == nt - 1 {
                    let idx = row + j;
                    rmax = rmax.max(update(p, &coef[idx], idx, row, idx - 1, nt, omega, proj));
                }
            }
        }
        residual = rmax * inv_scale;
        if !residual.is_finite() {
            return Err(FilmError::NonFinite(format!("SOR residual {residual} at sweep {it}")));
        }
        if residual < params.tolerance.max(s.residual_floor) {
            return Ok(SorInfo { iterations: it, residual, omega });
        }
        if let Some(c) = corr.as_ref().filter(|_| it % CORRECT_EVERY == 0) {
            c.apply(p, s);
        }
    }
    Err(FilmError::NoConvergence { iterations: params.max_iterations, residual, tolerance: params.tolerance })
}

/// One SOR film solve from a warm start (or zeros): assemble, iterate, integrate.
pub fn solve_one(pb: &FilmProblem<'_>, warm: Option<Vec<f64>>, params: &SolverParams) -> (Result<FilmResult, FilmError>, Option<Vec<f64>>) {
    let s = match Stencil::assemble(pb.bearing, pb.grid, pb.options, &pb.state, pb.p_inj_pa) {
        Ok(s) => s,
        Err(e) => return (Err(e), warm),
    };
    let n = pb.grid.len();
    let mut p = match warm {
        Some(w) if w.len() == n && w.iter().all(|v| v.is_finite()) => w,
        _ => vec![0.0; n],
    };
    match sor_solve(&s, &mut p, params) {
        Ok(info) => {
            let mut clipped = p.clone();
            s.cavitation.finish(&mut clipped);
            let mut res = integrate(pb.bearing, pb.grid, &s, &pb.state, &clipped, &p, None);
            res.iterations = info.iterations;
            res.residual = info.residual;
            (Ok(res), Some(p))
        }
        // A failed solve leaves no warm start behind (it may hold garbage).
        Err(e) => (Err(e), None),
    }
}

/// A converged field of a slot with what it was solved for (`WarmStart::Extrapolated`).
#[derive(Debug, Clone)]
struct PastField {
    /// Journal state (x, y, 2ẋ/Ω, 2ẏ/Ω), m.
    state: [f64; 4],
    omega_rad_s: f64,
    p_inj_pa: Vec<f64>,
    p: Vec<f64>,
}

impl PastField {
    fn key(pb: &FilmProblem<'_>) -> [f64; 4] {
        let (s, w) = (&pb.state, pb.state.omega_rad_s);
        let v = if w != 0.0 { 2.0 / w } else { 0.0 };
        [s.x_m, s.y_m, v * s.vx_m_s, v * s.vy_m_s]
    }
}

/// The start extrapolated in the journal state through `past` (oldest first) for `pb`
/// (see [`WarmStart`]); `None` where fewer than two fields match its speed and orifice
/// pressures or the least-squares step is ill-posed.
fn extrapolated_start(past: &[PastField], pb: &FilmProblem<'_>) -> Option<Vec<f64>> {
    let same = |f: &PastField| {
        f.omega_rad_s.to_bits() == pb.state.omega_rad_s.to_bits() && f.p_inj_pa.len() == pb.p_inj_pa.len() && f.p_inj_pa.iter().zip(pb.p_inj_pa).all(|(a, b)| a.to_bits() == b.to_bits())
    };
    let (newest, older) = past.split_last()?;
    if !same(newest) || newest.p.len() != pb.grid.len() {
        return None;
    }
    // Newest first, the contiguous run of matching fields.
    let others: Vec<&PastField> = older.iter().rev().take_while(|f| same(f) && f.p.len() == newest.p.len()).collect();
    if others.is_empty() {
        return None;
    }
    let s0 = newest.state;
    let target: Vec<f64> = PastField::key(pb).iter().zip(&s0).map(|(a, b)| a - b).collect();
    let d: Vec<[f64; 4]> = others.iter().map(|f| std::array::from_fn(|i| f.state[i] - s0[i])).collect();
    // Least squares by the normal equations G c = D·(s − s₀), G = D Dᵀ (m ≤ 2 unknowns in four
    // dimensions), regularised relative to its trace so nearly collinear states stay solvable.
    let m = d.len();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut g = vec![vec![0.0; m]; m];
    let mut r = vec![0.0; m];
    for i in 0..m {
        for j in 0..m {
            g[i][j] = dot(&d[i], &d[j]);
        }
        r[i] = dot(&d[i], &target);
    }
    let tr: f64 = (0..m).map(|i| g[i][i]).sum();
    if !(tr > 0.0) {
        return None;
    }
    for (i, row) in g.iter_mut().enumerate() {
        row[i] += 1e-10 * tr;
    }
    let c = solve_small(g, r)?;
    if c.iter().any(|v| !v.is_finite() || v.abs() > 4.0) {
        return None;
    }
    let mut p = newest.p.clone();
    for (f, ck) in others.iter().zip(&c) {
        for (x, (a, b)) in p.iter_mut().zip(f.p.iter().zip(&newest.p)) {
            *x += ck * (a - b);
        }
    }
    Some(p)
}

/// The normal equations of one or two unknowns (`WARM_START_FIELDS` ≤ 3), by Cramer's rule.
fn solve_small(a: Vec<Vec<f64>>, b: Vec<f64>) -> Option<Vec<f64>> {
    const _: () = assert!(WARM_START_FIELDS <= 3, "solve_small takes at most two unknowns");
    match b.len() {
        1 => Some(vec![b[0] / a[0][0]]),
        2 => {
            let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
            (det != 0.0).then(|| vec![(b[0] * a[1][1] - a[0][1] * b[1]) / det, (a[0][0] * b[1] - a[1][0] * b[0]) / det])
        }
        _ => None,
    }
}

/// CPU red-black SOR backend.
pub struct SorBackend {
    params: SolverParams,
    fields: Fields,
    /// `WarmStart::Extrapolated`: each slot's last converged fields, oldest first.
    past: Fields<Vec<PastField>>,
    /// JFO θ (the state a JFO candidate carries between solves), content and time step per slot.
    jfo_slots: JfoSlots,
}

impl SorBackend {
    /// A backend with no stored fields, solving with `params`.
    pub fn new(params: SolverParams) -> Self {
        SorBackend { params, fields: Fields::default(), past: Fields::default(), jfo_slots: JfoSlots::default() }
    }
}

impl FilmBackend for SorBackend {
    fn name(&self) -> String {
        "sor".into()
    }

    fn solve_batch(&mut self, batch: &[FilmProblem<'_>]) -> Vec<Result<FilmResult, FilmError>> {
        type Warm = (Option<Vec<f64>>, Option<Vec<f64>>, Option<ContentStep>);
        let extrapolate = self.params.warm_start == WarmStart::Extrapolated;
        let warm: Vec<Warm> = batch
            .iter()
            .map(|pb| {
                let last = self.fields.take(pb.slot);
                let start = match self.past.get(pb.slot) {
                    Some(past) if extrapolate && pb.options.cavitation != Cavitation::Jfo => extrapolated_start(past, pb).or(last),
                    _ => last,
                };
                (start, self.jfo_slots.contents.take(pb.slot), self.jfo_slots.steps.get(pb.slot).cloned())
            })
            .collect();
        let params = self.params;
        type Out = (Result<FilmResult, FilmError>, Option<Vec<f64>>, Option<Vec<f64>>, Option<FilmContent>);
        let out: Vec<Out> = batch
            .par_iter()
            .zip(warm.into_par_iter())
            .map(|(pb, (w, wt, step))| {
                if pb.options.cavitation == Cavitation::Jfo {
                    let (r, f, m) = solve_one_jfo(pb, w, wt, step, &params);
                    let (p, t) = f.unzip();
                    (r, p, t, m)
                } else {
                    let (r, f) = solve_one(pb, w, &params);
                    (r, f, None, None)
                }
            })
            .collect();
        let mut results = Vec::with_capacity(out.len());
        for (pb, (r, f, t, m)) in batch.iter().zip(out) {
            if extrapolate && pb.options.cavitation != Cavitation::Jfo {
                match &f {
                    Some(f) => {
                        let mut past = self.past.take(pb.slot).unwrap_or_default();
                        if past.len() == WARM_START_FIELDS {
                            past.remove(0);
                        }
                        past.push(PastField { state: PastField::key(pb), omega_rad_s: pb.state.omega_rad_s, p_inj_pa: pb.p_inj_pa.to_vec(), p: f.clone() });
                        self.past.put(pb.slot, past);
                    }
                    // A failed solve leaves no warm start behind, nor an extrapolation.
                    None => {
                        self.past.take(pb.slot);
                    }
                }
            }
            if let Some(f) = f {
                self.fields.put(pb.slot, f);
            }
            if let Some(t) = t {
                self.jfo_slots.contents.put(pb.slot, t);
            }
            match m {
                Some(m) => self.jfo_slots.masses.put(pb.slot, m),
                None => {
                    self.jfo_slots.masses.take(pb.slot);
                }
            }
            results.push(r);
        }
        results
    }

    fn pressure_field(&mut self, slot: usize) -> Option<Vec<f64>> {
        self.fields.get(slot).map(|f| f.iter().map(|v| v.max(0.0)).collect())
    }

    jfo_slot_state!(jfo_slots);

    fn release(&mut self, slot: usize) {
        self.fields.take(slot);
        self.past.take(slot);
        self.jfo_slots.clear(slot);
    }
}
