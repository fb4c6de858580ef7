//! GPU film backend: batched red-black SOR in WGSL through wgpu, in f32, f64, mixed or
//! mixed-ff precision ([`Precision`]; `auto`: f64 where the adapter has `SHADER_F64`, else
//! mixed-ff), and the mass-conserving (JFO) p–θ SOR in f64 (see below).
//!
//! It solves exactly the CPU's discrete system (`crate::reynolds`): the modified Reynolds
//! equation for radial injection (thesis Eq. 4.1) in the conservative form of Eq. 4.4,
//!
//! `aP p − aE p_E − aW p_W − aN p_N − aS p_S = aO Pᵢ − wz_k · srcⱼ`,
//!
//! with the film-start cut at the largest gap (`east_open`/`west_open`), the orifice term
//! and either Gumbel (solve, then clip) or Swift–Stieber (projected SOR) cavitation.
//!
//! # Data flow
//! * The host assembles each grid's [`Stencil`] in f64 (same code as the CPU paths, so the
//!   formulas are identical by construction), picks ω with `gpu_omega` (f64), and
//!   uploads only the separable parts: per j (aE·eo, aW·wo, aE+aW, wθH³, src and three
//!   integration weights, 32 B), per k (wz, an, as, 16 B) and the grid's orifice nodes
//!   (aO, aO·Pᵢ, ⊙̄, 32 B each). Per 90×21 grid: 3.3 KB, against 7.5 KB for one f32 field.
//! * Pressure fields stay resident in one device buffer, a region per slot, and warm-start
//!   the next solve of that slot. Only [`types::GridOut`] (48 B per grid) and two sums per
//!   orifice come back; whole fields only through [`FilmBackend::pressure_field`].
//! * One command buffer per batch: [`sor::SorKernel`] (one workgroup per grid, the sweeps
//!   in workgroup memory) then [`integrals::IntegralKernel`]; dispatches are 2-D when a
//!   batch exceeds 65 535 grids.
//!
//! # Precision variants
//! Each kernel is composed as [`variant_header`] (`alias real = f32;` or `f64;` and the
//! workgroup capacities), [`PRELUDE`] and its body; the host structs of [`types`] are generic
//! over the same scalar. f32: the kernel of the stopping test below. f64: the same kernel
//! with `real = f64`, stopping at ‖b − A p‖∞ < min(tolerance, [`GPU_F64_TOLERANCE`])·‖b‖∞.
//! Mixed (`shaders/reynolds_sor_mixed.wgsl`): f32 sweeps on a correction, an f64 residual
//! and update every 8 sweeps, the same stopping test as f64. f64 and mixed need the
//! adapter's `SHADER_F64` (lavapipe has it). Mixed-ff (`shaders/reynolds_sor_ff.wgsl`,
//! `shaders/film_integrals_ff.wgsl`): mixed with float-float (`shaders/df64.wgsl`, two f32
//! per value, `real = vec2<f32>`, [`types::Ff`]) for f64 — field, coefficients, residual,
//! update and integrals — so no f64 on the device; its floor is [`GPU_FF_FLOOR_REL`]. It is
//! what `mixed` and `auto` run on an adapter without `SHADER_F64`, and runs anywhere when
//! asked for by name. Its backend first checks the float-float primitives on the device
//! ([`ff::check`]) and refuses to open where a compiler breaks them.
//!
//! # Limits (checked on the host, clear `FilmError::Backend` otherwise)
//! A grid must fit workgroup memory: f32: Nθ·Nz ≤ 4096, Nθ ≤ 256, Nz ≤ 128; f64, mixed, mixed-ff:
//! Nθ·Nz ≤ 2048, Nθ ≤ 128, Nz ≤ 64 ([`sor::capacity`]); at most 255 orifice nodes. Larger
//! grids (e.g. 360×81) are rejected rather than run from global memory: use the `sor` or
//! `lu` backend for them. The adapter must offer 32 KB of workgroup memory (every desktop
//! GPU and lavapipe do).
//!
//! # Stopping test in f32
//! Every [`sor::CHECK_EVERY`] sweeps the kernel stops when either
//! * ‖b − A p‖∞ < max(tolerance, [`GPU_TOLERANCE_FLOOR`]) · ‖b‖∞ — the CPU test, or
//! * max |gs − p| < ptol · max |p| with ptol = max(10·tolerance, [`GPU_PTOL_FLOOR`]) = 1e-6
//!   by default — the largest Gauss–Seidel correction, measured in pressure.
//! * ‖b − A p‖∞ < [`GPU_F32_FLOOR_REL`] · max aP|p| (its rounding floor) once ‖b − A p‖∞
//!   has set no new low for [`GPU_F32_FLOOR_STALL`] checks: a solve whose f32 floor lies
//!   above both targets (e.g. 3.4e-7 of ‖b‖∞ and corrections of 1.6e-6 of max|p| at SOR's
//!   ω near 2) stops there instead of sweeping to `max_iterations`.
//!
//! The first alone does not work in f32: where aP·p ≫ b (short bearings, where the axial
//! coefficients dominate; the node beside the film-start cut, whose spacing can be 1e-4 of
//! a cell; orifice nodes) rounding of p alone leaves ‖b − A p‖∞/‖b‖∞ at 1e-4, so a
//! b-relative tolerance of 1e-5…1e-7 is never reached although the field is already
//! accurate to f32. The correction test has a floor of a few ulps of p whatever the
//! coefficient scale. The reported `residual` is still ‖b − A p‖∞/‖b‖∞ (≈1e-4 typically).
//! Measured (tests/gpu.rs, lavapipe): Raimondi & Boyd L/D 0.25/0.5/1, ε 0.1–0.9,
//! Swift–Stieber: |F|, Fx, Fy, friction, p_max, Q, Q_s within 1.3e-5 of the f64 LU solve;
//! 32 random injected bearings (both cavitation models): within 7e-5.
//! Injection flow q = G (P − P_jb) is computed from f32 sums; when an orifice feeds a film
//! at nearly its own pressure its relative error grows (the pressure difference is a few
//! f32 ulps of P); as an equivalent pressure error it stays below 1e-5 of p_max.
//!
//! # Mass-conserving cavitation (JFO), f64 only
//! [`jfo::JfoKernel`] (`shaders/reynolds_jfo.wgsl`) runs the CPU SOR's red-black projected
//! p–θ update (`crate::backend::sor::jfo_sor_solve`) on the same discrete system: the host
//! assembles the f64 stencil (time-stepped by the slot's content step, as on the CPU), and
//! the kernel takes aP, aO·Pᵢ and the step's known content term per node and the transport
//! per column from it, combining them in the CPU's operation order with the CPU's ω; the
//! stopping test is the CPU's JFO residual, every [`sor::CHECK_EVERY`] sweeps, at the f64
//! kernel's tolerance (≤ [`GPU_F64_TOLERANCE`] of `b_scale`) or its rounding floor. On
//! lavapipe (no contraction) its iterates are the CPU's bit for bit, so results equal the
//! CPU SOR's to the sweep the two stop at. p and θ come back after every solve and
//! `crate::film::integrate` runs on the host: friction on θ, cavitated fraction, supply,
//! storage and content are the CPU's own integrals. The backend keeps per slot what the
//! CPU backends keep: θ (the next solve's warm start with the resident p), the content of
//! the last solve and the step in progress (`commit_content`, `retime_content`; `release`
//! clears them, a solve of another model drops θ). Limits: Nθ·Nz ≤ [`jfo::MAX_NODES`]
//! (p and θ in workgroup memory); f32 and mixed refuse JFO problems with a
//! `FilmError::Backend` naming the precision.
//!
//! # Differences from the CPU `sor` backend
//! Iteration counts are multiples of 8 (the test interval, or the sweep cap), and the
//! stopping test differs as above. A slot repeated within one batch is
//! solved in a following submission, warm-started from the earlier element.

