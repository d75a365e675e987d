//! results.json (the thesis code's schema plus polyrsa's extra keys, DESIGN.md "Contracts") and
//! packing.csv. Files are written to a temporary name and renamed, so a crash never leaves a
//! truncated file behind.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::Boundary;
use crate::engine::{Config, IterationRecord, Outcome, StopReason};
use crate::error::{short_number, Error, Result};
use crate::formats::PackingFormat;
use crate::kernel::Figure;
use crate::shape::Disk;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ResultsFile {
    pub runs: Vec<RunRecord>,
    /// `polyrsa run`'s series as a whole (absent from the thesis code's files and benches)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series: Option<SeriesSummary>,
}

/// Mean, standard deviation and standard error of the mean.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Statistics {
    pub mean: f64,
    /// None with fewer than two values
    pub sd: Option<f64>,
    pub se: Option<f64>,
}

impl Statistics {
    pub fn of(values: &[f64]) -> Option<Statistics> {
        let n = values.len() as f64;
        if values.is_empty() {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n;
        let sd = (values.len() > 1)
            .then(|| (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
        Some(Statistics {
            mean,
            sd,
            se: sd.map(|sd| sd / n.sqrt()),
        })
    }
}

/// A series of packings (`--collectors N --seed S`: seeds S..S+N-1) at a glance, so that a
/// script can tell a final result from a partial one without reading stderr.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SeriesSummary {
    pub first_seed: u64,
    pub collectors: u64,
    /// packings with a record so far, and how many of them are saturated
    pub packings: u64,
    pub saturated: u64,
    /// the packing fraction over the saturated packings only
    pub theta: Option<Statistics>,
    /// the seeds not finished yet (no record, or not saturated), as inclusive ranges
    /// [first, last] in the series' order: what `run --resume` makes (absent when none)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unfinished: Vec<[u64; 2]>,
    /// a shard's place in its series (`run --shard I/N`; absent otherwise)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardRecord>,
    /// a merge of only some of a series' shards (`merge --partial`; absent otherwise)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialMerge>,
    /// the formats of the packing files (`run --packing-format`: csv, npy, xyz, gsd); absent
    /// when csv alone, the default
    #[serde(
        default = "crate::formats::csv_only",
        skip_serializing_if = "crate::formats::only_csv"
    )]
    pub packing_formats: Vec<PackingFormat>,
    /// accuracy mode (`run --until-se E`; absent otherwise): its target, its upper bound and
    /// whether the target was reached (`collectors` is then the stopping count)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until_se: Option<UntilSeRecord>,
}

/// What results.json's series says of accuracy mode (`run --until-se E`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UntilSeRecord {
    /// the standard error of theta asked for
    pub target: f64,
    /// the most packings the series may make (`--collectors`, else 100,000)
    pub upper_bound: u64,
    /// whether the first `collectors` packings, all saturated, have a standard error of theta
    /// at most `target` (false while the series is unfinished, and where it made its upper
    /// bound without reaching it)
    pub reached: bool,
}

/// Shard `index` of `count` (`run --shard I/N`) of the series of `series_collectors` packings
/// from seed `series_first_seed`: what `merge` needs to tell a complete set of shards from one
/// without its first or last shard, which their seeds alone cannot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardRecord {
    pub index: u64,
    pub count: u64,
    pub series_first_seed: u64,
    pub series_collectors: u64,
}

/// The shards (1-based, of `count`) a partial merge went without: its series is not whole.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartialMerge {
    pub count: u64,
    pub missing_shards: Vec<u64>,
}

