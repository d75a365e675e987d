//! The thesis pipeline, written once for every [`Device`]: parallel stages A, B, D, E on the
//! device, host stage C and host E-squash, with the candidates, the grid, the voxels and the marks
//! crossing to the host and back every iteration, as in the thesis (kept for its timings and its
//! stage breakdown).

use std::time::Instant;

use rayon::prelude::*;

use super::device::{ensure, upload};
use super::{
    decide_split, grid_of, CandidateFates, HostPacking, IterationPlan, Pipeline, StageTimes,
    StepReport, VoxelLevel,
};
use crate::error::Result;
use crate::grid::NeighbourGrid;
use crate::kernel::device::{self as table, launch, Device, KernelParams, Stop};
use crate::kernel::{
    self, Arrays, Params, Precision, RSA_CANDIDATE_ACCEPTED, RSA_CANDIDATE_REJECTED_NEW,
    RSA_CANDIDATE_UNDECIDED,
};

/// Everything the thesis pipeline's host stages read and write, in the arrays of one build of
/// the kernels. `constants` and `level` are the host's (double, world units).
pub struct PackingState<P: Precision> {
    /// the shape and world
    pub constants: Params,
    /// the voxel level, which the pipeline owns
    pub level: VoxelLevel,
    /// placed figures in placement order
    pub figures: Vec<P::Figure>,
    pub grid: NeighbourGrid,
    /// live voxels (after the last squash, or after a split until E has run)
    pub voxels: Vec<P::Voxel>,
    /// this iteration's candidates
    pub candidates: Vec<P::Figure>,
    /// what became of each candidate (RSA_CANDIDATE_*): stage B, then host stage C
    pub candidate_status: Vec<u32>,
    /// stage E's marks, one per voxel
    pub voxel_rejected: Vec<u8>,
}

/// The device's copies of what the parallel stages use.
struct DeviceArrays<D: Device, P: Precision> {
    figures: D::Buffer<P::Figure>,
    cell_counts: D::Buffer<u32>,
    cell_entries: D::Buffer<u32>,
    voxels: D::Buffer<P::Voxel>,
    /// stage D's output, swapped with `voxels`
    split: D::Buffer<P::Voxel>,
    voxel_count: usize,
    candidates: D::Buffer<P::Figure>,
    status: D::Buffer<u32>,
    rejected: D::Buffer<u8>,
}

pub struct ThesisPipeline<D: Device, P: Precision> {
    device: D,
    on_device: DeviceArrays<D, P>,
    state: PackingState<P>,
    times: Vec<f64>,
    /// stage E's voxels as they come down, before the squash keeps the unmarked ones in
    /// `state.voxels`. Never swapped with `state.voxels`: this array grows to the largest
    /// split count and that one only to the most survivors (fewer fresh host pages a packing)
    marked_voxels: Vec<P::Voxel>,
}

impl<P: Precision> PackingState<P> {
    /// The kernels' parameters at the current level.
    fn kernel_params(&self) -> KernelParams<P> {
        KernelParams::of(&self.level.applied(&self.constants))
    }
}

impl<D: Device, P: Precision> ThesisPipeline<D, P> {
    pub fn new(mut device: D, params: Params, start: Option<HostPacking>) -> Result<Self> {
        let (Arrays { figures, voxels }, times) = match start {
            Some(start) => super::own_arrays::<P>(start)?,
            None => {
                let cells = params.cells_x as usize * params.cells_y as usize;
                let voxels = kernel::initial_voxels::<P>(&P::kernel_params(&params), cells);
                (
                    Arrays {
                        figures: Vec::new(),
                        voxels,
                    },
                    Vec::new(),
                )
            }
        };
        let state = PackingState {
            constants: params,
            level: VoxelLevel::of(&params),
            grid: grid_of::<P>(&params, &figures)?,
            figures,
            voxels,
            candidates: Vec::new(),
            candidate_status: Vec::new(),
            voxel_rejected: Vec::new(),
        };
        let on_device = DeviceArrays {
            figures: upload(&mut device, &state.figures, 1024)?,
            cell_counts: upload(&mut device, &state.grid.counts, 0)?,
            cell_entries: upload(&mut device, &state.grid.entries, 0)?,
            voxels: upload(&mut device, &state.voxels, 0)?,
            split: device.alloc(0)?,
            voxel_count: state.voxels.len(),
            candidates: device.alloc(0)?,
            status: device.alloc(0)?,
            rejected: device.alloc(0)?,
        };
        Ok(ThesisPipeline {
            device,
            on_device,
            state,
            times,
            marked_voxels: Vec::new(),
        })
    }

