//! Finite-difference grid over the bearing surface (thesis §3.3.2, §4.1.2, Fig. 4.2, 5.1).
//!
//! The grid is fixed in the bearing frame: Θ ∈ [0, 2π) periodic, z ∈ [0, L] with nodes on
//! both edges. Without orifices it is uniform (Fig. 3.3); with orifices the node density is
//! raised smoothly around each orifice in both directions (Fig. 4.2) so that an orifice
//! spans several nodes — the non-uniform spacings then enter the stencil through
//! Eq. 4.2–4.4.
//!
//! The orifice function ⊙ᵢ = dₒ²/4 − R² of Eq. 4.1 is stored per node as its average
//! over the node's control volume (sub-sampled), not as a point value: with a 3 mm
//! orifice on a 4° grid a point sample misses most of the Hagen–Poiseuille flow, while
//! the control-volume average keeps ∑ ⊙·A equal to π a⁴/2 on any grid.
//!
//! Because the orifice conductance dwarfs the film's (3 mm × 25 mm orifice, 40 µm film),
//! every node with ⊙̄ > 0 is pinned near P_inj and the pressurised disc is resolved to
//! about half a cell: on the default 90 × 21 grid a two-row hybrid bearing's force is
//! ≈ 2.4 % above the 360 × 81 value (1.0 % at 90 × 41). Use n_z = 41 for hybrid studies
//! that need 1 %. (Point sampling of ⊙ was tried: it converges from below and slower.)

use crate::bearing::{Bearing, wrap_pi};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

/// Grid resolution. Default 90 × 21: the thesis's converged grid (§6.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Nodes around the circumference (must be even: red-black ordering on a periodic
    /// direction needs an even count).
    pub n_theta: usize,
    /// Nodes across the width, both edges included.
    pub n_z: usize,
}

impl Default for GridSpec {
    fn default() -> Self {
        GridSpec { n_theta: 90, n_z: 21 }
    }
}

/// Why a grid specification is invalid.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GridError {
    /// Nθ is odd or outside 8..=4096.
    #[error("grid.n_theta = {0} is out of range: an even number from 8 to 4096")]
    Theta(usize),
    /// Nz is outside 5..=1025.
    #[error("grid.n_z = {0} is out of range: 5 ≤ n_z ≤ 1025")]
    Z(usize),
    /// The text is not `<n_theta>x<n_z>`.
    #[error("grid '{0}' is not of the form <n_theta>x<n_z>, e.g. 90x21")]
    Parse(String),
}

impl std::str::FromStr for GridSpec {
    type Err = GridError;
    fn from_str(s: &str) -> Result<Self, GridError> {
        let (a, b) = s.split_once(['x', 'X']).ok_or_else(|| GridError::Parse(s.into()))?;
        let n_theta = a.trim().parse().map_err(|_| GridError::Parse(s.into()))?;
        let n_z = b.trim().parse().map_err(|_| GridError::Parse(s.into()))?;
        let g = GridSpec { n_theta, n_z };
        g.validate()?;
        Ok(g)
    }
}

impl std::fmt::Display for GridSpec {
    /// As a study file writes it: `90x21`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.n_theta, self.n_z)
    }
}

impl GridSpec {
    /// Checks the ranges: Nθ even in 8..=4096, Nz in 5..=1025.
    pub fn validate(&self) -> Result<(), GridError> {
        if self.n_theta < 8 || self.n_theta > 4096 || !self.n_theta.is_multiple_of(2) {
            return Err(GridError::Theta(self.n_theta));
        }
        if self.n_z < 5 || self.n_z > 1025 {
            return Err(GridError::Z(self.n_z));
        }
        Ok(())
    }
}

/// A grid with its orifice table. Node (j, k) has flat index `k * n_theta + j`.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Node angles Θⱼ in [0, 2π), increasing.
    pub theta: Vec<f64>,
    /// Node axial positions zₖ, z₀ = 0, z_{n−1} = L.
    pub z: Vec<f64>,
    /// Control-volume average of ⊙ at each node, m² (0 outside orifices).
    pub orifice_weight_m2: Vec<f64>,
    /// Orifice index at each node, `u32::MAX` outside orifices.
    pub orifice_id: Vec<u32>,
}