mod adapter;
pub mod ff;
pub mod integrals;
pub mod jfo;
mod noise;
pub mod sor;
pub mod types;

pub use super::Precision;
use super::{ContentStep, FilmBackend, FilmProblem, JfoSlots, SolverParams};
use crate::backend::jfo_slot_state;
use crate::cavitation::{Cavitation, ClippedIntegral};
use crate::film::FilmResult;
use crate::reynolds::{FilmContent, FilmError, Stencil};
pub use adapter::{AdapterSummary, adapter_available, auto};
use adapter::{request_adapter, summary};
use jfo::{PreparedJfo, prepare_jfo};
use noise::Noise;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::fmt;
use std::sync::Arc;
use types::*;
use wgpu::util::DeviceExt;

/// Over-relaxation for the f32 kernel: Young's optimum with ρ_J the *largest* column
/// estimate (the CPU's `auto_omega` takes the mean, which converges faster in f64). The
/// f32 stopping test (pressure correction, see module docs) was validated against LU with
/// this larger ω; with the mean-based ω it stopped some slowly converging grids early
/// (2e-3 force error on one random hybrid case).
fn gpu_omega(s: &Stencil) -> f64 {
    super::sor::omega_estimate(s, true)
}

/// `shaders/prelude.wgsl`: the WGSL every kernel's source has after its [`variant_header`]
/// (the structs mirrored by [`types`] and bindings 0–6 of the batch bind group).
pub const PRELUDE: &str = include_str!("../../../shaders/prelude.wgsl");

/// `shaders/df64.wgsl`: the float-float arithmetic the mixed-ff kernels have after
/// [`PRELUDE`] (no f64 on the device; see [`ff`]).
pub const DF64: &str = include_str!("../../../shaders/df64.wgsl");

/// The first lines of every kernel of a precision variant: the scalar `real` (f32 for
/// `F32`, f64 for `F64` and `Mixed`, `vec2<f32>` — a float-float value — for `MixedFf`) and
/// the workgroup capacities of [`sor::capacity`]. `Auto` is not a kernel: it panics.
pub fn variant_header(precision: Precision) -> String {
    assert!(precision != Precision::Auto, "variant_header: resolve Precision::Auto first");
    let real = match precision {
        Precision::F32 => "f32",
        Precision::MixedFf => "vec2<f32>",
        _ => "f64",
    };
    let (nodes, nt, nz) = sor::capacity(precision);
    format!(
        "// Variant header ({precision}): composed by src/backend/gpu/mod.rs::variant_header.\nalias real = {real};\nconst MAX_NODES: u32 = {nodes}u;\nconst MAX_NT: u32 = {nt}u;\nconst MAX_NZ: u32 = {nz}u;\n"
    )
}

/// The four kernel variants, in the order the tests and benchmarks run them.
pub const VARIANTS: [Precision; 4] = [Precision::F32, Precision::F64, Precision::Mixed, Precision::MixedFf];

/// Whether a kernel variant needs the adapter's `SHADER_F64` (f64 and mixed).
pub fn needs_f64(precision: Precision) -> bool {
    matches!(precision, Precision::F64 | Precision::Mixed)
}

