//! Reference solver: sparse LU (faer) of the same discrete system SOR iterates on.
//!
//! The sparsity pattern depends only on (Nθ, Nz) — the periodic 5-point stencil; the
//! film-start cut and Swift–Stieber's held nodes only zero some values — so one symbolic
//! factorisation (fill-reducing ordering included) is computed per grid shape and reused
//! by every numeric factorisation.
//!
//! Swift–Stieber is solved as the LCP A p ≥ b, p ≥ 0, pᵀ(Ap − b) = 0 with a primal–dual
//! active-set iteration (Hintermüller, Ito & Kunisch 2002): hold the nodes with p < 0 at
//! zero, re-solve, release held nodes whose residual is positive; for an M-matrix this
//! terminates in a few iterations at the exact discrete solution.
//!
//! JFO (Elrod–Adams p–θ, `crate::reynolds`) is solved the same way, on the same pattern:
//! each node is either *full* (unknown p, θ = 1) or *ruptured* (unknown θ, p = 0); for a
//! given partition the node balances are one linear system (a ruptured node's column
//! holds its d and its downstream neighbour's −a_in, both inside the 5-point pattern).
//! Full nodes with p < 0 rupture, ruptured nodes with θ > 1 fill, and the system is
//! re-solved — the primal–dual active set (a semismooth Newton step on
//! min(p, 1 − θ) = 0) — until the partition repeats, which gives the exact discrete
//! solution the SOR iterates towards. The partition is warm-started from the slot's last θ.
//!
//! faer runs sequentially here (global parallelism set to `Seq`): batches are
//! parallelised across grids, and a sequential factorisation is deterministic.

use super::{ContentStep, Fields, FilmBackend, FilmProblem, JfoSlots, SolverParams};
use crate::backend::jfo_slot_state;
use crate::cavitation::Cavitation;
use crate::film::{FilmResult, integrate};
use crate::reynolds::{FilmContent, FilmError, Stencil};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;

/// Pattern and symbolic factorisation for one grid shape.
struct Pattern {
    nt: usize,
    nz: usize,
    symbolic: SymbolicSparseColMat<usize>,
    lu: SymbolicLu<usize>,
}

impl Pattern {
    fn new(nt: usize, nz: usize) -> Result<Pattern, FilmError> {
        let ni = nz - 2;
        let n = nt * ni;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(5 * n);
        col_ptr.push(0usize);
        for kk in 0..ni {
            for j in 0..nt {
                let mut rows = vec![kk * nt + j, kk * nt + (j + 1) % nt, kk * nt + (j + nt - 1) % nt];
                if kk > 0 {
                    rows.push((kk - 1) * nt + j);
                }
                if kk + 1 < ni {
                    rows.push((kk + 1) * nt + j);
                }
                rows.sort_unstable();
                row_idx.extend_from_slice(&rows);
                col_ptr.push(row_idx.len());
            }
        }
        let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let lu = SymbolicLu::try_new(symbolic.as_ref()).map_err(|e| FilmError::Factorization(format!("{e:?}")))?;
        Ok(Pattern { nt, nz, symbolic, lu })
    }

    /// Values of Aᵀ (stored column-wise = rows of A) and b, with `held` rows replaced by
    /// the identity (p = 0).
    fn values(&self, s: &Stencil, held: &[bool]) -> (Vec<f64>, Vec<f64>) {
        let (nt, nz) = (self.nt, self.nz);
        let ni = nz - 2;
        let row_idx = self.symbolic.row_idx();
        let col_ptr = self.symbolic.col_ptr();
        let mut vals = vec![0.0; row_idx.len()];
        let mut b = vec![0.0; nt * ni];
        for kk in 0..ni {
            let k = kk + 1;
            for j in 0..nt {
                let u = kk * nt + j;
                let (_, _, _, _, a_p, bb) = s.coeffs(j, k);
                for q in col_ptr[u]..col_ptr[u + 1] {
                    let col = row_idx[q];
                    vals[q] = if held[u] {
                        if col == u { 1.0 } else { 0.0 }
                    } else if col == u {
                        a_p
                    } else {
                        -self.neighbour(s, j, kk, col)
                    };
                }
                b[u] = if held[u] { 0.0 } else { bb };
            }
        }
        (vals, b)
    }

