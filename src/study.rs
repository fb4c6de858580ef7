//! Study files (TOML): what machine, bearing, film model and integrator to run, and which
//! cases. Every section rejects unknown fields; every range error names the file, the
//! line, the field, the value and the allowed range.
//!
//! ```toml
//! [study]
//! name = "ice_chl"
//! [machine]
//! preset = "engine"            # or "compressor": the thesis machines (Tables 6.1, 6.3)
//! speed_rpm = [2400, 3000, 3600]
//! [bearing]
//! radius_m = 0.030
//! width_m = 0.045
//! clearance_m = 30e-6
//! viscosity_pa_s = 0.05
//! [film]
//! model = "finite"             # finite | short | long
//! cavitation = "gumbel"
//! grid = "90x21"
//! solver = "sor"               # lu | sor | gpu
//! [integration]
//! scheme = "newton"            # newton | heun
//! steps_per_cycle = 720
//! ```

use crate::backend::{SolverKind, SolverParams};
use crate::bearing::Bearing;
use crate::cavitation::Cavitation;
use crate::closed_form::FilmModel;
use crate::cycle::CycleSettings;
use crate::grid::GridSpec;
use crate::injection::{InjectionRule, PresetName};
use crate::loads::CylinderPressure;
use crate::mechanism::SliderCrank;
use crate::reynolds::CircumferentialBoundary;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StudyError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}:{line}: {field} = {value} is out of range: {allowed}")]
    Range { file: String, line: usize, field: String, value: String, allowed: String },
    #[error("{file}: {0}", file = .1)]
    Io(std::io::Error, String),
    /// A `[sweep]` problem that is not a value range (unknown parameter, bad constraint…).
    #[error("{file}:{line}: {field}: {message}")]
    Sweep { file: String, line: usize, field: String, message: String },
}

/// A scalar or a list (each element is one case).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T: Clone> OneOrMany<T> {
    pub fn values(&self) -> Vec<T> {
        match self {
            OneOrMany::One(v) => vec![v.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MachinePreset {
    /// Single-cylinder four-stroke engine, thesis Table 6.3 (720° cycle).
    Engine,
    /// Hermetic reciprocating compressor, thesis Table 6.1 (360° cycle).
    Compressor,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpeedControl {
    #[default]
    Prescribed,
    Drive,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyInfo {
    pub name: String,
    #[serde(default)]
    pub description: String,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MachineSection {
    pub preset: MachinePreset,
    /// Crank speed(s), rpm. A list makes one case per value.
    pub speed_rpm: OneOrMany<f64>,
    /// `prescribed` (default): θ̇ = speed_rpm throughout. `drive`: the crank speed follows
    /// the mechanism's drive (the compressor preset's motor torque–speed curve, Fig. 6.3);
    /// speed_rpm is then the starting speed.
    #[serde(default)]
    pub speed_control: SpeedControl,
    /// Full slider-crank parameters replacing the preset's.
    #[serde(default)]
    pub mechanism: Option<SliderCrank>,
    /// Cylinder-pressure model replacing the preset's.
    #[serde(default)]
    pub cylinder_pressure: Option<CylinderPressure>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilmSection {
    #[serde(default)]
    pub model: FilmModel,
    #[serde(default)]
    pub cavitation: Cavitation,
    #[serde(default)]
    pub boundary: CircumferentialBoundary,
    /// `<n_theta>x<n_z>`; default 90x21 (the thesis's converged grid).
    #[serde(default = "default_grid")]
    pub grid: String,
    #[serde(default)]
    pub solver: SolverKind,
    /// Where film solves run: cpu (default) | gpu | auto (hardware GPU if present).
    #[serde(default)]
    pub backend: crate::backend::Backend,
    #[serde(default)]
    pub solver_params: SolverParams,
    /// How candidates share film solves: `auto` (default: lockstep on the GPU, where one
    /// dispatch of many grids beats many tiny ones; one backend per candidate on the CPU,
    /// where rayon over candidates needs no synchronisation per solve), `lockstep`, or
    /// `per_candidate`. Results are the same either way (`src/scheduler.rs`).
    #[serde(default)]
    pub schedule: Schedule,
    /// Candidates in flight in a lockstep batch. 256: fills a GPU with 90×21 grids (one
    /// workgroup each) while keeping the worker threads' memory small.
    #[serde(default = "default_lockstep_batch")]
    pub lockstep_batch: usize,
}

/// See [`FilmSection::schedule`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    #[default]
    Auto,
    Lockstep,
    PerCandidate,
}

fn default_lockstep_batch() -> usize {
    256
}

fn default_grid() -> String {
    "90x21".into()
}

impl Default for FilmSection {
    fn default() -> Self {
        FilmSection {
            model: FilmModel::default(),
            cavitation: Cavitation::default(),
            boundary: CircumferentialBoundary::default(),
            grid: default_grid(),
            solver: SolverKind::default(),
            backend: crate::backend::Backend::default(),
            solver_params: SolverParams::default(),
            schedule: Schedule::default(),
            lockstep_batch: default_lockstep_batch(),
        }
    }
}

/// A layout: rows of orifice pairs at bearing angles (Table 6.4's cases).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutSpec {
    pub name: String,
    /// Bearing angle Θₒ of each row, degrees (Θ from +X in the sense of rotation).
    pub angles_deg: Vec<f64>,
}

/// A grid of rule presets × high pressures (e.g. R1–R4 × {6, 8, 10, 12} MPa).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleGrid {
    pub presets: Vec<PresetName>,
    pub p_high_mpa: Vec<f64>,
    /// Low level for the presets that have one (R1, HRC); others inject nothing outside.
    #[serde(default)]
    pub p_low_mpa: f64,
}

/// A row with its own rule (Table 6.2's compressor cases).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RowSpec {
    pub angle_deg: f64,
    pub rule: InjectionRule,
}

/// A named design whose rows carry their own rules.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    pub name: String,
    /// `rows` explicitly, or `table_6_2 = "c"` for the thesis's compressor case.
    #[serde(default)]
    pub rows: Vec<RowSpec>,
    #[serde(default)]
    pub table_6_2: Option<char>,
}

/// Hybrid (orifice-fed) designs: each row is a pair of orifices symmetric across the width.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HybridSection {
    /// Axial land ratio āb: distance of the orifice centre from the edge over the width.
    pub land_ratio: f64,
    pub orifice_diameter_m: f64,
    pub orifice_length_m: f64,
    /// Run the conventional bearing too (needed for the power-saving columns). Default true.
    #[serde(default = "yes")]
    pub include_conventional: bool,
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
    /// Run each design both with prescribed pressures and with the injector (the
    /// thesis's Fig. 6.34–6.35 comparison). Default false: injector only.
    #[serde(default)]
    pub compare_prescribed: bool,
}

/// One resolved design: rows (angle, rule), with labels for the tables.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub layout: String,
    pub rule: String,
    /// Injector model label, or "prescribed".
    pub injection: String,
    pub rows: Vec<(f64, InjectionRule)>,
    pub p_high_mpa: f64,
    pub p_low_mpa: f64,
}

