//! The plan of a series: a fresh one (its configuration valid, its folder writable and free of
//! another run's files) or the resume of an interrupted one (its state files of one run, no
//! packing file without a record), each checked before any work, and what the plan knows of
//! the packings already made.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::lock::{self, FolderLock};
use super::{prepare_out, Limits};
use crate::backend::BackendKind;
use crate::engine::Config;
use crate::error::{Error, Result};
use crate::formats::PackingFormat;
use crate::memory;
use crate::results::{self, RunRecord, ShardRecord};
use crate::state::{self, SavedPacking, Series, SeriesFile, UntilSe};

/// What a `run` works through: the series of packings, where it writes, and what is already
/// there from an earlier, interrupted invocation.
pub struct Plan {
    pub(super) base: Config,
    pub(super) series: Series,
    pub(super) out: PathBuf,
    /// results.json's runs by seed (from the interrupted run being resumed)
    pub(super) records: BTreeMap<u64, RunRecord>,
    /// unfinished packings by seed
    pub(super) saved: BTreeMap<u64, SavedPacking>,
    /// the series' first voxel cap where `--resume --voxel-cap` changed it (results.json says
    /// so of the packings made under the new one)
    pub(super) voxel_cap_changed_from: Option<u64>,
    /// the output folder's lock, held while the plan lives (its run included)
    pub(super) _lock: FolderLock,
    /// the shard of a series this is (`run --shard I/N`), for results.json
    pub(super) shard: Option<ShardRecord>,
    /// the formats each packing is written in, sorted (series.json and results.json record
    /// them; a resume keeps them)
    pub(super) formats: Vec<PackingFormat>,
    /// accuracy mode (`run --until-se E`): `series.collectors` is its upper bound until the
    /// target is reached, then the stopping count (series.json keeps both)
    pub(super) until_se: Option<UntilSe>,
}

/// What [`Plan::fresh_in`] does with an earlier run's files in the output folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Earlier {
    /// refuse to start (bad input), saying how to continue or replace that run
    Refuse,
    /// replace a finished run (every packing saturated, no state file) with a notice; refuse
    /// an unfinished one: `polyrsa run` into its default folder, which must work every time
    ReplaceFinished,
    /// remove them (`--force`): only the files polyrsa wrote
    Remove,
}

impl Plan {
    /// A new series of `collectors` packings of `base` (seeds from `base.seed`) into `out`.
    /// Refuses (bad input) an invalid configuration, an `out` that cannot be written, one that
    /// holds another run's files (unless `force`, which removes them first), one in use by
    /// another run, and a packing that cannot fit in this host's memory.
    pub fn fresh(base: Config, collectors: u64, out: &Path, force: bool) -> Result<Plan> {
        let earlier = match force {
            true => Earlier::Remove,
            false => Earlier::Refuse,
        };
        Plan::fresh_in(base, collectors, out, earlier, &crate::formats::csv_only())
    }

