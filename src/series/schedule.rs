//! The scheduler of a series' packings: the packings not finished yet, in seed order, in
//! batches of one per worker (backend) run side by side, each packing's files and state file,
//! and results.json written as the series goes (see the module header of [`super`]).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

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
const RESULTS_EVERY: std::time::Duration = std::time::Duration::from_secs(2);

impl Plan {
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
        let progress = Progress::new(options);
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
            return Err(Error::Failed("a series needs at least one backend".into()));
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
            let (progress, counter) = (&progress, &iterations_here);
            let made: Vec<Result<(u64, RunRecord, StopReason)>> = if jobs.len() == 1 {
                let (collector, seed, saved) = jobs.into_iter().next().expect("one job");
                vec![this.make_packing(
                    collector,
                    seed,
                    saved,
                    workers[0].as_mut(),
                    options,
                    interrupt,
                    progress,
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
                                    progress,
                                    counter,
                                )
                            })
                        })
                        .collect();
                    handles
                        .into_iter()
                        .map(|h| {
                            h.join().unwrap_or_else(|_| {
                                Err(Error::Failed("a packing's worker thread panicked".into()))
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
                progress.finish();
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
        progress.finish();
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
        collector: usize,
        seed: u64,
        saved: Option<SavedPacking>,
        backend: &mut dyn Backend,
        options: &Options,
        interrupt: &Arc<AtomicBool>,
        progress: &Progress,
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
        progress.line(&format!(
            "{label}seed {seed}: {} shapes, density {:.6}, {} iterations, {:.3} s, {status}",
            s.fig_num,
            s.density,
            outcome.iterations.len(),
            s.total_time,
        ));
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
