//! The implicit step of the coupled cycle, solved by Newton on q_{n+1}
//! ([`super::Scheme::Newton`]): Newmark's trapezoidal rule or variable-step BDF2
//! ([`super::Integrator`]), the 2×2 Jacobian of the step's residual by finite differences
//! or kept and Broyden-updated ([`super::Jacobian`]), a damped update, step splitting on a
//! failed corrector ([`super::CycleSettings::step_splits`]), and the noise-aware difference
//! step and tolerance a film with measured force noise needs
//! ([`super::CycleSettings::force_noise_rel`]), shared with case III (`crate::flexible`).

use super::{CycleError, CycleSettings, Integrator, Jacobian, Steps};
use crate::film::FilmResult;
use crate::reynolds::FilmError;

/// Newton's tolerance is at least this many times the film's position noise (see
/// [`CycleSettings::force_noise_rel`]).
pub const NOISE_TOL_FACTOR: f64 = 4.0;

/// `jacobian = "broyden"` ends a step at this share of `corrector_tol`. A fresh Jacobian's
/// last update leaves a quadratically small error; a kept one converges linearly, so the
/// end point can still be off by half its last update, and the Newmark velocity
/// 2(x − xₙ)/Δt − vₙ turns that into a squeeze-velocity error the non-dissipative
/// trapezoidal rule keeps ringing in the stiff film mode. At the full tolerance the
/// compressor's highest p_max (30×9, 720 fixed steps) came out +1.4 % against a 2880-step
/// reference, its samples after the peak zigzagging by ±1 %; at 0.3 of it −0.27 %, with
/// fewer film solves per cycle (1529 against 1583: the ringing also slowed convergence). The
/// engine needs less (−0.08 % at the full tolerance, 90×21 adaptive) and pays for more: its
/// adaptive cycle takes 946 → 1064 film solves at 0.3 and 1259 at 0.1.
pub const BROYDEN_TOL_SHARE: f64 = 0.3;

/// A film difference quotient of Newton's Jacobian is resolved when the force change over its
/// step is at least this many times the force noise (noise·|F|, see
/// [`CycleSettings::force_noise_rel`]): both ends carry noise, so its relative error is then
/// ≲ 2 / FD_RESOLVE_FACTOR = 4 %, which Newton converges through. The smallest resolved step
/// is taken: a longer one trades noise for truncation error, which near ε 0.9 is the larger.
pub const FD_RESOLVE_FACTOR: f64 = 50.0;

/// The longest difference step of a film with measured relative force noise `noise`, for a
/// clearance `c`: ~√noise of it (the optimum for forward differences), never below the
/// noise-free 1e-5 c.
pub(crate) fn fd_step_max(noise: f64, c: f64) -> f64 {
    (0.1 * noise.sqrt()).max(1e-5) * c
}

/// Whether the difference quotient of step `h`, from film `f0` to film `fp`, is resolved above
/// the film's force noise `noise` ([`FD_RESOLVE_FACTOR`]): `None` if it is (or there is no
/// noise), else the longer step, at most `h_max`, that moves the force by that margin under a
/// linear response. Case II's Newton here and case III's (`crate::flexible`) both use it.
pub(crate) fn unresolved_fd_step(h: f64, h_max: f64, noise: f64, f0: &FilmResult, fp: &FilmResult) -> Option<f64> {
    if noise <= 0.0 {
        return None;
    }
    let floor = FD_RESOLVE_FACTOR * noise * f0.force_x_n.hypot(f0.force_y_n);
    let df = (fp.force_x_n - f0.force_x_n).hypot(fp.force_y_n - f0.force_y_n);
    (df < floor && h_max > h).then(|| (h * floor / df.max(f64::MIN_POSITIVE)).min(h_max))
}

/// Newton's position tolerance `tol` raised to [`NOISE_TOL_FACTOR`] × the position noise of a
/// film `f0` with relative force noise `noise` and difference-quotient stiffness `k` (N/m):
/// the corrector cannot resolve positions below the film's force noise.
pub(crate) fn noise_tolerance(tol: f64, k: &[[f64; 2]; 2], noise: f64, f0: &FilmResult) -> f64 {
    tol.max(NOISE_TOL_FACTOR * position_noise(k, noise * f0.force_x_n.hypot(f0.force_y_n)))
}

