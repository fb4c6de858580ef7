//! JFO (Elrod–Adams p–θ) red-black SOR: the colour-split, vectorised solve
//! ([`jfo_sor_solve`]) on the Gumbel SOR's [`Layout`], the scalar loop it replaced
//! ([`jfo_sor_solve_reference`], the oracle of `tests/sor_perf.rs`), and one JFO film solve
//! of the backend. The local complementarity update and its residual are
//! `crate::reynolds::Stencil::jfo_node`'s.

use super::{AVec, Isa, LANES, Layout, OFF, SorInfo, auto_omega, isa, load, refresh_ghosts, store, target_and_ns};
use crate::backend::{ContentStep, FilmProblem, SolverParams};
use crate::film::{FilmResult, integrate};
use crate::reynolds::{FilmContent, FilmError, SUPPLY_CONTENT, Stencil};

/// JFO (Elrod–Adams p–θ) red-black SOR in place on full-grid fields `p` and `theta`
/// (edges untouched): each node takes its local complementarity solution (see
/// `crate::reynolds`) — pressure over-relaxed by ω and projected onto p ≥ 0 where the node
/// is full, θ = ρ/d (not relaxed: θ is transported, and over-relaxing a transport
/// equation oscillates) where it ruptures. The upwind θ and the four pressure neighbours
/// all have the other colour, so each colour is one parallelisable half-sweep, as for
/// Gumbel and Swift–Stieber. Every fixed point is the discrete p–θ solution the LU
/// reference finds; the stopping test is the JFO residual of the node before its update.
/// Runs on the colour-split [`Layout`] (see module docs): the same bits as
/// [`jfo_sor_solve_reference`], 5–10× faster.
pub fn jfo_sor_solve(s: &Stencil, p: &mut [f64], theta: &mut [f64], params: &SolverParams) -> Result<SorInfo, FilmError> {
    let omega = match jfo_start(s, p, theta, params) {
        Ok(omega) => omega,
        Err(done) => return Ok(done),
    };
    #[cfg(target_arch = "x86_64")]
    match isa() {
        // SAFETY: the features were detected at run time.
        Isa::Avx512 => unsafe { jfo_solve_avx512(s, p, theta, omega, params) },
        Isa::Avx2 => unsafe { jfo_solve_avx2(s, p, theta, omega, params) },
        Isa::Base => jfo_solve_split(s, p, theta, omega, params),
    }
    #[cfg(not(target_arch = "x86_64"))]
    jfo_solve_split(s, p, theta, omega, params)
}

/// Per-node data of one parity array of a JFO solve, in the colour-split [`Layout`]. The
/// pressure couplings are rebuilt from per-row and per-column factors as in [`Half`]
/// (aE·open = wz_k·(ae_j·open_j): open is 0 or 1, so the same bits as `Stencil::coeffs`'
/// (wz_k·ae_j)·open_j); what is not separable, or not cheaply so, is stored per node. Every
/// value is the one `Stencil::jfo_node` computes, so the iterates are the reference's.
#[derive(Debug, Clone)]
struct JfoHalf {
    /// aP and the transport coefficients d, a_in. Ghost and pad slots hold zeros: their
    /// update selects p = 0, θ = 1 (the NaN of 0/0 is computed, never stored) and their
    /// residual is 0 (a ghost holds a copy of a node, which a non-zero aP or d would count).
    ap: AVec<f64>,
    d: AVec<f64>,
    a_in: AVec<f64>,
    /// The known right-hand-side terms, added in `jfo_node`'s order: aO·Pᵢ first, then the
    /// old content and the supply line's pressure flux last.
    c0: AVec<f64>,
    old: AVec<f64>,
    sup: AVec<f64>,
    /// Per slot of a row (rs long, 0 at ghost and pads): ae·open, aw·open, wθ·H³, and 1 where
    /// the upwind neighbour is the supply line (θ_up = 1) rather than a node.
    ae: Vec<f64>,
    aw: Vec<f64>,
    t: Vec<f64>,
    supply_up: Vec<f64>,
}

