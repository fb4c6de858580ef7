//! Cavitation treatment (thesis §3.3.3).
//!
//! * `gumbel` — the thesis's choice: solve the linear modified Reynolds equation with
//!   p = 0 on the boundaries, then discard sub-ambient pressures (p ← max(p, 0)) before
//!   integrating forces. Cheap, not mass-conserving at rupture.
//! * `reynolds` — Swift–Stieber: p ≥ 0 enforced during the solve, i.e. the linear
//!   complementarity problem  A p ≥ b, p ≥ 0, pᵀ(A p − b) = 0. Solved by projected SOR
//!   or, for the LU reference, by a primal–dual active-set iteration. Gives
//!   ∂p/∂n = 0 at the rupture boundary, as in Raimondi & Boyd's tables.

use serde::{Deserialize, Serialize};

/// Cavitation treatment of the film solve (study-file names `gumbel`, `reynolds`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cavitation {
    /// Solve, then clip sub-ambient pressure (thesis default, hence ours).
    #[default]
    Gumbel,
    /// Swift–Stieber: p ≥ 0 during the solve.
    Reynolds,
}

impl std::str::FromStr for Cavitation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "gumbel" => Ok(Cavitation::Gumbel),
            "reynolds" => Ok(Cavitation::Reynolds),
            _ => Err(format!("cavitation '{s}' is not one of: gumbel, reynolds")),
        }
    }
}

impl Cavitation {
    /// Projects a Gauss–Seidel value onto the admissible set.
    #[inline(always)]
    pub fn project(self, p: f64) -> f64 {
        match self {
            Cavitation::Gumbel => p,
            Cavitation::Reynolds => p.max(0.0),
        }
    }

    /// Post-solve treatment of a field (Gumbel's clipping; Reynolds fields are already ≥ 0).
    pub fn finish(self, p: &mut [f64]) {
        for v in p.iter_mut() {
            *v = v.max(0.0);
        }
    }
}
