//! `polyrsa run`'s series of packings (`--collectors N --seed S`: seeds S..S+N-1), in three
//! parts: the plan ([`plan`]: a fresh run, or the resume of an interrupted one, with what it
//! refuses), the scheduler of the packings over the workers ([`schedule`]: the per-seed loop,
//! the state-file lifecycle, results.json) and the progress display on stderr ([`progress`]).
//! Every file name comes from results::per_packing. A caller (the CLI, a binding) describes the
//! series as a [`SeriesRequest`] and calls [`run`] (or [`SeriesRequest::prepare`] and
//! [`Plan::run`]); tests build a [`Plan`] from a [`Config`] directly.
//!
//! A state file exists while its packing is unfinished: written before the first iteration
//! (so that even a crash leaves something to start again from), rewritten at checkpoints and
//! when the packing stops unsaturated, removed once results.json records it saturated (which
//! is at most RESULTS_EVERY later: a crash in between resumes to the same packing).

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use crate::backend::{self, AtOnce, Backend, BackendKind, Devices};
use crate::config::Boundary;
use crate::engine::Config;
use crate::error::{short_number, Error, Result};
use crate::formats::PackingFormat;
use crate::kernel::PrecisionKind;
use crate::pipeline::PipelineKind;
use crate::results::SeriesSummary;
use crate::shape::Shape;
use crate::state::UntilSe;

pub mod lock;
pub mod plan;
mod progress;
pub mod schedule;

pub use plan::{Earlier, Plan};

/// Creates `dir` (and its parents) and proves it writable by creating and removing a probe
/// file: the one output-folder probe, so that a folder that cannot be written fails before any
/// work. The probe is created new (never opened if it exists) under a name of this process's,
/// so that a file of the user's is never the one removed.
pub fn prepare_folder(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for attempt in 0u32.. {
        let probe = dir.join(format!(
            ".polyrsa-write-test.{}.{attempt}",
            std::process::id()
        ));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&probe)
        {
            Ok(_) => return std::fs::remove_file(&probe),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 100 => {}
            Err(e) => return Err(e),
        }
    }
    unreachable!("the loop returns")
}

/// [`prepare_folder`] for an `--out` folder: a failure is bad input naming the flag.
pub fn prepare_out(dir: &Path) -> Result<()> {
    prepare_folder(dir)
        .map_err(|e| Error::Input(format!("--out {}: cannot write there: {e}", dir.display())))
}

/// The limits a resume applies afresh (`--max-iterations` counts the iterations before the
/// resume too; `--max-seconds` this invocation's seconds, over the whole series: once they
/// have passed, the packings in progress stop and no other starts).
#[derive(Clone, Copy, Debug, Default)]
pub struct Limits {
    pub max_iterations: Option<u64>,
    pub max_seconds: Option<f64>,
    /// a resume only: the voxel cap of the packings from now on, in place of the stored one
    /// (for when free memory no longer holds it; results.json records the change). A new
    /// series takes its cap from [`FreshSeries::voxel_cap`].
    pub voxel_cap: Option<u64>,
}

/// How [`Plan::run`] reports and what it writes beside the packings.
#[derive(Clone, Copy, Debug, Default)]
pub struct Options {
    /// every iteration's state in OUT/snapshots/ (results::per_packing's name)
    pub snapshots: bool,
    /// no progress line and no iteration lines on stderr
    pub quiet: bool,
    /// not even the line of each packing's end (`bench series`, whose own table says it)
    pub silent: bool,
    /// one line per finished iteration on stderr instead of the progress line
    pub log_iterations: bool,
    /// testing: act as if interrupted once this many iterations have finished in this call
    pub interrupt_after_iterations: Option<u64>,
    /// save the packing in progress to its state file this often (None: only at its start and
    /// when it stops), so a SIGKILL or a preemption loses at most this much work
    pub checkpoint_seconds: Option<f64>,
}

/// How a series ended.
#[derive(Clone, Debug)]
// (one per series: its size does not matter)
#[allow(clippy::large_enum_variant)]
pub enum End {
    /// every packing done, saturated or at a limit: the series as results.json records it
    Finished(SeriesSummary),
    /// interrupted; the state is saved for `--resume` (exit 130)
    Interrupted,
}

/// A whole `polyrsa run`: a new series or the resume of one, where its packings run, and how it
/// reports. [`run`] carries it out; `SeriesRequest::default()` is `polyrsa run` with no flags
/// (the thesis case, into `out/`).
#[derive(Clone, Debug)]
pub struct SeriesRequest {
    /// a new series, or the folder of an interrupted one to continue
    pub start: Start,
    /// where the kernels run; None: `auto` for a new series, the backend the packings started
    /// on for a resume
    pub backend: Option<BackendKind>,
    /// this many packings side by side on each device (each on its own backend: CPU ones share
    /// the cores, CUDA ones a GPU with a stream each); `Auto`: [`backend::auto_at_once`]
    pub packings_at_once: AtOnce,
    /// GPUs for the packings, one packing on each at a time (None: GPU 0 only)
    pub devices: Option<Devices>,
    /// stop a packing (unsaturated, its state saved) at this many iterations or seconds; a
    /// resume applies them afresh
    pub limits: Limits,
    /// the progress display, snapshots and checkpoints
    pub options: Options,
}