    /// Stage A: `count` candidates for `iteration` (they stay on the device for stage B).
    fn generate(&mut self, iteration: u64, count: usize) -> Result<()> {
        let (device, arrays) = (&mut self.device, &mut self.on_device);
        ensure(device, &mut arrays.candidates, count)?;
        let arguments = table::Generate::<D, P> {
            voxels: &arrays.voxels,
            voxel_count: arrays.voxel_count as u32,
            iteration,
            candidates: &mut arrays.candidates,
        };
        launch(
            device,
            &table::GENERATE,
            &self.state.kernel_params(),
            arguments,
            count,
        )?;
        device.synchronize()
    }

    /// Stage B; the candidates and their status then come to the host.
    fn reject_against_existing(&mut self, count: usize) -> Result<()> {
        let (device, arrays, state) = (&mut self.device, &mut self.on_device, &mut self.state);
        ensure(device, &mut arrays.status, count)?;
        let arguments = table::RejectAgainstExisting::<D, P> {
            figures: &arrays.figures,
            cell_counts: &arrays.cell_counts,
            cell_entries: &arrays.cell_entries,
            candidates: &arrays.candidates,
            status: &mut arrays.status,
        };
        let params = state.kernel_params();
        launch(
            device,
            &table::REJECT_AGAINST_EXISTING,
            &params,
            arguments,
            count,
        )?;
        device.download(&arrays.candidates, count, &mut state.candidates)?;
        device.download(&arrays.status, count, &mut state.candidate_status)
    }

    /// Host stage C appended `state.figures[first_new..]` and updated the grid: the device's
    /// copies follow.
    fn figures_added(&mut self, first_new: usize) -> Result<()> {
        let (device, arrays, state) = (&mut self.device, &mut self.on_device, &self.state);
        let total = state.figures.len();
        // grow by half again so that appending stays cheap; keep what is already there
        if D::capacity(&arrays.figures) < total {
            arrays.figures = upload(device, &state.figures, total / 2)?;
        } else if total > first_new {
            device.upload(&state.figures[first_new..], &mut arrays.figures, first_new)?;
        }
        device.upload(&state.grid.counts, &mut arrays.cell_counts, 0)?;
        device.upload(&state.grid.entries, &mut arrays.cell_entries, 0)?;
        device.synchronize()
    }

    /// Stage D: the voxels of `split` become [`super::Split::children`] each; `state.level`
    /// still has the sizes before the split.
    fn split_voxels(&mut self, split: super::Split) -> Result<()> {
        let (device, arrays) = (&mut self.device, &mut self.on_device);
        let count = arrays.voxel_count;
        let after = split.count_after(count as u64) as usize;
        ensure(device, &mut arrays.split, after)?;
        let arguments = table::SplitVoxels::<D, P> {
            voxels: &arrays.voxels,
            split_begin: split.begin,
            split_end: split.end,
            split: &mut arrays.split,
        };
        let params = self.state.kernel_params();
        launch(device, &table::SPLIT_VOXELS, &params, arguments, count)?;
        std::mem::swap(&mut arrays.voxels, &mut arrays.split);
        arrays.voxel_count = after;
        device.synchronize()
    }

