//! The `[hybrid]` section of a study: orifice layouts, rows and their rules, the supply
//! side (idle orifices, check valves, restrictors, the pump), and a candidate's design as
//! the `design` columns name it. Data only: the physics they select lives in `supply`,
//! `injection` and `injector`.

use super::*;

/// A layout: rows of orifice pairs at bearing angles (Table 6.4's cases).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutSpec {
    /// Layout name (the `layout` column).
    pub name: String,
    /// Bearing angle Θₒ of each row, degrees (Θ from +X in the sense of rotation).
    pub angles_deg: Vec<f64>,
}

/// A grid of rule presets × high pressures (e.g. R1–R4 × {6, 8, 10, 12} MPa).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleGrid {
    /// Rule presets, crossed with the pressures.
    pub presets: Vec<PresetName>,
    /// High injection levels, MPa.
    pub p_high_mpa: Vec<f64>,
    /// Low level for the presets that have one (R1, HRC); others inject nothing outside.
    #[serde(default)]
    pub p_low_mpa: f64,
}

/// A row with its own rule (Table 6.2's compressor cases).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RowSpec {
    /// Bearing angle Θₒ of the row, degrees.
    pub angle_deg: f64,
    /// The row's injection rule.
    pub rule: InjectionRule,
}

/// A named design whose rows carry their own rules.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    /// Design name (the `layout` column).
    pub name: String,
    /// `rows` explicitly, or `table_6_2 = "c"` for the thesis's compressor case.
    #[serde(default)]
    pub rows: Vec<RowSpec>,
    /// A thesis Table 6.2 compressor case (a–e) instead of `rows`.
    #[serde(default)]
    pub table_6_2: Option<char>,
}

/// Hybrid (orifice-fed) designs: each row is a pair of orifices symmetric across the width.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HybridSection {
    /// Axial land ratio āb: distance of the orifice centre from the edge over the width.
    pub land_ratio: f64,
    /// Orifice diameter, m.
    pub orifice_diameter_m: f64,
    /// Orifice (feed hole) length, m.
    pub orifice_length_m: f64,
    /// Run the conventional bearing too (needed for the power-saving columns). Default true.
    #[serde(default = "yes")]
    pub include_conventional: bool,
    /// Orifice layouts, crossed with the rules.
    #[serde(default)]
    pub layouts: Vec<LayoutSpec>,
    /// Explicit rules, crossed with `layouts`.
    #[serde(default)]
    pub rules: Vec<InjectionRule>,
    /// Preset × pressure grid, crossed with `layouts`.
    #[serde(default)]
    pub rule_grid: Option<RuleGrid>,
    /// Designs with per-row rules.
    #[serde(default)]
    pub cases: Vec<CaseSpec>,
    /// Injector dynamics feeding every row (thesis §4.2, §6.2.3); absent: the rule's
    /// pressure is applied directly. `{ model = "piezo" }`, `"piezo_simple"`, `"mechanical"`…
    #[serde(default)]
    pub injector: Option<crate::injector::InjectorSpec>,
    /// With an `injector`: crank angle, degrees, over which a row's film-and-orifice
    /// conductance b = ∂Q/∂P_inj is kept. 0 (the default) measures it at every step, one
    /// probe film solve per row; x > 0 measures it at the first step ending in each x°
    /// bucket of the cycle (bucket ⌊θ mod cycle / x⌋) and reuses it for the bucket's other
    /// steps (issue #15). The film's flow at the step (the other probe) is solved every step,
    /// so only the slope of the injector's linearised outflow law is held. Buckets are fixed
    /// in crank angle, so the decision repeats cycle after cycle and cannot keep an orbit
    /// from repeating (an earlier reuse judged by b's drift did). See the README ("Cycle
    /// cost") for what it saves and moves; 0 ≤ x ≤ 90.
    #[serde(default)]
    pub injector_conductance_refresh_deg: f64,
    /// Run each design both with prescribed pressures and with the injector (the
    /// thesis's Fig. 6.34–6.35 comparison). Default false: injector only.
    #[serde(default)]
    pub compare_prescribed: bool,
    /// What an orifice is while its rule gives no pressure (P ≤ 0): `closed` (default: ⊙ = 0,
    /// the conventional film, as the thesis's non-operating orifice), `drain` (a hole open
    /// to ambient) or `pocket` (a blind hole full of oil, no net flow).
    #[serde(default)]
    pub idle: Idle,
    /// A check valve in every supply line (default true): no orifice flows back (Q ≥ 0).
    /// Injector-fed designs model the line themselves and ignore it.
    #[serde(default = "yes")]
    pub check_valve: bool,
    /// Restrictor in series with each orifice (default none: the bare feed hole).
    #[serde(default)]
    pub restrictor: RestrictorSpec,
    /// The supply pump: `rail` or `variable`, and its efficiency.
    #[serde(default)]
    pub supply: SupplySpec,
}

