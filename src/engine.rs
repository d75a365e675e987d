//! The iteration loop (thesis chapter 3; DESIGN.md "The algorithm"): a pipeline takes each
//! iteration, A to E (src/pipeline/); here are the loop, the stop rule, the per-stage timers,
//! the dimensionless time and the iteration records.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::backend::Backend;
pub use crate::config::Config;
use crate::error::{Error, Result};
use crate::kernel::device::Stop;
use crate::kernel::{Figure, Params, Voxel};
use crate::kernel::{HostArrays, SingleArrays};
pub use crate::pipeline::StageTimes;
use crate::pipeline::{
    HostPacking, IterationPlan, Pipeline, PipelineRequest, SplitOutcome, VoxelLevel,
};

/// The state after one iteration (results.json "data").
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct IterationData {
    pub voxel_num: u64,
    /// voxel side / cell side
    pub voxel_fraction: f64,
    pub fig_num: u64,
    pub density: f64,
    /// figures placed in this iteration (results.json's `added`, absent from the thesis code's
    /// files; elsewhere "added" is K, the thesis's added_fig_num)
    #[serde(default, rename = "added")]
    pub placed: u64,
    /// K of this iteration: candidates generated (an `auto` K grows with the voxels,
    /// config::Config::added_for; absent from the thesis code's files)
    #[serde(default)]
    pub attempts: u64,
    /// dimensionless time at the end of the iteration (absent from the thesis code's files)
    #[serde(default)]
    pub time: f64,
}

#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct IterationRecord {
    pub timers: StageTimes,
    pub data: IterationData,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// no voxel left: not one more figure fits anywhere
    Saturated,
    IterationLimit,
    TimeLimit,
    Interrupted,
}

impl StopReason {
    /// Why a packing stopped, for people (results.json keeps the snake_case names).
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::Saturated => "saturated",
            StopReason::IterationLimit => "stopped at --max-iterations",
            StopReason::TimeLimit => "stopped at --max-seconds",
            StopReason::Interrupted => "interrupted",
        }
    }
}

/// What an observer sees at the end of each iteration: the record, and, for a packing asked for
/// details ([`Packing::with_detail`], e.g. snapshots), enough to draw every stage of it (the
/// thesis's figures 3.2-3.7). Without details the arrays are empty: a device-resident packing
/// brings nothing to the host that nobody asked for.
pub struct IterationView<'a> {
    pub iteration: u64,
    pub record: &'a IterationRecord,
    /// sizes after this iteration's split, if any
    pub params: &'a Params,
    /// figures from `first_new` on were placed in this iteration
    pub first_new: usize,
    /// all placed figures (details only)
    pub figures: &'a [Figure],
    /// this iteration's candidates and their fates, RSA_CANDIDATE_* (details only)
    pub candidates: &'a [Figure],
    pub candidate_status: &'a [u32],
    /// the voxels left after stage E (details only)
    pub voxels: &'a [Voxel],
}

/// What a run produced.
pub struct Outcome {
    pub params: Params,
    pub figures: Vec<Figure>,
    /// dimensionless time at which each figure was placed
    pub times: Vec<f64>,
    pub iterations: Vec<IterationRecord>,
    pub stop: StopReason,
    pub total_seconds: f64,
    /// iterations that asked for a split the voxel cap refused
    pub splits_refused: u64,
    pub remaining_voxels: Vec<Voxel>,
    /// an f32 run's own arrays (cell-relative, exact), which a state file keeps to resume it;
    /// `figures` and `remaining_voxels` are these in world coordinates
    pub single: Option<SingleArrays>,
    pub backend: &'static str,
    pub device: String,
}

impl Outcome {
    pub fn saturated(&self) -> bool {
        self.stop == StopReason::Saturated
    }
}

/// Runs one packing to saturation or to a limit. `observe` sees every iteration as it ends.
/// Once `interrupt` is set, the run ends within about a second, as [`StopReason::Interrupted`]
/// with everything needed to resume: an iteration the stop comes inside is abandoned
/// ([`crate::pipeline::Pipeline::step`]), so the state is the one before it.
pub fn run(
    config: &Config,
    backend: &mut dyn Backend,
    interrupt: Option<&Arc<AtomicBool>>,
    observe: &mut dyn FnMut(&IterationView),
) -> Result<Outcome> {
    Packing::new(config, backend)?.run(interrupt, observe)
}

