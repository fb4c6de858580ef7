//! Slider-crank multibody model (piston – connecting rod – crank), Newton–Euler form.
//!
//! Source: Estupiñán's thesis §2.3 (Eq. 2.6–2.19) and appendix A (matrix form, cases I and II).
//!
//! # Frames and sign conventions (crate-wide)
//! * Inertial frame (X, Y, Z) at the main-bearing centre O; X along the cylinder axis, the
//!   cylinder head on the +X side; Z = crankshaft axis; θ about +Z (from +X toward +Y).
//! * Crank pin A at `C + rc (cos θ, sin θ, −hp)` (Eq. 2.6: `B3r = {rc, 0, −hp}`), where C is
//!   the crank (journal) centre: C = O in case I, C = (x_C, y_C) in case II (Eq. 2.9).
//! * Rod angle α as in Eq. 2.6: the vector from piston pin B to crank pin A is
//!   `l (−cos α, sin α, 0)`, so `l sin α = y_C + rc sin θ` and
//!   `x_B = x_C + rc cos θ + l cos α`. TDC (piston furthest out, minimum cylinder volume) is
//!   therefore at θ = 0 (mod 2π). Note the thesis' compressor plots use θc = θ + 180°
//!   (TDC at θc = 180°, Fig. 6.2); see `crate::loads`.
//! * Velocities/accelerations: Eq. 2.7/2.8 (case I) and Eq. 2.10/2.11 (case II).
//!
//! # Equations (one row each of the 16×16 system `A b = c`, Eq. 2.19 / App. A)
//! Force names (all in the inertial frame, N): `f_B` = force piston → rod at B,
//! `N` = cylinder wall → piston (Y, Z), `f_A` = force rod → crank at A,
//! `f_C` = force crank → support at C (case I: the bearing load; case II: only the axial part
//! `f_Cz`, the radial part being minus the given film force), `M_C` = moment crank → support
//! about X, Y. Gravity `g` is a 3-vector (App. A uses g along −Z, vertical crankshaft).
//! * rows 1–3: piston (Eq. 2.18): `m_p ẍ_B = −f_Bx − (P − P_case) A_p + m_p g_x`, `0 = −f_By + N_y + m_p g_y`,
//!   `0 = −f_Bz + N_z + m_p g_z`.
//! * rows 4–6: rod forces (Eq. 2.16): `m_cr a_cr = f_B − f_A + m_cr g`, with
//!   `a_cr = {ẍ_B + r_cr(α̇² cos α + α̈ sin α), r_cr(α̈ cos α − α̇² sin α), 0}` (r_cr measured from B).
//! * row 7: rod out-of-plane moment about B (rod pins carry no bending moment): `l f_Az = r_cr m_cr g_z`.
//! * row 8: rod moment about B, Z (Eq. 2.17): `l sα f_Ax + l cα f_Ay + m_cr r_cr sα ẍ_B + I_B α̈
//!   = m_cr r_cr (cα g_y + sα g_x)`, `I_B = I_cr,cm + m_cr r_cr²`.
//! * rows 9–11: crank forces (Eq. 2.14): `m_c a_cm = f_A − f_C + m_c g` (case I) or
//!   `m_c a_cm = f_A + F_film + m_c g − f_Cz ẑ` (case II); the crank centre of mass sits at
//!   `e_c` from C at angle `θ + φ_c`, so `a_cm = a_C + e_c (θ̈ (−sψ, cψ) − θ̇² (cψ, sψ))`, ψ = θ + φ_c.
//!   This is the thesis' separate unbalance force `f_ub` of Eq. 2.14 written as the motion of
//!   the crank's mass centre.
//! * rows 12–13: crank moments about C, X and Y (Eq. 2.15, no tilt): `M_C = r_A × f_A + r_cm × m_c g`.
//! * row 14: crank moment about C, Z (Eq. 2.15): `I_cz θ̈ + rc sθ f_Ax − rc cθ f_Ay − τ_z
//!   + m_c e_c (cψ ÿ_C − sψ ẍ_C) = m_c e_c (cψ g_y − sψ g_x) + τ_film`.
//! * rows 15–16: acceleration constraints (Eq. 2.8 / 2.11).
//!
//! Unknown vectors (orders as `b(I)`, `b(II)` of Eq. 2.19):
//! * case I : `{f_Bx, f_By, f_Bz, N_y, N_z, f_Ax, f_Ay, f_Az, f_Cx, f_Cy, f_Cz, M_Cx, M_Cy, θ̈, ẍ_B, α̈}`
//! * case II: `{f_Bx, f_By, f_Bz, N_y, N_z, f_Ax, f_Ay, f_Az, f_Cz, M_Cx, M_Cy, θ̈, ẍ_B, α̈, ẍ_C, ÿ_C}`
//!
//! With a prescribed speed (`Drive::ConstantSpeed`) θ̈ = 0 is known and its column is
//! replaced by the drive torque τ_z (coefficient −1 in row 14), so the system stays 16×16.
//!
//! # Where this differs from appendix A as printed (checked against independent physics,
//! see `tests/mechanism.rs`)
//! * App. A's case-I rows 12–13 omit the `hp` terms of `r_A × f_A` that Eq. 2.15 contains
//!   (`B3r = {rc, 0, −hp}`); they are kept here (hp = 0 reproduces App. A).
//! * The z-rows of App. A are not mutually consistent in sign (row 6 `f_Bz + f_Az = m_cr g`,
//!   row 9 `f_Az + f_Cz = m_c g`, row 10 `l f_Az = r_cr m_cr g` do not sum to the total weight).
//!   Here one convention (f_A acts on the crank, −f_A on the rod) is used for every
//!   component; the axial forces then balance the total weight exactly.
//! * App. A's crank rows carry no unbalance; the crank mass-centre eccentricity `e_c` (listed
//!   in Table 1 of paper J2 and as `m_ub, r_ub` in J1) is included here.
//! * App. A's `I_crz` multiplies α̈ in the moment about B, so it is the inertia about the
//!   piston pin; this struct takes the inertia about the rod's own mass centre and shifts it.
//! * The in-plane rows of App. A (1, 2, 4, 5, 11, 14, 15, 16 of case I) are reproduced exactly
//!   (a unit test compares against the literal App. A matrix).