impl SeriesSummary {
    pub fn of(first_seed: u64, collectors: u64, runs: &[RunRecord]) -> SeriesSummary {
        let saturated: Vec<f64> = runs
            .iter()
            .filter(|r| r.summary.saturated == Some(true))
            .map(|r| r.summary.density)
            .collect();
        // the places in the series (seed - first, wrapping) of the saturated packings
        let mut done: Vec<u64> = runs
            .iter()
            .enumerate()
            .filter(|(_, r)| r.summary.saturated == Some(true))
            .map(|(i, r)| {
                r.configuration
                    .seed
                    .unwrap_or(i as u64)
                    .wrapping_sub(first_seed)
            })
            .filter(|&k| k < collectors)
            .collect();
        done.sort_unstable();
        done.dedup();
        let mut unfinished = Vec::new();
        let mut next = 0u64;
        let mut gap = |from: u64, to: u64| {
            // places from..=to, as seed ranges (split where the seeds wrap past u64::MAX)
            let (a, b) = (first_seed.wrapping_add(from), first_seed.wrapping_add(to));
            if a <= b {
                unfinished.push([a, b]);
            } else {
                unfinished.push([a, u64::MAX]);
                unfinished.push([0, b]);
            }
        };
        for &k in &done {
            if k > next {
                gap(next, k - 1);
            }
            next = k + 1;
        }
        if next < collectors {
            gap(next, collectors - 1);
        }
        SeriesSummary {
            first_seed,
            collectors,
            packings: runs.len() as u64,
            saturated: saturated.len() as u64,
            theta: Statistics::of(&saturated),
            unfinished,
            shard: None,
            partial: None,
            packing_formats: crate::formats::csv_only(),
            until_se: None,
        }
    }

    /// Every packing of the series is there and saturated.
    pub fn complete(&self) -> bool {
        self.packings == self.collectors && self.saturated == self.collectors
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    pub configuration: Configuration,
    pub iterations: Vec<IterationRecord>,
    pub summary: Summary,
}

/// The thesis keys first (spelling included), then polyrsa's, which the thesis's own files lack.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Configuration {
    pub fig_radiuses: Vec<f64>,
    pub fig_positions: Vec<[f64; 2]>,
    pub cell_num_world_size: [u32; 2],
    pub cell_size: f64,
    pub added_fig_num: u32,
    pub voxel_removal_treshold: f64,
    pub voxel_num_treshold: f64,
    pub fig_area: f64,
    pub fig_radius: f64,
    pub version: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backend: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<String>,
    /// "f64" or "f32" (absent from the thesis code's files and from f64 runs before it existed)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision: Option<String>,
    /// the single build's overlap margin, in lengths (kernels/rsa.h); absent for f64
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overlap_margin: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_range: Option<f64>,
    /// "free" or "wall" (`--boundary`); absent for a periodic box, so that a periodic run's
    /// record is the one polyrsa wrote before boundaries existed (and the thesis code's files
    /// read as periodic)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary: Option<String>,
    /// which of K (`added`), T (`threshold`), the cap (`voxel_cap`) and `precision` polyrsa
    /// chose (`auto`)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub auto: Vec<String>,
    /// the series' first voxel cap, when `run --resume --voxel-cap` changed it and this
    /// packing was made (or continued) under the new one, `voxel_num_treshold`: it then
    /// differs from the packing of an uninterrupted series
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voxel_cap_changed_from: Option<u64>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub voxel_fraction: f64,
    pub fig_num: u64,
    pub density: f64,
    pub total_time: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturated: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<u64>,
    /// dimensionless time at the end
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop: Option<StopReason>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interrupted: Option<bool>,
    /// iterations whose split the voxel cap refused (the thesis silently warped these)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub splits_refused: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remaining_voxels: Option<u64>,
}

impl RunRecord {
    pub fn new(config: &Config, outcome: &Outcome) -> RunRecord {
        let disks = config.shape.disks();
        let p = &outcome.params;
        let density = outcome.figures.len() as f64 * config.shape.area() / config.world_area();
        RunRecord {
            configuration: Configuration {
                fig_radiuses: disks.iter().map(|d| d.r).collect(),
                fig_positions: disks.iter().map(|d| [d.x, d.y]).collect(),
                cell_num_world_size: [config.cells_x, config.cells_y],
                cell_size: p.cell_size,
                added_fig_num: config.added,
                voxel_removal_treshold: config.threshold,
                voxel_num_treshold: config.voxel_cap as f64,
                fig_area: config.shape.area(),
                fig_radius: config.shape.enclosing_radius(),
                version: format!("polyrsa {}", env!("CARGO_PKG_VERSION")),
                seed: Some(config.seed),
                backend: Some(outcome.backend.to_string()),
                device: Some(outcome.device.clone()),
                pipeline: Some(config.pipeline.name().to_string()),
                precision: Some(config.precision.name().to_string()),
                overlap_margin: config.overlap_margin(),
                angle_range: Some(p.angle_range),
                boundary: (!config.boundary.is_periodic())
                    .then(|| config.boundary.name().to_string()),
                auto: config.auto.clone(),
                voxel_cap_changed_from: None,
            },
            iterations: outcome.iterations.clone(),
            summary: Summary {
                voxel_fraction: p.voxel_side / p.cell_size,
                fig_num: outcome.figures.len() as u64,
                density,
                total_time: outcome.total_seconds,
                saturated: Some(outcome.saturated()),
                iterations: Some(outcome.iterations.len() as u64),
                time: Some(outcome.iterations.last().map_or(0.0, |r| r.data.time)),
                stop: Some(outcome.stop),
                interrupted: Some(outcome.stop == StopReason::Interrupted),
                splits_refused: Some(outcome.splits_refused),
                remaining_voxels: Some(outcome.remaining_voxels.len() as u64),
            },
        }
    }
}

