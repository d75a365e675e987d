//! The scheduler of a series' packings: the packings not finished yet, in seed order, handed to
//! the workers (backends) side by side as each gets free, each packing's files and state file,
//! and results.json written as the series goes (see the module header of [`super`]).

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use super::progress::Progress;
use super::{End, Options, Plan};
use crate::backend::Backend;
use crate::engine::{self, Config, StopReason};
use crate::error::{Error, Result};
use crate::pictures::snapshot;
use crate::results::{self, ResultsFile, RunRecord, SeriesSummary, Statistics, UntilSeRecord};
use crate::state::{self, SavedPacking, UntilSe};

/// results.json is rewritten whole (the runs and the series summary), so a long series of
/// small packings writes it at most this often, not after every packing (which took time
/// quadratic in the series' length), and always at the end and on an interruption.
const RESULTS_EVERY: Duration = Duration::from_secs(2);

/// The least --max-seconds a packing is given when the invocation's time is (nearly) up: the
/// engine takes only positive limits, and stops such a packing before its next iteration.
const LEAST_SECONDS: f64 = 1e-9;

/// One packing to make: its place in the series, its seed, and its saved state (a resume).
type Job = (u64, u64, Option<SavedPacking>);

/// A packing a worker made, on its way to the calling thread, which writes its files
/// ([`Plan::keep`]) while the worker goes on with the next seed.
struct Made {
    seed: u64,
    /// "packing I/N " in a series of several, for the progress lines
    label: String,
    config: Config,
    record: RunRecord,
    outcome: engine::Outcome,
    /// when the worker was done with it
    finished: Instant,
}

/// Where a series' time went in one invocation ([`Plan::run_timed`]), in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SeriesTimes {
    /// from the start until the last packing was made (its files not yet written)
    pub packings: f64,
    /// writing packing files, state files and results.json, beside the packings
    pub files: f64,
    /// from the start until every file was written
    pub total: f64,
}

/// The packings of the series still to make, in seed order, handed out one at a time to
/// whichever worker is free: a packing that ends early frees its worker for the next seed.
struct Queue {
    /// the series' places (seed - first seed) not handed out yet: a series may have 2^64 - 1
    /// of them, so nothing per packing is allocated up front
    places: std::ops::Range<u64>,
    /// the unfinished packings' states, by seed
    saved: BTreeMap<u64, SavedPacking>,
}

impl Queue {
    /// The next packing to make, skipping those finished earlier (whose leftover state file
    /// goes: their packing file is never rewritten).
    fn next_job(&mut self, plan: &Plan) -> Option<Job> {
        for place in self.places.by_ref() {
            let seed = plan.series.first_seed.wrapping_add(place);
            if plan.finished_earlier(seed) {
                let state_path = state::state_path(&plan.out, &plan.series, seed);
                if state_path.exists() {
                    let _ = std::fs::remove_file(&state_path);
                }
                continue;
            }
            return Some((place, seed, self.saved.remove(&seed)));
        }
        None
    }

    /// Whether a packing is left to make.
    fn has_more(&self, plan: &Plan) -> bool {
        self.places
            .clone()
            .any(|place| !plan.finished_earlier(plan.series.first_seed.wrapping_add(place)))
    }
}

/// What the calling thread kept of a packing, for accuracy mode's rule.
#[derive(Clone, Copy)]
struct Kept {
    reason: StopReason,
    density: f64,
}

/// Accuracy mode (`run --until-se E`) on the calling thread: the packings kept in seed order
/// (one that comes before an earlier seed's waits for it), and the rule, applied after each
/// one kept over the series' places 0..next (earlier invocations' records included), so that
/// the stopping count depends on the packings alone, never on how many ran side by side.
struct InOrder {
    target: f64,
    /// the next place of the series to keep
    next: u64,
    /// packings back before an earlier seed's, by place
    waiting: BTreeMap<u64, (u64, Result<Made>)>,
    /// the densities of places 0..next while every one is saturated
    densities: Vec<f64>,
    /// one of places 0..next is not saturated (a limit, an interruption, a failure): the rule
    /// cannot be applied past it in this invocation
    broken: bool,
    /// Welford's running mean and sum of squared deviations of `densities`: the exact
    /// evaluation (results::Statistics, as results.json's) runs only near the target
    mean: f64,
    squares: f64,
    /// the stopping count, once the rule is met
    reached: Option<u64>,
}

