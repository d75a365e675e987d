//! `polyrsa run`'s series of packings (`--collectors N --seed S`: seeds S..S+N-1): the plan (a
//! fresh run, or the resume of an interrupted one, with what it refuses), the per-seed loop, the
//! state-file lifecycle, the series statistics in results.json and on stdout. Every file name
//! comes from results::per_packing. The CLI (src/main.rs) turns flags into a [`Config`] and calls
//! [`Plan::fresh`] or [`Plan::resume`], then [`Plan::run`].
//!
//! A state file exists while its packing is unfinished: written before the first iteration
//! (so that even a crash leaves something to start again from), rewritten at checkpoints and
//! when the packing stops unsaturated, removed once results.json records it saturated (which
//! is at most RESULTS_EVERY later: a crash in between resumes to the same packing).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use indicatif::{ProgressBar, ProgressStyle};

use crate::backend::{Backend, BackendKind};
use crate::engine::{self, Config, StopReason};
use crate::error::{Error, Result};
use crate::memory;
use crate::pictures::snapshot;
use crate::results::{self, ResultsFile, RunRecord, SeriesSummary};
use crate::state::{self, SavedPacking, Series};

/// Creates `dir` (and its parents) and proves it writable by writing and removing a probe file:
/// the one output-folder probe, so that a folder that cannot be written fails before any work.
pub fn prepare_folder(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let probe = dir.join(".polyrsa-write-test");
    std::fs::write(&probe, b"")?;
    std::fs::remove_file(&probe)
}

/// [`prepare_folder`] for an `--out` folder: a failure is bad input naming the flag.
pub fn prepare_out(dir: &Path) -> Result<()> {
    prepare_folder(dir)
        .map_err(|e| Error::Input(format!("--out {}: cannot write there: {e}", dir.display())))
}

/// The limits a resume applies afresh (`--max-iterations` counts the iterations before the
/// resume too; `--max-seconds` this invocation's seconds).
#[derive(Clone, Copy, Debug, Default)]
pub struct Limits {
    pub max_iterations: Option<u64>,
    pub max_seconds: Option<f64>,
}

/// How [`Plan::run`] reports and what it writes beside the packings.
#[derive(Clone, Copy, Debug, Default)]
pub struct Options {
    /// every iteration's state in OUT/snapshots/ (results::per_packing's name)
    pub snapshots: bool,
    /// no progress line and no iteration lines on stderr
    pub quiet: bool,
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
pub enum End {
    /// every packing done, saturated or at a limit: the series as results.json records it
    Finished(SeriesSummary),
    /// interrupted; the state is saved for `--resume` (exit 130)
    Interrupted,
}

/// What a `run` works through: the series of packings, where it writes, and what is already
/// there from an earlier, interrupted invocation.
pub struct Plan {
    base: Config,
    series: Series,
    out: PathBuf,
    /// results.json's runs by seed (from the interrupted run being resumed)
    records: BTreeMap<u64, RunRecord>,
    /// unfinished packings by seed
    saved: BTreeMap<u64, SavedPacking>,
}

impl Plan {
    /// A new series of `collectors` packings of `base` (seeds from `base.seed`) into `out`.
    /// Refuses (bad input) an invalid configuration, an `out` that cannot be written, one that
    /// holds another run's files (unless `force`, which removes them first) and a packing that
    /// cannot fit in this host's memory.
    pub fn fresh(base: Config, collectors: u64, out: &Path, force: bool) -> Result<Plan> {
        base.validate()?;
        if collectors == 0 {
            return Err(Error::Input("--collectors: must be at least 1".into()));
        }
        prepare_out(out)?;
        let earlier = results::run_files(out)?;
        if !earlier.is_empty() {
            let names: Vec<String> = earlier
                .iter()
                .take(4)
                .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .collect();
            let more = if earlier.len() > 4 { ", ..." } else { "" };
            if !force {
                return Err(Error::Input(format!(
                    "--out {}: holds the files of another run ({}{more}); continue that run \
                     with --resume {}, or pass --force to remove them and start afresh",
                    out.display(),
                    names.join(", "),
                    out.display()
                )));
            }
            for path in &earlier {
                let removed = match path.is_dir() {
                    true => std::fs::remove_dir_all(path),
                    false => std::fs::remove_file(path),
                };
                removed.map_err(|e| {
                    Error::Input(format!("--force: cannot remove {}: {e}", path.display()))
                })?;
            }
        }
        let plan = Plan {
            series: Series {
                first_seed: base.seed,
                collectors,
            },
            base,
            out: out.to_path_buf(),
            records: BTreeMap::new(),
            saved: BTreeMap::new(),
        };
        plan.check_memory()?;
        Ok(plan)
    }