    /// Values of Aᵀ and b of the JFO system for a partition: `rup[u]` — node u is ruptured
    /// (unknown θ, p = 0), else full (unknown p, θ = 1). Row u of A is node u's balance
    /// `aP p + d θ − Σ a_nb p_nb − a_in θ_up = aO Pᵢ` with the known values moved right.
    fn values_jfo(&self, s: &Stencil, rup: &[bool]) -> (Vec<f64>, Vec<f64>) {
        let (nt, nz) = (self.nt, self.nz);
        let ni = nz - 2;
        let row_idx = self.symbolic.row_idx();
        let col_ptr = self.symbolic.col_ptr();
        let mut vals = vec![0.0; row_idx.len()];
        let mut b = vec![0.0; nt * ni];
        for kk in 0..ni {
            let k = kk + 1;
            for j in 0..nt {
                let u = kk * nt + j;
                let (_, _, _, _, a_p, _) = s.coeffs(j, k);
                let (a_o, oid) = s.orifice_term(j, k);
                let (d, a_in, up) = s.jfo_transport(j, k);
                // Upwind neighbour in unknown numbering (grid index − the edge row).
                let up = up.map(|g| g - nt);
                let mut rhs = a_o * oid.map_or(0.0, |i| s.p_orifice[i]) + s.jfo_old(j, k) + s.supply_term(j, k);
                // θ_up: a known 1 (supply line or a full upwind node) or the unknown.
                match up {
                    Some(q) if rup[q] => {}
                    _ => rhs += a_in,
                }
                if !rup[u] {
                    rhs -= d;
                }
                for q in col_ptr[u]..col_ptr[u + 1] {
                    let col = row_idx[q];
                    let mut v = 0.0;
                    if col == u {
                        v += if rup[u] { d } else { a_p };
                    }
                    // Pressure neighbours are unknowns only where full.
                    if !rup[col] {
                        if col != u {
                            v -= self.neighbour(s, j, kk, col);
                        }
                    } else if Some(col) == up {
                        v -= a_in;
                    }
                    vals[q] = v;
                }
                b[u] = rhs;
            }
        }
        (vals, b)
    }

    /// The film coefficient node (j, kk) (interior row kk, unknown numbering) couples it to
    /// unknown `col` with: a_E, a_W (times their open flags), a_N, a_S, or 0 for any other
    /// column of its row. The same for the Reynolds and the JFO systems.
    fn neighbour(&self, s: &Stencil, j: usize, kk: usize, col: usize) -> f64 {
        let (nt, ni) = (self.nt, self.nz - 2);
        let u = kk * nt + j;
        let (a_e, a_w, a_n, a_s, _, _) = s.coeffs(j, kk + 1);
        let mut v = 0.0;
        if col == kk * nt + (j + 1) % nt {
            v += a_e * s.east_open[j];
        }
        if col == kk * nt + (j + nt - 1) % nt {
            v += a_w * s.west_open[j];
        }
        if kk > 0 && col == u - nt {
            v += a_s;
        }
        if kk + 1 < ni && col == u + nt {
            v += a_n;
        }
        v
    }

    /// Solves the JFO system of a partition; returns the unknowns (p or θ per node).
    fn solve_jfo(&self, s: &Stencil, rup: &[bool]) -> Result<Vec<f64>, FilmError> {
        let (vals, b) = self.values_jfo(s, rup);
        self.factor_solve(&vals, b)
    }

    fn solve(&self, s: &Stencil, held: &[bool]) -> Result<Vec<f64>, FilmError> {
        let (vals, b) = self.values(s, held);
        self.factor_solve(&vals, b)
    }

    /// Factors Aᵀ with the kept symbolic LU and solves A x = b in place of `b`.
    fn factor_solve(&self, vals: &[f64], mut b: Vec<f64>) -> Result<Vec<f64>, FilmError> {
        let mat = SparseColMatRef::new(self.symbolic.as_ref(), vals);
        let lu = Lu::try_new_with_symbolic(self.lu.clone(), mat).map_err(|e| FilmError::Factorization(format!("{e:?}")))?;
        let n = b.len();
        // The stored matrix is Aᵀ (columns = rows of A): solve (Aᵀ)ᵀ x = b.
        lu.solve_transpose_in_place(faer::MatMut::from_column_major_slice_mut(&mut b, n, 1));
        Ok(b)
    }
}

