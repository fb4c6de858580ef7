//! Flexible crankshaft of case (III): rotating-shaft finite elements after Nelson &
//! McVaugh (1976), with the shear correction of Nelson (1980) when a shear modulus is
//! given (Timoshenko beam) and plain Euler–Bernoulli otherwise. Thesis §2.3.4, Eq. 2.20:
//!
//! ```text
//!     M q̈ = f − Ω G q̇ − K q                                    (Eq. 2.20, J2 Eq. 22)
//! ```
//!
//! (the thesis writes the gyroscopic term as `G q̇`; here `G` is the speed-independent
//! matrix and the spin speed `Ω` multiplies it explicitly, as in Nelson & McVaugh).
//! `f` holds the static preload, the rotor unbalance and the hydrodynamic bearing forces
//! (`I f = I f_pl + I f_ub + I f_b`), applied at the nodes.
//!
//! # Frames, degrees of freedom and signs
//!
//! Inertial frame I of the thesis (§2.3.1): X along the cylinder axis, Y in the crank
//! plane, Z along the shaft; spin `θ̇ = Ω` about +Z. The axial coordinate `z` of a node is
//! measured along +Z from the first node. Each node carries 4 DOF, in the order of the
//! case-III unknowns (b(III) = {…, x_C, y_C, β, Γ}, Eq. 2.19, App. A.3):
//!
//! | local | symbol | meaning                                   |
//! |-------|--------|-------------------------------------------|
//! | 0     | x      | displacement along X                      |
//! | 1     | y      | displacement along Y                      |
//! | 2     | β      | small rotation about X  (β ≈ −∂y/∂z)      |
//! | 3     | Γ      | small rotation about Y  (Γ ≈ +∂x/∂z)      |
//!
//! The slopes follow from the thesis's transformation matrices (Eq. 2.1–2.2): body frame
//! B2 = T_Γ T_β I rotates the shaft axis to (sin Γ, −sin β cos Γ, cos β cos Γ), i.e. a
//! positive β tilts the shaft towards −Y and a positive Γ towards +X. This is exactly
//! Nelson & McVaugh's (V, W, B, Γ) with their (x, y, z) renamed (Z, X, Y) — a cyclic,
//! handedness-preserving relabelling, so their B = −W′ and Γ = V′ carry over unchanged.
//! The global DOF index is `4·node + local` ([`dof_index`]). Tilts are small (linear FE).
//!
//! # Element matrices
//!
//! Each plane is a standard 2-node beam with cubic (Hermite / Timoshenko-consistent)
//! interpolation; the XZ plane uses DOFs (x, Γ) directly, the YZ plane (y, −β) — hence the
//! sign matrix S = diag(1, −1, 1, −1) on its matrices. With shear parameter
//! `Φ = 12 EI / (κ G A L²)` (Φ = 0 for Euler–Bernoulli):
//!
//! * stiffness `EI/(L³(1+Φ))·[12, 6L, −12, 6L; …, (4+Φ)L², …, (2−Φ)L²; …]`,
//! * consistent translational mass `ρAL/(1+Φ)²·[m1…m6]` and rotary-inertia mass
//!   `ρI/(L(1+Φ)²)·[r1…r4]` (Nelson 1980, Table 1),
//! * gyroscopic matrix from the spin kinetic energy `Ω ∫ ρ I_p β̇ Γ dz` (I_p = 2I): with
//!   `R = 2·M_rot` the XZ-rows/YZ-columns block is `R S` and the YZ-rows/XZ-columns block
//!   is `−S R`, so `G` is skew-symmetric.
//!
//! A rigid disk of mass m, diametral and polar inertia I_d, I_p at a node adds
//! diag(m, m, I_d, I_d) to M and `G[β,Γ] = +I_p`, `G[Γ,β] = −I_p` (from
//! `T = ½ I_p (Ω + β̇ Γ)²`: `I_d β̈ + Ω I_p Γ̇ = M_β`, `I_d Γ̈ − Ω I_p β̇ = M_Γ`).
//!
//! # Coupling with the multibody model (thesis Fig. 5.4, §5.1.4)
//!
//! The MBD matrix A (16×16, Eq. 2.19/App. A.3) shares the crank-centre unknowns
//! x_C, y_C, β_C, Γ_C with the rotor. They are the four DOFs of the crank-connection node,
//! [`Rotor::crank_dofs`] (= q1…q4 of Fig. 5.4 when the crank sits at node 0, as in
//! [`RotorSpec::thesis_compressor`]). To build the global matrix of size ndof + 12, place
//! `M` ([`Rotor::mass`]) in the FE block and identify its crank rows/columns with A's
//! x_C, y_C, β, Γ rows/columns; move `Ω G q̇ + K q` to the right-hand side `c`. This module
//! does not do that coupling; it supplies the matrices, the DOF map and, for a rotor
//! integrated on its own, [`Rotor::accelerations`]. The crank's own mass and inertia live
//! in A, so they are **not** added as a disk here (no double counting).
//!
//! # Modal analysis
//!
//! * Undamped, zero speed: `K φ = ω² M φ`, reduced to a symmetric standard problem with
//!   the Cholesky factor `M = L Lᵀ`: `(L⁻¹ K L⁻ᵀ) ψ = ω² ψ`, solved by
//!   [`nalgebra::SymmetricEigen`].
//! * Whirl at speed Ω (gyroscopics, bearing damping): eigenvalues of the real first-order
//!   state matrix `[0 I; −M⁻¹K  −M⁻¹(C + ΩG)]` from the real Schur form
//!   ([`nalgebra::linalg::Schur`], which reads complex pairs off the 2×2 diagonal blocks —
//!   nalgebra has no general non-symmetric complex eigenvector solver). The whirl sense of
//!   each mode is found from its eigenvector, computed by complex inverse iteration
//!   (shifted complex LU). Forward = same sense as Ω (from +X towards +Y).
//!
//! Linear supports ([`Supports`]) carry 2×2 stiffness/damping matrices at bearing nodes
//! (linearised film coefficients) and optionally clamp DOFs (eliminated).