use nalgebra::{SMatrix, SVector};
use serde::Deserialize;
use thiserror::Error;

/// 16×16 system matrix of Eq. 2.19.
pub type Mat16 = SMatrix<f64, 16, 16>;
/// 16-vector (unknowns `b` or right-hand side `c`).
pub type Vec16 = SVector<f64, 16>;

/// Standard gravity (m/s²).
pub const G0_M_S2: f64 = 9.80665;

/// Errors of the mechanism model.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MechError {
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
    /// A torque–speed table that cannot be interpolated.
    #[error("invalid torque-speed curve: {reason}")]
    InvalidCurve {
        /// What is wrong with it.
        reason: String,
    },
    /// A state or load component that is NaN or infinite.
    #[error("non-finite input `{field}` = {value}")]
    NonFinite {
        /// Input name.
        field: &'static str,
        /// Offending value.
        value: f64,
    },
    /// The rod cannot reach the crank pin (|sin α| ≥ 1), e.g. y_C too large.
    #[error("geometry locks up: sin(alpha) = {sin_alpha} (|sin alpha| must be < 1)")]
    Lockup {
        /// sin α of the connecting-rod angle that was computed (dimensionless).
        sin_alpha: f64,
    },
    /// The 16×16 system could not be solved.
    #[error("singular multibody system at theta = {theta_rad} rad")]
    Singular {
        /// Crank angle θ where it happened (rad).
        theta_rad: f64,
    },
}

/// Which restriction applies to the crank centre C (thesis §2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Case {
    /// Case I: C fixed at O; the reactions at C (= bearing load for the prescribed motion) are unknowns.
    FixedCrank,
    /// Case II: C free in X and Y, carried by the given film force; ẍ_C, ÿ_C are unknowns.
    FloatingCrank,
}

/// Motor torque as a table of (speed rpm, torque N·m), linearly interpolated.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueSpeedCurve {
    /// `[speed_rpm, torque_n_m]` pairs, speed strictly increasing. Outside the table the end
    /// values are held (extrapolating a motor curve beyond measured data is not trustworthy).
    pub points_rpm_n_m: Vec<[f64; 2]>,
}

impl TorqueSpeedCurve {
    /// Build and validate a curve.
    pub fn new(points_rpm_n_m: Vec<[f64; 2]>) -> Result<Self, MechError> {
        let c = Self { points_rpm_n_m };
        c.validate()?;
        Ok(c)
    }

    /// Check: at least two points, finite, speeds strictly increasing.
    pub fn validate(&self) -> Result<(), MechError> {
        let p = &self.points_rpm_n_m;
        if p.len() < 2 {
            return Err(MechError::InvalidCurve { reason: format!("need at least 2 points, got {}", p.len()) });
        }
        for (i, q) in p.iter().enumerate() {
            if !q[0].is_finite() || !q[1].is_finite() {
                return Err(MechError::InvalidCurve { reason: format!("point {i} is not finite: {q:?}") });
            }
            if i > 0 && q[0] <= p[i - 1][0] {
                return Err(MechError::InvalidCurve { reason: format!("speeds must increase strictly: point {i} ({} rpm) after {} rpm", q[0], p[i - 1][0]) });
            }
        }
        Ok(())
    }

    /// Torque (N·m) at a shaft speed given in rad/s.
    pub fn torque_n_m(&self, speed_rad_s: f64) -> f64 {
        let rpm = speed_rad_s * 60.0 / (2.0 * std::f64::consts::PI);
        let p = &self.points_rpm_n_m;
        let (first, last) = (p[0], p[p.len() - 1]);
        if rpm <= first[0] {
            return first[1];
        }
        if rpm >= last[0] {
            return last[1];
        }
        // Few points: a linear scan is as fast as a binary search.
        for w in p.windows(2) {
            if rpm <= w[1][0] {
                let t = (rpm - w[0][0]) / (w[1][0] - w[0][0]);
                return w[0][1] + t * (w[1][1] - w[0][1]);
            }
        }
        last[1]
    }

    /// Motor curve of the hermetic compressor, thesis Fig. 6.3 (after Rigola, 2002).
    ///
    /// APPROXIMATE: the thesis gives only the plot (2500–3000 rpm, 0–1.5 N·m), no numbers.
    /// The points follow the usual induction-motor shape between breakdown and synchronous
    /// speed (3000 rpm, 2-pole 50 Hz, zero torque). With the default compressor cycle of
    /// `crate::loads` the mean drive torque is ≈ 0.20 N·m, which this curve delivers at
    /// ≈ 2985 rpm, close to the thesis' operating speed Ω = 312 rad/s = 2980 rpm (Table 6.1).
    pub fn thesis_compressor_motor() -> Self {
        Self { points_rpm_n_m: vec![[2500.0, 1.50], [2600.0, 1.45], [2700.0, 1.35], [2800.0, 1.18], [2900.0, 0.92], [2950.0, 0.65], [3000.0, 0.0]] }
    }
}

