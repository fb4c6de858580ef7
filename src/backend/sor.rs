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

/// Solves `s` in place on the full-grid field `p` (edges are kept at 0).
pub fn sor_solve(s: &Stencil, p: &mut [f64], params: &SolverParams) -> Result<SorInfo, FilmError> {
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