/// BDF2 is zero-stable for step ratios ω = Δtₙ₊₁/Δtₙ below 1 + √2; a step that grows faster
/// (an adaptive step after one cut short by an event) is taken by backward Euler.
pub const BDF2_MAX_RATIO: f64 = 2.4;

/// The implicit step's end velocity and acceleration as functions of its end position x,
/// from the state (q, v, a) it starts at.
#[derive(Debug, Clone, Copy)]
enum Implicit {
    /// Newmark's family as the step uses it: the trapezoidal rule (cv 2, ca 4, the start
    /// acceleration) or backward Euler (1, 1, none): q̇ = cv/Δt (x − q) − (cv − 1) v,
    /// q̈ = ca/Δt² (x − q − Δt v) − a₀.
    Newmark { cv: f64, ca: f64, a0: [f64; 2] },
    /// Variable-step BDF2 on (q, q̇) over the last two steps: q̇ = α₀ (x − q) − α₂ (q − q₋₁),
    /// q̈ = α₀ (q̇ − v) − α₂ (v − v₋₁), α₀ = (1 + 2ω)/((1 + ω) Δt), α₂ = ω²/((1 + ω) Δt),
    /// ω = Δt/Δt₋₁ (the differences keep the digits that α₀ x − α₁ q + α₂ q₋₁ would cancel).
    Bdf2 { a0: f64, a2: f64, dq: [f64; 2], dv: [f64; 2] },
}

impl Implicit {
    /// BDF2 from `st` over a step of `dt` s, if its history allows (else `None`: backward
    /// Euler).
    fn bdf2(st: &StepState, dt: f64) -> Option<Implicit> {
        let (qp, vp, dtp) = st.prev?;
        let w = dt / dtp;
        (w <= BDF2_MAX_RATIO).then(|| Implicit::Bdf2 {
            a0: (1.0 + 2.0 * w) / ((1.0 + w) * dt),
            a2: w * w / ((1.0 + w) * dt),
            dq: [st.q[0] - qp[0], st.q[1] - qp[1]],
            dv: [st.v[0] - vp[0], st.v[1] - vp[1]],
        })
    }
    fn vel(&self, x: &[f64; 2], q: &[f64; 2], v: &[f64; 2], dt: f64) -> [f64; 2] {
        match *self {
            Implicit::Newmark { cv, .. } => [cv / dt * (x[0] - q[0]) - (cv - 1.0) * v[0], cv / dt * (x[1] - q[1]) - (cv - 1.0) * v[1]],
            Implicit::Bdf2 { a0, a2, dq, .. } => [a0 * (x[0] - q[0]) - a2 * dq[0], a0 * (x[1] - q[1]) - a2 * dq[1]],
        }
    }
    fn acc(&self, x: &[f64; 2], q: &[f64; 2], v: &[f64; 2], dt: f64) -> [f64; 2] {
        match *self {
            Implicit::Newmark { ca, a0, .. } => [ca / (dt * dt) * (x[0] - q[0] - dt * v[0]) - a0[0], ca / (dt * dt) * (x[1] - q[1] - dt * v[1]) - a0[1]],
            Implicit::Bdf2 { a0, a2, dv, .. } => {
                let u = self.vel(x, q, v, dt);
                [a0 * (u[0] - v[0]) - a2 * dv[0], a0 * (u[1] - v[1]) - a2 * dv[1]]
            }
        }
    }
    /// ∂q̈/∂x: the mass term of the residual's Jacobian.
    fn mass(&self, dt: f64) -> f64 {
        match *self {
            Implicit::Newmark { ca, .. } => ca / (dt * dt),
            Implicit::Bdf2 { a0, .. } => a0 * a0,
        }
    }
    /// ∂q̇/∂x.
    fn damping(&self, dt: f64) -> f64 {
        match *self {
            Implicit::Newmark { cv, .. } => cv / dt,
            Implicit::Bdf2 { a0, .. } => a0,
        }
    }
}

