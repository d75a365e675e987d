//! The device pipeline, written once for every [`Device`]: the packing's arrays live where the
//! kernels run (GPU memory, or host memory for the CPU emulation) for the whole packing; stage C,
//! the grid insertion, the split decision and the squash run there too, and per iteration the
//! host reads back a few counters (kernels/rsa.h, RSA_COUNTER_*) once, at its end. What CI runs on the CPU is, line for
//! line, what the GPU runs.

use super::{
    bucket_bits, decide_split, grid_of, CandidateFates, HostPacking, IterationPlan, Pipeline,
    Split, SplitOutcome, StageTimes, StepReport, VoxelLevel,
};
use crate::error::{Error, Result};
use crate::grid::NeighbourGrid;
use crate::kernel::device::{self as table, launch, Device, Element, KernelParams, Stop};
use crate::kernel::{
    Arrays, Params, Precision, RSA_COUNTERS, RSA_COUNTER_ACCEPTED, RSA_COUNTER_COVER_DEPTH,
    RSA_COUNTER_ERROR, RSA_COUNTER_KEPT, RSA_COUNTER_KEPT_FINE, RSA_COUNTER_ROUNDS_MORE,
    RSA_COUNTER_SPLIT_BEGIN, RSA_COUNTER_SPLIT_END, RSA_COUNTER_UNDECIDED, RSA_ERROR_CELL_FULL,
};

const UNDECIDED: usize = RSA_COUNTER_UNDECIDED as usize;
const ROUNDS_MORE: usize = RSA_COUNTER_ROUNDS_MORE as usize;
/// Stage C's rounds launched ahead in a packing's first iteration (later ones launch one more
/// than the iteration before needed). That iteration, a candidate in every cell at once, needed
/// 3 or 4 in every world and shape tried (25^2 to 1000^2 cells, dimer, disk, fibrinogen), and
/// starting at 1 cost two host waits more per packing; a round more than needed costs two
/// launches that do nothing.
const FIRST_ROUNDS: usize = 4;
const ERROR: usize = RSA_COUNTER_ERROR as usize;
const ACCEPTED: usize = RSA_COUNTER_ACCEPTED as usize;
const KEPT: usize = RSA_COUNTER_KEPT as usize;
const KEPT_FINE: usize = RSA_COUNTER_KEPT_FINE as usize;
const SPLIT_BEGIN: usize = RSA_COUNTER_SPLIT_BEGIN as usize;
const SPLIT_END: usize = RSA_COUNTER_SPLIT_END as usize;
const COVER_DEPTH: usize = RSA_COUNTER_COVER_DEPTH as usize;
const COUNTERS: usize = RSA_COUNTERS as usize;

/// Makes `slot` hold at least `len` elements, without keeping its contents (the old buffer goes
/// first: the device may not hold both).
pub(super) fn ensure<D: Device, T: Element>(
    device: &mut D,
    slot: &mut D::Buffer<T>,
    len: usize,
) -> Result<()> {
    if D::capacity(slot) < len {
        *slot = device.alloc(0)?;
        *slot = device.alloc(len)?;
    }
    Ok(())
}

/// Makes `slot` hold at least `len` elements, keeping the first `used`; grows by half again so
/// that appending stays cheap.
pub(super) fn grow<D: Device, T: Element>(
    device: &mut D,
    slot: &mut D::Buffer<T>,
    len: usize,
    used: usize,
) -> Result<()> {
    if D::capacity(slot) < len {
        let mut grown = device.alloc(len + len / 2)?;
        if used > 0 {
            device.copy(slot, 0, &mut grown, 0, used)?;
        }
        *slot = grown;
    }
    Ok(())
}

/// A buffer holding `data`, with room for `spare` more elements.
pub(super) fn upload<D: Device, T: Element>(
    device: &mut D,
    data: &[T],
    spare: usize,
) -> Result<D::Buffer<T>> {
    let mut buffer = device.alloc(data.len() + spare)?;
    if !data.is_empty() {
        device.upload(data, &mut buffer, 0)?;
    }
    Ok(buffer)
}

