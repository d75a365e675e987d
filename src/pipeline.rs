//! A pipeline owns one packing's state (figures, neighbour grid, voxels, candidates) and takes
//! one iteration, A to E, per `step()`; the engine keeps only the loop, the stop rule, timers and
//! records. Two pipelines make the same packing bit for bit:
//! - `device`: the state lives where the kernels run (GPU memory, or host memory for the CPU
//!   emulation) for the whole packing; stage C, grid insertion and the squash run there too, and
//!   per iteration the host reads back a few counters. Figures, times and voxels come down only
//!   when asked ([`Pipeline::download`]).
//! - `thesis`: the thesis's design: parallel stages A, B, D, E on the backend, host stage C and
//!   host squash, the arrays crossing the bus every iteration (for its timings and breakdown).

use std::time::Instant;

use rayon::prelude::*;

use crate::backend::{
    Figure, PackingState, Params, ThesisStages, RSA_CANDIDATE_ACCEPTED, RSA_CANDIDATE_REJECTED_NEW,
    RSA_CANDIDATE_UNDECIDED, RSA_MAX_COVER_DEPTH,
};
use crate::engine::StageTimes;
use crate::error::{Error, Result};
use crate::grid::NeighbourGrid;
use crate::kernel::{self, Arrays, HostArrays, Precision};

#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum PipelineKind {
    /// state resident on the device; stage C, grid insertion and squash there too
    Device,
    /// the thesis's: host stage C and host squash, arrays round-trip every iteration
    Thesis,
}

impl PipelineKind {
    pub fn name(self) -> &'static str {
        match self {
            PipelineKind::Device => "device",
            PipelineKind::Thesis => "thesis",
        }
    }
}

/// A split of the voxels [begin, end) into eight each (stage D), as the voxel cap allows.
///
/// The rule, shared by both pipelines: voxels come in at most two sizes, the fine ones first
/// (`Params::fine_voxels`). A split turns coarse voxels into fine ones while any are left, else
/// fine ones into a new, finer level; and it splits only as many as keep the count within the
/// cap (each split adds seven voxels). So a cap bounds memory, never progress: the run goes on
/// with two sizes, each sampled in proportion to its volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Split {
    pub begin: u32,
    pub end: u32,
    /// the split starts a finer level: the fine size halves, the unsplit voxels become coarse
    pub new_level: bool,
    /// voxels each splits into: 8, or 4 when the angle is never split (kernel::children)
    pub children: u32,
}

impl Split {
    /// The split of `count` voxels (the first `params.fine_voxels` fine) under `cap`; None when
    /// not one more voxel fits.
    pub fn plan(params: &Params, count: u64, cap: u64) -> Option<Split> {
        let children = kernel::children(params);
        let fine = params.fine_voxels as u64;
        let room = cap.saturating_sub(count) / (children - 1);
        let coarse = count - fine.min(count);
        let (begin, candidates, new_level) = match coarse {
            0 => (0, count, true),
            _ => (fine, coarse, false),
        };
        let split = candidates.min(room);
        (split > 0).then_some(Split {
            begin: begin as u32,
            end: (begin + split) as u32,
            new_level,
            children: children as u32,
        })
    }

    /// After the split (before stage E removes any), voxels [0, fine_end) have the fine size.
    pub fn fine_end(&self) -> u64 {
        self.begin as u64 + self.children as u64 * (self.end - self.begin) as u64
    }

    /// Voxels after the split of `count`.
    pub fn count_after(&self, count: u64) -> u64 {
        count + (self.children as u64 - 1) * (self.end - self.begin) as u64
    }

    /// The sizes after the split.
    pub fn resize(&self, params: &mut Params) {
        if self.new_level {
            params.voxel_side *= 0.5;
            if params.split_angle != 0 {
                params.voxel_angle *= 0.5;
            }
        }
    }
}