/// A kept Broyden Jacobian of the step's residual, with the step it was built for: Δt and
/// ∂q̇/∂x (which BDF2's step ratio changes at equal Δt).
#[derive(Debug, Clone, Copy)]
pub(super) struct Kept {
    j: [[f64; 2]; 2],
    dt: f64,
    damping: f64,
}

/// One evaluation of the coupled right-hand side: the film at a journal state and the
/// mechanism's accelerations.
pub(super) struct Eval {
    /// Crank-centre acceleration, m/s².
    pub(super) a: [f64; 2],
    pub(super) film: FilmResult,
    /// Cylinder pressure, Pa.
    pub(super) p_cyl: f64,
    /// Crank angular acceleration, rad/s².
    pub(super) theta_ddot: f64,
}

/// The integrator's state between Newton steps.
#[derive(Clone)]
pub(super) struct StepState {
    pub(super) q: [f64; 2],
    pub(super) v: [f64; 2],
    pub(super) a: [f64; 2],
    /// Crank angular acceleration at the state, rad/s².
    pub(super) thdd: f64,
    /// `Jacobian::Broyden`: the Jacobian of the step's residual and the step it was built for.
    pub(super) jac: Option<Kept>,
    /// The supply pressures the film of `a` ran at, Pa (see [`CycleSettings::jump_min_pa`]).
    pub(super) p_supply: Vec<f64>,
    /// The state the last accepted step started at and its Δt (q, q̇, s): BDF2's history.
    pub(super) prev: Option<([f64; 2], [f64; 2], f64)>,
}

pub(super) type Accel<'a> = dyn FnMut(f64, [f64; 2], [f64; 2], &mut usize) -> Result<Eval, CycleError> + 'a;

/// Advances `st` by one Newton step of `dth_rad` ending at crank angle `deg`; a step whose
/// corrector fails is split in two halves (at most `splits` times, see
/// [`CycleSettings::step_splits`]) and retried from the same state. The caller accepts the
/// step it gets back ([`FilmForce::accept`]); the first half of a split step is accepted
/// here, through `accept`, before the second half starts from it.
#[allow(clippy::too_many_arguments)]
pub(super) fn newton_advance(
    accel: &mut Accel<'_>,
    accept: &dyn Fn(),
    speed: &std::cell::Cell<f64>,
    deg: f64,
    dth_rad: f64,
    st: &mut StepState,
    settings: &CycleSettings,
    clearance_m: f64,
    solves: &mut usize,
    splits: usize,
    guess: Option<[f64; 2]>,
) -> Result<Eval, CycleError> {
    let w_n = speed.get();
    if !(w_n > 0.0 && w_n.is_finite()) {
        return Err(CycleError::Settings(format!("crank speed {w_n} rad/s at {deg:.2}°: the drive stalled")));
    }
    let dt = dth_rad / w_n;
    // Speed at the step's end, predicted explicitly; corrected after the step.
    speed.set(w_n + dt * st.thdd);
    match newton_step(accel, deg, dt, st, settings, clearance_m, solves, guess) {
        Ok((x, v, e)) => {
            st.prev = Some((st.q, st.v, dt));
            st.q = x;
            st.v = v;
            st.a = e.a;
            st.p_supply.clone_from(&e.film.p_supply_pa);
            speed.set(w_n + 0.5 * dt * (st.thdd + e.theta_ddot));
            st.thdd = e.theta_ddot;
            Ok(e)
        }
        Err(CycleError::Corrector { .. }) if splits > 0 => {
            speed.set(w_n);
            st.jac = None;
            let half = 0.5 * dth_rad;
            newton_advance(accel, accept, speed, deg - half.to_degrees(), half, st, settings, clearance_m, solves, splits - 1, None)?;
            accept();
            newton_advance(accel, accept, speed, deg, half, st, settings, clearance_m, solves, splits - 1, None)
        }
        Err(e) => Err(e),
    }
}