/// Workgroup memory the SOR shader declares (bytes, rounded up).
pub const SHARED_BYTES: u32 = 32768;
/// Lowest relative residual ‖r‖∞/‖b‖∞ the f32 solve is asked to reach (see module docs).
pub const GPU_TOLERANCE_FLOOR: f64 = 1e-7;
/// Pressure-correction test: ptol = max(PTOL_PER_TOL · tolerance, GPU_PTOL_FLOOR); with the
/// default tolerance (1e-8) that is the floor, 1e-6 of max|p|, a few f32 ulps above the
/// rounding floor. Dimensionless factor on the requested tolerance.
pub const PTOL_PER_TOL: f64 = 10.0;
/// Lowest ptol, relative to max|p| (dimensionless; see [`PTOL_PER_TOL`]).
pub const GPU_PTOL_FLOOR: f64 = 1e-6;
/// Relative residual ‖b − A p‖∞/‖b‖∞ the f64 and mixed kernels stop at when the requested
/// tolerance is looser: at the CPU's 1e-8 a solve's forces still carry ~1e-8 of iteration
/// error; 1e-12 puts them within 1e-10 of the LU solve (tests/gpu.rs) for ~40 % more sweeps.
pub const GPU_F64_TOLERANCE: f64 = 1e-12;
/// Lowest relative residual asked of the f64 and mixed kernels (f64 rounding where aP·p ≫ b).
pub const GPU_F64_TOLERANCE_FLOOR: f64 = 1e-14;
/// The f64 and mixed kernels also stop once ‖b − A p‖∞ < this · max aP·|p|, measured in
/// the kernel each check: the residual's rounding floor (16 ε, as the CPU's
/// `Stencil::residual_floor`, but over every node, since at 1e-12 film nodes at very high
/// pressure floor it too). Without it a feed hole in a thin film (ice_design_space
/// candidate 1 at 40×9, ε 0.98: floor 7.3e-12 of b_scale) kept the kernel sweeping at a
/// bit-identical residual until `max_iterations`, and on lavapipe a field that had sat
/// there for ~6900 sweeps came back corrupted (issue #14).
pub const GPU_F64_FLOOR_REL: f64 = 16.0 * f64::EPSILON;
/// The mixed-ff kernel's rounding floor: the same bound in float-float's rounding
/// ([`ff::EPSILON`], 2⁻⁴⁶ per operation, `shaders/df64.wgsl`), 2.3e-13 of max aP·|p|.
pub const GPU_FF_FLOOR_REL: f64 = 16.0 * ff::EPSILON;
/// The f32 kernel's rounding floor: the same bound in f32's epsilon, 1.9e-6 of max aP·|p|.
/// In f32 that is above both other tests' targets, so taken alone it stopped solves that were
/// still converging (2.7e-3 force error on a random hybrid bearing); the kernel takes it
/// only once the residual has stalled for [`GPU_F32_FLOOR_STALL`] checks. Without it, a
/// solve whose f32 floor sits above both tests swept on at a bit-identical residual: design-
/// shard candidate `180 R1 8/4 MPa 3000 rpm`'s cold solve (ε 0.001, pockets at 4 MPa) floors
/// at 3.4e-7 of ‖b‖∞ (test: 1e-7) with GS corrections of 1.2–1.6e-6 of max|p| (test: 1e-6),
/// and on lavapipe its field came back all zero, reported converged, after 6896 sweeps
/// (issue #14; the f64 kernel's fault at the same count, see [`GPU_F64_FLOOR_REL`]).
pub const GPU_F32_FLOOR_REL: f64 = 16.0 * f32::EPSILON as f64;
/// Checks (of [`sor::CHECK_EVERY`] sweeps) without a new low of ‖b − A p‖∞ after which the
/// f32 kernel takes its rounding floor as reached (a converging solve sets new lows).
pub const GPU_F32_FLOOR_STALL: u32 = 16;
/// Grids per submission: bounds the packed arrays well below binding-size limits.
const MAX_CHUNK: usize = 8192;

/// Builds a compute pipeline over the shared batch bind-group layout.
pub(crate) fn kernel_pipeline(device: &wgpu::Device, layout: &wgpu::BindGroupLayout, label: &str, source: &str, entry: &str) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(source.into()) });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some(label), bind_group_layouts: &[Some(layout)], immediate_size: 0 });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pl),
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// Workgroup counts for `n` grids: at most 65 535 per dimension.
pub(crate) fn dispatch_dims(n: u32) -> (u32, u32) {
    const MAX: u32 = 65_535;
    if n <= MAX { (n.max(1), 1) } else { (MAX, n.div_ceil(MAX)) }
}

/// A slot's region of the resident field buffer.
#[derive(Debug, Clone, Copy)]
struct Slot {
    off: u32,
    cap: u32,
    /// Layout of the stored field (warm start only when it matches the next grid).
    nt: u32,
    nz: u32,
    /// The stored field is a converged solve (a failed one leaves no warm start).
    valid: bool,
}

/// Host-side preparation of one problem: device records (in f64, rounded to the kernel's
/// scalar at upload) and what the f64 finish needs.
struct Prepared {
    nt: usize,
    nz: usize,
    jc: Vec<JCoef<f64>>,
    kc: Vec<KCoef<f64>>,
    on: Vec<OrNode<f64>>,
    params: GridParams,
    tol: f64,
    fin: Finish,
}

/// Constants for turning the device sums into a [`FilmResult`] (mirrors `film::integrate`).
struct Finish {
    theta: Vec<f64>,
    z: Vec<f64>,
    k12: f64,
    psi: f64,
    eps: f64,
    c: f64,
    r: f64,
    omega: f64,
    fric_couette: f64,
    /// Constant part of the inflow Σₖ wz ½ Ω r c h and the pressure factor k12 h³/(r δ).
    q_inlet_drag: f64,
    q_inlet_p: f64,
    p_orifice: Vec<f64>,
    sum_ao: Vec<f64>,
}