impl Configuration {
    /// The disks of the (centred) shape this run used.
    pub fn disks(&self) -> Vec<Disk> {
        self.fig_radiuses
            .iter()
            .zip(&self.fig_positions)
            .map(|(&r, &[x, y])| Disk { x, y, r })
            .collect()
    }
}

/// A temporary's name is its file's name, this mark and the writer's process id.
const TEMPORARY_MARK: &str = ".tmp";

/// The process id in `name` when it is an atomic write's temporary (`NAME.tmpPID`, NAME not
/// empty).
fn temporary_writer(name: &str) -> Option<u32> {
    let (stem, pid) = name.rsplit_once(TEMPORARY_MARK)?;
    let all_digits = !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit());
    if stem.is_empty() || !all_digits {
        return None;
    }
    pid.parse().ok()
}

/// Whether process `pid` is running (a process we may not signal is running too).
pub fn process_running(pid: u32) -> bool {
    #[cfg(unix)]
    {
        let Ok(pid) = libc::pid_t::try_from(pid) else {
            return false;
        };
        // SAFETY: signal 0 only asks whether the process exists; nothing is sent
        let answer = unsafe { libc::kill(pid, 0) };
        answer == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

/// Removes the atomic-write temporaries (`NAME.tmpPID`) in `folder` whose writer is no longer
/// running: what a SIGKILL or a power cut left mid-write. Done once per folder per process,
/// the first time polyrsa writes there; another polyrsa still writing there keeps its own
/// (its process is running), as do temporaries of this process. Failures are ignored: the
/// leftovers are clutter, not data.
pub fn remove_stale_temporaries(folder: &Path) {
    static SWEPT: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());
    let folder = if folder.as_os_str().is_empty() {
        Path::new(".")
    } else {
        folder
    };
    {
        let mut swept = SWEPT
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if swept.iter().any(|done| done == folder) {
            return;
        }
        swept.push(folder.to_path_buf());
    }
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    let this = std::process::id();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(temporary_writer) else {
            continue;
        };
        let is_file = entry.file_type().is_ok_and(|kind| kind.is_file());
        if is_file && pid != this && !process_running(pid) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// A run's shape and world as its results.json records them, validated
/// ([`recorded_geometry`]).
#[derive(Clone, Debug)]
pub struct RecordedGeometry {
    /// the (centred) shape's disks
    pub disks: Vec<Disk>,
    /// the world's sides, x and y
    pub world: [f64; 2],
    /// what lies beyond the box's edges (`configuration.boundary`)
    pub boundary: Boundary,
}

impl RecordedGeometry {
    /// The shape and world of a record polyrsa has just made (not validated: see
    /// [`recorded_geometry`] for a record read from a file).
    pub fn of(run: &RunRecord) -> RecordedGeometry {
        let c = &run.configuration;
        let [cells_x, cells_y] = c.cell_num_world_size;
        RecordedGeometry {
            disks: c.disks(),
            world: [cells_x as f64 * c.cell_size, cells_y as f64 * c.cell_size],
            boundary: Boundary::from_name(c.boundary.as_deref()).unwrap_or_default(),
        }
    }
}

/// The shape and world of a run's record, refused (exit 2, naming `what` and the field) when
/// they cannot describe a packing polyrsa wrote: disks that are not as many radii as positions,
/// not finite or not positive; a cell size that is not a positive finite length or is below the
/// shape's enclosing diameter (the engine refuses those); a world whose area overflows; or a
/// recorded density that does not follow from the same record's figure count, figure area and
/// world (a changed cell_size or world size shows there). `check` and `analyze` both read
/// results.json through it, so a damaged file is an input error there, never an abort.
pub fn recorded_geometry(run: &RunRecord, what: &str) -> Result<RecordedGeometry> {
    let c = &run.configuration;
    let bad = |message: String| Err(Error::Input(format!("{what}: {message}")));
    if c.fig_radiuses.len() != c.fig_positions.len()
        || c.fig_positions.iter().flatten().any(|v| !v.is_finite())
    {
        return bad(
            "fig_radiuses and fig_positions must be as many, with finite positions".to_string(),
        );
    }
    let disks = c.disks();
    if disks.is_empty() || disks.iter().any(|d| !(d.r > 0.0 && d.r.is_finite())) {
        return bad("fig_radiuses must be positive".to_string());
    }
    if !(c.cell_size.is_finite() && c.cell_size > 0.0) {
        return bad(format!(
            "cell_size {} must be a positive, finite length",
            short_number(c.cell_size)
        ));
    }
    let diameter = 2.0
        * disks
            .iter()
            .map(|d| d.x.hypot(d.y) + d.r)
            .fold(0.0, f64::max);
    if c.cell_size < diameter * (1.0 - 1e-12) {
        return bad(format!(
            "cell_size {} is below the shape's enclosing diameter {} (polyrsa never writes \
             that)",
            short_number(c.cell_size),
            short_number(diameter)
        ));
    }
    let Some(boundary) = Boundary::from_name(c.boundary.as_deref()) else {
        return bad(format!(
            "boundary {:?} is not one polyrsa writes (periodic, free or wall)",
            c.boundary.as_deref().unwrap_or_default()
        ));
    };
    let [cells_x, cells_y] = c.cell_num_world_size;
    if cells_x == 0 || cells_y == 0 {
        return bad(format!(
            "cell_num_world_size {cells_x}x{cells_y} must be at least one cell each way"
        ));
    }
    let world = [cells_x as f64 * c.cell_size, cells_y as f64 * c.cell_size];
    let area = world[0] * world[1];
    if !area.is_finite() {
        return bad(format!(
            "cell_size {} makes the world area overflow",
            short_number(c.cell_size)
        ));
    }
    if !(c.fig_area.is_finite() && c.fig_area > 0.0) {
        return bad(format!(
            "fig_area {} must be a positive, finite area",
            short_number(c.fig_area)
        ));
    }
    let recorded = run.summary.density;
    let implied = run.summary.fig_num as f64 * c.fig_area / area;
    if !recorded.is_finite() || (recorded - implied).abs() > 1e-6 * implied.max(recorded) {
        return bad(format!(
            "the geometry disagrees with itself: fig_num {} x fig_area {} / world {} x {} \
             (cell_num_world_size {cells_x}x{cells_y}, cell_size {}) is density {}, but \
             density is {}; one of cell_size, cell_num_world_size, fig_area, fig_num or \
             density was changed",
            run.summary.fig_num,
            short_number(c.fig_area),
            short_number(world[0]),
            short_number(world[1]),
            short_number(c.cell_size),
            short_number(implied),
            short_number(recorded)
        ));
    }
    Ok(RecordedGeometry {
        disks,
        world,
        boundary,
    })
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, &mut |out| out.write_all(bytes))
}

/// Writes what `fill` produces to `path` through a temporary file in the same folder, flushed
/// to the disk, then renamed over `path`: a crash or a full disk at any moment leaves either
/// the old file or the new one, never a truncated one. A failed write removes the temporary.
pub fn write_atomic_with(
    path: &Path,
    fill: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    if let Some(folder) = path.parent() {
        remove_stale_temporaries(folder);
    }
    let temporary = temporary_of(path);
    let written = (|| {
        let file = std::fs::File::create(&temporary)?;
        let mut out = BufWriter::with_capacity(1 << 16, file);
        fill(&mut out)?;
        let file = out.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&temporary, path)
    })();
    written.map_err(|e| {
        let _ = std::fs::remove_file(&temporary);
        Error::write(path, e)
    })
}