/// Direct solve of one stencil into a full-grid field (edges 0). Returns the number of
/// active-set iterations (1 for Gumbel).
fn lu_solve(pat: &Pattern, s: &Stencil, params: &SolverParams) -> Result<(Vec<f64>, usize), FilmError> {
    let (nt, nz) = (s.nt, s.nz);
    let ni = nz - 2;
    let mut held = vec![false; nt * ni];
    let mut full = vec![0.0; nt * nz];
    let max_sets = 200;
    for it in 1..=max_sets {
        let x = pat.solve(s, &held)?;
        full[nt..nt * (nz - 1)].copy_from_slice(&x);
        if s.cavitation == Cavitation::Gumbel {
            return Ok((full, it));
        }
        let mut changed = false;
        for u in 0..nt * ni {
            let (j, k) = (u % nt, u / nt + 1);
            if held[u] {
                // Release if the node wants positive pressure (residual > 0).
                if s.residual(&full, j, k) > 1e-12 * s.b_scale {
                    held[u] = false;
                    changed = true;
                }
            } else if x[u] < 0.0 {
                held[u] = true;
                changed = true;
            }
        }
        if !changed {
            return Ok((full, it));
        }
    }
    Err(FilmError::NoConvergence { iterations: max_sets, residual: s.relative_residual(&full), tolerance: params.tolerance })
}

/// Relative slack of the JFO partition test: a full node ruptures when p < −slack·p_ref,
/// a ruptured one fills when θ > 1 + slack. Without it a node at p ≈ 0, θ ≈ 1 (the
/// rupture or re-formation line itself) could flip on round-off forever; with it the
/// result is the exact solution to ~1e-12 relative.
const JFO_SLACK: f64 = 1e-12;