use nalgebra::{Cholesky, Complex, DMatrix, DVector, Dyn, SymmetricEigen, linalg::Schur};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Local DOF of a node (order of the thesis's case III: x, y, β, Γ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Dof {
    /// Displacement along X (m).
    X = 0,
    /// Displacement along Y (m).
    Y = 1,
    /// Rotation about X, β (rad); β ≈ −∂y/∂z.
    Beta = 2,
    /// Rotation about Y, Γ (rad); Γ ≈ +∂x/∂z.
    Gamma = 3,
}

/// DOFs per node.
pub const DOF_PER_NODE: usize = 4;

/// Global DOF index of `(node, dof)`: `4·node + local`. Pure arithmetic; use
/// [`Rotor::node_dof`] for a range-checked version.
pub const fn dof_index(node: usize, dof: Dof) -> usize {
    DOF_PER_NODE * node + dof as usize
}

/// Errors of rotor description, assembly and analysis.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RotorError {
    /// A dimension or material value outside its allowed range.
    #[error("{field} = {value} is out of range: must be {range}")]
    OutOfRange {
        /// Field name (with its section/disk index).
        field: String,
        /// Offending value, in the field's own units.
        value: f64,
        /// The allowed range, in words.
        range: &'static str,
    },
    /// A count (elements, sections, …) outside its allowed range.
    #[error("{field}: {count} is out of range: must be {range}")]
    CountOutOfRange {
        /// Field name.
        field: String,
        /// Offending count.
        count: usize,
        /// The allowed range, in words.
        range: &'static str,
    },
    /// A disk or bearing position that does not coincide with a node.
    #[error("{field} = {position_m} m is not at a node (nearest node at {nearest_m} m)")]
    NotOnNode {
        /// Field name.
        field: String,
        /// Requested axial position [m].
        position_m: f64,
        /// Axial position of the nearest node [m].
        nearest_m: f64,
    },
    /// A vector or matrix of the wrong size.
    #[error("{what}: length {got}, expected {expected}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// Expected length (usually the DOF count).
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A node index past the last node.
    #[error("node {node} out of range (rotor has {n_nodes} nodes)")]
    NodeOutOfRange {
        /// Offending node index.
        node: usize,
        /// Number of nodes.
        n_nodes: usize,
    },
    /// A global DOF index past the last DOF.
    #[error("DOF {dof} out of range (rotor has {ndof} DOFs)")]
    DofOutOfRange {
        /// Offending DOF index.
        dof: usize,
        /// Number of DOFs.
        ndof: usize,
    },
    /// A mass matrix (named) that is not positive definite.
    #[error("{0} is not positive definite")]
    NotPositiveDefinite(&'static str),
    /// The eigenvalue solver (named) did not converge.
    #[error("eigen solver did not converge ({0})")]
    EigenFailure(&'static str),
    /// An input (named) that is NaN or infinite.
    #[error("non-finite input: {0}")]
    NonFinite(&'static str),
}

/// A uniform shaft section, split into `elements` equal finite elements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShaftSection {
    /// Axial length of the section [m].
    pub length_m: f64,
    /// Outer diameter [m].
    pub outer_diameter_m: f64,
    /// Bore diameter (0 for a solid shaft).
    #[serde(default)]
    pub inner_diameter_m: f64,
    /// Young's modulus E [Pa].
    pub youngs_modulus_pa: f64,
    /// Material density [kg/m³].
    pub density_kg_m3: f64,
    /// Shear modulus: `Some` → Timoshenko element (Nelson 1980) with Cowper's shear
    /// coefficient; `None` → Euler–Bernoulli (Nelson & McVaugh 1976).
    #[serde(default)]
    pub shear_modulus_pa: Option<f64>,
    /// Number of equal elements in this section (≥ 1).
    pub elements: usize,
}

/// A rigid disk attached at a node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiskSpec {
    /// Axial position (must coincide with a node).
    pub position_m: f64,
    /// Disk mass [kg].
    pub mass_kg: f64,
    /// Polar moment of inertia about the spin axis Z.
    pub polar_inertia_kg_m2: f64,
    /// Diametral moment of inertia about X/Y through the disk centre.
    pub diametral_inertia_kg_m2: f64,
}

/// Rotor description (SI units, positions along +Z from the first node at z = 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorSpec {
    /// Shaft sections from z = 0 along +Z, end to end.
    pub sections: Vec<ShaftSection>,
    /// Rigid disks, each at a node.
    #[serde(default)]
    pub disks: Vec<DiskSpec>,
    /// Axial positions of the film-bearing centres (each at a node).
    #[serde(default)]
    pub bearing_positions_m: Vec<f64>,
    /// Axial position of the crank–rotor connection (crank centre C; at a node).
    pub crank_position_m: f64,
}

/// Relative tolerance (of the total length) for "this position is at a node".
const NODE_TOL_REL: f64 = 1e-6;

fn check_pos(field: String, v: f64) -> Result<(), RotorError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(RotorError::OutOfRange { field, value: v, range: "finite and > 0" }) }
}

fn check_nonneg(field: String, v: f64) -> Result<(), RotorError> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(RotorError::OutOfRange { field, value: v, range: "finite and >= 0" }) }
}