    /// The interrupted (or limit-stopped) series in `dir`, from its state files and
    /// results.json, with `limits` applied afresh. None (after saying so on stderr) when every
    /// packing there is saturated. Refuses state files of different runs, a packing file with
    /// neither a state file nor a record, and a packing that cannot fit in this host's memory.
    pub fn resume(dir: &Path, limits: Limits) -> Result<Option<Plan>> {
        if !dir.is_dir() {
            return Err(Error::Input(format!(
                "--resume {}: not a folder written by `polyrsa run`",
                dir.display()
            )));
        }
        let results_path = dir.join("results.json");
        let records: BTreeMap<u64, RunRecord> = if results_path.exists() {
            results::read_results(&results_path)?
                .runs
                .into_iter()
                .enumerate()
                .map(|(i, run)| (run.configuration.seed.unwrap_or(i as u64), run))
                .collect()
        } else {
            BTreeMap::new()
        };
        let files = state::state_files(dir)?;
        if files.is_empty() {
            if !records.is_empty() && records.values().all(|r| r.summary.saturated == Some(true)) {
                tell!(
                    "--resume {}: every packing there is saturated; nothing to resume",
                    dir.display()
                );
                return Ok(None);
            }
            return Err(Error::Input(format!(
                "--resume {}: no state file (state.bin or state_SEED.bin) to resume from",
                dir.display()
            )));
        }
        let mut saved = BTreeMap::new();
        let mut first: Option<(PathBuf, Config, Series)> = None;
        for file in files {
            let packing = state::read_state(&file)?;
            if let Some((first_file, config, series)) = &first {
                let same = Config {
                    seed: config.seed,
                    ..packing.config.clone()
                };
                if packing.series != *series || !same_config(&same, config) {
                    return Err(Error::Input(format!(
                        "--resume {}: {} and {} belong to different runs",
                        dir.display(),
                        first_file.display(),
                        file.display()
                    )));
                }
            } else {
                first = Some((file.clone(), packing.config.clone(), packing.series));
            }
            saved.insert(packing.config.seed, packing);
        }
        let (_, config, series) = first.expect("at least one state file");
        for seed in series.seeds() {
            let packing = results::per_packing(dir, "packing", ".csv", series.collectors, seed);
            if !saved.contains_key(&seed) && !records.contains_key(&seed) && packing.exists() {
                // without its record there is no telling whether it is finished: never
                // overwrite it
                return Err(Error::Input(format!(
                    "--resume {}: {} has neither a state file nor a record in results.json; \
                     move it away (or restore results.json) and resume again",
                    dir.display(),
                    packing.display()
                )));
            }
        }
        let base = Config {
            seed: series.first_seed,
            max_iterations: limits.max_iterations,
            max_seconds: limits.max_seconds,
            ..config
        };
        base.validate()?;
        let plan = Plan {
            base,
            series,
            out: dir.to_path_buf(),
            records,
            saved,
        };
        if let Some(limit) = limits.max_iterations {
            if plan
                .saved
                .values()
                .any(|s| s.outcome.iterations.len() as u64 >= limit)
            {
                tell!(
                    "note: --max-iterations {limit} counts the iterations made before the resume \
                     too"
                );
            }
        }
        plan.check_memory()?;
        Ok(Some(plan))
    }

    /// Before any work: a packing that cannot fit in memory says so now, not hours from now.
    fn check_memory(&self) -> Result<()> {
        memory::check_host(&self.base)
    }

    /// The configuration of the series' packings (the first seed's).
    pub fn config(&self) -> &Config {
        &self.base
    }

    pub fn series(&self) -> Series {
        self.series
    }

