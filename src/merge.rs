//! Shards of a series (`polyrsa run --shard I/N`, one per cluster task) and `polyrsa merge`,
//! which joins the shards' folders into the folder one run of the whole series would have
//! written: the same packing files under the same names, results.json's runs in seed order and
//! its series summary.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::results::{self, ResultsFile, RunRecord, SeriesSummary};

/// Shard `index` of `count` (1-based, as Slurm's array task ids can be) of `collectors`
/// packings: the offset of its first seed from the series' first, and how many it makes. The
/// shards are contiguous blocks whose sizes differ by at most one, so they depend only on the
/// three numbers.
pub fn shard_seeds(collectors: u64, index: u64, count: u64) -> Result<(u64, u64)> {
    if count == 0 || index == 0 || index > count {
        return Err(Error::Input(format!(
            "--shard {index}/{count}: I/N needs 1 <= I <= N"
        )));
    }
    if count > collectors {
        return Err(Error::Input(format!(
            "--shard {index}/{count}: {count} shards of {collectors} packing(s) would leave some \
             empty; use at most --collectors shards"
        )));
    }
    let start = |i: u64| ((i as u128 * collectors as u128) / count as u128) as u64;
    Ok((start(index - 1), start(index) - start(index - 1)))
}

/// The parts of a configuration that make two runs one series: everything but the seed, the
/// machine that ran it (backend, device, version) and an `auto` voxel cap, which follows the
/// free memory of each machine (it bounds memory; a cap that binds is recorded per packing as
/// `splits_refused`).
fn series_key(run: &RunRecord) -> serde_json::Value {
    let mut value = serde_json::to_value(&run.configuration).unwrap_or_default();
    if let Some(map) = value.as_object_mut() {
        for key in ["seed", "backend", "device", "version"] {
            map.remove(key);
        }
        if run.configuration.auto.iter().any(|a| a == "voxel_cap") {
            map.remove("voxel_num_treshold");
        }
    }
    value
}

/// A whole `polyrsa merge`: the shards' folders (every one finished) and the merged folder.
#[derive(Clone, Debug)]
pub struct MergeRequest {
    /// the shards' output folders, in any order
    pub dirs: Vec<PathBuf>,
    /// the merged folder (new, or empty of run files)
    pub out: PathBuf,
}

/// Carries out `request` ([`merge`]): the merged series' summary, as its results.json holds it.
pub fn run(request: &MergeRequest) -> Result<SeriesSummary> {
    merge(&request.dirs, &request.out)
}

/// Joins the shard folders `dirs` into `out`. Refuses unfinished shards (state files), shards
/// of different series, a seed in two folders, a gap in the seeds, and an `out` holding a run.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<SeriesSummary> {
    struct Found {
        folder: usize,
        index: usize,
        results: usize,
    }
    let mut files: Vec<ResultsFile> = Vec::new();
    let mut by_seed: BTreeMap<u64, Found> = BTreeMap::new();
    let mut key: Option<(usize, serde_json::Value)> = None;
    for (folder, dir) in dirs.iter().enumerate() {
        let file = results::read_results(&dir.join("results.json"))?;
        let unfinished = crate::state::state_files(dir)?;
        if let Some(state) = unfinished.first() {
            return Err(Error::Input(format!(
                "{}: holds an unfinished packing ({}): finish it with `polyrsa run --resume {}` \
                 before merging",
                dir.display(),
                state.display(),
                dir.display()
            )));
        }
        for (index, run) in file.runs.iter().enumerate() {
            let this = series_key(run);
            match &key {
                None => key = Some((folder, this)),
                Some((first, known)) if *known != this => {
                    return Err(Error::Input(format!(
                        "{} and {} hold runs of different configurations: only shards of one \
                         series merge",
                        dirs[*first].display(),
                        dir.display()
                    )))
                }
                Some(_) => {}
            }
            let seed = run.configuration.seed.unwrap_or(index as u64);
            if let Some(other) = by_seed.get(&seed) {
                return Err(Error::Input(format!(
                    "seed {seed} is in both {} and {}: each seed belongs to one shard",
                    dirs[other.folder].display(),
                    dir.display()
                )));
            }
            by_seed.insert(
                seed,
                Found {
                    folder,
                    index,
                    results: files.len(),
                },
            );
        }
        files.push(file);
    }
    let (&first, _) = by_seed
        .iter()
        .next()
        .ok_or_else(|| Error::Input("merge: the folders hold no runs".into()))?;
    let collectors = by_seed.len() as u64;
    if let Some(missing) = (first..first + collectors).find(|s| !by_seed.contains_key(s)) {
        return Err(Error::Input(format!(
            "merge: seed {missing} is missing (the folders hold {collectors} seeds from {first}): \
             merge every shard of the series"
        )));
    }
    crate::series::prepare_out(out)?;
    if let Some(earlier) = results::run_files(out)?.first() {
        return Err(Error::Input(format!(
            "--out {}: holds the files of a run ({}); merge into a new folder",
            out.display(),
            earlier.display()
        )));
    }
    let mut runs = Vec::with_capacity(by_seed.len());
    for (&seed, found) in &by_seed {
        let file = &files[found.results];
        let from = results::packing_path(&dirs[found.folder], file, found.index);
        let to = results::per_packing(out, "packing", ".csv", collectors, seed);
        let bytes =
            std::fs::read(&from).map_err(|e| Error::Input(format!("{}: {e}", from.display())))?;
        results::write_atomic(&to, &bytes)?;
        runs.push(file.runs[found.index].clone());
    }
    let series = SeriesSummary::of(first, collectors, &runs);
    results::write_results(
        &out.join("results.json"),
        &ResultsFile {
            runs,
            series: Some(series.clone()),
        },
    )?;
    Ok(series)
}
