//! Injection pressure rules: the pressure of each orifice row as a function of the
//! machine state (thesis §4.2, §5.1.5, §6.1.2 Table 6.2, §6.2.2 Fig. 6.20).
//!
//! When the injector dynamics are not simulated ("uncoupled" solution, §5.1.5), the
//! injection pressure `P_inj(θc)` entering the modified Reynolds equation (Eq. 4.1) is
//! prescribed by a rule. When they are simulated (§6.2.3), the same rule supplies the
//! square drive signal of the injector (0/200 V for the piezo stack) and its rail
//! (supply) pressure, see [`InjectionRule::injector_drive`].
//!
//! Rules (serde form, `kind` tag, pressures in **MPa** in study files, Pa in code):
//!
//! | kind | meaning |
//! |---|---|
//! | `none` | no injection, `P = 0` (conventional hydrodynamic lubrication, CHL) |
//! | `constant` | `P = p_mpa` for all θc (Table 6.2 case (a)) |
//! | `crank_window` | `P_high` inside any of the crank-angle windows, `P_low` outside |
//! | `attitude_window` | `P_high` while the journal attitude angle φ is in the window |
//! | `table` | periodic piecewise-linear `P(θc)` |
//! | `preset` | thesis rules `R1`–`R4` (Fig. 6.20) and compressor cases of Table 6.2 |
//!
//! Presets (θc crank angle within the cycle, φ attitude angle, all bounds inclusive as in
//! the thesis's "320 ≤ θc ≤ 420"):
//! * `R1`: `P_high` for 320° ≤ θc ≤ 420°, `P_low` elsewhere (Fig. 6.20a; 720° cycle).
//! * `R2`: `P_high` for 270° ≤ θc ≤ 540°, zero elsewhere (Fig. 6.20b).
//! * `R3`: `P_high` for 540° ≤ θc ≤ 720°, zero elsewhere (Fig. 6.20c).
//! * `R4`: `P_high` while 180° ≤ φ ≤ 270° (journal centre in the third quadrant), zero
//!   elsewhere: Fig. 6.20d draws only the levels 0 and `P_high` and the text says oil "is
//!   injected at P_injH when" φ is in the third quadrant. An optional `p_low_mpa`
//!   overrides the zero.
//! * `HRC`: compressor rule of Table 6.2, `P_high` for 140° ≤ θc ≤ 190°, `P_low` elsewhere
//!   (360° cycle), with user pressures.
//! * `HRC-a`, `HRC-b`, `HRC-c`, `HRC-d1`, `HRC-d2`, `HRC-e1`, `HRC-e2`: the orifice rows
//!   of Table 6.2 with the table's pressures (see [`table_6_2`]).

use serde::{Deserialize, Serialize};
use thiserror::Error;

const MPA: f64 = 1.0e6;

/// Machine state a rule may depend on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleInput {
    /// Crank angle θc [deg]; any value, reduced modulo `cycle_deg`.
    pub crank_deg: f64,
    /// Length of the machine cycle [deg]: 360 (compressor, 2-stroke) or 720 (4-stroke ICE).
    pub cycle_deg: f64,
    /// Journal attitude angle φ in the bearing frame [deg]; reduced modulo 360.
    pub attitude_deg: f64,
    /// Time [s]; not used by the thesis rules, kept for time-based rules.
    pub time_s: f64,
}

impl RuleInput {
    /// Input for a crank-angle rule (attitude and time irrelevant).
    pub fn crank(crank_deg: f64, cycle_deg: f64) -> Self {
        Self { crank_deg, cycle_deg, attitude_deg: 0.0, time_s: 0.0 }
    }
}

