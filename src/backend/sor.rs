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
//! Convergence: the residual of each node is computed as it is updated (for the red
//! half it is exact, for the black half it already sees the new red values), so the
//! stopping test costs nothing extra; the solve stops when ‖r‖∞/‖b‖∞ < tolerance.

use super::{FilmBackend, FilmProblem, Fields, SolverParams};
use crate::cavitation::Cavitation;
use crate::film::{integrate, FilmResult};
use crate::reynolds::{FilmError, Stencil};
use rayon::prelude::*;
use std::f64::consts::PI;

/// Outcome of one SOR solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SorInfo {
    pub iterations: usize,
    pub residual: f64,
    pub omega: f64,
}

/// Estimated optimal ω for a stencil (see module docs).
pub fn auto_omega(s: &Stencil) -> f64 {
    let kmid = s.nz / 2;
    let ct = if s.cut.is_some() { (PI / s.nt as f64).cos() } else { 1.0 };
    let cz = (PI / (s.nz - 1) as f64).cos();
    let mut rho: f64 = 0.0;
    for j in 0..s.nt {
        let at = s.wz[kmid] * (s.ae[j] + s.aw[j]);
        let az = s.wth[j] * s.h3[j] * (s.an[kmid] + s.as_[kmid]);
        rho += (at * ct + az * cz) / (at + az);
    }
    rho /= s.nt as f64;
    let w = 2.0 / (1.0 + (1.0 - rho * rho).max(0.0).sqrt());
    match s.cavitation {
        Cavitation::Gumbel => w.min(1.98),
        Cavitation::Reynolds => w.min(1.9),
    }
}

/// Storage of the colour-split field and coefficients.
///
/// The unknowns are split by the parity q of j (j = 2i + q) into two arrays, and within
/// each array the even rows k come first (block A), then the odd rows (block B); each row
/// holds m = Nθ/2 nodes plus one ghost slot for the periodic wrap: node (2i + q, k) lives
/// at slot `pos(k)·(m+1) + i + q`, the ghost of a q = 0 row (a copy of its node 0) at the
/// row's end, that of a q = 1 row (a copy of its node m−1) at the row's start.
///
/// Colour c is {q = 0, k ≡ c} ∪ {q = 1, k ≡ c + 1} (mod 2): two whole blocks. Within a
/// block every neighbour is at a constant offset — N/S in the other block of the same
/// array, E/W in the same row of the other array, with the wrap-around neighbour read from
/// the ghost — so a colour's update is two flat loops of ≈ (Nz−2)/2 · (m+1) nodes with no
/// index arithmetic: the compiler vectorises them. Ghost slots carry zero coefficients
/// (harmless updates, zero residual) and are refreshed after each block.
#[derive(Debug, Clone, Copy)]
struct Layout {
    m: usize,
    /// Row stride m + 1.
    rs: usize,
    nz: usize,
    /// Rows in block A (even k).
    na: usize,
}

impl Layout {
    fn new(nt: usize, nz: usize) -> Layout {
        let m = nt / 2;
        Layout { m, rs: m + 1, nz, na: nz.div_ceil(2) }
    }
    fn len(&self) -> usize {
        self.nz * self.rs
    }
    fn pos(&self, k: usize) -> usize {
        if k % 2 == 0 { k / 2 } else { self.na + k / 2 }
    }
    fn slot(&self, q: usize, k: usize, i: usize) -> usize {
        self.pos(k) * self.rs + i + q
    }
    /// Rows (positions in the array) of the interior rows k ≡ par (mod 2), as a range.
    fn interior(&self, par: usize) -> std::ops::Range<usize> {
        let first = if par == 0 { 2 } else { 1 };
        let last = if (self.nz - 2) % 2 == par { self.nz - 2 } else { self.nz - 3 };
        if last < first {
            return 0..0;
        }
        self.pos(first)..self.pos(last) + 1
    }
}

/// Coefficients of one parity array, in the field's layout (0 at ghosts and edges).
#[derive(Debug, Default, Clone)]
struct Half {
    /// aE·open, aW·open, aN, aS, 1/aP, aP, b.
    ae: Vec<f64>,
    aw: Vec<f64>,
    an: Vec<f64>,
    as_: Vec<f64>,
    inv: Vec<f64>,
    ap: Vec<f64>,
    b: Vec<f64>,
}