fn prepare(pb: &FilmProblem<'_>, sp: &SolverParams, precision: Precision) -> Result<Prepared, FilmError> {
    debug_assert!(pb.options.cavitation != Cavitation::Jfo, "JFO problems take prepare_jfo");
    if pb.options.grooves.is_some() {
        // shaders/film_integrals.wgsl has no groove columns (their area, shear and inflow).
        return Err(FilmError::Backend("axial grooves are not implemented in the GPU kernels; use the sor or lu solver".into()));
    }
    if pb.options.cavitation == Cavitation::Gumbel && pb.options.clipped_integral == ClippedIntegral::SubCell {
        // shaders/film_integrals.wgsl ends the clipped film at a node; a GPU result would be
        // the other rule's (the option serves the coefficient paths, which refuse the f32
        // GPU anyway).
        return Err(FilmError::Backend("the sub-cell integral of Gumbel's clipped film is not implemented in the GPU kernels; use the sor or lu solver".into()));
    }
    let (nt, nz) = (pb.grid.n_theta(), pb.grid.n_z());
    let (max_nodes, max_nt, max_nz) = sor::capacity(precision);
    if nt * nz > max_nodes || nt > max_nt || nz > max_nz {
        return Err(FilmError::Backend(format!(
            "grid {nt}×{nz} does not fit GPU workgroup memory at precision {precision} (limits: Nθ·Nz ≤ {max_nodes}, Nθ ≤ {max_nt}, Nz ≤ {max_nz}); \
             use the sor or lu solver for it"
        )));
    }
    let s = Stencil::assemble(pb.bearing, pb.grid, pb.options, &pb.state, pb.p_inj_pa)?;
    let b = pb.bearing;
    let (r, c, mu) = (b.radius_m, b.clearance_m, b.viscosity_pa_s);
    let st = &pb.state;
    let (ex, ey) = (st.x_m / c, st.y_m / c);
    let eps = ex.hypot(ey);
    let psi = if eps > 0.0 { ey.atan2(ex) } else { 0.0 };
    let k12 = c * c * c / (12.0 * mu);

    let jc: Vec<JCoef<f64>> = (0..nt)
        .map(|j| {
            let t = pb.grid.theta[j];
            let (sn, cs) = t.sin_cos();
            let w = s.wth[j];
            JCoef {
                aeo: s.ae[j] * s.east_open[j],
                awo: s.aw[j] * s.west_open[j],
                ath: s.ae[j] + s.aw[j],
                t: w * s.h3[j],
                src: s.src[j],
                cx: cs * r * w,
                cy: sn * r * w,
                cf: -0.5 * c * (ex * sn - ey * cs) * w,
            }
        })
        .collect();
    let kc: Vec<KCoef<f64>> = (0..nz).map(|k| KCoef { wz: s.wz[k], an: s.an[k], as_: s.as_[k], _pad0: 0.0 }).collect();

    let no = b.orifices.len();
    let mut on = Vec::new();
    let mut sum_ao = vec![0.0; no];
    for (idx, &oc) in s.ocoef.iter().enumerate() {
        if oc == 0.0 {
            continue;
        }
        let (j, k) = (idx % nt, idx / nt);
        let (a_o, oid) = s.orifice_term(j, k);
        let oid = oid.expect("ocoef ≠ 0 has an orifice id");
        let w = pb.grid.orifice_weight_m2[idx];
        sum_ao[oid] += a_o;
        on.push(OrNode { idx: idx as u32, oid: oid as u32, a_o, b_o: a_o * s.p_orifice[oid], w, ..Default::default() });
    }
    if on.len() > sor::MAX_ORIFICE_NODES {
        return Err(FilmError::Backend(format!("grid has {} orifice nodes; the GPU kernel holds at most {} (use the sor or lu solver)", on.len(), sor::MAX_ORIFICE_NODES)));
    }

    // Inflow at the line of largest gap: the same face, distance and columns as `integrate`.
    let hfun = |t: f64| 1.0 - ex * t.cos() - ey * t.sin();
    let grid = pb.grid;
    let (jn, t_face, dist, jm) = match s.cut {
        Some((jc_, _de, dw)) => {
            let jn = (jc_ + 1) % nt;
            (jn, grid.theta[jn] - 0.5 * dw, dw, u32::MAX)
        }
        None => {
            let tg = st.max_gap_angle_rad();
            let jn = (0..nt).find(|&j| grid.theta[j] > tg).unwrap_or(0);
            let jm = (jn + nt - 1) % nt;
            let d = grid.dtheta(jm);
            (jn, grid.theta[jn] - 0.5 * d, d, jm as u32)
        }
    };
    let h = hfun(t_face);
    let omega_rot = st.omega_rad_s;
    let wz_sum: f64 = s.wz.iter().sum();

    let (tol, ptol) = match precision {
        Precision::F32 => (sp.tolerance.max(GPU_TOLERANCE_FLOOR), (PTOL_PER_TOL * sp.tolerance).max(GPU_PTOL_FLOOR)),
        _ => (sp.tolerance.clamp(GPU_F64_TOLERANCE_FLOOR, GPU_F64_TOLERANCE), 0.0),
    };
    // The residual scale: f32 rounding is relative to the largest terms (the orifice
    // sources), so the f32 kernel keeps max |b|; the f64 and mixed kernels (f64 residual)
    // converge on the film's own flux scale, as the CPU does (`Stencil::b_scale`).
    let scale = if precision == Precision::F32 { s.b_max } else { s.b_scale };
    let omega = sp.omega.unwrap_or_else(|| gpu_omega(&s));
    let mut flags = 0;
    if s.cavitation == Cavitation::Reynolds {
        flags |= FLAG_PROJECT;
    }
    if s.b_scale == 0.0 {
        flags |= FLAG_ZERO;
    }
    let params = GridParams {
        nt: nt as u32,
        nz: nz as u32,
        n_on: on.len() as u32,
        flags,
        max_iter: sp.max_iterations.clamp(1, u32::MAX as usize) as u32,
        omega: omega as f32,
        tol_abs: (tol * scale) as f32,
        inv_bscale: if scale > 0.0 { (1.0 / scale) as f32 } else { 0.0 },
        n_orif: no as u32,
        jn: jn as u32,
        jm,
        ptol: ptol as f32,
        floor_rel: match precision {
            Precision::F32 => GPU_F32_FLOOR_REL,
            Precision::MixedFf => GPU_FF_FLOOR_REL,
            _ => GPU_F64_FLOOR_REL,
        } as f32,
        floor_stall: if precision == Precision::F32 { GPU_F32_FLOOR_STALL } else { 0 },
        ..Default::default()
    };
    let fin = Finish {
        theta: grid.theta.clone(),
        z: grid.z.clone(),
        k12,
        psi,
        eps,
        c,
        r,
        omega: omega_rot,
        fric_couette: mu * omega_rot * r * r * b.width_m / c * 2.0 * PI / (1.0 - eps * eps).sqrt(),
        q_inlet_drag: wz_sum * 0.5 * omega_rot * r * c * h,
        q_inlet_p: k12 * h * h * h / (r * dist),
        p_orifice: s.p_orifice.clone(),
        sum_ao,
    };
    Ok(Prepared { nt, nz, jc, kc, on, params, tol, fin })
}