/// Named thesis presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PresetName {
    /// Fig. 6.20a: `P_high` for 320° ≤ θc ≤ 420°, `P_low` elsewhere (720° cycle).
    R1,
    /// Fig. 6.20b: `P_high` for 270° ≤ θc ≤ 540°, zero elsewhere.
    R2,
    /// Fig. 6.20c: `P_high` for 540° ≤ θc ≤ 720°, zero elsewhere.
    R3,
    /// Fig. 6.20d: `P_high` while the attitude angle 180° ≤ φ ≤ 270°, zero elsewhere.
    R4,
    /// Table 6.2 generic two-level rule, 140°–190°, user pressures.
    #[serde(rename = "HRC")]
    Hrc,
    /// Table 6.2 case (a): constant 2.0 MPa (orifice at 180°).
    #[serde(rename = "HRC-a")]
    HrcA,
    /// Table 6.2 case (b): 3.0 MPa for 140°–190°, 1.8 MPa elsewhere (orifice at 180°).
    #[serde(rename = "HRC-b")]
    HrcB,
    /// Table 6.2 case (c): 3.0 MPa for 140°–190°, 1.8 MPa elsewhere (orifice at 165°).
    #[serde(rename = "HRC-c")]
    HrcC,
    /// Table 6.2 case (d), first row: 2.8 MPa for 140°–190°, 1.0 MPa elsewhere (orifice
    /// at 150°).
    #[serde(rename = "HRC-d1")]
    HrcD1,
    /// Table 6.2 case (d), second row: 2.8 MPa for 140°–190°, 1.0 MPa elsewhere (orifice
    /// at 180°).
    #[serde(rename = "HRC-d2")]
    HrcD2,
    /// Table 6.2 case (e), first row: constant 1.2 MPa (orifice at 180°).
    #[serde(rename = "HRC-e1")]
    HrcE1,
    /// Table 6.2 case (e), second row: 2.8 MPa for 140°–190°, 1.2 MPa elsewhere (orifice
    /// at 225°).
    #[serde(rename = "HRC-e2")]
    HrcE2,
}

impl PresetName {
    /// Name as written in study files (`R1`, `HRC-b`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            PresetName::R1 => "R1",
            PresetName::R2 => "R2",
            PresetName::R3 => "R3",
            PresetName::R4 => "R4",
            PresetName::Hrc => "HRC",
            PresetName::HrcA => "HRC-a",
            PresetName::HrcB => "HRC-b",
            PresetName::HrcC => "HRC-c",
            PresetName::HrcD1 => "HRC-d1",
            PresetName::HrcD2 => "HRC-d2",
            PresetName::HrcE1 => "HRC-e1",
            PresetName::HrcE2 => "HRC-e2",
        }
    }

    /// Table 6.2 pressures `(p_high_mpa, p_low_mpa)` for the named compressor rows.
    fn table_pressures_mpa(self) -> Option<(f64, f64)> {
        match self {
            PresetName::HrcA => Some((2.0, 2.0)),
            PresetName::HrcB | PresetName::HrcC => Some((3.0, 1.8)),
            PresetName::HrcD1 | PresetName::HrcD2 => Some((2.8, 1.0)),
            PresetName::HrcE1 => Some((1.2, 1.2)),
            PresetName::HrcE2 => Some((2.8, 1.2)),
            _ => None,
        }
    }
}

/// One injection pressure rule. Pressures in MPa (study-file readability); evaluate with
/// [`InjectionRule::pressure_pa`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum InjectionRule {
    /// No injection (conventional bearing).
    None,
    /// Constant injection pressure.
    Constant {
        /// Injection pressure [MPa].
        p_mpa: f64,
    },
    /// `p_high_mpa` while θc is inside any window `[start, end]` (inclusive; `start > end`
    /// wraps through the cycle end), `p_low_mpa` outside.
    CrankWindow {
        /// Pressure inside the windows [MPa].
        p_high_mpa: f64,
        /// Pressure outside the windows [MPa] (default 0).
        #[serde(default)]
        p_low_mpa: f64,
        /// Crank-angle windows `[start, end]` [deg], within `[0, cycle]`.
        windows_deg: Vec<[f64; 2]>,
    },
    /// `p_high_mpa` while the attitude angle φ is inside `window_deg` (inclusive, may wrap
    /// through 360°), `p_low_mpa` outside.
    AttitudeWindow {
        /// Pressure inside the window [MPa].
        p_high_mpa: f64,
        /// Pressure outside the window [MPa] (default 0).
        #[serde(default)]
        p_low_mpa: f64,
        /// Attitude-angle window `[start, end]` [deg], within `[0, 360]`.
        window_deg: [f64; 2],
    },
    /// Periodic piecewise-linear table over crank angle: points `(crank_deg[i], p_mpa[i])`,
    /// strictly increasing angles within `[0, cycle]`; between the last and the first
    /// point the table wraps through the cycle end.
    Table {
        /// Crank angles of the points [deg], strictly increasing.
        crank_deg: Vec<f64>,
        /// Pressures at the points [MPa], ≥ 0.
        p_mpa: Vec<f64>,
    },
    /// Named thesis rule. `R1` and `HRC` need both pressures; `R2`–`R4` need `p_high_mpa`
    /// (`p_low_mpa` defaults to 0); `HRC-a`… take Table 6.2 values unless overridden.
    Preset {
        /// Which thesis rule.
        name: PresetName,
        /// High (in-window) pressure [MPa]; `None` takes the preset's own value.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p_high_mpa: Option<f64>,
        /// Low (out-of-window) pressure [MPa]; `None` takes the preset's own value (0 for
        /// `R2`–`R4`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p_low_mpa: Option<f64>,
    },
}

