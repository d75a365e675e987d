//! A pipeline owns one packing's state (figures, neighbour grid, voxels, candidates) and takes
//! one iteration, A to E, per `step()`; the engine keeps only the loop, the stop rule, timers and
//! records. Two pipelines make the same packing bit for bit:
//! - `device`: the state lives where the kernels run (GPU memory, or host memory for the CPU
//!   emulation) for the whole packing; stage C, grid insertion and the squash run there too, and
//!   per iteration the host reads back a few counters. Figures, times and voxels come down only
//!   when asked ([`Pipeline::download`]).
//! - `thesis`: the thesis's design: parallel stages A, B, D, E on the backend, host stage C and
//!   host squash, the arrays crossing the bus every iteration (for its timings and breakdown).

mod device;
mod thesis;

pub use device::DevicePipeline;
pub use thesis::{PackingState, ThesisPipeline};

use crate::error::{Error, Result};
use crate::grid::NeighbourGrid;
use crate::kernel::device::{Device, Stop};
use crate::kernel::{
    self, Arrays, Double, Figure, HostArrays, Params, Precision, PrecisionKind, Single,
    RSA_MAX_COVER_DEPTH,
};

/// `--pipeline` (src/cli.rs gives clap its names and help).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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

/// The voxel level: what changes from one iteration to the next (the voxels' sizes, how many of
/// them are fine, stage E's cover depth and first figure). The pipeline owns it; the shape and
/// world constants of [`Params`] are the configuration's and never change during a packing. The
/// kernels get both in one Params ([`VoxelLevel::applied`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VoxelLevel {
    /// the fine voxels' spatial side and angular side (world units)
    pub voxel_side: f64,
    pub voxel_angle: f64,
    /// voxels [0, fine_voxels) have the fine size, the rest twice it (kernels/rsa.h, Voxel)
    pub fine_voxels: u32,
    /// stage E's union test and sub-voxel depth ([`cover_depth`])
    pub cover_depth: u32,
    /// stage E tests unsplit voxels only against figures from this index on
    pub first_figure: u32,
}

impl VoxelLevel {
    /// The level `params` holds.
    pub fn of(params: &Params) -> Self {
        VoxelLevel {
            voxel_side: params.voxel_side,
            voxel_angle: params.voxel_angle,
            fine_voxels: params.fine_voxels,
            cover_depth: params.cover_depth,
            first_figure: params.first_figure,
        }
    }

