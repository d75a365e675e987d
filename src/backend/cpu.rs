//! The CPU emulation: the kernels' per-item stage functions (kernels/stages.h), compiled by the
//! host C compiler (build.rs), run over ranges of items on all cores. Ranges play the part of
//! CUDA blocks; the results do not depend on how the items are split. Both pipelines run here:
//! the thesis one through the [`Backend`] stages, the device one as [`CpuDevicePipeline`], the
//! same kernels in the same order as on the GPU, with host memory as the device's.

use std::time::Instant;

use super::{Backend, PackingState, Params, ThesisStages, RSA_ERROR_CELL_FULL};
use crate::engine::StageTimes;
use crate::error::Result;
use crate::grid::NeighbourGrid;
pub use crate::kernel::{figures_overlap, philox, sincos, voxel_blocked_by};
use crate::kernel::{Arrays, Double, Precision, PrecisionKind, Single};
use crate::pipeline::{
    decide_split, grid_of, start_arrays, CandidateFates, IterationPlan, Pipeline, PipelineKind,
    Resident, Split, StepReport, ThesisPipeline,
};
use rayon::prelude::*;

/// Items per rayon task: large enough to amortise scheduling, small enough to balance load.
const CHUNK: usize = 256;

/// A pointer the range functions share across threads, as a CUDA grid shares device memory:
/// every item writes only its own elements, or goes through the kernels' atomics.
#[derive(Clone, Copy)]
struct Shared<T>(*mut T);
// SAFETY: see above; the pointee outlives every parallel loop that uses it.
unsafe impl<T> Send for Shared<T> {}
unsafe impl<T> Sync for Shared<T> {}

impl<T> Shared<T> {
    fn of(slice: &mut [T]) -> Self {
        Shared(slice.as_mut_ptr())
    }
    /// (a method, so that closures capture the whole Send wrapper, not the raw field)
    fn get(self) -> *mut T {
        self.0
    }
}

/// `range(first, count)` over [0, n) in CHUNK-sized ranges on all cores: the CPU's launch.
fn launch(n: usize, range: impl Fn(u32, u32) + Sync + Send) {
    (0..n.div_ceil(CHUNK)).into_par_iter().for_each(|chunk| {
        let first = chunk * CHUNK;
        range(first as u32, CHUNK.min(n - first) as u32)
    });
}

/// Exclusive prefix sum in place; returns the total. (Integer sums: the result does not depend
/// on how the work is split, so it equals the GPU's scan.)
pub fn exclusive_scan(data: &mut [u32]) -> u32 {
    const PART: usize = 1 << 16;
    let totals: Vec<u32> = data
        .par_chunks(PART)
        .map(|part| part.iter().fold(0u32, |sum, v| sum.wrapping_add(*v)))
        .collect();
    let mut offsets = Vec::with_capacity(totals.len());
    let mut total = 0u32;
    for t in totals {
        offsets.push(total);
        total = total.wrapping_add(t);
    }
    data.par_chunks_mut(PART)
        .zip(offsets)
        .for_each(|(part, mut running)| {
            for v in part {
                let value = *v;
                *v = running;
                running = running.wrapping_add(value);
            }
        });
    total
}

#[derive(Default)]
pub struct CpuBackend;

impl CpuBackend {
    pub fn new() -> Self {
        CpuBackend
    }
}

/// Stage A over all candidates (both pipelines).
fn generate<P: Precision>(
    params: &P::Params,
    voxels: &[P::Voxel],
    iteration: u64,
    candidates: &mut [P::Figure],
) {
    let out = Shared::of(candidates);
    launch(candidates.len(), |first, count| {
        // SAFETY: item i writes candidates[i] only; the voxel slice is valid for its length.
        unsafe {
            (P::HOST.generate)(
                params,
                voxels.as_ptr(),
                voxels.len() as u32,
                iteration,
                first,
                count,
                out.get(),
            )
        }
    });
}

