//! Adaptive TR-BDF2 integrator for the stiff injector ODEs `y' = f(t, y)`.
//!
//! One substep of size `h` from `(t, y)` (Bank et al. 1985; Hosea & Shampine 1996), with
//! `γ = 2 − √2`, `d = γ/2`, `w = √2/4`:
//! 1. trapezoidal stage to `t + γh`: `z_γ − d·h·f(t + γh, z_γ) = y + d·h·f(t, y)`;
//! 2. BDF2 stage to `t + h`: `y₁ − d·h·f(t + h, y₁) = y + w·h·(f(t, y) + f(t + γh, z_γ))`.
//!
//! Both stages share the iteration matrix `I − d·h·J` (finite-difference Jacobian `J`
//! at the substep start, one LU per attempt) and are solved by simplified Newton. The
//! embedded error estimate `h·((1 − 4w)/3·f₀ + 1/3·f_γ − 2d/3·f₁)` is filtered through
//! `(I − d·h·J)⁻¹` so stiff, well-damped components do not force tiny steps; it is
//! measured in the weighted RMS norm with weights `atol_i + rtol·max(|y₀ᵢ|, |y₁ᵢ|)`.
//! Accepted substeps grow `h` by `0.9·err^(−1/3)` (clamped to [0.2, 4]); rejected ones
//! shrink it (Newton failure: ×0.25). The scheme is L-stable and second order.

use nalgebra::{DMatrix, DVector};

use super::InjectorError;

const GAMMA: f64 = 2.0 - std::f64::consts::SQRT_2; // TR stage fraction
const D: f64 = GAMMA / 2.0; // implicit coefficient of both stages
const W: f64 = std::f64::consts::SQRT_2 / 4.0;

/// Adaptive TR-BDF2 state carried between outer steps (last good substep size).
#[derive(Debug, Clone)]
pub(super) struct Stepper {
    /// Substep size to try first in the next [`advance`](Self::advance) [s].
    pub(super) h_s: f64,
    rtol: f64,
    atol: DVector<f64>,
}

/// Substep counts of one [`Stepper::advance`] call.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct StepStats {
    pub(super) accepted: u32,
    pub(super) rejected: u32,
}

impl Stepper {
    /// Stepper with relative tolerance `rtol`, per-state absolute tolerances `atol`
    /// (units of each state) and first substep `h0_s` [s].
    pub(super) fn new(rtol: f64, atol: Vec<f64>, h0_s: f64) -> Self {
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
    pub(super) fn advance(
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
            // A loop used as a labelled block: each stage's `break None` leaves early.
            #[allow(clippy::never_loop)]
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