/// The coefficient slices of a run of nodes.
#[derive(Clone, Copy)]
struct Run<'a> {
    ae: &'a [f64],
    aw: &'a [f64],
    an: &'a [f64],
    as_: &'a [f64],
    inv: &'a [f64],
    ap: &'a [f64],
    b: &'a [f64],
}

impl Half {
    fn new(s: &Stencil, l: &Layout, q: usize) -> Half {
        let n = l.len();
        let mut h = Half {
            ae: vec![0.0; n],
            aw: vec![0.0; n],
            an: vec![0.0; n],
            as_: vec![0.0; n],
            inv: vec![0.0; n],
            ap: vec![0.0; n],
            b: vec![0.0; n],
        };
        for k in 1..s.nz - 1 {
            for i in 0..l.m {
                let j = 2 * i + q;
                let (a_e, a_w, a_n, a_s, a_p, b) = s.coeffs(j, k);
                let x = l.slot(q, k, i);
                h.ae[x] = a_e * s.east_open[j];
                h.aw[x] = a_w * s.west_open[j];
                h.an[x] = a_n;
                h.as_[x] = a_s;
                h.inv[x] = 1.0 / a_p;
                h.ap[x] = a_p;
                h.b[x] = b;
            }
        }
        h
    }

    #[inline(always)]
    fn run(&self, r: std::ops::Range<usize>) -> Run<'_> {
        Run {
            ae: &self.ae[r.clone()],
            aw: &self.aw[r.clone()],
            an: &self.an[r.clone()],
            as_: &self.as_[r.clone()],
            inv: &self.inv[r.clone()],
            ap: &self.ap[r.clone()],
            b: &self.b[r],
        }
    }
}

/// One node: the same operations, in the same order, as the scalar reference, so the
/// iterates are bit-identical. Returns the new value and |gs − old|·aP (= |residual| before
/// the update), or 0 for a node the projection holds at 0 that wants no pressure.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn node<const PROJ: bool>(old: f64, pe: f64, pw: f64, pn: f64, ps: f64, c: &Run<'_>, x: usize, omega: f64) -> (f64, f64) {
    let rhs = c.b[x] + c.ae[x] * pe + c.aw[x] * pw + c.an[x] * pn + c.as_[x] * ps;
    let gs = rhs * c.inv[x];
    let d = gs - old;
    let mut new = old + omega * d;
    let mut r = d.abs() * c.ap[x];
    if PROJ {
        new = if new > 0.0 { new } else { 0.0 };
        if old <= 0.0 && gs <= 0.0 {
            r = 0.0;
        }
    }
    (new, r)
}

/// Relaxes the run `t` from its east/west/north/south neighbour runs and writes each
/// node's |residual| to `r`. A plain loop over equal-length slices (no reduction inside,
/// no early exit), which the compiler vectorises.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn relax<const PROJ: bool>(t: &mut [f64], e: &[f64], w: &[f64], n: &[f64], s: &[f64], c: Run<'_>, omega: f64, r: &mut [f64]) {
    let len = t.len();
    let (e, w, n, s, r) = (&e[..len], &w[..len], &n[..len], &s[..len], &mut r[..len]);
    let c = Run {
        ae: &c.ae[..len],
        aw: &c.aw[..len],
        an: &c.an[..len],
        as_: &c.as_[..len],
        inv: &c.inv[..len],
        ap: &c.ap[..len],
        b: &c.b[..len],
    };
    for x in 0..len {
        let (v, rx) = node::<PROJ>(t[x], e[x], w[x], n[x], s[x], &c, x, omega);
        t[x] = v;
        r[x] = rx;
    }
}

/// max over `r`, ignoring NaN as f64::max does, in 32 independent lanes.
#[inline(always)]
fn max_of(r: &[f64]) -> f64 {
    let mut acc = [0.0f64; 32];
    let mut ch = r.chunks_exact(32);
    for c in &mut ch {
        for l in 0..32 {
            acc[l] = if c[l] > acc[l] { c[l] } else { acc[l] };
        }
    }
    for (l, &v) in ch.remainder().iter().enumerate() {
        acc[l] = if v > acc[l] { v } else { acc[l] };
    }
    acc.iter().fold(0.0, |a: f64, &v| if v > a { v } else { a })
}