/// Node positions on [0, span] (closed) or [0, span) (periodic) with density raised to
/// `1 + amp` within `core` of each centre and blended back over `taper`.
fn graded_nodes(n: usize, span: f64, periodic: bool, zones: &[(f64, f64)], refine: f64) -> Vec<f64> {
    let intervals = if periodic { n } else { n - 1 };
    let d0 = span / intervals as f64;
    if zones.is_empty() {
        return (0..n).map(|i| i as f64 * d0).collect();
    }
    // Sample the density on a fine uniform mesh; zones are (centre, half-width).
    let m = 20_000usize;
    let ds = span / m as f64;
    let dist = |s: f64, c: f64| if periodic { wrap_pi((s - c) * 2.0 * PI / span).abs() * span / (2.0 * PI) } else { (s - c).abs() };
    let bump = |s: f64| -> f64 {
        let mut b: f64 = 0.0;
        for &(c, a) in zones {
            let d = dist(s, c);
            // Flat core over the orifice with 20 % margin; cosine taper over 2 half-widths so
            // the spacing grades smoothly (keeps the non-uniform central differences accurate).
            let core = 1.2 * a;
            let taper = 2.0 * a;
            let v = if d <= core {
                1.0
            } else if d < core + taper {
                0.5 * (1.0 + (PI * (d - core) / taper).cos())
            } else {
                0.0
            };
            b = b.max(v);
        }
        b
    };
    let samples: Vec<f64> = (0..=m).map(|i| bump(i as f64 * ds)).collect();
    let bint: f64 = samples.windows(2).map(|w| 0.5 * (w[0] + w[1]) * ds).sum();
    // Target spacing inside the zones; cap the share of nodes spent there at 60 %.
    let target = (refine).min(d0);
    let mut amp = if target < d0 { (span - intervals as f64 * target) / (intervals as f64 * target - bint).max(1e-300) } else { 0.0 };
    let share = |amp: f64| (1.0 + amp) * bint / (span + amp * bint);
    if amp < 0.0 || share(amp) > 0.6 {
        // Solve share(amp) = 0.6 for amp.
        amp = (0.6 * span - bint) / (bint - 0.6 * bint).max(1e-300);
        amp = amp.max(0.0);
    }
    let mut cdf = vec![0.0; m + 1];
    for i in 1..=m {
        cdf[i] = cdf[i - 1] + 0.5 * (2.0 + amp * (samples[i - 1] + samples[i])) * ds;
    }
    let total = cdf[m];
    let mut out = Vec::with_capacity(n);
    let mut seg = 0usize;
    for i in 0..n {
        let level = total * i as f64 / intervals as f64;
        while seg + 1 < m && cdf[seg + 1] < level {
            seg += 1;
        }
        let (c0, c1) = (cdf[seg], cdf[seg + 1]);
        let t = if c1 > c0 { ((level - c0) / (c1 - c0)).clamp(0.0, 1.0) } else { 0.0 };
        out.push((seg as f64 + t) * ds);
    }
    if !periodic {
        out[n - 1] = span;
    }
    out
}

impl Grid {
    /// Builds the grid for a bearing: uniform without orifices, refined around them
    /// otherwise (about six nodes across each orifice diameter where the node budget
    /// allows).
    pub fn new(bearing: &Bearing, spec: GridSpec) -> Result<Grid, GridError> {
        spec.validate()?;
        let r = bearing.radius_m;
        let l = bearing.width_m;
        let th_zones: Vec<(f64, f64)> = bearing.orifices.iter().map(|o| (o.angle_deg.to_radians(), 0.5 * o.diameter_m / r)).collect();
        let z_zones: Vec<(f64, f64)> = bearing.orifices.iter().map(|o| (o.z_m, 0.5 * o.diameter_m)).collect();
        let dmin = bearing.orifices.iter().map(|o| o.diameter_m).fold(f64::INFINITY, f64::min);
        // Six nodes across the smallest orifice at the default 90 × 21 grid, proportionally
        // more on finer grids (so that a grid "twice finer" really halves every spacing).
        let across_t = 6.0 * spec.n_theta as f64 / 90.0;
        let across_z = 6.0 * (spec.n_z - 1) as f64 / 20.0;
        let theta = graded_nodes(spec.n_theta, 2.0 * PI, true, &th_zones, dmin / r / across_t);
        let z = graded_nodes(spec.n_z, l, false, &z_zones, dmin / across_z);
        let mut g = Grid { theta, z, orifice_weight_m2: vec![], orifice_id: vec![] };
        g.fill_orifices(bearing);
        Ok(g)
    }

    /// Circumferential nodes Nθ.
    pub fn n_theta(&self) -> usize {
        self.theta.len()
    }
    /// Axial nodes Nz, both edges included.
    pub fn n_z(&self) -> usize {
        self.z.len()
    }
    /// Nodes in all, Nθ · Nz (the length of a flat field).
    pub fn len(&self) -> usize {
        self.theta.len() * self.z.len()
    }
    /// Whether the grid has no nodes (never for a grid from [`Grid::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Spacing from node j to node j+1 (periodic), rad.
    pub fn dtheta(&self, j: usize) -> f64 {
        let n = self.theta.len();
        if j + 1 < n { self.theta[j + 1] - self.theta[j] } else { self.theta[0] + 2.0 * PI - self.theta[n - 1] }
    }
    /// Spacing from node k to node k+1, m (k < n_z − 1).
    pub fn dz(&self, k: usize) -> f64 {
        self.z[k + 1] - self.z[k]
    }
    /// Control-volume width around node j (rad), half the sum of its two spacings.
    pub fn wtheta(&self, j: usize) -> f64 {
        let n = self.theta.len();
        0.5 * (self.dtheta((j + n - 1) % n) + self.dtheta(j))
    }
    /// Trapezoid weight of node k across the width (m); edges get half a spacing.
    pub fn wz(&self, k: usize) -> f64 {
        let n = self.z.len();
        let left = if k > 0 { self.dz(k - 1) } else { 0.0 };
        let right = if k + 1 < n { self.dz(k) } else { 0.0 };
        0.5 * (left + right)
    }