impl InOrder {
    fn new(target: f64) -> Self {
        InOrder {
            target,
            next: 0,
            waiting: BTreeMap::new(),
            densities: Vec::new(),
            broken: false,
            mean: 0.0,
            squares: 0.0,
            reached: None,
        }
    }

    /// Goes past the places whose packings results.json records saturated already.
    fn advance_earlier(&mut self, plan: &Plan) {
        while self.reached.is_none() && self.next < plan.series.collectors {
            let seed = plan.series.first_seed.wrapping_add(self.next);
            if !plan.finished_earlier(seed) {
                break;
            }
            self.push(plan.records.get(&seed).map(|r| Kept {
                reason: StopReason::Saturated,
                density: r.summary.density,
            }));
        }
    }

    /// The packing of place `next` kept: saturated with its density, or not (None).
    fn push(&mut self, kept: Option<Kept>) {
        self.next += 1;
        let Some(density) = kept.map(|k| k.density).filter(|_| !self.broken) else {
            self.broken = true;
            return;
        };
        self.densities.push(density);
        let n = self.densities.len() as f64;
        let delta = density - self.mean;
        self.mean += delta / n;
        self.squares += delta * (density - self.mean);
        if (self.densities.len() as u64) < UntilSe::LEAST {
            return;
        }
        let estimate = (self.squares / (n - 1.0)).sqrt() / n.sqrt();
        if estimate > self.target * (1.0 + 1e-6) {
            return;
        }
        let se = Statistics::of(&self.densities).and_then(|s| s.se);
        if se.is_some_and(|se| se <= self.target) {
            self.reached = Some(self.next);
        }
    }
}

impl Plan {
    /// Makes every packing of the series that is not finished yet, in seed order, writing its
    /// packing file, results.json as it goes and the state files as the module header says.
    /// Stops the packings in progress once `interrupt` is set (saving them, within about a
    /// second). With several `workers` (backends: CPU ones whose kernels share the cores, CUDA
    /// ones with a stream each on one GPU, or one per GPU of `--devices`), that many packings
    /// run side by side, each worker taking the next seed as soon as its packing ends: each
    /// packing depends only on its seed, so the files are the same as one at a time. A packing
    /// that fails on its worker (a lost device, a failed launch) ends the series with that
    /// error once the packings still running are done and recorded; none starts after it.
    pub fn run(
        self,
        workers: &mut [Box<dyn Backend>],
        options: &Options,
        interrupt: &Arc<AtomicBool>,
    ) -> Result<End> {
        self.run_timed(workers, options, interrupt)
            .map(|(end, _)| end)
    }