/// Square drive and rail pressure for an injector synchronised with a rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InjectorDrive {
    /// Piezo voltage on (injector open) — the square signal `S_T` of Eq. 4.24.
    pub open: bool,
    /// Rail (supply) pressure `P_s` [Pa] the injector should see.
    pub p_supply_pa: f64,
}

/// Validation errors; each names the field, the offending value and the allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RuleError {
    /// A pressure is negative or not finite.
    #[error("{field} = {value} MPa: must be finite and >= 0")]
    BadPressure {
        /// Field name.
        field: &'static str,
        /// Offending pressure [MPa].
        value: f64,
    },
    /// A two-level rule whose high pressure does not exceed its low one.
    #[error("p_high_mpa = {high} must exceed p_low_mpa = {low}")]
    HighNotAboveLow {
        /// High pressure [MPa].
        high: f64,
        /// Low pressure [MPa].
        low: f64,
    },
    /// An angle outside `[0, max]`.
    #[error("{field} = {value} deg: must lie in [0, {max}]")]
    AngleOutOfRange {
        /// Field name.
        field: &'static str,
        /// Offending angle [deg].
        value: f64,
        /// Largest allowed angle [deg] (the cycle, or 360 for attitude).
        max: f64,
    },
    /// A list that must not be empty is.
    #[error("{field}: at least one entry required")]
    Empty {
        /// Field name.
        field: &'static str,
    },
    /// A table's angle and pressure lists differ in length.
    #[error("table: crank_deg has {angles} points but p_mpa has {pressures}")]
    TableLength {
        /// Number of angles.
        angles: usize,
        /// Number of pressures.
        pressures: usize,
    },
    /// A table's angles are not strictly increasing.
    #[error("table: crank_deg[{index}] = {value} must be > crank_deg[{prev_index}] = {prev} (strictly increasing)")]
    TableNotSorted {
        /// Index of the offending angle.
        index: usize,
        /// Offending angle [deg].
        value: f64,
        /// Index of the preceding angle.
        prev_index: usize,
        /// Preceding angle [deg].
        prev: f64,
    },
    /// A table spans a whole cycle or more.
    #[error("table: crank_deg spans {span} deg, must be < cycle_deg = {cycle} (last point wraps to the first)")]
    TableSpan {
        /// Last minus first angle [deg].
        span: f64,
        /// Machine cycle [deg].
        cycle: f64,
    },
    /// A machine cycle other than 360° or 720°.
    #[error("cycle_deg = {value}: must be 360 or 720")]
    BadCycle {
        /// Offending cycle length [deg].
        value: f64,
    },
    /// A preset lacks a pressure it needs.
    #[error("preset {name}: {field} is required")]
    MissingPressure {
        /// Preset name (`R1`, `HRC`, …).
        name: &'static str,
        /// The missing field (`p_high_mpa` or `p_low_mpa`).
        field: &'static str,
    },
}

/// Largest cycle any rule may refer to (4-stroke ICE).
const MAX_CYCLE_DEG: f64 = 720.0;

/// Share of the attitude arc from `from_deg` over `d_deg` (signed, |d| ≤ 180) inside the
/// inclusive window `[a, b]` (degrees, may wrap through 0); a point (`d_deg` below 10⁻⁹°)
/// counts as [`in_window`].
pub fn arc_share_in_window(from_deg: f64, d_deg: f64, a: f64, b: f64) -> f64 {
    if d_deg.abs() < 1e-9 {
        return if in_window(from_deg + d_deg, a, b, 360.0) { 1.0 } else { 0.0 };
    }
    if (b - a).abs() >= 360.0 - 1e-9 {
        return 1.0;
    }
    let lo = (from_deg.min(from_deg + d_deg)).rem_euclid(360.0);
    let hi = lo + d_deg.abs();
    let (wa, wb) = {
        let wa = a.rem_euclid(360.0);
        let wb = if (b - 360.0).abs() < 1e-9 { 360.0 } else { b.rem_euclid(360.0) };
        if wb >= wa { (wa, wb) } else { (wa, wb + 360.0) }
    };
    // The arc lies within [0, 540); the window's copies one turn down and up cover it.
    let inside: f64 = [-360.0, 0.0, 360.0].iter().map(|k| (hi.min(wb + k) - lo.max(wa + k)).max(0.0)).sum();
    (inside / d_deg.abs()).clamp(0.0, 1.0)
}