impl RotorSpec {
    /// Check every field; errors name the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), RotorError> {
        if self.sections.is_empty() {
            return Err(RotorError::CountOutOfRange { field: "sections".into(), count: 0, range: ">= 1" });
        }
        for (i, s) in self.sections.iter().enumerate() {
            check_pos(format!("sections[{i}].length_m"), s.length_m)?;
            check_pos(format!("sections[{i}].outer_diameter_m"), s.outer_diameter_m)?;
            check_nonneg(format!("sections[{i}].inner_diameter_m"), s.inner_diameter_m)?;
            if s.inner_diameter_m >= s.outer_diameter_m {
                return Err(RotorError::OutOfRange { field: format!("sections[{i}].inner_diameter_m"), value: s.inner_diameter_m, range: "< outer_diameter_m" });
            }
            check_pos(format!("sections[{i}].youngs_modulus_pa"), s.youngs_modulus_pa)?;
            check_pos(format!("sections[{i}].density_kg_m3"), s.density_kg_m3)?;
            if let Some(g) = s.shear_modulus_pa {
                check_pos(format!("sections[{i}].shear_modulus_pa"), g)?;
                // ν = E/(2G) − 1 must lie in (−1, 0.5) for an isotropic solid.
                let nu = s.youngs_modulus_pa / (2.0 * g) - 1.0;
                if !(nu > -1.0 && nu < 0.5) {
                    return Err(RotorError::OutOfRange { field: format!("sections[{i}].shear_modulus_pa"), value: g, range: "such that the Poisson ratio E/(2G) − 1 lies in (−1, 0.5)" });
                }
            }
            if s.elements == 0 || s.elements > 10_000 {
                return Err(RotorError::CountOutOfRange { field: format!("sections[{i}].elements"), count: s.elements, range: "1..=10000" });
            }
        }
        let z = self.node_positions_m();
        for (i, d) in self.disks.iter().enumerate() {
            self.node_at(&z, format!("disks[{i}].position_m"), d.position_m)?;
            check_pos(format!("disks[{i}].mass_kg"), d.mass_kg)?;
            check_nonneg(format!("disks[{i}].polar_inertia_kg_m2"), d.polar_inertia_kg_m2)?;
            check_nonneg(format!("disks[{i}].diametral_inertia_kg_m2"), d.diametral_inertia_kg_m2)?;
        }
        for (i, &p) in self.bearing_positions_m.iter().enumerate() {
            self.node_at(&z, format!("bearing_positions_m[{i}]"), p)?;
        }
        self.node_at(&z, "crank_position_m".into(), self.crank_position_m)?;
        Ok(())
    }

    /// Axial node positions (m): section ends and the equal subdivisions between them.
    pub fn node_positions_m(&self) -> Vec<f64> {
        let mut z = vec![0.0];
        let mut z0 = 0.0;
        for s in &self.sections {
            let n = s.elements.max(1);
            for e in 1..=n {
                z.push(z0 + s.length_m * e as f64 / n as f64);
            }
            z0 += s.length_m;
        }
        z
    }

    fn node_at(&self, z: &[f64], field: String, p: f64) -> Result<usize, RotorError> {
        if !p.is_finite() {
            return Err(RotorError::OutOfRange { field, value: p, range: "finite" });
        }
        let total = *z.last().unwrap_or(&0.0);
        let (i, d) = z.iter().enumerate().map(|(i, &zi)| (i, (zi - p).abs())).fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        if d <= NODE_TOL_REL * total.max(f64::MIN_POSITIVE) { Ok(i) } else { Err(RotorError::NotOnNode { field, position_m: p, nearest_m: z[i] }) }
    }

    /// The hermetic reciprocating compressor of papers J1/J2 (Table II / Table 1).
    ///
    /// Given by the papers: bearing radius r_b = 8 mm, bearing width l_b = 6 mm,
    /// clearance 15 µm (film data, not used here), crank-pin length h_p = 10 mm (MBD),
    /// distance between bearings L = 80 mm, motor-rotor inertias I_x = I_y = 0.4e-3 kg·m²,
    /// I_z = 1e-3 kg·m², crank unbalance 0.05 kg × 5 mm (MBD).
    ///
    /// Assumed here (the papers leave them open):
    /// * solid steel shaft of the journal diameter 2 r_b = 16 mm everywhere
    ///   (E = 210 GPa, ρ = 7850 kg/m³, G = 80.8 GPa, Timoshenko);
    /// * crank centre (node 0, the case-III coupling node, "at one extreme of the rotor",
    ///   §5.1.4) 5 mm above the upper-bearing centre (half bearing width + 2 mm web);
    /// * lower-bearing centre 80 mm further (z = 85 mm); shaft end 3 mm (half a bearing
    ///   width) below it;
    /// * motor rotor as a rigid disk midway between the bearings (z = 45 mm: J2 models
    ///   the shaft as "a simply rotating beam supported by the upper and lower bearings")
    ///   with an assumed mass of 1.0 kg (radius of gyration √(I_z/m) = 31.6 mm) and the
    ///   papers' inertias. Note I_x + I_y < I_z in the papers' data, which violates the
    ///   triangle inequality of a real body's inertia about its centre of mass; it is
    ///   kept as published (M stays positive definite).
    /// * the crank itself is **not** a disk here: its mass/inertia are in the MBD matrix
    ///   A (Fig. 5.4), and adding them here would count them twice.
    ///
    /// 20 elements (J2 used 4; more resolve the second mode).
    pub fn thesis_compressor() -> RotorSpec {
        let steel = |length_m: f64, elements: usize| ShaftSection {
            length_m,
            outer_diameter_m: 0.016,
            inner_diameter_m: 0.0,
            youngs_modulus_pa: 210e9,
            density_kg_m3: 7850.0,
            shear_modulus_pa: Some(80.8e9),
            elements,
        };
        RotorSpec {
            sections: vec![steel(0.005, 1), steel(0.040, 9), steel(0.040, 9), steel(0.003, 1)],
            disks: vec![DiskSpec { position_m: 0.045, mass_kg: 1.0, polar_inertia_kg_m2: 1.0e-3, diametral_inertia_kg_m2: 0.4e-3 }],
            bearing_positions_m: vec![0.005, 0.085],
            crank_position_m: 0.0,
        }
    }
}

/// Crank unbalance of J1 Table II, m_ub·r_ub = 0.05 kg × 5 mm (belongs to the MBD crank).
pub const THESIS_CRANK_UNBALANCE_KG_M: f64 = 0.05 * 0.005;
/// Operating speed of J1/J2, Ω = 312 rad/s (2980 rpm).
pub const THESIS_SPEED_RAD_S: f64 = 312.0;

/// Section properties of a hollow circle.
fn area_inertia(s: &ShaftSection) -> (f64, f64) {
    let (o, i) = (s.outer_diameter_m, s.inner_diameter_m);
    let a = std::f64::consts::PI / 4.0 * (o * o - i * i);
    let ii = std::f64::consts::PI / 64.0 * (o.powi(4) - i.powi(4));
    (a, ii)
}