    fn fill_orifices(&mut self, bearing: &Bearing) {
        let (nt, nz) = (self.n_theta(), self.n_z());
        self.orifice_weight_m2 = vec![0.0; nt * nz];
        self.orifice_id = vec![u32::MAX; nt * nz];
        let r = bearing.radius_m;
        const SUB: usize = 12;
        for (oi, o) in bearing.orifices.iter().enumerate() {
            let a = 0.5 * o.diameter_m;
            let th0 = o.angle_deg.to_radians();
            for k in 1..nz - 1 {
                let z_lo = 0.5 * (self.z[k - 1] + self.z[k]);
                let z_hi = 0.5 * (self.z[k] + self.z[k + 1]);
                if z_hi < o.z_m - a || z_lo > o.z_m + a {
                    continue;
                }
                for j in 0..nt {
                    let w_lo = 0.5 * self.dtheta((j + nt - 1) % nt);
                    let w_hi = 0.5 * self.dtheta(j);
                    let dc = wrap_pi(self.theta[j] - th0);
                    if (dc + w_hi) * r < -a || (dc - w_lo) * r > a {
                        continue;
                    }
                    // Midpoint rule on SUB×SUB sub-cells of the control volume.
                    let mut acc = 0.0;
                    for si in 0..SUB {
                        let t = dc - w_lo + (si as f64 + 0.5) / SUB as f64 * (w_lo + w_hi);
                        for sk in 0..SUB {
                            let zz = z_lo + (sk as f64 + 0.5) / SUB as f64 * (z_hi - z_lo);
                            let r2 = (r * t).powi(2) + (zz - o.z_m).powi(2);
                            acc += (a * a - r2).max(0.0);
                        }
                    }
                    let w = acc / (SUB * SUB) as f64;
                    let idx = k * nt + j;
                    if w > self.orifice_weight_m2[idx] {
                        self.orifice_weight_m2[idx] = w;
                        self.orifice_id[idx] = oi as u32;
                    }
                }
            }
        }
    }

    /// Nodes of the orifice's centre neighbourhood: the node nearest the orifice centre
    /// (used for the film pressure P_jb seen by an injector, thesis §4.2.1).
    pub fn nearest_node(&self, theta_rad: f64, z_m: f64) -> usize {
        let j = (0..self.n_theta()).min_by(|&a, &b| wrap_pi(self.theta[a] - theta_rad).abs().total_cmp(&wrap_pi(self.theta[b] - theta_rad).abs())).unwrap_or(0);
        let k = (0..self.n_z()).min_by(|&a, &b| (self.z[a] - z_m).abs().total_cmp(&(self.z[b] - z_m).abs())).unwrap_or(0);
        k * self.n_theta() + j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::Orifice;

    fn bearing(orifices: Vec<Orifice>) -> Bearing {
        Bearing { radius_m: 0.03, width_m: 0.045, clearance_m: 30e-6, viscosity_pa_s: 0.01, orifices }
    }

    #[test]
    fn uniform_without_orifices() {
        let g = Grid::new(&bearing(vec![]), GridSpec::default()).unwrap();
        for j in 0..90 {
            assert!((g.dtheta(j) - 2.0 * PI / 90.0).abs() < 1e-12);
        }
        assert!((g.z[20] - 0.045).abs() < 1e-15);
        let s: f64 = (0..90).map(|j| g.wtheta(j)).sum();
        assert!((s - 2.0 * PI).abs() < 1e-12);
    }

    #[test]
    fn refined_grid_resolves_the_hagen_poiseuille_integral() {
        let o = Orifice { angle_deg: 200.0, z_m: 0.009, diameter_m: 0.003, length_m: 0.025, channel: 0 };
        let b = bearing(vec![o]);
        let g = Grid::new(&b, GridSpec::default()).unwrap();
        // Spacing near the orifice is finer than the uniform 4°.
        let j = g.nearest_node(200f64.to_radians(), 0.009) % 90;
        assert!(g.dtheta(j) < 0.5 * 2.0 * PI / 90.0, "dθ = {}", g.dtheta(j));
        let mut integral = 0.0;
        for k in 0..g.n_z() {
            for j in 0..g.n_theta() {
                integral += g.orifice_weight_m2[k * 90 + j] * b.radius_m * g.wtheta(j) * g.wz(k);
            }
        }
        let exact = PI * (0.0015f64).powi(4) / 2.0;
        assert!((integral / exact - 1.0).abs() < 0.01, "∫⊙dA = {integral:e}, exact {exact:e}");
    }

    #[test]
    fn odd_theta_count_is_rejected() {
        assert!(matches!("91x21".parse::<GridSpec>(), Err(GridError::Theta(91))));
        assert!("90x21".parse::<GridSpec>().is_ok());
        assert!(matches!("90-21".parse::<GridSpec>(), Err(GridError::Parse(_))));
    }
}