/// True when `x` lies in the inclusive window `[a, b]` of a periodic axis of length
/// `period`; `a > b` means the window wraps through the period end. A window covering the
/// whole period (`b - a == period`) is always true.
pub fn in_window(x: f64, a: f64, b: f64, period: f64) -> bool {
    // Small slack so that e.g. 420.0000000001 from accumulated time stepping still counts
    // as the inclusive boundary 420.
    const EPS: f64 = 1e-9;
    if (b - a).abs() >= period - EPS {
        return true;
    }
    let x = x.rem_euclid(period);
    let a_r = a.rem_euclid(period);
    let b_r = if (b - period).abs() < EPS { period } else { b.rem_euclid(period) };
    let hit = |x: f64| {
        if a_r <= b_r { x >= a_r - EPS && x <= b_r + EPS } else { x >= a_r - EPS || x <= b_r + EPS }
    };
    // A bound at exactly the period end also matches x = 0 (same angle).
    hit(x) || (x < EPS && hit(period))
}

fn check_p(field: &'static str, v: f64) -> Result<(), RuleError> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(RuleError::BadPressure { field, value: v }) }
}

fn check_angle(field: &'static str, v: f64, max: f64) -> Result<(), RuleError> {
    if v.is_finite() && (0.0..=max).contains(&v) { Ok(()) } else { Err(RuleError::AngleOutOfRange { field, value: v, max }) }
}

impl InjectionRule {
    /// R1 (Fig. 6.20a): `p_high_mpa` for 320° ≤ θc ≤ 420°, `p_low_mpa` elsewhere.
    pub fn r1(p_high_mpa: f64, p_low_mpa: f64) -> Self {
        Self::Preset { name: PresetName::R1, p_high_mpa: Some(p_high_mpa), p_low_mpa: Some(p_low_mpa) }
    }
    /// R2 (Fig. 6.20b): `p_high_mpa` for 270° ≤ θc ≤ 540°, zero elsewhere.
    pub fn r2(p_high_mpa: f64) -> Self {
        Self::Preset { name: PresetName::R2, p_high_mpa: Some(p_high_mpa), p_low_mpa: None }
    }
    /// R3 (Fig. 6.20c): `p_high_mpa` for 540° ≤ θc ≤ 720°, zero elsewhere.
    pub fn r3(p_high_mpa: f64) -> Self {
        Self::Preset { name: PresetName::R3, p_high_mpa: Some(p_high_mpa), p_low_mpa: None }
    }
    /// R4 (Fig. 6.20d): `p_high_mpa` while 180° ≤ φ ≤ 270°, zero elsewhere.
    pub fn r4(p_high_mpa: f64) -> Self {
        Self::Preset { name: PresetName::R4, p_high_mpa: Some(p_high_mpa), p_low_mpa: None }
    }
    /// Table 6.2 compressor rule: `p_high_mpa` for 140° ≤ θc ≤ 190°, `p_low_mpa` elsewhere.
    pub fn hrc(p_high_mpa: f64, p_low_mpa: f64) -> Self {
        Self::Preset { name: PresetName::Hrc, p_high_mpa: Some(p_high_mpa), p_low_mpa: Some(p_low_mpa) }
    }
    /// A named preset with the thesis's own pressures (only the Table 6.2 rows have them).
    pub fn preset(name: PresetName) -> Self {
        Self::Preset { name, p_high_mpa: None, p_low_mpa: None }
    }

