//! Cylinder-pressure models and the data of the two thesis machines.
//!
//! Crank angle convention: `crank_deg` is the mechanism angle θ of `crate::mechanism` in
//! degrees, TDC at θ = 0 (mod 360). The thesis plots the compressor against θc with TDC at
//! θc = 180° (Fig. 6.2: "maximum gas pressure … near the TDC, i.e. when θc ≈ 180°"; J1: TDC at
//! 180°, 540°, 900°…), so for the compressor θc = θ + 180° ([`THESIS_COMPRESSOR_THETA_C_AT_TDC_DEG`]).
//! For the engine Fig. 6.14 marks TDC at θc = 0/360/720 and BDC at 180/540, so θc = θ and the
//! firing TDC is at θ = 360° (mod 720°).
//!
//! All pressures are absolute (Pa); the mechanism subtracts its `crankcase_pressure_pa`.

use crate::mechanism::{Drive, G0_M_S2, SliderCrank, TorqueSpeedCurve};
use serde::Deserialize;
use std::f64::consts::PI;
use std::path::Path;
use thiserror::Error;

/// Thesis compressor crank angle θc at TDC (deg): θc = θ + this.
pub const THESIS_COMPRESSOR_THETA_C_AT_TDC_DEG: f64 = 180.0;

/// Errors of the pressure models.
#[derive(Debug, Error)]
pub enum LoadsError {
    /// A parameter outside its physical range.
    #[error("invalid parameter `{field}` = {value}: allowed {allowed}")]
    InvalidParameter {
        /// Parameter name.
        field: &'static str,
        /// Offending value, in the parameter's own units.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// The pressure table cannot be used.
    #[error("invalid pressure table: {reason}")]
    InvalidTable {
        /// What is wrong with it.
        reason: String,
    },
    /// A CSV file could not be read.
    #[error("cannot read pressure table {path}: {source}")]
    Io {
        /// The file, as given.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A CSV line could not be parsed.
    #[error("{path}:{line}: {reason}")]
    Parse {
        /// The file (or the name given to `parse_csv`).
        path: String,
        /// Line number (1-based; 0 when the table as a whole is invalid).
        line: usize,
        /// What could not be parsed.
        reason: String,
    },
}

fn check(field: &'static str, value: f64, ok: bool, allowed: &'static str) -> Result<(), LoadsError> {
    if value.is_finite() && ok { Ok(()) } else { Err(LoadsError::InvalidParameter { field, value, allowed }) }
}

/// Cylinder volume (m³) at θ for a clearance volume `v_clearance_m3` (C at O).
pub fn cylinder_volume_m3(mech: &SliderCrank, theta_rad: f64, v_clearance_m3: f64) -> f64 {
    v_clearance_m3 + mech.piston_area_m2 * mech.piston_displacement_from_tdc_m(theta_rad)
}

/// Idealised reciprocating-compressor cycle (ideal valves, polytropic compression and
/// re-expansion): compression from BDC (θ = 180°) at suction pressure until the discharge
/// pressure is reached, discharge at constant pressure to TDC (θ = 0), re-expansion of the
/// clearance gas until the suction pressure is reached, suction at constant pressure to BDC.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompressorCycle {
    /// Suction pressure (Pa, absolute).
    pub suction_pressure_pa: f64,
    /// Discharge pressure (Pa, absolute).
    pub discharge_pressure_pa: f64,
    /// Polytropic exponent of compression (–). Default 1.1: refrigerant vapour (R134a κ ≈ 1.1)
    /// with some heat exchange with the cylinder wall.
    #[serde(default = "default_n_comp")]
    pub compression_exponent: f64,
    /// Polytropic exponent of re-expansion (–). Default 1.1, as compression.
    #[serde(default = "default_n_comp")]
    pub reexpansion_exponent: f64,
    /// Clearance volume / swept volume (–). Default 0.03: typical of small hermetic compressors
    /// (2–4 %); the thesis does not give it.
    #[serde(default = "default_clearance")]
    pub clearance_ratio: f64,
}

fn default_n_comp() -> f64 {
    1.1
}
fn default_clearance() -> f64 {
    0.03
}

impl CompressorCycle {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), LoadsError> {
        check("suction_pressure_pa", self.suction_pressure_pa, self.suction_pressure_pa > 0.0, "> 0")?;
        check("discharge_pressure_pa", self.discharge_pressure_pa, self.discharge_pressure_pa >= self.suction_pressure_pa, ">= suction_pressure_pa")?;
        check("compression_exponent", self.compression_exponent, (1.0..=2.0).contains(&self.compression_exponent), "1 ..= 2")?;
        check("reexpansion_exponent", self.reexpansion_exponent, (1.0..=2.0).contains(&self.reexpansion_exponent), "1 ..= 2")?;
        check("clearance_ratio", self.clearance_ratio, self.clearance_ratio > 0.0 && self.clearance_ratio < 1.0, "0 < r < 1")
    }

