// Shared head of every film kernel (`reynolds_sor.wgsl`, `film_integrals.wgsl`): the
// structs the host mirrors field for field (src/backend/gpu/types.rs; tests/gpu.rs checks
// their layout with naga) and bindings 0–6 of the batch bind group that
// src/backend/gpu/mod.rs::GpuBackend::new lays out. Not a program by itself: the host
// prepends it to each kernel's body when the shaders load (`wgsl!` in src/backend/gpu/mod.rs).

struct Batch {
    n_grids: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct GridParams {
    nt: u32,
    nz: u32,
    field_off: u32,
    j_off: u32,
    k_off: u32,
    on_off: u32,
    n_on: u32,
    flags: u32,
    max_iter: u32,
    omega: f32,
    // Absolute stopping threshold tolerance·‖b‖∞ and 1/‖b‖∞ (for the reported residual).
    tol_abs: f32,
    inv_bscale: f32,
    osum_off: u32,
    n_orif: u32,
    // Inlet columns for the inflow integral: jn downstream, jm upstream (0xffffffff: the cut).
    jn: u32,
    jm: u32,
    // Stop when the largest Gauss–Seidel correction |gs − p| < ptol · max|p| (f32-safe test).
    ptol: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct JCoef {
    aeo: f32,
    awo: f32,
    ath: f32,
    t: f32,
    src: f32,
    cx: f32,
    cy: f32,
    cf: f32,
}

struct KCoef {
    wz: f32,
    an: f32,
    as_: f32,
    _pad0: f32,
}

struct OrNode {
    idx: u32,
    oid: u32,
    a_o: f32,
    b_o: f32,
    w: f32,
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

struct GridOut {
    iterations: u32,
    status: u32,
    residual: f32,
    p_max: f32,
    i_max: u32,
    fx: f32,
    fy: f32,
    fric_p: f32,
    q_side_sum: f32,
    inlet_sum: f32,
    _pad0: f32,
    _pad1: f32,
}

@group(0) @binding(0) var<uniform> batch: Batch;
@group(0) @binding(1) var<storage, read> grids: array<GridParams>;
@group(0) @binding(2) var<storage, read> jcoef: array<JCoef>;
@group(0) @binding(3) var<storage, read> kcoef: array<KCoef>;
@group(0) @binding(4) var<storage, read> onodes: array<OrNode>;
@group(0) @binding(5) var<storage, read_write> field: array<f32>;
@group(0) @binding(6) var<storage, read_write> outs: array<GridOut>;