/// Cowper's (1966) shear coefficient of a hollow circular section.
fn cowper_kappa(nu: f64, ratio: f64) -> f64 {
    let m2 = ratio * ratio;
    let a = (1.0 + m2) * (1.0 + m2);
    6.0 * (1.0 + nu) * a / ((7.0 + 6.0 * nu) * a + (20.0 + 12.0 * nu) * m2)
}

/// Element matrices of one plane, DOFs (w1, θ1, w2, θ2) with θ = ∂w/∂z:
/// (stiffness, total mass = translational + rotary, rotary mass alone).
fn plane_matrices(s: &ShaftSection, l: f64) -> ([[f64; 4]; 4], [[f64; 4]; 4], [[f64; 4]; 4]) {
    let (a, i) = area_inertia(s);
    let e = s.youngs_modulus_pa;
    let rho = s.density_kg_m3;
    let phi = match s.shear_modulus_pa {
        Some(g) => {
            let nu = e / (2.0 * g) - 1.0;
            let kappa = cowper_kappa(nu, s.inner_diameter_m / s.outer_diameter_m);
            12.0 * e * i / (kappa * g * a * l * l)
        }
        None => 0.0,
    };
    let l2 = l * l;
    let kc = e * i / (l * l2 * (1.0 + phi));
    let k = [
        [12.0 * kc, 6.0 * l * kc, -12.0 * kc, 6.0 * l * kc],
        [6.0 * l * kc, (4.0 + phi) * l2 * kc, -6.0 * l * kc, (2.0 - phi) * l2 * kc],
        [-12.0 * kc, -6.0 * l * kc, 12.0 * kc, -6.0 * l * kc],
        [6.0 * l * kc, (2.0 - phi) * l2 * kc, -6.0 * l * kc, (4.0 + phi) * l2 * kc],
    ];
    let p2 = phi * phi;
    let d = (1.0 + phi) * (1.0 + phi);
    let mt = rho * a * l / d;
    let m1 = 13.0 / 35.0 + 7.0 * phi / 10.0 + p2 / 3.0;
    let m2 = 11.0 / 210.0 + 11.0 * phi / 120.0 + p2 / 24.0;
    let m3 = 9.0 / 70.0 + 3.0 * phi / 10.0 + p2 / 6.0;
    let m4 = 13.0 / 420.0 + 3.0 * phi / 40.0 + p2 / 24.0;
    let m5 = 1.0 / 105.0 + phi / 60.0 + p2 / 120.0;
    let m6 = 1.0 / 140.0 + phi / 60.0 + p2 / 120.0;
    let mtr = [[m1, m2 * l, m3, -m4 * l], [m2 * l, m5 * l2, m4 * l, -m6 * l2], [m3, m4 * l, m1, -m2 * l], [-m4 * l, -m6 * l2, -m2 * l, m5 * l2]];
    let mr = rho * i / (l * d);
    let r1 = 6.0 / 5.0;
    let r2 = 1.0 / 10.0 - phi / 2.0;
    let r3 = 2.0 / 15.0 + phi / 6.0 + p2 / 3.0;
    let r4 = 1.0 / 30.0 + phi / 6.0 - p2 / 6.0;
    let rot = [[r1, r2 * l, -r1, r2 * l], [r2 * l, r3 * l2, -r2 * l, -r4 * l2], [-r1, -r2 * l, r1, -r2 * l], [r2 * l, -r4 * l2, -r2 * l, r3 * l2]];
    let mut m = [[0.0; 4]; 4];
    let mut mrot = [[0.0; 4]; 4];
    for r in 0..4 {
        for c in 0..4 {
            mrot[r][c] = mr * rot[r][c];
            m[r][c] = mt * mtr[r][c] + mrot[r][c];
        }
    }
    (k, m, mrot)
}

/// One linearised bearing (or any linear support) acting on x, y of a node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearBearing {
    /// Node the bearing acts on.
    pub node: usize,
    /// [[k_xx, k_xy], [k_yx, k_yy]]: force on the rotor is −K·(x, y).
    pub stiffness_n_per_m: [[f64; 2]; 2],
    /// [[c_xx, c_xy], [c_yx, c_yy]]: force on the rotor is −C·(ẋ, ẏ).
    pub damping_n_s_per_m: [[f64; 2]; 2],
}

impl LinearBearing {
    /// Isotropic spring–damper (k, c on the diagonal).
    pub fn isotropic(node: usize, k_n_per_m: f64, c_n_s_per_m: f64) -> Self {
        LinearBearing { node, stiffness_n_per_m: [[k_n_per_m, 0.0], [0.0, k_n_per_m]], damping_n_s_per_m: [[c_n_s_per_m, 0.0], [0.0, c_n_s_per_m]] }
    }
}

/// Linear supports for modal analysis: bearings plus clamped (eliminated) DOFs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Supports {
    /// Linear spring–damper supports.
    #[serde(default)]
    pub bearings: Vec<LinearBearing>,
    /// Global DOF indices held at zero (rows/columns removed).
    #[serde(default)]
    pub fixed_dofs: Vec<usize>,
}

impl Supports {
    /// Free–free.
    pub fn free() -> Self {
        Self::default()
    }
}

/// Whirl sense of a mode relative to the spin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Whirl {
    /// Whirl in the spin direction (whirl ratio > 0.05).
    Forward,
    /// Whirl against the spin (whirl ratio < −0.05).
    Backward,
    /// |whirl ratio| < 0.05: (nearly) planar, e.g. degenerate pairs at Ω = 0.
    Planar,
}

/// One eigenvalue pair of the state matrix (the member with positive imaginary part).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WhirlMode {
    /// λ = σ + iω_d (1/s).
    pub eigenvalue: Complex<f64>,
    /// Damped natural frequency ω_d/2π (Hz).
    pub frequency_hz: f64,
    /// ζ = −σ/|λ|.
    pub damping_ratio: f64,
    /// +1 circular forward … −1 circular backward (2·Σ Im(X Ȳ)/Σ(|X|²+|Y|²), tilts
    /// included via the slope vector (Γ, −β) scaled by the rotor length).
    pub whirl_ratio: f64,
    /// Whirl sense classified from `whirl_ratio`.
    pub direction: Whirl,
}