impl JfoHalf {
    #[inline(always)]
    fn new(s: &Stencil, l: &Layout, q: usize) -> JfoHalf {
        let (n, rs, m) = (l.len(), l.rs, l.m);
        let mut h = JfoHalf {
            ap: AVec::zeros(n),
            d: AVec::zeros(n),
            a_in: AVec::zeros(n),
            c0: AVec::zeros(n),
            old: AVec::zeros(n),
            sup: AVec::zeros(n),
            ae: vec![0.0; rs],
            aw: vec![0.0; rs],
            t: vec![0.0; rs],
            supply_up: vec![0.0; rs],
        };
        for i in 0..m {
            let j = 2 * i + q;
            h.ae[i + q] = s.ae[j] * s.east_open[j];
            h.aw[i + q] = s.aw[j] * s.west_open[j];
            h.t[i + q] = s.wth[j] * s.h3[j];
        }
        for k in 1..s.nz - 1 {
            for i in 0..m {
                let j = 2 * i + q;
                let x = l.slot(q, k, i);
                let (_, _, _, _, a_p, _) = s.coeffs(j, k);
                let (a_o, oid) = s.orifice_term(j, k);
                let (d, a_in, up) = s.jfo_transport(j, k);
                h.ap[x] = a_p;
                h.d[x] = d;
                h.a_in[x] = a_in;
                h.c0[x] = a_o * oid.map_or(0.0, |o| s.p_orifice[o]);
                h.old[x] = s.jfo_old(j, k);
                h.sup[x] = s.supply_term(j, k);
                // The same for every row (open flags are per column).
                h.supply_up[i + q] = if up.is_none() { 1.0 } else { 0.0 };
            }
        }
        h
    }
}

/// Relaxes whole JFO rows (`p`/`th` the target, a multiple of rs slots, starting at slot
/// `lo`) from the pressure neighbour runs e, w, n, s and the upwind content run `up`, and
/// folds |residual| (before the update) into `acc`. Per node the operations of
/// [`jfo_sor_solve_reference`], in its order; both branches of the local complementarity
/// solution are computed and one is selected, so the chunk loop is vector code.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn jfo_relax_rows<const KNOWN: bool>(
    p: &mut [f64],
    th: &mut [f64],
    e: &[f64],
    w: &[f64],
    n: &[f64],
    s: &[f64],
    up: &[f64],
    h: &JfoHalf,
    lo: usize,
    rows: &[[f64; 3]],
    omega: f64,
    acc: &mut [f64; LANES],
) {
    let rs = h.ae.len();
    let len = rows.len() * rs;
    let (p, th, e, w, n, s, up) = (&mut p[..len], &mut th[..len], &e[..len], &w[..len], &n[..len], &s[..len], &up[..len]);
    let (ap, dd, ain, c0, old, sup) = (&h.ap[lo..lo + len], &h.d[lo..lo + len], &h.a_in[lo..lo + len], &h.c0[lo..lo + len], &h.old[lo..lo + len], &h.sup[lo..lo + len]);
    let (ce, cw, ct, cu) = (&h.ae[..rs], &h.aw[..rs], &h.t[..rs], &h.supply_up[..rs]);
    for (r, &[wz, an, as_]) in rows.iter().enumerate() {
        for c in 0..rs / LANES {
            let cr = c * LANES..(c + 1) * LANES;
            let x = r * rs + c * LANES..r * rs + (c + 1) * LANES;
            let pp: &mut [f64; LANES] = (&mut p[x.clone()]).try_into().unwrap();
            let tt: &mut [f64; LANES] = (&mut th[x.clone()]).try_into().unwrap();
            let arr = |v: &[f64]| -> [f64; LANES] { v[x.clone()].try_into().unwrap() };
            let col = |v: &[f64]| -> [f64; LANES] { v[cr.clone()].try_into().unwrap() };
            let (ee, ww, nn, ss, uu) = (arr(e), arr(w), arr(n), arr(s), arr(up));
            let (aa, d, ai, k0, ko, ks) = (arr(ap), arr(dd), arr(ain), arr(c0), arr(old), arr(sup));
            let (ce, cw, ct, cu) = (col(ce), col(cw), col(ct), col(cu));
            for l in 0..LANES {
                let th_up = if cu[l] != 0.0 { SUPPLY_CONTENT } else { uu[l] };
                let mut rho = k0[l] + (wz * ce[l]) * ee[l] + (wz * cw[l]) * ww[l] + (ct[l] * an) * nn[l] + (ct[l] * as_) * ss[l] + ai[l] * th_up;
                if KNOWN {
                    rho = rho + ko[l] + ks[l];
                }
                let (p_old, th_old) = (pp[l], tt[l]);
                let res = (rho - aa[l] * p_old - d[l] * th_old).abs();
                let pn = p_old + omega * ((rho - d[l]) / aa[l] - p_old);
                let full = rho >= d[l];
                pp[l] = if full && pn > 0.0 { pn } else { 0.0 };
                tt[l] = if full { 1.0 } else { rho / d[l] };
                // max ignoring NaN, as f64::max in the reference.
                acc[l] = if res > acc[l] { res } else { acc[l] };
            }
        }
    }
}

