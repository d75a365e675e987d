//! The scheduler of a series' packings: the packings not finished yet, in seed order, in
//! batches of one per worker (backend) run side by side, each packing's files and state file,
//! and results.json written as the series goes (see the module header of [`super`]).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::progress::Progress;
use super::{End, Options, Plan};
use crate::backend::Backend;
use crate::engine::{self, Config, StopReason};
use crate::error::{Error, Result};
use crate::pictures::snapshot;
use crate::results::{self, ResultsFile, RunRecord, SeriesSummary};
use crate::state::{self, SavedPacking};

/// results.json is rewritten whole (the runs and the series summary), so a long series of
/// small packings writes it at most this often, not after every packing (which took time
/// quadratic in the series' length), and always at the end and on an interruption.
const RESULTS_EVERY: Duration = Duration::from_secs(2);

/// The least --max-seconds a packing is given when the invocation's time is (nearly) up: the
/// engine takes only positive limits, and stops such a packing before its next iteration.
const LEAST_SECONDS: f64 = 1e-9;

impl Plan {
    /// Makes every packing of the series that is not finished yet, in seed order, writing its
    /// packing file, results.json after each and the state files as the module header says.
    /// Stops the packing in progress once `interrupt` is set (saving it, within about a second). With several `workers`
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
        if workers.is_empty() {
            return Err(Error::Failed("a series needs at least one backend".into()));
        }
        // --max-seconds bounds this invocation, not each packing: each packing gets what is
        // left of it, and none starts once it has passed (a limit too large for an Instant
        // is no deadline: each packing keeps it)
        let deadline = self
            .base
            .max_seconds
            .and_then(|seconds| Duration::try_from_secs_f64(seconds).ok())
            .and_then(|limit| Instant::now().checked_add(limit));
        let progress = Progress::new(options);
        let at_once = workers.len();
        let iterations_here = AtomicU64::new(0);
        // state files of saturated packings not yet in results.json, and when it was written
        let mut unrecorded = Vec::new();
        let mut last_written = Instant::now();
        let mut interrupted = false;
        let mut out_of_time = false;
        // packings that ended (saturated or not) in this invocation
        let mut made_here = 0u64;
        // the series' places (seed - first seed) in order, taken as they are needed: a series
        // may have 2^64 - 1 of them, so nothing per packing is allocated up front
        let mut places = 0..self.series.collectors;
        let mut first_batch = true;
        loop {
            if interrupted {
                break;
            }
            if !first_batch && deadline.is_some_and(|d| Instant::now() >= d) {
                out_of_time = true;
                break;
            }
            let mut jobs: Vec<(u64, u64, Option<SavedPacking>)> = Vec::new();
            while jobs.len() < at_once {
                let Some(place) = places.next() else { break };
                let seed = self.series.first_seed.wrapping_add(place);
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
                jobs.push((place, seed, self.saved.remove(&seed)));
            }
            if jobs.is_empty() {
                break;
            }
            first_batch = false;
            let max_seconds = match deadline {
                Some(d) => Some(
                    d.saturating_duration_since(Instant::now())
                        .as_secs_f64()
                        .max(LEAST_SECONDS),
                ),
                None => self.base.max_seconds,
            };
            let this = &self;
            let (progress, counter) = (&progress, &iterations_here);
            let made: Vec<(u64, Result<(RunRecord, StopReason)>)> = if jobs.len() == 1 {
                let (place, seed, saved) = jobs.into_iter().next().expect("one job");
                vec![(
                    seed,
                    this.make_packing(
                        place,
                        seed,
                        saved,
                        max_seconds,
                        workers[0].as_mut(),
                        options,
                        interrupt,
                        progress,
                        counter,
                    ),
                )]
            } else {
                std::thread::scope(|scope| {
                    let handles: Vec<_> = jobs
                        .into_iter()
                        .zip(workers.iter_mut())
                        .map(|((place, seed, saved), worker)| {
                            let handle = scope.spawn(move || {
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
                            });
                            (seed, handle)
                        })
                        .collect();
                    handles
                        .into_iter()
                        .map(|(seed, h)| {
                            let result = h.join().unwrap_or_else(|_| {
                                Err(Error::Failed("a packing's worker thread panicked".into()))
                            });
                            (seed, result)
                        })
                        .collect()
                })
            };
            let mut failure = None;
            for (seed, result) in made {
                match result {
                    Ok((record, stop)) => {
                        if stop == StopReason::Saturated {
                            unrecorded.push(state::state_path(&self.out, &self.series, seed));
                        }
                        self.records.insert(seed, record);
                        made_here += 1;
                        interrupted |= stop == StopReason::Interrupted;
                    }
                    Err(error) => failure = failure.or(Some((seed, error))),
                }
            }
            // the other workers' packings of the batch count: recorded before the error ends it
            if let Some((seed, error)) = failure {
                progress.finish();
                self.record(&mut unrecorded)?;
                return Err(self.failed_after(made_here, seed, error));
            }
            // (an interrupted batch ends the loop, whose end writes)
            if !interrupted && last_written.elapsed() >= RESULTS_EVERY {
                self.record(&mut unrecorded)?;
                last_written = Instant::now();
            }
        }
        let summary = self.record(&mut unrecorded)?;
        progress.finish();
        if interrupted {
            tell!(
                "interrupted: results so far in {}; continue with: polyrsa run --resume {}",
                self.out.display(),
                self.out.display()
            );
            return Ok(End::Interrupted);
        }
        if out_of_time {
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
        Ok(End::Finished(summary))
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
    fn record(&self, unrecorded: &mut Vec<PathBuf>) -> Result<SeriesSummary> {
        let summary = self.write_results()?;
        crate::trace("files written");
        for state_path in unrecorded.drain(..) {
            std::fs::remove_file(&state_path)
                .map_err(|e| Error::io(format!("could not remove {}", state_path.display()), e))?;
        }
        Ok(summary)
    }

    /// One packing of the series, to saturation, a limit or an interruption: its packing file
    /// and (unless saturated) its state file written, its record returned for results.json.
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
    ) -> Result<(RunRecord, StopReason)> {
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
        progress.line(&format!(
            "{label}seed {seed}: {} shapes, density {:.6}, {} iteration{}, {:.3} s, {status}",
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
        // order matters for a crash between two writes: the state before the results that
        // point to it, the results before the state of a finished packing goes
        if !outcome.saturated() {
            state::write_state(&state_path, &config, &self.series, &outcome)?;
        }
        Ok((record, outcome.stop))
    }

    /// Writes results.json: the records of the series' seeds in seed order and its summary.
    fn write_results(&self) -> Result<SeriesSummary> {
        // in the series' order (seeds may wrap past u64::MAX), never a walk over its seeds
        let mut placed: Vec<(u64, &RunRecord)> = self
            .records
            .iter()
            .filter_map(|(&seed, r)| self.series.index_of(seed).map(|place| (place, r)))
            .collect();
        placed.sort_unstable_by_key(|&(place, _)| place);
        let runs: Vec<RunRecord> = placed.into_iter().map(|(_, r)| r.clone()).collect();
        let series = SeriesSummary {
            shard: self.shard,
            ..SeriesSummary::of(self.series.first_seed, self.series.collectors, &runs)
        };
        let results = ResultsFile {
            runs,
            series: Some(series.clone()),
        };
        results::write_results(&self.out.join("results.json"), &results)?;
        Ok(series)
    }
}