/// One problem of a batch, prepared for its kernel.
enum Item {
    Film(Box<Prepared>),
    Jfo(Box<PreparedJfo>),
}

/// The f64 finish of `film::integrate` from the device sums.
fn finish(f: &Finish, o: &GridOut<f64>, osums: &[[f64; 2]], nt: usize) -> Result<FilmResult, FilmError> {
    let vals = [o.fx, o.fy, o.fric_p, o.q_side_sum, o.inlet_sum, o.p_max];
    if vals.iter().any(|v| !v.is_finite()) || osums.iter().flatten().any(|v| !v.is_finite()) {
        return Err(FilmError::NonFinite(format!("GPU film integrals {vals:?}")));
    }
    let (fx, fy) = (o.fx, o.fy);
    let friction = f.fric_couette + o.fric_p;
    let (sp, cp) = f.psi.sin_cos();
    let i_max = o.i_max as usize;
    let (jmax, kmax) = (i_max % nt, (i_max / nt).min(f.z.len() - 1));
    let no = f.p_orifice.len();
    let q_inj: Vec<f64> = (0..no).map(|i| f.k12 * (f.p_orifice[i] * f.sum_ao[i] - osums[i][0])).collect();
    Ok(FilmResult {
        force_x_n: fx,
        force_y_n: fy,
        force_radial_n: -(fx * cp + fy * sp),
        force_tangential_n: -fx * sp + fy * cp,
        p_max_pa: o.p_max,
        p_max_theta_deg: f.theta[jmax.min(nt - 1)].to_degrees(),
        p_max_z_m: f.z[kmax],
        h_min_m: f.c * (1.0 - f.eps),
        h_min_theta_deg: f.psi.rem_euclid(2.0 * PI).to_degrees(),
        friction_force_n: friction,
        friction_power_w: f.omega * f.r * friction,
        p_inj_pa: f.p_orifice.clone(),
        p_supply_pa: f.p_orifice.clone(),
        orifice_open: f.sum_ao.iter().zip(&f.p_orifice).map(|(a, p)| *a > 0.0 && *p > 0.0).collect(),
        q_inj_m3_s: q_inj,
        orifice_conductance_m3_s_pa: f.sum_ao.iter().map(|a| f.k12 * a).collect(),
        // Conductance-weighted, as src/film.rs: q = G (P − p_jb) holds exactly.
        p_jb_pa: (0..no).map(|i| if f.sum_ao[i] > 0.0 { osums[i][0] / f.sum_ao[i] } else { 0.0 }).collect(),
        q_side_m3_s: f.k12 * o.q_side_sum,
        q_inlet_m3_s: f.q_inlet_drag - f.q_inlet_p * o.inlet_sum,
        iterations: o.iterations as usize,
        residual: o.residual,
        friction_power_full_film_w: f.omega * f.r * friction,
        // Not reduced on the device (would need the field back on the host).
        cavitated_fraction: None,
        q_supply_m3_s: None,
        q_storage_m3_s: None,
        content_m3: None,
    })
}

/// The GPU backend: device, pipelines and the resident per-slot fields.
pub struct GpuBackend {
    params: SolverParams,
    /// The kernel that runs (never `Auto`).
    precision: Precision,
    adapter: AdapterSummary,
    device: wgpu::Device,
    queue: wgpu::Queue,
    layout: wgpu::BindGroupLayout,
    sor: sor::SorKernel,
    integrals: integrals::IntegralKernel,
    /// Resident fields (f32, or f64 for the f64 and mixed kernels), `field_cap` elements,
    /// bump-allocated up to `field_used`.
    field: wgpu::Buffer,
    /// Bytes per field element (4 or 8).
    esize: u64,
    field_cap: u64,
    field_used: u64,
    max_field_elems: u64,
    slots: Vec<Option<Slot>>,
    /// Released regions (offset, capacity) for reuse.
    free: Vec<(u32, u32)>,
    /// Measured force and flow noise per problem class (see [`GpuBackend::noise`]).
    noise: std::collections::HashMap<NoiseKey, Noise>,
    /// The JFO kernel, compiled at the first JFO batch.
    jfo: Option<jfo::JfoKernel>,
    /// JFO θ per slot (read back with p after every JFO solve; the warm start of the
    /// slot's next one), content and time step, as the CPU backends keep them.
    jfo_slots: JfoSlots,
}

/// What the force noise is measured per: grid size, cavitation model, orifice count.
type NoiseKey = (usize, usize, u8, usize);

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only }, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

fn backend_err(what: &str, e: impl fmt::Display) -> FilmError {
    FilmError::Backend(format!("{what}: {e}"))
}