    /// Thesis name of the rule (`R1`…`R4`, `HRC-b`, `constant`, `none`, …).
    pub fn label(&self) -> &'static str {
        match self {
            InjectionRule::None => "none",
            InjectionRule::Constant { .. } => "constant",
            InjectionRule::CrankWindow { .. } => "crank_window",
            InjectionRule::AttitudeWindow { .. } => "attitude_window",
            InjectionRule::Table { .. } => "table",
            InjectionRule::Preset { name, .. } => name.as_str(),
        }
    }

    /// Expand a preset into its primitive rule (with resolved pressures); primitives are
    /// returned unchanged. Errors when a required pressure is missing.
    pub fn resolve(&self) -> Result<InjectionRule, RuleError> {
        let InjectionRule::Preset { name, p_high_mpa, p_low_mpa } = self else {
            return Ok(self.clone());
        };
        let name = *name;
        let need = |v: Option<f64>, field: &'static str| v.ok_or(RuleError::MissingPressure { name: name.as_str(), field });
        let crank = |hi: f64, lo: f64, a: f64, b: f64| InjectionRule::CrankWindow { p_high_mpa: hi, p_low_mpa: lo, windows_deg: vec![[a, b]] };
        Ok(match name {
            PresetName::R1 => crank(need(*p_high_mpa, "p_high_mpa")?, need(*p_low_mpa, "p_low_mpa")?, 320.0, 420.0),
            PresetName::R2 => crank(need(*p_high_mpa, "p_high_mpa")?, p_low_mpa.unwrap_or(0.0), 270.0, 540.0),
            PresetName::R3 => crank(need(*p_high_mpa, "p_high_mpa")?, p_low_mpa.unwrap_or(0.0), 540.0, 720.0),
            PresetName::R4 => InjectionRule::AttitudeWindow { p_high_mpa: need(*p_high_mpa, "p_high_mpa")?, p_low_mpa: p_low_mpa.unwrap_or(0.0), window_deg: [180.0, 270.0] },
            PresetName::Hrc => crank(need(*p_high_mpa, "p_high_mpa")?, need(*p_low_mpa, "p_low_mpa")?, 140.0, 190.0),
            _ => {
                let (hi, lo) = name.table_pressures_mpa().expect("HRC rows have table pressures");
                let (hi, lo) = (p_high_mpa.unwrap_or(hi), p_low_mpa.unwrap_or(lo));
                if hi == lo { InjectionRule::Constant { p_mpa: hi } } else { crank(hi, lo, 140.0, 190.0) }
            }
        })
    }

    /// Intrinsic checks: pressures finite and ≥ 0, `p_high > p_low` for two-level rules,
    /// angles within [0, 720] (crank) / [0, 360] (attitude), table sorted. Use
    /// [`validate_for_cycle`](Self::validate_for_cycle) to also check against the machine cycle.
    pub fn validate(&self) -> Result<(), RuleError> {
        self.validate_impl(MAX_CYCLE_DEG)
    }

    /// [`validate`](Self::validate) plus crank angles within `[0, cycle_deg]`.
    pub fn validate_for_cycle(&self, cycle_deg: f64) -> Result<(), RuleError> {
        if cycle_deg != 360.0 && cycle_deg != 720.0 {
            return Err(RuleError::BadCycle { value: cycle_deg });
        }
        self.validate_impl(cycle_deg)
    }

    fn validate_impl(&self, cycle: f64) -> Result<(), RuleError> {
        match self.resolve()? {
            InjectionRule::None => Ok(()),
            InjectionRule::Constant { p_mpa } => check_p("p_mpa", p_mpa),
            InjectionRule::CrankWindow { p_high_mpa, p_low_mpa, windows_deg } => {
                check_p("p_high_mpa", p_high_mpa)?;
                check_p("p_low_mpa", p_low_mpa)?;
                if p_high_mpa <= p_low_mpa {
                    return Err(RuleError::HighNotAboveLow { high: p_high_mpa, low: p_low_mpa });
                }
                if windows_deg.is_empty() {
                    return Err(RuleError::Empty { field: "windows_deg" });
                }
                for [a, b] in windows_deg {
                    check_angle("windows_deg start", a, cycle)?;
                    check_angle("windows_deg end", b, cycle)?;
                }
                Ok(())
            }
            InjectionRule::AttitudeWindow { p_high_mpa, p_low_mpa, window_deg: [a, b] } => {
                check_p("p_high_mpa", p_high_mpa)?;
                check_p("p_low_mpa", p_low_mpa)?;
                if p_high_mpa <= p_low_mpa {
                    return Err(RuleError::HighNotAboveLow { high: p_high_mpa, low: p_low_mpa });
                }
                check_angle("window_deg start", a, 360.0)?;
                check_angle("window_deg end", b, 360.0)
            }
            InjectionRule::Table { crank_deg, p_mpa } => {
                if crank_deg.is_empty() {
                    return Err(RuleError::Empty { field: "crank_deg" });
                }
                if crank_deg.len() != p_mpa.len() {
                    return Err(RuleError::TableLength { angles: crank_deg.len(), pressures: p_mpa.len() });
                }
                for (i, &a) in crank_deg.iter().enumerate() {
                    check_angle("crank_deg", a, cycle)?;
                    if i > 0 && a <= crank_deg[i - 1] {
                        return Err(RuleError::TableNotSorted { index: i, value: a, prev_index: i - 1, prev: crank_deg[i - 1] });
                    }
                }
                let span = crank_deg[crank_deg.len() - 1] - crank_deg[0];
                if span >= cycle {
                    return Err(RuleError::TableSpan { span, cycle });
                }
                p_mpa.iter().try_for_each(|&p| check_p("p_mpa", p))
            }
            InjectionRule::Preset { .. } => unreachable!("resolved"),
        }
    }

    /// `(level [MPa], is_high)` of the rule at `input`; invalid rules (missing preset
    /// pressure) evaluate to zero — call [`validate`](Self::validate) first.
    fn eval_mpa(&self, input: &RuleInput) -> (f64, bool) {
        match self {
            InjectionRule::None => (0.0, false),
            InjectionRule::Constant { p_mpa } => (*p_mpa, *p_mpa > 0.0),
            InjectionRule::CrankWindow { p_high_mpa, p_low_mpa, windows_deg } => {
                let hit = windows_deg.iter().any(|&[a, b]| in_window(input.crank_deg, a, b, input.cycle_deg));
                if hit { (*p_high_mpa, true) } else { (*p_low_mpa, false) }
            }
            InjectionRule::AttitudeWindow { p_high_mpa, p_low_mpa, window_deg: [a, b] } => {
                if in_window(input.attitude_deg, *a, *b, 360.0) {
                    (*p_high_mpa, true)
                } else {
                    (*p_low_mpa, false)
                }
            }
            InjectionRule::Table { crank_deg, p_mpa } => {
                let p = table_periodic(crank_deg, p_mpa, input.crank_deg, input.cycle_deg);
                let pmax = p_mpa.iter().cloned().fold(0.0, f64::max);
                (p, p > 0.0 && p >= pmax)
            }
            InjectionRule::Preset { .. } => match self.resolve() {
                Ok(r) => r.eval_mpa(input),
                Err(_) => (0.0, false),
            },
        }
    }

    /// Injection pressure [Pa] prescribed at `input`.
    pub fn pressure_pa(&self, input: &RuleInput) -> f64 {
        self.eval_mpa(input).0 * MPA
    }

    /// Mean injection pressure [Pa] over a time step along which the attitude angle moves
    /// linearly from `attitude_from_deg` to `input.attitude_deg` (the shorter way round):
    /// for an attitude window, `P_low` plus `P_high − P_low` times the fraction of that arc
    /// inside the window; every other rule as [`pressure_pa`](Self::pressure_pa) at
    /// `input`. A window sampled at one point per step switches on a whole step or none, so
    /// the pressure is a discontinuous function of the orbit, and an orbit that crosses the
    /// window's edge near a step end flips the next cycle's switching step (R4 candidates
    /// that never repeated to `periodic_tol`, issue #15). The arc mean is continuous in the
    /// states, and exact for the window's time share where the attitude is linear in time.
    pub fn step_mean_pressure_pa(&self, input: &RuleInput, attitude_from_deg: f64) -> f64 {
        // Resolved once: this runs at every film solve of a step.
        match self.resolve() {
            Ok(InjectionRule::AttitudeWindow { p_high_mpa, p_low_mpa, window_deg: [a, b] }) => {
                let to = input.attitude_deg;
                let d = (to - attitude_from_deg + 180.0).rem_euclid(360.0) - 180.0;
                let share = arc_share_in_window(to - d, d, a, b);
                (p_low_mpa + share * (p_high_mpa - p_low_mpa)) * MPA
            }
            Ok(r) => r.pressure_pa(input),
            // As `pressure_pa` evaluates an invalid rule.
            Err(_) => 0.0,
        }
    }

    /// Square signal: true inside the `P_high` window (for `constant`, whenever the pressure
    /// is positive; for `table`, where the table reaches its maximum).
    pub fn is_high(&self, input: &RuleInput) -> bool {
        self.eval_mpa(input).1
    }

    /// Thesis crank angles θc [deg] at which the prescribed pressure jumps or kinks: the
    /// edges of crank windows and the points of a table. Empty for constant, attitude-window
    /// (state-dependent: no known angle) and invalid rules. The adaptive cycle ends a step on
    /// each (`crate::cycle::Steps::Adaptive`).
    pub fn events_deg(&self) -> Vec<f64> {
        let r = match self {
            InjectionRule::Preset { .. } => match self.resolve() {
                Ok(r) => r,
                Err(_) => return vec![],
            },
            r => r.clone(),
        };
        match r {
            InjectionRule::CrankWindow { windows_deg, .. } => windows_deg.iter().flatten().copied().collect(),
            InjectionRule::Table { crank_deg, .. } => crank_deg,
            _ => vec![],
        }
    }

    /// Whether the prescribed pressure is piecewise constant — it only jumps between levels
    /// (none, constant, crank and attitude windows, and the presets built of them) — so that
    /// a change between two steps is a jump; false for tables (piecewise linear) and
    /// invalid rules. Cycle means take such jumps at their right limits
    /// (`crate::cycle::CycleResult::cycle_mean`).
    pub fn is_piecewise_constant(&self) -> bool {
        !matches!(self.resolve(), Ok(InjectionRule::Table { .. }) | Err(_))
    }

    /// Whether the rule switches on the journal's own state (attitude windows, `R4`): its
    /// pressure jumps where the orbit crosses the window's edge, so a small change of the
    /// orbit can move a switch and change the next cycle by much more
    /// (`crate::cycle::CycleSettings::state_switching`).
    pub fn switches_on_journal(&self) -> bool {
        matches!(self.resolve(), Ok(InjectionRule::AttitudeWindow { .. }))
    }

    /// Difference between the rule's two levels [Pa]: `P_high − P_low` of a window, the
    /// pressure of `constant`; ∞ for `none` and tables (no level to switch between).
    pub fn level_step_pa(&self) -> f64 {
        match self.resolve() {
            Ok(InjectionRule::CrankWindow { p_high_mpa, p_low_mpa, .. } | InjectionRule::AttitudeWindow { p_high_mpa, p_low_mpa, .. }) => (p_high_mpa - p_low_mpa).abs() * MPA,
            Ok(InjectionRule::Constant { p_mpa }) if p_mpa > 0.0 => p_mpa * MPA,
            _ => f64::INFINITY,
        }
    }

    /// Highest pressure the rule can prescribe [Pa] (rail pressure sizing).
    pub fn max_pressure_pa(&self) -> f64 {
        let r = match self.resolve() {
            Ok(r) => r,
            Err(_) => return 0.0,
        };
        MPA * match r {
            InjectionRule::None => 0.0,
            InjectionRule::Constant { p_mpa } => p_mpa,
            InjectionRule::CrankWindow { p_high_mpa, p_low_mpa, .. } | InjectionRule::AttitudeWindow { p_high_mpa, p_low_mpa, .. } => p_high_mpa.max(p_low_mpa),
            InjectionRule::Table { p_mpa, .. } => p_mpa.iter().cloned().fold(0.0, f64::max),
            InjectionRule::Preset { .. } => 0.0,
        }
    }

    /// Drive for an injector realising this rule. The piezo injector (§4.2.1) is an on/off
    /// device, so a level is realised by opening the needle (`open`, the 200 V square
    /// signal) onto a rail at that level: where the rule pressure is positive the injector
    /// is open with `P_s` = rule pressure; where it is zero the injector is closed and the
    /// rail is kept at the rule's maximum (so the next opening starts pressurised).
    /// For R1 this means the injector is open all cycle with the rail switching
    /// between `P_low` and `P_high` — the thesis does not say how R1's two levels were
    /// produced with a 0/200 V drive; this is our reading.
    pub fn injector_drive(&self, input: &RuleInput) -> InjectorDrive {
        let p = self.pressure_pa(input);
        if p > 0.0 { InjectorDrive { open: true, p_supply_pa: p } } else { InjectorDrive { open: false, p_supply_pa: self.max_pressure_pa() } }
    }
}

