//! Bearing geometry, injection orifices and the journal's kinematic state.
//!
//! Film thickness of an aligned rigid journal (thesis Eq. 3.3, written in the fixed
//! bearing frame so that orifices keep their bearing angles while the journal moves):
//!
//! `h(Θ, t) = c − x(t)·cos Θ − y(t)·sin Θ`,  `∂h/∂t = −ẋ cos Θ − ẏ sin Θ`
//!
//! where (x, y) is the journal centre relative to the bearing centre. With
//! e = |(x, y)| and the line of centres at ψ = atan2(y, x) this is c(1 + ε cos ϕ) with
//! ϕ = Θ − ψ − π measured from the largest gap, as in the thesis.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors in a bearing description. Every message names the field, the value and the
/// allowed range.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeometryError {
    /// A bearing or orifice dimension outside its allowed range.
    #[error("{field} = {value} is out of range: {allowed}")]
    OutOfRange {
        /// Field name (`orifices[i].…` for an orifice).
        field: String,
        /// Offending value, in the field's own units.
        value: f64,
        /// The allowed range, in words.
        allowed: String,
    },
    /// Two orifices overlap on the bearing surface.
    #[error("orifices {a} and {b} overlap (centre distance {distance_mm:.3} mm < {min_mm:.3} mm)")]
    Overlap {
        /// Index of the first orifice.
        a: usize,
        /// Index of the second orifice.
        b: usize,
        /// Centre distance along the unrolled surface [mm].
        distance_mm: f64,
        /// Smallest allowed centre distance, the mean of the two diameters [mm].
        min_mm: f64,
    },
}

fn check(field: &str, value: f64, ok: bool, allowed: &str) -> Result<(), GeometryError> {
    if ok && value.is_finite() { Ok(()) } else { Err(GeometryError::OutOfRange { field: field.to_string(), value, allowed: allowed.to_string() }) }
}

/// A radial injection orifice (thesis Fig. 4.1, 4.3). Position is fixed in the bearing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Orifice {
    /// Bearing angle Θ of the orifice centre, degrees from +X towards +Y.
    pub angle_deg: f64,
    /// Axial position of the orifice centre measured from the bearing edge z = 0, m.
    pub z_m: f64,
    /// Orifice diameter dₒ, m.
    pub diameter_m: f64,
    /// Orifice (capillary) length lₒ, m (Eq. 4.1's 3/lₒ factor).
    pub length_m: f64,
    /// Index of the injection-pressure channel feeding this orifice (a "row" of orifices
    /// sharing one injector / rule).
    #[serde(default)]
    pub channel: usize,
}

impl Orifice {
    /// Hagen–Poiseuille conductance π dₒ⁴ / (128 μ lₒ), m³/(s·Pa): Eq. 4.18 integrated
    /// over the orifice disc with a uniform film pressure.
    pub fn conductance_m3_s_pa(&self, viscosity_pa_s: f64) -> f64 {
        std::f64::consts::PI * self.diameter_m.powi(4) / (128.0 * viscosity_pa_s * self.length_m)
    }
}

/// A full 360° journal bearing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bearing {
    /// Bearing (≈ journal) radius r_b, m.
    pub radius_m: f64,
    /// Axial width l_b, m.
    pub width_m: f64,
    /// Radial clearance c_b, m.
    pub clearance_m: f64,
    /// Dynamic viscosity μ of the (isoviscous) oil, Pa·s.
    pub viscosity_pa_s: f64,
    /// Injection orifices (empty: conventional hydrodynamic lubrication).
    #[serde(default)]
    pub orifices: Vec<Orifice>,
}

impl Bearing {
    /// Aspect ratio λ = L / D.
    pub fn aspect_ratio(&self) -> f64 {
        self.width_m / (2.0 * self.radius_m)
    }

    /// Number of injection-pressure channels the orifices refer to.
    pub fn channels(&self) -> usize {
        self.orifices.iter().map(|o| o.channel + 1).max().unwrap_or(0)
    }