    /// Pressure (Pa) at mechanism angle θ (deg).
    pub fn pressure_pa(&self, crank_deg: f64, mech: &SliderCrank) -> f64 {
        let th = crank_deg.rem_euclid(360.0);
        let vc = self.clearance_ratio * mech.swept_volume_m3();
        let v = cylinder_volume_m3(mech, th.to_radians(), vc);
        let (ps, pd) = (self.suction_pressure_pa, self.discharge_pressure_pa);
        if th >= 180.0 {
            // BDC → TDC: compression, then discharge (ideal valve caps at p_d).
            let v_bdc = vc + mech.swept_volume_m3();
            (ps * (v_bdc / v).powf(self.compression_exponent)).min(pd)
        } else {
            // TDC → BDC: re-expansion, then suction (ideal valve floors at p_s).
            (pd * (vc / v).powf(self.reexpansion_exponent)).max(ps)
        }
    }
}

/// Four-stroke single-cylinder engine cycle (cycle angle φ = θ mod 720°, firing TDC at 360°).
///
/// * 0–180°: intake at `intake_pressure_pa`.
/// * 180° → : polytropic compression `p_c = p_in (V_bdc/V)^n_c`.
/// * combustion: Wiebe mass fraction burned `x_b = 1 − exp(−a ((φ−φ_soc)/Δφ)^(m+1))`; the
///   pressure is `p = (1 − x_b) p_c + x_b p_e`, with the fired expansion polytrope
///   `p_e = p_3 (V_c/V)^n_e` and `p_3 = p_c(TDC) + (n_e − 1) Q / V_c` (the state after releasing
///   the heat Q at constant volume at TDC). A closed form, so each call is cheap and the
///   heat release enters linearly.
/// * blowdown: from `exhaust_valve_open_deg` over `blowdown_deg` the pressure blends
///   (smoothstep) to `exhaust_pressure_pa`, which then holds to 720°.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineCycle {
    /// Geometric compression ratio (V_bdc / V_tdc) (–).
    pub compression_ratio: f64,
    /// Intake (manifold) pressure (Pa). Default 1 bar: naturally aspirated.
    #[serde(default = "default_p_atm")]
    pub intake_pressure_pa: f64,
    /// Exhaust back-pressure (Pa). Default 1.1 bar: typical silencer back-pressure.
    #[serde(default = "default_p_exh")]
    pub exhaust_pressure_pa: f64,
    /// Polytropic exponent of compression (–). Default 1.32 (air–fuel mixture with wall heat loss).
    #[serde(default = "default_nc")]
    pub compression_exponent: f64,
    /// Polytropic exponent of expansion (–). Default 1.28 (burned gas, heat loss).
    #[serde(default = "default_ne")]
    pub expansion_exponent: f64,
    /// Heat released by combustion per cycle, Q (J).
    pub heat_release_j: f64,
    /// Start of combustion φ_soc (cycle deg).
    pub combustion_start_deg: f64,
    /// Combustion duration Δφ (deg).
    pub combustion_duration_deg: f64,
    /// Wiebe efficiency parameter a (–). Default 5 (99.3 % burned at the end of Δφ).
    #[serde(default = "default_wiebe_a")]
    pub wiebe_a: f64,
    /// Wiebe form factor m (–). Default 2 (usual for SI engines).
    #[serde(default = "default_wiebe_m")]
    pub wiebe_m: f64,
    /// Exhaust valve opening (cycle deg).
    pub exhaust_valve_open_deg: f64,
    /// Blowdown duration (deg) over which the pressure falls to the exhaust pressure.
    pub blowdown_deg: f64,
}