impl GpuBackend {
    /// Opens the best adapter (hardware preferred) with the kernels of `params.precision`
    /// (`auto`: f64 where the adapter has `SHADER_F64`, else f32). Fails with
    /// `FilmError::Backend` when there is no adapter, it lacks the 32 KB of workgroup memory
    /// the kernels need, or f64/mixed is asked of an adapter without `SHADER_F64`.
    pub fn new(params: SolverParams) -> Result<GpuBackend, FilmError> {
        let adapter = request_adapter()?;
        let info = summary(&adapter);
        let precision = params.precision.resolve(info.shader_f64).map_err(|e| FilmError::Backend(format!("GPU adapter {info}: {e}")))?;
        let al = adapter.limits();
        if al.max_compute_workgroup_storage_size < SHARED_BYTES {
            return Err(FilmError::Backend(format!("GPU adapter {info} offers {} B of workgroup memory, the film kernel needs {SHARED_BYTES} B", al.max_compute_workgroup_storage_size)));
        }
        let limits = wgpu::Limits {
            max_compute_workgroup_storage_size: SHARED_BYTES,
            max_storage_buffer_binding_size: al.max_storage_buffer_binding_size,
            max_buffer_size: al.max_buffer_size,
            ..wgpu::Limits::default()
        };
        let required_features = if needs_f64(precision) { wgpu::Features::SHADER_F64 } else { wgpu::Features::empty() };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor { label: Some("oilfilm"), required_limits: limits, required_features, ..Default::default() }))
            .map_err(|e| backend_err(&format!("cannot open GPU device {info}"), e))?;
        // Errors are collected through error scopes per batch; never panic from a callback.
        device.on_uncaptured_error(Arc::new(|e| tracing::error!("wgpu: {e}")));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("film batch"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                    count: None,
                },
                storage_entry(1, true),
                storage_entry(2, true),
                storage_entry(3, true),
                storage_entry(4, true),
                storage_entry(5, false),
                storage_entry(6, false),
                storage_entry(7, false),
            ],
        });
        // A kernel the driver refuses is an error here, not an invalid pipeline at the first batch.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let sor = sor::SorKernel::new(&device, &layout, precision);
        let integrals = integrals::IntegralKernel::new(&device, &layout, precision);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(FilmError::Backend(format!("GPU adapter {info}: the {precision} film kernels do not compile: {e}")));
        }
        if precision == Precision::MixedFf {
            // Float-float needs a compiler that keeps its error terms and a fused fma: run
            // its primitives on this device against exact results before trusting it.
            ff::check(&device, &queue, true).map_err(|e| FilmError::Backend(format!("GPU adapter {info}: the mixed-ff kernels cannot run: {e}; use precision = \"f32\"")))?;
        }
        let esize = if precision == Precision::F32 { 4 } else { 8 };
        let field_cap = 1 << 16;
        let field = Self::field_buffer(&device, field_cap, esize);
        let max_field_elems = (al.max_storage_buffer_binding_size.min(al.max_buffer_size) / esize).min(u32::MAX as u64);
        Ok(GpuBackend {
            params,
            precision,
            adapter: info,
            device,
            queue,
            layout,
            sor,
            integrals,
            field,
            esize,
            field_cap,
            field_used: 0,
            max_field_elems,
            slots: vec![],
            free: vec![],
            noise: Default::default(),
            jfo: None,
            jfo_slots: JfoSlots::default(),
        })
    }

    /// The adapter this backend runs on.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.adapter
    }

    /// The kernel precision that runs (`auto` resolved).
    pub fn precision(&self) -> Precision {
        self.precision
    }

    fn field_buffer(device: &wgpu::Device, elems: u64, esize: u64) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("resident fields"),
            size: elems * esize,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Region for `slot` holding `n` nodes; reuses the slot's or a released region.
    fn region(&mut self, slot: usize, n: u32) -> Result<u32, FilmError> {
        if let Some(Some(s)) = self.slots.get(slot) {
            if s.cap >= n {
                return Ok(s.off);
            }
            let (off, cap) = (s.off, s.cap);
            self.free.push((off, cap));
        }
        if let Some(i) = self.free.iter().position(|&(_, cap)| cap >= n) {
            let (off, cap) = self.free.swap_remove(i);
            self.set_slot(slot, Slot { off, cap, nt: 0, nz: 0, valid: false });
            return Ok(off);
        }
        let need = self.field_used + n as u64;
        if need > self.max_field_elems {
            return Err(FilmError::Backend(format!(
                "resident GPU fields need {} MB, over the device's {} MB binding limit (release slots)",
                (need * self.esize) >> 20,
                (self.max_field_elems * self.esize) >> 20
            )));
        }
        if need > self.field_cap {
            // Grow geometrically and carry the stored fields over on the device.
            let cap = need.max(self.field_cap * 2).min(self.max_field_elems);
            let nb = Self::field_buffer(&self.device, cap, self.esize);
            let mut enc = self.device.create_command_encoder(&Default::default());
            enc.copy_buffer_to_buffer(&self.field, 0, &nb, 0, self.field_used * self.esize);
            self.queue.submit([enc.finish()]);
            self.field = nb;
            self.field_cap = cap;
        }
        let off = self.field_used as u32;
        self.field_used = need;
        self.set_slot(slot, Slot { off, cap: n, nt: 0, nz: 0, valid: false });
        Ok(off)
    }

    fn set_slot(&mut self, slot: usize, s: Slot) {
        if self.slots.len() <= slot {
            self.slots.resize(slot + 1, None);
        }
        self.slots[slot] = Some(s);
    }

    /// Copies `bytes` bytes of `src` from `off` back to the host.
    fn read_back(&self, src: &[(&wgpu::Buffer, u64, u64)]) -> Result<Vec<u8>, FilmError> {
        let total: u64 = src.iter().map(|s| s.2).sum();
        if total == 0 {
            return Ok(vec![]);
        }
        let staging =
            self.device.create_buffer(&wgpu::BufferDescriptor { label: Some("readback"), size: total, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let mut enc = self.device.create_command_encoder(&Default::default());
        let mut at = 0;
        for &(b, off, len) in src {
            enc.copy_buffer_to_buffer(b, off, &staging, at, len);
            at += len;
        }
        self.queue.submit([enc.finish()]);
        self.map_read(&staging, total)
    }

    fn map_read(&self, staging: &wgpu::Buffer, total: u64) -> Result<Vec<u8>, FilmError> {
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, 0..total, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| backend_err("GPU wait", e))?;
        rx.recv().map_err(|e| backend_err("GPU readback", e))?.map_err(|e| backend_err("GPU readback", e))?;
        let data = staging.get_mapped_range(0..total).to_vec();
        staging.unmap();
        Ok(data)
    }

    /// Solves one chunk (no slot twice): its Reynolds problems in one submission, its JFO
    /// problems in another.
    fn run_items(&mut self, batch: &[FilmProblem<'_>], items: Vec<(usize, Item)>, out: &mut [Option<Result<FilmResult, FilmError>>]) {
        let (mut film, mut jfo) = (vec![], vec![]);
        for (i, it) in items {
            match it {
                Item::Film(p) => film.push((i, *p)),
                Item::Jfo(p) => jfo.push((i, *p)),
            }
        }
        if !film.is_empty() {
            self.run_chunk(batch, film, out);
        }
        if !jfo.is_empty() {
            self.run_jfo_chunk(batch, jfo, out);
        }
    }

    /// Drops a slot's warm start (its region stays allocated).
    fn invalidate(&mut self, slot: usize) {
        if let Some(Some(s)) = self.slots.get_mut(slot) {
            s.valid = false;
        }
    }

    /// Solves one chunk (no slot twice); `items` are (batch index, prepared problem).
    fn run_chunk(&mut self, batch: &[FilmProblem<'_>], items: Vec<(usize, Prepared)>, out: &mut [Option<Result<FilmResult, FilmError>>]) {
        // Field regions and warm flags.
        let mut ready = Vec::with_capacity(items.len());
        for (i, mut p) in items {
            let slot = batch[i].slot;
            let n = (p.nt * p.nz) as u32;
            match self.region(slot, n) {
                Ok(off) => {
                    let s = self.slots[slot].expect("region sets the slot");
                    if s.valid && s.nt as usize == p.nt && s.nz as usize == p.nz {
                        p.params.flags |= FLAG_WARM;
                    }
                    p.params.field_off = off;
                    ready.push((i, p));
                }
                Err(e) => out[i] = Some(Err(e)),
            }
        }
        if ready.is_empty() {
            return;
        }
        let (mut jc, mut kc, mut on, mut gp) = (vec![], vec![], vec![], vec![]);
        let mut n_osum = 0u32;
        for (_, p) in ready.iter_mut() {
            p.params.j_off = jc.len() as u32;
            p.params.k_off = kc.len() as u32;
            p.params.on_off = on.len() as u32;
            p.params.osum_off = n_osum;
            n_osum += p.params.n_orif;
            jc.extend_from_slice(&p.jc);
            kc.extend_from_slice(&p.kc);
            on.extend_from_slice(&p.on);
            gp.push(p.params);
        }
        let n = gp.len() as u32;
        let res = match self.precision {
            Precision::F32 => self.dispatch::<f32>(n, &gp, &jc, &kc, &on, n_osum),
            Precision::MixedFf => self.dispatch::<Ff>(n, &gp, &jc, &kc, &on, n_osum),
            _ => self.dispatch::<f64>(n, &gp, &jc, &kc, &on, n_osum),
        };
        let (outs, osums) = match res {
            Ok(v) => v,
            Err(e) => {
                for (i, _) in &ready {
                    out[*i] = Some(Err(e.clone()));
                }
                return;
            }
        };
        for (g, (i, p)) in ready.iter().enumerate() {
            let o = &outs[g];
            let slot = batch[*i].slot;
            let so = p.params.osum_off as usize;
            let r = match o.status {
                STATUS_OK => finish(&p.fin, o, &osums[so..so + p.params.n_orif as usize], p.nt),
                STATUS_NO_CONVERGENCE => Err(FilmError::NoConvergence { iterations: o.iterations as usize, residual: o.residual, tolerance: p.tol }),
                _ => Err(FilmError::NonFinite(format!("GPU SOR residual {} after {} sweeps", o.residual, o.iterations))),
            };
            if let Some(s) = self.slots[slot].as_mut() {
                s.valid = r.is_ok();
                s.nt = p.nt as u32;
                s.nz = p.nz as u32;
            }
            out[*i] = Some(r);
        }
    }

    /// One submission in the kernel's scalar `R`; results come back widened to f64.
    #[allow(clippy::type_complexity)]
    fn dispatch<R: Real>(&self, n: u32, gp: &[GridParams], jc: &[JCoef<f64>], kc: &[KCoef<f64>], on: &[OrNode<f64>], n_osum: u32) -> Result<(Vec<GridOut<f64>>, Vec<[f64; 2]>), FilmError>
    where
        JCoef<R>: bytemuck::Pod,
        KCoef<R>: bytemuck::Pod,
        OrNode<R>: bytemuck::Pod,
        GridOut<R>: bytemuck::Pod,
    {
        let jc: Vec<JCoef<R>> = jc.iter().map(JCoef::cast).collect();
        let kc: Vec<KCoef<R>> = kc.iter().map(KCoef::cast).collect();
        let on: Vec<OrNode<R>> = on.iter().map(OrNode::cast).collect();
        let (jc, kc, on) = (&jc[..], &kc[..], &on[..]);
        let d = &self.device;
        let oom = d.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = d.push_error_scope(wgpu::ErrorFilter::Validation);
        // Storage bindings may not be empty: pad to one element.
        fn init<T: bytemuck::Pod + Default>(d: &wgpu::Device, label: &str, v: &[T], usage: wgpu::BufferUsages) -> wgpu::Buffer {
            let one = [T::default()];
            let data: &[T] = if v.is_empty() { &one } else { v };
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: bytemuck::cast_slice(data), usage })
        }
        let s = wgpu::BufferUsages::STORAGE;
        let ub = init(d, "batch", &[Batch::new(n)], wgpu::BufferUsages::UNIFORM);
        let gb = init(d, "grids", gp, s);
        let jb = init(d, "jcoef", jc, s);
        let kb = init(d, "kcoef", kc, s);
        let ob = init(d, "onodes", on, s);
        let out_bytes = n as u64 * std::mem::size_of::<GridOut<R>>() as u64;
        let os_bytes = n_osum as u64 * 2 * std::mem::size_of::<R>() as u64;
        let outb = d.create_buffer(&wgpu::BufferDescriptor { label: Some("outs"), size: out_bytes, usage: s | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
        let osb = d.create_buffer(&wgpu::BufferDescriptor { label: Some("osums"), size: os_bytes.max(16), usage: s | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
        let bufs = [&ub, &gb, &jb, &kb, &ob, &self.field, &outb, &osb];
        let entries: Vec<wgpu::BindGroupEntry> = bufs.iter().enumerate().map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() }).collect();
        let bg = d.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("film batch"), layout: &self.layout, entries: &entries });
        let staging = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("results"),
            size: out_bytes + os_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("film batch") });
        {
            // Two passes: the integrals read what the solve wrote.
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("sor"), timestamp_writes: None });
            self.sor.encode(&mut pass, &bg, n);
        }
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("integrals"), timestamp_writes: None });
            self.integrals.encode(&mut pass, &bg, n);
        }
        enc.copy_buffer_to_buffer(&outb, 0, &staging, 0, out_bytes);
        if os_bytes > 0 {
            enc.copy_buffer_to_buffer(&osb, 0, &staging, out_bytes, os_bytes);
        }
        self.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(val.pop()) {
            let _ = pollster::block_on(oom.pop());
            return Err(backend_err("GPU validation", e));
        }
        if let Some(e) = pollster::block_on(oom.pop()) {
            return Err(backend_err("GPU out of memory", e));
        }
        let data = self.map_read(&staging, out_bytes + os_bytes)?;
        let outs: Vec<GridOut<R>> = bytemuck::pod_collect_to_vec(&data[..out_bytes as usize]);
        let osums: Vec<R> = bytemuck::pod_collect_to_vec(&data[out_bytes as usize..]);
        Ok((outs.iter().map(GridOut::widen).collect(), osums.chunks_exact(2).map(|c| [c[0].to_f64(), c[1].to_f64()]).collect()))
    }
}