/// Continues a packing that ended unsaturated (interrupted or at a limit), as saved in
/// `saved`: the result is the packing an uninterrupted run of `config` would have made, figure
/// for figure and bit for bit. `config`'s limits (max_iterations, max_seconds) apply afresh;
/// max_iterations counts every iteration of the packing, those before the resume included.
pub fn resume(
    config: &Config,
    saved: Outcome,
    backend: &mut dyn Backend,
    interrupt: Option<&Arc<AtomicBool>>,
    observe: &mut dyn FnMut(&IterationView),
) -> Result<Outcome> {
    Packing::from_outcome(config, saved, backend)?.run(interrupt, observe)
}

/// Where and how often [`Packing::run_with_checkpoints`] saves the packing in progress.
pub struct Checkpoint<'c> {
    pub every: std::time::Duration,
    pub save: &'c mut dyn FnMut(&Outcome) -> Result<()>,
}

/// One packing in progress: its pipeline plus the bookkeeping of the loop. [`run`] is
/// `Packing::new` and [`Packing::run`]; a resumed run is `Packing::from_outcome`.
pub struct Packing<'a> {
    config: Config,
    /// the shape and world (the pipeline owns the voxel level)
    constants: Params,
    pipeline: Box<dyn Pipeline + 'a>,
    backend: &'static str,
    device: String,
    area: f64,
    world_area: f64,
    iterations: Vec<IterationRecord>,
    /// dimensionless time at the end of the last iteration
    time: f64,
    splits_refused: u64,
    /// seconds spent before a resume
    earlier_seconds: f64,
    started: Instant,
    /// observers get the arrays of every iteration
    detail: bool,
}

impl<'a> Packing<'a> {
    /// Validates `config`, checks that its memory needs fit, and sets up the initial state: no
    /// figure, one voxel per cell.
    pub fn new(config: &Config, backend: &'a mut dyn Backend) -> Result<Packing<'a>> {
        config.validate()?;
        crate::memory::check_host(config)?;
        Packing::start(config, backend, config.params(), None, Vec::new(), 0, 0.0)
    }

    fn start(
        config: &Config,
        backend: &'a mut dyn Backend,
        params: Params,
        start: Option<HostPacking>,
        iterations: Vec<IterationRecord>,
        splits_refused: u64,
        earlier_seconds: f64,
    ) -> Result<Packing<'a>> {
        let (name, device) = (backend.name(), backend.device());
        crate::trace("building the pipeline");
        let pipeline = backend.pipeline(PipelineRequest {
            kind: config.pipeline,
            precision: config.precision,
            constants: params,
            level: VoxelLevel::of(&params),
            start,
        })?;
        crate::trace("pipeline built");
        Ok(Packing {
            config: config.clone(),
            constants: params,
            pipeline,
            backend: name,
            device,
            area: config.shape.area(),
            world_area: config.world_area(),
            time: iterations.last().map_or(0.0, |r| r.data.time),
            iterations,
            splits_refused,
            earlier_seconds,
            started: Instant::now(),
            detail: false,
        })
    }

    /// From now on, [`Packing::step`] abandons an iteration that `stop` comes inside (the run
    /// loop watches the interrupt and the time limit itself).
    pub fn watch(&mut self, stop: Stop) {
        self.pipeline.watch(stop);
    }

    /// Observers get every iteration's figures, candidates and voxels (brought to the host).
    pub fn with_detail(mut self, detail: bool) -> Self {
        self.detail = detail;
        self
    }