fn default_p_atm() -> f64 {
    1.0e5
}
fn default_p_exh() -> f64 {
    1.1e5
}
fn default_nc() -> f64 {
    1.32
}
fn default_ne() -> f64 {
    1.28
}
fn default_wiebe_a() -> f64 {
    5.0
}
fn default_wiebe_m() -> f64 {
    2.0
}

fn smoothstep(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl EngineCycle {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), LoadsError> {
        check("compression_ratio", self.compression_ratio, self.compression_ratio > 1.0 && self.compression_ratio < 40.0, "1 < ε < 40")?;
        check("intake_pressure_pa", self.intake_pressure_pa, self.intake_pressure_pa > 0.0, "> 0")?;
        check("exhaust_pressure_pa", self.exhaust_pressure_pa, self.exhaust_pressure_pa > 0.0, "> 0")?;
        check("compression_exponent", self.compression_exponent, (1.0..=2.0).contains(&self.compression_exponent), "1 ..= 2")?;
        check("expansion_exponent", self.expansion_exponent, (1.0..=2.0).contains(&self.expansion_exponent) && self.expansion_exponent > 1.0, "1 < n ..= 2")?;
        check("heat_release_j", self.heat_release_j, self.heat_release_j >= 0.0, ">= 0")?;
        check("combustion_start_deg", self.combustion_start_deg, (180.0..540.0).contains(&self.combustion_start_deg), "180 ..< 540")?;
        check("combustion_duration_deg", self.combustion_duration_deg, self.combustion_duration_deg > 0.0 && self.combustion_duration_deg <= 180.0, "0 < Δφ ..= 180")?;
        check("wiebe_a", self.wiebe_a, self.wiebe_a > 0.0, "> 0")?;
        check("wiebe_m", self.wiebe_m, self.wiebe_m >= 0.0, ">= 0")?;
        check(
            "exhaust_valve_open_deg",
            self.exhaust_valve_open_deg,
            self.exhaust_valve_open_deg >= self.combustion_start_deg + self.combustion_duration_deg && self.exhaust_valve_open_deg < 720.0,
            "combustion end ..< 720",
        )?;
        check("blowdown_deg", self.blowdown_deg, self.blowdown_deg > 0.0 && self.exhaust_valve_open_deg + self.blowdown_deg <= 720.0, "> 0 with EVO + blowdown <= 720")
    }

    /// Wiebe mass fraction burned at cycle angle φ (deg).
    pub fn burned_fraction(&self, phi_deg: f64) -> f64 {
        let t = (phi_deg - self.combustion_start_deg) / self.combustion_duration_deg;
        if t <= 0.0 { 0.0 } else { 1.0 - (-self.wiebe_a * t.min(1.0e3).powf(self.wiebe_m + 1.0)).exp() }
    }

    /// The two parts of the closed form at φ ∈ [180, 720): (p without heat, dp/dQ).
    fn affine_parts(&self, phi: f64, mech: &SliderCrank) -> (f64, f64) {
        let vs = mech.swept_volume_m3();
        let vc = vs / (self.compression_ratio - 1.0);
        let v = cylinder_volume_m3(mech, phi.to_radians(), vc);
        let eps = self.compression_ratio;
        let pin = self.intake_pressure_pa;
        let pc = pin * ((vc + vs) / v).powf(self.compression_exponent);
        let pc_tdc = pin * eps.powf(self.compression_exponent);
        let shape = (vc / v).powf(self.expansion_exponent);
        let xb = self.burned_fraction(phi);
        let k = (self.expansion_exponent - 1.0) / vc;
        // p = (1−x) pc + x (pc_tdc + k Q) shape
        let p0 = (1.0 - xb) * pc + xb * pc_tdc * shape;
        let dp_dq = xb * k * shape;
        // Blowdown blends the fired pressure to the exhaust pressure.
        let w = if phi >= self.exhaust_valve_open_deg { smoothstep((phi - self.exhaust_valve_open_deg) / self.blowdown_deg) } else { 0.0 };
        ((1.0 - w) * p0 + w * self.exhaust_pressure_pa, (1.0 - w) * dp_dq)
    }

    /// Pressure (Pa) at mechanism angle θ (deg).
    pub fn pressure_pa(&self, crank_deg: f64, mech: &SliderCrank) -> f64 {
        let phi = crank_deg.rem_euclid(720.0);
        if phi < 180.0 {
            return self.intake_pressure_pa;
        }
        if phi >= self.exhaust_valve_open_deg + self.blowdown_deg {
            return self.exhaust_pressure_pa;
        }
        let (p0, dp_dq) = self.affine_parts(phi, mech);
        p0 + dp_dq * self.heat_release_j
    }

    /// Heat release Q (J) that gives pressure `p_target_pa` at cycle angle `crank_deg`
    /// (the pressure is affine in Q). `None` if Q has no influence there (before combustion).
    pub fn heat_release_for_pressure_at(&self, crank_deg: f64, p_target_pa: f64, mech: &SliderCrank) -> Option<f64> {
        let phi = crank_deg.rem_euclid(720.0);
        if phi < 180.0 || phi >= self.exhaust_valve_open_deg + self.blowdown_deg {
            return None;
        }
        let (p0, dp_dq) = self.affine_parts(phi, mech);
        (dp_dq > 0.0).then(|| (p_target_pa - p0) / dp_dq)
    }
}

