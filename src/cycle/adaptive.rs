//! Adaptive crank-angle steps (`[integration] steps = "adaptive"`, issue #15): the step
//! control — local error from the quadratic predictor through the last three accepted
//! positions against `position_tol_m`, steps ending on the output grid and on the rules'
//! events — and the film quantities interpolated onto the user's fixed output grid.

use super::*;

/// Whole output steps of `dth` degrees in a step of at most `max_deg` (at least one).
fn cells_in(max_deg: f64, dth: f64) -> usize {
    ((max_deg / dth + 1e-9).floor() as usize).max(1)
}

/// Step-size control of `steps = "adaptive"` (see [`Steps::Adaptive`]).
pub(super) struct Adaptive {
    /// Per output-grid index 0..=n: a step must end there.
    pub(super) stop: Vec<bool>,
    /// Longest step, output steps.
    pub(super) kmax: usize,
    /// Local position error allowed per step, m.
    pub(super) tol: f64,
    /// p_max error allowed between two step ends, fraction of p_max.
    pub(super) p_tol: f64,
    /// Target step, output steps (fractional; the step taken is its floor).
    pub(super) h_cells: f64,
    /// The last three accepted (unwrapped crank angle deg, position, film p_max Pa),
    /// oldest first.
    pub(super) hist: Vec<(f64, [f64; 2], f64)>,
    /// The accepted point before those three (angle, position): the cubic predictor's fourth.
    pub(super) older: Option<(f64, [f64; 2])>,
    /// The steps are BDF2's (`Integrator::Bdf2`), not the trapezoidal rule's: another error
    /// constant.
    pub(super) bdf2: bool,
}