impl Design {
    pub fn conventional() -> Design {
        Design { layout: "conventional".into(), rule: "none".into(), injection: "none".into(), rows: vec![], p_high_mpa: 0.0, p_low_mpa: 0.0 }
    }
}

fn rule_levels(r: &InjectionRule) -> (f64, f64) {
    match r.resolve() {
        Ok(InjectionRule::Constant { p_mpa }) => (p_mpa, p_mpa),
        Ok(InjectionRule::CrankWindow { p_high_mpa, p_low_mpa, .. }) | Ok(InjectionRule::AttitudeWindow { p_high_mpa, p_low_mpa, .. }) => {
            (p_high_mpa, p_low_mpa)
        }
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
                out.push(Design { layout: l.name.clone(), rule: r.label().to_string(), injection: "prescribed".into(), rows: l.angles_deg.iter().map(|&a| (a, r.clone())).collect(), p_high_mpa: hi, p_low_mpa: lo });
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
            let label = rows.first().map(|(_, r)| r.label().to_string()).unwrap_or_else(|| "none".into());
            out.push(Design { layout: c.name.clone(), rule: label, injection: "prescribed".into(), rows, p_high_mpa: hi, p_low_mpa: if lo.is_finite() { lo } else { 0.0 } });
        }
        if let Some(spec) = &self.injector {
            let name = match spec {
                crate::injector::InjectorSpec::Piezo { .. } => "piezo",
                crate::injector::InjectorSpec::PiezoSimple { .. } => "piezo_simple",
                crate::injector::InjectorSpec::Mechanical { .. } => "mechanical",
                crate::injector::InjectorSpec::MechanicalSimple { .. } => "mechanical_simple",
            };
            let mut with = vec![];
            for d in out.into_iter() {
                if d.rows.is_empty() {
                    with.push(d);
                    continue;
                }
                if self.compare_prescribed {
                    with.push(d.clone());
                }
                with.push(Design { injection: name.into(), ..d });
            }
            out = with;
        }
        Ok(out)
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Write timeseries.parquet (one row per step of the final cycle and case). Default true.
    #[serde(default = "yes")]
    pub timeseries: bool,
    /// Crank angles θc (deg) at which each candidate's film pressure field of the final cycle
    /// is saved to fields.parquet (for `oilfilm plot --kind pressure`). Default none: a
    /// 90×21 field per angle and candidate is 1890 rows.
    #[serde(default)]
    pub pressure_fields_deg: Vec<f64>,
    /// Keep the timeseries of the best K candidates only (by `rank`) in the merged
    /// timeseries.parquet. Default: all — a large sweep's timeseries (720 rows per candidate)
    /// outgrows its summary by three orders of magnitude, so big sweeps set this.
    #[serde(default)]
    pub timeseries_top_k: Option<usize>,
}