/// Stage E's cover depth (rsa_voxel_covered) after this iteration's split decision. A split
/// after an iteration that placed nothing at all (voxels left only in slivers that several
/// figures cover together, which splitting alone resolves only after the count has doubled per
/// split for as many splits as the sliver is thin) turns on the union test (1); each split the
/// voxel cap refuses looks one level of sub-voxels deeper, up to RSA_MAX_COVER_DEPTH. It is
/// back to 0 once a split follows an iteration that placed something. So a run under any cap
/// keeps making progress and slivers go without a flood of voxels, while a productive packing
/// pays for the single-figure test only.
pub fn cover_depth(previous: u32, split: SplitOutcome, accepted: u64) -> u32 {
    match split {
        SplitOutcome::Done if accepted > 0 => 0,
        SplitOutcome::Done => previous.max(1),
        SplitOutcome::Refused => (previous + 1).min(RSA_MAX_COVER_DEPTH),
        SplitOutcome::NotAsked => previous,
    }
}

/// What the engine asks of one iteration.
#[derive(Clone, Copy, Debug)]
pub struct IterationPlan {
    pub iteration: u64,
    /// K
    pub added: u32,
    /// dimensionless time before the iteration, and what each attempt adds to it
    pub time: f64,
    pub time_step: f64,
    /// T
    pub threshold: f64,
    pub voxel_cap: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitOutcome {
    NotAsked,
    Done,
    /// asked for, but the voxel cap left no room
    Refused,
}

/// What one iteration did (the counters the host reads back).
#[derive(Clone, Copy, Debug)]
pub struct StepReport {
    pub accepted: u64,
    pub split: SplitOutcome,
}

/// A packing's arrays on the host: what a pipeline starts from and what it downloads.
#[derive(Clone, Debug, Default)]
pub struct Resident {
    /// figures and voxels (world coordinates, and the single build's own arrays beside them)
    pub arrays: HostArrays,
    /// dimensionless time of each figure's placement
    pub times: Vec<f64>,
}

/// A pipeline's arrays and placement times at its start, in its build's types: those of
/// `start`, or (None) a fresh packing's: no figure, one voxel per cell.
pub fn start_arrays<P: Precision>(
    params: &Params,
    start: Option<Resident>,
) -> Result<(Arrays<P>, Vec<f64>)> {
    match start {
        None => {
            let cells = params.cells_x as usize * params.cells_y as usize;
            let voxels = kernel::initial_voxels::<P>(&P::kernel_params(params), cells);
            let figures = Vec::new();
            Ok((Arrays { figures, voxels }, Vec::new()))
        }
        Some(start) => {
            let arrays = P::own_arrays(start.arrays).ok_or_else(|| {
                Error::Input(format!(
                    "resume: the saved packing is not in {} precision",
                    P::KIND.name()
                ))
            })?;
            Ok((arrays, start.times))
        }
    }
}

/// The last iteration's candidates (world coordinates) and what became of them
/// (RSA_CANDIDATE_*), for pictures.
#[derive(Clone, Debug, Default)]
pub struct CandidateFates {
    pub candidates: Vec<Figure>,
    pub status: Vec<u32>,
}

impl CandidateFates {
    pub fn of<P: Precision>(params: &Params, candidates: &[P::Figure], status: Vec<u32>) -> Self {
        CandidateFates {
            candidates: candidates
                .iter()
                .map(|c| P::figure_in_world(params, c))
                .collect(),
            status,
        }
    }
}

pub trait Pipeline {
    /// sizes and counts after the last iteration (voxel sizes, `fine_voxels`)
    fn params(&self) -> &Params;
    fn voxel_count(&self) -> u64;
    fn figure_count(&self) -> u64;
    /// One iteration, A to E; `timers` gets the seconds of each stage.
    fn step(&mut self, plan: &IterationPlan, timers: &mut StageTimes) -> Result<StepReport>;
    /// Figures, placement times and voxels, brought to the host.
    fn download(&mut self) -> Result<Resident>;
    /// The last iteration's candidates and their fates, brought to the host.
    fn candidate_fates(&mut self) -> Result<CandidateFates>;
}

/// The neighbour grid of `figures`, built by inserting them in index order, as the stages do.
pub fn grid_of<P: Precision>(params: &Params, figures: &[P::Figure]) -> Result<NeighbourGrid> {
    let kernel_params = P::kernel_params(params);
    let mut grid = NeighbourGrid::new(params.cells_x, params.cells_y, params.cell_capacity);
    for (index, f) in figures.iter().enumerate() {
        grid.insert(kernel::figure_cell::<P>(&kernel_params, f), index as u32)?;
    }
    Ok(grid)
}

/// The thesis pipeline over a backend's parallel stages, in one precision.
pub struct ThesisPipeline<'a, P: Precision> {
    stages: Box<dyn ThesisStages<P> + 'a>,
    state: PackingState<P>,
    times: Vec<f64>,
    /// the squash's output, swapped with `state.voxels` (both keep their memory)
    squashed: Vec<P::Voxel>,
}