pub(super) fn download<D: Device, T: Element>(
    device: &mut D,
    buffer: &D::Buffer<T>,
    len: usize,
) -> Result<Vec<T>> {
    let mut out = Vec::new();
    device.download(buffer, len, &mut out)?;
    Ok(out)
}

/// What an abandoned iteration restores ([`DevicePipeline::abandon`]).
struct Before {
    level: VoxelLevel,
    figure_count: usize,
    batches: usize,
    rounds: usize,
}

/// The split rule of [`decide_split`] for every accepted count of one iteration, for the device
/// to apply (rsa_decide_split) without the host waiting for stage C: the split is asked for
/// below `split_below` accepted (the rejected fraction falls as more are accepted, so those
/// counts are a prefix), and is then `candidate` (empty when the cap refuses it); the cover
/// depth in each case. Made by evaluating the rule itself, so device and host cannot differ.
struct SplitTable {
    split_below: u32,
    split: Option<Split>,
    candidate: (u32, u32),
    cover_asked_placed: u32,
    cover_asked_empty: u32,
    cover_not_asked: u32,
}

impl SplitTable {
    fn of<P: Precision>(
        plan: &IterationPlan,
        constants: &Params,
        level: &VoxelLevel,
        voxels: u64,
    ) -> SplitTable {
        let attempts = plan.attempts as u64;
        let decide = |accepted: u64| {
            let mut after = *level;
            let (split, outcome) = decide_split::<P>(plan, constants, &mut after, voxels, accepted);
            (split, outcome, after.cover_depth)
        };
        // the first accepted count for which no split is asked (attempts + 1: none)
        let (mut low, mut high) = (0u64, attempts + 1);
        while low < high {
            let middle = low + (high - low) / 2;
            match decide(middle).1 {
                SplitOutcome::NotAsked => high = middle,
                _ => low = middle + 1,
            }
        }
        let (split, _, cover_asked_empty) = decide(0);
        SplitTable {
            split_below: low as u32,
            split,
            candidate: split.map_or((0, 0), |s| (s.begin, s.end)),
            cover_asked_placed: decide(1.min(attempts)).2,
            cover_asked_empty,
            cover_not_asked: decide(low.min(attempts)).2,
        }
    }
}

pub struct DevicePipeline<D: Device, P: Precision> {
    device: D,
    /// the shape and world (the host's, double, world units) ...
    constants: Params,
    /// ... and the voxel level, which this pipeline owns; `kernel_params` is build P's of both
    level: VoxelLevel,
    kernel_params: KernelParams<P>,
    figure_count: usize,
    voxel_count: usize,
    figures: D::Buffer<P::Figure>,
    /// each figure's index in its batch; the host makes the placement times of them
    attempts: D::Buffer<u32>,
    /// the placement times of the figures brought down so far ...
    times: Vec<f64>,
    /// ... and, for those placed since, each iteration's figure count after it and its plan
    batches: Vec<(usize, IterationPlan)>,
    cell_counts: D::Buffer<u32>,
    cell_entries: D::Buffer<u32>,
    voxels: D::Buffer<P::Voxel>,
    /// the next voxel array (swapped in after the squash)
    spare: D::Buffer<P::Voxel>,
    keep: D::Buffer<u8>,
    kept: D::Buffer<u32>,
    candidates: D::Buffer<P::Figure>,
    status: D::Buffer<u32>,
    bucket_start: D::Buffer<u32>,
    bucket_fill: D::Buffer<u32>,
    bucket_entries: D::Buffer<u32>,
    rank: D::Buffer<u32>,
    counters: D::Buffer<u32>,
    candidate_count: usize,
    /// the rounds of stage C launched ahead of the iteration's one read: one more than the last
    /// iteration needed, since a round after the last is a no-op and costs less than a wait for
    /// the host
    rounds: usize,
}