/// One red-black sweep; returns the largest |residual|. `rbuf` (2 × the layout's length)
/// receives the residual of every slot (0 at ghosts and edges).
#[inline(always)]
fn sweep<const PROJ: bool>(x: &mut [Vec<f64>; 2], h: &[Half; 2], l: &Layout, omega: f64, rbuf: &mut [f64]) -> f64 {
    let (rs, na, m) = (l.rs, l.na, l.m);
    let split = na * rs;
    for color in 0..2 {
        for q in 0..2 {
            // Rows of parity array q in colour `color`: k ≡ color + q (mod 2).
            let par = (color + q) % 2;
            let rows = l.interior(par);
            if rows.is_empty() {
                continue;
            }
            let (x0, x1) = x.split_at_mut(1);
            let (xq, xo) = if q == 0 { (&mut x0[0], &x1[0]) } else { (&mut x1[0], &x0[0]) };
            // Slot range of the block's interior rows; trimmed by the one ghost at the end
            // (q = 0) or start (q = 1) whose east/west read would leave the array.
            let (lo, hi) = (rows.start * rs + q, rows.end * rs - 1 + q);
            let (a, b) = xq.split_at_mut(split);
            // (target, N, S): N/S of block A (k = 2r) are rows 2r ± 1 at B's positions r
            // and r − 1; those of block B (k = 2r + 1) are A's r + 1 and r.
            let (t, nn, ss): (&mut [f64], &[f64], &[f64]) = if par == 0 {
                (&mut a[lo..hi], &b[lo..hi], &b[lo - rs..hi - rs])
            } else {
                (&mut b[lo - split..hi - split], &a[lo - split + rs..hi - split + rs], &a[lo - split..hi - split])
            };
            // E/W: for q = 0 (j = 2i) the odd nodes i and i − 1 sit at slots +1 and 0 of
            // the other array; for q = 1 (j = 2i + 1) the even nodes i + 1 and i at 0 and −1.
            let (ee, ww) = if q == 0 { (&xo[lo + 1..hi + 1], &xo[lo..hi]) } else { (&xo[lo..hi], &xo[lo - 1..hi - 1]) };
            let rr = &mut rbuf[q * l.len() + lo..q * l.len() + hi];
            relax::<PROJ>(t, ee, ww, nn, ss, h[q].run(lo..hi), omega, rr);
            // Refresh the ghosts of the rows just updated.
            for p in rows {
                let row = &mut xq[p * rs..(p + 1) * rs];
                if q == 0 {
                    row[m] = row[0];
                } else {
                    row[0] = row[m];
                }
            }
        }
    }
    max_of(rbuf)
}

#[inline(always)]
fn iterate<const PROJ: bool>(x: &mut [Vec<f64>; 2], h: &[Half; 2], l: &Layout, omega: f64, inv_scale: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    let mut residual = f64::INFINITY;
    let mut rbuf = vec![0.0; 2 * l.len()];
    for it in 1..=params.max_iterations {
        residual = sweep::<PROJ>(x, h, l, omega, &mut rbuf) * inv_scale;
        if !residual.is_finite() {
            return Err(FilmError::NonFinite(format!("SOR residual {residual} at sweep {it}")));
        }
        if residual < params.tolerance {
            return Ok(SorInfo { iterations: it, residual, omega });
        }
    }
    Err(FilmError::NoConvergence { iterations: params.max_iterations, residual, tolerance: params.tolerance })
}

#[inline(always)]
fn iterate_any(proj: bool, x: &mut [Vec<f64>; 2], h: &[Half; 2], l: &Layout, omega: f64, inv_scale: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    if proj { iterate::<true>(x, h, l, omega, inv_scale, params) } else { iterate::<false>(x, h, l, omega, inv_scale, params) }
}

