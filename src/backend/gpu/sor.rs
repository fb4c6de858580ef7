//! `shaders/reynolds_sor.wgsl` ↔ [`SorKernel`]: the batched red-black SOR solve.
//!
//! One workgroup (256 invocations) per grid; the grid's field, its separable coefficients
//! (per j: aE·eo, aW·wo, aE+aW, wθH³, src; per k: wz, an, as) and its orifice nodes live
//! in workgroup memory for the whole solve, so a sweep costs no global-memory traffic and
//! the batch is one dispatch. See the shader header for the discrete equation (thesis
//! Eq. 4.1 in the flux form of Eq. 4.4, `crate::reynolds`).

use super::kernel_pipeline;

/// WGSL the pipeline compiles: [`super::PRELUDE`] followed by `shaders/reynolds_sor.wgsl`
/// (also parsed and validated by `tests/gpu.rs`).
pub const SOURCE: &str = wgsl!("reynolds_sor.wgsl");
/// Workgroup-memory capacity compiled into the shader (must match its constants): most
/// nodes Nθ·Nz of one grid.
pub const MAX_NODES: usize = 4096;
/// Most circumferential nodes Nθ of one grid.
pub const MAX_NT: usize = 256;
/// Most axial nodes Nz of one grid.
pub const MAX_NZ: usize = 128;
/// Most orifice nodes of one grid (their index is packed as a byte per node).
pub const MAX_ORIFICE_NODES: usize = 255;
/// Sweeps between convergence tests (`CHECK` in the shader).
pub const CHECK_EVERY: usize = 8;

/// Owns the SOR compute pipeline.
pub struct SorKernel {
    pipeline: wgpu::ComputePipeline,
}

impl SorKernel {
    /// Compiles [`SOURCE`] into a pipeline over the batch bind-group `layout`.
    pub fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> SorKernel {
        SorKernel { pipeline: kernel_pipeline(device, layout, "reynolds_sor", SOURCE, "sor") }
    }

    /// Records the solve of `n_grids` grids (one workgroup each) into `pass`.
    pub fn encode(&self, pass: &mut wgpu::ComputePass<'_>, bind_group: &wgpu::BindGroup, n_grids: u32) {
        let (x, y) = super::dispatch_dims(n_grids);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}