    /// [`Plan::fresh`], with `earlier` saying what to do with an earlier run's files, and the
    /// packing files written in `formats`. Every check that needs no folder comes first, so
    /// that a refused run leaves no new folder.
    pub fn fresh_in(
        base: Config,
        collectors: u64,
        out: &Path,
        earlier: Earlier,
        formats: &[PackingFormat],
    ) -> Result<Plan> {
        let formats = crate::formats::normalise(formats)?;
        base.validate()?;
        if collectors == 0 {
            return Err(Error::Input("--collectors: must be at least 1".into()));
        }
        memory::check_host(&base)?;
        prepare_out(out)?;
        let lock = lock::lock(out, "--out")?;
        let files = results::run_files(out)?;
        if !files.is_empty() {
            let names: Vec<String> = files
                .iter()
                .take(4)
                .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .collect();
            let listed = format!(
                "{}{}",
                names.join(", "),
                if files.len() > 4 { ", ..." } else { "" }
            );
            let finished = finished_run(out);
            // something to resume: a state file, or a series.json of a series not finished
            let resumable = !finished
                && (state::state_files(out).is_ok_and(|f| !f.is_empty())
                    || state::series_path(out).exists());
            match (earlier, finished, resumable) {
                (Earlier::Remove, _, _) => {}
                (Earlier::ReplaceFinished, true, _) => tell!(
                    "note: replacing the finished run in {} ({listed}); give --out to keep \
                     a run",
                    out.display()
                ),
                (_, true, _) => {
                    return Err(Error::Input(format!(
                        "--out {}: holds a finished run ({listed}); pass --force to replace it, \
                         or choose another --out",
                        out.display()
                    )))
                }
                (_, false, true) => {
                    return Err(Error::Input(format!(
                        "--out {}: holds the files of an unfinished run ({listed}); continue \
                         it with: polyrsa run --resume {}, or pass --force to remove them and \
                         start afresh",
                        out.display(),
                        out.display()
                    )))
                }
                (_, false, false) => {
                    return Err(Error::Input(format!(
                        "--out {}: holds the files of another run ({listed}); pass --force to \
                         remove them (only the files polyrsa wrote), or choose another --out",
                        out.display()
                    )))
                }
            }
            results::remove_run_files(out)?;
        }
        let series = Series {
            first_seed: base.seed,
            collectors,
        };
        // what a resume makes the packings that never started from
        state::write_series(
            &state::series_path(out),
            &SeriesFile {
                config: base.clone(),
                series,
                voxel_cap_changed_from: None,
                packing_formats: formats.clone(),
                until_se: None,
            },
        )?;
        Ok(Plan {
            series,
            base,
            out: out.to_path_buf(),
            records: BTreeMap::new(),
            saved: BTreeMap::new(),
            voxel_cap_changed_from: None,
            _lock: lock,
            shard: None,
            formats,
            until_se: None,
        })
    }

