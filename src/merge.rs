//! Shards of a series (`polyrsa run --shard I/N`, one per cluster task) and `polyrsa merge`,
//! which joins the shards' folders into the folder one run of the whole series would have
//! written: the same packing files under the same names, results.json's runs in seed order and
//! its series summary.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::formats::PackingFormat;
use crate::results::{self, PartialMerge, ResultsFile, RunRecord, SeriesSummary, ShardRecord};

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
    /// merge the shards given even when some of the series' shards are missing (the result
    /// says it is partial)
    pub partial: bool,
}

/// Carries out `request` ([`merge`]): the merged series' summary, as its results.json holds it.
pub fn run(request: &MergeRequest) -> Result<SeriesSummary> {
    merge(&request.dirs, &request.out, request.partial)
}

/// The line `merge` prints on stdout: `run`'s verdict for a whole series; for a partial merge,
/// that it is partial and which shards are missing.
pub fn report(series: &SeriesSummary, out: &Path) -> String {
    let Some(partial) = &series.partial else {
        return crate::series::verdict(series, out);
    };
    let theta = match series.theta {
        Some(t) => match t.se {
            Some(se) => format!("theta = {:.6} +- {se:.6} (standard error)", t.mean),
            None => format!("theta = {:.6}", t.mean),
        },
        None => "theta: none (no saturated packing)".to_string(),
    };
    let missing: Vec<String> = partial
        .missing_shards
        .iter()
        .map(|i| format!("{i}/{}", partial.count))
        .collect();
    format!(
        "{theta}, from {} of the series' {} packings: PARTIAL merge, NOT FINAL: shard(s) {} \
         missing",
        series.packings,
        series.collectors,
        missing.join(", ")
    )
}

/// The seeds `first..=last` as text.
fn seed_range(first: u64, count: u64) -> String {
    match count {
        1 => format!("seed {first}"),
        _ => format!("seeds {first}-{}", first + (count - 1)),
    }
}

/// Checks that the packing file `path` holds `figures` whole rows (the header, then
/// `x,y,angle,time` rows of numbers, each ending in a newline), as its results.json records:
/// a truncated or damaged file is refused before it is copied.
fn check_packing_file(path: &Path, bytes: &[u8], figures: u64) -> Result<()> {
    let damaged = |why: String| {
        Error::Input(format!(
            "{}: {why}; results.json records {figures} figures: not merged (a truncated or \
             damaged packing file)",
            path.display()
        ))
    };
    let text = std::str::from_utf8(bytes).map_err(|_| damaged("not UTF-8 text".into()))?;
    if !text.is_empty() && !text.ends_with('\n') {
        return Err(damaged("its last row is cut short".into()));
    }
    let mut lines = text.lines();
    if lines.next() != Some("x,y,angle,time") {
        return Err(damaged("no header x,y,angle,time".into()));
    }
    let mut rows = 0u64;
    for (number, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != 4 || fields.iter().any(|f| f.parse::<f64>().is_err()) {
            return Err(damaged(format!(
                "line {}: not four numbers x,y,angle,time",
                number + 2
            )));
        }
        rows += 1;
    }
    if rows != figures {
        return Err(damaged(format!("{rows} rows")));
    }
    Ok(())
}

/// A packing file of a format other than csv must read (src/formats.rs) and hold the
/// `figures` rows results.json records.
fn check_packing_rows(path: &Path, figures: u64) -> Result<()> {
    let rows = results::read_packing_rows(path).map_err(|e| {
        Error::Input(format!(
            "{e}; results.json records {figures} figures: not merged (a truncated or damaged \
             packing file)"
        ))
    })?;
    if rows.figures.len() as u64 != figures {
        return Err(Error::Input(format!(
            "{}: {} rows; results.json records {figures} figures: not merged (a truncated or \
             damaged packing file)",
            path.display(),
            rows.figures.len()
        )));
    }
    Ok(())
}

/// The folder a merge writes into before it is renamed to `out`: beside it, so that the rename
/// stays on one file system; removed on drop unless [`Staging::finish`] moved it into place,
/// so that a failed merge leaves no half-written `out`.
struct Staging {
    path: PathBuf,
    done: bool,
}

impl Staging {
    /// The staging folders' names for `out`: this, then the merging process's id.
    fn prefix(out: &Path) -> Option<String> {
        let name = out.file_name()?.to_string_lossy();
        Some(format!(".{name}.merge-tmp"))
    }

    fn create(out: &Path) -> Result<Staging> {
        let parent = match out.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let prefix = Staging::prefix(out)
            .ok_or_else(|| Error::Input(format!("--out {}: not a folder name", out.display())))?;
        Staging::remove_stale(&parent, out);
        let path = parent.join(format!("{prefix}{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).map_err(|e| {
            Error::Input(format!("--out {}: cannot write there: {e}", out.display()))
        })?;
        Ok(Staging { path, done: false })
    }