impl<'a, P: Precision> ThesisPipeline<'a, P> {
    pub fn new(
        mut stages: Box<dyn ThesisStages<P> + 'a>,
        params: Params,
        start: Option<Resident>,
    ) -> Result<Self> {
        let (Arrays { figures, voxels }, times) = start_arrays::<P>(&params, start)?;
        let state = PackingState {
            params,
            grid: grid_of::<P>(&params, &figures)?,
            figures,
            voxels,
            candidates: Vec::new(),
            candidate_status: Vec::new(),
            voxel_rejected: Vec::new(),
        };
        stages.figures_added(&state, 0)?;
        stages.voxels_squashed(&state)?;
        Ok(ThesisPipeline {
            stages,
            state,
            times,
            squashed: Vec::new(),
        })
    }
}

impl<P: Precision> Pipeline for ThesisPipeline<'_, P> {
    fn params(&self) -> &Params {
        &self.state.params
    }

    fn voxel_count(&self) -> u64 {
        self.state.voxels.len() as u64
    }

    fn figure_count(&self) -> u64 {
        self.state.figures.len() as u64
    }

    fn step(&mut self, plan: &IterationPlan, timers: &mut StageTimes) -> Result<StepReport> {
        let (backend, state) = (&mut *self.stages, &mut self.state);
        let clock = Instant::now();
        backend.generate(state, plan.iteration, plan.added as usize)?;
        timers.generation = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        backend.reject_against_existing(state)?;
        timers.reject_vs_existing = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let first_new = state.figures.len();
        reject_against_new(state, plan.time, plan.time_step, &mut self.times)?;
        backend.figures_added(state, first_new)?;
        let accepted = (state.figures.len() - first_new) as u64;
        timers.reject_vs_new = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        // unsplit voxels were tested against every older figure already: E needs only the new
        state.params.first_figure = first_new as u32;
        let count = state.voxels.len() as u64;
        let mut fine_end = state.params.fine_voxels as u64;
        let (split, outcome) = decide_split::<P>(plan, &mut state.params, count, accepted);
        if let Some(split) = split {
            backend.split_voxels(state, split)?;
            split.resize(&mut state.params);
            fine_end = split.fine_end();
            state.params.fine_voxels = fine_end as u32;
            state.params.first_figure = 0;
        }
        timers.split_voxels = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        backend.reject_voxels(state)?;
        squash_voxels(state, &mut self.squashed, fine_end as usize);
        backend.voxels_squashed(state)?;
        timers.reject_voxels = clock.elapsed().as_secs_f64();
        Ok(StepReport {
            accepted,
            split: outcome,
        })
    }

    fn download(&mut self) -> Result<Resident> {
        let state = &self.state;
        Ok(Resident {
            arrays: P::host_arrays(&state.params, state.figures.clone(), state.voxels.clone()),
            times: self.times.clone(),
        })
    }

    fn candidate_fates(&mut self) -> Result<CandidateFates> {
        let state = &self.state;
        Ok(CandidateFates::of::<P>(
            &state.params,
            &state.candidates,
            state.candidate_status.clone(),
        ))
    }
}