/// Assembled rotor: global M, K, G (free–free shaft + disks) and M's Cholesky factor.
#[derive(Debug, Clone)]
pub struct Rotor {
    spec: RotorSpec,
    z_m: Vec<f64>,
    m: DMatrix<f64>,
    k: DMatrix<f64>,
    g: DMatrix<f64>,
    m_chol: Cholesky<f64, Dyn>,
    bearing_nodes: Vec<usize>,
    disk_nodes: Vec<usize>,
    crank_node: usize,
}

impl Rotor {
    /// Validate, assemble and factorise M (once; reused by [`Rotor::accelerations`]).
    pub fn new(spec: RotorSpec) -> Result<Self, RotorError> {
        spec.validate()?;
        let z = spec.node_positions_m();
        let n = DOF_PER_NODE * z.len();
        let mut m = DMatrix::<f64>::zeros(n, n);
        let mut k = DMatrix::<f64>::zeros(n, n);
        let mut g = DMatrix::<f64>::zeros(n, n);
        // XZ plane: (x, Γ) → local [0, 3, 4, 7]; YZ plane: (y, −β) → [1, 2, 5, 6].
        const IA: [usize; 4] = [0, 3, 4, 7];
        const IB: [usize; 4] = [1, 2, 5, 6];
        const S: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
        let mut node0 = 0usize;
        for s in &spec.sections {
            let l = s.length_m / s.elements as f64;
            let (ke, me, mrot) = plane_matrices(s, l);
            for _ in 0..s.elements {
                let base = DOF_PER_NODE * node0;
                for r in 0..4 {
                    for c in 0..4 {
                        let (ar, ac) = (base + IA[r], base + IA[c]);
                        let (br, bc) = (base + IB[r], base + IB[c]);
                        m[(ar, ac)] += me[r][c];
                        k[(ar, ac)] += ke[r][c];
                        m[(br, bc)] += S[r] * me[r][c] * S[c];
                        k[(br, bc)] += S[r] * ke[r][c] * S[c];
                        // R = 2 M_rot (polar = 2 × diametral area moment).
                        let rr = 2.0 * mrot[r][c];
                        g[(base + IA[r], base + IB[c])] += rr * S[c];
                        g[(base + IB[r], base + IA[c])] -= S[r] * rr;
                    }
                }
                node0 += 1;
            }
        }
        let mut disk_nodes = Vec::new();
        for (i, d) in spec.disks.iter().enumerate() {
            let nd = spec.node_at(&z, format!("disks[{i}].position_m"), d.position_m)?;
            let b = DOF_PER_NODE * nd;
            m[(b, b)] += d.mass_kg;
            m[(b + 1, b + 1)] += d.mass_kg;
            m[(b + 2, b + 2)] += d.diametral_inertia_kg_m2;
            m[(b + 3, b + 3)] += d.diametral_inertia_kg_m2;
            g[(b + 2, b + 3)] += d.polar_inertia_kg_m2;
            g[(b + 3, b + 2)] -= d.polar_inertia_kg_m2;
            disk_nodes.push(nd);
        }
        let bearing_nodes = spec.bearing_positions_m.iter().enumerate().map(|(i, &p)| spec.node_at(&z, format!("bearing_positions_m[{i}]"), p)).collect::<Result<Vec<_>, _>>()?;
        let crank_node = spec.node_at(&z, "crank_position_m".into(), spec.crank_position_m)?;
        let m_chol = Cholesky::new(m.clone()).ok_or(RotorError::NotPositiveDefinite("M"))?;
        Ok(Rotor { spec, z_m: z, m, k, g, m_chol, bearing_nodes, disk_nodes, crank_node })
    }

    /// The J1/J2 compressor crankshaft ([`RotorSpec::thesis_compressor`]).
    pub fn thesis_compressor() -> Self {
        // Built-in constant data, validated by the tests; cannot fail at run time.
        Self::new(RotorSpec::thesis_compressor()).expect("built-in compressor data is valid")
    }

    /// The description it was assembled from.
    pub fn spec(&self) -> &RotorSpec {
        &self.spec
    }
    /// Global mass matrix M (ndof × ndof).
    pub fn mass(&self) -> &DMatrix<f64> {
        &self.m
    }
    /// Global stiffness matrix K of the free shaft (no supports).
    pub fn stiffness(&self) -> &DMatrix<f64> {
        &self.k
    }
    /// Speed-independent gyroscopic matrix G (skew); the equation uses Ω·G.
    pub fn gyroscopic(&self) -> &DMatrix<f64> {
        &self.g
    }
    /// Number of global DOFs (4 per node: x, y, β, Γ).
    pub fn ndof(&self) -> usize {
        self.m.nrows()
    }
    /// Number of finite-element nodes.
    pub fn n_nodes(&self) -> usize {
        self.z_m.len()
    }
    /// Axial node positions z [m], increasing from 0.
    pub fn node_positions_m(&self) -> &[f64] {
        &self.z_m
    }
    /// Nodes of the film bearings, in the order of `bearing_positions_m`.
    pub fn bearing_nodes(&self) -> &[usize] {
        &self.bearing_nodes
    }
    /// Nodes of the disks, in the order of `disks`.
    pub fn disk_nodes(&self) -> &[usize] {
        &self.disk_nodes
    }
    /// Node of the crank–rotor connection (crank centre C).
    pub fn crank_node(&self) -> usize {
        self.crank_node
    }
    /// Global indices of x_C, y_C, β_C, Γ_C — the DOFs shared with the MBD matrix A
    /// (Fig. 5.4).
    pub fn crank_dofs(&self) -> [usize; 4] {
        let c = self.crank_node;
        [dof_index(c, Dof::X), dof_index(c, Dof::Y), dof_index(c, Dof::Beta), dof_index(c, Dof::Gamma)]
    }
    /// Range-checked global DOF index.
    pub fn node_dof(&self, node: usize, dof: Dof) -> Result<usize, RotorError> {
        if node < self.n_nodes() { Ok(dof_index(node, dof)) } else { Err(RotorError::NodeOutOfRange { node, n_nodes: self.n_nodes() }) }
    }
    /// Total mass of shaft and disks (kg), from M (sum of the x-translation block).
    pub fn total_mass_kg(&self) -> f64 {
        let n = self.n_nodes();
        let mut s = 0.0;
        for i in 0..n {
            for j in 0..n {
                s += self.m[(dof_index(i, Dof::X), dof_index(j, Dof::X))];
            }
        }
        s
    }