/// Measured pressure trace, linearly interpolated and periodic over `cycle_deg`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureTable {
    /// Cycle length (deg): 360 (two-stroke / compressor) or 720 (four-stroke).
    pub cycle_deg: f64,
    /// `[crank_deg, pressure_pa]`, angles strictly increasing within `[0, cycle_deg)`.
    pub points_deg_pa: Vec<[f64; 2]>,
}

impl PressureTable {
    /// Check the table.
    pub fn validate(&self) -> Result<(), LoadsError> {
        if self.cycle_deg != 360.0 && self.cycle_deg != 720.0 {
            return Err(LoadsError::InvalidTable { reason: format!("cycle_deg must be 360 or 720, got {}", self.cycle_deg) });
        }
        let p = &self.points_deg_pa;
        if p.len() < 2 {
            return Err(LoadsError::InvalidTable { reason: format!("need at least 2 points, got {}", p.len()) });
        }
        for (i, q) in p.iter().enumerate() {
            if !(q[0].is_finite() && q[1].is_finite()) || q[0] < 0.0 || q[0] >= self.cycle_deg || q[1] < 0.0 {
                return Err(LoadsError::InvalidTable { reason: format!("point {i} = {q:?}: need 0 <= angle < cycle_deg and pressure >= 0") });
            }
            if i > 0 && q[0] <= p[i - 1][0] {
                return Err(LoadsError::InvalidTable { reason: format!("angles must increase strictly at point {i}") });
            }
        }
        Ok(())
    }