impl Adaptive {
    pub(super) fn new(settings: &CycleSettings, n: usize, cycle_deg: f64, events_deg: &[f64]) -> Adaptive {
        let dth = cycle_deg / n as f64;
        let mut stop = vec![false; n + 1];
        stop[n] = true;
        for e in events_deg.iter().filter(|e| e.is_finite()) {
            stop[(e.rem_euclid(cycle_deg) / dth).round() as usize % n] = true;
        }
        let kmax = cells_in(settings.max_step_deg, dth);
        Adaptive { stop, kmax, tol: settings.position_tol_m, p_tol: settings.p_max_tol_rel, h_cells: 1.0, hist: Vec::with_capacity(3), older: None, bdf2: settings.integrator == Integrator::Bdf2 }
    }
    /// The step control of cycle `cycle`: the settings', or for the cycle from rest the
    /// coarser one of [`CycleSettings::first_cycle_step_factor`] f (steps up to f times
    /// longer: position tolerance × f³, the trapezoidal error's order, no p_max control).
    pub(super) fn for_cycle(&mut self, cycle: usize, settings: &CycleSettings, n: usize, cycle_deg: f64) {
        let f = settings.first_cycle_step_factor;
        let dth = cycle_deg / n as f64;
        let (tol, p_tol, max_deg) = if cycle == 1 && f > 1.0 {
            (settings.position_tol_m * f * f * f, f64::INFINITY, settings.max_step_deg * f)
        } else {
            (settings.position_tol_m, settings.p_max_tol_rel, settings.max_step_deg)
        };
        self.tol = tol;
        self.p_tol = p_tol;
        self.kmax = cells_in(max_deg, dth);
        self.h_cells = self.h_cells.min(self.kmax as f64);
    }
    /// The step to try next, output steps.
    pub(super) fn cells(&self) -> usize {
        (self.h_cells.floor() as usize).clamp(1, self.kmax)
    }
    /// The first index after `i` a step must end at.
    pub(super) fn next_stop(&self, i: usize) -> usize {
        (i + 1..self.stop.len()).find(|&j| self.stop[j]).unwrap_or(self.stop.len() - 1)
    }
    /// The quadratic through the last three accepted positions at crank angle `th`.
    pub(super) fn extrapolate(&self, th: f64) -> Option<[f64; 2]> {
        let (l0, l1, l2) = self.basis(th)?;
        let (x0, x1, x2) = (self.hist[0].1, self.hist[1].1, self.hist[2].1);
        Some([l0 * x0[0] + l1 * x1[0] + l2 * x2[0], l0 * x0[1] + l1 * x1[1] + l2 * x2[1]])
    }
    /// The cubic through the last four accepted positions at crank angle `th`: Newton's
    /// starting point (the quadratic's miss stays the error estimate).
    pub(super) fn extrapolate_cubic(&self, th: f64) -> Option<[f64; 2]> {
        let [(t1, x1, _), (t2, x2, _), (t3, x3, _)] = <[_; 3]>::try_from(self.hist.as_slice()).ok()?;
        let pts = [self.older?, (t1, x1), (t2, x2), (t3, x3)];
        let mut out = [0.0; 2];
        for (i, (ti, xi)) in pts.iter().enumerate() {
            let l: f64 = pts.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, (tj, _))| (th - tj) / (ti - tj)).product();
            out[0] += l * xi[0];
            out[1] += l * xi[1];
        }
        Some(out)
    }
    /// The Lagrange basis of the last three accepted angles at `th`.
    pub(super) fn basis(&self, th: f64) -> Option<(f64, f64, f64)> {
        let [(t0, ..), (t1, ..), (t2, ..)] = <[_; 3]>::try_from(self.hist.as_slice()).ok()?;
        Some(((th - t1) * (th - t2) / ((t0 - t1) * (t0 - t2)), (th - t0) * (th - t2) / ((t1 - t0) * (t1 - t2)), (th - t0) * (th - t1) / ((t2 - t0) * (t2 - t1))))
    }
    /// p_max at `th` inside the last accepted step: the quadratic through the last three
    /// accepted values, held between the step's two end values. Unheld, it overshot a sharp
    /// peak (+0.9 % on the compressor's highest p_max, 30×9, 2° steps); the cycle's highest
    /// p_max is therefore always that of a solved step end.
    pub(super) fn p_max_at(&self, th: f64) -> Option<f64> {
        let (l0, l1, l2) = self.basis(th)?;
        let (p1, p2) = (self.hist[1].2, self.hist[2].2);
        Some((l0 * self.hist[0].2 + l1 * p1 + l2 * p2).clamp(p1.min(p2), p1.max(p2)))
    }
    /// Position and velocity at crank angle `th` inside the last accepted step (crank speed
    /// `w`, rad/s): the quadratic through the last three accepted positions and its slope.
    /// Positions only — the step ends' Newmark velocities carry the stiff film mode's
    /// step-to-step ringing, and an interpolant through them bulges between the ends.
    pub(super) fn interpolate(&self, th: f64, w: f64) -> Option<([f64; 2], [f64; 2])> {
        let [(t0, x0, _), (t1, x1, _), (t2, x2, _)] = <[_; 3]>::try_from(self.hist.as_slice()).ok()?;
        let p = self.extrapolate(th)?;
        // d/dθ of the Lagrange basis, per degree; × dθ/dt (deg/s).
        let d0 = ((th - t1) + (th - t2)) / ((t0 - t1) * (t0 - t2));
        let d1 = ((th - t0) + (th - t2)) / ((t1 - t0) * (t1 - t2));
        let d2 = ((th - t0) + (th - t1)) / ((t2 - t0) * (t2 - t1));
        let rate = w.to_degrees();
        Some((p, [(d0 * x0[0] + d1 * x1[0] + d2 * x2[0]) * rate, (d0 * x0[1] + d1 * x1[1] + d2 * x2[1]) * rate]))
    }
    /// Local error of the step ending at crank angle `th` at position `x`, m: the
    /// extrapolation's miss |x − P| is x‴/6 (th − t₀)(th − t₁)(th − t₂), the trapezoidal
    /// rule's local error x‴ h³/12 with h = th − t₂, so the error is |x − P| h² / (2 (th −
    /// t₀)(th − t₁)) (= |x − P|/12 at equal steps). BDF2's local error x‴ h³ (1 + ω)²/(6ω(1 +
    /// 2ω)), ω = h/(t₂ − t₁), is 2(1 + ω)²/(ω(1 + 2ω)) times that (8/3 at equal steps).
    pub(super) fn local_error(&self, guess: [f64; 2], x: [f64; 2], th: f64) -> f64 {
        let (t0, t1, t2) = (self.hist[0].0, self.hist[1].0, self.hist[2].0);
        let h = th - t2;
        let trapezoidal = (x[0] - guess[0]).hypot(x[1] - guess[1]) * h * h / (2.0 * (th - t0) * (th - t1));
        if self.bdf2 {
            let w = h / (t2 - t1);
            trapezoidal * 2.0 * (1.0 + w) * (1.0 + w) / (w * (1.0 + 2.0 * w))
        } else {
            trapezoidal
        }
    }
    /// The p_max a step ending at crank angle `th` with film p_max `p` can miss between its
    /// ends, as a fraction of p_max: −p″ h²/8, the largest departure of a parabola from its
    /// chord over h = th − t₂, with p″ the second divided difference through the last two
    /// accepted values and this one. Only a concave p_max (p″ < 0) hides a peak between the
    /// ends; a convex kink is the film's largest pressure moving from one node to the next
    /// (a max over nodes), and counting those too cost the engine's conventional cycle (30×9)
    /// 5 % more film solves (1533 against 1466 per cycle). `None` before there are two
    /// accepted points.
    pub(super) fn p_max_error(&self, th: f64, p: f64) -> Option<f64> {
        let [.., (t1, _, p1), (t2, _, p2)] = self.hist.as_slice() else { return None };
        let h = th - t2;
        let d2 = 2.0 * ((p - p2) / h - (p2 - p1) / (t2 - t1)) / (th - t1);
        let scale = p.abs().max(p2.abs());
        (scale > 0.0).then(|| (-d2).max(0.0) * h * h / 8.0 / scale)
    }
    /// The step factor the two error estimates allow (< 0.9 rejects the step): the position
    /// error goes as h³, the p_max error as h². `None` before there are three points.
    pub(super) fn factor(&self, est: Option<f64>, p_est: Option<f64>) -> Option<f64> {
        let fx = |e: f64, tol: f64, order: f64| if e > 0.0 { 0.9 * (tol / e).powf(1.0 / order) } else { 2.0 };
        est.map(|e| fx(e, self.tol, 3.0).min(p_est.map_or(2.0, |e| fx(e, self.p_tol, 2.0))))
    }
    /// Whether a step of `k` output steps with the estimates' `factor` is rejected.
    pub(super) fn rejects(&self, k: usize, factor: Option<f64>) -> bool {
        k > 1 && factor.is_some_and(|f| f < 0.9)
    }
    /// A shorter step after a rejected one of `k` with step factor `factor`.
    pub(super) fn shrink(&mut self, k: usize, factor: f64) -> usize {
        self.h_cells = k as f64 * factor.max(0.25);
        (self.h_cells.floor() as usize).clamp(1, k - 1)
    }
    /// Records an accepted step of `k` output steps ending at `th`, `x` with the estimates'
    /// step `factor`; sets the next target.
    pub(super) fn accept(&mut self, th: f64, x: [f64; 2], p_max: f64, k: usize, factor: Option<f64>) {
        // Not yet three points to extrapolate: stay at the shortest step.
        let grow = factor.map_or(1.0, |f| f.clamp(0.25, 2.0));
        // A step cut short by an event does not lower a target it met.
        let next = k as f64 * grow;
        let next = if k < self.cells() && grow >= 1.0 { self.h_cells.max(next) } else { next };
        self.h_cells = next.clamp(1.0, self.kmax as f64);
        if self.hist.len() == 3 {
            let (t, x, _) = self.hist.remove(0);
            self.older = Some((t, x));
        }
        self.hist.push((th, x, p_max));
    }
}

