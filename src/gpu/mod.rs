//! GPU film backend (WGSL red-black SOR through wgpu) — being written; until it lands,
//! asking for it reports that clearly instead of silently falling back.

use crate::backend::{FilmBackend, FilmProblem, SolverParams};
use crate::film::FilmResult;
use crate::reynolds::FilmError;

pub struct GpuBackend;

impl GpuBackend {
    pub fn new(_params: SolverParams) -> Result<GpuBackend, FilmError> {
        Err(FilmError::Backend("the GPU backend is not available in this build".into()))
    }
}

impl FilmBackend for GpuBackend {
    fn name(&self) -> String {
        "gpu".into()
    }
    fn solve_batch(&mut self, batch: &[FilmProblem<'_>]) -> Vec<Result<FilmResult, FilmError>> {
        batch.iter().map(|_| Err(FilmError::Backend("no GPU".into()))).collect()
    }
    fn pressure_field(&mut self, _slot: usize) -> Option<Vec<f64>> {
        None
    }
    fn release(&mut self, _slot: usize) {}
}