/// One implicit Newmark step solved by Newton (see [`Scheme::Newton`], [`Jacobian`]) from
/// the state `st`. Returns q_{n+1}, q̇_{n+1} and the evaluation there; keeps a Broyden
/// Jacobian in `st`. `guess` replaces the constant-acceleration predictor as Newton's
/// starting point.
#[allow(clippy::too_many_arguments)]
fn newton_step(
    accel: &mut Accel<'_>,
    deg: f64,
    dt: f64,
    st: &mut StepState,
    settings: &CycleSettings,
    clearance_m: f64,
    solves: &mut usize,
    guess: Option<[f64; 2]>,
) -> Result<([f64; 2], [f64; 2], Eval), CycleError> {
    let (q, v, a) = (st.q, st.v, st.a);
    let broyden = settings.jacobian == Jacobian::Broyden;
    // Predictor: constant acceleration, pulled back inside the clearance.
    let mut x = guess.unwrap_or([q[0] + dt * v[0] + 0.5 * dt * dt * a[0], q[1] + dt * v[1] + 0.5 * dt * dt * a[1]]);
    let r = x[0].hypot(x[1]);
    if r > 0.98 * clearance_m {
        let k = 0.98 * clearance_m / r;
        x = [x[0] * k, x[1] * k];
    }
    // BDF2 (`Integrator::Bdf2`) from its history, backward Euler without one; its end-point
    // film and L-stability need no special step at a rule's pressure step.
    let bdf2 = (settings.integrator == Integrator::Bdf2).then(|| Implicit::bdf2(st, dt));
    let backward_euler = Implicit::Newmark { cv: 1.0, ca: 1.0, a0: [0.0; 2] };
    let trapezoidal = Implicit::Newmark { cv: 2.0, ca: 4.0, a0: a };
    let first = match bdf2 {
        Some(b) => b.unwrap_or(backward_euler),
        None => trapezoidal,
    };
    let mut ev = accel(deg, x, first.vel(&x, &q, &v, dt), solves)?;
    // A rule's pressure step at the step's start (its predictor runs at other supply
    // pressures than the state it starts from): this step is backward Euler, which needs no
    // start acceleration. The trapezoidal rule from the left limit treats the jump as a ramp
    // over the step (a half-step delay of every switch, first order in the step); from the
    // right limit it excites the stiff film mode, which the non-dissipative rule keeps
    // ringing (a-R3: h_min +0.2 % off at 720 steps, 31 % more film solves). One L-stable step
    // damps it; its O(Δt²) local error at a few switches per cycle is second order overall.
    let euler = match bdf2 {
        Some(b) => b.is_none(),
        None => settings.jump_min_pa.is_finite() && ev.film.p_supply_pa.len() == st.p_supply.len() && ev.film.p_supply_pa.iter().zip(&st.p_supply).any(|(a, b)| (a - b).abs() > settings.jump_min_pa),
    };
    // Newmark: q̇ = 2(x − q)/Δt − v, q̈ = 4(x − q − Δt v)/Δt² − a; Euler: q̇ = (x − q)/Δt,
    // q̈ = (x − q − Δt v)/Δt².
    let imp = if euler { backward_euler } else { first };
    let vel = |x: &[f64; 2]| imp.vel(x, &q, &v, dt);
    if euler && bdf2.is_none() {
        ev = accel(deg, x, vel(&x), solves)?;
    }
    let acc_nm = |x: &[f64; 2]| imp.acc(x, &q, &v, dt);
    let resid = |af: &[f64; 2], x: &[f64; 2]| {
        let an = acc_nm(x);
        [af[0] - an[0], af[1] - an[1]]
    };
    let noise = settings.force_noise_rel;
    // The difference step stays the noise-free 1e-5 c while its force change is resolved
    // above the film's noise, and grows, at most to ~√noise of the clearance, only where it
    // is not (FD_RESOLVE_FACTOR). A fixed √noise step spans too much of a squeeze-dominated
    // film (the position step moves the Newmark velocity by 2h/Δt too): on exact forces,
    // hrc_flexible's case II stalled at 298° told a noise of 1e-5, and at 1.7e-6 ended
    // 3e-3 from the noise-free p_max.
    let h0 = 1e-5 * clearance_m;
    let h_max = fd_step_max(noise, clearance_m);
    let mut tol = settings.corrector_tol * clearance_m * if broyden { BROYDEN_TOL_SHARE } else { 1.0 };
    // Broyden: the kept Jacobian, if built for this Δt.
    // Adaptive steps change Δt every few steps: the kept Jacobian is carried over to the new
    // Δt instead of rebuilt (see `rescale_jacobian`).
    let adaptive = settings.steps == Steps::Adaptive;
    // An Euler step's residual has another Jacobian: neither uses the other's.
    // BDF2's is carried over to a new step ratio always: it has no results from before to keep.
    let mut jac: Option<[[f64; 2]; 2]> = if broyden && !euler {
        st.jac.and_then(|Kept { j, dt: t, damping }| match imp {
            Implicit::Newmark { .. } if ((t - dt) / dt).abs() < 1e-2 => Some(j),
            Implicit::Newmark { .. } if adaptive => Some(rescale_jacobian(&j, t / dt, 4.0 / (t * t), 4.0 / (dt * dt))),
            Implicit::Newmark { .. } => None,
            Implicit::Bdf2 { a0, .. } if ((damping - a0) / a0).abs() < 1e-2 => Some(j),
            Implicit::Bdf2 { a0, .. } => Some(rescale_jacobian(&j, a0 / damping, damping * damping, a0 * a0)),
        })
    } else {
        None
    };
    let mut fresh = false;
    let mut prev_step = f64::INFINITY;
    let mut last = f64::NAN;
    for it in 1..=settings.max_correctors {
        let res = resid(&ev.a, &x);
        let rnorm = res[0].hypot(res[1]);
        let jm = match jac {
            Some(j) => j,
            None => {
                // Jacobian of R(x) = a(x, q̇(x)) − a_nm(x) by forward differences (2 film solves).
                let mut j = [[0.0; 2]; 2];
                let mut stiff = [[0.0; 2]; 2];
                for d in 0..2 {
                    let mut h = h0;
                    let mut xp = x;
                    xp[d] += h;
                    let mut ep = accel(deg, xp, vel(&xp), solves)?;
                    if let Some(longer) = unresolved_fd_step(h, h_max, noise, &ev.film, &ep.film) {
                        h = longer;
                        xp = x;
                        xp[d] += h;
                        ep = accel(deg, xp, vel(&xp), solves)?;
                    }
                    for (i, row) in j.iter_mut().enumerate() {
                        row[d] = (ep.a[i] - ev.a[i]) / h - if i == d { imp.mass(dt) } else { 0.0 };
                    }
                    stiff[0][d] = (ep.film.force_x_n - ev.film.force_x_n) / h;
                    stiff[1][d] = (ep.film.force_y_n - ev.film.force_y_n) / h;
                }
                if noise > 0.0 {
                    tol = noise_tolerance(tol, &stiff, noise, &ev.film);
                }
                fresh = true;
                j
            }
        };
        let det = jm[0][0] * jm[1][1] - jm[0][1] * jm[1][0];
        let mut dx = [-(jm[1][1] * res[0] - jm[0][1] * res[1]) / det, -(-jm[1][0] * res[0] + jm[0][0] * res[1]) / det];
        let step = dx[0].hypot(dx[1]);
        last = step;
        if !step.is_finite() {
            if broyden && !fresh {
                jac = None;
                continue;
            }
            return Err(CycleError::Corrector { crank_deg: deg, iterations: it, change_m: step });
        }
        if broyden && !fresh && step > 0.5 * prev_step {
            // Convergence slowed: rebuild the Jacobian here.
            jac = None;
            continue;
        }
        // Damped update: halve while the trial point is in contact or raises the residual.
        let mut tries = 0;
        let (xt, et) = loop {
            let xt = [x[0] + dx[0], x[1] + dx[1]];
            match accel(deg, xt, vel(&xt), solves) {
                Ok(e2) => {
                    let r2 = resid(&e2.a, &xt);
                    if r2[0].hypot(r2[1]) <= rnorm || tries >= 20 {
                        break (xt, e2);
                    }
                }
                Err(CycleError::Film { source: FilmError::Contact { .. }, .. }) if tries < 20 => {}
                Err(e) => return Err(e),
            }
            dx = [0.5 * dx[0], 0.5 * dx[1]];
            tries += 1;
        };
        if broyden {
            if tries > 0 {
                jac = None;
            } else {
                // Broyden's update: J += (ΔR − J s) sᵀ / (sᵀ s).
                let r2 = resid(&et.a, &xt);
                let s2 = dx[0] * dx[0] + dx[1] * dx[1];
                let mut j = jm;
                for i in 0..2 {
                    let y = r2[i] - res[i] - (jm[i][0] * dx[0] + jm[i][1] * dx[1]);
                    for d in 0..2 {
                        j[i][d] += y * dx[d] / s2;
                    }
                }
                jac = Some(j);
            }
            fresh = false;
            prev_step = step;
        }
        x = xt;
        ev = et;
        if step < tol {
            if broyden {
                st.jac = if euler { None } else { jac.map(|j| Kept { j, dt, damping: imp.damping(dt) }) };
            }
            let vx = vel(&x);
            return Ok((x, vx, ev));
        }
    }
    Err(CycleError::Corrector { crank_deg: deg, iterations: settings.max_correctors, change_m: last })
}

