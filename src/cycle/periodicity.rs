//! The periodicity test of the coupled cycles (case II here, case III in `crate::flexible`):
//! when a cycle repeats the one before within `periodic_tol` (the orbit, the speed, an
//! injector's pressures, a JFO film's content), when an orbit has period two
//! ([`CycleError::PeriodTwo`]), three or four ([`CycleError::Subharmonic`]), and when it
//! has stopped settling ([`CycleError::NotSettling`]); and, in case II, when a cycle's end
//! state repeats its start ([`PeriodicTest::EndState`]).

use super::{CycleError, CycleSettings};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The periodicity test over the cycles' traces `T` (module docs), shared by case II and
/// case III (`crate::flexible`): a cycle within `periodic_tol` of the one before ends the
/// run; an orbit of period two to [`MAX_PERIOD`], or one that stopped settling, fails it.
pub(crate) struct Periodicity<T> {
    /// The last [`MAX_PERIOD`] cycles, the last first: `history[k − 1]` is the cycle k before
    /// the one being pushed.
    history: VecDeque<T>,
    /// Per period k = 2…[`MAX_PERIOD`] (index k − 2): the changes between cycles k apart of
    /// the latest consecutive cycles that each repeated the one k before (the last first, at
    /// most [`repeats_needed`]`(k)`); cleared by a cycle that does not.
    repeats: [Vec<f64>; MAX_PERIOD - 1],
    /// Change between the last two cycles (∞ before the second).
    pub(crate) change: f64,
    /// Every cycle-to-cycle change so far, oldest first.
    changes: Vec<f64>,
}

/// The longest subharmonic the test names ([`CycleError::Subharmonic`]): an R4 attitude
/// window gave period three (`g R4 8 MPa` with the SOR's axial correction forced on: cycle
/// changes 1.490·10⁻², 1.498·10⁻², 5.106·10⁻³ of c over and over for 30 cycles, 16 s
/// against the 3 s in which its period-two twin ends). Four also covers a period-two orbit
/// that alternates between two period-two paths.
pub const MAX_PERIOD: usize = 4;

/// Consecutive cycles that must each repeat the one k before for a period-k verdict: two for
/// period two; a whole period — every phase of it — for three and four, where two also
/// caught a piezo injector's transient (a-R1, 40×9, 2880 steps: consecutive changes
/// 2.7–3.9·10⁻³ c, cycles three apart within 8.4·10⁻⁴ and 1.3·10⁻⁴ of c at cycles 7 and 8,
/// periodic at cycle 10).
fn repeats_needed(k: usize) -> usize {
    if k == 2 { 2 } else { k }
}

impl<T> Periodicity<T> {
    pub(crate) fn new() -> Self {
        Periodicity { history: VecDeque::with_capacity(MAX_PERIOD + 1), repeats: Default::default(), change: f64::INFINITY, changes: vec![] }
    }

    /// Takes cycle `cycle`'s trace; `distance` is the change between two traces. `Ok(true)`:
    /// periodic (the cycle repeats the one before); `Err`: a subharmonic, or an orbit that
    /// stopped settling.
    pub(crate) fn push(&mut self, now: T, cycle: usize, settings: &CycleSettings, distance: impl Fn(&T, &T) -> f64) -> Result<bool, CycleError> {
        let tol = settings.periodic_tol;
        if let Some(before) = self.history.front() {
            let prev_change = self.change;
            self.change = distance(&now, before);
            if self.change < tol {
                return Ok(true);
            }
            self.changes.push(self.change);
            // A subharmonic (R4 windows: the orbit alternates between paths along the
            // window's edge) never passes the test above; 30 cycles of period two cost 103 s
            // of the bundled engine study's 454 core-seconds (issue #15). Enough consecutive
            // cycles that each repeat the one k before, while consecutive cycles do not (and,
            // for k = 4, not every second cycle), end the run with that finding.
            let mut every_second = false;
            for k in 2..=MAX_PERIOD {
                let Some(older) = self.history.get(k - 1) else { break };
                let dk = distance(&now, older);
                let run = &mut self.repeats[k - 2];
                if dk < tol && !(k == 4 && every_second) {
                    run.insert(0, dk);
                    run.truncate(repeats_needed(k));
                } else {
                    run.clear();
                }
                every_second |= k == 2 && dk < tol;
                if run.len() == repeats_needed(k) {
                    let worst = run.iter().cloned().fold(0.0, f64::max);
                    if k == 2 && period_two_stalled(self.change, prev_change, cycle, settings) {
                        return Err(CycleError::PeriodTwo { cycles: cycle, change: self.change, change_two: worst });
                    }
                    if k > 2 && subharmonic_stalled(&self.changes, k, cycle, settings) {
                        return Err(CycleError::Subharmonic { period: k, cycles: cycle, change: self.change, change_period: worst });
                    }
                }
            }
            if let Some((recent, before)) = not_settling(&self.changes, tol) {
                return Err(CycleError::NotSettling { cycles: cycle, window: SETTLE_WINDOW, recent, before });
            }
        }
        self.history.push_front(now);
        self.history.truncate(MAX_PERIOD);
        Ok(false)
    }
}