/// One JFO red-black sweep over the colour-split p and θ; returns the largest |residual|.
/// `east_up`: the flow runs towards −Θ (C < 0), so the upwind content is the east one.
#[inline(always)]
fn jfo_sweep<const KNOWN: bool>(x: &mut [AVec<f64>; 2], th: &mut [AVec<f64>; 2], h: &[JfoHalf; 2], l: &Layout, rows: &[[f64; 3]], omega: f64, east_up: bool) -> f64 {
    let (rs, m) = (l.rs, l.m);
    let d = l.na * rs;
    let mut acc = [0.0f64; LANES];
    for color in 0..2 {
        for (q, hq) in h.iter().enumerate() {
            let par = (color + q) % 2;
            let pr = l.interior(par);
            if pr.is_empty() {
                continue;
            }
            let (x0, x1) = x.split_at_mut(1);
            let (xq, xo) = if q == 0 { (&mut x0[0], &x1[0]) } else { (&mut x1[0], &x0[0]) };
            let (t0, t1) = th.split_at_mut(1);
            let (tq, to) = if q == 0 { (&mut t0[0], &t1[0]) } else { (&mut t1[0], &t0[0]) };
            let (lo, hi) = (OFF + pr.start * rs, OFF + pr.end * rs);
            let (t, nn, ss) = target_and_ns(xq, par, lo, hi, rs, d);
            // E/W runs of the other array (p and θ alike), as in `sweep`.
            let (e0, w0) = if q == 0 { (lo + 1, lo) } else { (lo, lo - 1) };
            let (ee, ww) = (&xo[e0..e0 + hi - lo], &xo[w0..w0 + hi - lo]);
            let u0 = if east_up { e0 } else { w0 };
            jfo_relax_rows::<KNOWN>(t, &mut tq[lo..hi], ee, ww, nn, ss, &to[u0..u0 + hi - lo], hq, lo, &rows[pr.clone()], omega, &mut acc);
            refresh_ghosts(xq, pr.clone(), q, rs, m);
            refresh_ghosts(tq, pr, q, rs, m);
        }
    }
    acc.iter().fold(0.0, |a: f64, &v| if v > a { v } else { a })
}

/// Everything after ω of a JFO solve: build the split arrays, iterate, write p and θ back.
/// Generic, so the build and the sweeps get the caller's instruction set.
#[inline(always)]
fn jfo_solve_split(s: &Stencil, p: &mut [f64], theta: &mut [f64], omega: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    let l = Layout::new(s.nt, s.nz);
    let h = [JfoHalf::new(s, &l, 0), JfoHalf::new(s, &l, 1)];
    let mut x = [AVec::zeros(l.len()), AVec::zeros(l.len())];
    let mut th = [AVec::zeros(l.len()), AVec::zeros(l.len())];
    load(p, &l, &mut x);
    load(theta, &l, &mut th);
    // Without a time step or a pressurised supply line both known terms are +0 everywhere,
    // and adding +0 changes no sum that is not −0 (a sum is −0 only if all its terms are, and
    // ρ's first term aO·Pᵢ is +0 off the orifices): skip them.
    let known = h.iter().any(|h| h.old.iter().chain(h.sup.iter()).any(|&v| v != 0.0));
    let info = if known { jfo_iterate::<true>(&mut x, &mut th, &h, &l, s, omega, params) } else { jfo_iterate::<false>(&mut x, &mut th, &h, &l, s, omega, params) };
    // The fields are written back even on failure, as the reference does.
    store(&x, &l, p);
    store(&th, &l, theta);
    info
}