    /// [`Plan::run`], and where its time went: the packings are made on the workers' threads
    /// while the calling thread writes their files.
    pub fn run_timed(
        mut self,
        workers: &mut [Box<dyn Backend>],
        options: &Options,
        interrupt: &Arc<AtomicBool>,
    ) -> Result<(End, SeriesTimes)> {
        let started = Instant::now();
        if options.interrupt_after_iterations == Some(0) {
            interrupt.store(true, Ordering::SeqCst);
        }
        if workers.is_empty() {
            return Err(Error::Failed("a series needs at least one backend".into()));
        }
        // --max-seconds bounds this invocation, not each packing: each packing gets what is
        // left of it, and none starts once it has passed but each worker's first (a limit too
        // large for an Instant is no deadline: each packing keeps it)
        let deadline = self
            .base
            .max_seconds
            .and_then(|seconds| Duration::try_from_secs_f64(seconds).ok())
            .and_then(|limit| Instant::now().checked_add(limit));
        let progress = Progress::new(options);
        let iterations_here = AtomicU64::new(0);
        let queue = Mutex::new(Queue {
            places: 0..self.series.collectors,
            saved: std::mem::take(&mut self.saved),
        });
        // set by a failure or an interruption: no worker starts another packing
        let stop = AtomicBool::new(false);
        let out_of_time = AtomicBool::new(false);
        // the packings made in this invocation (saturated or not), and the state files of the
        // saturated ones not yet in results.json
        let mut made = BTreeMap::new();
        let mut unrecorded = Vec::new();
        let mut last_written = Instant::now();
        let mut interrupted = false;
        let mut failure = None;
        let (mut files, mut last_made) = (Duration::ZERO, started);
        // accuracy mode: the packings kept in seed order and the rule; those made past the
        // stopping seed, not kept. The records of earlier invocations count first: a series
        // whose target they already reach starts no packing
        let mut order = self.until_se.map(|until| InOrder::new(until.target));
        let mut discarded = Vec::new();
        if let Some(order) = order.as_mut() {
            order.advance_earlier(&self);
            if order.reached.is_some() {
                stop.store(true, Ordering::SeqCst);
            }
        }
        let this = &self;
        let (progress, counter) = (&progress, &iterations_here);
        let written = std::thread::scope(|scope| -> Result<()> {
            // a worker waits when the files of as many packings as there are workers are still
            // to be written: the packings in memory stay bounded
            let (sender, receiver) = mpsc::sync_channel::<(u64, Result<Made>)>(workers.len());
            for worker in workers.iter_mut() {
                let sender = sender.clone();
                let (queue, stop, out_of_time) = (&queue, &stop, &out_of_time);
                scope.spawn(move || {
                    let mut first = true;
                    while !stop.load(Ordering::SeqCst) {
                        let job = {
                            let mut queue = queue.lock().unwrap_or_else(PoisonError::into_inner);
                            if !first && deadline.is_some_and(|d| Instant::now() >= d) {
                                if queue.has_more(this) {
                                    out_of_time.store(true, Ordering::SeqCst);
                                }
                                break;
                            }
                            queue.next_job(this)
                        };
                        let Some((place, seed, saved)) = job else {
                            break;
                        };
                        first = false;
                        let max_seconds = match deadline {
                            Some(d) => Some(
                                d.saturating_duration_since(Instant::now())
                                    .as_secs_f64()
                                    .max(LEAST_SECONDS),
                            ),
                            None => this.base.max_seconds,
                        };
                        let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
                            this.make_packing(
                                place,
                                seed,
                                saved,
                                max_seconds,
                                worker.as_mut(),
                                options,
                                interrupt,
                                progress,
                                counter,
                            )
                        }))
                        .unwrap_or_else(|_| {
                            Err(Error::Failed("a packing's worker thread panicked".into()))
                        });
                        let reason = result.as_ref().map(|packing| packing.outcome.stop);
                        if !matches!(reason, Ok(reason) if reason != StopReason::Interrupted) {
                            stop.store(true, Ordering::SeqCst);
                        }
                        // accuracy mode: a packing stopped by a limit holds the rule back until
                        // a resume saturates it, so this worker starts no other
                        if this.until_se.is_some() && !matches!(reason, Ok(StopReason::Saturated)) {
                            stop.store(true, Ordering::SeqCst);
                        }
                        if sender.send((seed, result)).is_err() {
                            break;
                        }
                    }
                });
            }
            drop(sender);
            // one packing back from a worker: its files written and its record kept (None: it
            // failed, and ends the series)
            let mut process = |seed: u64, result: Result<Made>| -> Result<Option<Kept>> {
                let result = result.and_then(|packing| {
                    last_made = last_made.max(packing.finished);
                    let writing = Instant::now();
                    let kept = this.keep(&packing, progress);
                    files += writing.elapsed();
                    kept.map(|()| (packing.record, packing.outcome.stop))
                });
                if result.is_err() {
                    stop.store(true, Ordering::SeqCst);
                }
                let kept = match result {
                    Ok((record, reason)) => {
                        if reason == StopReason::Saturated {
                            unrecorded.push(state::state_path(&this.out, &this.series, seed));
                        }
                        let kept = Kept {
                            reason,
                            density: record.summary.density,
                        };
                        made.insert(seed, record);
                        interrupted |= reason == StopReason::Interrupted;
                        Some(kept)
                    }
                    Err(error) => {
                        failure.get_or_insert((seed, error));
                        None
                    }
                };
                // (an interruption or a failure ends the series, whose end writes)
                let ending = interrupted || failure.is_some();
                if !ending && last_written.elapsed() >= RESULTS_EVERY {
                    let writing = Instant::now();
                    this.record(&made, &mut unrecorded)?;
                    files += writing.elapsed();
                    last_written = Instant::now();
                }
                Ok(kept)
            };
            for (seed, result) in receiver {
                let Some(order) = order.as_mut() else {
                    process(seed, result)?;
                    continue;
                };
                if order.reached.is_some() {
                    // past the stopping seed: not kept
                    discarded.push(seed);
                    continue;
                }
                let place = this.series.index_of(seed).unwrap_or(u64::MAX);
                order.waiting.insert(place, (seed, result));
                // the packings now contiguous in seed order, kept one by one, the rule applied
                // after each
                loop {
                    order.advance_earlier(this);
                    if order.reached.is_some() {
                        break;
                    }
                    let Some((seed, result)) = order.waiting.remove(&order.next) else {
                        break;
                    };
                    let kept = process(seed, result)?;
                    order.push(kept.filter(|k| k.reason == StopReason::Saturated));
                    // a packing stopped by a limit: the rule cannot be applied past it until a
                    // resume saturates it, so no other packing starts
                    if kept.is_some_and(|k| {
                        !matches!(k.reason, StopReason::Saturated | StopReason::Interrupted)
                    }) {
                        stop.store(true, Ordering::SeqCst);
                    }
                }
                if order.reached.is_some() {
                    stop.store(true, Ordering::SeqCst);
                    discarded.extend(order.waiting.values().map(|&(seed, _)| seed));
                    order.waiting.clear();
                }
            }
            // (none waits here but behind a seed that never came back: kept as in any series)
            if let Some(order) = order.as_mut() {
                for (_, (seed, result)) in std::mem::take(&mut order.waiting) {
                    process(seed, result)?;
                }
            }
            Ok(())
        });
        if let Some(count) = order.as_ref().and_then(|order| order.reached) {
            let left = queue
                .into_inner()
                .unwrap_or_else(PoisonError::into_inner)
                .saved;
            self.end_at(count, &discarded, left.keys().copied(), &mut made)?;
        }
        let made_here = made.len() as u64;
        self.records.append(&mut made);
        // a failed write of results.json mid-series: the workers have finished; say so after
        // recording what they made
        if let Err(error) = written {
            progress.finish();
            self.record(&made, &mut unrecorded)?;
            return Err(error);
        }
        // the packings that ran beside a failed one count: recorded before its error ends it
        if let Some((seed, error)) = failure {
            progress.finish();
            self.record(&made, &mut unrecorded)?;
            return Err(self.failed_after(made_here, seed, error));
        }
        let writing = Instant::now();
        let summary = self.record(&made, &mut unrecorded)?;
        files += writing.elapsed();
        progress.finish();
        let times = SeriesTimes {
            packings: last_made.duration_since(started).as_secs_f64(),
            files: files.as_secs_f64(),
            total: started.elapsed().as_secs_f64(),
        };
        if interrupted {
            tell!(
                "interrupted: results so far in {}; continue with: polyrsa run --resume {}",
                self.out.display(),
                self.out.display()
            );
            return Ok((End::Interrupted, times));
        }
        if out_of_time.load(Ordering::SeqCst) {
            tell!(
                "--max-seconds: the time is up; {} of the {} packings are not made yet",
                self.series.collectors - summary.packings,
                self.series.collectors
            );
        }
        if !summary.complete() {
            tell!(
                "not every packing is saturated; continue with: polyrsa run --resume {}",
                self.out.display()
            );
        }
        Ok((End::Finished(summary), times))
    }

    /// Accuracy mode's end: the target is reached with the first `count` packings of the
    /// series. Every packing past them is not kept: those `discarded` (made in this invocation
    /// after the stopping seed), the saved states `left` in the queue, and the records of an
    /// earlier invocation past them lose their packing files and state files (polyrsa's own
    /// files of this run, never another), and the series becomes one of `count` packings
    /// (series.json too, so that a resume finds it finished).
    fn end_at(
        &mut self,
        count: u64,
        discarded: &[u64],
        left: impl Iterator<Item = u64>,
        made: &mut BTreeMap<u64, RunRecord>,
    ) -> Result<()> {
        let past = |seed: &u64| {
            self.series
                .index_of(*seed)
                .is_none_or(|place| place >= count)
        };
        let mut gone: Vec<u64> = discarded.iter().copied().filter(past).collect();
        gone.extend(left.filter(past));
        gone.extend(self.records.keys().copied().filter(past));
        gone.extend(made.keys().copied().filter(past));
        gone.sort_unstable();
        gone.dedup();
        for &seed in &gone {
            let mut paths = vec![state::state_path(&self.out, &self.series, seed)];
            paths.extend(self.formats.iter().map(|format| {
                results::per_packing(
                    &self.out,
                    "packing",
                    format.extension(),
                    self.series.collectors,
                    seed,
                )
            }));
            for path in paths {
                match std::fs::remove_file(&path) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(Error::io(format!("could not remove {}", path.display()), e))
                    }
                    _ => {}
                }
            }
            self.records.remove(&seed);
            made.remove(&seed);
        }
        self.series.collectors = count;
        self.save_series()
    }

    /// Whether results.json already records `seed`'s packing saturated.
    fn finished_earlier(&self, seed: u64) -> bool {
        self.records
            .get(&seed)
            .is_some_and(|r| r.summary.saturated == Some(true))
    }

    /// The error that ended the series after `made` packings of this invocation: as it is when
    /// none was made (bad input then means nothing was run: exit 2), else a failure while
    /// running (exit 3) that says how many were made and how to make the rest.
    fn failed_after(&self, made: u64, seed: u64, error: Error) -> Error {
        if made == 0 {
            return error;
        }
        let out = self.out.display();
        let made = format!(
            "{made} packing{} made in this run before it stopped, recorded in {out}/results.json \
             (its series' \"unfinished\" lists the seeds still to make)",
            if made == 1 { " was" } else { "s were" }
        );
        match error {
            Error::Packing {
                seed,
                source,
                advice,
            } => Error::Packing {
                seed,
                source,
                advice: format!("{advice}\n{made}"),
            },
            other => {
                let memory = other.to_string().contains("memory");
                Error::Packing {
                    seed,
                    advice: format!(
                        "{made}: continue with polyrsa run --resume {out}{}",
                        match memory {
                            true =>
                                " (once memory is freed; or add --voxel-cap N with a lower \
                                     cap, or give fewer --packings-at-once)",
                            false => "",
                        }
                    ),
                    source: Box::new(other),
                }
            }
        }
    }

    /// Writes results.json, then removes the state files of the saturated packings it now
    /// records (in that order: a crash between the two leaves a state that resumes to the
    /// same packing, never a finished packing without its record).
    fn record(
        &self,
        made: &BTreeMap<u64, RunRecord>,
        unrecorded: &mut Vec<PathBuf>,
    ) -> Result<SeriesSummary> {
        let summary = self.write_results(made)?;
        crate::trace("files written");
        for state_path in unrecorded.drain(..) {
            std::fs::remove_file(&state_path)
                .map_err(|e| Error::io(format!("could not remove {}", state_path.display()), e))?;
        }
        Ok(summary)
    }

    /// One packing of the series, to saturation, a limit or an interruption, and its record for
    /// results.json; [`Plan::keep`] writes its files.
    #[allow(clippy::too_many_arguments)]
    fn make_packing(
        &self,
        place: u64,
        seed: u64,
        saved: Option<SavedPacking>,
        max_seconds: Option<f64>,
        backend: &mut dyn Backend,
        options: &Options,
        interrupt: &Arc<AtomicBool>,
        progress: &Progress,
        iterations_here: &AtomicU64,
    ) -> Result<Made> {
        let collectors = self.series.collectors;
        let state_path = state::state_path(&self.out, &self.series, seed);
        let config = Config {
            seed,
            max_seconds,
            ..self.base.clone()
        };
        let label = if collectors > 1 {
            format!("packing {}/{} ", place as u128 + 1, collectors)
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
                Err(error) if error.is_runtime() => {
                    // the device failed before the packing began: its starting state (the same
                    // on every backend) goes to disk all the same, so that --resume makes it
                    let mut cpu = crate::backend::cpu::CpuBackend::new();
                    let start = engine::Packing::new(&config, &mut cpu)?.starting_outcome();
                    state::write_start(&state_path, &config, &self.series, &start)?;
                    return Err(Error::Packing {
                        seed,
                        source: Box::new(error),
                        advice: format!(
                            "the packing did not start; its starting state is in {}: continue \
                             with polyrsa run --resume {} --backend cuda (or cpu)",
                            state_path.display(),
                            self.out.display()
                        ),
                    });
                }
                Err(other) => return Err(other),
            },
        };
        let resumed_at = packing.iteration();
        if resumed_at > 0 {
            progress.line(&format!(
                "{label}seed {seed}: resuming at iteration {resumed_at}"
            ));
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
            progress.iteration(&label, seed, view);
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
            .map_err(|error| match error.is_runtime() {
                // a device fault or a failed write mid-packing: the last checkpoint is on disk
                true => Error::Packing {
                    seed,
                    source: Box::new(error),
                    advice: format!(
                        "the packing's last checkpoint is in {}: continue with polyrsa run \
                         --resume {} (add --backend cpu to go on without the GPU)",
                        state_path.display(),
                        self.out.display()
                    ),
                },
                false => error,
            })?;
        if let Some(writer) = snapshots {
            writer.finish()?;
        }
        let mut record = RunRecord::new(&config, &outcome);
        record.configuration.voxel_cap_changed_from = self
            .voxel_cap_changed_from
            .filter(|&from| from != config.voxel_cap);
        Ok(Made {
            seed,
            label,
            config,
            record,
            outcome,
            finished: Instant::now(),
        })
    }

    /// Writes what a worker `made`: its packing file and, unless saturated, its state file
    /// (order matters for a crash between two writes: the state before the results that point
    /// to it, the results before the state of a finished packing goes), and says so.
    fn keep(&self, made: &Made, progress: &Progress) -> Result<()> {
        let (seed, outcome, s) = (made.seed, &made.outcome, &made.record.summary);
        let collectors = self.series.collectors;
        let state_path = state::state_path(&self.out, &self.series, seed);
        let geometry = results::RecordedGeometry::of(&made.record);
        for &format in &self.formats {
            let path =
                results::per_packing(&self.out, "packing", format.extension(), collectors, seed);
            crate::formats::write(
                &path,
                format,
                &outcome.figures,
                Some(&outcome.times),
                &geometry,
            )?;
        }
        let status = match outcome.stop {
            StopReason::Saturated => "saturated".to_string(),
            stop => format!(
                "NOT saturated ({}); state saved in {}",
                stop.describe(),
                state_path.display()
            ),
        };
        progress.line(&format!(
            "{}seed {seed}: {} shapes, density {:.6}, {} iteration{}, {:.3} s, {status}",
            made.label,
            s.fig_num,
            s.density,
            outcome.iterations.len(),
            if outcome.iterations.len() == 1 {
                ""
            } else {
                "s"
            },
            s.total_time,
        ));
        if !outcome.saturated() {
            state::write_state(&state_path, &made.config, &self.series, outcome)?;
        }
        Ok(())
    }

    /// Writes results.json: the records of the series' seeds in seed order (those `made` in this
    /// invocation in place of earlier ones) and its summary.
    fn write_results(&self, made: &BTreeMap<u64, RunRecord>) -> Result<SeriesSummary> {
        // in the series' order (seeds may wrap past u64::MAX), never a walk over its seeds
        let earlier = self
            .records
            .iter()
            .filter(|(seed, _)| !made.contains_key(seed));
        let mut placed: Vec<(u64, &RunRecord)> = earlier
            .chain(made.iter())
            .filter_map(|(&seed, r)| self.series.index_of(seed).map(|place| (place, r)))
            .collect();
        placed.sort_unstable_by_key(|&(place, _)| place);
        let runs: Vec<RunRecord> = placed.into_iter().map(|(_, r)| r.clone()).collect();
        let mut series = SeriesSummary {
            shard: self.shard,
            packing_formats: self.formats.clone(),
            ..SeriesSummary::of(self.series.first_seed, self.series.collectors, &runs)
        };
        series.until_se = self.until_se.map(|until| UntilSeRecord {
            target: until.target,
            upper_bound: until.upper_bound,
            // (complete: every packing saturated, in seed order, as the rule saw them)
            reached: series.complete()
                && series.collectors >= UntilSe::LEAST
                && series
                    .theta
                    .and_then(|theta| theta.se)
                    .is_some_and(|se| se <= until.target),
        });
        let results = ResultsFile {
            runs,
            series: Some(series.clone()),
        };
        results::write_results(&self.out.join("results.json"), &results)?;
        Ok(series)
    }
}