/// How the crank speed is determined.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum Drive {
    /// θ̇ = Ω prescribed (taken from the state), θ̈ = 0; the drive torque τ_z is an unknown.
    /// Default because the thesis' engine results are at fixed speeds (Table 6.3).
    #[default]
    ConstantSpeed,
    /// τ_z from a motor torque–speed curve (thesis Fig. 6.3); θ̈ is an unknown.
    MotorCurve {
        /// Motor torque τ_z (N·m) against crank speed (rpm).
        curve: TorqueSpeedCurve,
    },
    /// Constant applied torque (N·m); θ̈ is an unknown. Mainly for tests.
    ConstantTorque {
        /// Applied torque τ_z (N·m).
        torque_n_m: f64,
    },
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -G0_M_S2]
}

/// Slider-crank parameters (SI units).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SliderCrank {
    /// Crank radius r_c (m), crank centre to crank-pin centre.
    pub crank_radius_m: f64,
    /// Connecting-rod length l (m), pin to pin.
    pub rod_length_m: f64,
    /// Distance r_cr (m) from the piston pin B to the rod's centre of mass, along the rod
    /// (App. A / Eq. 2.16 measure r_cr from B: `a_cr = a_B + α̇×α̇×r_cr + α̈×r_cr`).
    pub rod_cm_from_piston_pin_m: f64,
    /// Rod mass m_cr (kg).
    pub rod_mass_kg: f64,
    /// Rod moment of inertia about its own centre of mass, Z axis (kg·m²).
    /// (App. A's I_crz about B equals this plus m_cr r_cr².)
    pub rod_inertia_cm_kg_m2: f64,
    /// Piston mass m_p (kg), pin included.
    pub piston_mass_kg: f64,
    /// Piston crown area A_p (m²).
    pub piston_area_m2: f64,
    /// Crank mass m_c (kg): the mass that moves with the journal centre C (case II) and whose
    /// centre of mass is offset by `crank_cm_eccentricity_m`.
    pub crank_mass_kg: f64,
    /// Distance e_c (m) from C to the crank's centre of mass (thesis e_c; J1: r_ub). ≥ 0.
    #[serde(default)]
    pub crank_cm_eccentricity_m: f64,
    /// Angle (rad) of the crank's mass centre ahead of the crank-pin direction. Default 0:
    /// mass centre on the crank-pin side, as in Eq. 2.15 (`rC−cm = {e_c, 0, 0}` in B3);
    /// π describes a counterweight.
    #[serde(default)]
    pub crank_cm_phase_rad: f64,
    /// Crank (with rotor) moment of inertia about the rotation axis through C (kg·m²), I_cz.
    pub crank_inertia_kg_m2: f64,
    /// Axial offset h_p (m) of the crank-pin/rod plane from the bearing mid-plane (Eq. 2.6).
    /// Default 0: App. A case I/II rows are written for h_p = 0; it only changes M_C.
    #[serde(default)]
    pub crank_pin_axial_offset_m: f64,
    /// Gravity vector (m/s²) in the inertial frame. Default (0, 0, −g0): App. A's vertical
    /// crankshaft (hermetic compressor), gravity then loads only the axial reactions.
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: [f64; 3],
    /// Pressure (Pa) on the underside of the piston. The piston force is
    /// `(P − P_case) A_p`. Default 0: pressures are then net/gauge, as App. A's `−P A_p`.
    #[serde(default)]
    pub crankcase_pressure_pa: f64,
    /// Speed law.
    #[serde(default)]
    pub drive: Drive,
}

/// State of the mechanism. Case I ignores the crank-centre fields (C stays at O).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MechState {
    /// Crank angle θ (rad); TDC at 0.
    pub theta_rad: f64,
    /// Crank speed θ̇ (rad/s).
    pub theta_dot_rad_s: f64,
    /// Crank-centre position x_C, y_C (m) (case II).
    pub x_c_m: f64,
    /// See `x_c_m`.
    pub y_c_m: f64,
    /// Crank-centre velocity (m/s) (case II).
    pub x_c_dot_m_s: f64,
    /// See `x_c_dot_m_s`.
    pub y_c_dot_m_s: f64,
}

impl MechState {
    /// State with the crank centre at O and at rest (case I, or case II centred).
    pub fn centred(theta_rad: f64, theta_dot_rad_s: f64) -> Self {
        Self { theta_rad, theta_dot_rad_s, ..Self::default() }
    }
}

/// External loads other than the gas pressure.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExternalLoads {
    /// Film force on the crank journal (N), X and Y (used in case II only).
    pub film_force_xy_n: [f64; 2],
    /// Film (friction) torque on the journal about +Z (N·m); 0 if not modelled.
    pub film_torque_n_m: f64,
    /// Absolute cylinder pressure (Pa).
    pub cylinder_pressure_pa: f64,
}

/// Position and velocity level kinematics (exact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Piston-pin position x_B (m).
    pub x_b_m: f64,
    /// Piston velocity ẋ_B (m/s).
    pub x_b_dot_m_s: f64,
    /// Rod angle α (rad).
    pub alpha_rad: f64,
    /// Rod angular rate α̇ (rad/s) (rod rotates by −α̇ about +Z, Eq. 2.5 ff.).
    pub alpha_dot_rad_s: f64,
}