/// [`write_atomic_with`] for a writer that opens its file itself (the GSD layer): `fill`
/// writes the whole file at the temporary path it is given, flushed to the disk, which is then
/// renamed over `path`. A failed write removes the temporary.
pub fn write_atomic_file(
    path: &Path,
    fill: &mut dyn FnMut(&Path) -> std::io::Result<()>,
) -> Result<()> {
    if let Some(folder) = path.parent() {
        remove_stale_temporaries(folder);
    }
    let temporary = temporary_of(path);
    let written = fill(&temporary).and_then(|()| std::fs::rename(&temporary, path));
    written.map_err(|e| {
        let _ = std::fs::remove_file(&temporary);
        Error::write(path, e)
    })
}

/// The temporary an atomic write of `path` writes first (`NAME.tmpPID`).
fn temporary_of(path: &Path) -> PathBuf {
    let mut temporary = path.as_os_str().to_owned();
    temporary.push(format!("{TEMPORARY_MARK}{}", std::process::id()));
    PathBuf::from(temporary)
}

pub fn write_results(path: &Path, results: &ResultsFile) -> Result<()> {
    let text = serde_json::to_string_pretty(results).map_err(|e| Error::encode(path, e))?;
    write_atomic(path, text.as_bytes())
}

pub fn read_results(path: &Path) -> Result<ResultsFile> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::Input(format!("{}: line {}: {e}", path.display(), e.line())))
}