/// Stage B over all candidates (both pipelines).
fn reject_against_existing<P: Precision>(
    params: &P::Params,
    figures: &[P::Figure],
    grid: &NeighbourGrid,
    candidates: &[P::Figure],
    status: &mut [u32],
) {
    let out = Shared::of(status);
    launch(candidates.len(), |first, count| {
        // SAFETY: item i writes status[i] only; grid entries index into `figures`.
        unsafe {
            (P::HOST.reject_against_existing)(
                params,
                figures.as_ptr(),
                grid.counts.as_ptr(),
                grid.entries.as_ptr(),
                candidates.as_ptr(),
                first,
                count,
                out.get(),
            )
        }
    });
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn device(&self) -> String {
        format!("CPU emulation, {} threads", rayon::current_num_threads())
    }

    fn free_memory(&self) -> Option<u64> {
        crate::memory::available_host_memory()
    }

    /// The CPU's FP64 runs at its FP32 rate per element of work that matters here.
    fn auto_precision(&self) -> PrecisionKind {
        PrecisionKind::F64
    }

    fn pipeline(
        &mut self,
        kind: PipelineKind,
        precision: PrecisionKind,
        params: Params,
        start: Option<Resident>,
    ) -> Result<Box<dyn Pipeline + '_>> {
        Ok(match (kind, precision) {
            (PipelineKind::Device, PrecisionKind::F64) => {
                Box::new(CpuDevicePipeline::<Double>::new(params, start)?)
            }
            (PipelineKind::Device, PrecisionKind::F32) => {
                Box::new(CpuDevicePipeline::<Single>::new(params, start)?)
            }
            (PipelineKind::Thesis, PrecisionKind::F64) => Box::new(ThesisPipeline::<Double>::new(
                Box::new(CpuThesisStages),
                params,
                start,
            )?),
            (PipelineKind::Thesis, PrecisionKind::F32) => Box::new(ThesisPipeline::<Single>::new(
                Box::new(CpuThesisStages),
                params,
                start,
            )?),
        })
    }
}

/// The thesis pipeline's parallel stages on all cores; the host arrays are the device's.
pub struct CpuThesisStages;

impl<P: Precision> ThesisStages<P> for CpuThesisStages {
    fn generate(
        &mut self,
        state: &mut PackingState<P>,
        iteration: u64,
        count: usize,
    ) -> Result<()> {
        state.candidates.resize(count, P::Figure::default());
        generate::<P>(
            &P::kernel_params(&state.params),
            &state.voxels,
            iteration,
            &mut state.candidates,
        );
        Ok(())
    }

    fn reject_against_existing(&mut self, state: &mut PackingState<P>) -> Result<()> {
        state.candidate_status.resize(state.candidates.len(), 0);
        reject_against_existing::<P>(
            &P::kernel_params(&state.params),
            &state.figures,
            &state.grid,
            &state.candidates,
            &mut state.candidate_status,
        );
        Ok(())
    }

    fn figures_added(&mut self, _state: &PackingState<P>, _first_new: usize) -> Result<()> {
        Ok(())
    }

    fn split_voxels(&mut self, state: &mut PackingState<P>, split: Split) -> Result<()> {
        let count = state.voxels.len();
        let mut out = vec![P::Voxel::default(); split.count_after(count as u64) as usize];
        let params = P::kernel_params(&state.params);
        let (params, voxels, target) = (&params, &state.voxels, Shared::of(&mut out));
        launch(count, |first, n| {
            // SAFETY: each voxel writes its own output positions (rsa_split_voxel), all in range.
            unsafe {
                (P::HOST.split_voxels)(
                    params,
                    voxels.as_ptr(),
                    split.begin,
                    split.end,
                    first,
                    n,
                    target.get(),
                )
            }
        });
        state.voxels = out;
        Ok(())
    }

    fn reject_voxels(&mut self, state: &mut PackingState<P>) -> Result<()> {
        state.voxel_rejected.resize(state.voxels.len(), 0);
        let params = P::kernel_params(&state.params);
        let (params, figures, grid, voxels) = (&params, &state.figures, &state.grid, &state.voxels);
        let marks = Shared::of(&mut state.voxel_rejected);
        launch(voxels.len(), |first, count| {
            // SAFETY: one mark per voxel; grid entries index into `figures`.
            unsafe {
                (P::HOST.reject_voxels)(
                    params,
                    voxels.as_ptr(),
                    figures.as_ptr(),
                    grid.counts.as_ptr(),
                    grid.entries.as_ptr(),
                    first,
                    count,
                    marks.get(),
                )
            }
        });
        Ok(())
    }

    fn voxels_squashed(&mut self, _state: &PackingState<P>) -> Result<()> {
        Ok(())
    }
}

/// Buckets for stage C's candidate grid: a power of two at least twice the candidates.
pub fn bucket_bits(candidates: usize) -> u32 {
    (2 * candidates.max(1))
        .next_power_of_two()
        .trailing_zeros()
        .max(1)
}

/// The device pipeline with host memory as the device's: the kernels of stages.cu, range by
/// range, in the order the CUDA pipeline launches them.
pub struct CpuDevicePipeline<P: Precision> {
    /// the host's parameters (double, world units); `kernel_params` is this build's of them
    params: Params,
    kernel_params: P::Params,
    figures: Vec<P::Figure>,
    times: Vec<f64>,
    /// each new figure's attempt number in its batch (stage C's output; times are made of them)
    attempts: Vec<u32>,
    grid: NeighbourGrid,
    voxels: Vec<P::Voxel>,
    /// the next voxel array (swapped in after the squash)
    spare: Vec<P::Voxel>,
    keep: Vec<u8>,
    kept: Vec<u32>,
    candidates: Vec<P::Figure>,
    status: Vec<u32>,
    bucket_start: Vec<u32>,
    bucket_fill: Vec<u32>,
    bucket_entries: Vec<u32>,
    rank: Vec<u32>,
}