/// The JFO active set: full-grid p and θ (edges p = 0, θ = 1) and the number of linear
/// solves. `warm_theta`: the slot's last θ (ruptured where < 1), else all full.
fn lu_solve_jfo(pat: &Pattern, s: &Stencil, params: &SolverParams, warm_theta: Option<&[f64]>) -> Result<(Vec<f64>, Vec<f64>, usize), FilmError> {
    let (nt, nz) = (s.nt, s.nz);
    let ni = nz - 2;
    let n = nt * ni;
    let mut rup: Vec<bool> = match warm_theta {
        Some(t) if t.len() == nt * nz => (0..n).map(|u| t[u + nt] < 1.0).collect(),
        _ => vec![false; n],
    };
    let mut p = vec![0.0; nt * nz];
    let mut th = vec![1.0; nt * nz];
    let max_sets = 200;
    for it in 1..=max_sets {
        let x = pat.solve_jfo(s, &rup)?;
        // Pressure scale of the rupture test: the largest pressure of the full nodes.
        let p_ref = (0..n).filter(|&u| !rup[u]).map(|u| x[u].abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        let mut changed = false;
        for u in 0..n {
            let g = u + nt;
            if rup[u] {
                p[g] = 0.0;
                th[g] = x[u];
                if x[u] > 1.0 + JFO_SLACK {
                    rup[u] = false;
                    changed = true;
                }
            } else {
                p[g] = x[u];
                th[g] = 1.0;
                if x[u] < -JFO_SLACK * p_ref {
                    rup[u] = true;
                    changed = true;
                }
            }
        }
        if !changed {
            // Within the slack: project (p ≥ 0, θ ≤ 1), a change of ≤ 1e-12 relative.
            for g in nt..nt * (nz - 1) {
                p[g] = p[g].max(0.0);
                th[g] = th[g].min(1.0);
            }
            return Ok((p, th, it));
        }
    }
    Err(FilmError::NoConvergence { iterations: max_sets, residual: s.jfo_relative_residual(&p, &th), tolerance: params.tolerance })
}

/// CPU sparse-LU backend (the reference).
pub struct LuBackend {
    params: SolverParams,
    patterns: HashMap<(usize, usize), Arc<Pattern>>,
    fields: Fields,
    /// JFO θ (the warm start of the partition), content and time step per slot.
    jfo_slots: JfoSlots,
}

impl LuBackend {
    /// A backend with no stored fields or factorisation patterns; `params.tolerance` drives
    /// the Swift–Stieber active set. Sets faer's global parallelism to sequential (grids
    /// run in parallel over rayon instead).
    pub fn new(params: SolverParams) -> Self {
        faer::set_global_parallelism(faer::Par::Seq);
        LuBackend { params, patterns: HashMap::new(), fields: Fields::default(), jfo_slots: JfoSlots::default() }
    }

    fn pattern(&mut self, nt: usize, nz: usize) -> Result<Arc<Pattern>, FilmError> {
        if let Some(p) = self.patterns.get(&(nt, nz)) {
            return Ok(p.clone());
        }
        let p = Arc::new(Pattern::new(nt, nz)?);
        self.patterns.insert((nt, nz), p.clone());
        Ok(p)
    }
}

impl FilmBackend for LuBackend {
    fn name(&self) -> String {
        "lu".into()
    }

    fn solve_batch(&mut self, batch: &[FilmProblem<'_>]) -> Vec<Result<FilmResult, FilmError>> {
        let pats: Vec<Result<Arc<Pattern>, FilmError>> = batch.iter().map(|pb| self.pattern(pb.grid.n_theta(), pb.grid.n_z())).collect();
        let params = self.params;
        type Warm = (Option<Vec<f64>>, Option<ContentStep>);
        let warm: Vec<Warm> = batch.iter().map(|pb| (self.jfo_slots.contents.get(pb.slot).cloned(), self.jfo_slots.steps.get(pb.slot).cloned())).collect();
        type Out = Result<(FilmResult, Vec<f64>, Option<(Vec<f64>, FilmContent)>), FilmError>;
        let out: Vec<Out> = batch
            .par_iter()
            .zip(pats.par_iter())
            .zip(warm.par_iter())
            .map(|((pb, pat), (warm, step))| {
                let pat = pat.as_ref().map_err(Clone::clone)?;
                let mut s = Stencil::assemble(pb.bearing, pb.grid, pb.options, &pb.state, pb.p_inj_pa)?;
                if s.cavitation == Cavitation::Jfo {
                    if let Some(step) = step {
                        step.apply(&mut s);
                    }
                    s.jfo_check(&pb.grid.theta)?;
                    let (p, th, iters) = lu_solve_jfo(pat, &s, &params, warm.as_deref())?;
                    let residual = s.jfo_relative_residual(&p, &th);
                    if !residual.is_finite() {
                        return Err(FilmError::NonFinite(format!("LU residual {residual}")));
                    }
                    let mut r = integrate(pb.bearing, pb.grid, &s, &pb.state, &p, &p, Some(&th));
                    r.iterations = iters;
                    r.residual = residual;
                    let m = s.jfo_content(&th);
                    return Ok((r, p, Some((th, m))));
                }
                let (mut p, iters) = lu_solve(pat, &s, &params)?;
                let residual = s.relative_residual(&p);
                if !residual.is_finite() {
                    return Err(FilmError::NonFinite(format!("LU residual {residual}")));
                }
                let raw = p.clone();
                s.cavitation.finish(&mut p);
                let mut r = integrate(pb.bearing, pb.grid, &s, &pb.state, &p, &raw, None);
                r.iterations = iters;
                r.residual = residual;
                Ok((r, p, None))
            })
            .collect();
        batch
            .iter()
            .zip(out)
            .map(|(pb, r)| {
                r.map(|(res, p, th)| {
                    self.fields.put(pb.slot, p);
                    self.jfo_slots.store(pb.slot, th);
                    res
                })
            })
            .collect()
    }

    fn pressure_field(&mut self, slot: usize) -> Option<Vec<f64>> {
        self.fields.get(slot).cloned()
    }

    jfo_slot_state!(jfo_slots);

    fn release(&mut self, slot: usize) {
        self.fields.take(slot);
        self.jfo_slots.clear(slot);
    }
}