    /// Load a CSV of `crank_deg, pressure_pa` (one pair a line; `#` comments, blank lines and a
    /// non-numeric header line are skipped).
    pub fn from_csv(path: &Path, cycle_deg: f64) -> Result<Self, LoadsError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| LoadsError::Io { path: name.clone(), source })?;
        Self::parse_csv(&text, &name, cycle_deg)
    }

    /// Parse CSV text (see `from_csv`); `name` is used in error messages.
    pub fn parse_csv(text: &str, name: &str, cycle_deg: f64) -> Result<Self, LoadsError> {
        let mut pts = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split([',', ';', '\t']).map(str::trim).collect();
            if fields.len() < 2 {
                return Err(LoadsError::Parse { path: name.into(), line: i + 1, reason: format!("expected 2 columns, got `{line}`") });
            }
            let parsed = (fields[0].parse::<f64>(), fields[1].parse::<f64>());
            match parsed {
                (Ok(a), Ok(p)) => pts.push([a.rem_euclid(cycle_deg), p]),
                _ if pts.is_empty() && i == first_content_line(text) => continue, // header
                _ => {
                    return Err(LoadsError::Parse { path: name.into(), line: i + 1, reason: format!("not two numbers: `{line}`") });
                }
            }
        }
        pts.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let t = Self { cycle_deg, points_deg_pa: pts };
        t.validate().map_err(|e| LoadsError::Parse { path: name.into(), line: 0, reason: e.to_string() })?;
        Ok(t)
    }

    /// Pressure (Pa) at crank angle (deg), periodic.
    pub fn pressure_pa(&self, crank_deg: f64) -> f64 {
        let p = &self.points_deg_pa;
        let x = crank_deg.rem_euclid(self.cycle_deg);
        let n = p.len();
        let idx = p.partition_point(|q| q[0] <= x); // first point with angle > x
        // Before the first or after the last point: interpolate across the cycle end.
        let (a, b) = if idx == 0 || idx == n { (p[n - 1], p[0]) } else { (p[idx - 1], p[idx]) };
        let (xa, mut xb, mut xx) = (a[0], b[0], x);
        if xb <= xa {
            xb += self.cycle_deg;
            if xx < xa {
                xx += self.cycle_deg;
            }
        }
        let t = (xx - xa) / (xb - xa);
        a[1] + t * (b[1] - a[1])
    }
}

fn first_content_line(text: &str) -> usize {
    text.lines().position(|l| !l.split('#').next().unwrap_or("").trim().is_empty()).unwrap_or(0)
}

/// Cylinder pressure model, selectable in configuration files.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum CylinderPressure {
    /// Idealised hermetic compressor (360° cycle).
    Compressor(CompressorCycle),
    /// Four-stroke engine with Wiebe heat release (720° cycle).
    Engine(EngineCycle),
    /// Measured trace.
    Table(PressureTable),
}