    /// Removes the staging folders of earlier merges into `out` whose process has ended (a
    /// SIGKILL or a power cut mid-merge).
    fn remove_stale(parent: &Path, out: &Path) {
        let Some(prefix) = Staging::prefix(out) else {
            return;
        };
        let Ok(entries) = std::fs::read_dir(parent) else {
            return;
        };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let pid = name
                .strip_prefix(&prefix)
                .and_then(|pid| pid.parse::<u32>().ok());
            if pid.is_some_and(|pid| !results::process_running(pid)) {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
    }

    /// Moves the staged files into `out`: the whole folder renamed when `out` is absent (or
    /// empty), else file by file with results.json last (`out` holds files of the user's).
    fn finish(mut self, out: &Path) -> Result<()> {
        let failed = |e: std::io::Error| Error::write(out, e);
        if out.exists() && std::fs::remove_dir(out).is_err() {
            let mut names: Vec<_> = std::fs::read_dir(&self.path)
                .map_err(failed)?
                .flatten()
                .map(|e| e.file_name())
                .collect();
            names.sort_by_key(|name| name == "results.json");
            for name in names {
                std::fs::rename(self.path.join(&name), out.join(&name)).map_err(failed)?;
            }
            let _ = std::fs::remove_dir(&self.path);
        } else {
            std::fs::rename(&self.path, out).map_err(failed)?;
        }
        self.done = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// How the seeds of a series fall into its shards, from the shards' records: which shard a
/// folder is, and which are missing.
struct Layout {
    count: u64,
    first_seed: u64,
    collectors: u64,
}

impl Layout {
    /// The shard `index` (1-based): its first seed and how many.
    fn block(&self, index: u64) -> (u64, u64) {
        let (offset, share) =
            shard_seeds(self.collectors, index, self.count).expect("an index of the layout");
        (self.first_seed + offset, share)
    }

    /// The shard whose seeds are exactly `seeds` (sorted), if any.
    fn shard_of(&self, seeds: &[u64]) -> Option<u64> {
        let first = *seeds.first()?;
        (1..=self.count).find(|&index| {
            let (start, share) = self.block(index);
            start == first
                && share == seeds.len() as u64
                && seeds.iter().zip(start..).all(|(&a, b)| a == b)
        })
    }
}

/// Joins the shard folders `dirs` into `out`. Refuses unfinished shards (state files), shards
/// of different series, a seed in two folders, an incomplete set of shards (unless
/// `partial`: the result then says so), a packing file whose rows are not its record's, and an
/// `out` holding a run. Everything is written into a staging folder beside `out` first, so
/// that a failed merge leaves no `out` behind.
pub fn merge(dirs: &[PathBuf], out: &Path, partial: bool) -> Result<SeriesSummary> {
    struct Found {
        folder: usize,
        index: usize,
        results: usize,
    }
    if let Some(earlier) = results::run_files(out)?.first() {
        return Err(Error::Input(format!(
            "--out {}: holds the files of a run ({}); merge into a new folder",
            out.display(),
            earlier.display()
        )));
    }
    let mut files: Vec<ResultsFile> = Vec::new();
    let mut by_seed: BTreeMap<u64, Found> = BTreeMap::new();
    let mut key: Option<(usize, serde_json::Value)> = None;
    // the first shard record and the folder it came from
    let mut recorded: Option<(usize, ShardRecord)> = None;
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
        if let Some(shard) = file.series.as_ref().and_then(|s| s.shard) {
            match &recorded {
                None => recorded = Some((folder, shard)),
                Some((first, known))
                    if (
                        known.count,
                        known.series_first_seed,
                        known.series_collectors,
                    ) != (
                        shard.count,
                        shard.series_first_seed,
                        shard.series_collectors,
                    ) =>
                {
                    return Err(Error::Input(format!(
                        "{} (shard {}/{} of {}) and {} (shard {}/{} of {}) are shards of different \
                         series",
                        dirs[*first].display(),
                        known.index,
                        known.count,
                        seed_range(known.series_first_seed, known.series_collectors),
                        dir.display(),
                        shard.index,
                        shard.count,
                        seed_range(shard.series_first_seed, shard.series_collectors),
                    )))
                }
                Some(_) => {}
            }
        }
        for (index, run) in file.runs.iter().enumerate() {
            let this = series_key(run);
            match &key {
                None => key = Some((folder, this)),
                Some((first, known)) if *known != this => {
                    let boundary = |key: &serde_json::Value| {
                        key.get("boundary")
                            .and_then(|b| b.as_str())
                            .unwrap_or("periodic")
                            .to_string()
                    };
                    if boundary(known) != boundary(&this) {
                        return Err(Error::Input(format!(
                            "{} holds packings of --boundary {} and {} of --boundary {}: \
                             packings of different boundaries are different systems, and only \
                             shards of one series merge",
                            dirs[*first].display(),
                            boundary(known),
                            dir.display(),
                            boundary(&this)
                        )));
                    }
                    return Err(Error::Input(format!(
                        "{} and {} hold runs of different configurations: only shards of one \
                         series merge",
                        dirs[*first].display(),
                        dir.display()
                    )));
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
    let mut missing_shards = Vec::new();
    let (first, collectors) = match recorded {
        Some((_, shard)) => {
            let layout = Layout {
                count: shard.count,
                first_seed: shard.series_first_seed,
                collectors: shard.series_collectors,
            };
            // each folder must be one whole shard (a folder whose run lost its record, say
            // by a crash before its first results.json, is known by its seeds)
            let mut present = vec![false; layout.count as usize + 1];
            for (folder, dir) in dirs.iter().enumerate() {
                let seeds: Vec<u64> = by_seed
                    .iter()
                    .filter(|(_, found)| found.folder == folder)
                    .map(|(&seed, _)| seed)
                    .collect();
                let recorded_index = files[folder]
                    .series
                    .as_ref()
                    .and_then(|s| s.shard)
                    .map(|s| s.index);
                let count = seeds.len() as u64;
                let found = layout.shard_of(&seeds);
                match (found, recorded_index) {
                    (Some(index), None) => present[index as usize] = true,
                    (Some(index), Some(recorded)) if index == recorded => {
                        present[index as usize] = true
                    }
                    _ => {
                        let holds = match seeds.first() {
                            Some(&start) => seed_range(start, count),
                            None => "no seed".to_string(),
                        };
                        return Err(Error::Input(format!(
                            "{}: holds {holds}, which is not one whole shard of the series' {} \
                             shards of {} (a shard with packings missing, or of another series)",
                            dir.display(),
                            layout.count,
                            seed_range(layout.first_seed, layout.collectors)
                        )));
                    }
                }
            }
            missing_shards = (1..=layout.count)
                .filter(|&i| !present[i as usize])
                .collect();
            if !missing_shards.is_empty() && !partial {
                let described: Vec<String> = missing_shards
                    .iter()
                    .map(|&i| {
                        let (start, share) = layout.block(i);
                        format!("{i}/{} ({})", layout.count, seed_range(start, share))
                    })
                    .collect();
                return Err(Error::Input(format!(
                    "merge: shard(s) {} of the series missing: pass every shard's folder, or \
                     --partial to merge these {} alone (the result then says it is partial)",
                    described.join(", "),
                    dirs.len()
                )));
            }
            (layout.first_seed, layout.collectors)
        }
        None => {
            // folders from before shards recorded I/N: their seeds must at least be one block
            let collectors = by_seed.len() as u64;
            if let Some(missing) = (first..first + collectors).find(|s| !by_seed.contains_key(s)) {
                return Err(Error::Input(format!(
                    "merge: seed {missing} is missing (the folders hold {collectors} seeds from \
                     {first}): merge every shard of the series"
                )));
            }
            tell!(
                "warning: these folders do not record which shards (I/N) of a series they are: \
                 merge cannot tell whether shards before {} or after {} are missing",
                seed_range(first, 1),
                seed_range(first + collectors - 1, 1)
            );
            (first, collectors)
        }
    };
    let staging = Staging::create(out)?;
    let mut runs = Vec::with_capacity(by_seed.len());
    // every format present is kept (a shard may have been run with --packing-format npy,gsd)
    let mut formats = std::collections::BTreeSet::new();
    for (&seed, found) in &by_seed {
        let file = &files[found.results];
        let run = &file.runs[found.index];
        let dir = &dirs[found.folder];
        let present = results::packing_files(dir, file, found.index);
        if present.is_empty() {
            let csv = results::packing_name(dir, file, found.index, PackingFormat::Csv);
            return Err(Error::Input(format!(
                "{}: no packing file (nor one of its other formats, .npy, .xyz, .gsd) for seed \
                 {seed}: not merged",
                csv.display()
            )));
        }
        for (format, from) in present {
            let to = results::per_packing(
                &staging.path,
                "packing",
                format.extension(),
                collectors,
                seed,
            );
            let bytes = std::fs::read(&from)
                .map_err(|e| Error::Input(format!("{}: {e}", from.display())))?;
            match format {
                PackingFormat::Csv => check_packing_file(&from, &bytes, run.summary.fig_num)?,
                _ => check_packing_rows(&from, run.summary.fig_num)?,
            }
            results::write_atomic(&to, &bytes)?;
            formats.insert(format);
        }
        runs.push(run.clone());
    }
    let series = SeriesSummary {
        partial: (!missing_shards.is_empty()).then(|| PartialMerge {
            count: recorded.map_or(0, |(_, shard)| shard.count),
            missing_shards,
        }),
        packing_formats: formats.into_iter().collect(),
        ..SeriesSummary::of(first, collectors, &runs)
    };
    results::write_results(
        &staging.path.join("results.json"),
        &ResultsFile {
            runs,
            series: Some(series.clone()),
        },
    )?;
    staging.finish(out)?;
    Ok(series)
}