impl Default for SeriesRequest {
    fn default() -> Self {
        SeriesRequest {
            start: Start::Fresh(FreshSeries::default()),
            backend: None,
            packings_at_once: AtOnce::Auto,
            devices: None,
            limits: Limits::default(),
            options: Options {
                checkpoint_seconds: Some(DEFAULT_CHECKPOINT_SECONDS),
                ..Options::default()
            },
        }
    }
}

/// `--checkpoint-seconds`' default: a SIGKILL or a preemption loses at most 5 minutes of work.
pub const DEFAULT_CHECKPOINT_SECONDS: f64 = 300.0;

/// How a series starts.
#[derive(Clone, Debug)]
pub enum Start {
    /// a new series
    Fresh(FreshSeries),
    /// the interrupted (or limit-stopped) series in this folder, continued from its state files
    Resume(PathBuf),
}

/// A new series: the packings' configuration as asked for (`None`: polyrsa chooses, `auto`),
/// how many, and where they go. `FreshSeries::default()` is the thesis case: dimer x=0.5 on
/// 75x75 cells, seed 0, one packing, into `out/`.
#[derive(Clone, Debug)]
pub struct FreshSeries {
    pub shape: Shape,
    /// world size in cells (a box of CX x CY cells; `boundary` says what lies beyond it)
    pub world: (u32, u32),
    /// periodic (the default), free or wall (crate::config::Boundary)
    pub boundary: Boundary,
    /// cell side; None: the shape's enclosing diameter 2R (it must be at least that)
    pub cell_size: Option<f64>,
    /// K, candidates per iteration; None: auto (about one per cell, see Config::with_choices)
    pub added: Option<u32>,
    /// T, the rejected fraction above which voxels split (0 <= T < 1); None: auto
    pub threshold: Option<f64>,
    /// at most this many voxels; None: auto (what half the device's free memory holds)
    pub voxel_cap: Option<u64>,
    /// the first packing's seed; the others follow (seed, seed+1, ...)
    pub seed: u64,
    pub pipeline: PipelineKind,
    /// the kernels' arithmetic; None: the backend's choice (f64 on the CPU)
    pub precision: Option<PrecisionKind>,
    /// packings in the series (at least 1)
    pub collectors: u64,
    /// make only shard I of N (1-based) of the series' seeds; `merge` joins the shards
    pub shard: Option<(u64, u64)>,
    /// accuracy mode (`--until-se E`): packings in seed order until the standard error of
    /// theta over them (all saturated, at least 10) is at most E; `collectors` is then the
    /// upper bound (the CLI's default 100,000). Packings past the stopping seed are not kept,
    /// so the result does not depend on `--packings-at-once` or `--devices`
    pub until_se: Option<f64>,
    /// output folder: results.json, packing.csv (packing_SEED.csv for several), state files
    pub out: PathBuf,
    /// the formats each packing is written in (`--packing-format`: packing.csv, .npy, .xyz,
    /// .gsd side by side; src/formats.rs); the default csv alone. A resume keeps them
    pub packing_formats: Vec<PackingFormat>,
    /// remove an earlier run's files in `out` instead of refusing to start
    pub force: bool,
    /// replace a finished run in `out` (with a notice) instead of refusing to start: what the
    /// CLI asks where --out is not given, so that `polyrsa run` into its default folder works
    /// every time (an unfinished run there is still refused). The default, as `polyrsa run`
    /// with no flags; false refuses a finished run as `--out DIR` does
    pub replace_finished: bool,
}

impl Default for FreshSeries {
    fn default() -> Self {
        let config = Config::default();
        FreshSeries {
            shape: config.shape,
            world: (config.cells_x, config.cells_y),
            boundary: config.boundary,
            cell_size: None,
            added: None,
            threshold: None,
            voxel_cap: None,
            seed: 0,
            pipeline: config.pipeline,
            precision: None,
            collectors: 1,
            shard: None,
            until_se: None,
            out: PathBuf::from("out"),
            packing_formats: crate::formats::csv_only(),
            force: false,
            replace_finished: true,
        }
    }
}