    /// The constants of `constants` at this level: the Params a kernel launch gets.
    pub fn applied(&self, constants: &Params) -> Params {
        Params {
            voxel_side: self.voxel_side,
            voxel_angle: self.voxel_angle,
            fine_voxels: self.fine_voxels,
            cover_depth: self.cover_depth,
            first_figure: self.first_figure,
            ..*constants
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
    /// the split halves the angle too (`Params::split_angle`)
    pub splits_angle: bool,
}

impl Split {
    /// The split of `count` voxels (the first `level.fine_voxels` fine) of a shape and world
    /// `constants` under `cap`; None when not one more voxel fits.
    pub fn plan(constants: &Params, level: &VoxelLevel, count: u64, cap: u64) -> Option<Split> {
        let children = kernel::children(constants);
        let fine = level.fine_voxels as u64;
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
            splits_angle: constants.split_angle != 0,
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
    pub fn resize(&self, level: &mut VoxelLevel) {
        if self.new_level {
            level.voxel_side *= 0.5;
            if self.splits_angle {
                level.voxel_angle *= 0.5;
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

/// Seconds spent in each stage of one iteration (results.json "timers").
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    pub generation: f64,
    pub reject_vs_existing: f64,
    pub reject_vs_new: f64,
    pub split_voxels: f64,
    pub reject_voxels: f64,
    pub iteration: f64,
}

/// What the engine asks of one iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationPlan {
    pub iteration: u64,
    /// K: the candidates this iteration generates
    pub attempts: u32,
    /// dimensionless time before the iteration, and what each attempt adds to it
    pub time: f64,
    pub time_step: f64,
    /// T
    pub threshold: f64,
    pub voxel_cap: u64,
}

impl IterationPlan {
    /// The dimensionless time at which candidate `item` of this iteration's batch is placed:
    /// attempt `item + 1` of the batch (every pipeline, in double whatever the kernels'
    /// precision, so the kinetics keep full precision).
    pub fn placement_time(&self, item: u32) -> f64 {
        self.time + (item as f64 + 1.0) * self.time_step
    }
}

/// The measure of the live voxels, in fine-voxel units: a coarse voxel (one left from a split the
/// cap cut short) counts as the [`kernel::children`] fine ones it splits into, as stage A draws
/// it. The dimensionless time of an attempt is the shape's area over this measure times the
/// voxel volume.
pub fn voxel_measure(constants: &Params, level: &VoxelLevel, count: u64) -> f64 {
    let fine = (level.fine_voxels as u64).min(count);
    (fine + kernel::children(constants) * (count - fine)) as f64
        * level.voxel_side
        * level.voxel_side
        * (level.voxel_angle / constants.angle_range)
}

/// Buckets for the device stage C's candidate grid: a power of two at least twice the
/// candidates.
pub fn bucket_bits(candidates: usize) -> u32 {
    (2 * candidates.max(1))
        .next_power_of_two()
        .trailing_zeros()
        .max(1)
}

/// What a backend is asked to open: a pipeline of `kind` in `precision` for `params`, starting
/// from `start` (None: a fresh packing).
pub struct PipelineRequest {
    pub kind: PipelineKind,
    pub precision: PrecisionKind,
    /// the shape and world (the configuration's; a pipeline never changes them)
    pub constants: Params,
    /// the voxel level to start at (the initial one, or a saved packing's)
    pub level: VoxelLevel,
    pub start: Option<HostPacking>,
}

/// The pipeline `request` asks for, on `device`: the one place where the pipeline and the build
/// are chosen, for every backend.
pub fn on_device<'a, D: Device + 'a>(
    device: D,
    request: PipelineRequest,
) -> Result<Box<dyn Pipeline + 'a>> {
    let PipelineRequest {
        kind,
        precision,
        constants,
        level,
        start,
    } = request;
    let params = level.applied(&constants);
    Ok(match (kind, precision) {
        (PipelineKind::Device, PrecisionKind::F64) => {
            Box::new(DevicePipeline::<D, Double>::new(device, params, start)?)
        }
        (PipelineKind::Device, PrecisionKind::F32) => {
            Box::new(DevicePipeline::<D, Single>::new(device, params, start)?)
        }
        (PipelineKind::Thesis, PrecisionKind::F64) => {
            Box::new(ThesisPipeline::<D, Double>::new(device, params, start)?)
        }
        (PipelineKind::Thesis, PrecisionKind::F32) => {
            Box::new(ThesisPipeline::<D, Single>::new(device, params, start)?)
        }
    })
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
pub struct HostPacking {
    /// figures and voxels (world coordinates, and the single build's own arrays beside them)
    pub arrays: HostArrays,
    /// dimensionless time of each figure's placement
    pub times: Vec<f64>,
}

/// The arrays of a saved packing, in build P's types, and their placement times.
fn own_arrays<P: Precision>(start: HostPacking) -> Result<(Arrays<P>, Vec<f64>)> {
    let arrays = P::own_arrays(start.arrays).ok_or_else(|| {
        Error::Input(format!(
            "resume: the saved packing is not in {} precision",
            P::KIND.name()
        ))
    })?;
    Ok((arrays, start.times))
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
    /// the voxel level after the last iteration (sizes, `fine_voxels`, cover depth)
    fn level(&self) -> VoxelLevel;
    fn voxel_count(&self) -> u64;
    fn figure_count(&self) -> u64;
    /// From now on, the launches of every step check `stop`.
    fn watch(&mut self, stop: Stop);
    /// One iteration, A to E; `timers` gets the seconds of each stage. None when the stop
    /// [`Pipeline::watch`] gave came during the iteration: it is abandoned, and the pipeline is
    /// back at its state before it (figures, grid, voxels, level), which a resume starts from
    /// and then makes the iteration bit for bit as an uninterrupted run.
    fn step(&mut self, plan: &IterationPlan, timers: &mut StageTimes)
        -> Result<Option<StepReport>>;
    /// Figures, placement times and voxels, brought to the host.
    fn download(&mut self) -> Result<HostPacking>;
    /// The last iteration's candidates and their fates, brought to the host.
    fn candidate_fates(&mut self) -> Result<CandidateFates>;
}

/// An iteration's result as [`Pipeline::step`] gives it: when a stop came inside it
/// ([`Error::Stopped`]), `restore` puts the pipeline back at its state before it, and None.
fn unless_stopped<T>(result: Result<T>, restore: impl FnOnce() -> Result<()>) -> Result<Option<T>> {
    match result {
        Err(Error::Stopped) => restore().map(|()| None),
        other => other.map(Some),
    }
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

/// The split decision of every pipeline, after stage C placed `accepted` figures: the thesis's
/// trigger (the rejected fraction exceeds T), the cap rule ([`Split::plan`] on the `count`
/// voxels), and the cover depth of this iteration's stage E, written into `params`. A new
/// level finer than build P resolves ([`Precision::FINEST_VOXEL`]) is refused like one the
/// cap has no room for.
pub fn decide_split<P: Precision>(
    plan: &IterationPlan,
    constants: &Params,
    level: &mut VoxelLevel,
    count: u64,
    accepted: u64,
) -> (Option<Split>, SplitOutcome) {
    let rejected_fraction = (plan.attempts as u64 - accepted) as f64 / plan.attempts as f64;
    let resolvable = |split: &Split| {
        !split.new_level || 0.5 * level.voxel_side >= P::FINEST_VOXEL * constants.cell_size
    };
    let decision = match rejected_fraction > plan.threshold {
        false => (None, SplitOutcome::NotAsked),
        true => match Split::plan(constants, level, count, plan.voxel_cap).filter(resolvable) {
            Some(split) => (Some(split), SplitOutcome::Done),
            None => (None, SplitOutcome::Refused),
        },
    };
    level.cover_depth = cover_depth(level.cover_depth, decision.1, accepted);
    decision
}