impl<D: Device, P: Precision> DevicePipeline<D, P> {
    /// A pipeline on `device` from `start` (None: a fresh packing, whose voxels the device
    /// makes itself, one per cell).
    pub fn new(mut device: D, params: Params, start: Option<HostPacking>) -> Result<Self> {
        let kernel_params = KernelParams::<P>::of(&params);
        let (figures, voxels, times) = match start {
            Some(start) => {
                let (Arrays { figures, voxels }, times) = super::own_arrays::<P>(start)?;
                (figures, Some(voxels), times)
            }
            None => (Vec::new(), None, Vec::new()),
        };
        let grid: NeighbourGrid = grid_of::<P>(&params, &figures)?;
        let spare = 1024 + figures.len();
        let (voxels, voxel_count) = match voxels {
            Some(voxels) => (upload(&mut device, &voxels, 0)?, voxels.len()),
            None => {
                let cells = params.cells_x as usize * params.cells_y as usize;
                let mut voxels = device.alloc(cells)?;
                let arguments = table::InitialVoxels::<D, P> {
                    voxels: &mut voxels,
                };
                launch(
                    &mut device,
                    &table::INITIAL_VOXELS,
                    &kernel_params,
                    arguments,
                    cells,
                )?;
                (voxels, cells)
            }
        };
        Ok(DevicePipeline {
            figure_count: figures.len(),
            figures: upload(&mut device, &figures, spare)?,
            attempts: upload(&mut device, &vec![0u32; figures.len()], spare)?,
            times,
            batches: Vec::new(),
            cell_counts: upload(&mut device, &grid.counts, 0)?,
            cell_entries: upload(&mut device, &grid.entries, 0)?,
            voxels,
            voxel_count,
            spare: device.alloc(0)?,
            keep: device.alloc(0)?,
            kept: device.alloc(0)?,
            candidates: device.alloc(0)?,
            status: device.alloc(0)?,
            bucket_start: device.alloc(0)?,
            bucket_fill: device.alloc(0)?,
            bucket_entries: device.alloc(0)?,
            rank: device.alloc(0)?,
            counters: device.alloc(COUNTERS)?,
            candidate_count: 0,
            rounds: FIRST_ROUNDS,
            constants: params,
            level: VoxelLevel::of(&params),
            kernel_params,
            device,
        })
    }

    /// Stage C's buckets on the device (rsa_resolve_candidate): the survivors of B per bucket,
    /// scanned to each bucket's start (the extra last entry ends the last bucket), then the
    /// survivors into their buckets.
    fn fill_buckets(&mut self) -> Result<()> {
        let device = &mut self.device;
        let p = &self.kernel_params;
        let count = self.candidate_count;
        let bits = bucket_bits(count);
        let buckets = 1usize << bits;
        ensure(device, &mut self.bucket_start, buckets + 1)?;
        ensure(device, &mut self.bucket_fill, buckets)?;
        ensure(device, &mut self.bucket_entries, count)?;
        ensure(device, &mut self.rank, count + 1)?;
        let arguments = table::ClearBuckets::<D> {
            buckets: buckets as u32,
            bucket_start: &mut self.bucket_start,
            bucket_fill: &mut self.bucket_fill,
            counters: &mut self.counters,
        };
        launch(device, &table::CLEAR_BUCKETS, p, arguments, buckets + 1)?;
        let arguments = table::CountBuckets::<D, P> {
            candidates: &self.candidates,
            status: &self.status,
            bucket_bits: bits,
            bucket_counts: &mut self.bucket_start,
        };
        launch(device, &table::COUNT_BUCKETS, p, arguments, count)?;
        device.scan(&mut self.bucket_start, buckets + 1)?;
        let arguments = table::FillBuckets::<D, P> {
            candidates: &self.candidates,
            status: &self.status,
            bucket_bits: bits,
            bucket_start: &self.bucket_start,
            bucket_fill: &mut self.bucket_fill,
            bucket_entries: &mut self.bucket_entries,
        };
        launch(device, &table::FILL_BUCKETS, p, arguments, count)
    }