/// packing.csv: `x,y,angle,time`, one placed figure per row in placement order, world
/// coordinates, angle in radians, dimensionless time of placement. Numbers are written in the
/// shortest form that reads back to the same bits.
pub fn write_packing(path: &Path, figures: &[Figure], times: &[f64]) -> Result<()> {
    write_csv(path, figures, Some(times))
}

/// [`write_packing`], or without times (`x,y,angle`: a conversion of a file that had none).
pub fn write_csv(path: &Path, figures: &[Figure], times: Option<&[f64]>) -> Result<()> {
    let header: &[u8] = match times {
        Some(_) => b"x,y,angle,time\n",
        None => b"x,y,angle\n",
    };
    write_rows(path, header, figures, times, &|text, f, t| match t {
        Some(t) => writeln!(text, "{},{},{},{}", f.x, f.y, f.angle, t),
        None => writeln!(text, "{},{},{}", f.x, f.y, f.angle),
    })
}

/// One row of a text packing file: the figure and its time (if the file has times) appended
/// to the buffer.
pub type RowWriter = dyn Fn(&mut Vec<u8>, &Figure, Option<f64>) -> std::io::Result<()> + Sync;

/// Writes a text packing file atomically: `header`, then a row per figure by `row`.
///
/// Formatting the numbers is most of the cost (64,000 rows: about 35 ms on one core), so the
/// rows are formatted in parallel, a window at a time (bounded memory), and written in order.
pub fn write_rows(
    path: &Path,
    header: &[u8],
    figures: &[Figure],
    times: Option<&[f64]>,
    row: &RowWriter,
) -> Result<()> {
    const ROWS_PER_TASK: usize = 8192;
    const ROWS_PER_WINDOW: usize = 64 * ROWS_PER_TASK;
    let format = |(start, figures): (usize, &[Figure])| {
        let mut text = Vec::with_capacity(figures.len() * 80);
        for (k, f) in figures.iter().enumerate() {
            row(&mut text, f, times.map(|t| t[start + k]))?;
        }
        Ok(text)
    };
    write_atomic_with(path, &mut |out| {
        out.write_all(header)?;
        for (window, figures) in figures.chunks(ROWS_PER_WINDOW).enumerate() {
            let texts: std::io::Result<Vec<Vec<u8>>> = figures
                .par_chunks(ROWS_PER_TASK)
                .enumerate()
                .map(|(task, chunk)| (window * ROWS_PER_WINDOW + task * ROWS_PER_TASK, chunk))
                .map(format)
                .collect();
            for text in texts? {
                out.write_all(&text)?;
            }
        }
        Ok(())
    })
}

/// Reads the figures of a packing file of any format (csv, npy, xyz, gsd: by its extension).
pub fn read_packing(path: &Path) -> Result<Vec<Figure>> {
    Ok(read_packing_rows(path)?.figures)
}

/// A packing file's rows: the figures, and their times of placement when the file has them (the
/// thesis code's CSV files have none, nor a GSD file of another program's).
pub struct PackingRows {
    pub figures: Vec<Figure>,
    pub times: Option<Vec<f64>>,
}

/// Reads a packing file of any format (by its extension: src/formats.rs); a file that does not
/// parse is bad input naming the file (and the line or row).
pub fn read_packing_rows(path: &Path) -> Result<PackingRows> {
    crate::formats::read(path)
}