impl<P: Precision> CpuDevicePipeline<P> {
    pub fn new(params: Params, start: Option<Resident>) -> Result<Self> {
        let (Arrays { figures, voxels }, times) = start_arrays::<P>(&params, start)?;
        Ok(CpuDevicePipeline {
            grid: grid_of::<P>(&params, &figures)?,
            params,
            kernel_params: P::kernel_params(&params),
            figures,
            times,
            attempts: Vec::new(),
            voxels,
            spare: Vec::new(),
            keep: Vec::new(),
            kept: Vec::new(),
            candidates: Vec::new(),
            status: Vec::new(),
            bucket_start: Vec::new(),
            bucket_fill: Vec::new(),
            bucket_entries: Vec::new(),
            rank: Vec::new(),
        })
    }

    /// Stage C: the candidate grid, the rounds, then the accepted join the figures and the
    /// neighbour grid. Returns how many were accepted.
    fn reject_against_new(&mut self, plan: &IterationPlan) -> Result<u64> {
        let k = self.candidates.len();
        let bits = bucket_bits(k);
        let buckets = 1usize << bits;
        let p = &self.kernel_params;
        let (candidates, status) = (&self.candidates, Shared::of(&mut self.status));
        // count per bucket, scan to starts (the extra last entry ends the last bucket)
        self.bucket_start.clear();
        self.bucket_start.resize(buckets + 1, 0);
        let counts = Shared::of(&mut self.bucket_start);
        launch(k, |first, count| {
            // SAFETY: atomic increments of bucket counters inside the array.
            unsafe {
                (P::HOST.count_buckets)(
                    p,
                    candidates.as_ptr(),
                    status.get(),
                    bits,
                    first,
                    count,
                    counts.get(),
                )
            }
        });
        let survivors = exclusive_scan(&mut self.bucket_start) as usize;
        self.bucket_fill.clear();
        self.bucket_fill.resize(buckets, 0);
        self.bucket_entries.resize(survivors.max(1), 0);
        let (start, fill, entries) = (
            &self.bucket_start,
            Shared::of(&mut self.bucket_fill),
            Shared::of(&mut self.bucket_entries),
        );
        launch(k, |first, count| {
            // SAFETY: each survivor takes a distinct slot of its bucket's range (atomic cursor).
            unsafe {
                (P::HOST.fill_buckets)(
                    p,
                    candidates.as_ptr(),
                    status.get(),
                    bits,
                    start.as_ptr(),
                    first,
                    count,
                    fill.get(),
                    entries.get(),
                )
            }
        });
        let entries = &self.bucket_entries;
        loop {
            let undecided: u32 = (0..k.div_ceil(CHUNK))
                .into_par_iter()
                .map(|chunk| {
                    let first = chunk * CHUNK;
                    // SAFETY: statuses are read and written with relaxed atomics.
                    unsafe {
                        (P::HOST.resolve_candidates)(
                            p,
                            candidates.as_ptr(),
                            status.get(),
                            start.as_ptr(),
                            entries.as_ptr(),
                            bits,
                            first as u32,
                            CHUNK.min(k - first) as u32,
                        )
                    }
                })
                .sum();
            if undecided == 0 {
                break;
            }
        }
        // rank the accepted (the trailing 0 makes rank[k] the total)
        self.rank.clear();
        self.rank.extend(
            self.status
                .iter()
                .map(|&s| (s == super::RSA_CANDIDATE_ACCEPTED) as u32),
        );
        self.rank.push(0);
        let accepted = exclusive_scan(&mut self.rank) as usize;
        let figure_count = self.figures.len();
        self.figures
            .resize(figure_count + accepted, P::Figure::default());
        self.attempts.resize(figure_count + accepted, 0);
        let mut error = 0u32;
        let (rank, status) = (&self.rank, &self.status);
        let (figures, attempts) = (
            Shared::of(&mut self.figures),
            Shared::of(&mut self.attempts),
        );
        let (cell_counts, cell_entries) = (&self.grid.counts, Shared::of(&mut self.grid.entries));
        let error_flag = Shared(&mut error as *mut u32);
        launch(k, |first, count| {
            // SAFETY: each accepted candidate writes its own figure, time and grid slot.
            unsafe {
                (P::HOST.place_candidates)(
                    p,
                    candidates.as_ptr(),
                    status.as_ptr(),
                    rank.as_ptr(),
                    start.as_ptr(),
                    entries.as_ptr(),
                    bits,
                    figure_count as u32,
                    first,
                    count,
                    figures.get(),
                    attempts.get(),
                    cell_counts.as_ptr(),
                    cell_entries.get(),
                    error_flag.get(),
                )
            }
        });
        if error & RSA_ERROR_CELL_FULL != 0 {
            return Err(NeighbourGrid::full(self.params.cell_capacity));
        }
        // the placement times, in double whatever the kernels' precision (the thesis
        // pipeline's host stage C computes them the same way)
        self.times.extend(
            self.attempts[figure_count..]
                .iter()
                .map(|&attempt| plan.time + attempt as f64 * plan.time_step),
        );
        let cell_counts = Shared::of(&mut self.grid.counts);
        launch(k, |first, count| {
            // SAFETY: atomic increments of the cell counters.
            unsafe {
                (P::HOST.count_placed)(
                    p,
                    candidates.as_ptr(),
                    status.as_ptr(),
                    first,
                    count,
                    cell_counts.get(),
                )
            }
        });
        Ok(accepted as u64)
    }