/// Restrictor kinds of `[hybrid] restrictor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RestrictorKind {
    /// No restrictor: the bare feed hole (its Hagen–Poiseuille conductance is in the film).
    #[default]
    None,
    /// Laminar capillary: G_c = π d⁴/(128 μ l).
    Capillary,
    /// Sharp-edged orifice: Q = C_d A √(2 ΔP/ρ).
    Orifice,
    /// Constant-flow valve: Q = flow_lpm while the supply pressure allows it.
    ConstantFlow,
}

/// `[hybrid] restrictor = { kind = "capillary", diameter_m = …, length_m = … }`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestrictorSpec {
    /// Which restrictor (default none).
    #[serde(default)]
    pub kind: RestrictorKind,
    /// Capillary or orifice bore diameter, m.
    #[serde(default)]
    pub diameter_m: Option<f64>,
    /// Capillary length, m.
    #[serde(default)]
    pub length_m: Option<f64>,
    /// Sharp-edged orifice discharge coefficient C_d, dimensionless in (0, 1]; default 0.61
    /// (a sharp-edged orifice at high Reynolds number).
    #[serde(default)]
    pub discharge_coefficient: Option<f64>,
    /// Oil density for the sharp-edged orifice, kg/m³; default 860.
    #[serde(default)]
    pub density_kg_m3: Option<f64>,
    /// Constant-flow valve set flow per orifice, l/min.
    #[serde(default)]
    pub flow_lpm: Option<f64>,
    /// Capillary sizing by the design pressure ratio β = p_pocket/p_supply in (0, 1) against
    /// the concentric, non-rotating film at each orifice (with `length_m` or `diameter_m`:
    /// the other dimension follows). Classically ≈ 0.5 (Rowe).
    #[serde(default)]
    pub design_pressure_ratio: Option<f64>,
}

/// Default pump efficiency η of `[hybrid.supply]`: 0.85, a good positive-displacement
/// (gear or piston) pump at its design point.
pub const DEFAULT_PUMP_EFFICIENCY: f64 = 0.85;

fn default_pump_efficiency() -> f64 {
    DEFAULT_PUMP_EFFICIENCY
}

/// Supply kinds of `[hybrid.supply]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SupplyKind {
    /// One pump at the highest pressure any row asks for, throttled down to each row's
    /// P_inj: the pump delivers every row's flow at the rail pressure. Default.
    #[default]
    Rail,
    /// An ideal pump per row at its own instantaneous pressure.
    Variable,
}

/// `[hybrid.supply]`: the pump behind the orifices.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupplySpec {
    /// `rail` (default) or `variable`.
    #[serde(default)]
    pub kind: SupplyKind,
    /// Pump efficiency η in (0, 1]: pump power = ⟨Σ Q⁺ P_supply⟩/η. Default 0.85.
    #[serde(default = "default_pump_efficiency")]
    pub pump_efficiency: f64,
}

impl Default for SupplySpec {
    fn default() -> Self {
        SupplySpec { kind: SupplyKind::default(), pump_efficiency: DEFAULT_PUMP_EFFICIENCY }
    }
}

/// Default discharge coefficient of a sharp-edged orifice restrictor.
pub const DEFAULT_DISCHARGE_COEFFICIENT: f64 = 0.61;
/// Default oil density of a sharp-edged orifice restrictor, kg/m³.
pub const DEFAULT_DENSITY_KG_M3: f64 = 860.0;

