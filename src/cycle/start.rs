//! Where a coupled cycle starts (`[integration] start`, issue #15): at rest near the
//! centre, or at rest at the film's static equilibrium under the first load.

use super::CycleError;
use serde::{Deserialize, Serialize};

/// The state a coupled cycle starts from (`[integration] start`, issue #15).
///
/// `quasi_static`: the journal at rest where the film force balances the mechanism's load
/// at crank angle 0 (the first point of the quasi-static orbit, thesis case I), found by
/// Newton on the journal acceleration a(x, y) = 0 at zero velocity with a finite-difference
/// Jacobian (steps of 10⁻⁴ c), from the centre displaced half the clearance along the load,
/// each update capped at 0.2 c and the eccentricity at 0.95; it ends when an update is
/// below `corrector_tol` · c (at most 30 updates). A search that does not converge (or
/// whose film fails) starts from rest instead, so the start can only move the transient.
/// Its film solves count in `film_solves`. Default `rest`: the quasi-static start saves no
/// cycle (README "Cycle cost"): the thesis engine takes 3 either way, and the bundled engine
/// study took 463 cycles against 427 (+5.5 % film solves; both under `periodic_test =
/// "cycles"`). The orbits settle in 3 there, the floor of a whole-cycle comparison (a
/// transient cycle, one that lands on the orbit, one that confirms it; the end-state test
/// drops the last), and a start saves a cycle only from within `periodic_tol` of the orbit,
/// which the static equilibrium at one angle is not (the orbit there carries squeeze).
/// Case III (`[rotor]`) starts at rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// At rest, 10⁻³ c off centre (a centred journal has no line of centres).
    #[default]
    Rest,
    /// At rest at the static equilibrium under the load at crank angle 0.
    QuasiStatic,
}

impl Start {
    pub(super) fn is_rest(&self) -> bool {
        *self == Start::Rest
    }
}

/// The static equilibrium for [`Start::QuasiStatic`]: Newton on `accel(q)` = 0 (the
/// journal's acceleration at rest at position q). `None` where it does not converge.
pub(super) fn quasi_static_position(accel: &mut dyn FnMut([f64; 2]) -> Result<[f64; 2], CycleError>, clearance_m: f64, tol: f64) -> Option<[f64; 2]> {
    let c = clearance_m;
    // The load's direction: the acceleration of a centred journal (no film force).
    let a0 = accel([1e-3 * c, 0.0]).ok()?;
    let n0 = a0[0].hypot(a0[1]);
    if !(n0 > 0.0 && n0.is_finite()) {
        return None;
    }
    let mut q = [0.5 * c * a0[0] / n0, 0.5 * c * a0[1] / n0];
    let d = 1e-4 * c;
    for _ in 0..30 {
        let a = accel(q).ok()?;
        let ax = accel([q[0] + d, q[1]]).ok()?;
        let ay = accel([q[0], q[1] + d]).ok()?;
        let j = [[(ax[0] - a[0]) / d, (ay[0] - a[0]) / d], [(ax[1] - a[1]) / d, (ay[1] - a[1]) / d]];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if !(det.abs() > 0.0 && det.is_finite()) {
            return None;
        }
        let mut dq = [-(j[1][1] * a[0] - j[0][1] * a[1]) / det, -(-j[1][0] * a[0] + j[0][0] * a[1]) / det];
        let n = dq[0].hypot(dq[1]);
        if n > 0.2 * c {
            dq = [dq[0] * 0.2 * c / n, dq[1] * 0.2 * c / n];
        }
        q = [q[0] + dq[0], q[1] + dq[1]];
        let e = q[0].hypot(q[1]);
        if e > 0.95 * c {
            q = [q[0] * 0.95 * c / e, q[1] * 0.95 * c / e];
        }
        if n < tol * c {
            return Some(q);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quasi-static start's Newton finds the root of a film-like acceleration — a stiff,
    /// nonlinear, cross-coupled restoring force that grows without bound towards contact —
    /// from the load direction, and reports `None` for a load the film cannot carry.
    #[test]
    fn quasi_static_position_finds_the_equilibrium_of_a_stiffening_film() {
        let c = 30e-6;
        // Film force of a short-bearing-like film: stiffness ∝ 1/(1 − ε²)², with attitude.
        let film = |q: [f64; 2]| {
            let e = (q[0].hypot(q[1]) / c).min(0.999);
            let k = 1e9 / (1.0 - e * e).powi(2);
            [-k * (q[0] + 0.6 * q[1]), -k * (q[1] - 0.6 * q[0])]
        };
        for load in [[2e3, -5e3], [-12e3, 1e3], [0.0, 40e3]] {
            let mut evals = 0;
            let mut accel = |q: [f64; 2]| -> Result<[f64; 2], CycleError> {
                evals += 1;
                let f = film(q);
                Ok([(f[0] + load[0]) / 2.0, (f[1] + load[1]) / 2.0])
            };
            let q = quasi_static_position(&mut accel, c, 1e-6).expect("converges");
            let f = film(q);
            let miss = (f[0] + load[0]).hypot(f[1] + load[1]) / load[0].hypot(load[1]);
            assert!(miss < 1e-4, "load {load:?}: q {q:?}, force balance off by {miss:.1e} ({evals} evaluations)");
            assert!(q[0].hypot(q[1]) < 0.95 * c);
        }
        // A load beyond what ε ≤ 0.95 carries: no equilibrium inside the cap.
        let mut accel = |q: [f64; 2]| -> Result<[f64; 2], CycleError> {
            let f = film(q);
            Ok([f[0] + 1e9, f[1]])
        };
        assert_eq!(quasi_static_position(&mut accel, c, 1e-6), None);
    }
}