    /// Stage E (mark); the voxels and their marks then come to the host for the squash.
    fn reject_voxels(&mut self) -> Result<()> {
        let (device, arrays, state) = (&mut self.device, &mut self.on_device, &mut self.state);
        let count = arrays.voxel_count;
        ensure(device, &mut arrays.rejected, count)?;
        let kernel = match state.level.cover_depth {
            0 => &table::REJECT_VOXELS,
            _ => &table::REJECT_VOXELS_COVERED,
        };
        let arguments = table::RejectVoxels::<D, P> {
            voxels: &arrays.voxels,
            figures: &arrays.figures,
            cell_counts: &arrays.cell_counts,
            cell_entries: &arrays.cell_entries,
            rejected: &mut arrays.rejected,
        };
        launch(device, kernel, &state.kernel_params(), arguments, count)?;
        device.download(&arrays.voxels, count, &mut self.marked_voxels)?;
        device.download(&arrays.rejected, count, &mut state.voxel_rejected)
    }

    /// Host E-squash removed the rejected voxels from `state.voxels`: the device's copy follows.
    fn voxels_squashed(&mut self) -> Result<()> {
        let (device, arrays, state) = (&mut self.device, &mut self.on_device, &self.state);
        let count = state.voxels.len();
        if count > 0 {
            ensure(device, &mut arrays.voxels, count)?;
            device.upload(&state.voxels, &mut arrays.voxels, 0)?;
        }
        arrays.voxel_count = count;
        device.synchronize()
    }

    /// One iteration, A to E (an abandoned one returns [`Error::Stopped`] from the launch the
    /// stop refused).
    fn iterate(&mut self, plan: &IterationPlan, timers: &mut StageTimes) -> Result<StepReport> {
        let clock = Instant::now();
        self.generate(plan.iteration, plan.attempts as usize)?;
        timers.generation = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.reject_against_existing(plan.attempts as usize)?;
        timers.reject_vs_existing = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let first_new = self.state.figures.len();
        reject_against_new(&mut self.state, plan, &mut self.times)?;
        self.figures_added(first_new)?;
        let accepted = (self.state.figures.len() - first_new) as u64;
        timers.reject_vs_new = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        // unsplit voxels were tested against every older figure already: E needs only the new
        let state = &mut self.state;
        state.level.first_figure = first_new as u32;
        let count = state.voxels.len() as u64;
        let mut fine_end = state.level.fine_voxels as u64;
        let level = &mut state.level;
        let (split, outcome) = decide_split::<P>(plan, &state.constants, level, count, accepted);
        if let Some(split) = split {
            self.split_voxels(split)?;
            let level = &mut self.state.level;
            split.resize(level);
            fine_end = split.fine_end();
            level.fine_voxels = fine_end as u32;
            level.first_figure = 0;
        }
        timers.split_voxels = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.reject_voxels()?;
        squash_voxels(&mut self.state, &self.marked_voxels, fine_end as usize);
        self.voxels_squashed()?;
        timers.reject_voxels = clock.elapsed().as_secs_f64();
        Ok(StepReport {
            accepted,
            split: outcome,
        })
    }

    /// Back to the state before an iteration abandoned inside, at `level` with `figures`
    /// figures: host stage C's figures, times and grid cells are undone, and the device's grid
    /// and voxels (stage D may have split them there) become the host's again. The host's
    /// voxels are untouched: stage E's voxels come down (into `marked_voxels`) only after its
    /// launch, and the squash alone writes `state.voxels`.
    fn abandon(&mut self, level: VoxelLevel, figures: usize) -> Result<()> {
        let state = &mut self.state;
        state.level = level;
        state.figures.truncate(figures);
        self.times.truncate(figures);
        state.grid = grid_of::<P>(&state.constants, &state.figures)?;
        self.figures_added(figures)?;
        self.voxels_squashed()
    }
}

impl<D: Device, P: Precision> Pipeline for ThesisPipeline<D, P> {
    fn level(&self) -> VoxelLevel {
        self.state.level
    }

    fn voxel_count(&self) -> u64 {
        self.state.voxels.len() as u64
    }

    fn figure_count(&self) -> u64 {
        self.state.figures.len() as u64
    }

    fn watch(&mut self, stop: Stop) {
        self.device.watch(stop);
    }

    fn step(
        &mut self,
        plan: &IterationPlan,
        timers: &mut StageTimes,
    ) -> Result<Option<StepReport>> {
        let (level, figures) = (self.state.level, self.state.figures.len());
        let result = self.iterate(plan, timers);
        super::unless_stopped(result, || self.abandon(level, figures))
    }