    /// `rounds` rounds of stage C, then the ranks of the accepted (their count goes into the
    /// counters with the split, rsa_decide_split's launch; RSA_COUNTER_UNDECIDED says whether
    /// the last round settled every candidate).
    fn resolve_rounds(&mut self, rounds: usize) -> Result<()> {
        let device = &mut self.device;
        let p = &self.kernel_params;
        let count = self.candidate_count;
        let bits = bucket_bits(count);
        for _ in 0..rounds {
            let arguments = table::ClearUndecided::<D> {
                counters: &mut self.counters,
            };
            launch(device, &table::CLEAR_UNDECIDED, p, arguments, 1)?;
            let arguments = table::ResolveCandidates::<D, P> {
                candidates: &self.candidates,
                status: &mut self.status,
                bucket_start: &self.bucket_start,
                bucket_entries: &self.bucket_entries,
                bucket_bits: bits,
                counters: &mut self.counters,
            };
            launch(device, &table::RESOLVE_CANDIDATES, p, arguments, count)?;
        }
        let arguments = table::AcceptedFlags::<D> {
            status: &self.status,
            count: count as u32,
            flags: &mut self.rank,
        };
        launch(device, &table::ACCEPTED_FLAGS, p, arguments, count + 1)?;
        device.scan(&mut self.rank, count + 1)
    }

    /// Everything after stage C's rounds, each launch doing nothing unless stage C has settled
    /// (rsa_stage_c_settled): the accepted join the figures and the grid; the device decides the
    /// split by `table` (rsa_decide_split, which also records the accepted count); stages D and
    /// E fused (children tested before anything is written, at the cover depth decided); the
    /// order-preserving compaction (count, scan, scatter into `spare`, whose extra last item
    /// records the counts of the voxels kept).
    fn after_stage_c(&mut self, table: &SplitTable) -> Result<()> {
        let device = &mut self.device;
        let p = &self.kernel_params;
        let count = self.candidate_count;
        let bits = bucket_bits(count);
        let arguments = table::PlaceCandidates::<D, P> {
            candidates: &self.candidates,
            status: &self.status,
            rank: &self.rank,
            bucket_start: &self.bucket_start,
            bucket_entries: &self.bucket_entries,
            bucket_bits: bits,
            figure_count: self.figure_count as u32,
            figures: &mut self.figures,
            attempts: &mut self.attempts,
            cell_counts: &self.cell_counts,
            cell_entries: &mut self.cell_entries,
            counters: &mut self.counters,
        };
        launch(device, &table::PLACE_CANDIDATES, p, arguments, count)?;
        let arguments = table::CountPlaced::<D, P> {
            candidates: &self.candidates,
            status: &self.status,
            counters: &self.counters,
            cell_counts: &mut self.cell_counts,
        };
        launch(device, &table::COUNT_PLACED, p, arguments, count)?;
        let arguments = table::DecideSplit::<D> {
            rank: &self.rank,
            count: count as u32,
            split_below: table.split_below,
            candidate_begin: table.candidate.0,
            candidate_end: table.candidate.1,
            cover_asked_placed: table.cover_asked_placed,
            cover_asked_empty: table.cover_asked_empty,
            cover_not_asked: table.cover_not_asked,
            counters: &mut self.counters,
        };
        launch(device, &table::DECIDE_SPLIT, p, arguments, 1)?;
        device.mark(3)?;
        let voxels = self.voxel_count;
        // both stage E kernels: the one of the cover depth decided does the work
        for kernel in [
            &table::SPLIT_AND_REJECT_VOXELS,
            &table::SPLIT_AND_REJECT_VOXELS_COVERED,
        ] {
            let arguments = table::SplitAndRejectVoxels::<D, P> {
                voxels: &self.voxels,
                voxel_count: voxels as u32,
                counters: &self.counters,
                figures: &self.figures,
                cell_counts: &self.cell_counts,
                cell_entries: &self.cell_entries,
                keep: &mut self.keep,
                kept: &mut self.kept,
            };
            launch(device, kernel, p, arguments, voxels + 1)?;
        }
        device.scan(&mut self.kept, voxels + 1)?;
        let arguments = table::WriteKeptVoxels::<D, P> {
            voxels: &self.voxels,
            voxel_count: voxels as u32,
            fine_voxels: self.level.fine_voxels,
            counters: &mut self.counters,
            keep: &self.keep,
            offsets: &self.kept,
            out: &mut self.spare,
        };
        launch(device, &table::WRITE_KEPT_VOXELS, p, arguments, voxels + 1)?;
        device.mark(4)
    }