/// The split decision of every pipeline, after stage C placed `accepted` figures: the thesis's
/// trigger (the rejected fraction exceeds T), the cap rule ([`Split::plan`] on the `count`
/// voxels), and the cover depth of this iteration's stage E, written into `params`. A new
/// level finer than build P resolves ([`Precision::FINEST_VOXEL`]) is refused like one the
/// cap has no room for.
pub fn decide_split<P: Precision>(
    plan: &IterationPlan,
    params: &mut Params,
    count: u64,
    accepted: u64,
) -> (Option<Split>, SplitOutcome) {
    let rejected_fraction = (plan.added as u64 - accepted) as f64 / plan.added as f64;
    let resolvable = |split: &Split| {
        !split.new_level || 0.5 * params.voxel_side >= P::FINEST_VOXEL * params.cell_size
    };
    let decision = match rejected_fraction > plan.threshold {
        false => (None, SplitOutcome::NotAsked),
        true => match Split::plan(params, count, plan.voxel_cap).filter(resolvable) {
            Some(split) => (Some(split), SplitOutcome::Done),
            None => (None, SplitOutcome::Refused),
        },
    };
    params.cover_depth = cover_depth(params.cover_depth, decision.1, accepted);
    decision
}

/// Host stage C: the survivors of B, in index order, are accepted unless they overlap a figure
/// accepted earlier in this batch. This is exactly sequential RSA of the K attempts. Only new
/// figures need checking: B already cleared every survivor against the older ones.
fn reject_against_new<P: Precision>(
    state: &mut PackingState<P>,
    time: f64,
    time_step: f64,
    times: &mut Vec<f64>,
) -> Result<()> {
    let first_new = state.figures.len() as u32;
    let params = P::kernel_params(&state.params);
    for (attempt, candidate) in state.candidates.iter().enumerate() {
        if state.candidate_status[attempt] != RSA_CANDIDATE_UNDECIDED {
            continue;
        }
        let blocked = kernel::overlaps_placed::<P>(
            &params,
            &state.figures,
            &state.grid,
            candidate,
            first_new,
        );
        state.candidate_status[attempt] = if blocked {
            RSA_CANDIDATE_REJECTED_NEW
        } else {
            let index = state.figures.len() as u32;
            let cell = kernel::figure_cell::<P>(&params, candidate);
            state.grid.insert(cell, index)?;
            state.figures.push(*candidate);
            times.push(time + (attempt + 1) as f64 * time_step);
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

/// Host E-squash: drop the marked voxels, keeping the survivors in order; those of the first
/// `fine_end` that survive are the fine ones. The survivors go into `spare`, and the two arrays
/// swap. Above PART voxels on all cores: each part of the array writes its survivors after
/// those of the parts before it. (Below it, waking the cores costs more than the work: the
/// thesis pipeline's small packings measured slower with every squash in parallel.)
fn squash_voxels<P: Precision>(
    state: &mut PackingState<P>,
    spare: &mut Vec<P::Voxel>,
    fine_end: usize,
) {
    const PART: usize = 1 << 16;
    let marks = &state.voxel_rejected;
    let survivors = |marks: &[u8]| marks.iter().filter(|&&m| m == 0).count();
    let fine_marks = &marks[..fine_end.min(marks.len())];
    spare.clear();
    let fine = if marks.len() <= PART {
        spare.extend(kept(&state.voxels, marks));
        survivors(fine_marks)
    } else {
        let counts: Vec<usize> = marks.par_chunks(PART).map(survivors).collect();
        let total = counts.iter().sum();
        spare.par_extend(rayon::iter::repeat_n(P::Voxel::default(), total));
        let mut parts = Vec::with_capacity(counts.len());
        let mut rest = &mut spare[..];
        for &count in &counts {
            let (part, tail) = rest.split_at_mut(count);
            parts.push(part);
            rest = tail;
        }
        state
            .voxels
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
    std::mem::swap(&mut state.voxels, spare);
    state.params.fine_voxels = fine as u32;
}