    fn download(&mut self) -> Result<HostPacking> {
        let state = &self.state;
        Ok(HostPacking {
            arrays: P::host_arrays(
                &state.constants,
                state.figures.clone(),
                state.voxels.clone(),
            ),
            times: self.times.clone(),
        })
    }

    fn candidate_fates(&mut self) -> Result<CandidateFates> {
        let state = &self.state;
        Ok(CandidateFates::of::<P>(
            &state.constants,
            &state.candidates,
            state.candidate_status.clone(),
        ))
    }
}

/// Host stage C: the survivors of B, in index order, are accepted unless they overlap a figure
/// accepted earlier in this batch. This is exactly sequential RSA of the K attempts. Only new
/// figures need checking: B already cleared every survivor against the older ones.
fn reject_against_new<P: Precision>(
    state: &mut PackingState<P>,
    plan: &IterationPlan,
    times: &mut Vec<f64>,
) -> Result<()> {
    let first_new = state.figures.len() as u32;
    let params = state.kernel_params().0;
    for (item, candidate) in state.candidates.iter().enumerate() {
        if state.candidate_status[item] != RSA_CANDIDATE_UNDECIDED {
            continue;
        }
        let blocked = kernel::overlaps_placed::<P>(
            &params,
            &state.figures,
            &state.grid,
            candidate,
            first_new,
        );
        state.candidate_status[item] = if blocked {
            RSA_CANDIDATE_REJECTED_NEW
        } else {
            let index = state.figures.len() as u32;
            let cell = kernel::figure_cell::<P>(&params, candidate);
            state.grid.insert(cell, index)?;
            state.figures.push(*candidate);
            times.push(plan.placement_time(item as u32));
            RSA_CANDIDATE_ACCEPTED
        };
    }
    Ok(())
}

/// The voxels whose mark is 0, in order.
fn kept<'a, V: Copy>(voxels: &'a [V], marks: &'a [u8]) -> impl Iterator<Item = V> + 'a {
    let pairs = voxels.iter().zip(marks).filter(|(_, &m)| m == 0);
    pairs.map(|(voxel, _)| *voxel)
}

/// Host E-squash: drop the marked voxels of `marked_voxels` (stage E's marks are in
/// `state.voxel_rejected`), keeping the survivors in order in `state.voxels`; those of the
/// first `fine_end` that survive are the fine ones. Above PART voxels on all cores: each part
/// of the array writes its survivors after those of the parts before it. (Below it, waking the
/// cores costs more than the work: the thesis pipeline's small packings measured slower with
/// every squash in parallel.)
fn squash_voxels<P: Precision>(
    state: &mut PackingState<P>,
    marked_voxels: &[P::Voxel],
    fine_end: usize,
) {
    const PART: usize = 1 << 16;
    let marks = &state.voxel_rejected;
    let survivors = |marks: &[u8]| marks.iter().filter(|&&m| m == 0).count();
    let fine_marks = &marks[..fine_end.min(marks.len())];
    let survivors_out = &mut state.voxels;
    survivors_out.clear();
    let fine = if marks.len() <= PART {
        survivors_out.extend(kept(marked_voxels, marks));
        survivors(fine_marks)
    } else {
        let counts: Vec<usize> = marks.par_chunks(PART).map(survivors).collect();
        let total = counts.iter().sum();
        survivors_out.par_extend(rayon::iter::repeat_n(P::Voxel::default(), total));
        let mut parts = Vec::with_capacity(counts.len());
        let mut rest = &mut survivors_out[..];
        for &count in &counts {
            let (part, tail) = rest.split_at_mut(count);
            parts.push(part);
            rest = tail;
        }
        marked_voxels
            .par_chunks(PART)
            .zip(marks.par_chunks(PART))
            .zip(parts)
            .for_each(|((voxels, marks), part)| {
                for (slot, voxel) in part.iter_mut().zip(kept(voxels, marks)) {
                    *slot = voxel;
                }
            });
        fine_marks.par_chunks(PART).map(survivors).sum()
    };
    state.level.fine_voxels = fine as u32;
}