fn yes() -> bool {
    true
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection { timeseries: true, pressure_fields_deg: vec![], timeseries_top_k: None }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    pub study: StudyInfo,
    pub machine: MachineSection,
    pub bearing: Bearing,
    #[serde(default)]
    pub film: FilmSection,
    #[serde(default)]
    pub integration: CycleSettings,
    #[serde(default)]
    pub output: OutputSection,
    /// Hybrid designs; absent: the conventional bearing only.
    #[serde(default)]
    pub hybrid: Option<HybridSection>,
    /// Flexible crankshaft (case III, `crate::flexible`): runs case II and/or case III of
    /// the machine side by side; absent: case II only.
    #[serde(default)]
    pub rotor: Option<crate::flexible::RotorSection>,
    /// A design space: swept parameters, sampler, constraints (see `design`).
    #[serde(default)]
    pub sweep: Option<crate::design::SweepSection>,
    /// The resolved sweep (candidate studies), computed when the file is read.
    #[serde(skip)]
    pub design: Option<std::sync::Arc<crate::design::ResolvedDesign>>,
    /// Where the study came from and its text (for result metadata).
    #[serde(skip)]
    pub source: Option<(PathBuf, String)>,
}

/// Line (1-based) of the first `key =` assignment in the text, for error messages.
fn line_of(text: &str, field: &str) -> usize {
    let key = field.rsplit('.').next().unwrap_or(field);
    let key = key.split('[').next().unwrap_or(key);
    text.lines()
        .position(|l| {
            let t = l.trim_start();
            t.starts_with(key) && t[key.len()..].trim_start().starts_with('=')
        })
        .map(|i| i + 1)
        .unwrap_or(0)
}