    /// Checks ranges; orifices must lie inside the bearing and must not overlap.
    pub fn validate(&self) -> Result<(), GeometryError> {
        check("radius_m", self.radius_m, self.radius_m > 0.0 && self.radius_m < 10.0, "0 < radius_m < 10")?;
        check("width_m", self.width_m, self.width_m > 0.0 && self.width_m < 20.0, "0 < width_m < 20")?;
        check("clearance_m", self.clearance_m, self.clearance_m > 0.0 && self.clearance_m < 0.05 * self.radius_m, "0 < clearance_m < 0.05·radius_m")?;
        check("viscosity_pa_s", self.viscosity_pa_s, self.viscosity_pa_s > 0.0 && self.viscosity_pa_s < 100.0, "0 < viscosity_pa_s < 100")?;
        for (i, o) in self.orifices.iter().enumerate() {
            let f = |n: &str| format!("orifices[{i}].{n}");
            check(&f("angle_deg"), o.angle_deg, o.angle_deg >= 0.0 && o.angle_deg < 360.0, "0 ≤ angle_deg < 360")?;
            check(&f("diameter_m"), o.diameter_m, o.diameter_m > 0.0 && o.diameter_m < self.width_m, "0 < diameter_m < width_m")?;
            check(&f("length_m"), o.length_m, o.length_m > 0.0 && o.length_m < 1.0, "0 < length_m < 1")?;
            let a = 0.5 * o.diameter_m;
            check(&f("z_m"), o.z_m, o.z_m - a > 0.0 && o.z_m + a < self.width_m, &format!("{:.4} < z_m < {:.4} (orifice inside the width)", a, self.width_m - a))?;
            check(&f("diameter_m"), o.diameter_m, o.diameter_m < std::f64::consts::PI * self.radius_m, "diameter_m < π·radius_m")?;
        }
        for i in 0..self.orifices.len() {
            for j in i + 1..self.orifices.len() {
                let (a, b) = (&self.orifices[i], &self.orifices[j]);
                let dth = wrap_pi((a.angle_deg - b.angle_deg).to_radians());
                let d = ((self.radius_m * dth).powi(2) + (a.z_m - b.z_m).powi(2)).sqrt();
                let min = 0.5 * (a.diameter_m + b.diameter_m);
                if d <= min {
                    return Err(GeometryError::Overlap { a: i, b: j, distance_mm: d * 1e3, min_mm: min * 1e3 });
                }
            }
        }
        Ok(())
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut x = a.rem_euclid(two_pi);
    if x > std::f64::consts::PI {
        x -= two_pi;
    }
    x
}

/// Kinematic state of the journal relative to the (fixed) bearing.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct JournalState {
    /// Journal-centre position relative to the bearing centre, X component, m.
    pub x_m: f64,
    /// Journal-centre position relative to the bearing centre, Y component, m.
    pub y_m: f64,
    /// Journal-centre velocity, X component, m/s.
    pub vx_m_s: f64,
    /// Journal-centre velocity, Y component, m/s.
    pub vy_m_s: f64,
    /// Journal spin Ω relative to the bearing, rad/s (positive: +Θ direction).
    pub omega_rad_s: f64,
}

impl JournalState {
    /// A journal at eccentricity ratio `eps` whose line of centres points at `psi_rad`.
    pub fn at_eccentricity(clearance_m: f64, eps: f64, psi_rad: f64, omega_rad_s: f64) -> Self {
        JournalState { x_m: eps * clearance_m * psi_rad.cos(), y_m: eps * clearance_m * psi_rad.sin(), vx_m_s: 0.0, vy_m_s: 0.0, omega_rad_s }
    }
    /// Eccentricity `e = √(x² + y²)`, m.
    pub fn eccentricity_m(&self) -> f64 {
        self.x_m.hypot(self.y_m)
    }
    /// Direction of the line of centres (towards the smallest gap), rad.
    pub fn line_of_centres_rad(&self) -> f64 {
        self.y_m.atan2(self.x_m)
    }
    /// Bearing angle of the largest gap, in [0, 2π).
    pub fn max_gap_angle_rad(&self) -> f64 {
        (self.line_of_centres_rad() + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bearing() -> Bearing {
        Bearing { radius_m: 0.03, width_m: 0.045, clearance_m: 30e-6, viscosity_pa_s: 0.01, orifices: vec![] }
    }

    #[test]
    fn validation_names_field_value_and_range() {
        let mut b = bearing();
        b.clearance_m = -1.0;
        let msg = b.validate().unwrap_err().to_string();
        assert!(msg.contains("clearance_m") && msg.contains("-1") && msg.contains("<"), "{msg}");
    }

    #[test]
    fn orifice_outside_width_is_rejected() {
        let mut b = bearing();
        b.orifices.push(Orifice { angle_deg: 90.0, z_m: 0.001, diameter_m: 0.003, length_m: 0.025, channel: 0 });
        let msg = b.validate().unwrap_err().to_string();
        assert!(msg.contains("orifices[0].z_m"), "{msg}");
    }

    #[test]
    fn overlapping_orifices_are_rejected() {
        let mut b = bearing();
        let o = Orifice { angle_deg: 90.0, z_m: 0.01, diameter_m: 0.003, length_m: 0.025, channel: 0 };
        b.orifices.push(o);
        b.orifices.push(Orifice { angle_deg: 92.0, ..o });
        assert!(matches!(b.validate(), Err(GeometryError::Overlap { .. })));
    }
}