    /// The interrupted (or limit-stopped, or failed) series in `dir`, from series.json, its
    /// state files and results.json, with `limits` applied afresh (`limits.voxel_cap`: a new
    /// voxel cap for the packings from now on). None (after saying so on stderr) when every
    /// packing there is saturated. Refuses state files of different runs, a packing file with
    /// neither a state file nor a record, a folder in use by another run, and a packing that
    /// cannot fit in this host's memory.
    pub fn resume(dir: &Path, limits: Limits) -> Result<Option<Plan>> {
        if !dir.is_dir() {
            return Err(Error::Input(format!(
                "--resume {}: not a folder written by `polyrsa run`",
                dir.display()
            )));
        }
        let lock = lock::lock(dir, "--resume")?;
        let results_path = dir.join("results.json");
        let (records, shard, recorded_formats): (BTreeMap<u64, RunRecord>, _, _) =
            if results_path.exists() {
                let file = results::read_results(&results_path)?;
                let shard = file.series.as_ref().and_then(|series| series.shard);
                let formats = file.series.as_ref().map(|s| s.packing_formats.clone());
                let records = file
                    .runs
                    .into_iter()
                    .enumerate()
                    .map(|(i, run)| (run.configuration.seed.unwrap_or(i as u64), run))
                    .collect();
                (records, shard, formats)
            } else {
                (BTreeMap::new(), None, None)
            };
        let series_path = state::series_path(dir);
        let stored = match series_path.exists() {
            true => Some(state::read_series(&series_path)?),
            false => None,
        };
        let files = state::state_files(dir)?;
        let saturated_in = |series: &Series| {
            records
                .iter()
                .filter(|(&seed, r)| series.contains(seed) && r.summary.saturated == Some(true))
                .count() as u64
        };
        let nothing_left = match &stored {
            Some(stored) => saturated_in(&stored.series) == stored.series.collectors,
            // a folder of before series.json: its state files are all there is to make
            None => {
                !records.is_empty() && records.values().all(|r| r.summary.saturated == Some(true))
            }
        };
        if files.is_empty() && nothing_left {
            tell!(
                "--resume {}: every packing there is saturated; nothing to resume",
                dir.display()
            );
            return Ok(None);
        }
        if files.is_empty() && stored.is_none() {
            return Err(Error::Input(format!(
                "--resume {}: no state file (state.bin or state_SEED.bin) and no series.json \
                 to resume from",
                dir.display()
            )));
        }
        let mut saved = BTreeMap::new();
        let mut first: Option<(PathBuf, Config, Series)> = stored
            .as_ref()
            .map(|s| (series_path.clone(), s.config.clone(), s.series));
        for file in files {
            let packing = state::read_state(&file)?;
            // a state file renamed or copied in from elsewhere would be resumed under the seed
            // it holds and its own name left behind (the end of the resume then removes a file
            // that is not there)
            let own = state::state_path(dir, &packing.series, packing.config.seed);
            if own.file_name() != file.file_name() {
                return Err(Error::Input(format!(
                    "--resume {}: {} holds the state of seed {}, whose file is named {}; \
                     rename it back or move it away, and resume again",
                    dir.display(),
                    file.display(),
                    packing.config.seed,
                    own.file_name().unwrap_or_default().to_string_lossy()
                )));
            }
            if let Some((first_file, config, series)) = &first {
                // a --resume --voxel-cap changes the cap of the packings from then on
                let same = Config {
                    seed: config.seed,
                    voxel_cap: config.voxel_cap,
                    ..packing.config.clone()
                };
                if packing.config.boundary != config.boundary {
                    return Err(Error::Input(format!(
                        "--resume {}: {} is a packing of --boundary {} and {} of --boundary {}: \
                         one series has one boundary",
                        dir.display(),
                        first_file.display(),
                        config.boundary.name(),
                        file.display(),
                        packing.config.boundary.name()
                    )));
                }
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
        let (_, config, series) = first.expect("a series file or a state file");
        // (the folder's packing files, not the series' seeds: there may be 2^64 - 1 of those)
        for entry in std::fs::read_dir(dir)
            .map_err(|e| Error::Input(format!("--resume {}: {e}", dir.display())))?
            .flatten()
        {
            let name = entry.file_name().to_string_lossy().into_owned();
            // a packing file of any format (packing.csv, packing_SEED.npy, ...)
            let stem = PackingFormat::ALL
                .iter()
                .find_map(|f| name.strip_suffix(f.extension()));
            let seed = match (series.collectors, stem) {
                (_, None) => None,
                (1, Some(stem)) => (stem == "packing").then_some(series.first_seed),
                (_, Some(stem)) => stem
                    .strip_prefix("packing_")
                    .and_then(|seed| seed.parse::<u64>().ok()),
            };
            let Some(seed) = seed.filter(|&s| series.contains(s)) else {
                continue;
            };
            if !saved.contains_key(&seed) && !records.contains_key(&seed) {
                // without its record there is no telling whether it is finished: never
                // overwrite it
                return Err(Error::Input(format!(
                    "--resume {}: {} has neither a state file nor a record in results.json; \
                     move it away (or restore results.json) and resume again",
                    dir.display(),
                    entry.path().display()
                )));
            }
        }
        let mut base = Config {
            seed: series.first_seed,
            max_iterations: limits.max_iterations,
            max_seconds: limits.max_seconds,
            ..config
        };
        let mut changed_from = stored.as_ref().and_then(|s| s.voxel_cap_changed_from);
        if let Some(cap) = limits.voxel_cap {
            if cap != base.voxel_cap {
                changed_from = changed_from.or(Some(base.voxel_cap));
            }
            base.voxel_cap = cap;
            if let Some((seed, packing)) = saved
                .iter()
                .find(|(_, p)| p.outcome.remaining_voxels.len() as u64 > cap)
            {
                return Err(Error::Input(format!(
                    "--voxel-cap {cap}: the saved packing of seed {seed} has {} voxels already; \
                     give a cap of at least that",
                    packing.outcome.remaining_voxels.len()
                )));
            }
        }
        base.validate()?;
        if let Err(error) = memory::check_host(&base) {
            return Err(match limits.voxel_cap {
                Some(_) => error,
                None => Error::Input(format!(
                    "--resume {}: the stored voxel cap {} no longer fits this host's free \
                     memory ({error}); free memory and resume again, or continue with a lower \
                     cap: polyrsa run --resume {} --voxel-cap N (the packings made from then \
                     on differ from those of an uninterrupted run; results.json records the \
                     change)",
                    dir.display(),
                    base.voxel_cap,
                    dir.display()
                )),
            });
        }
        // the formats the series began with: series.json's, else results.json's (a folder of
        // before series.json), else csv alone
        let formats = match (&stored, recorded_formats) {
            (Some(stored), _) => stored.packing_formats.clone(),
            (None, Some(recorded)) => recorded,
            (None, None) => crate::formats::csv_only(),
        };
        let formats = crate::formats::normalise(&formats)?;
        let plan = Plan {
            base,
            series,
            out: dir.to_path_buf(),
            records,
            saved,
            voxel_cap_changed_from: changed_from,
            _lock: lock,
            shard,
            formats,
            until_se: stored.as_ref().and_then(|s| s.until_se),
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
        // the series as it goes on (written for a folder of before series.json too)
        state::write_series(
            &series_path,
            &SeriesFile {
                config: Config {
                    max_iterations: None,
                    max_seconds: None,
                    ..plan.base.clone()
                },
                series,
                voxel_cap_changed_from: changed_from,
                packing_formats: plan.formats.clone(),
                until_se: plan.until_se,
            },
        )?;
        Ok(Some(plan))
    }

    /// Rewrites series.json from the plan (the limits left out: a resume applies its own).
    pub(super) fn save_series(&self) -> Result<()> {
        state::write_series(
            &state::series_path(&self.out),
            &SeriesFile {
                config: Config {
                    max_iterations: None,
                    max_seconds: None,
                    ..self.base.clone()
                },
                series: self.series,
                voxel_cap_changed_from: self.voxel_cap_changed_from,
                packing_formats: self.formats.clone(),
                until_se: self.until_se,
            },
        )
    }

    /// Accuracy mode's target and upper bound (`run --until-se E`), if the series is in it.
    pub fn until_se(&self) -> Option<UntilSe> {
        self.until_se
    }

    /// The formats each packing is written in.
    pub fn packing_formats(&self) -> &[PackingFormat] {
        &self.formats
    }

    /// Says once on stderr when each packing.csv of the series would pass 1 GB, naming npy
    /// (src/formats.rs, [`crate::formats::csv_size_note`]).
    pub fn note_csv_size(&self) {
        let area = self.base.world_area();
        if let Some(note) =
            crate::formats::csv_size_note(&self.formats, area, self.base.shape.area())
        {
            tell!("{note}");
        }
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
}

/// Do two state files' configurations describe the same packings (the limits aside)?
fn same_config(a: &Config, b: &Config) -> bool {
    a.shape == b.shape
        && a.boundary == b.boundary
        && (a.cells_x, a.cells_y, a.added, a.voxel_cap, a.seed)
            == (b.cells_x, b.cells_y, b.added, b.voxel_cap, b.seed)
        && a.cell_size.map(f64::to_bits) == b.cell_size.map(f64::to_bits)
        && a.threshold.to_bits() == b.threshold.to_bits()
}

/// Does `dir` hold a finished run: results.json readable, every packing of its series there and
/// saturated, and no state file?
fn finished_run(dir: &Path) -> bool {
    let complete = results::read_results(&dir.join("results.json"))
        .ok()
        .and_then(|r| r.series)
        .is_some_and(|s| s.complete());
    complete && state::state_files(dir).is_ok_and(|f| f.is_empty())
}