/// The same loop compiled for AVX2 / AVX-512F. No FMA contraction happens (Rust never
/// fuses a·b + c), so the arithmetic, hence every bit of the result, is the baseline's.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn iterate_avx2(proj: bool, x: &mut [Vec<f64>; 2], h: &[Half; 2], l: &Layout, omega: f64, inv_scale: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    iterate_any(proj, x, h, l, omega, inv_scale, params)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn iterate_avx512(proj: bool, x: &mut [Vec<f64>; 2], h: &[Half; 2], l: &Layout, omega: f64, inv_scale: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    iterate_any(proj, x, h, l, omega, inv_scale, params)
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
    let omega = params.omega.unwrap_or_else(|| auto_omega(s));
    if s.b_scale == 0.0 {
        p.iter_mut().for_each(|v| *v = 0.0);
        return Ok(SorInfo { iterations: 0, residual: 0.0, omega });
    }
    let l = Layout::new(nt, nz);
    let h = [Half::new(s, &l, 0), Half::new(s, &l, 1)];
    let mut x = [vec![0.0; l.len()], vec![0.0; l.len()]];
    for k in 0..nz {
        for i in 0..l.m {
            x[0][l.slot(0, k, i)] = p[k * nt + 2 * i];
            x[1][l.slot(1, k, i)] = p[k * nt + 2 * i + 1];
        }
        x[0][l.slot(0, k, l.m)] = x[0][l.slot(0, k, 0)];
        x[1][l.slot(1, k, 0) - 1] = x[1][l.slot(1, k, l.m - 1)];
    }
    let inv_scale = 1.0 / s.b_scale;
    let proj = s.cavitation == Cavitation::Reynolds;
    #[cfg(target_arch = "x86_64")]
    let info = match isa() {
        // SAFETY: the features were detected at run time.
        Isa::Avx512 => unsafe { iterate_avx512(proj, &mut x, &h, &l, omega, inv_scale, params) },
        Isa::Avx2 => unsafe { iterate_avx2(proj, &mut x, &h, &l, omega, inv_scale, params) },
        Isa::Base => iterate_any(proj, &mut x, &h, &l, omega, inv_scale, params),
    };
    #[cfg(not(target_arch = "x86_64"))]
    let info = iterate_any(proj, &mut x, &h, &l, omega, inv_scale, params);
    // The field is written back even on failure, as the reference does.
    for k in 0..nz {
        for i in 0..l.m {
            p[k * nt + 2 * i] = x[0][l.slot(0, k, i)];
            p[k * nt + 2 * i + 1] = x[1][l.slot(1, k, i)];
        }
    }
    info
}

/// The previous scalar implementation (natural layout, packed per-node coefficients),
/// kept as the oracle that [`sor_solve`] is checked against (identical iterates) and as the
/// bench baseline.
#[doc(hidden)]
pub fn sor_solve_reference(s: &Stencil, p: &mut [f64], params: &SolverParams) -> Result<SorInfo, FilmError> {
    let (nt, nz) = (s.nt, s.nz);
    debug_assert_eq!(p.len(), nt * nz);
    let omega = params.omega.unwrap_or_else(|| auto_omega(s));
    if s.b_scale == 0.0 {
        p.iter_mut().for_each(|v| *v = 0.0);
        return Ok(SorInfo { iterations: 0, residual: 0.0, omega });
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
        if residual < params.tolerance {
            return Ok(SorInfo { iterations: it, residual, omega });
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
            let mut res = integrate(pb.bearing, pb.grid, &s, &pb.state, &clipped);
            res.iterations = info.iterations;
            res.residual = info.residual;
            (Ok(res), Some(p))
        }
        // A failed solve leaves no warm start behind (it may hold garbage).
        Err(e) => (Err(e), None),
    }
}

/// CPU red-black SOR backend.
pub struct SorBackend {
    params: SolverParams,
    fields: Fields,
}

impl SorBackend {
    pub fn new(params: SolverParams) -> Self {
        SorBackend { params, fields: Fields::default() }
    }
}

impl FilmBackend for SorBackend {
    fn name(&self) -> String {
        "sor".into()
    }

    fn solve_batch(&mut self, batch: &[FilmProblem<'_>]) -> Vec<Result<FilmResult, FilmError>> {
        let warm: Vec<Option<Vec<f64>>> = batch.iter().map(|pb| self.fields.take(pb.slot)).collect();
        let params = self.params;
        let out: Vec<(Result<FilmResult, FilmError>, Option<Vec<f64>>)> =
            batch.par_iter().zip(warm.into_par_iter()).map(|(pb, w)| solve_one(pb, w, &params)).collect();
        let mut results = Vec::with_capacity(out.len());
        for (pb, (r, f)) in batch.iter().zip(out) {
            if let Some(f) = f {
                self.fields.put(pb.slot, f);
            }
            results.push(r);
        }
        results
    }

    fn pressure_field(&mut self, slot: usize) -> Option<Vec<f64>> {
        self.fields.get(slot).map(|f| f.iter().map(|v| v.max(0.0)).collect())
    }

    fn release(&mut self, slot: usize) {
        self.fields.take(slot);
    }
}