impl RestrictorSpec {
    /// Checks that the kind has its dimensions and that they are in range; the error is
    /// (field, value, allowed range).
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        let f = |n: &str| format!("hybrid.restrictor.{n}");
        let pos = |n: &str, v: Option<f64>| -> Result<(), (String, String, String)> {
            match v {
                Some(x) if !(x > 0.0 && x.is_finite()) => Err((f(n), x.to_string(), format!("{n} > 0"))),
                _ => Ok(()),
            }
        };
        for (n, v) in [("diameter_m", self.diameter_m), ("length_m", self.length_m), ("density_kg_m3", self.density_kg_m3), ("flow_lpm", self.flow_lpm)] {
            pos(n, v)?;
        }
        if let Some(cd) = self.discharge_coefficient
            && !(cd > 0.0 && cd <= 1.0)
        {
            return Err((f("discharge_coefficient"), cd.to_string(), "0 < discharge_coefficient ≤ 1".into()));
        }
        if let Some(b) = self.design_pressure_ratio
            && !(b > 0.0 && b < 1.0)
        {
            return Err((f("design_pressure_ratio"), b.to_string(), "0 < design_pressure_ratio < 1".into()));
        }
        let missing = |n: &str, why: &str| Err((f(n), "(missing)".to_string(), why.to_string()));
        match self.kind {
            RestrictorKind::None => {
                if self.diameter_m.is_some() || self.length_m.is_some() || self.flow_lpm.is_some() || self.design_pressure_ratio.is_some() {
                    return Err((f("kind"), "\"none\"".into(), "\"capillary\", \"orifice\" or \"constant_flow\" when restrictor dimensions are given".into()));
                }
            }
            RestrictorKind::Capillary => match (self.design_pressure_ratio, self.diameter_m, self.length_m) {
                (None, Some(_), Some(_)) => {}
                (Some(_), Some(_), None) | (Some(_), None, Some(_)) => {}
                (Some(_), Some(_), Some(_)) => {
                    return Err((f("design_pressure_ratio"), self.design_pressure_ratio.unwrap_or(0.0).to_string(), "with one of diameter_m, length_m (β sizes the other), not both".into()));
                }
                (_, None, _) => return missing("diameter_m", "a capillary needs diameter_m > 0 and length_m > 0, or design_pressure_ratio with one of them"),
                (_, _, None) => return missing("length_m", "a capillary needs diameter_m > 0 and length_m > 0, or design_pressure_ratio with one of them"),
            },
            RestrictorKind::Orifice => {
                if self.diameter_m.is_none() {
                    return missing("diameter_m", "an orifice restrictor needs diameter_m > 0");
                }
                if self.design_pressure_ratio.is_some() {
                    return Err((f("design_pressure_ratio"), self.design_pressure_ratio.unwrap_or(0.0).to_string(), "design_pressure_ratio sizes capillaries only (kind = \"capillary\")".into()));
                }
            }
            RestrictorKind::ConstantFlow => {
                if self.flow_lpm.is_none() {
                    return missing("flow_lpm", "a constant_flow restrictor needs flow_lpm > 0");
                }
                if self.design_pressure_ratio.is_some() {
                    return Err((f("design_pressure_ratio"), self.design_pressure_ratio.unwrap_or(0.0).to_string(), "design_pressure_ratio sizes capillaries only (kind = \"capillary\")".into()));
                }
            }
        }
        Ok(())
    }
}

/// Which bearing a design runs: the `layout` column.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    /// The conventional (plain, no orifices) bearing: every hybrid study's baseline.
    Conventional,
    /// A hybrid layout or case of `[hybrid]`, by the name the study gives it.
    Named(String),
    /// A crank model of a `[rotor]` study (case II or case III).
    Crank(CrankCase),
}

