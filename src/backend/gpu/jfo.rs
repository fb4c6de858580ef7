//! `shaders/reynolds_jfo.wgsl` ↔ [`JfoKernel`]: the batched red-black projected p–θ SOR of
//! mass-conserving (JFO / Elrod–Adams) cavitation, f64 only.
//!
//! One workgroup (256 invocations) per grid with p and θ in workgroup memory (hence
//! [`MAX_NODES`]); the per-column coefficients ([`super::types::JfoJ`]), the per-node terms
//! ([`super::types::JfoNode`]: aO·Pᵢ, aP, the step's known content term) and the per-row
//! `KCoef` are read from storage buffers. Every coefficient is computed on the host from the
//! f64 [`crate::reynolds::Stencil`] with the operations of `Stencil::jfo_node`, and the
//! kernel combines them in the CPU's order, so a sweep is the CPU SOR's
//! (`crate::backend::sor::jfo_sor_solve`) up to the adapter's contraction of a·b + c. The
//! film integrals are not reduced on the device: the backend reads p and θ back and
//! integrates them on the host with `crate::film::integrate`, as the CPU backends do.

use super::*;

/// Kernel body (composed by [`source`]).
pub const BODY: &str = include_str!("../../../shaders/reynolds_jfo.wgsl");

/// Most nodes Nθ·Nz of one JFO grid: p and θ in f64 take 16 B a node of the 32 KB of
/// workgroup memory (the shader's `JFO_NODES`). 90×21 = 1890 fits.
pub const MAX_NODES: usize = 2040;

/// The precision the JFO kernel runs in.
pub const PRECISION: Precision = Precision::F64;

/// The WGSL the pipeline compiles: [`super::variant_header`] of f64, [`super::PRELUDE`],
/// then [`BODY`] (also parsed and validated by `tests/gpu.rs`).
pub fn source() -> String {
    format!("{}{}{BODY}", super::variant_header(PRECISION), super::PRELUDE)
}

/// The bindings the JFO kernel uses: the prelude's batch (0), grids (1), kcoef (3), field
/// (5) and outs (6), and its own per-column (7), per-node (8) and per-grid (9) records and
/// θ (10). Seven storage buffers and one uniform.
fn layout_entries() -> Vec<wgpu::BindGroupLayoutEntry> {
    vec![
        wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        },
        storage_entry(1, true),
        storage_entry(3, true),
        storage_entry(5, false),
        storage_entry(6, false),
        storage_entry(7, true),
        storage_entry(8, true),
        storage_entry(9, true),
        storage_entry(10, false),
    ]
}

/// Owns the JFO compute pipeline and its bind-group layout.
pub struct JfoKernel {
    /// The JFO batch's bind-group layout (bindings of [`layout_entries`]).
    pub layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
}

impl JfoKernel {
    /// Compiles [`source`] into a pipeline over its own bind-group layout.
    pub fn new(device: &wgpu::Device) -> JfoKernel {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("jfo batch"), entries: &layout_entries() });
        let pipeline = super::kernel_pipeline(device, &layout, "reynolds_jfo", &source(), "jfo");
        JfoKernel { layout, pipeline }
    }

    /// Records the solve of `n_grids` grids (one workgroup each) into `pass`.
    pub fn encode(&self, pass: &mut wgpu::ComputePass<'_>, bind_group: &wgpu::BindGroup, n_grids: u32) {
        let (x, y) = super::dispatch_dims(n_grids);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}

/// Host-side preparation of one JFO problem: the f64 stencil (time-stepped by the slot's
/// step, as on the CPU) and the kernel's records built from it.
pub(super) struct PreparedJfo {
    pub(super) nt: usize,
    pub(super) nz: usize,
    pub(super) s: Stencil,
    pub(super) jj: Vec<JfoJ<f64>>,
    pub(super) kc: Vec<KCoef<f64>>,
    pub(super) nodes: Vec<JfoNode<f64>>,
    pub(super) params: GridParams,
    pub(super) jg: JfoGrid<f64>,
    pub(super) tol: f64,
}