/// Largest distance between two orbits sampled at the same steps, × `clearance_m`.
pub(crate) fn orbit_change(a: &[[f64; 2]], b: &[[f64; 2]], clearance_m: f64) -> f64 {
    a.iter().zip(b).map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1])).fold(0.0, f64::max) / clearance_m
}

/// Largest change of a film's content ∫θh dA between two cycles, relative to the largest
/// content of `now` (JFO: a ruptured zone can still fill or drain while the orbit already
/// repeats); `None` where there is no content to compare.
pub(crate) fn content_change(now: &[f64], before: &[f64]) -> Option<f64> {
    let scale = now.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (scale > 0.0 && now.len() == before.len()).then(|| now.iter().zip(before).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / scale)
}

/// Whether an orbit whose cycles two apart already repeat ends the run as
/// [`CycleError::PeriodTwo`]: unless its consecutive change (`change`, the cycle before
/// `prev_change`) still falls fast enough to pass `periodic_tol` within the cycles left. An
/// orbit x* + a·rⁿ with r near −1 repeats every second cycle long before it repeats every
/// cycle (the two-apart change is |1 + r| of the consecutive one): at r = −0.9 and a change
/// of 5·10⁻³ it needs 15 more cycles, which a 30-cycle budget still has at cycle 6; a
/// change that does not fall (the bundled `g R4 8 MPa`: 5.104·10⁻³ cycle after cycle) never
/// passes.
pub(crate) fn period_two_stalled(change: f64, prev_change: f64, cycle: usize, settings: &CycleSettings) -> bool {
    let ratio = change / prev_change;
    if !(ratio < 1.0) {
        return true;
    }
    let needed = (settings.periodic_tol / change).ln() / ratio.ln();
    needed > settings.max_cycles.saturating_sub(cycle) as f64
}

/// Whether a period-k orbit (k ≥ 3; cycles k apart already repeat) ends the run as
/// [`CycleError::Subharmonic`]: unless its consecutive change still falls fast enough, one
/// period against the period before (`changes`, oldest first, the last one this cycle's), to
/// pass `periodic_tol` within the cycles left — as [`period_two_stalled`] judges period two.
pub(crate) fn subharmonic_stalled(changes: &[f64], k: usize, cycle: usize, settings: &CycleSettings) -> bool {
    let n = changes.len();
    if n <= k {
        return true;
    }
    let (change, before) = (changes[n - 1], changes[n - 1 - k]);
    let ratio = change / before;
    if !(ratio < 1.0) {
        return true;
    }
    let periods = (settings.periodic_tol / change).ln() / ratio.ln();
    periods * k as f64 > settings.max_cycles.saturating_sub(cycle) as f64
}

/// Cycles in each of the two windows the settling test compares (see
/// [`CycleError::NotSettling`]): 4, so that the test first runs after 9 cycles, where the
/// orbits that settle at all have fallen by orders of magnitude (the engine's JFO film, the
/// slowest here, ≈ 0.6× per cycle).
pub const SETTLE_WINDOW: usize = 4;
/// The settling test leaves a run alone whose best recent change is within this many
/// `periodic_tol`: a change near the tolerance may wander on a solver's noise (ice_chl's JFO
/// film content: 4.8·10⁻³, 2.9·10⁻³, 6.7·10⁻³ before its periodic 8.4·10⁻⁴).
pub const SETTLE_FLOOR: f64 = 10.0;