    /// One iteration, A to E, with one wait for the host at its end: stage C's rounds are
    /// launched one more than the last iteration needed, everything after them does nothing
    /// unless they settled every candidate, and the split is decided on the device. Only when
    /// the rounds were too few does the host wait again, after more rounds and the rest once
    /// more (1, 2, 4 ... rounds more a wait). (An abandoned iteration returns
    /// [`Error::Stopped`] from the launch the stop refused.)
    fn iterate(&mut self, plan: &IterationPlan, timers: &mut StageTimes) -> Result<StepReport> {
        let count = plan.attempts as usize;
        self.candidate_count = count;
        let voxels = self.voxel_count;
        let first_new = self.figure_count;
        // unsplit voxels were tested against every older figure already: E needs only the new
        self.level.first_figure = first_new as u32;
        self.kernel_params = KernelParams::of(&self.level.applied(&self.constants));
        let table = SplitTable::of::<P>(plan, &self.constants, &self.level, voxels as u64);
        let after = table
            .split
            .map_or(voxels, |s| s.count_after(voxels as u64) as usize);
        let device = &mut self.device;
        ensure(device, &mut self.candidates, count)?;
        ensure(device, &mut self.status, count)?;
        // room for every candidate to be accepted and for the split, if the device makes it
        grow(device, &mut self.figures, first_new + count, first_new)?;
        grow(device, &mut self.attempts, first_new + count, first_new)?;
        ensure(device, &mut self.keep, voxels)?;
        ensure(device, &mut self.kept, voxels + 1)?;
        ensure(device, &mut self.spare, after)?;
        device.mark(0)?;
        let arguments = table::Generate::<D, P> {
            voxels: &self.voxels,
            voxel_count: voxels as u32,
            iteration: plan.iteration,
            candidates: &mut self.candidates,
        };
        launch(
            device,
            &table::GENERATE,
            &self.kernel_params,
            arguments,
            count,
        )?;
        device.mark(1)?;
        let arguments = table::RejectAgainstExisting::<D, P> {
            figures: &self.figures,
            cell_counts: &self.cell_counts,
            cell_entries: &self.cell_entries,
            candidates: &self.candidates,
            status: &mut self.status,
        };
        launch(
            device,
            &table::REJECT_AGAINST_EXISTING,
            &self.kernel_params,
            arguments,
            count,
        )?;
        device.mark(2)?;
        self.fill_buckets()?;
        // Too few rounds: what came after them did nothing. Each retry launches more rounds and
        // what follows them again behind one wait (a round after the last one and a stage D/E
        // pass before stage C has settled both do nothing), 1, 2, 4 ... more, so that k rounds
        // more cost about log2(k) + 1 waits, not 2 per round.
        let (mut rounds, mut launched, mut more) = (self.rounds, 0, 1);
        let counters: [u32; COUNTERS] = loop {
            self.resolve_rounds(rounds)?;
            self.after_stage_c(&table)?;
            launched += rounds;
            let counters = self.device.read_counters(&self.counters)?;
            if counters[UNDECIDED] == 0 {
                break counters;
            }
            crate::trace(&format!(
                "iteration {}: stage C needs more than {launched} rounds: {more} more (a host wait more)",
                plan.iteration
            ));
            (rounds, more) = (more, more * 2);
        };
        // the next iteration launches one round more than this one needed (the device counted
        // them): the need goes up and down by one between iterations, and as many as the last
        // needed were too few in 23 of 192 iterations at 100^2 (CPU), one more in 4
        let needed = 1 + counters[ROUNDS_MORE] as usize;
        self.rounds = needed + 1;
        if counters[ERROR] & RSA_ERROR_CELL_FULL != 0 {
            return Err(NeighbourGrid::full(self.constants.cell_capacity));
        }
        let accepted = counters[ACCEPTED] as usize;
        self.figure_count = first_new + accepted;
        if accepted > 0 {
            self.batches.push((self.figure_count, *plan));
        }
        // the host's own decision, which the device made by its table: the level follows it
        let (split, outcome) = decide_split::<P>(
            plan,
            &self.constants,
            &mut self.level,
            voxels as u64,
            accepted as u64,
        );
        let decided = (
            counters[SPLIT_BEGIN],
            counters[SPLIT_END],
            counters[COVER_DEPTH],
        );
        let expected = split.map_or((0, 0), |s| (s.begin, s.end));
        if decided != (expected.0, expected.1, self.level.cover_depth) {
            return Err(Error::Failed(format!(
                "the device decided the split {decided:?} where the host's rule gives \
                 {expected:?} and cover depth {} (a defect of polyrsa: please report it)",
                self.level.cover_depth
            )));
        }
        std::mem::swap(&mut self.voxels, &mut self.spare);
        if let Some(split) = split {
            split.resize(&mut self.level);
        }
        self.level.fine_voxels = counters[KEPT_FINE];
        self.kernel_params = KernelParams::of(&self.level.applied(&self.constants));
        self.voxel_count = counters[KEPT] as usize;
        let device = &mut self.device;
        timers.generation = device.seconds_between(0, 1)?;
        timers.reject_vs_existing = device.seconds_between(1, 2)?;
        timers.reject_vs_new = device.seconds_between(2, 3)?;
        timers.reject_voxels = device.seconds_between(3, 4)?;
        Ok(StepReport {
            accepted: accepted as u64,
            split: outcome,
        })
    }