impl CylinderPressure {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), LoadsError> {
        match self {
            Self::Compressor(c) => c.validate(),
            Self::Engine(e) => e.validate(),
            Self::Table(t) => t.validate(),
        }
    }

    /// Absolute cylinder pressure (Pa) at mechanism angle θ (deg); `mech` gives the volume.
    pub fn pressure_pa(&self, crank_deg: f64, mech: &SliderCrank) -> f64 {
        match self {
            Self::Compressor(c) => c.pressure_pa(crank_deg, mech),
            Self::Engine(e) => e.pressure_pa(crank_deg, mech),
            Self::Table(t) => t.pressure_pa(crank_deg),
        }
    }

    /// Cycle length (deg).
    pub fn cycle_deg(&self) -> f64 {
        match self {
            Self::Compressor(_) => 360.0,
            Self::Engine(_) => 720.0,
            Self::Table(t) => t.cycle_deg,
        }
    }

    /// Default compressor cycle for [`SliderCrank::thesis_compressor`].
    ///
    /// Fig. 6.2 (after Cho and Moon, 2005) only shows a curve peaking just under 10 bar near
    /// TDC. Assumptions: suction 1.0 bar; the discharge pressure is CALIBRATED (9.53 bar) so that
    /// the case-I bearing load at TDC matches the thesis' 213 N (Fig. 6.7a) with the hermetic
    /// shell (crankcase) at suction pressure; exponents and clearance ratio are the defaults.
    pub fn thesis_compressor() -> Self {
        Self::Compressor(CompressorCycle {
            suction_pressure_pa: 1.0e5,
            discharge_pressure_pa: 9.53e5,
            compression_exponent: default_n_comp(),
            reexpansion_exponent: default_n_comp(),
            clearance_ratio: default_clearance(),
        })
    }

    /// Default engine cycle for [`SliderCrank::thesis_engine`] (Fig. 6.14).
    ///
    /// The thesis gives only the curves (peak ≲ 4 MPa near firing TDC at 2400–3600 rpm).
    /// Assumptions: SI engine (peak ≲ 4 MPa), compression ratio 9, intake 1 bar, exhaust 1.1 bar.
    /// CALIBRATED at 3000 rpm against the thesis' case-I-equivalent bearing loads (Fig. 6.28):
    /// Q = 538.6 J gives 33.9 bar at θ = 360° (15198 N); combustion start 320° and duration 45°
    /// keep the peak at ≈ 3.4 MPa (Fig. 6.14 stays under 4 MPa) while EVO at 530° with 60°
    /// blowdown leaves ≈ 2.0 bar at 540° (6570 N). The early combustion phasing (50 % burned
    /// ≈ 17° before TDC) is an artefact of fitting the load exactly at TDC, not engine data. Other speeds use the same crank-angle combustion (the thesis gives no
    /// data to do better), so `speed_rpm` only selects the documented calibration point.
    pub fn thesis_engine(speed_rpm: f64) -> Self {
        let _ = speed_rpm;
        Self::Engine(EngineCycle {
            compression_ratio: 9.0,
            intake_pressure_pa: default_p_atm(),
            exhaust_pressure_pa: default_p_exh(),
            compression_exponent: default_nc(),
            expansion_exponent: default_ne(),
            heat_release_j: 538.6,
            combustion_start_deg: 320.0,
            combustion_duration_deg: 45.0,
            wiebe_a: default_wiebe_a(),
            wiebe_m: default_wiebe_m(),
            exhaust_valve_open_deg: 530.0,
            blowdown_deg: 60.0,
        })
    }
}