/// The sweeps of a JFO solve and the reference's stopping rule.
#[inline(always)]
fn jfo_iterate<const KNOWN: bool>(x: &mut [AVec<f64>; 2], th: &mut [AVec<f64>; 2], h: &[JfoHalf; 2], l: &Layout, s: &Stencil, omega: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    let rows: Vec<[f64; 3]> = (0..l.nz).map(|p| l.row_of(p)).map(|k| [s.wz[k], s.an[k], s.as_[k]]).collect();
    let inv_scale = 1.0 / s.b_scale;
    let east_up = s.couette < 0.0;
    let mut residual = f64::INFINITY;
    for it in 1..=params.max_iterations {
        residual = jfo_sweep::<KNOWN>(x, th, h, l, &rows, omega, east_up) * inv_scale;
        if !residual.is_finite() {
            return Err(FilmError::NonFinite(format!("JFO SOR residual {residual} at sweep {it}")));
        }
        if residual < params.tolerance.max(s.residual_floor) {
            return Ok(SorInfo { iterations: it, residual, omega });
        }
    }
    Err(FilmError::NoConvergence { iterations: params.max_iterations, residual, tolerance: params.tolerance })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn jfo_solve_avx2(s: &Stencil, p: &mut [f64], theta: &mut [f64], omega: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    jfo_solve_split(s, p, theta, omega, params)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn jfo_solve_avx512(s: &Stencil, p: &mut [f64], theta: &mut [f64], omega: f64, params: &SolverParams) -> Result<SorInfo, FilmError> {
    jfo_solve_split(s, p, theta, omega, params)
}

/// What both JFO SORs start with: the grid checks and ω; `Err`: a film with no right-hand
/// side, solved by p = 0.
fn jfo_start(s: &Stencil, p: &mut [f64], theta: &[f64], params: &SolverParams) -> Result<f64, SorInfo> {
    let (nt, nz) = (s.nt, s.nz);
    assert!(nt % 2 == 0 && nt >= 4 && nz >= 3, "red-black SOR needs an even Nθ ≥ 4 and Nz ≥ 3");
    debug_assert_eq!(p.len(), nt * nz);
    debug_assert_eq!(theta.len(), nt * nz);
    let omega = params.omega.unwrap_or_else(|| auto_omega(s));
    if s.b_scale == 0.0 {
        p.iter_mut().for_each(|v| *v = 0.0);
        return Err(SorInfo { iterations: 0, residual: 0.0, omega });
    }
    Ok(omega)
}

/// The previous scalar JFO loop (natural order, every coefficient recomputed by
/// `Stencil::jfo_node` at every sweep), kept as the oracle that [`jfo_sor_solve`] is checked
/// against (identical iterates) and as the bench baseline.
#[doc(hidden)]
pub fn jfo_sor_solve_reference(s: &Stencil, p: &mut [f64], theta: &mut [f64], params: &SolverParams) -> Result<SorInfo, FilmError> {
    let (nt, nz) = (s.nt, s.nz);
    let omega = match jfo_start(s, p, theta, params) {
        Ok(omega) => omega,
        Err(done) => return Ok(done),
    };
    let inv_scale = 1.0 / s.b_scale;
    let mut residual = f64::INFINITY;
    for it in 1..=params.max_iterations {
        let mut rmax: f64 = 0.0;
        for color in 0..2 {
            for k in 1..nz - 1 {
                let mut j = (color + k) % 2;
                while j < nt {
                    let i = k * nt + j;
                    let (rho, a_p, d) = s.jfo_node(p, theta, j, k);
                    let (p_old, th_old) = (p[i], theta[i]);
                    rmax = rmax.max((rho - a_p * p_old - d * th_old).abs());
                    if rho >= d {
                        let pn = p_old + omega * ((rho - d) / a_p - p_old);
                        p[i] = if pn > 0.0 { pn } else { 0.0 };
                        theta[i] = 1.0;
                    } else {
                        p[i] = 0.0;
                        theta[i] = rho / d;
                    }
                    j += 2;
                }
            }
        }
        residual = rmax * inv_scale;
        if !residual.is_finite() {
            return Err(FilmError::NonFinite(format!("JFO SOR residual {residual} at sweep {it}")));
        }
        if residual < params.tolerance.max(s.residual_floor) {
            return Ok(SorInfo { iterations: it, residual, omega });
        }
    }
    Err(FilmError::NoConvergence { iterations: params.max_iterations, residual, tolerance: params.tolerance })
}

/// One JFO SOR film solve from a warm start (p and θ of the slot, else p = 0, θ = 1),
/// time-stepped when `step` = (Δt, θₙ) is given.
pub(super) fn solve_one_jfo(
    pb: &FilmProblem<'_>,
    warm: Option<Vec<f64>>,
    warm_theta: Option<Vec<f64>>,
    step: Option<ContentStep>,
    params: &SolverParams,
) -> (Result<FilmResult, FilmError>, Option<(Vec<f64>, Vec<f64>)>, Option<FilmContent>) {
    let s = match Stencil::assemble(pb.bearing, pb.grid, pb.options, &pb.state, pb.p_inj_pa).and_then(|mut s| {
        if let Some(step) = step {
            step.apply(&mut s);
        }
        s.jfo_check(&pb.grid.theta).map(|_| s)
    }) {
        Ok(s) => s,
        Err(e) => return (Err(e), warm.zip(warm_theta), None),
    };
    let n = pb.grid.len();
    let ok = |w: &Option<Vec<f64>>| w.as_ref().is_some_and(|w| w.len() == n && w.iter().all(|v| v.is_finite()));
    let (mut p, mut th) = if ok(&warm) && ok(&warm_theta) { (warm.unwrap(), warm_theta.unwrap()) } else { (vec![0.0; n], vec![1.0; n]) };
    match jfo_sor_solve(&s, &mut p, &mut th, params) {
        Ok(info) => {
            let mut res = integrate(pb.bearing, pb.grid, &s, &pb.state, &p, &p, Some(&th));
            res.iterations = info.iterations;
            res.residual = info.residual;
            let m = s.jfo_content(&th);
            (Ok(res), Some((p, th)), Some(m))
        }
        Err(e) => (Err(e), None, None),
    }
}
