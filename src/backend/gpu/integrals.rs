//! `shaders/film_integrals.wgsl` ↔ [`IntegralKernel`]: forces, pressure part of the
//! friction, side leakage, inflow at the film start, per-orifice sums and p_max of each
//! converged field (the device half of `crate::film::integrate`; the host adds the closed
//! forms in f64). One workgroup per grid reads the resident field once.

use super::kernel_pipeline;

/// WGSL the pipeline compiles: [`super::PRELUDE`] followed by `shaders/film_integrals.wgsl`
/// (also parsed and validated by `tests/gpu.rs`).
pub const SOURCE: &str = wgsl!("film_integrals.wgsl");

/// Owns the integral compute pipeline.
pub struct IntegralKernel {
    pipeline: wgpu::ComputePipeline,
}

impl IntegralKernel {
    /// Compiles [`SOURCE`] into a pipeline over the batch bind-group `layout`.
    pub fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> IntegralKernel {
        IntegralKernel { pipeline: kernel_pipeline(device, layout, "film_integrals", SOURCE, "integrals") }
    }

    /// Records the integrals of `n_grids` converged fields (one workgroup each) into `pass`.
    pub fn encode(&self, pass: &mut wgpu::ComputePass<'_>, bind_group: &wgpu::BindGroup, n_grids: u32) {
        let (x, y) = super::dispatch_dims(n_grids);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}