impl SliderCrank {
    /// Hermetic reciprocating compressor of thesis Table 6.1 (and J1 Table II, J2 Table 1).
    ///
    /// From the thesis: r_c = 7.5 mm, m_c = 0.1 kg, I_cz = 5e-3 kg·m² (crank with motor rotor),
    /// m_cr = 0.1 kg, I_crz = 1.7e-5 kg·m², D_p = 23 mm (A_p = 415.5 mm², J1), m_p = 0.043 kg,
    /// h_p = 10 mm (J1/J2), e_c = 5 mm (J2; J1 gives the unbalance as m_ub = 0.05 kg at 5 mm).
    /// Assumptions (not in the thesis), the first two CALIBRATED so that the case-I bearing load
    /// matches the film forces the thesis quotes in Fig. 6.7 (213 N at θc = 180° via the pressure, 53 N at θc = 270°, 118 N at
    /// θc = 360°; both are pure inertia loads with the shell at suction pressure):
    /// * rod length l = 44 mm (l/r_c ≈ 5.9) with the rod mass centre at mid-length,
    ///   r_cr = 22 mm. A shorter rod (l/r_c = 4) cannot give 53 N and 118 N together unless the
    ///   rod's mass centre sits next to the piston pin;
    /// * crank mass-centre eccentricity e_c = 2.6 mm on the crank-pin side (phase 0, as Eq. 2.15
    ///   writes it), instead of J2's 5 mm (with 5 mm the load at θc = 270° is ≈ 75 N). Note that
    ///   paper J3 quotes 120 N at θc = 270° for (apparently) the same machine, which no
    ///   parameter set here reconciles with the thesis' 53 N; the thesis value was used;
    /// * I_crz taken about the rod's mass centre (the table does not say which point);
    /// * vertical crankshaft: gravity (0, 0, −g0), as App. A;
    /// * crankcase (shell) at the suction pressure of [`CylinderPressure::thesis_compressor`]
    ///   (hermetic shell is filled with suction gas);
    /// * drive: the motor curve of Fig. 6.3 ([`TorqueSpeedCurve::thesis_compressor_motor`]).
    pub fn thesis_compressor() -> Self {
        Self {
            crank_radius_m: 7.5e-3,
            rod_length_m: 44.0e-3,
            rod_cm_from_piston_pin_m: 22.0e-3,
            rod_mass_kg: 0.1,
            rod_inertia_cm_kg_m2: 1.7e-5,
            piston_mass_kg: 0.043,
            piston_area_m2: PI * 0.023 * 0.023 / 4.0,
            crank_mass_kg: 0.1,
            crank_cm_eccentricity_m: 2.6e-3,
            crank_cm_phase_rad: 0.0,
            crank_inertia_kg_m2: 5.0e-3,
            crank_pin_axial_offset_m: 10.0e-3,
            gravity_m_s2: [0.0, 0.0, -G0_M_S2],
            crankcase_pressure_pa: 1.0e5,
            drive: Drive::MotorCurve { curve: TorqueSpeedCurve::thesis_compressor_motor() },
        }
    }