/// Reads a packing.csv; a bad row is an error naming the file and the line.
pub fn read_csv(path: &Path) -> Result<PackingRows> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
    let Some(header) = text.lines().next() else {
        return Err(Error::Input(format!(
            "{}: empty: no header line (x,y,angle,time)",
            path.display()
        )));
    };
    // the first three columns are read as x, y and angle whatever the header says: a file whose
    // header names others is not a packing file
    let named: Vec<&str> = header.split(',').map(str::trim).take(3).collect();
    if named != ["x", "y", "angle"] {
        return Err(Error::Input(format!(
            "{}: line 1: the header must begin x,y,angle (x,y,angle,time as polyrsa writes it), \
             found {header:?}",
            path.display()
        )));
    }
    let time_column = header.split(',').position(|h| h.trim() == "time");
    let columns = header.split(',').count();
    let mut figures = Vec::new();
    let mut times = time_column.map(|_| Vec::new());
    for (number, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        // a number the header does not name is not read: a row that has one is damaged
        if fields.len() > columns {
            return Err(Error::Input(format!(
                "{}: line {}: {} fields where the header ({header:?}) names {columns}",
                path.display(),
                number + 1,
                fields.len()
            )));
        }
        let value = |k: usize| -> Result<f64> {
            fields
                .get(k)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    Error::Input(format!(
                        "{}: line {}: expected x,y,angle{} numbers, found {line:?}",
                        path.display(),
                        number + 1,
                        if time_column.is_some() { ",time" } else { "" }
                    ))
                })
        };
        figures.push(Figure {
            x: value(0)?,
            y: value(1)?,
            angle: value(2)?,
        });
        if let (Some(times), Some(column)) = (times.as_mut(), time_column) {
            times.push(value(column)?);
        }
    }
    Ok(PackingRows { figures, times })
}

/// The packing file of run `index` in a folder: packing.csv for a single run, else packing_SEED.csv.
/// The one naming rule of a run's files: a series of several packings (`--collectors` > 1)
/// names each packing's files by its seed (packing_SEED.csv, state_SEED.bin, snapshots_SEED),
/// a single packing does not (packing.csv, state.bin, snapshots).
pub fn per_packing(dir: &Path, stem: &str, extension: &str, collectors: u64, seed: u64) -> PathBuf {
    match collectors {
        1 => dir.join(format!("{stem}{extension}")),
        _ => dir.join(format!("{stem}_{seed}{extension}")),
    }
}

/// Is `name` one of per_packing's names for `stem` and `extension` (any seed)?
pub fn is_per_packing(name: &str, stem: &str, extension: &str) -> bool {
    name == format!("{stem}{extension}")
        || name
            .strip_prefix(&format!("{stem}_"))
            .and_then(|rest| rest.strip_suffix(extension))
            .is_some_and(|seed| seed.parse::<u64>().is_ok())
}

/// The files and folders a run leaves in its output folder (results::per_packing's names,
/// series.json, and the pictures and analysis folders), sorted: what `run` refuses to
/// overwrite without --force.
pub fn run_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::Input(format!("--out {}: {e}", dir.display()))),
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .filter(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            is_run_file(&name) || name == "pictures" || name == "analysis"
        })
        .map(|entry| entry.path())
        .collect();
    files.sort();
    Ok(files)
}

/// Is `name` a packing file of any format (packing.csv, packing_SEED.gsd, ...)?
pub fn is_packing_file(name: &str) -> bool {
    PackingFormat::ALL
        .iter()
        .any(|f| is_per_packing(name, "packing", f.extension()))
}

/// A name `run` gives a file or folder at the top of its output folder.
fn is_run_file(name: &str) -> bool {
    name == "results.json"
        || name == "series.json"
        || is_packing_file(name)
        || is_per_packing(name, "state", ".bin")
        || is_per_packing(name, "snapshots", "")
}

/// `name` without the `.tmpPID` of a temporary left by a killed write (write_atomic_with).
fn without_temporary(name: &str) -> &str {
    match name.rsplit_once(".tmp") {
        Some((stem, pid)) if !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()) => stem,
        _ => name,
    }
}