/// The film at fraction `s` of a step between its solves `f0` and `f1`, for the
/// interpolated position `q[2]` between the step's ends `q[0]`, `q[1]` (see
/// [`Steps::Adaptive`]): linear in s, except h_min, which follows the eccentricity of the
/// interpolated position, the supply and injection pressures, which the rule held over
/// the step (its end value), and the node angles and solver counters, taken from the nearer end.
pub(super) fn interpolate_film(f0: &FilmResult, f1: &FilmResult, s: f64, q: [[f64; 2]; 3], continuous_supply: bool) -> FilmResult {
    let l = |a: f64, b: f64| a + (b - a) * s;
    let lv = |a: &[f64], b: &[f64]| if a.len() == b.len() { a.iter().zip(b).map(|(x, y)| l(*x, *y)).collect() } else { b.to_vec() };
    let lo = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| l(a, b)).or(b);
    let near = if s < 0.5 { f0 } else { f1 };
    let r = |p: [f64; 2]| p[0].hypot(p[1]);
    FilmResult {
        force_x_n: l(f0.force_x_n, f1.force_x_n),
        force_y_n: l(f0.force_y_n, f1.force_y_n),
        force_radial_n: l(f0.force_radial_n, f1.force_radial_n),
        force_tangential_n: l(f0.force_tangential_n, f1.force_tangential_n),
        p_max_pa: l(f0.p_max_pa, f1.p_max_pa),
        p_max_theta_deg: near.p_max_theta_deg,
        p_max_z_m: near.p_max_z_m,
        // h = c − e for the rigid journal; the film's own h_min at the ends is kept, plus
        // the interpolated path's departure from the chord of the eccentricities.
        h_min_m: l(f0.h_min_m, f1.h_min_m) - (r(q[2]) - l(r(q[0]), r(q[1]))),
        h_min_theta_deg: q[2][1].atan2(q[2][0]).to_degrees().rem_euclid(360.0),
        friction_force_n: l(f0.friction_force_n, f1.friction_force_n),
        friction_power_w: l(f0.friction_power_w, f1.friction_power_w),
        // A rule holds its pressures over the step; an injector's P_inj is continuous.
        p_inj_pa: if continuous_supply { lv(&f0.p_inj_pa, &f1.p_inj_pa) } else { f1.p_inj_pa.clone() },
        p_supply_pa: if continuous_supply { lv(&f0.p_supply_pa, &f1.p_supply_pa) } else { f1.p_supply_pa.clone() },
        orifice_open: f1.orifice_open.clone(),
        q_inj_m3_s: lv(&f0.q_inj_m3_s, &f1.q_inj_m3_s),
        orifice_conductance_m3_s_pa: lv(&f0.orifice_conductance_m3_s_pa, &f1.orifice_conductance_m3_s_pa),
        p_jb_pa: lv(&f0.p_jb_pa, &f1.p_jb_pa),
        q_side_m3_s: l(f0.q_side_m3_s, f1.q_side_m3_s),
        q_inlet_m3_s: l(f0.q_inlet_m3_s, f1.q_inlet_m3_s),
        friction_power_full_film_w: l(f0.friction_power_full_film_w, f1.friction_power_full_film_w),
        cavitated_fraction: near.cavitated_fraction,
        // JFO's flows and content linearly like the other flows: each grid point inside the
        // step then balances its mass as the step's two solves do (a linear combination of
        // balanced flows); the content is the state the cycle's periodicity compares.
        q_supply_m3_s: lo(f0.q_supply_m3_s, f1.q_supply_m3_s),
        q_storage_m3_s: lo(f0.q_storage_m3_s, f1.q_storage_m3_s),
        content_m3: lo(f0.content_m3, f1.content_m3),
        iterations: near.iterations,
        residual: near.residual,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle::Steps;

    #[test]
    fn local_error_is_the_trapezoidal_error_of_a_cubic() {
        // x(θ) = θ³ has x‴ = 6: the trapezoidal rule's local error over a step h is 6 h³/12.
        let settings = CycleSettings { steps: Steps::Adaptive, ..Default::default() };
        let mut ad = Adaptive::new(&settings, 720, 720.0, &[]);
        let f = |t: f64| [t * t * t, -2.0 * t * t * t];
        for (t, k) in [(1.0, 1), (2.0, 1), (4.0, 2)] {
            ad.accept(t, f(t), 0.0, k, None);
        }
        let th = 7.0;
        let est = ad.local_error(ad.extrapolate(th).unwrap(), f(th), th);
        let h: f64 = 3.0;
        let exact = 6.0 * h.powi(3) / 12.0 * 5f64.sqrt();
        assert!((est / exact - 1.0).abs() < 1e-12, "{est} vs {exact}");
        // A quadratic path is extrapolated exactly: no error.
        let mut ad = Adaptive::new(&settings, 720, 720.0, &[]);
        for t in [0.0, 1.5, 2.0] {
            ad.accept(t, [t * t, 3.0 * t], 0.0, 1, None);
        }
        let g = ad.extrapolate(5.0).unwrap();
        assert!((g[0] - 25.0).abs() < 1e-12 && (g[1] - 15.0).abs() < 1e-12, "{g:?}");
    }

    #[test]
    fn local_error_of_bdf2_is_its_error_on_a_cubic() {
        // x(t) = t³ stepped by BDF2 from t = 2 and 4 to 7 (ω = 3/2): the end value that
        // makes BDF2's difference equal the exact slope misses t³ by (D − x′)/α₀.
        let settings = CycleSettings { steps: Steps::Adaptive, integrator: crate::cycle::Integrator::Bdf2, ..Default::default() };
        let mut ad = Adaptive::new(&settings, 720, 720.0, &[]);
        let f = |t: f64| [t * t * t, -2.0 * t * t * t];
        for (t, k) in [(1.0, 1), (2.0, 1), (4.0, 2)] {
            ad.accept(t, f(t), 0.0, k, None);
        }
        let (th, h, w): (f64, f64, f64) = (7.0, 3.0, 1.5);
        let est = ad.local_error(ad.extrapolate(th).unwrap(), f(th), th);
        let (a0, a1, a2) = ((1.0 + 2.0 * w) / ((1.0 + w) * h), (1.0 + w) / h, w * w / ((1.0 + w) * h));
        let d = a0 * 343.0 - a1 * 64.0 + a2 * 8.0;
        let exact = (d - 147.0).abs() / a0 * 5f64.sqrt();
        assert!((est / exact - 1.0).abs() < 1e-12, "{est} vs {exact}");
    }

    #[test]
    fn cubic_start_is_exact_for_a_cubic_path_and_needs_four_points() {
        let settings = CycleSettings { steps: Steps::Adaptive, ..Default::default() };
        let mut ad = Adaptive::new(&settings, 720, 720.0, &[]);
        let f = |t: f64| [t * t * t - 2.0 * t, 0.5 * t * t * t + t * t];
        for (i, t) in [1.0, 2.0, 4.0].into_iter().enumerate() {
            ad.accept(t, f(t), 0.0, 1, None);
            assert!(ad.extrapolate_cubic(7.0).is_none(), "{i} points");
        }
        ad.accept(5.0, f(5.0), 0.0, 1, None);
        let (c, q) = (ad.extrapolate_cubic(7.0).unwrap(), ad.extrapolate(7.0).unwrap());
        assert!((c[0] - f(7.0)[0]).abs() < 1e-9 && (c[1] - f(7.0)[1]).abs() < 1e-9, "{c:?}");
        // The quadratic (the error estimate's predictor) misses a cubic path.
        assert!((q[0] - f(7.0)[0]).abs() > 1.0, "{q:?}");
    }

    #[test]
    fn p_max_error_is_the_chord_gap_of_a_concave_peak_and_ignores_convex_kinks() {
        // p(θ) = 100 − θ²: p″ = −2, so a step of h can hide 2 h²/8 between its ends.
        let settings = CycleSettings { steps: Steps::Adaptive, ..Default::default() };
        let mut ad = Adaptive::new(&settings, 720, 720.0, &[]);
        let p = |t: f64| 100.0 - t * t;
        for t in [1.0, 2.0] {
            ad.accept(t, [0.0; 2], p(t), 1, None);
        }
        let est = ad.p_max_error(4.0, p(4.0)).unwrap();
        let exact = 2.0 * 2.0f64.powi(2) / 8.0 / p(2.0);
        assert!((est / exact - 1.0).abs() < 1e-12, "{est} vs {exact}");
        // Rejected at the default 2e-3 (≈ 1 % here) and shrunk by the square root of the ratio.
        let f = ad.factor(Some(0.0), Some(est)).unwrap();
        assert!(ad.rejects(2, Some(f)) && (f - 0.9 * (2e-3 / est).sqrt()).abs() < 1e-12, "{f}");
        // A convex p_max (a max over nodes passing to the next node) hides nothing.
        let mut ad = Adaptive::new(&settings, 720, 720.0, &[]);
        for t in [1.0, 2.0] {
            ad.accept(t, [0.0; 2], 100.0 + t * t, 1, None);
        }
        assert_eq!(ad.p_max_error(4.0, 116.0), Some(0.0));
        assert!(!ad.rejects(2, ad.factor(Some(0.0), Some(0.0))));
    }

    #[test]
    fn events_are_step_ends_and_the_longest_step_is_bounded() {
        let settings = CycleSettings { steps: Steps::Adaptive, max_step_deg: 4.5, ..Default::default() };
        // 720 steps over 720°: events at 320° and 420.4° (snapped to 420°), and 720° ≡ 0°.
        let ad = Adaptive::new(&settings, 720, 720.0, &[320.0, 420.4, 720.0]);
        assert_eq!(ad.kmax, 4);
        assert_eq!(ad.next_stop(300), 320);
        assert_eq!(ad.next_stop(320), 420);
        assert_eq!(ad.next_stop(420), 720);
    }
}