    /// Zero load vector of the right size.
    pub fn zero_load(&self) -> DVector<f64> {
        DVector::zeros(self.ndof())
    }
    /// Add a force (F_X, F_Y) (N) at a node, e.g. a film-bearing force.
    pub fn add_force(&self, f: &mut DVector<f64>, node: usize, fx_n: f64, fy_n: f64) -> Result<(), RotorError> {
        self.check_len("load vector", f.len())?;
        let b = self.node_dof(node, Dof::X)?;
        f[b] += fx_n;
        f[b + 1] += fy_n;
        Ok(())
    }
    /// Add moments (M_X about X, conjugate to β; M_Y about Y, conjugate to Γ) (N·m).
    pub fn add_moment(&self, f: &mut DVector<f64>, node: usize, mx_nm: f64, my_nm: f64) -> Result<(), RotorError> {
        self.check_len("load vector", f.len())?;
        let b = self.node_dof(node, Dof::Beta)?;
        f[b] += mx_nm;
        f[b + 1] += my_nm;
        Ok(())
    }

    fn check_len(&self, what: &'static str, got: usize) -> Result<(), RotorError> {
        if got == self.ndof() { Ok(()) } else { Err(RotorError::DimensionMismatch { what, expected: self.ndof(), got }) }
    }

    /// q̈ = M⁻¹ (f − Ω G q̇ − K q) (Eq. 2.20), with the Cholesky factor of M computed once
    /// in [`Rotor::new`]. `f_ext` holds everything applied: film-bearing forces at the
    /// bearing nodes, crank-connection forces/moments at the crank node, unbalance,
    /// preload ([`Rotor::add_force`], [`Rotor::add_moment`]). K is the free shaft's: film
    /// bearings enter only through `f_ext`.
    pub fn accelerations(&self, q: &DVector<f64>, qd: &DVector<f64>, omega_rad_s: f64, f_ext: &DVector<f64>) -> Result<DVector<f64>, RotorError> {
        self.check_len("q", q.len())?;
        self.check_len("qd", qd.len())?;
        self.check_len("f_ext", f_ext.len())?;
        if !omega_rad_s.is_finite() {
            return Err(RotorError::NonFinite("omega_rad_s"));
        }
        let mut rhs = f_ext.clone();
        rhs.gemv(-1.0, &self.k, q, 1.0);
        rhs.gemv(-omega_rad_s, &self.g, qd, 1.0);
        self.m_chol.solve_mut(&mut rhs);
        Ok(rhs)
    }

    /// Supported K and C (full size) and the list of free DOFs.
    fn supported(&self, sup: &Supports) -> Result<(DMatrix<f64>, DMatrix<f64>, Vec<usize>), RotorError> {
        let n = self.ndof();
        let mut k = self.k.clone();
        let mut c = DMatrix::zeros(n, n);
        for (i, b) in sup.bearings.iter().enumerate() {
            let base = self.node_dof(b.node, Dof::X)?;
            for r in 0..2 {
                for s in 0..2 {
                    let kv = b.stiffness_n_per_m[r][s];
                    let cv = b.damping_n_s_per_m[r][s];
                    if !kv.is_finite() || !cv.is_finite() {
                        return Err(RotorError::OutOfRange { field: format!("bearings[{i}] coefficient [{r}][{s}]"), value: if kv.is_finite() { cv } else { kv }, range: "finite" });
                    }
                    k[(base + r, base + s)] += kv;
                    c[(base + r, base + s)] += cv;
                }
            }
        }
        for &d in &sup.fixed_dofs {
            if d >= n {
                return Err(RotorError::DofOutOfRange { dof: d, ndof: n });
            }
        }
        let free: Vec<usize> = (0..n).filter(|d| !sup.fixed_dofs.contains(d)).collect();
        Ok((k, c, free))
    }

    /// Undamped natural frequencies at zero speed (Hz), ascending, for the reduced
    /// (supported) system; bearing damping and gyroscopics ignored. Tiny negative
    /// eigenvalues (rigid-body modes in round-off) are reported as 0.
    pub fn natural_frequencies_hz(&self, sup: &Supports) -> Result<Vec<f64>, RotorError> {
        let (k, _c, free) = self.supported(sup)?;
        let m = self.m.select_rows(&free).select_columns(&free);
        let k = k.select_rows(&free).select_columns(&free);
        let chol = Cholesky::new(m).ok_or(RotorError::NotPositiveDefinite("reduced M"))?;
        let l = chol.l();
        // A = L⁻¹ K L⁻ᵀ: solve L X = K, then L Aᵀ = Xᵀ (A symmetric).
        let x = l.solve_lower_triangular(&k).ok_or(RotorError::NotPositiveDefinite("reduced M"))?;
        let a = l.solve_lower_triangular(&x.transpose()).ok_or(RotorError::NotPositiveDefinite("reduced M"))?;
        let a = (&a + a.transpose()) * 0.5; // remove round-off asymmetry
        let eig = SymmetricEigen::try_new(a, 1e-14, 10_000).ok_or(RotorError::EigenFailure("symmetric eigen of L⁻¹KL⁻ᵀ"))?;
        let mut f: Vec<f64> = eig.eigenvalues.iter().map(|&lam| lam.max(0.0).sqrt() / (2.0 * std::f64::consts::PI)).collect();
        f.sort_by(|a, b| a.total_cmp(b));
        Ok(f)
    }