/// `Some((recent, before))` when the cycle-to-cycle changes `changes` (oldest first) have
/// stopped settling: the smallest of the last [`SETTLE_WINDOW`] is no smaller than the
/// smallest of the [`SETTLE_WINDOW`] before them, and above [`SETTLE_FLOOR`] × `periodic_tol`.
/// A geometric decrease at any rate passes (each window's best is the previous window's
/// times r⁴ < 1), and so does a sequence that keeps setting new lows.
pub(crate) fn not_settling(changes: &[f64], periodic_tol: f64) -> Option<(f64, f64)> {
    let n = changes.len();
    if n < 2 * SETTLE_WINDOW {
        return None;
    }
    let best = |w: &[f64]| w.iter().cloned().fold(f64::INFINITY, f64::min);
    let (before, recent) = (best(&changes[n - 2 * SETTLE_WINDOW..n - SETTLE_WINDOW]), best(&changes[n - SETTLE_WINDOW..]));
    (recent >= before && recent > SETTLE_FLOOR * periodic_tol).then_some((recent, before))
}

/// What the periodicity test compares between two cycles.
pub(super) struct CycleTrace {
    pub(super) orbit: Vec<[f64; 2]>,
    pub(super) speeds: Vec<f64>,
    pub(super) inj: Vec<Vec<f64>>,
    /// The film's content per output step (JFO), or `None`.
    pub(super) content: Option<Vec<f64>>,
}

impl CycleTrace {
    /// The change from `before`: orbit × clearance, speed relative, and — when an injector
    /// model runs — the injection pressures relative to the cycle's highest, and with JFO
    /// cavitation the content relative to the cycle's largest (see the module docs).
    pub(super) fn change_from(&self, before: &CycleTrace, settings: &CycleSettings, clearance_m: f64) -> f64 {
        let mut change = orbit_change(&self.orbit, &before.orbit, clearance_m);
        let dspeed = self.speeds.iter().zip(&before.speeds).map(|(a, b)| ((a - b) / b).abs()).fold(0.0, f64::max);
        change = change.max(dspeed);
        // Injection pressures too: an injector's rail can drift over many cycles while
        // the orbit already repeats (relative to the cycle's highest injection pressure).
        let p_scale = self.inj.iter().flatten().fold(0.0f64, |m, p| m.max(p.abs()));
        if settings.periodic_injection && p_scale > 0.0 {
            let dinj = self.inj.iter().zip(&before.inj).flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs())).fold(0.0, f64::max) / p_scale;
            change = change.max(dinj);
        }
        // The film's content too (JFO).
        if let (Some(now), Some(before)) = (&self.content, &before.content)
            && let Some(c) = content_change(now, before)
        {
            change = change.max(c);
        }
        change
    }
}

/// When a coupled cycle counts as periodic (`[integration] periodic_test`, issue #15).
///
/// `cycles`: when its orbit (and speed, injection pressures, film content) repeats the cycle
/// before within `periodic_tol` at every output step. `end_state` (the default) adds the
/// test a shooting method solves for: the cycle map's fixed point. A cycle k whose end
/// state — the journal position (see `end_state_gap` for the velocity) and, under a drive,
/// the crank speed — is within g of its start state has a successor that starts within g
/// of it, and differs from it by about G·g, G the cycle's sensitivity to its start. G is measured from the two cycles before, as change(k, k − 1) / g(k − 1); the
/// cycle counts as periodic when max(G, 1)·g(k) < 0.8 · periodic_tol and G ≤ 2 (a
/// sensitive orbit keeps the `cycles` test). Where a rule switches on the journal's state
/// (attitude windows, R4) G is trusted only from cycles already within 10 × `periodic_tol`
/// (`CycleSettings::state_switching`), never from the transient from rest. Measured on the bundled engine study (session 15,
/// 433 cycles): change(k + 1, k) / g(k) = 0.94–0.99 from the second cycle on — the cycles
/// differ most at their start, the film's squeeze damping removes a start offset within
/// the cycle — so the verdict is the one the `cycles` test gives a cycle later, for a third
/// fewer cycles (3 → 2 for most candidates). Film states the journal's state does not
/// carry keep the `cycles` test: an injector's (`periodic_injection`), JFO's film content.
/// Case III (`[rotor]`) has its own test (`crate::flexible`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PeriodicTest {
    /// The cycle repeats the one before (the test before session 15).
    Cycles,
    /// Also: the cycle's end state repeats its start state (see the type's docs).
    #[default]
    EndState,
}