    /// Single-cylinder four-stroke engine of thesis Table 6.3.
    ///
    /// From the thesis: r_c = 51.5 mm, l = 170 mm, r_cr = 120 mm, D_p = 96 mm,
    /// m_c = 5 kg, m_cr = 1.5 kg, m_p = 0.5 kg. r_cr is read from the piston pin B, as App. A
    /// measures it (this puts the rod's mass centre 50 mm from the big end, as in real rods).
    /// Assumptions (not in the thesis):
    /// * rod inertia about its mass centre I = m_cr r_cr (l − r_cr) = 0.009 kg·m²: the value for
    ///   which the usual two-mass rod model is exact;
    /// * crank inertia (with flywheel share) 0.05 kg·m² — it does not affect the load at a
    ///   prescribed speed;
    /// * crank mass centre at 5.97 mm on the counterweight side (phase π), CALIBRATED so that the
    ///   case-I load at 3000 rpm matches the thesis' 5840 N at BDC (θ = 180°);
    /// * h_p = 0 (single main bearing in the rod plane, as App. A);
    /// * horizontal crankshaft, cylinder pointing up (+X): gravity (−g0, 0, 0);
    /// * crankcase at 1 bar; constant speed (Table 6.3 gives fixed speeds).
    pub fn thesis_engine() -> Self {
        let (m_cr, l, r_cr) = (1.5, 0.170, 0.120);
        Self {
            crank_radius_m: 51.5e-3,
            rod_length_m: l,
            rod_cm_from_piston_pin_m: r_cr,
            rod_mass_kg: m_cr,
            rod_inertia_cm_kg_m2: m_cr * r_cr * (l - r_cr),
            piston_mass_kg: 0.5,
            piston_area_m2: PI * 0.096 * 0.096 / 4.0,
            crank_mass_kg: 5.0,
            crank_cm_eccentricity_m: 5.97e-3,
            crank_cm_phase_rad: PI,
            crank_inertia_kg_m2: 0.05,
            crank_pin_axial_offset_m: 0.0,
            gravity_m_s2: [-G0_M_S2, 0.0, 0.0],
            crankcase_pressure_pa: 1.0e5,
            drive: Drive::ConstantSpeed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_machines_validate() {
        SliderCrank::thesis_compressor().validate().unwrap();
        SliderCrank::thesis_engine().validate().unwrap();
        CylinderPressure::thesis_compressor().validate().unwrap();
        CylinderPressure::thesis_engine(3000.0).validate().unwrap();
    }

    #[test]
    fn compressor_cycle_shape() {
        let m = SliderCrank::thesis_compressor();
        let p = CylinderPressure::thesis_compressor();
        assert_eq!(p.cycle_deg(), 360.0);
        assert!((p.pressure_pa(0.0, &m) - 9.53e5).abs() < 1.0); // TDC: discharge
        assert!((p.pressure_pa(180.0, &m) - 1.0e5).abs() < 1.0); // BDC: suction
        assert!((p.pressure_pa(90.0, &m) - 1.0e5).abs() < 1.0); // suction stroke
        // compression stroke rises monotonically
        let mut last = 0.0;
        for k in 180..=360 {
            let v = p.pressure_pa(k as f64, &m);
            assert!(v >= last - 1e-9);
            last = v;
        }
    }

    #[test]
    fn engine_cycle_shape() {
        let m = SliderCrank::thesis_engine();
        let p = CylinderPressure::thesis_engine(3000.0);
        assert_eq!(p.cycle_deg(), 720.0);
        assert_eq!(p.pressure_pa(90.0, &m), 1.0e5);
        assert_eq!(p.pressure_pa(700.0, &m), 1.1e5);
        let peak = (0..720).map(|k| p.pressure_pa(k as f64, &m)).fold(0.0, f64::max);
        assert!(peak > 2.5e6 && peak < 5.0e6, "peak {peak}");
        // continuity at BDC (intake → compression)
        assert!((p.pressure_pa(180.0, &m) - 1.0e5).abs() < 1.0);
        if let CylinderPressure::Engine(e) = &p {
            let q = e.heat_release_for_pressure_at(360.0, 3.0e6, &m).unwrap();
            let mut e2 = e.clone();
            e2.heat_release_j = q;
            assert!((e2.pressure_pa(360.0, &m) - 3.0e6).abs() < 1e-3);
        }
    }

    #[test]
    fn table_periodic_and_errors() {
        let t = PressureTable::parse_csv("deg,pa\n0,1\n90,3\n180,1\n", "mem", 360.0).unwrap();
        assert!((t.pressure_pa(45.0) - 2.0).abs() < 1e-12);
        assert!((t.pressure_pa(270.0) - 1.0).abs() < 1e-12);
        assert!((t.pressure_pa(405.0) - 2.0).abs() < 1e-12);
        let t2 = PressureTable::parse_csv("10,2\n350,4\n", "mem", 360.0).unwrap();
        assert!((t2.pressure_pa(0.0) - 3.0).abs() < 1e-12);
        assert!((t2.pressure_pa(355.0) - 3.5).abs() < 1e-12);
        assert!((t2.pressure_pa(15.0) - (2.0 + 2.0 * 5.0 / 340.0)).abs() < 1e-12);
        match PressureTable::parse_csv("0,1\n90,x\n", "f.csv", 360.0) {
            Err(LoadsError::Parse { line, path, .. }) => {
                assert_eq!(line, 2);
                assert_eq!(path, "f.csv");
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(PressureTable::from_csv(Path::new("/nonexistent.csv"), 360.0), Err(LoadsError::Io { .. })));
    }

    #[test]
    fn serde_tagged() {
        let s = r#"{"model":"compressor","suction_pressure_pa":1e5,"discharge_pressure_pa":8e5}"#;
        let p: CylinderPressure = serde_json::from_str(s).unwrap();
        p.validate().unwrap();
        let bad = r#"{"model":"compressor","suction_pressure_pa":1e5,"discharge_pressure_pa":8e5,"typo":1}"#;
        assert!(serde_json::from_str::<CylinderPressure>(bad).is_err());
    }
}