    /// The packing `saved` ended with, ready to go on. The neighbour grid is rebuilt by
    /// inserting the figures in index order, which is how the run built it, so every cell list
    /// is the one the uninterrupted run has.
    pub fn from_outcome(
        config: &Config,
        saved: Outcome,
        backend: &'a mut dyn Backend,
    ) -> Result<Packing<'a>> {
        config.validate()?;
        crate::memory::check_host(config)?;
        let bad = |message: String| Err(Error::Input(format!("resume: {message}")));
        let mut params = config.params();
        if saved.figures.len() != saved.times.len() {
            return bad(format!(
                "{} figures but {} placement times",
                saved.figures.len(),
                saved.times.len()
            ));
        }
        // the sizes can only be the initial ones halved a whole number of times
        let halvings = saved.iterations.len() as i32;
        let sizes_match = (0..=halvings.min(1100)).any(|k| {
            let factor = 0.5f64.powi(k);
            let angle_factor = if params.split_angle != 0 { factor } else { 1.0 };
            saved.params.voxel_side == params.voxel_side * factor
                && saved.params.voxel_angle == params.voxel_angle * angle_factor
        });
        if !sizes_match {
            return bad(format!(
                "voxel sizes {} x {} are not the initial {} x {} halved a number of times",
                saved.params.voxel_side,
                saved.params.voxel_angle,
                params.voxel_side,
                params.voxel_angle
            ));
        }
        if saved.remaining_voxels.len() as u64 > config.voxel_cap {
            return bad(format!(
                "{} voxels, more than the voxel cap {} allows",
                saved.remaining_voxels.len(),
                config.voxel_cap
            ));
        }
        if saved.params.fine_voxels as usize > saved.remaining_voxels.len() {
            return bad(format!(
                "{} fine voxels of {}",
                saved.params.fine_voxels,
                saved.remaining_voxels.len()
            ));
        }
        let finite = |v: f64| v.is_finite() && v >= 0.0;
        let in_world =
            |x: f64, y: f64| finite(x) && finite(y) && x <= params.world_x && y <= params.world_y;
        if let Some(i) = saved
            .figures
            .iter()
            .position(|f| !(in_world(f.x, f.y) && f.angle.is_finite()))
        {
            return bad(format!("figure {} lies outside the world", i + 1));
        }
        if let Some(i) = saved
            .remaining_voxels
            .iter()
            .position(|v| !(in_world(v.x, v.y) && finite(v.angle)))
        {
            return bad(format!("voxel {} lies outside the world", i + 1));
        }
        params.voxel_side = saved.params.voxel_side;
        params.voxel_angle = saved.params.voxel_angle;
        params.fine_voxels = saved.params.fine_voxels;
        params.cover_depth = saved
            .params
            .cover_depth
            .min(crate::kernel::RSA_MAX_COVER_DEPTH);
        let start = HostPacking {
            arrays: HostArrays {
                figures: saved.figures,
                voxels: saved.remaining_voxels,
                single: saved.single,
            },
            times: saved.times,
        };
        Packing::start(
            config,
            backend,
            params,
            Some(start),
            saved.iterations,
            saved.splits_refused,
            saved.total_seconds,
        )
    }

    /// Iterations done so far (those before a resume included): the next one's number.
    pub fn iteration(&self) -> u64 {
        self.iterations.len() as u64
    }

    /// Why the loop must stop before the next iteration, if it must.
    pub fn stop_reason(&self, interrupt: Option<&Arc<AtomicBool>>) -> Option<StopReason> {
        if self.pipeline.voxel_count() == 0 {
            return Some(StopReason::Saturated);
        }
        if interrupt.is_some_and(|flag| flag.load(Ordering::SeqCst)) {
            return Some(StopReason::Interrupted);
        }
        if self
            .config
            .max_iterations
            .is_some_and(|limit| self.iteration() >= limit)
        {
            return Some(StopReason::IterationLimit);
        }
        if self
            .config
            .max_seconds
            .is_some_and(|limit| self.started.elapsed().as_secs_f64() >= limit)
        {
            return Some(StopReason::TimeLimit);
        }
        None
    }

    /// Steps until a stop reason holds, then hands the result over.
    pub fn run(
        self,
        interrupt: Option<&Arc<AtomicBool>>,
        observe: &mut dyn FnMut(&IterationView),
    ) -> Result<Outcome> {
        self.run_with_checkpoints(interrupt, observe, None)
    }

    /// [`Packing::run`], handing the state to `checkpoint` (as an interrupted run would end
    /// now) after the first iteration that ends `every` or more after the last one: a killed run
    /// resumes from there and still ends with the uninterrupted packing, bit for bit.
    pub fn run_with_checkpoints(
        mut self,
        interrupt: Option<&Arc<AtomicBool>>,
        observe: &mut dyn FnMut(&IterationView),
        mut checkpoint: Option<Checkpoint>,
    ) -> Result<Outcome> {
        let mut last = Instant::now();
        let first = self.iterations.len() + 1;
        let deadline = self.config.max_seconds.and_then(|limit| {
            let limit = Duration::try_from_secs_f64(limit).ok()?;
            self.started.checked_add(limit)
        });
        self.watch(Stop {
            interrupt: interrupt.cloned(),
            deadline,
            after_checks: None,
        });
        crate::trace("packing started");
        let stop = loop {
            if let Some(stop) = self.stop_reason(interrupt) {
                break stop;
            }
            if !self.step(observe)? {
                // abandoned inside: the state is the one before it, as the stop found it
                break self
                    .stop_reason(interrupt)
                    .unwrap_or(StopReason::Interrupted);
            }
            if self.iterations.len() == first {
                crate::trace("first iteration");
            }
            if let Some(checkpoint) = checkpoint.as_mut() {
                // the final state is the caller's to save: no checkpoint just before it
                if last.elapsed() >= checkpoint.every && self.stop_reason(interrupt).is_none() {
                    crate::trace("checkpoint started");
                    (checkpoint.save)(&self.outcome_so_far(StopReason::Interrupted)?)?;
                    crate::trace("checkpoint written");
                    last = Instant::now();
                }
            }
        };
        crate::trace("last iteration");
        let outcome = self.outcome_so_far(stop);
        crate::trace("packing downloaded");
        outcome
    }

    /// The kernels' parameters after the last iteration: the constants at the pipeline's level.
    pub fn params(&self) -> Params {
        self.pipeline.level().applied(&self.constants)
    }

    /// One iteration of the pipeline, A to E, and its record; false when there was none to make:
    /// the packing is saturated (no voxel is left to throw a shape into: nothing is launched),
    /// or a stop (an interrupt, the time limit) came inside it and it was abandoned, leaving
    /// the packing as it was. [`Packing::stop_reason`] says which.
    pub fn step(&mut self, observe: &mut dyn FnMut(&IterationView)) -> Result<bool> {
        if self.pipeline.voxel_count() == 0 {
            return Ok(false);
        }
        let iteration = self.iterations.len() as u64;
        let iteration_start = Instant::now();
        // Each attempt in the voxels stands for world/voxel-measure attempts over the world.
        let count = self.pipeline.voxel_count();
        let level = self.pipeline.level();
        let voxel_measure = crate::pipeline::voxel_measure(&self.constants, &level, count);
        let attempts = self.config.added_for(count);
        let plan = IterationPlan {
            iteration,
            attempts,
            time: self.time,
            time_step: self.area / voxel_measure.min(self.world_area),
            threshold: self.config.threshold_for(attempts),
            voxel_cap: self.config.voxel_cap,
        };
        let first_new = self.pipeline.figure_count() as usize;
        let mut timers = StageTimes::default();
        let Some(report) = self.pipeline.step(&plan, &mut timers)? else {
            return Ok(false);
        };
        if report.split == SplitOutcome::Refused {
            self.splits_refused += 1;
        }
        self.time += attempts as f64 * plan.time_step;
        timers.iteration = iteration_start.elapsed().as_secs_f64();

        let params = self.params();
        let figures = self.pipeline.figure_count();
        let record = IterationRecord {
            timers,
            data: IterationData {
                voxel_num: self.pipeline.voxel_count(),
                voxel_fraction: params.voxel_side / params.cell_size,
                fig_num: figures,
                density: figures as f64 * self.area / self.world_area,
                placed: report.accepted,
                attempts: attempts as u64,
                time: self.time,
            },
        };
        let (resident, fates) = match self.detail {
            true => (self.pipeline.download()?, self.pipeline.candidate_fates()?),
            false => Default::default(),
        };
        observe(&IterationView {
            iteration,
            record: &record,
            params: &params,
            first_new,
            figures: &resident.arrays.figures,
            candidates: &fates.candidates,
            candidate_status: &fates.status,
            voxels: &resident.arrays.voxels,
        });
        self.iterations.push(record);
        Ok(true)
    }

    /// A packing that has not begun, as [`crate::state::write_start`] stores it: no arrays come
    /// down from the pipeline (no figures yet; the voxels are the configuration's initial ones).
    pub fn starting_outcome(&self) -> Outcome {
        Outcome {
            params: self.params(),
            figures: Vec::new(),
            times: Vec::new(),
            iterations: Vec::new(),
            stop: StopReason::Interrupted,
            total_seconds: 0.0,
            splits_refused: 0,
            remaining_voxels: Vec::new(),
            single: None,
            backend: self.backend,
            device: self.device.clone(),
        }
    }

    /// The result so far, as a run stopping now for `stop` would report it (also for a state
    /// file written while the packing goes on): the arrays come down from the pipeline.
    pub fn outcome_so_far(&mut self, stop: StopReason) -> Result<Outcome> {
        let resident = self.pipeline.download()?;
        Ok(Outcome {
            params: self.params(),
            figures: resident.arrays.figures,
            times: resident.times,
            iterations: self.iterations.clone(),
            stop,
            total_seconds: self.earlier_seconds + self.started.elapsed().as_secs_f64(),
            splits_refused: self.splits_refused,
            remaining_voxels: resident.arrays.voxels,
            single: resident.arrays.single,
            backend: self.backend,
            device: self.device.clone(),
        })
    }
}