impl PeriodicTest {
    pub(super) fn is_end_state(&self) -> bool {
        *self == PeriodicTest::EndState
    }
}

/// The gap between a cycle's start and end states ([`PeriodicTest::EndState`]): the
/// journal position's change as a fraction of the clearance and, under a drive, the crank
/// speed's relative change. The velocity is left out: the trapezoidal rule carries the
/// stiff film mode as a step-to-step (−1)ⁿ ringing of the end velocities that moves no
/// position (README "Cycle cost"), and on the bundled engine study the next cycle's change
/// followed the position gap (ratio 0.97–0.99) while the velocity gap, ringing included,
/// ran up to 17× larger.
fn end_state_gap(start: ([f64; 2], f64), end: ([f64; 2], f64), clearance_m: f64) -> f64 {
    let ((q0, w0), (q1, w1)) = (start, end);
    ((q1[0] - q0[0]).hypot(q1[1] - q0[1]) / clearance_m).max(((w1 - w0) / w0).abs())
}

/// [`PeriodicTest::EndState`] over a run's cycles: the previous cycle's start-to-end gap,
/// from which the next cycle's sensitivity G is measured (see [`PeriodicTest`]).
pub(super) struct EndStateTest {
    /// The test applies: `end_state` asked for, and no injector state of its own.
    applies: bool,
    /// The last cycle's gap ([`end_state_gap`]; ∞ before the first).
    last_gap: f64,
}

impl EndStateTest {
    pub(super) fn new(settings: &CycleSettings) -> Self {
        EndStateTest { applies: settings.periodic_test == PeriodicTest::EndState && !settings.periodic_injection, last_gap: f64::INFINITY }
    }