    /// Back to the state before an iteration abandoned inside: its level, figure count,
    /// batches and rounds. The voxels are untouched (the new array replaces them only after
    /// the iteration's last launch); stage C may have written the grid's cells, which are
    /// rebuilt from the figures kept, as a resume builds them.
    fn abandon(&mut self, before: Before) -> Result<()> {
        self.level = before.level;
        self.kernel_params = KernelParams::of(&self.level.applied(&self.constants));
        self.figure_count = before.figure_count;
        self.batches.truncate(before.batches);
        self.rounds = before.rounds;
        let figures = download(&mut self.device, &self.figures, self.figure_count)?;
        let grid = grid_of::<P>(&self.constants, &figures)?;
        self.device.upload(&grid.counts, &mut self.cell_counts, 0)?;
        self.device.upload(&grid.entries, &mut self.cell_entries, 0)
    }

    /// The placement times of every figure: those of the figures placed since the last call
    /// are made of their indices in their batches.
    fn times(&mut self) -> Result<Vec<f64>> {
        let known = self.times.len();
        if known < self.figure_count {
            let attempts = download(&mut self.device, &self.attempts, self.figure_count)?;
            let mut begin = known;
            for (end, plan) in &self.batches {
                let times = attempts[begin..*end]
                    .iter()
                    .map(|&item| plan.placement_time(item));
                self.times.extend(times);
                begin = *end;
            }
            self.batches.clear();
        }
        Ok(self.times.clone())
    }
}

impl<D: Device, P: Precision> Pipeline for DevicePipeline<D, P> {
    fn level(&self) -> VoxelLevel {
        self.level
    }

    fn voxel_count(&self) -> u64 {
        self.voxel_count as u64
    }

    fn figure_count(&self) -> u64 {
        self.figure_count as u64
    }

    fn watch(&mut self, stop: Stop) {
        self.device.watch(stop);
    }

    fn step(
        &mut self,
        plan: &IterationPlan,
        timers: &mut StageTimes,
    ) -> Result<Option<StepReport>> {
        let before = Before {
            level: self.level,
            figure_count: self.figure_count,
            batches: self.batches.len(),
            rounds: self.rounds,
        };
        let result = self.iterate(plan, timers);
        super::unless_stopped(result, || self.abandon(before))
    }

    fn download(&mut self) -> Result<HostPacking> {
        let times = self.times()?;
        let figures = download(&mut self.device, &self.figures, self.figure_count)?;
        let voxels = download(&mut self.device, &self.voxels, self.voxel_count)?;
        Ok(HostPacking {
            arrays: P::host_arrays(&self.constants, figures, voxels),
            times,
        })
    }

    fn candidate_fates(&mut self) -> Result<CandidateFates> {
        let count = self.candidate_count;
        let candidates = download(&mut self.device, &self.candidates, count)?;
        let status = download(&mut self.device, &self.status, count)?;
        Ok(CandidateFates::of::<P>(
            &self.constants,
            &candidates,
            status,
        ))
    }
}
