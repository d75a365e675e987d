//! The plan of a series: a fresh one (its configuration valid, its folder writable and free of
//! another run's files) or the resume of an interrupted one (its state files of one run, no
//! packing file without a record), each checked before any work, and what the plan knows of
//! the packings already made.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{prepare_out, Limits};
use crate::backend::BackendKind;
use crate::engine::Config;
use crate::error::{Error, Result};
use crate::memory;
use crate::results::{self, RunRecord, ShardRecord};
use crate::state::{self, SavedPacking, Series};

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
    /// the shard of a series this is (`run --shard I/N`), for results.json
    pub(super) shard: Option<ShardRecord>,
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
            shard: None,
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
        let (records, shard): (BTreeMap<u64, RunRecord>, _) = if results_path.exists() {
            let file = results::read_results(&results_path)?;
            let shard = file.series.as_ref().and_then(|series| series.shard);
            let records = file
                .runs
                .into_iter()
                .enumerate()
                .map(|(i, run)| (run.configuration.seed.unwrap_or(i as u64), run))
                .collect();
            (records, shard)
        } else {
            (BTreeMap::new(), None)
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
            shard,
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
}

/// Do two state files' configurations describe the same packings (the limits aside)?
fn same_config(a: &Config, b: &Config) -> bool {
    a.shape == b.shape
        && (a.cells_x, a.cells_y, a.added, a.voxel_cap, a.seed)
            == (b.cells_x, b.cells_y, b.added, b.voxel_cap, b.seed)
        && a.cell_size.map(f64::to_bits) == b.cell_size.map(f64::to_bits)
        && a.threshold.to_bits() == b.threshold.to_bits()
}