/// Position noise of a film with force noise `df` (N) and difference-quotient stiffness `k`
/// (N/m): df·‖K⁻¹‖_F, m (0 for a singular K: the tolerance then stays as set).
fn position_noise(k: &[[f64; 2]; 2], df: f64) -> f64 {
    let det = k[0][0] * k[1][1] - k[0][1] * k[1][0];
    let nk = (k[0][0] * k[0][0] + k[0][1] * k[0][1] + k[1][0] * k[1][0] + k[1][1] * k[1][1]).sqrt();
    let v = df * nk / det.abs();
    if v.is_finite() { v } else { 0.0 }
}

/// A Broyden Jacobian built for one step, carried over to another. The residual's Jacobian
/// is J = A_q + k_v A_v − k_a I (A_q, A_v: the acceleration's derivatives in position and
/// velocity; k_v = ∂q̇/∂x, k_a = ∂q̈/∂x: 2/Δt and 4/Δt² for the trapezoidal rule, α₀ and α₀²
/// for BDF2). At these steps the film's squeeze damping dominates A_q (Ω Δt / 4 ≈ 0.4 % at
/// 1°), so J + k_a I scales as k_v: `r` is the new k_v over the old, `m0` and `m` the old
/// and new k_a. Broyden's updates and the refresh rule correct the rest.
fn rescale_jacobian(j: &[[f64; 2]; 2], r: f64, m0: f64, m: f64) -> [[f64; 2]; 2] {
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for d in 0..2 {
            let diag = if i == d { 1.0 } else { 0.0 };
            out[i][d] = r * (j[i][d] + diag * m0) - diag * m;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(q: [f64; 2], v: [f64; 2], prev: Option<([f64; 2], [f64; 2], f64)>) -> StepState {
        StepState { q, v, a: [0.0; 2], thdd: 0.0, jac: None, p_supply: vec![], prev }
    }

    #[test]
    fn bdf2_velocity_and_acceleration_are_exact_on_a_quadratic_path_at_unequal_steps() {
        // x(t) = (3t² − t, −t² + 2t): BDF2 differentiates quadratics exactly, at any ratio.
        let x = |t: f64| [3.0 * t * t - t, -t * t + 2.0 * t];
        let v = |t: f64| [6.0 * t - 1.0, -2.0 * t + 2.0];
        for (t0, t1, t2) in [(0.0, 1e-4, 2e-4), (0.0, 2e-4, 2.5e-4), (0.0, 1e-4, 3.3e-4)] {
            let st = state(x(t1), v(t1), Some((x(t0), v(t0), t1 - t0)));
            let b = Implicit::bdf2(&st, t2 - t1).expect("ratio below BDF2_MAX_RATIO");
            let (u, a) = (b.vel(&x(t2), &st.q, &st.v, t2 - t1), b.acc(&x(t2), &st.q, &st.v, t2 - t1));
            for i in 0..2 {
                assert!((u[i] - v(t2)[i]).abs() < 1e-9 * v(t2)[i].abs().max(1.0), "velocity {u:?} vs {:?}", v(t2));
            }
            assert!((a[0] - 6.0).abs() < 1e-6 && (a[1] + 2.0).abs() < 1e-6, "acceleration {a:?}");
        }
        // No history, or a step that grows past BDF2_MAX_RATIO: backward Euler.
        assert!(Implicit::bdf2(&state([0.0; 2], [0.0; 2], None), 1e-4).is_none());
        assert!(Implicit::bdf2(&state([0.0; 2], [0.0; 2], Some(([0.0; 2], [0.0; 2], 1e-4))), 2.5e-4).is_none());
    }

    #[test]
    fn bdf2_damps_the_stiff_mode_the_trapezoidal_rule_reverses() {
        // A journal moving at 1 m/s onto a film that damps it with c/m = 10⁷ /s, 1° steps at
        // 3000 rpm (Δt = 5.6e-5 s, cΔt/m ≈ 560): the exact motion stops within 0.1 µs. The
        // trapezoidal rule sends the velocity back at (1 − γ/2)/(1 + γ/2) ≈ −0.993 of itself
        // each step; BDF2 (after its backward-Euler first step) leaves a fraction ≲ 1/3.
        let (cm, dt) = (1e7, 5.6e-5);
        let run = |bdf2: bool| {
            let mut st = state([0.0; 2], [1.0, 0.0], None);
            st.a = [-cm, 0.0];
            let mut vs = vec![];
            for _ in 0..4 {
                let imp = if bdf2 { Implicit::bdf2(&st, dt).unwrap_or(Implicit::Newmark { cv: 1.0, ca: 1.0, a0: [0.0; 2] }) } else { Implicit::Newmark { cv: 2.0, ca: 4.0, a0: st.a } };
                // Linear: R(x) = −cm q̇(x) − q̈(x) = 0, solved exactly in x by one secant.
                let r = |x: f64| -cm * imp.vel(&[x, 0.0], &st.q, &st.v, dt)[0] - imp.acc(&[x, 0.0], &st.q, &st.v, dt)[0];
                let (r0, r1) = (r(0.0), r(1e-6));
                let x = -r0 * 1e-6 / (r1 - r0);
                let (u, a) = (imp.vel(&[x, 0.0], &st.q, &st.v, dt), imp.acc(&[x, 0.0], &st.q, &st.v, dt));
                st.prev = Some((st.q, st.v, dt));
                st.q = [x, 0.0];
                st.v = u;
                st.a = a;
                vs.push(u[0]);
            }
            vs
        };
        let (trap, bdf2) = (run(false), run(true));
        assert!(trap.iter().all(|v| v.abs() > 0.95), "the trapezoidal rule keeps ringing: {trap:?}");
        assert!(trap[0] < 0.0 && trap[1] > 0.0, "and reverses the velocity each step: {trap:?}");
        assert!(bdf2[3].abs() < 1e-2 && bdf2.windows(2).all(|w| w[1].abs() < w[0].abs()), "BDF2 damps it: {bdf2:?}");
    }

    #[test]
    fn rescaled_jacobian_is_exact_for_a_pure_damper() {
        // a = −(c/m) q̇ with q̇ = 2/Δt (x − q) − v: J = −(2/Δt)(c/m) I − 4/Δt² I.
        let cm = 8e5;
        let j = |dt: f64| [[-2.0 / dt * cm - 4.0 / (dt * dt), 0.0], [0.0, -2.0 / dt * cm - 4.0 / (dt * dt)]];
        let r = rescale_jacobian(&j(5e-5), 5e-5 / 2e-4, 4.0 / (5e-5 * 5e-5), 4.0 / (2e-4 * 2e-4));
        let e = j(2e-4);
        for i in 0..2 {
            for d in 0..2 {
                assert!((r[i][d] - e[i][d]).abs() <= 1e-12 * e[0][0].abs(), "{r:?} vs {e:?}");
            }
        }
    }
}