    /// The output folder.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// The backend the saved packings ran on, which a resume keeps unless told otherwise
    /// (`Auto` for a fresh series or an unknown backend).
    pub fn started_on(&self) -> BackendKind {
        match self.saved.values().next().map(|s| s.backend.as_str()) {
            Some("cpu") => BackendKind::Cpu,
            Some("cuda") => BackendKind::Cuda,
            _ => BackendKind::Auto,
        }
    }

    /// Makes every packing of the series that is not finished yet, in seed order, writing its
    /// packing file, results.json after each and the state files as the module header says.
    /// Stops after the packing in progress once `interrupt` is set. With several `workers`
    /// (backends: CPU ones whose kernels share the cores, or one per GPU of `--devices`), that
    /// many packings run side by side, one on each: each packing depends only on its seed, so
    /// the files are the same as one at a time. A packing that fails on its worker (a lost
    /// device, a failed launch) ends the series with that error only once the others of its
    /// batch are done and recorded.
    pub fn run(
        mut self,
        workers: &mut [Box<dyn Backend>],
        options: &Options,
        interrupt: &Arc<AtomicBool>,
    ) -> Result<End> {
        if options.interrupt_after_iterations == Some(0) {
            interrupt.store(true, Ordering::SeqCst);
        }
        let bar = progress_bar(options.quiet || options.log_iterations);
        let mut pending = Vec::new();
        for (collector, seed) in self.series.seeds().enumerate() {
            if self
                .records
                .get(&seed)
                .is_some_and(|r| r.summary.saturated == Some(true))
            {
                // finished earlier: its packing file is never rewritten
                let state_path = state::state_path(&self.out, &self.series, seed);
                if state_path.exists() {
                    let _ = std::fs::remove_file(&state_path);
                }
                continue;
            }
            pending.push((collector, seed));
        }
        if workers.is_empty() {
            return Err(Error::Runtime("a series needs at least one backend".into()));
        }
        let at_once = workers.len();
        let iterations_here = AtomicU64::new(0);
        // state files of saturated packings not yet in results.json, and when it was written
        let mut unrecorded = Vec::new();
        let mut last_written = std::time::Instant::now();
        let mut interrupted = false;
        for batch in pending.chunks(at_once) {
            if interrupted {
                break;
            }
            let jobs: Vec<(usize, u64, Option<SavedPacking>)> = batch
                .iter()
                .map(|&(collector, seed)| (collector, seed, self.saved.remove(&seed)))
                .collect();
            let this = &self;
            let (bar, counter) = (&bar, &iterations_here);
            let made: Vec<Result<(u64, RunRecord, StopReason)>> = if jobs.len() == 1 {
                let (collector, seed, saved) = jobs.into_iter().next().expect("one job");
                vec![this.make_packing(
                    collector,
                    seed,
                    saved,
                    workers[0].as_mut(),
                    options,
                    interrupt,
                    bar,
                    counter,
                )]
            } else {
                std::thread::scope(|scope| {
                    let handles: Vec<_> = jobs
                        .into_iter()
                        .zip(workers.iter_mut())
                        .map(|((collector, seed, saved), worker)| {
                            scope.spawn(move || {
                                this.make_packing(
                                    collector,
                                    seed,
                                    saved,
                                    worker.as_mut(),
                                    options,
                                    interrupt,
                                    bar,
                                    counter,
                                )
                            })
                        })
                        .collect();
                    handles
                        .into_iter()
                        .map(|h| {
                            h.join().unwrap_or_else(|_| {
                                Err(Error::Runtime("a packing's worker thread panicked".into()))
                            })
                        })
                        .collect()
                })
            };
            let mut failure = None;
            for result in made {
                match result {
                    Ok((seed, record, stop)) => {
                        if stop == StopReason::Saturated {
                            unrecorded.push(state::state_path(&self.out, &self.series, seed));
                        }
                        self.records.insert(seed, record);
                        interrupted |= stop == StopReason::Interrupted;
                    }
                    Err(error) => failure = failure.or(Some(error)),
                }
            }
            // the other workers' packings of the batch count: recorded before the error ends it
            if let Some(error) = failure {
                bar.finish_and_clear();
                self.record(&mut unrecorded)?;
                return Err(error);
            }
            // (an interrupted batch ends the loop, whose end writes)
            if !interrupted && last_written.elapsed() >= RESULTS_EVERY {
                self.record(&mut unrecorded)?;
                last_written = std::time::Instant::now();
            }
        }
        let summary = self.record(&mut unrecorded)?;
        bar.finish_and_clear();
        if interrupted {
            tell!(
                "interrupted: results so far in {}; continue with: polyrsa run --resume {}",
                self.out.display(),
                self.out.display()
            );
            return Ok(End::Interrupted);
        }
        if self
            .records
            .values()
            .any(|r| r.summary.saturated != Some(true))
        {
            tell!(
                "not every packing is saturated; continue with: polyrsa run --resume {}",
                self.out.display()
            );
        }
        Ok(End::Finished(summary))
    }

