//! The iteration loop of the thesis pipeline (chapter 3; DESIGN.md "The algorithm"): parallel
//! stages A, B, D, E on the backend, host stages C and E-squash here, per-stage timers, the
//! dimensionless time of every placed figure, and the stop rule.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use crate::backend::{cpu, Backend, Figure, PackingState, Params, Voxel, RSA_MAX_DISKS};
use crate::error::{Error, Result};
use crate::grid::NeighbourGrid;
use crate::shape::Shape;

/// One packing's inputs. `Config::default()` is the thesis's benchmark case.
#[derive(Clone, Debug)]
pub struct Config {
    pub shape: Shape,
    /// world size in cells
    pub cells_x: u32,
    pub cells_y: u32,
    /// cell side; None = the shape's enclosing diameter 2R
    pub cell_size: Option<f64>,
    /// K: candidates generated per iteration
    pub added: u32,
    /// T: split the voxels when the rejected fraction of an iteration exceeds this
    pub threshold: f64,
    /// voxels are split only while there are at most this many (at most 8x as many exist)
    pub voxel_cap: u64,
    pub seed: u64,
    pub max_iterations: Option<u64>,
    pub max_seconds: Option<f64>,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            shape: Shape::builtin("dimer_x05").expect("the builtin catalogue has dimer_x05"),
            cells_x: 75,
            cells_y: 75,
            cell_size: None,
            added: 4096,
            threshold: 0.9,
            voxel_cap: 1 << 22,
            seed: 0,
            max_iterations: None,
            max_seconds: None,
        }
    }
}

/// The largest K accepted: candidates are indexed by 32-bit counters and held in memory.
pub const MAX_ADDED: u32 = 1 << 26;

impl Config {
    pub fn cell_size(&self) -> f64 {
        self.cell_size
            .unwrap_or(2.0 * self.shape.enclosing_radius())
    }

    /// 2 pi over the shape's order of rotational symmetry (a centred disk: 2 pi, any angle).
    pub fn angle_range(&self) -> f64 {
        match self.shape.rotational_symmetry() {
            0 | 1 => std::f64::consts::TAU,
            n => std::f64::consts::TAU / n as f64,
        }
    }

    pub fn world_area(&self) -> f64 {
        let c = self.cell_size();
        self.cells_x as f64 * self.cells_y as f64 * c * c
    }

    /// Checks every input against what the algorithm needs; messages name the flag.
    pub fn validate(&self) -> Result<()> {
        let bad = |message: String| Err(Error::Input(message));
        if self.cells_x < 3 || self.cells_y < 3 {
            return bad(format!(
                "--world: {}x{} cells is too small; at least 3x3 cells are needed so that the \
                 periodic neighbourhood of a cell holds nine distinct cells",
                self.cells_x, self.cells_y
            ));
        }
        let cells = self.cells_x as u64 * self.cells_y as u64;
        if cells > u32::MAX as u64 / 2 {
            return bad(format!(
                "--world: {}x{} cells is more than this build can index",
                self.cells_x, self.cells_y
            ));
        }
        let diameter = 2.0 * self.shape.enclosing_radius();
        let c = self.cell_size();
        if !(c.is_finite() && c > 0.0) || c < diameter * (1.0 - 1e-12) {
            return bad(format!(
                "--cell-size: {c} is below the shape's enclosing diameter {diameter}; the cell \
                 side must be at least 2R so that only adjacent cells can touch"
            ));
        }
        if self.added == 0 || self.added > MAX_ADDED {
            return bad(format!(
                "--added: {} must be between 1 and {MAX_ADDED}",
                self.added
            ));
        }
        if !(0.0..=1.0).contains(&self.threshold) {
            return bad(format!(
                "--threshold: {} must lie in [0, 1]",
                self.threshold
            ));
        }
        if self.voxel_cap < cells || self.voxel_cap > u32::MAX as u64 / 8 {
            return bad(format!(
                "--voxel-cap: {} must be at least the initial voxel count {cells} (one per cell) \
                 and at most {} (8x the cap must fit 32-bit voxel indices)",
                self.voxel_cap,
                u32::MAX / 8
            ));
        }
        if self.shape.disks().len() > RSA_MAX_DISKS as usize {
            return bad(format!(
                "shape: {} disks, the kernels take at most {RSA_MAX_DISKS}",
                self.shape.disks().len()
            ));
        }
        if !self.world_area().is_finite() {
            return bad(format!(
                "--cell-size: {c:e} makes the world area overflow; use a cell size near the \
                 shape's enclosing diameter {diameter}"
            ));
        }
        if self.max_iterations == Some(0) {
            return bad("--max-iterations: must be at least 1".to_string());
        }
        if let Some(seconds) = self.max_seconds {
            if !(seconds.is_finite() && seconds > 0.0) {
                return bad(format!(
                    "--max-seconds: {seconds} must be a positive number"
                ));
            }
        }
        Ok(())
    }