/// Result of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MechSolution {
    /// Crank angular acceleration θ̈ (rad/s²); 0 under `Drive::ConstantSpeed`.
    pub theta_ddot_rad_s2: f64,
    /// Piston acceleration ẍ_B (m/s²).
    pub x_b_ddot_m_s2: f64,
    /// Rod angular acceleration α̈ (rad/s²).
    pub alpha_ddot_rad_s2: f64,
    /// Crank-centre acceleration ẍ_C (m/s²); 0 in case I.
    pub x_c_ddot_m_s2: f64,
    /// Crank-centre acceleration ÿ_C (m/s²); 0 in case I.
    pub y_c_ddot_m_s2: f64,
    /// Kinematics at this state.
    pub kin: Kinematics,
    /// Force piston → rod at the piston pin B (N), X, Y, Z.
    pub f_b_n: [f64; 3],
    /// Cylinder wall → piston (N), Y and Z (side thrust).
    pub piston_normal_yz_n: [f64; 2],
    /// Force rod → crank at the crank pin A (N), X, Y, Z.
    pub f_a_n: [f64; 3],
    /// Force crank → support at C (N), X, Y, Z. Case I: the reaction; case II: X, Y are minus
    /// the given film force, Z the axial reaction.
    pub f_c_n: [f64; 3],
    /// Moment crank → support about X and Y at C (N·m).
    pub m_c_n_m: [f64; 2],
    /// Drive torque τ_z on the crank (N·m).
    pub drive_torque_n_m: f64,
    /// In-plane load the crank exerts on the bearing (N) (= `f_c_n[0..2]`).
    pub bearing_load_xy_n: [f64; 2],
}

impl MechSolution {
    /// Magnitude (N) of the in-plane bearing load.
    pub fn bearing_load_n(&self) -> f64 {
        self.bearing_load_xy_n[0].hypot(self.bearing_load_xy_n[1])
    }
}

fn check_finite(field: &'static str, value: f64) -> Result<(), MechError> {
    if value.is_finite() { Ok(()) } else { Err(MechError::NonFinite { field, value }) }
}

fn check_range(field: &'static str, value: f64, ok: bool, allowed: &'static str) -> Result<(), MechError> {
    if value.is_finite() && ok { Ok(()) } else { Err(MechError::InvalidParameter { field, value, allowed }) }
}