impl Layout {
    /// The table label: `conventional`, the layout's name, or `case II` / `case III`.
    pub fn as_str(&self) -> &str {
        match self {
            Layout::Conventional => "conventional",
            Layout::Named(n) => n,
            Layout::Crank(c) => c.label(),
        }
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<&str> for Layout {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

/// Which rule a design's first row follows: the `rule` column (thesis §6.2.2 names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuleKind {
    /// No injection (the conventional bearing).
    None,
    /// A constant pressure.
    Constant,
    /// A two-level crank-angle window.
    CrankWindow,
    /// A two-level journal-attitude window.
    AttitudeWindow,
    /// A tabulated pressure over the crank angle.
    Table,
    /// A named thesis preset (R1–R4, HRC…).
    Preset(PresetName),
}

impl RuleKind {
    /// The kind of a rule.
    pub fn of(rule: &InjectionRule) -> RuleKind {
        match rule {
            InjectionRule::None => RuleKind::None,
            InjectionRule::Constant { .. } => RuleKind::Constant,
            InjectionRule::CrankWindow { .. } => RuleKind::CrankWindow,
            InjectionRule::AttitudeWindow { .. } => RuleKind::AttitudeWindow,
            InjectionRule::Table { .. } => RuleKind::Table,
            InjectionRule::Preset { name, .. } => RuleKind::Preset(*name),
        }
    }

    /// The table label (`R1`…`R4`, `HRC-b`, `constant`, `none`, …), as [`InjectionRule::label`].
    pub fn as_str(&self) -> &'static str {
        match self {
            RuleKind::None => "none",
            RuleKind::Constant => "constant",
            RuleKind::CrankWindow => "crank_window",
            RuleKind::AttitudeWindow => "attitude_window",
            RuleKind::Table => "table",
            RuleKind::Preset(n) => n.as_str(),
        }
    }
}

impl std::fmt::Display for RuleKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<&str> for RuleKind {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

/// How a design's injection pressures are made: the `injection` column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Injection {
    /// Nothing injected (the conventional bearing, crank models).
    None,
    /// The rule's pressure is applied at the orifices directly.
    Prescribed,
    /// An injector model (thesis §4.2, §5.1.5) turns the rule's drive into pressure.
    Model(InjectorModel),
}

/// The injector models of `[hybrid] injector`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectorModel {
    /// Piezo-actuated injector, full model.
    Piezo,
    /// Piezo-actuated injector, reduced model.
    PiezoSimple,
    /// Cam-driven mechanical injector, full model.
    Mechanical,
    /// Cam-driven mechanical injector, reduced model.
    MechanicalSimple,
}

impl InjectorModel {
    /// The model of an injector specification.
    pub fn of(spec: &crate::injector::InjectorSpec) -> InjectorModel {
        use crate::injector::InjectorSpec;
        match spec {
            InjectorSpec::Piezo { .. } => InjectorModel::Piezo,
            InjectorSpec::PiezoSimple { .. } => InjectorModel::PiezoSimple,
            InjectorSpec::Mechanical { .. } => InjectorModel::Mechanical,
            InjectorSpec::MechanicalSimple { .. } => InjectorModel::MechanicalSimple,
        }
    }
}

impl Injection {
    /// The table label: `none`, `prescribed`, or the injector model (`piezo`, …).
    pub fn as_str(&self) -> &'static str {
        match self {
            Injection::None => "none",
            Injection::Prescribed => "prescribed",
            Injection::Model(InjectorModel::Piezo) => "piezo",
            Injection::Model(InjectorModel::PiezoSimple) => "piezo_simple",
            Injection::Model(InjectorModel::Mechanical) => "mechanical",
            Injection::Model(InjectorModel::MechanicalSimple) => "mechanical_simple",
        }
    }
}

impl std::fmt::Display for Injection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<&str> for Injection {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

/// One design of a study: rows (angle, rule), with labels for the tables.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// Which bearing: conventional, a named hybrid layout, or a crank model.
    pub layout: Layout,
    /// The rule of the first row (the rows of a `[[hybrid.cases]]` design may differ).
    pub rule: RuleKind,
    /// How the pressures are made.
    pub injection: Injection,
    /// Orifice rows: bearing angle Θₒ (degrees) and the row's injection rule.
    pub rows: Vec<(f64, InjectionRule)>,
    /// Highest level of the rows' rules, MPa.
    pub p_high_mpa: f64,
    /// Lowest level of the rows' rules, MPa.
    pub p_low_mpa: f64,
}

