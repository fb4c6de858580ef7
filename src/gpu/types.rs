//! Host ↔ shader structs. Each mirrors a WGSL struct of `shaders/reynolds_sor.wgsl` /
//! `shaders/film_integrals.wgsl` field for field (`tests/gpu.rs` checks sizes and offsets
//! against naga's layout). All members are 4-byte scalars, so the std430/uniform layouts
//! need no implicit padding; the explicit `_pad` fields round structs to 16 bytes.

use bytemuck::{Pod, Zeroable};

/// Uniform: how many grids the dispatch covers (the 2D dispatch rounds up).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct Batch {
    pub n_grids: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// Flag bits of [`GridParams::flags`].
pub const FLAG_WARM: u32 = 1;
pub const FLAG_PROJECT: u32 = 2;
pub const FLAG_ZERO: u32 = 4;

/// [`GridOut::status`] values.
pub const STATUS_OK: u32 = 0;
pub const STATUS_NO_CONVERGENCE: u32 = 1;
pub const STATUS_NON_FINITE: u32 = 2;

/// Per grid: sizes, offsets into the packed batch arrays and solver settings.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct GridParams {
    pub nt: u32,
    pub nz: u32,
    /// Offset of the slot's field in the resident field buffer (f32 elements).
    pub field_off: u32,
    pub j_off: u32,
    pub k_off: u32,
    pub on_off: u32,
    pub n_on: u32,
    pub flags: u32,
    pub max_iter: u32,
    pub omega: f32,
    pub tol_abs: f32,
    pub inv_bscale: f32,
    pub osum_off: u32,
    pub n_orif: u32,
    pub jn: u32,
    pub jm: u32,
    /// Pressure-correction stopping threshold (relative to max|p|), see `gpu` module docs.
    pub ptol: f32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// Per circumferential node j.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct JCoef {
    /// ae·east_open, aw·west_open (neighbour terms) and ae + aw (diagonal).
    pub aeo: f32,
    pub awo: f32,
    pub ath: f32,
    /// wθ H³ (multiplies an/as).
    pub t: f32,
    /// Source per unit wz, Pa.
    pub src: f32,
    /// Integration weights: r wθ cos Θ, r wθ sin Θ, −½ c ∂H/∂Θ wθ.
    pub cx: f32,
    pub cy: f32,
    pub cf: f32,
}

/// Per axial node k.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct KCoef {
    pub wz: f32,
    pub an: f32,
    pub as_: f32,
    pub _pad0: f32,
}

/// One node inside an orifice.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct OrNode {
    /// Flat node index k·Nθ + j.
    pub idx: u32,
    /// Orifice index within the bearing.
    pub oid: u32,
    /// aO and aO·Pᵢ.
    pub a_o: f32,
    pub b_o: f32,
    /// Control-volume average of ⊙ (m²), for P_jb.
    pub w: f32,
    pub _pad0: f32,
    pub _pad1: f32,
    pub _pad2: f32,
}

/// Per grid result: written by the SOR kernel (iterations, status, residual) and the
/// integral kernel (the rest).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct GridOut {
    pub iterations: u32,
    pub status: u32,
    /// Relative residual ‖r‖∞/‖b‖∞ at the last test.
    pub residual: f32,
    pub p_max: f32,
    pub i_max: u32,
    pub fx: f32,
    pub fy: f32,
    pub fric_p: f32,
    pub q_side_sum: f32,
    pub inlet_sum: f32,
    pub _pad0: f32,
    pub _pad1: f32,
}

/// (WGSL struct name, host size, host field offsets in declaration order) for the layout test.
pub fn host_layouts() -> Vec<(&'static str, usize, Vec<usize>)> {
    use std::mem::{offset_of, size_of};
    macro_rules! offs {
        ($t:ty; $($f:ident),*) => { vec![$(offset_of!($t, $f)),*] };
    }
    vec![
        ("Batch", size_of::<Batch>(), offs!(Batch; n_grids, _pad0, _pad1, _pad2)),
        (
            "GridParams",
            size_of::<GridParams>(),
            offs!(GridParams; nt, nz, field_off, j_off, k_off, on_off, n_on, flags, max_iter, omega, tol_abs, inv_bscale, osum_off, n_orif, jn, jm, ptol, _pad0, _pad1, _pad2),
        ),
        ("JCoef", size_of::<JCoef>(), offs!(JCoef; aeo, awo, ath, t, src, cx, cy, cf)),
        ("KCoef", size_of::<KCoef>(), offs!(KCoef; wz, an, as_, _pad0)),
        ("OrNode", size_of::<OrNode>(), offs!(OrNode; idx, oid, a_o, b_o, w, _pad0, _pad1, _pad2)),
        (
            "GridOut",
            size_of::<GridOut>(),
            offs!(GridOut; iterations, status, residual, p_max, i_max, fx, fy, fric_p, q_side_sum, inlet_sum, _pad0, _pad1),
        ),
    ]
}