/// The JFO problem `pb` for the kernel of `shaders/reynolds_jfo.wgsl`: the stencil of
/// `Stencil::assemble` with the slot's content `step` applied and `jfo_check`ed — exactly
/// what `backend::sor` solves — and, per column, per node and per grid, the coefficients in
/// the operations of `Stencil::jfo_node` (see `jfo`). f64 only.
pub(super) fn prepare_jfo(pb: &FilmProblem<'_>, sp: &SolverParams, precision: Precision, step: Option<&ContentStep>) -> Result<PreparedJfo, FilmError> {
    if precision != jfo::PRECISION {
        return Err(FilmError::Backend(format!(
            "JFO cavitation runs on the GPU at precision f64 only (this backend runs {precision}): use precision = \"f64\" (or \"auto\" on an adapter with SHADER_F64), or the sor or lu solver"
        )));
    }
    let (nt, nz) = (pb.grid.n_theta(), pb.grid.n_z());
    if nt * nz > jfo::MAX_NODES || nt % 2 != 0 || nt < 4 || nz < 3 {
        return Err(FilmError::Backend(format!(
            "grid {nt}×{nz} does not fit the GPU JFO kernel (an even Nθ ≥ 4, Nz ≥ 3 and Nθ·Nz ≤ {}: p and θ in workgroup memory); use the sor or lu solver for it",
            jfo::MAX_NODES
        )));
    }
    let mut s = Stencil::assemble(pb.bearing, pb.grid, pb.options, &pb.state, pb.p_inj_pa)?;
    if let Some(step) = step {
        step.apply(&mut s);
    }
    s.jfo_check(&pb.grid.theta)?;
    let c = s.couette;
    let jj: Vec<JfoJ<f64>> = (0..nt)
        .map(|j| {
            // `Stencil::jfo_transport` per m of wz: d = wz (C H_out + stor), a_in = (wz |C|) H_in.
            let stor = s.sq[j] + s.st[j] * s.inv_dt * s.bdf[0];
            let (d, cin, hin, open) = if c >= 0.0 { (c * s.he[j] + stor, c, s.hw[j], s.west_open[j]) } else { (-c * s.hw[j] + stor, -c, s.he[j], s.east_open[j]) };
            JfoJ { aeo: s.ae[j] * s.east_open[j], awo: s.aw[j] * s.west_open[j], t: s.wth[j] * s.h3[j], d, cin, hin, up_open: if open != 0.0 { 1.0 } else { 0.0 }, sup: s.supply_src[j] }
        })
        .collect();
    let kc: Vec<KCoef<f64>> = (0..nz).map(|k| KCoef { wz: s.wz[k], an: s.an[k], as_: s.as_[k], _pad0: 0.0 }).collect();
    let mut nodes = vec![JfoNode::<f64>::default(); nt * nz];
    for k in 1..nz - 1 {
        for j in 0..nt {
            let (_, _, _, _, a_p, _) = s.coeffs(j, k);
            let (a_o, oid) = s.orifice_term(j, k);
            let p_o = oid.map_or(0.0, |i| s.p_orifice[i]);
            nodes[k * nt + j] = JfoNode { bo: a_o * p_o, a_p, old: s.jfo_old(j, k) };
        }
    }
    // The f64 kernel's tolerance (as the Reynolds f64 kernel's) on the CPU's JFO scale.
    let tol = sp.tolerance.clamp(GPU_F64_TOLERANCE_FLOOR, GPU_F64_TOLERANCE);
    let mut flags = 0;
    if s.b_scale == 0.0 {
        flags |= FLAG_ZERO;
    }
    if c < 0.0 {
        flags |= FLAG_REVERSE;
    }
    let omega = sp.omega.unwrap_or_else(|| crate::backend::sor::auto_omega(&s));
    let params = GridParams {
        nt: nt as u32,
        nz: nz as u32,
        flags,
        max_iter: sp.max_iterations.clamp(1, u32::MAX as usize) as u32,
        omega: omega as f32,
        tol_abs: (tol * s.b_scale) as f32,
        inv_bscale: if s.b_scale > 0.0 { (1.0 / s.b_scale) as f32 } else { 0.0 },
        floor_rel: GPU_F64_FLOOR_REL as f32,
        ..Default::default()
    };
    Ok(PreparedJfo { nt, nz, s, jj, kc, nodes, params, jg: JfoGrid { omega, _pad0: 0.0 }, tol })
}