    /// Takes a cycle that started at `start` and ended at `end` (position, crank speed), its
    /// change from the cycle before being `change`; `film_state`: the film carries a state of
    /// its own (JFO's content), which keeps the repeated-cycle test. Whether the cycle's
    /// successor would repeat it within `periodic_tol`.
    pub(super) fn repeats(&mut self, start: ([f64; 2], f64), end: ([f64; 2], f64), change: f64, film_state: bool, settings: &CycleSettings, clearance_m: f64) -> bool {
        let gap = end_state_gap(start, end, clearance_m);
        let last_gap = std::mem::replace(&mut self.last_gap, gap);
        if !self.applies || film_state {
            return false;
        }
        let sensitivity = change / last_gap;
        let trusted = !settings.state_switching || last_gap < 10.0 * settings.periodic_tol;
        trusted && sensitivity <= 2.0 && sensitivity.max(1.0) * gap < 0.8 * settings.periodic_tol
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The settling test: a run whose changes stall above 10 × periodic_tol ends (the JFO
    /// f R4 12 MPa sequence, 90×21, session 13); a geometric decrease at 0.9 per cycle, a
    /// decrease with setbacks (ice_chl's JFO film, session 13) and a stall near the tolerance
    /// do not.
    #[test]
    fn not_settling_only_when_the_changes_stop_falling() {
        let tol = 1e-3;
        let f_r4 = [5.985e-1, 4.830e-2, 4.859e-2, 2.709e-2, 2.463e-2, 2.212e-2, 3.952e-2, 3.821e-2, 2.009e-2, 5.071e-2, 5.102e-2, 5.965e-2, 4.132e-2];
        let first = (1..=f_r4.len()).find(|&n| not_settling(&f_r4[..n], tol).is_some());
        assert_eq!(first, Some(13), "the f R4 sequence stalls at its 13th change (cycle 14)");
        assert_eq!(not_settling(&f_r4, tol), Some((4.132e-2, 2.009e-2)), "recent best, and the best of the window before");
        let geometric: Vec<f64> = (0..30).map(|k| 0.5 * 0.9f64.powi(k)).collect();
        assert!((1..=30).all(|n| not_settling(&geometric[..n], tol).is_none()));
        let ice_chl = [0.74, 0.097, 0.046, 0.028, 0.017, 0.0115, 0.0067, 0.0056, 0.0036, 0.0048, 0.0029, 0.0067];
        assert!((1..=ice_chl.len()).all(|n| not_settling(&ice_chl[..n], tol).is_none()));
        let near_tol = [0.5, 0.1, 0.01, 5e-3, 6e-3, 5e-3, 7e-3, 6e-3, 5e-3, 8e-3, 6e-3];
        assert!(not_settling(&near_tol, tol).is_none(), "changes within 10 × periodic_tol are left to run");
    }

    /// Periods three and four end the run as [`CycleError::Subharmonic`] once k consecutive
    /// cycles repeat the one k before (the `g R4 8 MPa` sequence of period three, session 14);
    /// period two stays [`CycleError::PeriodTwo`]; a period-three oscillation that still
    /// decays fast enough to pass in the cycles left, and a plain geometric approach, are
    /// left to run.
    #[test]
    fn periods_three_and_four_end_the_run_as_subharmonics() {
        let s = CycleSettings::default();
        let dist = |a: &f64, b: &f64| (a - b).abs();
        // Scalar traces; `run` pushes them and returns the first verdict.
        let run = |traces: &[f64]| -> (usize, Result<bool, CycleError>) {
            let mut p = Periodicity::new();
            for (i, t) in traces.iter().enumerate() {
                match p.push(*t, i + 1, &s, dist) {
                    Ok(false) => continue,
                    r => return (i + 1, r),
                }
            }
            (traces.len(), Ok(false))
        };
        // Period three: the orbit cycles through three states 5e-3…1.5e-2 apart.
        let three: Vec<f64> = (0..30).map(|i| [0.0, 1.49e-2, 2.0e-2][i % 3] + if i == 0 { 0.4 } else { 0.0 }).collect();
        let (cycle, r) = run(&three);
        assert!(matches!(r, Err(CycleError::Subharmonic { period: 3, .. })), "{r:?}");
        assert!(cycle <= 8, "found at cycle {cycle}");
        let msg = r.unwrap_err().to_string();
        assert!(msg.starts_with("orbit has period three cycles after") && msg.contains("cycles three apart repeat within"), "{msg}");
        // Period four that is not period two: four distinct states.
        let four: Vec<f64> = (0..30).map(|i| [0.0, 1.0e-2, 2.5e-2, 1.2e-2][i % 4]).collect();
        assert!(matches!(run(&four).1, Err(CycleError::Subharmonic { period: 4, .. })));
        // Period two stays period two (it also repeats every fourth cycle).
        let two: Vec<f64> = (0..30).map(|i| [0.0, 5.1e-3][i % 2]).collect();
        assert!(matches!(run(&two).1, Err(CycleError::PeriodTwo { .. })));
        // A period-three oscillation decaying 0.3× per period passes `periodic_tol` in time.
        let decaying: Vec<f64> = (0..30).map(|i| [0.0, 1.0, -1.0][i % 3] * 2e-2 * 0.3f64.powi(i as i32 / 3)).collect();
        let (_, r) = run(&decaying);
        assert!(matches!(r, Ok(true)), "{r:?}");
        // A geometric approach is periodic, never a subharmonic.
        let geometric: Vec<f64> = (0..30).map(|i| 0.5 * 0.5f64.powi(i)).collect();
        assert!(matches!(run(&geometric).1, Ok(true)));
    }

    /// A slowly decaying subharmonic that the cycle budget still resolves is not failed as
    /// period two; a stalled one, or one too slow for the cycles left, is.
    #[test]
    fn period_two_only_when_the_change_would_not_pass_in_time() {
        let s = CycleSettings::default();
        assert_eq!((s.periodic_tol, s.max_cycles), (1e-3, 30));
        // r = −0.9 at 5e-3: 15.3 more cycles; 24 left at cycle 6, 10 left at cycle 20.
        assert!(!period_two_stalled(5e-3, 5e-3 / 0.9, 6, &s));
        assert!(period_two_stalled(5e-3, 5e-3 / 0.9, 20, &s));
        // r = −0.99: 160 more cycles.
        assert!(period_two_stalled(5e-3, 5e-3 / 0.99, 6, &s));
        // Not falling (the bundled g R4 8 MPa), or rising.
        assert!(period_two_stalled(5.104e-3, 5.104e-3, 6, &s));
        assert!(period_two_stalled(5.2e-3, 5.1e-3, 6, &s));
    }
}