    /// Damped whirl modes at spin speed Ω (rad/s): eigenvalues of the state matrix with
    /// positive imaginary part, ascending in frequency, with their whirl sense.
    pub fn whirl_modes(&self, sup: &Supports, omega_rad_s: f64) -> Result<Vec<WhirlMode>, RotorError> {
        if !omega_rad_s.is_finite() {
            return Err(RotorError::NonFinite("omega_rad_s"));
        }
        let (k, c, free) = self.supported(sup)?;
        let nf = free.len();
        let m = self.m.select_rows(&free).select_columns(&free);
        let k = k.select_rows(&free).select_columns(&free);
        let d = c.select_rows(&free).select_columns(&free) + self.g.select_rows(&free).select_columns(&free) * omega_rad_s;
        let chol = Cholesky::new(m).ok_or(RotorError::NotPositiveDefinite("reduced M"))?;
        let mik = chol.solve(&k);
        let mid = chol.solve(&d);
        // State z = (q, q̇/s). The scale s ≈ the highest natural frequency balances the
        // blocks (‖M⁻¹K‖/s ≈ s): unbalanced, the unsymmetric QR of nalgebra's Schur (no
        // balancing) loses the high modes to spurious ±Re(λ) of 1e-1·|λ|. The eigenvalues
        // are unchanged by the similarity transform; the q part of the vectors too.
        let s = (0..nf).map(|i| mik[(i, i)].abs()).fold(0.0, f64::max).sqrt().max(1.0);
        let mut a = DMatrix::<f64>::zeros(2 * nf, 2 * nf);
        for i in 0..nf {
            a[(i, nf + i)] = s;
            for j in 0..nf {
                a[(nf + i, j)] = -mik[(i, j)] / s;
                a[(nf + i, nf + j)] = -mid[(i, j)];
            }
        }
        let schur = Schur::try_new(a.clone(), 1e-14, 100_000).ok_or(RotorError::EigenFailure("real Schur of the state matrix"))?;
        let lams = schur.complex_eigenvalues();
        let scale = lams.iter().map(|l| l.norm()).fold(0.0, f64::max);
        // Characteristic length to put tilts (rad) on the scale of displacements (m).
        let len = self.z_m.last().copied().unwrap_or(1.0);
        let mut out = Vec::new();
        for lam in lams.iter() {
            if lam.im <= 1e-9 * scale {
                continue;
            }
            let ratio = self.whirl_ratio(&a, *lam, &free, len);
            let direction = if ratio > 0.05 {
                Whirl::Forward
            } else if ratio < -0.05 {
                Whirl::Backward
            } else {
                Whirl::Planar
            };
            out.push(WhirlMode { eigenvalue: *lam, frequency_hz: lam.im / (2.0 * std::f64::consts::PI), damping_ratio: -lam.re / lam.norm(), whirl_ratio: ratio, direction });
        }
        out.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
        Ok(out)
    }

    /// Whirl ratio of the eigenvector of λ, by complex inverse iteration on the state
    /// matrix (the Schur form gives no eigenvectors). Returns 0 if the solve fails.
    fn whirl_ratio(&self, a: &DMatrix<f64>, lam: Complex<f64>, free: &[usize], len: f64) -> f64 {
        let n2 = a.nrows();
        // Small shift off λ so the LU is not exactly singular; inverse iteration then
        // converges to λ's eigenvector in a couple of steps (well-separated spectrum).
        let shift = lam * Complex::new(1.0 + 1e-9, 1e-9);
        let mut b = a.map(|v| Complex::new(v, 0.0));
        for i in 0..n2 {
            b[(i, i)] -= shift;
        }
        let lu = b.lu();
        let mut v = DVector::<Complex<f64>>::from_fn(n2, |i, _| Complex::new(1.0 + 0.1 * i as f64, 0.3));
        for _ in 0..3 {
            match lu.solve(&v) {
                Some(w) => {
                    let nrm = w.norm();
                    if !(nrm.is_finite() && nrm > 0.0) {
                        return 0.0;
                    }
                    v = w / Complex::new(nrm, 0.0);
                }
                None => return 0.0,
            }
        }
        // Map reduced displacement part back to (node, dof).
        let mut full = vec![Complex::new(0.0, 0.0); self.ndof()];
        for (r, &gdof) in free.iter().enumerate() {
            full[gdof] = v[r];
        }
        let (mut s, mut nrm) = (0.0, 0.0);
        for node in 0..self.n_nodes() {
            let x = full[dof_index(node, Dof::X)];
            let y = full[dof_index(node, Dof::Y)];
            let sx = full[dof_index(node, Dof::Gamma)] * len; // slope ∂x/∂z
            let sy = -full[dof_index(node, Dof::Beta)] * len; // slope ∂y/∂z
            s += (x * y.conj()).im + (sx * sy.conj()).im;
            nrm += x.norm_sqr() + y.norm_sqr() + sx.norm_sqr() + sy.norm_sqr();
        }
        if nrm > 0.0 { 2.0 * s / nrm } else { 0.0 }
    }
}