    /// Writes results.json, then removes the state files of the saturated packings it now
    /// records (in that order: a crash between the two leaves a state that resumes to the
    /// same packing, never a finished packing without its record).
    fn record(&self, unrecorded: &mut Vec<PathBuf>) -> Result<SeriesSummary> {
        let summary = self.write_results()?;
        crate::trace("files written");
        for state_path in unrecorded.drain(..) {
            std::fs::remove_file(&state_path).map_err(|e| {
                Error::Runtime(format!("could not remove {}: {e}", state_path.display()))
            })?;
        }
        Ok(summary)
    }

    /// One packing of the series, to saturation, a limit or an interruption: its packing file
    /// and (unless saturated) its state file written, its record returned for results.json.
    #[allow(clippy::too_many_arguments)]
    fn make_packing(
        &self,
        collector: usize,
        seed: u64,
        saved: Option<SavedPacking>,
        backend: &mut dyn Backend,
        options: &Options,
        interrupt: &Arc<AtomicBool>,
        bar: &ProgressBar,
        iterations_here: &AtomicU64,
    ) -> Result<(u64, RunRecord, StopReason)> {
        let collectors = self.series.collectors;
        let state_path = state::state_path(&self.out, &self.series, seed);
        let config = Config {
            seed,
            ..self.base.clone()
        };
        let label = if collectors > 1 {
            format!("packing {}/{} ", collector + 1, collectors)
        } else {
            String::new()
        };
        let mut snapshots = match options.snapshots {
            true => Some(snapshot::SnapshotWriter::create(&snapshot::snapshot_dir(
                &self.out,
                collectors,
                config.seed,
            ))?),
            false => None,
        };
        let packing = match saved {
            Some(saved) => engine::Packing::from_outcome(&config, saved.outcome, backend)?,
            None => match engine::Packing::new(&config, backend) {
                Ok(packing) => {
                    // so that even a crash (no chance to save) leaves a state to start again from
                    let start = packing.starting_outcome();
                    state::write_start(&state_path, &config, &self.series, &start)?;
                    packing
                }
                Err(Error::Runtime(message)) => {
                    // the device failed before the packing began: its starting state (the same
                    // on every backend) goes to disk all the same, so that --resume makes it
                    let mut cpu = crate::backend::cpu::CpuBackend::new();
                    let start = engine::Packing::new(&config, &mut cpu)?.starting_outcome();
                    state::write_start(&state_path, &config, &self.series, &start)?;
                    return Err(Error::Runtime(format!(
                        "seed {seed}: {message}\nthe packing did not start; its starting state is \
                         in {}: continue with polyrsa run --resume {} --backend cuda (or cpu)",
                        state_path.display(),
                        self.out.display()
                    )));
                }
                Err(other) => return Err(other),
            },
        };
        let resumed_at = packing.iteration();
        if resumed_at > 0 {
            bar.suspend(|| tell!("{label}seed {seed}: resuming at iteration {resumed_at}"));
        }
        let packing = packing.with_detail(snapshots.is_some());
        let mut save = |outcome: &engine::Outcome| {
            state::write_state(&state_path, &config, &self.series, outcome)
        };
        let checkpoint = options
            .checkpoint_seconds
            .map(|seconds| engine::Checkpoint {
                every: std::time::Duration::from_secs_f64(seconds),
                save: &mut save,
            });
        let observe = &mut |view: &engine::IterationView| {
            if let Some(writer) = snapshots.as_mut() {
                writer.observe(view);
            }
            let d = &view.record.data;
            if options.log_iterations && !options.quiet {
                tell!(
                    "{label}seed {seed}: iteration {} done: shapes {} voxels {} density {:.5}",
                    view.iteration,
                    d.fig_num,
                    d.voxel_num,
                    d.density
                );
            }
            bar.set_message(format!(
                "{label}shapes {} voxels {} density {:.5}",
                d.fig_num, d.voxel_num, d.density
            ));
            bar.tick();
            let done = iterations_here.fetch_add(1, Ordering::SeqCst) + 1;
            if options
                .interrupt_after_iterations
                .is_some_and(|n| done >= n)
            {
                interrupt.store(true, Ordering::SeqCst);
            }
        };
        let outcome = packing
            .run_with_checkpoints(Some(interrupt), observe, checkpoint)
            .map_err(|e| match e {
                // a device fault or a failed write mid-packing: the last checkpoint is on disk
                Error::Runtime(message) => Error::Runtime(format!(
                    "seed {seed}: {message}\nthe packing's last checkpoint is in {}: continue \
                     with polyrsa run --resume {} (add --backend cpu to go on without the GPU)",
                    state_path.display(),
                    self.out.display()
                )),
                other => other,
            })?;
        if let Some(writer) = snapshots {
            writer.finish()?;
        }
        let record = RunRecord::new(&config, &outcome);
        let packing_path = results::per_packing(&self.out, "packing", ".csv", collectors, seed);
        results::write_packing(&packing_path, &outcome.figures, &outcome.times)?;
        let s = &record.summary;
        let status = match outcome.stop {
            StopReason::Saturated => "saturated".to_string(),
            stop => format!(
                "NOT saturated ({}); state saved in {}",
                stop.describe(),
                state_path.display()
            ),
        };
        bar.suspend(|| {
            tell!(
                "{label}seed {seed}: {} shapes, density {:.6}, {} iterations, {:.3} s, {status}",
                s.fig_num,
                s.density,
                outcome.iterations.len(),
                s.total_time,
            )
        });
        // order matters for a crash between two writes: the state before the results that
        // point to it, the results before the state of a finished packing goes
        if !outcome.saturated() {
            state::write_state(&state_path, &config, &self.series, &outcome)?;
        }
        Ok((seed, record, outcome.stop))
    }