    /// Stages D and E fused, then the order-preserving compaction.
    fn split_and_reject_voxels(&mut self, split: Option<Split>) {
        let count = self.voxels.len();
        let (begin, end) = split.map_or((0, 0), |s| (s.begin, s.end));
        self.keep.resize(count, 0);
        self.kept.resize(count + 1, 0);
        self.kept[count] = 0;
        let (p, voxels, figures, grid) =
            (&self.kernel_params, &self.voxels, &self.figures, &self.grid);
        let (keep, kept) = (Shared::of(&mut self.keep), Shared::of(&mut self.kept));
        launch(count, |first, n| {
            // SAFETY: one keep mask and one count per voxel; grid entries index into `figures`.
            unsafe {
                (P::HOST.split_and_reject_voxels)(
                    p,
                    voxels.as_ptr(),
                    begin,
                    end,
                    figures.as_ptr(),
                    grid.counts.as_ptr(),
                    grid.entries.as_ptr(),
                    first,
                    n,
                    keep.get(),
                    kept.get(),
                )
            }
        });
        let total = exclusive_scan(&mut self.kept) as usize;
        let fine_end = match split {
            Some(split) => split.end as usize,
            None => (self.params.fine_voxels as usize).min(count),
        };
        let fine = self.kept[fine_end];
        self.spare.resize(total, P::Voxel::default());
        let (keep, offsets, out) = (&self.keep, &self.kept, Shared::of(&mut self.spare));
        launch(count, |first, n| {
            // SAFETY: each voxel writes its survivors at its own scanned offsets.
            unsafe {
                (P::HOST.write_kept_voxels)(
                    p,
                    voxels.as_ptr(),
                    begin,
                    end,
                    keep.as_ptr(),
                    offsets.as_ptr(),
                    first,
                    n,
                    out.get(),
                )
            }
        });
        std::mem::swap(&mut self.voxels, &mut self.spare);
        if let Some(split) = split {
            split.resize(&mut self.params);
        }
        self.params.fine_voxels = fine;
        self.kernel_params = P::kernel_params(&self.params);
    }
}

impl<P: Precision> Pipeline for CpuDevicePipeline<P> {
    fn params(&self) -> &Params {
        &self.params
    }

    fn voxel_count(&self) -> u64 {
        self.voxels.len() as u64
    }

    fn figure_count(&self) -> u64 {
        self.figures.len() as u64
    }

    fn step(&mut self, plan: &IterationPlan, timers: &mut StageTimes) -> Result<StepReport> {
        let clock = Instant::now();
        self.candidates
            .resize(plan.added as usize, P::Figure::default());
        generate::<P>(
            &self.kernel_params,
            &self.voxels,
            plan.iteration,
            &mut self.candidates,
        );
        timers.generation = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.status.resize(plan.added as usize, 0);
        reject_against_existing::<P>(
            &self.kernel_params,
            &self.figures,
            &self.grid,
            &self.candidates,
            &mut self.status,
        );
        timers.reject_vs_existing = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let first_new = self.figures.len();
        let accepted = self.reject_against_new(plan)?;
        timers.reject_vs_new = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.params.first_figure = first_new as u32;
        let count = self.voxels.len() as u64;
        let (split, outcome) = decide_split::<P>(plan, &mut self.params, count, accepted);
        self.kernel_params = P::kernel_params(&self.params);
        self.split_and_reject_voxels(split);
        timers.reject_voxels = clock.elapsed().as_secs_f64();
        Ok(StepReport {
            accepted,
            split: outcome,
        })
    }

    fn download(&mut self) -> Result<Resident> {
        Ok(Resident {
            arrays: P::host_arrays(&self.params, self.figures.clone(), self.voxels.clone()),
            times: self.times.clone(),
        })
    }

    fn candidate_fates(&mut self) -> Result<CandidateFates> {
        Ok(CandidateFates::of::<P>(
            &self.params,
            &self.candidates,
            self.status.clone(),
        ))
    }
}