/// Is `name` a file polyrsa writes into the folder `folder` of a run (pictures/: `draw` and
/// `plot`; analysis/: `analyze`; snapshots*/: `run --snapshots`)? Only these are removed with
/// an old run: a user's file beside them stays.
pub fn is_own_file(folder: &str, name: &str) -> bool {
    let name = without_temporary(name);
    let picture = |stems: &dyn Fn(&str) -> bool| {
        name.rsplit_once('.')
            .is_some_and(|(stem, ext)| (ext == "png" || ext == "svg") && stems(stem))
    };
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    match folder {
        "pictures" => picture(&|stem| {
            is_per_packing(stem, "packing", "")
                || stem == "iterations"
                || stem == "density"
                || stem
                    .strip_prefix("iteration_")
                    .and_then(|rest| rest.split_once('_'))
                    .is_some_and(|(number, _)| digits(number))
        }),
        "analysis" => {
            matches!(
                name,
                "analysis.json" | "theta_t.csv" | "g_r.csv" | "angles.csv" | "density_profile.csv"
            ) || picture(&|stem| {
                matches!(
                    stem,
                    "theta_t" | "approach" | "g_r" | "angles" | "density_profile"
                )
            })
        }
        _ if is_per_packing(folder, "snapshots", "") => name
            .strip_prefix("iteration_")
            .and_then(|rest| rest.strip_suffix(".json"))
            .is_some_and(digits),
        _ => false,
    }
}

/// Removes an earlier run's files from its output folder (those of [`run_files`]): the files at
/// the top, and in its folders only the files polyrsa wrote ([`is_own_file`]), each folder
/// then removed if nothing else is left in it. A left-over temporary of a run file
/// (`results.json.tmp123`, from a killed write) goes too.
pub fn remove_run_files(dir: &Path) -> Result<()> {
    let cannot = |path: &Path, e: std::io::Error| {
        Error::Input(format!("--force: cannot remove {}: {e}", path.display()))
    };
    let entries = std::fs::read_dir(dir).map_err(|e| cannot(dir, e))?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        let folder = matches!(name.as_str(), "pictures" | "analysis")
            || is_per_packing(&name, "snapshots", "");
        if folder && path.is_dir() {
            let inner = std::fs::read_dir(&path).map_err(|e| cannot(&path, e))?;
            for file in inner.flatten() {
                let file_name = file.file_name().to_string_lossy().into_owned();
                if is_own_file(&name, &file_name) && !file.path().is_dir() {
                    std::fs::remove_file(file.path()).map_err(|e| cannot(&file.path(), e))?;
                }
            }
            // kept when a user's file is left in it
            let _ = std::fs::remove_dir(&path);
        } else if is_run_file(without_temporary(&name)) && !path.is_dir() {
            std::fs::remove_file(&path).map_err(|e| cannot(&path, e))?;
        }
    }
    Ok(())
}

/// The packing file of run `index` in a results.json (its series summary says how many
/// packings the run was for; older files without one: how many runs it holds): packing.csv or
/// packing_SEED.csv, or where there is none, the first present of the other formats in
/// [`PackingFormat::ALL`]'s order (npy, xyz, gsd). None present: the csv's name, which the
/// reader then reports missing.
pub fn packing_path(dir: &Path, results: &ResultsFile, index: usize) -> PathBuf {
    packing_files(dir, results, index)
        .into_iter()
        .next()
        .map(|(_, path)| path)
        .unwrap_or_else(|| packing_name(dir, results, index, PackingFormat::Csv))
}

/// The packing files of run `index` present in `dir`, in [`PackingFormat::ALL`]'s order.
pub fn packing_files(
    dir: &Path,
    results: &ResultsFile,
    index: usize,
) -> Vec<(PackingFormat, PathBuf)> {
    PackingFormat::ALL
        .into_iter()
        .map(|format| (format, packing_name(dir, results, index, format)))
        .filter(|(_, path)| path.is_file())
        .collect()
}

/// The name of run `index`'s packing file in `format` (whether or not it exists).
pub fn packing_name(
    dir: &Path,
    results: &ResultsFile,
    index: usize,
    format: PackingFormat,
) -> PathBuf {
    let collectors = results
        .series
        .as_ref()
        .map_or(results.runs.len() as u64, |s| s.collectors);
    let seed = results.runs[index]
        .configuration
        .seed
        .unwrap_or(index as u64);
    per_packing(dir, "packing", format.extension(), collectors, seed)
}