    /// Writes results.json: the records of the series' seeds in seed order and its summary.
    fn write_results(&self) -> Result<SeriesSummary> {
        let runs: Vec<RunRecord> = self
            .series
            .seeds()
            .filter_map(|s| self.records.get(&s).cloned())
            .collect();
        let series = SeriesSummary::of(self.series.first_seed, self.series.collectors, &runs);
        let results = ResultsFile {
            runs,
            series: Some(series.clone()),
        };
        results::write_results(&self.out.join("results.json"), &results)?;
        Ok(series)
    }
}

/// results.json is rewritten whole (the runs and the series summary), so a long series of
/// small packings writes it at most this often, not after every packing (which took time
/// quadratic in the series' length), and always at the end and on an interruption.
const RESULTS_EVERY: std::time::Duration = std::time::Duration::from_secs(2);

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
        format!("{theta}, {n} packing{}, all saturated", plural(n))
    } else {
        format!(
            "{theta}, from the {} saturated of {} packing{}: NOT FINAL, {} not saturated \
             (continue with: polyrsa run --resume {})",
            series.saturated,
            series.collectors,
            plural(series.collectors),
            series.collectors - series.saturated,
            out.display()
        )
    }
}

/// Do two state files' configurations describe the same packings (the limits aside)?
fn same_config(a: &Config, b: &Config) -> bool {
    a.shape == b.shape
        && (a.cells_x, a.cells_y, a.added, a.voxel_cap, a.seed)
            == (b.cells_x, b.cells_y, b.added, b.voxel_cap, b.seed)
        && a.cell_size.map(f64::to_bits) == b.cell_size.map(f64::to_bits)
        && a.threshold.to_bits() == b.threshold.to_bits()
}

fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}").expect("valid template"),
    );
    bar
}