impl Study {
    pub fn from_file(path: &Path) -> Result<Study, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyError::Io(e, path.display().to_string()))?;
        Study::from_str_named(&text, &path.display().to_string()).map(|mut s| {
            s.source = Some((path.to_path_buf(), text));
            s
        })
    }

    pub fn from_str_named(text: &str, file: &str) -> Result<Study, StudyError> {
        let study: Study = toml::from_str(text).map_err(|e| StudyError::Parse { file: file.to_string(), message: e.to_string() })?;
        study.validate(text, file)?;
        let mut study = Study { source: Some((PathBuf::from(file), text.to_string())), ..study };
        if study.sweep.is_some() {
            // Every candidate is parsed and validated now, so a bad swept value fails at
            // `validate`/`plan` time like a bad hand-written one.
            study.design = Some(std::sync::Arc::new(crate::design::resolve(&study, text, file)?));
        }
        Ok(study)
    }

    /// Checks ranges; `text` locates the line of a bad field.
    pub(crate) fn validate(&self, text: &str, file: &str) -> Result<(), StudyError> {
        let range = |field: &str, value: String, allowed: &str| StudyError::Range {
            file: file.to_string(),
            line: line_of(text, field),
            field: field.to_string(),
            value,
            allowed: allowed.to_string(),
        };
        for v in self.machine.speed_rpm.values() {
            if !(v > 0.0 && v <= 50_000.0) {
                return Err(range("machine.speed_rpm", v.to_string(), "0 < speed_rpm ≤ 50000"));
            }
        }
        if self.machine.speed_rpm.values().is_empty() {
            return Err(range("machine.speed_rpm", "[]".into(), "at least one speed"));
        }
        self.bearing.validate().map_err(|e| match e {
            crate::bearing::GeometryError::OutOfRange { field, value, allowed } => {
                range(&format!("bearing.{field}"), value.to_string(), &allowed)
            }
            other => StudyError::Parse { file: file.to_string(), message: other.to_string() },
        })?;
        self.grid_spec().map_err(|e| range("film.grid", self.film.grid.clone(), &e.to_string()))?;
        let i = &self.integration;
        if !(36..=1_000_000).contains(&i.steps_per_cycle) {
            return Err(range("integration.steps_per_cycle", i.steps_per_cycle.to_string(), "36 ≤ steps_per_cycle ≤ 1000000"));
        }
        if !(2..=10_000).contains(&i.max_cycles) {
            return Err(range("integration.max_cycles", i.max_cycles.to_string(), "2 ≤ max_cycles ≤ 10000"));
        }
        if !(i.periodic_tol > 0.0 && i.periodic_tol < 1.0) {
            return Err(range("integration.periodic_tol", i.periodic_tol.to_string(), "0 < periodic_tol < 1"));
        }
        if !(i.corrector_tol > 0.0 && i.corrector_tol < 1.0) {
            return Err(range("integration.corrector_tol", i.corrector_tol.to_string(), "0 < corrector_tol < 1"));
        }
        if self.output.timeseries_top_k == Some(0) {
            return Err(range("output.timeseries_top_k", "0".into(), "timeseries_top_k ≥ 1 (omit it to keep every candidate's timeseries)"));
        }
        let p = &self.film.solver_params;
        if !(1..=65_536).contains(&self.film.lockstep_batch) {
            return Err(range("film.lockstep_batch", self.film.lockstep_batch.to_string(), "1 ≤ lockstep_batch ≤ 65536"));
        }
        if !(p.tolerance > 0.0 && p.tolerance < 1.0) {
            return Err(range("film.solver_params.tolerance", p.tolerance.to_string(), "0 < tolerance < 1"));
        }
        if let Some(h) = &self.hybrid {
            if !(h.land_ratio > 0.0 && h.land_ratio < 0.5) {
                return Err(range("hybrid.land_ratio", h.land_ratio.to_string(), "0 < land_ratio < 0.5"));
            }
            if !(h.orifice_diameter_m > 0.0 && h.orifice_diameter_m < 2.0 * h.land_ratio * self.bearing.width_m) {
                return Err(range("hybrid.orifice_diameter_m", h.orifice_diameter_m.to_string(), "0 < orifice_diameter_m < 2·land_ratio·width_m (inside the bearing)"));
            }
            if !(h.orifice_length_m > 0.0 && h.orifice_length_m < 1.0) {
                return Err(range("hybrid.orifice_length_m", h.orifice_length_m.to_string(), "0 < orifice_length_m < 1"));
            }
            let cycle = self.cylinder_pressure(self.machine.speed_rpm.values()[0]).cycle_deg();
            let designs = h.designs().map_err(|m| StudyError::Parse { file: file.to_string(), message: m })?;
            for d in &designs {
                for (a, r) in &d.rows {
                    if !(0.0..360.0).contains(a) {
                        return Err(range("angles_deg", a.to_string(), "0 ≤ angle < 360"));
                    }
                    r.validate_for_cycle(cycle).map_err(|e| StudyError::Parse { file: file.to_string(), message: format!("hybrid design '{}': {e}", d.layout) })?;
                }
                self.hybrid_bearing(d).validate().map_err(|e| StudyError::Parse { file: file.to_string(), message: format!("hybrid design '{}': {e}", d.layout) })?;
            }
        }
        if let Some(r) = &self.rotor {
            r.validate().map_err(|(field, value, allowed)| range(&field, value, &allowed))?;
            if self.hybrid.is_some() {
                return Err(range("rotor", "[rotor] with [hybrid]".into(), "a [rotor] study runs conventional bearings only (no [hybrid])"));
            }
            if self.machine.speed_control != SpeedControl::Prescribed {
                return Err(range("machine.speed_control", "\"drive\"".into(), "\"prescribed\" (case III runs at a prescribed crank speed)"));
            }
        }
        if self.machine.speed_control == SpeedControl::Drive && self.mechanism().drive == crate::mechanism::Drive::ConstantSpeed {
            return Err(range(
                "machine.speed_control",
                "\"drive\"".into(),
                "\"prescribed\", or \"drive\" with a mechanism whose drive is a motor curve or a torque (the compressor preset has one)",
            ));
        }
        if let Some(m) = &self.machine.mechanism {
            m.validate().map_err(|e| StudyError::Parse { file: file.to_string(), message: format!("machine.mechanism: {e}") })?;
        }
        if let Some(c) = &self.machine.cylinder_pressure {
            c.validate().map_err(|e| StudyError::Parse { file: file.to_string(), message: format!("machine.cylinder_pressure: {e}") })?;
        }
        Ok(())
    }

    /// All designs of the study (the conventional bearing alone without `[hybrid]`).
    pub fn designs(&self) -> Vec<Design> {
        match (&self.hybrid, &self.rotor) {
            (Some(h), _) => h.designs().unwrap_or_default(),
            (None, Some(r)) => r.cases.iter().map(|&c| crate::flexible::design(c)).collect(),
            (None, None) => vec![Design::conventional()],
        }
    }

    /// The bearing of a design: a pair of orifices per row at land ratio āb from each edge,
    /// row r fed by injection channel r.
    pub fn hybrid_bearing(&self, d: &Design) -> Bearing {
        let mut b = self.bearing.clone();
        if let Some(h) = &self.hybrid {
            for (r, (angle, _)) in d.rows.iter().enumerate() {
                for zr in [h.land_ratio, 1.0 - h.land_ratio] {
                    b.orifices.push(crate::bearing::Orifice {
                        angle_deg: *angle,
                        z_m: zr * b.width_m,
                        diameter_m: h.orifice_diameter_m,
                        length_m: h.orifice_length_m,
                        channel: r,
                    });
                }
            }
        }
        b
    }

    pub fn grid_spec(&self) -> Result<GridSpec, crate::grid::GridError> {
        self.film.grid.parse()
    }

    /// The slider-crank of this study (the preset's unless overridden).
    pub fn mechanism(&self) -> SliderCrank {
        self.machine.mechanism.clone().unwrap_or_else(|| match self.machine.preset {
            MachinePreset::Engine => SliderCrank::thesis_engine(),
            MachinePreset::Compressor => SliderCrank::thesis_compressor(),
        })
    }

    /// The cylinder pressure model at a speed.
    pub fn cylinder_pressure(&self, speed_rpm: f64) -> CylinderPressure {
        self.machine.cylinder_pressure.clone().unwrap_or_else(|| match self.machine.preset {
            MachinePreset::Engine => CylinderPressure::thesis_engine(speed_rpm),
            MachinePreset::Compressor => CylinderPressure::thesis_compressor(),
        })
    }

    /// Offset from the mechanism angle θ (TDC at 0) to the thesis's crank angle θc.
    pub fn theta_c_offset_deg(&self) -> f64 {
        match self.machine.preset {
            MachinePreset::Engine => 0.0,
            MachinePreset::Compressor => crate::loads::THESIS_COMPRESSOR_THETA_C_AT_TDC_DEG,
        }
    }

    /// A stable hash of the study text (FNV-1a, hex), for result metadata and resumes.
    pub fn hash(&self) -> String {
        crate::design::fnv_hex(self.source.as_ref().map(|s| s.1.as_str()).unwrap_or(""))
    }

    /// Key of the machine this study runs (see `design::machine_key`): the hash of its file
    /// without the hybrid design, names, output options, sweep and speed; "" without a source.
    pub fn machine_key(&self) -> String {
        self.source.as_ref().and_then(|s| toml::from_str::<toml::Table>(&s.1).ok()).map(|t| crate::design::machine_key(&t)).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
[study]
name = "t"
[machine]
preset = "engine"
speed_rpm = [2400, 3000]
[bearing]
radius_m = 0.03
width_m = 0.045
clearance_m = 30e-6
viscosity_pa_s = 0.05
"#;

    #[test]
    fn parses_with_defaults() {
        let s = Study::from_str_named(OK, "t.toml").unwrap();
        assert_eq!(s.machine.speed_rpm.values(), vec![2400.0, 3000.0]);
        assert_eq!(s.grid_spec().unwrap(), GridSpec::default());
    }

    #[test]
    fn range_error_names_file_line_field_value_range() {
        let bad = OK.replace("clearance_m = 30e-6", "clearance_m = -3e-5");
        let e = Study::from_str_named(&bad, "t.toml").unwrap_err().to_string();
        assert!(e.starts_with("t.toml:10: bearing.clearance_m = -0.00003 is out of range"), "{e}");
    }

    #[test]
    fn unknown_field_is_rejected_with_its_name() {
        let bad = OK.replace("viscosity_pa_s = 0.05", "viscosity_pa_s = 0.05\nviscosty = 1");
        let e = Study::from_str_named(&bad, "t.toml").unwrap_err().to_string();
        assert!(e.contains("viscosty"), "{e}");
    }
}
