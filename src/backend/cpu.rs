//! The CPU emulation: the kernels' per-item stage functions (kernels/stages.h), compiled by the
//! host C compiler (build.rs), run over chunks of items on all cores. Chunks play the part of
//! CUDA blocks; the results do not depend on how the items are split.

use super::{Backend, Figure, PackingState, Params, Voxel};
use crate::error::Result;
use rayon::prelude::*;

/// Items per rayon task: large enough to amortise scheduling, small enough to balance load.
const CHUNK: usize = 256;

mod ffi {
    use super::{Figure, Params, Voxel};
    extern "C" {
        pub fn rsa_cpu_generate(
            p: *const Params,
            voxels: *const Voxel,
            voxel_count: u32,
            iteration: u64,
            first: u32,
            count: u32,
            candidates: *mut Figure,
        );
        pub fn rsa_cpu_reject_against_existing(
            p: *const Params,
            figures: *const Figure,
            cell_counts: *const u32,
            cell_entries: *const u32,
            count: u32,
            candidates: *mut Figure,
        );
        pub fn rsa_cpu_split_voxels(
            p: *const Params,
            voxels: *const Voxel,
            count: u32,
            split: *mut Voxel,
        );
        pub fn rsa_cpu_reject_voxels(
            p: *const Params,
            voxels: *const Voxel,
            figures: *const Figure,
            cell_counts: *const u32,
            cell_entries: *const u32,
            count: u32,
            rejected: *mut u8,
        );
        pub fn rsa_cpu_figures_overlap(p: *const Params, a: *const Figure, b: *const Figure)
            -> i32;
        pub fn rsa_cpu_voxel_blocked_by(
            p: *const Params,
            voxel: *const Voxel,
            figure: *const Figure,
        ) -> i32;
        pub fn rsa_cpu_sincos(angle: f64, sine: *mut f64, cosine: *mut f64);
        pub fn rsa_cpu_philox(counter: *const u32, key: *const u32, out: *mut u32);
    }
}

/// The kernels' overlap test (used by host stage C, so that B and C agree to the last bit).
pub fn figures_overlap(params: &Params, a: &Figure, b: &Figure) -> bool {
    // SAFETY: plain reads of three valid structs.
    unsafe { ffi::rsa_cpu_figures_overlap(params, a, b) != 0 }
}

/// The kernels' stage-E test of one voxel against one figure, without the grid (for tests).
pub fn voxel_blocked_by(params: &Params, voxel: &Voxel, figure: &Figure) -> bool {
    // SAFETY: plain reads of three valid structs; disk_count <= RSA_MAX_DISKS is checked at setup.
    unsafe { ffi::rsa_cpu_voxel_blocked_by(params, voxel, figure) != 0 }
}

/// The kernels' own sine and cosine (for tests).
pub fn sincos(angle: f64) -> (f64, f64) {
    let (mut s, mut c) = (0.0, 0.0);
    // SAFETY: writes two f64 through valid pointers.
    unsafe { ffi::rsa_cpu_sincos(angle, &mut s, &mut c) };
    (s, c)
}

/// The kernels' Philox4x32-10 of one block (for the known-answer test).
pub fn philox(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut out = [0; 4];
    // SAFETY: fixed-size arrays of the lengths the C function reads and writes.
    unsafe { ffi::rsa_cpu_philox(counter.as_ptr(), key.as_ptr(), out.as_mut_ptr()) };
    out
}

#[derive(Default)]
pub struct CpuBackend;

impl CpuBackend {
    pub fn new() -> Self {
        CpuBackend
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn device(&self) -> String {
        format!("CPU emulation, {} threads", rayon::current_num_threads())
    }

    fn generate(&mut self, state: &mut PackingState, iteration: u64, count: usize) -> Result<()> {
        state.candidates.resize(count, Figure::default());
        let (params, voxels) = (&state.params, &state.voxels);
        state
            .candidates
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(chunk, out)| {
                // SAFETY: `out` holds out.len() figures; the voxel slice is valid for its length.
                unsafe {
                    ffi::rsa_cpu_generate(
                        params,
                        voxels.as_ptr(),
                        voxels.len() as u32,
                        iteration,
                        (chunk * CHUNK) as u32,
                        out.len() as u32,
                        out.as_mut_ptr(),
                    )
                }
            });
        Ok(())
    }

    fn reject_against_existing(&mut self, state: &mut PackingState) -> Result<()> {
        let (params, figures, grid) = (&state.params, &state.figures, &state.grid);
        state.candidates.par_chunks_mut(CHUNK).for_each(|out| {
            // SAFETY: the grid's entries index into `figures` (the engine inserts only valid indices).
            unsafe {
                ffi::rsa_cpu_reject_against_existing(
                    params,
                    figures.as_ptr(),
                    grid.counts.as_ptr(),
                    grid.entries.as_ptr(),
                    out.len() as u32,
                    out.as_mut_ptr(),
                )
            }
        });
        Ok(())
    }

    fn figures_added(&mut self, _state: &PackingState, _first_new: usize) -> Result<()> {
        Ok(())
    }

    fn split_voxels(&mut self, state: &mut PackingState) -> Result<()> {
        let mut split = vec![Voxel::default(); state.voxels.len() * 8];
        let params = &state.params;
        split
            .par_chunks_mut(CHUNK * 8)
            .zip(state.voxels.par_chunks(CHUNK))
            .for_each(|(out, parents)| {
                // SAFETY: `out` holds 8 children for each of the parents.
                unsafe {
                    ffi::rsa_cpu_split_voxels(
                        params,
                        parents.as_ptr(),
                        parents.len() as u32,
                        out.as_mut_ptr(),
                    )
                }
            });
        state.voxels = split;
        Ok(())
    }

    fn reject_voxels(&mut self, state: &mut PackingState) -> Result<()> {
        state.voxel_rejected.resize(state.voxels.len(), 0);
        let (params, figures, grid) = (&state.params, &state.figures, &state.grid);
        state
            .voxel_rejected
            .par_chunks_mut(CHUNK)
            .zip(state.voxels.par_chunks(CHUNK))
            .for_each(|(marks, voxels)| {
                // SAFETY: one mark per voxel; grid entries index into `figures`.
                unsafe {
                    ffi::rsa_cpu_reject_voxels(
                        params,
                        voxels.as_ptr(),
                        figures.as_ptr(),
                        grid.counts.as_ptr(),
                        grid.entries.as_ptr(),
                        voxels.len() as u32,
                        marks.as_mut_ptr(),
                    )
                }
            });
        Ok(())
    }

    fn voxels_squashed(&mut self, _state: &PackingState) -> Result<()> {
        Ok(())
    }
}