    /// The kernels' view of this configuration, with voxels one cell large.
    pub fn params(&self) -> Params {
        let mut p = Params::default();
        let disks = self.shape.disks();
        p.disk_count = disks.len() as u32;
        for (i, d) in disks.iter().enumerate() {
            p.disk_x[i] = d.x;
            p.disk_y[i] = d.y;
            p.disk_r[i] = d.r;
            p.disk_distance[i] = d.x.hypot(d.y);
            p.disk_direction[i] = d.y.atan2(d.x);
        }
        let c = self.cell_size();
        p.enclosing_radius = self.shape.enclosing_radius();
        p.cells_x = self.cells_x;
        p.cells_y = self.cells_y;
        p.cell_size = c;
        p.world_x = self.cells_x as f64 * c;
        p.world_y = self.cells_y as f64 * c;
        p.cell_capacity = NeighbourGrid::capacity_bound(c, p.enclosing_radius, self.shape.area());
        p.angle_range = self.angle_range();
        p.voxel_side = c;
        p.voxel_angle = p.angle_range;
        p.seed = self.seed;
        p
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

/// The state after one iteration (results.json "data").
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct IterationData {
    pub voxel_num: u64,
    /// voxel side / cell side
    pub voxel_fraction: f64,
    pub fig_num: u64,
    pub density: f64,
    /// figures placed in this iteration (absent from the thesis code's files)
    #[serde(default)]
    pub added: u64,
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

/// What an observer sees at the end of each iteration: enough to draw every stage of it (the
/// thesis's figures 3.2-3.7) and to report progress.
pub struct IterationView<'a> {
    pub iteration: u64,
    pub record: &'a IterationRecord,
    /// sizes after this iteration's split, if any
    pub params: &'a Params,
    /// all placed figures; those from `first_new` on were placed in this iteration
    pub figures: &'a [Figure],
    pub first_new: usize,
    /// this iteration's candidates; those rejected by stage B are marked x = y = angle = -1
    pub candidates: &'a [Figure],
    /// the voxels left after stage E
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
    pub backend: &'static str,
    pub device: String,
}

impl Outcome {
    pub fn saturated(&self) -> bool {
        self.stop == StopReason::Saturated
    }
}

/// One voxel per cell, cell-sized, covering the whole angle range.
fn initial_voxels(p: &Params) -> Vec<Voxel> {
    let mut voxels = Vec::with_capacity(p.cells_x as usize * p.cells_y as usize);
    for cy in 0..p.cells_y {
        for cx in 0..p.cells_x {
            voxels.push(Voxel {
                x: cx as f64 * p.cell_size,
                y: cy as f64 * p.cell_size,
                angle: 0.0,
            });
        }
    }
    voxels
}

/// Runs one packing to saturation or to a limit. `observe` sees every iteration as it ends.
/// `interrupt` is polled at the top of each iteration: once set, the run ends after the
/// iteration in progress, as [`StopReason::Interrupted`], with everything needed to resume.
pub fn run(
    config: &Config,
    backend: &mut dyn Backend,
    interrupt: Option<&Arc<AtomicBool>>,
    observe: &mut dyn FnMut(&IterationView),
) -> Result<Outcome> {
    Packing::new(config, backend)?.run(backend, interrupt, observe)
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
    Packing::from_outcome(config, saved, backend)?.run(backend, interrupt, observe)
}

/// One packing in progress: the state the stages work on plus the bookkeeping of the loop.
/// [`run`] is `Packing::new` and [`Packing::run`]; a resumed run is `Packing::from_outcome`.
pub struct Packing {
    config: Config,
    state: PackingState,
    area: f64,
    world_area: f64,
    times: Vec<f64>,
    iterations: Vec<IterationRecord>,
    /// dimensionless time at the end of the last iteration
    time: f64,
    splits_refused: u64,
    /// seconds spent before a resume
    earlier_seconds: f64,
    started: Instant,
}

impl Packing {
    /// Validates `config`, checks that its memory needs fit, and sets up the initial state: no
    /// figure, one voxel per cell.
    pub fn new(config: &Config, backend: &mut dyn Backend) -> Result<Packing> {
        config.validate()?;
        crate::memory::check_host(config)?;
        let params = config.params();
        let state = PackingState {
            params,
            figures: Vec::new(),
            grid: NeighbourGrid::new(params.cells_x, params.cells_y, params.cell_capacity),
            voxels: initial_voxels(&params),
            candidates: Vec::new(),
            voxel_rejected: Vec::new(),
        };
        backend.voxels_squashed(&state)?;
        Ok(Packing {
            config: config.clone(),
            area: config.shape.area(),
            world_area: config.world_area(),
            state,
            times: Vec::new(),
            iterations: Vec::new(),
            time: 0.0,
            splits_refused: 0,
            earlier_seconds: 0.0,
            started: Instant::now(),
        })
    }

    /// The packing `saved` ended with, ready to go on. The neighbour grid is rebuilt by
    /// inserting the figures in index order, which is how the run built it, so every cell list
    /// is the one the uninterrupted run has. The backend is told of the figures and voxels.
    pub fn from_outcome(
        config: &Config,
        saved: Outcome,
        backend: &mut dyn Backend,
    ) -> Result<Packing> {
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
            saved.params.voxel_side == params.voxel_side * factor
                && saved.params.voxel_angle == params.voxel_angle * factor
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
        if saved.remaining_voxels.len() as u64 > config.voxel_cap.saturating_mul(8) {
            return bad(format!(
                "{} voxels, more than 8 x the voxel cap {} can make",
                saved.remaining_voxels.len(),
                config.voxel_cap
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
        let mut grid = NeighbourGrid::new(params.cells_x, params.cells_y, params.cell_capacity);
        for (index, f) in saved.figures.iter().enumerate() {
            grid.insert(NeighbourGrid::cell_of(&params, f.x, f.y), index as u32)?;
        }
        let state = PackingState {
            params,
            figures: saved.figures,
            grid,
            voxels: saved.remaining_voxels,
            candidates: Vec::new(),
            voxel_rejected: Vec::new(),
        };
        backend.figures_added(&state, 0)?;
        backend.voxels_squashed(&state)?;
        Ok(Packing {
            config: config.clone(),
            area: config.shape.area(),
            world_area: config.world_area(),
            state,
            times: saved.times,
            time: saved.iterations.last().map_or(0.0, |r| r.data.time),
            iterations: saved.iterations,
            splits_refused: saved.splits_refused,
            earlier_seconds: saved.total_seconds,
            started: Instant::now(),
        })
    }

    /// Iterations done so far (those before a resume included): the next one's number.
    pub fn iteration(&self) -> u64 {
        self.iterations.len() as u64
    }

    /// Why the loop must stop before the next iteration, if it must.
    pub fn stop_reason(&self, interrupt: Option<&Arc<AtomicBool>>) -> Option<StopReason> {
        if self.state.voxels.is_empty() {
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
        mut self,
        backend: &mut dyn Backend,
        interrupt: Option<&Arc<AtomicBool>>,
        observe: &mut dyn FnMut(&IterationView),
    ) -> Result<Outcome> {
        let stop = loop {
            if let Some(stop) = self.stop_reason(interrupt) {
                break stop;
            }
            self.step(backend, observe)?;
        };
        Ok(self.outcome(stop, backend))
    }

    /// One iteration of the pipeline, A to E.
    pub fn step(
        &mut self,
        backend: &mut dyn Backend,
        observe: &mut dyn FnMut(&IterationView),
    ) -> Result<()> {
        let config = &self.config;
        let state = &mut self.state;
        let (area, world_area) = (self.area, self.world_area);
        let iteration = self.iterations.len() as u64;
        let mut timers = StageTimes::default();
        let iteration_start = Instant::now();

        // Each attempt in the voxels stands for world/voxel-measure attempts over the world.
        let p = &state.params;
        let voxel_measure = state.voxels.len() as f64
            * p.voxel_side
            * p.voxel_side
            * (p.voxel_angle / p.angle_range);
        let time_step = area / voxel_measure.min(world_area);

        let clock = Instant::now();
        backend.generate(state, iteration, config.added as usize)?;
        timers.generation = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        backend.reject_against_existing(state)?;
        timers.reject_vs_existing = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let first_new = state.figures.len();
        reject_against_new(state, self.time, time_step, &mut self.times)?;
        backend.figures_added(state, first_new)?;
        let added = (state.figures.len() - first_new) as u64;
        self.time += config.added as f64 * time_step;
        timers.reject_vs_new = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        // unsplit voxels were tested against every older figure already: E needs only the new
        state.params.first_figure = first_new as u32;
        let rejected_fraction = (config.added as u64 - added) as f64 / config.added as f64;
        if rejected_fraction > config.threshold {
            // The thesis's rule: voxels are split while their number has not passed the cap
            // (so at most 8x the cap exist). Refusing a split that merely would pass it leaves
            // large worlds crawling at a coarse voxel size for ever.
            if state.voxels.len() as u64 <= config.voxel_cap {
                backend.split_voxels(state)?;
                state.params.voxel_side *= 0.5;
                state.params.voxel_angle *= 0.5;
                state.params.first_figure = 0;
            } else {
                self.splits_refused += 1;
            }
        }
        timers.split_voxels = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        backend.reject_voxels(state)?;
        squash_voxels(state);
        backend.voxels_squashed(state)?;
        timers.reject_voxels = clock.elapsed().as_secs_f64();
        timers.iteration = iteration_start.elapsed().as_secs_f64();

        let record = IterationRecord {
            timers,
            data: IterationData {
                voxel_num: state.voxels.len() as u64,
                voxel_fraction: state.params.voxel_side / state.params.cell_size,
                fig_num: state.figures.len() as u64,
                density: state.figures.len() as f64 * area / world_area,
                added,
                time: self.time,
            },
        };
        observe(&IterationView {
            iteration,
            record: &record,
            params: &state.params,
            figures: &state.figures,
            first_new,
            candidates: &state.candidates,
            voxels: &state.voxels,
        });
        self.iterations.push(record);
        Ok(())
    }

    /// A copy of the result so far, as a run stopping now for `stop` would report it (for a
    /// state file written while the packing goes on).
    pub fn outcome_so_far(&self, stop: StopReason, backend: &dyn Backend) -> Outcome {
        Outcome {
            params: self.state.params,
            figures: self.state.figures.clone(),
            times: self.times.clone(),
            iterations: self.iterations.clone(),
            stop,
            total_seconds: self.earlier_seconds + self.started.elapsed().as_secs_f64(),
            splits_refused: self.splits_refused,
            remaining_voxels: self.state.voxels.clone(),
            backend: backend.name(),
            device: backend.device(),
        }
    }

    /// The result, as a run that stopped for `stop` reports it.
    fn outcome(self, stop: StopReason, backend: &dyn Backend) -> Outcome {
        Outcome {
            params: self.state.params,
            figures: self.state.figures,
            times: self.times,
            iterations: self.iterations,
            stop,
            total_seconds: self.earlier_seconds + self.started.elapsed().as_secs_f64(),
            splits_refused: self.splits_refused,
            remaining_voxels: self.state.voxels,
            backend: backend.name(),
            device: backend.device(),
        }
    }
}

/// Host stage C: the survivors of B, in index order, are accepted unless they overlap a figure
/// accepted earlier in this batch. This is exactly sequential RSA of the K attempts. Only new
/// figures need checking: B already cleared every survivor against the older ones.
fn reject_against_new(
    state: &mut PackingState,
    time: f64,
    time_step: f64,
    times: &mut Vec<f64>,
) -> Result<()> {
    let first_new = state.figures.len() as u32;
    for (attempt, candidate) in state.candidates.iter().enumerate() {
        if candidate.x < 0.0 {
            continue;
        }
        let cell = NeighbourGrid::cell_of(&state.params, candidate.x, candidate.y);
        let blocked = state.grid.neighbourhood(cell).iter().any(|&near| {
            // cells list figures in placement order: the new ones are at the end
            state
                .grid
                .cell(near)
                .iter()
                .rev()
                .take_while(|&&index| index >= first_new)
                .any(|&index| {
                    cpu::figures_overlap(&state.params, candidate, &state.figures[index as usize])
                })
        });
        if !blocked {
            let index = state.figures.len() as u32;
            state.grid.insert(cell, index)?;
            state.figures.push(*candidate);
            times.push(time + (attempt + 1) as f64 * time_step);
        }
    }
    Ok(())
}

/// Host E-squash: drop the marked voxels, keeping the survivors in order.
fn squash_voxels(state: &mut PackingState) {
    let marks = &state.voxel_rejected;
    let mut index = 0;
    state.voxels.retain(|_| {
        let keep = marks[index] == 0;
        index += 1;
        keep
    });
}