/// Unbalance force of a mass eccentricity `m·e` (kg·m) at angle `angle_rad` (measured
/// from +X towards +Y), spin Ω and angular acceleration Ω̇:
/// F = m e (Ω² (cos, sin) + Ω̇ (−sin, cos)).
pub fn unbalance_force(m_e_kg_m: f64, omega_rad_s: f64, omega_dot_rad_s2: f64, angle_rad: f64) -> (f64, f64) {
    let (s, c) = angle_rad.sin_cos();
    let w2 = omega_rad_s * omega_rad_s;
    (m_e_kg_m * (w2 * c - omega_dot_rad_s2 * s), m_e_kg_m * (w2 * s + omega_dot_rad_s2 * c))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform(elements: usize, shear: bool) -> RotorSpec {
        RotorSpec {
            sections: vec![ShaftSection {
                length_m: 1.0,
                outer_diameter_m: 0.02,
                inner_diameter_m: 0.0,
                youngs_modulus_pa: 210e9,
                density_kg_m3: 7850.0,
                shear_modulus_pa: shear.then_some(80.8e9),
                elements,
            }],
            disks: vec![],
            bearing_positions_m: vec![],
            crank_position_m: 0.0,
        }
    }

    /// Mass conservation: the x-block of M sums to the physical mass (1e-12 relative).
    #[test]
    fn rotor_total_mass() {
        let r = Rotor::new(uniform(7, true)).unwrap();
        let m_exact = 7850.0 * std::f64::consts::PI / 4.0 * 0.02f64.powi(2);
        assert!((r.total_mass_kg() - m_exact).abs() < 1e-12 * m_exact);
    }

    /// K annihilates rigid translation and rigid tilt (1e-9 relative to ‖K‖).
    #[test]
    fn rotor_rigid_body_in_null_space() {
        let r = Rotor::new(uniform(5, true)).unwrap();
        let kn = r.stiffness().norm();
        for plane in 0..2 {
            let mut q = r.zero_load();
            let mut t = r.zero_load();
            for (i, &z) in r.node_positions_m().iter().enumerate() {
                if plane == 0 {
                    q[dof_index(i, Dof::X)] = 1.0;
                    t[dof_index(i, Dof::X)] = z; // x = z → Γ = +1
                    t[dof_index(i, Dof::Gamma)] = 1.0;
                } else {
                    q[dof_index(i, Dof::Y)] = 1.0;
                    t[dof_index(i, Dof::Y)] = z; // y = z → β = −1
                    t[dof_index(i, Dof::Beta)] = -1.0;
                }
            }
            assert!((r.stiffness() * &q).norm() < 1e-9 * kn);
            assert!((r.stiffness() * &t).norm() < 1e-9 * kn);
        }
    }

    /// Disk gyroscopic signs: G[β,Γ] = +I_p, G[Γ,β] = −I_p (exact).
    #[test]
    fn rotor_disk_gyro_sign() {
        let mut s = uniform(2, false);
        s.disks.push(DiskSpec { position_m: 1.0, mass_kg: 1.0, polar_inertia_kg_m2: 0.5, diametral_inertia_kg_m2: 0.25 });
        let r = Rotor::new(s.clone()).unwrap();
        s.disks.clear();
        let r0 = Rotor::new(s).unwrap();
        let nb = dof_index(2, Dof::Beta);
        let ng = dof_index(2, Dof::Gamma);
        assert_eq!(r.gyroscopic()[(nb, ng)] - r0.gyroscopic()[(nb, ng)], 0.5);
        assert_eq!(r.gyroscopic()[(ng, nb)] - r0.gyroscopic()[(ng, nb)], -0.5);
    }

    /// Validation names the field and value.
    #[test]
    fn rotor_validate_errors() {
        let mut s = uniform(2, false);
        s.sections[0].density_kg_m3 = -1.0;
        match Rotor::new(s).unwrap_err() {
            RotorError::OutOfRange { field, value, .. } => {
                assert_eq!(field, "sections[0].density_kg_m3");
                assert_eq!(value, -1.0);
            }
            e => panic!("unexpected {e}"),
        }
        let mut s = uniform(2, false);
        s.bearing_positions_m.push(0.3);
        assert!(matches!(Rotor::new(s).unwrap_err(), RotorError::NotOnNode { .. }));
        let mut s = uniform(2, false);
        s.sections[0].elements = 0;
        assert!(matches!(Rotor::new(s).unwrap_err(), RotorError::CountOutOfRange { .. }));
        let r = Rotor::new(uniform(2, false)).unwrap();
        let short = DVector::zeros(3);
        assert!(matches!(r.accelerations(&short, &short, 0.0, &short).unwrap_err(), RotorError::DimensionMismatch { .. }));
    }

    /// Unbalance force direction: along the eccentricity, magnitude m e Ω² (1e-12 N), and
    /// the Ω̇ term leads it by 90°.
    #[test]
    fn rotor_unbalance_force() {
        let (fx, fy) = unbalance_force(2.5e-4, 312.0, 0.0, 0.0);
        assert!((fx - 2.5e-4 * 312.0f64.powi(2)).abs() < 1e-12 && fy == 0.0);
        let (fx, fy) = unbalance_force(1.0, 0.0, 3.0, 0.0);
        assert_eq!((fx, fy), (0.0, 3.0));
    }

    /// Serde round trip and deny_unknown_fields.
    #[test]
    fn rotor_spec_serde() {
        let s = RotorSpec::thesis_compressor();
        let j = serde_json::to_string(&s).unwrap();
        let back: RotorSpec = serde_json::from_str(&j).unwrap();
        assert_eq!(s, back);
        let bad = j.replacen("\"crank_position_m\"", "\"crank_pos\"", 1);
        assert!(serde_json::from_str::<RotorSpec>(&bad).is_err());
    }

    /// Static check of accelerations: a uniform rotor under a uniform body-like force
    /// at rest accelerates rigidly: q̈_x = F_total / m (1e-9 relative).
    #[test]
    fn rotor_accelerations_rigid_translation() {
        let r = Rotor::new(uniform(4, true)).unwrap();
        let m_tot = r.total_mass_kg();
        let mut f = r.zero_load();
        // Consistent nodal forces of a uniform load give a rigid response: apply
        // f = M·(unit x acceleration) and expect exactly that acceleration.
        let mut a_x = r.zero_load();
        for i in 0..r.n_nodes() {
            a_x[dof_index(i, Dof::X)] = 1.0;
        }
        f += r.mass() * &a_x * 2.5;
        let q = r.zero_load();
        let acc = r.accelerations(&q, &q, 300.0, &f).unwrap();
        assert!((&acc - &a_x * 2.5).norm() < 1e-9 * 2.5 * (r.n_nodes() as f64).sqrt());
        // total applied force = m_tot × 2.5 (consistent load of a uniform acceleration)
        let fx: f64 = (0..r.n_nodes()).map(|i| f[dof_index(i, Dof::X)]).sum();
        assert!((fx - 2.5 * m_tot).abs() < 1e-12 * fx);
    }
}