impl Design {
    /// The conventional bearing: no orifices, nothing injected.
    pub fn conventional() -> Design {
        Design { layout: Layout::Conventional, rule: RuleKind::None, injection: Injection::None, rows: vec![], p_high_mpa: 0.0, p_low_mpa: 0.0 }
    }

    /// The design of a crank model in a `[rotor]` study.
    pub fn crank(case: CrankCase) -> Design {
        Design { layout: Layout::Crank(case), ..Design::conventional() }
    }

    /// Whether a row's rule switches on the journal's state (an attitude window, R4; see
    /// [`InjectionRule::switches_on_journal`]).
    pub fn switches_on_journal(&self) -> bool {
        self.rows.iter().any(|(_, r)| r.switches_on_journal())
    }
}

fn rule_levels(r: &InjectionRule) -> (f64, f64) {
    match r.resolve() {
        Ok(InjectionRule::Constant { p_mpa }) => (p_mpa, p_mpa),
        Ok(InjectionRule::CrankWindow { p_high_mpa, p_low_mpa, .. }) | Ok(InjectionRule::AttitudeWindow { p_high_mpa, p_low_mpa, .. }) => (p_high_mpa, p_low_mpa),
        Ok(InjectionRule::Table { p_mpa, .. }) => (p_mpa.iter().cloned().fold(0.0, f64::max), p_mpa.iter().cloned().fold(f64::INFINITY, f64::min)),
        _ => (0.0, 0.0),
    }
}

impl HybridSection {
    /// All designs, conventional first when included.
    pub fn designs(&self) -> Result<Vec<Design>, String> {
        let mut out = vec![];
        if self.include_conventional {
            out.push(Design::conventional());
        }
        let mut rules: Vec<InjectionRule> = self.rules.clone();
        if let Some(g) = &self.rule_grid {
            for &name in &g.presets {
                for &ph in &g.p_high_mpa {
                    let low = matches!(name, PresetName::R1 | PresetName::Hrc);
                    rules.push(InjectionRule::Preset { name, p_high_mpa: Some(ph), p_low_mpa: if low { Some(g.p_low_mpa) } else { None } });
                }
            }
        }
        for l in &self.layouts {
            for r in &rules {
                let (hi, lo) = rule_levels(r);
                out.push(Design {
                    layout: Layout::Named(l.name.clone()),
                    rule: RuleKind::of(r),
                    injection: Injection::Prescribed,
                    rows: l.angles_deg.iter().map(|&a| (a, r.clone())).collect(),
                    p_high_mpa: hi,
                    p_low_mpa: lo,
                });
            }
        }
        for c in &self.cases {
            let rows: Vec<(f64, InjectionRule)> = match c.table_6_2 {
                Some(t) => crate::injection::table_6_2(t)
                    .ok_or_else(|| format!("hybrid.cases '{}': table_6_2 = '{t}' is not one of a, b, c, d, e", c.name))?
                    .into_iter()
                    .map(|r| (r.theta_o_deg, r.rule))
                    .collect(),
                None => c.rows.iter().map(|r| (r.angle_deg, r.rule.clone())).collect(),
            };
            let levels: Vec<(f64, f64)> = rows.iter().map(|(_, r)| rule_levels(r)).collect();
            let hi = levels.iter().map(|l| l.0).fold(0.0, f64::max);
            let lo = levels.iter().map(|l| l.1).fold(f64::INFINITY, f64::min);
            let rule = rows.first().map(|(_, r)| RuleKind::of(r)).unwrap_or(RuleKind::None);
            out.push(Design { layout: Layout::Named(c.name.clone()), rule, injection: Injection::Prescribed, rows, p_high_mpa: hi, p_low_mpa: if lo.is_finite() { lo } else { 0.0 } });
        }
        if let Some(spec) = &self.injector {
            let model = Injection::Model(InjectorModel::of(spec));
            let mut with = vec![];
            for d in out.into_iter() {
                if d.rows.is_empty() {
                    with.push(d);
                    continue;
                }
                if self.compare_prescribed {
                    with.push(d.clone());
                }
                with.push(Design { injection: model, ..d });
            }
            out = with;
        }
        Ok(out)
    }
}