impl FreshSeries {
    /// Accuracy mode as asked for, checked: a finite target above 0, no shard, an upper bound
    /// of at least [`UntilSe::LEAST`] packings.
    pub fn until_se(&self) -> Result<Option<UntilSe>> {
        let Some(target) = self.until_se else {
            return Ok(None);
        };
        if !(target.is_finite() && target > 0.0) {
            return Err(Error::Input(format!(
                "--until-se {}: the target standard error of theta must be a finite number \
                 above 0",
                short_number(target)
            )));
        }
        if self.shard.is_some() {
            return Err(Error::Input(
                "--until-se and --shard: accuracy mode decides how many packings to make in \
                 seed order, which shards of a series cannot; give one of them"
                    .into(),
            ));
        }
        if self.collectors < UntilSe::LEAST {
            return Err(Error::Input(format!(
                "--collectors {}: with --until-se it is the upper bound of the series, and the \
                 rule looks at no fewer than {} packings; give at least {} (or leave it out: \
                 {})",
                self.collectors,
                UntilSe::LEAST,
                UntilSe::LEAST,
                UntilSe::DEFAULT_UPPER_BOUND
            )));
        }
        Ok(Some(UntilSe {
            target,
            upper_bound: self.collectors,
        }))
    }

    /// The configuration of the series' first packing on `backend`, where each packing has
    /// `memory` bytes (its share of the free memory: it sizes the `auto` voxel cap); `backend`
    /// knows the `auto` precision. [`Plan::fresh`] validates it.
    pub fn config(&self, backend: &dyn Backend, limits: Limits, memory: u64) -> Config {
        let (cells_x, cells_y) = self.world;
        let mut config = Config {
            shape: self.shape.clone(),
            cells_x,
            cells_y,
            cell_size: self.cell_size,
            seed: self.seed,
            pipeline: self.pipeline,
            precision: self.precision.unwrap_or(backend.auto_precision()),
            boundary: self.boundary,
            max_iterations: limits.max_iterations,
            max_seconds: limits.max_seconds,
            ..Config::default()
        }
        .with_choices(self.added, self.threshold, self.voxel_cap, memory);
        if self.precision.is_none() {
            config.auto.push("precision".to_string());
        }
        config
    }
}

impl SeriesRequest {
    /// The output folder: the new series' `out`, or the folder resumed.
    pub fn out(&self) -> &Path {
        match &self.start {
            Start::Fresh(fresh) => &fresh.out,
            Start::Resume(dir) => dir,
        }
    }

    /// Checks the request, plans the series (every refusal of [`Plan::fresh`] and
    /// [`Plan::resume`], before any work) and opens its backends. None (after saying so on
    /// stderr) when a resume finds every packing saturated.
    pub fn prepare(&self) -> Result<Option<Prepared>> {
        if let Some(seconds) = self.options.checkpoint_seconds {
            // a Duration holds at most 2^64 s (about 1.8e19): a longer one would panic later
            if std::time::Duration::try_from_secs_f64(seconds).is_err() {
                return Err(Error::Input(format!(
                    "--checkpoint-seconds: {} must be a number of seconds from 0 to 1.8e19",
                    short_number(seconds)
                )));
            }
        }
        let (plan, backend) = match &self.start {
            Start::Resume(dir) => {
                let Some(plan) = Plan::resume(dir, self.limits)? else {
                    return Ok(None);
                };
                // a resume keeps the backend the packings ran on unless told otherwise
                let backend = select_backend(self.backend.unwrap_or(plan.started_on()))?;
                (plan, backend)
            }
            Start::Fresh(fresh) => {
                let until_se = fresh.until_se()?;
                // the `auto` voxel cap depends on the memory of the device in use; its warnings
                // (no GPU: the CPU emulation) wait until the request has passed its checks, so
                // that a usage error comes first and alone
                let mut warnings = Vec::new();
                let backend =
                    backend::select(self.backend.unwrap_or(BackendKind::Auto), &mut |w| {
                        warnings.push(w.to_string())
                    })?;
                let (collectors, seed_offset, shard) = match fresh.shard {
                    Some((index, count)) => {
                        let (offset, share) =
                            crate::merge::shard_seeds(fresh.collectors, index, count)?;
                        let shard = crate::results::ShardRecord {
                            index,
                            count,
                            series_first_seed: fresh.seed,
                            series_collectors: fresh.collectors,
                        };
                        (share, offset, Some(shard))
                    }
                    None => (fresh.collectors, 0, None),
                };
                let seed = fresh.seed.checked_add(seed_offset).ok_or_else(|| {
                    Error::Input(format!("--seed {}: too large for --shard", fresh.seed))
                })?;
                // the packings side by side share the device's free memory (and the auto cap
                // that half of it makes)
                let memory = backend.free_memory().unwrap_or(1 << 30);
                let cells = u64::from(fresh.world.0) * u64::from(fresh.world.1);
                let at_once =
                    self.packings_at_once
                        .resolve(backend.as_ref(), cells, collectors, memory);
                let share = memory / at_once as u64;
                let config = Config {
                    seed,
                    ..fresh.config(backend.as_ref(), self.limits, share)
                };
                // the backends before the folder: a refused run leaves no new --out behind
                let workers = backend::workers(backend, at_once, self.devices.as_ref())?;
                let earlier = match (fresh.force, fresh.replace_finished) {
                    (true, _) => Earlier::Remove,
                    (false, true) => Earlier::ReplaceFinished,
                    (false, false) => Earlier::Refuse,
                };
                let formats = crate::formats::normalise(&fresh.packing_formats)?;
                let mut plan = Plan::fresh_in(config, collectors, &fresh.out, earlier, &formats)?;
                plan.shard = shard;
                if let Some(until_se) = until_se {
                    plan.until_se = Some(until_se);
                    plan.save_series()?;
                }
                for warning in warnings {
                    tell!("warning: {warning}");
                }
                plan.note_csv_size();
                return Ok(Some(Prepared { plan, workers }));
            }
        };
        let cells = u64::from(plan.base.cells_x) * u64::from(plan.base.cells_y);
        let memory = backend.free_memory().unwrap_or(1 << 30);
        let at_once =
            self.packings_at_once
                .resolve(backend.as_ref(), cells, plan.series.collectors, memory);
        let workers = backend::workers(backend, at_once, self.devices.as_ref())?;
        plan.note_csv_size();
        Ok(Some(Prepared { plan, workers }))
    }
}