impl SliderCrank {
    /// Validate every parameter; the error names the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), MechError> {
        let rc = self.crank_radius_m;
        check_range("crank_radius_m", rc, rc > 0.0, "> 0")?;
        check_range("rod_length_m", self.rod_length_m, self.rod_length_m > rc, "> crank_radius_m (else the mechanism locks)")?;
        check_range("rod_cm_from_piston_pin_m", self.rod_cm_from_piston_pin_m, (0.0..=self.rod_length_m).contains(&self.rod_cm_from_piston_pin_m), "0 ..= rod_length_m")?;
        check_range("rod_mass_kg", self.rod_mass_kg, self.rod_mass_kg >= 0.0, ">= 0")?;
        check_range("rod_inertia_cm_kg_m2", self.rod_inertia_cm_kg_m2, self.rod_inertia_cm_kg_m2 >= 0.0, ">= 0")?;
        check_range("piston_mass_kg", self.piston_mass_kg, self.piston_mass_kg >= 0.0, ">= 0")?;
        check_range("piston_area_m2", self.piston_area_m2, self.piston_area_m2 > 0.0, "> 0")?;
        check_range("crank_mass_kg", self.crank_mass_kg, self.crank_mass_kg > 0.0, "> 0 (case II divides by it)")?;
        check_range("crank_cm_eccentricity_m", self.crank_cm_eccentricity_m, self.crank_cm_eccentricity_m >= 0.0, ">= 0")?;
        check_range("crank_cm_phase_rad", self.crank_cm_phase_rad, self.crank_cm_phase_rad.abs() <= 2.0 * std::f64::consts::PI, "-2π ..= 2π")?;
        check_range("crank_inertia_kg_m2", self.crank_inertia_kg_m2, self.crank_inertia_kg_m2 > 0.0, "> 0 (θ̈ divides by it)")?;
        check_range("crank_pin_axial_offset_m", self.crank_pin_axial_offset_m, true, "finite")?;
        for g in self.gravity_m_s2 {
            check_range("gravity_m_s2", g, g.abs() < 1e4, "finite, |g| < 1e4")?;
        }
        check_range("crankcase_pressure_pa", self.crankcase_pressure_pa, self.crankcase_pressure_pa >= 0.0, ">= 0")?;
        match &self.drive {
            Drive::ConstantSpeed => {}
            Drive::MotorCurve { curve } => curve.validate()?,
            Drive::ConstantTorque { torque_n_m } => check_range("drive.torque_n_m", *torque_n_m, true, "finite")?,
        }
        Ok(())
    }

    /// Stroke (m) = 2 r_c.
    pub fn stroke_m(&self) -> f64 {
        2.0 * self.crank_radius_m
    }

    /// Swept volume (m³) = A_p · stroke.
    pub fn swept_volume_m3(&self) -> f64 {
        self.piston_area_m2 * self.stroke_m()
    }

    /// Exact piston-pin position x_B(θ) (m) with C at O:
    /// `x_B = rc cos θ + sqrt(l² − rc² sin² θ)`.
    pub fn piston_position_m(&self, theta_rad: f64) -> f64 {
        let (rc, l) = (self.crank_radius_m, self.rod_length_m);
        let s = theta_rad.sin();
        rc * theta_rad.cos() + (l * l - rc * rc * s * s).sqrt()
    }

    /// Exact piston velocity dx_B/dt (m/s) with C at O.
    pub fn piston_velocity_m_s(&self, theta_rad: f64, theta_dot_rad_s: f64) -> f64 {
        let (rc, l) = (self.crank_radius_m, self.rod_length_m);
        let (s, c) = theta_rad.sin_cos();
        let root = (l * l - rc * rc * s * s).sqrt();
        -rc * theta_dot_rad_s * s * (1.0 + rc * c / root)
    }

    /// Piston distance from TDC (m), 0 at TDC, `2 rc` at BDC (C at O).
    pub fn piston_displacement_from_tdc_m(&self, theta_rad: f64) -> f64 {
        self.crank_radius_m + self.rod_length_m - self.piston_position_m(theta_rad)
    }

    /// d(displacement from TDC)/dθ (m/rad) (C at O).
    pub fn piston_displacement_rate_m_per_rad(&self, theta_rad: f64) -> f64 {
        -self.piston_velocity_m_s(theta_rad, 1.0)
    }

    /// Position- and velocity-level kinematics for a state (case I uses C = O).
    pub fn kinematics(&self, case: Case, state: &MechState) -> Result<Kinematics, MechError> {
        let (rc, l) = (self.crank_radius_m, self.rod_length_m);
        let (xc, yc, vxc, vyc) = match case {
            Case::FixedCrank => (0.0, 0.0, 0.0, 0.0),
            Case::FloatingCrank => (state.x_c_m, state.y_c_m, state.x_c_dot_m_s, state.y_c_dot_m_s),
        };
        let (st, ct) = state.theta_rad.sin_cos();
        let w = state.theta_dot_rad_s;
        let sa = (yc + rc * st) / l; // Eq. 2.6 / 2.9, Y row
        if sa.abs() >= 1.0 || !sa.is_finite() {
            return Err(MechError::Lockup { sin_alpha: sa });
        }
        let ca = (1.0 - sa * sa).sqrt();
        let alpha = sa.asin();
        let alpha_dot = (rc * w * ct + vyc) / (l * ca); // Eq. 2.7 / 2.10, second row
        let x_b = xc + rc * ct + l * ca;
        let x_b_dot = vxc - rc * w * st - l * sa * alpha_dot; // Eq. 2.7 / 2.10, first row
        Ok(Kinematics { x_b_m: x_b, x_b_dot_m_s: x_b_dot, alpha_rad: alpha, alpha_dot_rad_s: alpha_dot })
    }

    /// Assemble `A`, `c` of Eq. 2.19 (see the module doc for the rows and unknown order).
    pub fn assemble(&self, case: Case, state: &MechState, loads: &ExternalLoads) -> Result<(Mat16, Vec16, Kinematics), MechError> {
        check_finite("theta_rad", state.theta_rad)?;
        check_finite("theta_dot_rad_s", state.theta_dot_rad_s)?;
        check_finite("cylinder_pressure_pa", loads.cylinder_pressure_pa)?;
        check_finite("film_torque_n_m", loads.film_torque_n_m)?;
        if case == Case::FloatingCrank {
            check_finite("x_c_m", state.x_c_m)?;
            check_finite("y_c_m", state.y_c_m)?;
            check_finite("x_c_dot_m_s", state.x_c_dot_m_s)?;
            check_finite("y_c_dot_m_s", state.y_c_dot_m_s)?;
            check_finite("film_force_x_n", loads.film_force_xy_n[0])?;
            check_finite("film_force_y_n", loads.film_force_xy_n[1])?;
        }
        let kin = self.kinematics(case, state)?;
        let (rc, l) = (self.crank_radius_m, self.rod_length_m);
        let (mp, mcr, mc) = (self.piston_mass_kg, self.rod_mass_kg, self.crank_mass_kg);
        let rcr = self.rod_cm_from_piston_pin_m;
        let i_b = self.rod_inertia_cm_kg_m2 + mcr * rcr * rcr;
        let icz = self.crank_inertia_kg_m2;
        let hp = self.crank_pin_axial_offset_m;
        let ec = self.crank_cm_eccentricity_m;
        let [gx, gy, gz] = self.gravity_m_s2;
        let (st, ct) = state.theta_rad.sin_cos();
        let (sp, cp) = (state.theta_rad + self.crank_cm_phase_rad).sin_cos();
        let w = state.theta_dot_rad_s;
        let (sa, ca) = kin.alpha_rad.sin_cos();
        let ad = kin.alpha_dot_rad_s;
        let gas = (loads.cylinder_pressure_pa - self.crankcase_pressure_pa) * self.piston_area_m2;

        // Column indices. Shared: 0 fBx 1 fBy 2 fBz 3 Ny 4 Nz 5 fAx 6 fAy 7 fAz.
        let (fbx, fby, fbz, ny, nz, fax, fay, faz) = (0, 1, 2, 3, 4, 5, 6, 7);
        // Case-specific columns; `None` = not an unknown in this case.
        let (fcx, fcy, fcz, mcx, mcy, th, xb, al, xc, yc) = match case {
            Case::FixedCrank => (Some(8), Some(9), 10, 11, 12, 13, 14, 15, None, None),
            Case::FloatingCrank => (None, None, 8, 9, 10, 11, 12, 13, Some(14), Some(15)),
        };
        // Drive: either θ̈ (known = 0) with τ unknown in column `th`, or θ̈ unknown and τ known.
        let (theta_dd_unknown, tau_known) = match &self.drive {
            Drive::ConstantSpeed => (false, 0.0),
            Drive::MotorCurve { curve } => (true, curve.torque_n_m(w)),
            Drive::ConstantTorque { torque_n_m } => (true, *torque_n_m),
        };

        let mut a = Mat16::zeros();
        let mut c = Vec16::zeros();
        // θ̈ coefficient helper: only enters A when θ̈ is unknown (θ̈ = 0 otherwise).
        let put_thdd = |a: &mut Mat16, row: usize, coef: f64| {
            if theta_dd_unknown {
                a[(row, th)] += coef;
            }
        };

        // 1-3 piston (Eq. 2.18)
        a[(0, fbx)] = 1.0;
        a[(0, xb)] = mp;
        c[0] = -gas + mp * gx;
        a[(1, fby)] = -1.0;
        a[(1, ny)] = 1.0;
        c[1] = -mp * gy;
        a[(2, fbz)] = -1.0;
        a[(2, nz)] = 1.0;
        c[2] = -mp * gz;
        // 4-6 rod forces (Eq. 2.16)
        a[(3, fbx)] = 1.0;
        a[(3, fax)] = -1.0;
        a[(3, xb)] = -mcr;
        a[(3, al)] = -mcr * rcr * sa;
        c[3] = mcr * rcr * ad * ad * ca - mcr * gx;
        a[(4, fby)] = 1.0;
        a[(4, fay)] = -1.0;
        a[(4, al)] = -mcr * rcr * ca;
        c[4] = -mcr * rcr * ad * ad * sa - mcr * gy;
        a[(5, fbz)] = 1.0;
        a[(5, faz)] = -1.0;
        c[5] = -mcr * gz;
        // 7 rod out-of-plane moment about B
        a[(6, faz)] = l;
        c[6] = rcr * mcr * gz;
        // 8 rod moment about B, Z (Eq. 2.17)
        a[(7, fax)] = l * sa;
        a[(7, fay)] = l * ca;
        a[(7, xb)] = mcr * rcr * sa;
        a[(7, al)] = i_b;
        c[7] = mcr * rcr * (ca * gy + sa * gx);
        // 9-11 crank forces (Eq. 2.14)
        a[(8, fax)] = 1.0;
        put_thdd(&mut a, 8, mc * ec * sp);
        c[8] = -mc * gx - mc * ec * w * w * cp;
        a[(9, fay)] = 1.0;
        put_thdd(&mut a, 9, -mc * ec * cp);
        c[9] = -mc * gy - mc * ec * w * w * sp;
        match (fcx, fcy, xc, yc) {
            (Some(fcx), Some(fcy), _, _) => {
                a[(8, fcx)] = -1.0;
                a[(9, fcy)] = -1.0;
            }
            (_, _, Some(xc), Some(yc)) => {
                a[(8, xc)] = -mc;
                a[(9, yc)] = -mc;
                c[8] -= loads.film_force_xy_n[0];
                c[9] -= loads.film_force_xy_n[1];
            }
            _ => unreachable!("every case has either reactions or C accelerations"),
        }
        a[(10, faz)] = 1.0;
        a[(10, fcz)] = -1.0;
        c[10] = -mc * gz;
        // 12-13 crank moments about C, X and Y (Eq. 2.15 with β = Γ = 0)
        a[(11, fay)] = hp;
        a[(11, faz)] = rc * st;
        a[(11, mcx)] = -1.0;
        c[11] = -mc * ec * sp * gz;
        a[(12, fax)] = -hp;
        a[(12, faz)] = -rc * ct;
        a[(12, mcy)] = -1.0;
        c[12] = mc * ec * cp * gz;
        // 14 crank moment about C, Z (Eq. 2.15)
        a[(13, fax)] = rc * st;
        a[(13, fay)] = -rc * ct;
        c[13] = mc * ec * (cp * gy - sp * gx) + loads.film_torque_n_m;
        if theta_dd_unknown {
            a[(13, th)] = icz;
            c[13] += tau_known;
        } else {
            a[(13, th)] = -1.0; // column holds τ_z
        }
        if let (Some(xc), Some(yc)) = (xc, yc) {
            a[(13, xc)] = -mc * ec * sp;
            a[(13, yc)] = mc * ec * cp;
        }
        // 15-16 acceleration constraints (Eq. 2.8 / 2.11)
        put_thdd(&mut a, 14, rc * st);
        a[(14, xb)] = 1.0;
        a[(14, al)] = l * sa;
        c[14] = -rc * w * w * ct - l * ad * ad * ca;
        put_thdd(&mut a, 15, -rc * ct);
        a[(15, al)] = l * ca;
        c[15] = -rc * w * w * st + l * ad * ad * sa;
        if let (Some(xc), Some(yc)) = (xc, yc) {
            a[(14, xc)] = -1.0;
            a[(15, yc)] = -1.0;
        }
        Ok((a, c, kin))
    }

    /// Solve the multibody system for a state (the call the time integrator makes).
    ///
    /// `film_force_xy_n` is the film force on the crank journal (used in case II only);
    /// `cylinder_pressure_pa` is absolute (the crankcase pressure is subtracted).
    pub fn solve(&self, case: Case, state: &MechState, film_force_xy_n: [f64; 2], cylinder_pressure_pa: f64) -> Result<MechSolution, MechError> {
        self.solve_with(case, state, &ExternalLoads { film_force_xy_n, film_torque_n_m: 0.0, cylinder_pressure_pa })
    }

    /// As `solve`, with a film friction torque as well.
    pub fn solve_with(&self, case: Case, state: &MechState, loads: &ExternalLoads) -> Result<MechSolution, MechError> {
        let (a, c, kin) = self.assemble(case, state, loads)?;
        let b = a.lu().solve(&c).ok_or(MechError::Singular { theta_rad: state.theta_rad })?;
        if b.iter().any(|v| !v.is_finite()) {
            return Err(MechError::Singular { theta_rad: state.theta_rad });
        }
        let th_col = if case == Case::FixedCrank { 13 } else { 11 };
        // Column `th_col` holds τ_z under a prescribed speed, θ̈ otherwise.
        let (theta_dd, tau) = match &self.drive {
            Drive::ConstantSpeed => (0.0, b[th_col]),
            Drive::MotorCurve { curve } => (b[th_col], curve.torque_n_m(state.theta_dot_rad_s)),
            Drive::ConstantTorque { torque_n_m } => (b[th_col], *torque_n_m),
        };
        let sol = match case {
            Case::FixedCrank => MechSolution {
                theta_ddot_rad_s2: theta_dd,
                x_b_ddot_m_s2: b[14],
                alpha_ddot_rad_s2: b[15],
                x_c_ddot_m_s2: 0.0,
                y_c_ddot_m_s2: 0.0,
                kin,
                f_b_n: [b[0], b[1], b[2]],
                piston_normal_yz_n: [b[3], b[4]],
                f_a_n: [b[5], b[6], b[7]],
                f_c_n: [b[8], b[9], b[10]],
                m_c_n_m: [b[11], b[12]],
                drive_torque_n_m: tau,
                bearing_load_xy_n: [b[8], b[9]],
            },
            Case::FloatingCrank => {
                let [fx, fy] = loads.film_force_xy_n;
                MechSolution {
                    theta_ddot_rad_s2: theta_dd,
                    x_b_ddot_m_s2: b[12],
                    alpha_ddot_rad_s2: b[13],
                    x_c_ddot_m_s2: b[14],
                    y_c_ddot_m_s2: b[15],
                    kin,
                    f_b_n: [b[0], b[1], b[2]],
                    piston_normal_yz_n: [b[3], b[4]],
                    f_a_n: [b[5], b[6], b[7]],
                    f_c_n: [-fx, -fy, b[8]],
                    m_c_n_m: [b[9], b[10]],
                    drive_torque_n_m: tau,
                    bearing_load_xy_n: [-fx, -fy],
                }
            }
        };
        Ok(sol)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn mech() -> SliderCrank {
        SliderCrank {
            crank_radius_m: 0.05,
            rod_length_m: 0.17,
            rod_cm_from_piston_pin_m: 0.12,
            rod_mass_kg: 1.5,
            rod_inertia_cm_kg_m2: 0.006,
            piston_mass_kg: 0.5,
            piston_area_m2: 7e-3,
            crank_mass_kg: 5.0,
            crank_cm_eccentricity_m: 0.0,
            crank_cm_phase_rad: 0.0,
            crank_inertia_kg_m2: 0.1,
            crank_pin_axial_offset_m: 0.0,
            gravity_m_s2: [0.0; 3],
            crankcase_pressure_pa: 0.0,
            drive: Drive::ConstantSpeed,
        }
    }

    #[test]
    fn kinematics_closed_form() {
        let m = mech();
        for k in 0..36 {
            let th = k as f64 * 10f64.to_radians();
            let kin = m.kinematics(Case::FixedCrank, &MechState::centred(th, 100.0)).unwrap();
            assert!((kin.x_b_m - m.piston_position_m(th)).abs() < 1e-14);
            assert!((kin.x_b_dot_m_s - m.piston_velocity_m_s(th, 100.0)).abs() < 1e-10);
        }
        assert!((m.piston_displacement_from_tdc_m(0.0)).abs() < 1e-15);
        assert!((m.piston_displacement_from_tdc_m(PI) - 0.1).abs() < 1e-14);
    }

    /// The literal App. A case-I matrix (hp = 0, e_c = 0, g = 0, its I_crz = inertia about B)
    /// gives the same in-plane unknowns as this implementation.
    #[test]
    fn matches_literal_appendix_a_in_plane() {
        let mut m = mech();
        m.drive = Drive::ConstantTorque { torque_n_m: 37.0 };
        let st = MechState::centred(0.7, 300.0);
        let p = 2.0e6;
        let sol = m.solve(Case::FixedCrank, &st, [0.0, 0.0], p).unwrap();
        let kin = sol.kin;
        let (rc, l, mp, mcr, rcr) = (m.crank_radius_m, m.rod_length_m, m.piston_mass_kg, m.rod_mass_kg, m.rod_cm_from_piston_pin_m);
        let icrz = m.rod_inertia_cm_kg_m2 + mcr * rcr * rcr;
        let icz = m.crank_inertia_kg_m2;
        let (st_, ct) = st.theta_rad.sin_cos();
        let (sa, ca) = kin.alpha_rad.sin_cos();
        let (w, ad) = (st.theta_dot_rad_s, kin.alpha_dot_rad_s);
        let mut a = Mat16::zeros();
        let rows: [[f64; 16]; 16] = [
            [1., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., mp, 0.],
            [0., -1., 0., 1., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0.],
            [0., 0., 1., 0., -1., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0.],
            [1., 0., 0., 0., 0., -1., 0., 0., 0., 0., 0., 0., 0., 0., -mcr, -mcr * rcr * sa],
            [0., 1., 0., 0., 0., 0., -1., 0., 0., 0., 0., 0., 0., 0., 0., -mcr * rcr * ca],
            [0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 0., 0., 0., 0.],
            [0., 0., 0., 0., 0., 1., 0., 0., -1., 0., 0., 0., 0., 0., 0., 0.],
            [0., 0., 0., 0., 0., 0., 1., 0., 0., -1., 0., 0., 0., 0., 0., 0.],
            [0., 0., 0., 0., 0., 0., 0., 1., 0., 0., 1., 0., 0., 0., 0., 0.],
            [0., 0., 0., 0., 0., 0., 0., l, 0., 0., 0., 0., 0., 0., 0., 0.],
            [0., 0., 0., 0., 0., l * sa, l * ca, 0., 0., 0., 0., 0., 0., 0., mcr * rcr * sa, icrz],
            [0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., ct, st_, 0., 0., 0.],
            [0., 0., 0., 0., 0., 0., 0., rc, 0., 0., 0., -st_, ct, 0., 0., 0.],
            [0., 0., 0., 0., 0., rc * st_, -rc * ct, 0., 0., 0., 0., 0., 0., icz, 0., 0.],
            [0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., rc * st_, 1., l * sa],
            [0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., -rc * ct, 0., l * ca],
        ];
        for (i, r) in rows.iter().enumerate() {
            for (j, v) in r.iter().enumerate() {
                a[(i, j)] = *v;
            }
        }
        let mut c = Vec16::zeros();
        c[0] = -p * m.piston_area_m2;
        c[3] = mcr * ad * ad * rcr * ca;
        c[4] = -mcr * ad * ad * rcr * sa;
        c[13] = 37.0;
        c[14] = -rc * w * w * ct - l * ad * ad * ca;
        c[15] = -rc * w * w * st_ + l * ad * ad * sa;
        let b = a.lu().solve(&c).unwrap();
        let mine = [sol.f_b_n[0], sol.f_b_n[1], sol.f_a_n[0], sol.f_a_n[1], sol.f_c_n[0], sol.f_c_n[1], sol.theta_ddot_rad_s2, sol.x_b_ddot_m_s2, sol.alpha_ddot_rad_s2];
        let theirs = [b[0], b[1], b[5], b[6], b[8], b[9], b[13], b[14], b[15]];
        for (x, y) in mine.iter().zip(theirs.iter()) {
            assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }

    #[test]
    fn validate_names_field() {
        let mut m = mech();
        m.rod_length_m = 0.01;
        match m.validate() {
            Err(MechError::InvalidParameter { field, value, .. }) => {
                assert_eq!(field, "rod_length_m");
                assert_eq!(value, 0.01);
            }
            other => panic!("unexpected {other:?}"),
        }
        assert!(mech().validate().is_ok());
        assert!(TorqueSpeedCurve::new(vec![[1.0, 1.0], [1.0, 2.0]]).is_err());
    }

    #[test]
    fn nonfinite_state_is_error() {
        let m = mech();
        let r = m.solve(Case::FixedCrank, &MechState::centred(f64::NAN, 1.0), [0.0; 2], 0.0);
        assert!(matches!(r, Err(MechError::NonFinite { .. })));
        let mut st = MechState::centred(0.0, 1.0);
        st.y_c_m = 1.0;
        assert!(matches!(m.solve(Case::FloatingCrank, &st, [0.0; 2], 0.0), Err(MechError::Lockup { .. })));
    }

    #[test]
    fn motor_curve_interpolates() {
        let c = TorqueSpeedCurve::thesis_compressor_motor();
        c.validate().unwrap();
        let to_rad = |rpm: f64| rpm * 2.0 * PI / 60.0;
        assert!((c.torque_n_m(to_rad(2550.0)) - 1.475).abs() < 1e-12);
        assert_eq!(c.torque_n_m(to_rad(100.0)), 1.50);
        assert_eq!(c.torque_n_m(to_rad(4000.0)), 0.0);
    }

    #[test]
    fn serde_deny_unknown() {
        let ok = r#"{"crank_radius_m":0.05,"rod_length_m":0.17,"rod_cm_from_piston_pin_m":0.12,
            "rod_mass_kg":1.5,"rod_inertia_cm_kg_m2":0.006,"piston_mass_kg":0.5,"piston_area_m2":0.007,
            "crank_mass_kg":5.0,"crank_inertia_kg_m2":0.1,
            "drive":{"mode":"motor_curve","curve":{"points_rpm_n_m":[[0,1],[10,2]]}}}"#;
        let m: SliderCrank = serde_json::from_str(ok).unwrap();
        m.validate().unwrap();
        assert_eq!(m.gravity_m_s2, [0.0, 0.0, -G0_M_S2]);
        let bad = ok.replace("\"crank_mass_kg\"", "\"crank_mas_kg\"");
        assert!(serde_json::from_str::<SliderCrank>(&bad).is_err());
    }
}