impl FilmBackend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu {}", self.precision)
    }

    fn solve_batch(&mut self, batch: &[FilmProblem<'_>]) -> Vec<Result<FilmResult, FilmError>> {
        let (params, precision) = (self.params, self.precision);
        // Host assembly in f64, in parallel; contact / bad input fail here, before upload.
        let steps = &self.jfo_slots.steps;
        let prepared: Vec<Result<Item, FilmError>> = batch
            .par_iter()
            .map(|pb| {
                if pb.options.cavitation == Cavitation::Jfo {
                    prepare_jfo(pb, &params, precision, steps.get(pb.slot)).map(|p| Item::Jfo(Box::new(p)))
                } else {
                    prepare(pb, &params, precision).map(|p| Item::Film(Box::new(p)))
                }
            })
            .collect();
        let mut out: Vec<Option<Result<FilmResult, FilmError>>> = vec![None; batch.len()];
        let mut chunk: Vec<(usize, Item)> = vec![];
        let mut in_chunk = std::collections::HashSet::new();
        for (i, p) in prepared.into_iter().enumerate() {
            let slot = batch[i].slot;
            // A slot may appear once per submission (its field region is shared), and a
            // slot's state changes in batch order.
            if chunk.len() >= MAX_CHUNK || in_chunk.contains(&slot) {
                self.run_items(batch, std::mem::take(&mut chunk), &mut out);
                in_chunk.clear();
            }
            let jfo = batch[i].options.cavitation == Cavitation::Jfo;
            match p {
                Err(e) => {
                    // As the CPU backends: a failed solve leaves no content to commit; a JFO
                    // problem that failed before its solve keeps the slot's p and θ (both,
                    // or neither), another model's drops the θ.
                    self.jfo_slots.masses.take(slot);
                    if !jfo {
                        self.jfo_slots.contents.take(slot);
                    } else if self.jfo_slots.contents.get(slot).is_none() {
                        self.invalidate(slot);
                    }
                    out[i] = Some(Err(e));
                }
                Ok(p) => {
                    if !jfo {
                        // Another model's solve leaves no θ behind (as on the CPU).
                        self.jfo_slots.contents.take(slot);
                        self.jfo_slots.masses.take(slot);
                    }
                    in_chunk.insert(slot);
                    chunk.push((i, p));
                }
            }
        }
        if !chunk.is_empty() {
            self.run_items(batch, chunk, &mut out);
        }
        out.into_iter().map(|r| r.unwrap_or_else(|| Err(FilmError::Backend("GPU result missing".into())))).collect()
    }

    fn pressure_field(&mut self, slot: usize) -> Option<Vec<f64>> {
        let s = (*self.slots.get(slot)?)?;
        if !s.valid {
            return None;
        }
        let n = (s.nt * s.nz) as u64;
        let e = self.esize;
        let data = self.read_back(&[(&self.field, s.off as u64 * e, n * e)]).ok()?;
        let v: Vec<f64> = match self.precision {
            Precision::F32 => bytemuck::pod_collect_to_vec::<u8, f32>(&data).into_iter().map(f64::from).collect(),
            Precision::MixedFf => bytemuck::pod_collect_to_vec::<u8, Ff>(&data).into_iter().map(Real::to_f64).collect(),
            _ => bytemuck::pod_collect_to_vec(&data),
        };
        Some(v.into_iter().map(|x| x.max(0.0)).collect())
    }

    jfo_slot_state!(jfo_slots);

    fn release(&mut self, slot: usize) {
        if let Some(s) = self.slots.get_mut(slot).and_then(Option::take) {
            self.free.push((s.off, s.cap));
        }
        self.jfo_slots.clear(slot);
    }

    /// Measured once per grid size, cavitation model and orifice count, on `problem`'s
    /// bearing (see [`GpuBackend::noise`]).
    fn force_noise_rel(&mut self, problem: &FilmProblem<'_>) -> f64 {
        self.noise(problem).force_rel
    }

    /// Measured with the force noise, in the same solves (see [`GpuBackend::noise`]).
    fn flow_noise_rel(&mut self, problem: &FilmProblem<'_>) -> f64 {
        self.noise(problem).flow_rel
    }
}