/// A planned series and the backends its packings run on ([`SeriesRequest::prepare`]).
pub struct Prepared {
    pub plan: Plan,
    /// one packing runs on each at a time
    pub workers: Vec<Box<dyn Backend>>,
}

/// Carries out `request`: plans the series, makes its packings and writes its files. Stops
/// after the packings in progress once `interrupt` is set (a signal handler's flag). None when
/// a resume found nothing left to do.
pub fn run(request: &SeriesRequest, interrupt: &Arc<AtomicBool>) -> Result<Option<End>> {
    let Some(Prepared { plan, mut workers }) = request.prepare()? else {
        return Ok(None);
    };
    plan.run(&mut workers, &request.options, interrupt)
        .map(Some)
}

/// The backend of `kind`, its warnings (e.g. no GPU: the CPU emulation) on stderr.
pub fn select_backend(kind: BackendKind) -> Result<Box<dyn Backend>> {
    backend::select(kind, &mut |warning| tell!("warning: {warning}"))
}

/// The line `run` prints on stdout at the end: theta mean +- standard error over the saturated
/// packings, and whether that is final (every packing saturated) or not.
pub fn verdict(series: &SeriesSummary, out: &Path) -> String {
    let theta = match series.theta {
        Some(t) => match t.se {
            Some(se) => format!("theta = {:.6} +- {se:.6} (standard error)", t.mean),
            None => format!("theta = {:.6}", t.mean),
        },
        None => "theta: none (no saturated packing)".to_string(),
    };
    let plural = |n: u64| if n == 1 { "" } else { "s" };
    if series.complete() {
        let n = series.packings;
        let accuracy = match series.until_se {
            None => String::new(),
            Some(u) if u.reached => format!(
                "; --until-se {}: reached (standard error at most the target)",
                u.target
            ),
            Some(u) => format!(
                "; --until-se {}: NOT reached: the upper bound of {} packings (--collectors) \
                 was hit first",
                u.target, u.upper_bound
            ),
        };
        format!("{theta}, {n} packing{}, all saturated{accuracy}", plural(n))
    } else {
        // --until-se: `collectors` is the upper bound, not a count of packings; speak of those
        // made so far
        let (saturated, all, so_far) = match series.until_se {
            Some(_) => (series.saturated, series.packings, " made so far"),
            None => (series.saturated, series.collectors, ""),
        };
        let which = match (saturated, all) {
            (0, 1) => format!("the packing{so_far} is not saturated"),
            (0, _) => format!("none of the {all} packings{so_far} is saturated"),
            (1, _) => format!("from the 1 saturated packing of {all}{so_far}"),
            _ => format!("from the {saturated} saturated packings of {all}{so_far}"),
        };
        let missing = match saturated {
            0 => String::new(),
            _ => format!(", {} not saturated", all - saturated),
        };
        // "theta: none" needs no "(no saturated packing)" before saying which are not
        let theta = if saturated == 0 {
            "theta: none".to_string()
        } else {
            theta
        };
        let accuracy = match series.until_se {
            None => String::new(),
            Some(u) => format!(
                "; --until-se {}: not reached yet (the series is unfinished)",
                u.target
            ),
        };
        format!(
            "{theta}, {which}: NOT FINAL{missing} (continue with: polyrsa run --resume {}){accuracy}",
            out.display()
        )
    }
}