impl GpuBackend {
    /// The JFO kernel, compiled on first use.
    pub(super) fn jfo_kernel(&mut self) -> Result<&jfo::JfoKernel, FilmError> {
        if self.jfo.is_none() {
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
            let k = jfo::JfoKernel::new(&self.device);
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(FilmError::Backend(format!("GPU adapter {}: the JFO film kernel does not compile: {e}", self.adapter)));
            }
            self.jfo = Some(k);
        }
        Ok(self.jfo.as_ref().expect("compiled above"))
    }

    /// Solves one chunk of JFO problems (no slot twice): warm-started from the slot's p (on
    /// the device) and θ (on the host) when both are there, else from p = 0, θ = 1 (as the
    /// CPU); p and θ come back and are integrated on the host (`film::integrate`, the CPU's
    /// own integrals: friction on θ, cavitated fraction, supply, storage and content).
    pub(super) fn run_jfo_chunk(&mut self, batch: &[FilmProblem<'_>], items: Vec<(usize, PreparedJfo)>, out: &mut [Option<Result<FilmResult, FilmError>>]) {
        let mut ready = Vec::with_capacity(items.len());
        let (mut jj, mut kc, mut nodes, mut theta, mut gp, mut jg) = (vec![], vec![], vec![], vec![], vec![], vec![]);
        for (i, mut p) in items {
            let slot = batch[i].slot;
            let n = p.nt * p.nz;
            let off = match self.region(slot, n as u32) {
                Ok(off) => off,
                Err(e) => {
                    out[i] = Some(Err(e));
                    continue;
                }
            };
            let s = self.slots[slot].expect("region sets the slot");
            let th = self.jfo_slots.contents.get(slot).filter(|t| t.len() == n && t.iter().all(|v| v.is_finite()));
            match th {
                Some(th) if s.valid && s.nt as usize == p.nt && s.nz as usize == p.nz => {
                    p.params.flags |= FLAG_WARM;
                    theta.extend_from_slice(th);
                }
                _ => theta.extend(std::iter::repeat_n(1.0, n)),
            }
            p.params.field_off = off;
            p.params.j_off = jj.len() as u32;
            p.params.k_off = kc.len() as u32;
            p.params.on_off = nodes.len() as u32;
            jj.extend_from_slice(&p.jj);
            kc.extend_from_slice(&p.kc);
            nodes.extend_from_slice(&p.nodes);
            gp.push(p.params);
            jg.push(p.jg);
            ready.push((i, p));
        }
        if ready.is_empty() {
            return;
        }
        let res = self.jfo_kernel().map(|_| ()).and_then(|_| self.dispatch_jfo(&gp, &jj, &kc, &nodes, &jg, &theta));
        let (outs, fields, thetas) = match res {
            Ok(v) => v,
            Err(e) => {
                for (i, _) in &ready {
                    let slot = batch[*i].slot;
                    self.invalidate(slot);
                    self.jfo_slots.contents.take(slot);
                    self.jfo_slots.masses.take(slot);
                    out[*i] = Some(Err(e.clone()));
                }
                return;
            }
        };
        // Integrate on the host, in parallel: the CPU's `film::integrate` on the CPU's stencil.
        type Done = (Result<FilmResult, FilmError>, Option<(Vec<f64>, FilmContent)>);
        let done: Vec<Done> = ready
            .par_iter()
            .zip(outs.par_iter().zip(fields.into_par_iter().zip(thetas.into_par_iter())))
            .map(|((i, p), (o, (pf, th)))| {
                let pb = &batch[*i];
                match o.status {
                    STATUS_OK => {
                        let mut r = crate::film::integrate(pb.bearing, pb.grid, &p.s, &pb.state, &pf, &pf, Some(&th));
                        r.iterations = o.iterations as usize;
                        r.residual = o.residual;
                        let m = p.s.jfo_content(&th);
                        (Ok(r), Some((th, m)))
                    }
                    STATUS_NO_CONVERGENCE => (Err(FilmError::NoConvergence { iterations: o.iterations as usize, residual: o.residual, tolerance: p.tol }), None),
                    _ => (Err(FilmError::NonFinite(format!("GPU JFO SOR residual {} after {} sweeps", o.residual, o.iterations))), None),
                }
            })
            .collect();
        for ((i, p), (r, keep)) in ready.iter().zip(done) {
            let slot = batch[*i].slot;
            if let Some(s) = self.slots[slot].as_mut() {
                s.valid = r.is_ok();
                s.nt = p.nt as u32;
                s.nz = p.nz as u32;
            }
            // A failed solve leaves no warm start and no content behind (as the CPU).
            self.jfo_slots.store(slot, keep);
            out[*i] = Some(r);
        }
    }

    /// One JFO submission (f64): the kernel, then p (from the resident field) and θ of every
    /// grid back to the host with the per-grid status.
    #[allow(clippy::type_complexity)]
    pub(super) fn dispatch_jfo(
        &self,
        gp: &[GridParams],
        jj: &[JfoJ<f64>],
        kc: &[KCoef<f64>],
        nodes: &[JfoNode<f64>],
        jg: &[JfoGrid<f64>],
        theta: &[f64],
    ) -> Result<(Vec<GridOut<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>), FilmError> {
        let kernel = self.jfo.as_ref().ok_or_else(|| FilmError::Backend("GPU JFO kernel missing".into()))?;
        let d = &self.device;
        let n = gp.len() as u32;
        let oom = d.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let init = |label: &str, bytes: &[u8], usage: wgpu::BufferUsages| d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: bytes, usage });
        let s = wgpu::BufferUsages::STORAGE;
        let ub = init("batch", bytemuck::bytes_of(&Batch { n_grids: n, ..Default::default() }), wgpu::BufferUsages::UNIFORM);
        let gb = init("grids", bytemuck::cast_slice(gp), s);
        let kb = init("kcoef", bytemuck::cast_slice(kc), s);
        let jb = init("jfoj", bytemuck::cast_slice(jj), s);
        let nb = init("jnode", bytemuck::cast_slice(nodes), s);
        let jgb = init("jgrid", bytemuck::cast_slice(jg), s);
        let tb = init("theta", bytemuck::cast_slice(theta), s | wgpu::BufferUsages::COPY_SRC);
        let out_bytes = n as u64 * std::mem::size_of::<GridOut<f64>>() as u64;
        let outb = d.create_buffer(&wgpu::BufferDescriptor { label: Some("outs"), size: out_bytes, usage: s | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
        let bufs: [(u32, &wgpu::Buffer); 9] = [(0, &ub), (1, &gb), (3, &kb), (5, &self.field), (6, &outb), (7, &jb), (8, &nb), (9, &jgb), (10, &tb)];
        let entries: Vec<wgpu::BindGroupEntry> = bufs.iter().map(|(i, b)| wgpu::BindGroupEntry { binding: *i, resource: b.as_entire_binding() }).collect();
        let bg = d.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("jfo batch"), layout: &kernel.layout, entries: &entries });
        let th_bytes = (theta.len() * 8) as u64;
        let p_bytes: u64 = gp.iter().map(|g| (g.nt * g.nz) as u64 * 8).sum();
        let total = out_bytes + th_bytes + p_bytes;
        let staging =
            d.create_buffer(&wgpu::BufferDescriptor { label: Some("jfo results"), size: total, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("jfo batch") });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("jfo"), timestamp_writes: None });
            kernel.encode(&mut pass, &bg, n);
        }
        enc.copy_buffer_to_buffer(&outb, 0, &staging, 0, out_bytes);
        enc.copy_buffer_to_buffer(&tb, 0, &staging, out_bytes, th_bytes);
        let mut at = out_bytes + th_bytes;
        for g in gp {
            let len = (g.nt * g.nz) as u64 * 8;
            enc.copy_buffer_to_buffer(&self.field, g.field_off as u64 * 8, &staging, at, len);
            at += len;
        }
        self.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(val.pop()) {
            let _ = pollster::block_on(oom.pop());
            return Err(backend_err("GPU validation", e));
        }
        if let Some(e) = pollster::block_on(oom.pop()) {
            return Err(backend_err("GPU out of memory", e));
        }
        let data = self.map_read(&staging, total)?;
        let outs: Vec<GridOut<f64>> = bytemuck::pod_collect_to_vec(&data[..out_bytes as usize]);
        let th_all: Vec<f64> = bytemuck::pod_collect_to_vec(&data[out_bytes as usize..(out_bytes + th_bytes) as usize]);
        let p_all: Vec<f64> = bytemuck::pod_collect_to_vec(&data[(out_bytes + th_bytes) as usize..]);
        let (mut fields, mut thetas) = (Vec::with_capacity(gp.len()), Vec::with_capacity(gp.len()));
        let mut at = 0;
        for g in gp {
            let len = (g.nt * g.nz) as usize;
            fields.push(p_all[at..at + len].to_vec());
            thetas.push(th_all[g.on_off as usize..g.on_off as usize + len].to_vec());
            at += len;
        }
        Ok((outs, fields, thetas))
    }
}