/// Periodic linear interpolation; `xs` strictly increasing, span < `period`.
fn table_periodic(xs: &[f64], ys: &[f64], x: f64, period: f64) -> f64 {
    let n = xs.len();
    if n == 0 {
        return 0.0;
    }
    if n == 1 {
        return ys[0];
    }
    // Shift x into [xs[0], xs[0] + period).
    let x = xs[0] + (x - xs[0]).rem_euclid(period);
    let i = xs.partition_point(|&v| v <= x); // first index with xs[i] > x
    let (x0, y0, x1, y1) = if i >= n {
        (xs[n - 1], ys[n - 1], xs[0] + period, ys[0]) // wrap segment
    } else {
        (xs[i - 1], ys[i - 1], xs[i], ys[i])
    };
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// One orifice row of a Table 6.2 case: angular position Θo [deg] and its rule.
#[derive(Debug, Clone, PartialEq)]
pub struct OrificeRowRule {
    /// Angular position of the orifice row Θo [deg].
    pub theta_o_deg: f64,
    /// Injection rule of that row.
    pub rule: InjectionRule,
}

/// The hybrid compressor cases (a)–(e) of Table 6.2 (upper bearing, 360° cycle).
/// Returns `None` for an unknown case letter.
pub fn table_6_2(case: char) -> Option<Vec<OrificeRowRule>> {
    let row = |theta_o_deg: f64, name| OrificeRowRule { theta_o_deg, rule: InjectionRule::preset(name) };
    Some(match case {
        'a' => vec![row(180.0, PresetName::HrcA)],
        'b' => vec![row(180.0, PresetName::HrcB)],
        'c' => vec![row(165.0, PresetName::HrcC)],
        'd' => vec![row(150.0, PresetName::HrcD1), row(180.0, PresetName::HrcD2)],
        'e' => vec![row(180.0, PresetName::HrcE1), row(225.0, PresetName::HrcE2)],
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_wraps_and_boundaries() {
        assert!(in_window(700.0, 690.0, 30.0, 720.0));
        assert!(in_window(10.0, 690.0, 30.0, 720.0));
        assert!(!in_window(40.0, 690.0, 30.0, 720.0));
        assert!(in_window(320.0, 320.0, 420.0, 720.0));
        assert!(in_window(420.0, 320.0, 420.0, 720.0));
        assert!(!in_window(420.001, 320.0, 420.0, 720.0));
        // 720 ≡ 0: R3's end bound also matches crank 0 and 720.
        assert!(in_window(0.0, 540.0, 720.0, 720.0));
        assert!(in_window(720.0, 540.0, 720.0, 720.0));
        assert!(in_window(1260.0, 540.0, 720.0, 720.0)); // 540 of 2nd cycle
    }

    #[test]
    fn attitude_arc_share_is_the_time_share_inside_the_window() {
        // R4's window [180, 270]: arcs entering, leaving, inside, outside, both directions.
        assert!((arc_share_in_window(170.0, 20.0, 180.0, 270.0) - 0.5).abs() < 1e-12);
        assert!((arc_share_in_window(190.0, -20.0, 180.0, 270.0) - 0.5).abs() < 1e-12);
        assert!((arc_share_in_window(260.0, 40.0, 180.0, 270.0) - 0.25).abs() < 1e-12);
        assert_eq!(arc_share_in_window(200.0, 30.0, 180.0, 270.0), 1.0);
        assert_eq!(arc_share_in_window(10.0, 30.0, 180.0, 270.0), 0.0);
        // Through 0° and a window wrapping through 0°.
        assert!((arc_share_in_window(350.0, 20.0, 0.0, 90.0) - 0.5).abs() < 1e-12);
        assert!((arc_share_in_window(350.0, 20.0, 300.0, 5.0) - 0.75).abs() < 1e-12);
        // A point is the inclusive window test; the share is continuous as the arc shrinks.
        assert_eq!(arc_share_in_window(180.0, 0.0, 180.0, 270.0), 1.0);
        assert!((arc_share_in_window(179.0, 1e-3, 180.0, 270.0)).abs() < 1e-12);
        let r = InjectionRule::r4(10.0);
        let at = |from: f64, to: f64| r.step_mean_pressure_pa(&RuleInput { crank_deg: 0.0, cycle_deg: 720.0, attitude_deg: to, time_s: 0.0 }, from);
        assert!((at(175.0, 185.0) - 5e6).abs() < 1e-6);
        // The shorter way round: 355° → 5° does not sweep the window.
        assert_eq!(at(355.0, 5.0), 0.0);
        // A crank rule ignores the arc.
        let r1 = InjectionRule::r1(10.0, 5.0);
        assert_eq!(r1.step_mean_pressure_pa(&RuleInput::crank(350.0, 720.0), 0.0), 10e6);
    }

    #[test]
    fn table_interp_periodic() {
        let xs = [90.0, 180.0, 270.0];
        let ys = [1.0, 3.0, 1.0];
        assert!((table_periodic(&xs, &ys, 135.0, 360.0) - 2.0).abs() < 1e-12);
        // wrap segment 270 → 450 (=90), both 1.0
        assert!((table_periodic(&xs, &ys, 0.0, 360.0) - 1.0).abs() < 1e-12);
        assert!((table_periodic(&xs, &ys, 180.0 + 360.0, 360.0) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn label_names() {
        assert_eq!(InjectionRule::r1(10.0, 5.0).label(), "R1");
        assert_eq!(InjectionRule::None.label(), "none");
        assert_eq!(InjectionRule::preset(PresetName::HrcE2).label(), "HRC-e2");
    }
}
