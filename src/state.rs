//! The state file of an unfinished packing (`state.bin`, `state_SEED.bin` with --collectors):
//! everything `polyrsa run --resume` needs to go on as if it had never stopped.
//!
//! The packing is a function of (seed, iteration): the random stream is Philox keyed by the seed
//! and counted by (iteration, item). So the state is the configuration, the figures with their
//! placement times, the voxels, the voxel sizes, the iteration records (whose number is the
//! iteration to come and whose last `time` is the dimensionless time), splits_refused and the
//! seconds spent. The neighbour grid is not stored: inserting the figures in index order
//! rebuilds it exactly.
//!
//! Layout, little-endian:
//! ```text
//! "polyrsa state v2\n"            17 bytes
//! header length                   u64
//! header                          JSON (serde_json with float_roundtrip: f64 read back exact)
//! figures                         figure_count x (x, y, angle) f64
//! placement times                 figure_count x f64
//! voxels                          voxel_count x (x, y, angle) f64
//! checksum                        u64, CRC-32 (format 3) or FNV-1a 64 (format 2) of all before it
//! ```
//! The starting state (header `start`, written before the first iteration) has no arrays: no
//! figures yet, and its voxels are the configuration's initial ones, which reading makes again.
//! The arrays are raw f64 bits (a packing's voxels reach 10^7 and more; text would triple them).
//! An f32 run (header `precision`) stores its own cell-relative arrays instead, each figure and
//! voxel as (cell, x, y, angle): the cell index and the f32 fractions, exact as f64, so that it
//! resumes bit for bit.

use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::backend::ptx_cache::Fnv;
use crate::config::Boundary;
use crate::engine::{Config, IterationRecord, Outcome, StopReason};
use crate::error::{Error, Result};
use crate::formats::PackingFormat;
use crate::kernel::{single, Arrays, Double, Precision, PrecisionKind, Single, SingleArrays};
use crate::kernel::{Figure, Params, Voxel};
use crate::pipeline::PipelineKind;
use crate::shape::{Disk, Shape};

const MAGIC: &[u8; 17] = b"polyrsa state v2\n";
/// Format 3 checks the file with CRC-32; format 2 (still read) with FNV-1a, byte by byte, which
/// was about half of a checkpoint's time on the CPU (700^2 cells, 2 cores: 0.11-0.39 s a
/// checkpoint with it, 0.08-0.23 s with CRC-32). One checkpoint of a 3162^2 packing took about
/// 6.5 s on an H200 host with FNV; not measured there with CRC-32.
const FORMAT: u32 = 3;
const FNV_FORMAT: u32 = 2;

/// The run a packing belongs to: `polyrsa run --collectors N --seed S` makes seeds S..S+N-1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Series {
    pub first_seed: u64,
    pub collectors: u64,
}

impl Series {
    pub fn seeds(&self) -> impl Iterator<Item = u64> {
        let first = self.first_seed;
        (0..self.collectors).map(move |k| first.wrapping_add(k))
    }

    /// The place of `seed` in the series (0 for the first seed), if it is one of its seeds:
    /// arithmetic, never a walk over the seeds (a series may have 2^64 - 1 of them).
    pub fn index_of(&self, seed: u64) -> Option<u64> {
        let k = seed.wrapping_sub(self.first_seed);
        (k < self.collectors).then_some(k)
    }

    pub fn contains(&self, seed: u64) -> bool {
        self.index_of(seed).is_some()
    }
}

/// An unfinished packing as saved: its configuration, its series and how far it got.
pub struct SavedPacking {
    pub config: Config,
    pub series: Series,
    /// as the run returned it; `backend` reads "saved" (the resumed run reports its own)
    pub outcome: Outcome,
    /// the backend the packing ran on ("cpu" or "cuda"), which a resume keeps by default
    pub backend: String,
}

#[derive(Serialize, Deserialize, PartialEq, Debug)]
struct SavedConfig {
    /// the centred disks (Shape::from_centred_disks gives the shape back bit for bit)
    disks: Vec<Disk>,
    cells_x: u32,
    cells_y: u32,
    cell_size: Option<f64>,
    added: u32,
    threshold: f64,
    voxel_cap: u64,
    seed: u64,
    pipeline: PipelineKind,
    /// absent from files written before f32 existed: those are f64
    #[serde(default = "f64_precision")]
    precision: PrecisionKind,
    /// absent from files written before boundaries existed: those are periodic
    #[serde(default)]
    boundary: Boundary,
    #[serde(default)]
    auto: Vec<String>,
    max_iterations: Option<u64>,
    max_seconds: Option<f64>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: u32,
    version: String,
    config: SavedConfig,
    series: Series,
    stop: StopReason,
    total_seconds: f64,
    splits_refused: u64,
    voxel_side: f64,
    voxel_angle: f64,
    /// the first `fine_voxels` voxels have the fine size, the rest twice it
    fine_voxels: u32,
    /// stage E's cover depth (rsa_voxel_covered) for the next iteration
    cover_depth: u32,
    figure_count: u64,
    voxel_count: u64,
    backend: String,
    device: String,
    iterations: Vec<IterationRecord>,
    /// the starting state (write_start): no figures, and the configuration's initial voxels,
    /// which are not stored (reading makes them again, as a fresh packing does)
    #[serde(default)]
    start: bool,
}

/// The state file of the packing with `seed` in a folder (the packing.csv naming).
pub fn state_path(dir: &Path, series: &Series, seed: u64) -> PathBuf {
    crate::results::per_packing(dir, "state", ".bin", series.collectors, seed)
}

/// The state files in a folder (state.bin and state_SEED.bin), sorted by name.
pub fn state_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| Error::Input(format!("--resume {}: {e}", dir.display())))?;
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|entry| entry.path())
        .filter(|path| {
            path.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| crate::results::is_per_packing(n, "state", ".bin"))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The checksum of a state file: CRC-32 (crc32fast, several GB/s), zero-extended to the 8
/// bytes the layout keeps for it, or FNV-1a for format 2. A reader runs both over the magic and
/// the header, then keeps the one the header's format names.
struct Checksum {
    crc: Option<crc32fast::Hasher>,
    fnv: Option<Fnv>,
}

impl Checksum {
    fn crc() -> Self {
        Checksum {
            crc: Some(crc32fast::Hasher::new()),
            fnv: None,
        }
    }

    fn either() -> Self {
        Checksum {
            crc: Some(crc32fast::Hasher::new()),
            fnv: Some(Fnv::new()),
        }
    }

    fn update(&mut self, bytes: &[u8]) {
        if let Some(crc) = &mut self.crc {
            crc.update(bytes);
        }
        if let Some(fnv) = &mut self.fnv {
            fnv.update(bytes);
        }
    }

    /// Keeps only the checksum of `format`.
    fn keep(&mut self, format: u32) {
        match format == FNV_FORMAT {
            true => self.crc = None,
            false => self.fnv = None,
        }
    }

    fn value(&self) -> u64 {
        match (&self.crc, &self.fnv) {
            (Some(crc), _) => u64::from(crc.clone().finalize()),
            (None, Some(fnv)) => fnv.0,
            (None, None) => 0,
        }
    }
}

struct HashingWriter<'a> {
    inner: &'a mut dyn Write,
    hash: Checksum,
}

impl Write for HashingWriter<'_> {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(bytes)?;
        self.hash.update(&bytes[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

fn f64_precision() -> PrecisionKind {
    PrecisionKind::F64
}

/// Numbers per figure and per voxel in the arrays of a state file of this precision.
fn values_per_item(precision: PrecisionKind) -> usize {
    match precision {
        PrecisionKind::F64 => 3,
        PrecisionKind::F32 => 4,
    }
}

fn put_f64s(out: &mut impl Write, values: impl Iterator<Item = f64>) -> std::io::Result<()> {
    let mut block = Vec::with_capacity(8 * 4096);
    for v in values {
        block.extend_from_slice(&v.to_le_bytes());
        if block.len() == block.capacity() {
            out.write_all(&block)?;
            block.clear();
        }
    }
    out.write_all(&block)
}

/// Writes the state file atomically (temporary file, then rename).
pub fn write_state(path: &Path, config: &Config, series: &Series, outcome: &Outcome) -> Result<()> {
    write(path, config, series, outcome, false)
}

/// The state file of a packing that has not begun (`Packing::starting_outcome`: no arrays), so
/// that even a crash before the first checkpoint leaves a state to resume from. It stores no
/// voxels: they are the configuration's initial ones, which reading makes again. (Storing them
/// took 1.6 ms of the thesis case's 10 ms and 0.5 s of a 3162^2 packing's 2 s on an H100.)
pub fn write_start(path: &Path, config: &Config, series: &Series, outcome: &Outcome) -> Result<()> {
    if !outcome.iterations.is_empty()
        || !outcome.figures.is_empty()
        || !outcome.remaining_voxels.is_empty()
    {
        return Err(Error::Failed(
            "a starting state has no iterations and no arrays".into(),
        ));
    }
    write(path, config, series, outcome, true)
}

fn write(
    path: &Path,
    config: &Config,
    series: &Series,
    outcome: &Outcome,
    start: bool,
) -> Result<()> {
    let header = Header {
        format: FORMAT,
        version: format!("polyrsa {}", env!("CARGO_PKG_VERSION")),
        config: saved_config(config),
        series: *series,
        stop: outcome.stop,
        total_seconds: outcome.total_seconds,
        splits_refused: outcome.splits_refused,
        voxel_side: outcome.params.voxel_side,
        voxel_angle: outcome.params.voxel_angle,
        fine_voxels: outcome.params.fine_voxels,
        cover_depth: outcome.params.cover_depth,
        figure_count: outcome.figures.len() as u64,
        voxel_count: outcome.remaining_voxels.len() as u64,
        backend: outcome.backend.to_string(),
        device: outcome.device.clone(),
        iterations: outcome.iterations.clone(),
        start,
    };
    let header = serde_json::to_vec(&header).map_err(|e| Error::encode(path, e))?;
    crate::results::write_atomic_with(path, &mut |file| {
        let mut out = HashingWriter {
            inner: file,
            hash: Checksum::crc(),
        };
        out.write_all(MAGIC)?;
        out.write_all(&(header.len() as u64).to_le_bytes())?;
        out.write_all(&header)?;
        // the figures' and the voxels' numbers as the run's kernels hold them (values_per_item)
        type Numbers<'a> = Box<dyn Iterator<Item = f64> + 'a>;
        let (figures, voxels): (Numbers, Numbers) = match &outcome.single {
            None => (
                Box::new(outcome.figures.iter().flat_map(|f| [f.x, f.y, f.angle])),
                Box::new(
                    outcome
                        .remaining_voxels
                        .iter()
                        .flat_map(|v| [v.x, v.y, v.angle]),
                ),
            ),
            Some(single) => (
                Box::new(
                    single
                        .figures
                        .iter()
                        .flat_map(|f| [f.cell as f64, f.x as f64, f.y as f64, f.angle as f64]),
                ),
                Box::new(
                    single
                        .voxels
                        .iter()
                        .flat_map(|v| [v.cell as f64, v.x as f64, v.y as f64, v.angle as f64]),
                ),
            ),
        };
        put_f64s(&mut out, figures)?;
        put_f64s(&mut out, outcome.times.iter().copied())?;
        put_f64s(&mut out, voxels)?;
        let checksum = out.hash.value();
        out.inner.write_all(&checksum.to_le_bytes())
    })
}

struct HashingReader<R> {
    inner: R,
    hash: Checksum,
}

impl<R: Read> HashingReader<R> {
    fn exact(&mut self, buffer: &mut [u8]) -> std::io::Result<()> {
        self.inner.read_exact(buffer)?;
        self.hash.update(buffer);
        Ok(())
    }

    fn u64(&mut self) -> std::io::Result<u64> {
        let mut bytes = [0; 8];
        self.exact(&mut bytes)?;
        Ok(u64::from_le_bytes(bytes))
    }

    fn f64s(&mut self, count: usize) -> std::io::Result<Vec<f64>> {
        let mut values = Vec::with_capacity(count);
        let mut block = vec![0u8; 8 * 4096];
        let mut left = count;
        while left > 0 {
            let n = left.min(4096);
            self.exact(&mut block[..8 * n])?;
            values.extend(
                block[..8 * n]
                    .chunks_exact(8)
                    .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
            );
            left -= n;
        }
        Ok(values)
    }
}

/// Reads a state file back; any damage is an input error that names the file.
pub fn read_state(path: &Path) -> Result<SavedPacking> {
    let bad = |message: String| Error::Input(format!("state file {}: {message}", path.display()));
    let io = |e: std::io::Error| bad(e.to_string());
    let file = std::fs::File::open(path).map_err(io)?;
    let length = file.metadata().map_err(io)?.len();
    let mut input = HashingReader {
        inner: BufReader::with_capacity(1 << 16, file),
        hash: Checksum::either(),
    };
    let truncated = |e: std::io::Error| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => bad("truncated".into()),
        _ => io(e),
    };
    let mut magic = Vec::with_capacity(MAGIC.len());
    (&mut input.inner)
        .take(MAGIC.len() as u64)
        .read_to_end(&mut magic)
        .map_err(io)?;
    input.hash.update(&magic);
    if !MAGIC.starts_with(&magic) || magic.is_empty() {
        return Err(bad("not a polyrsa state file (wrong first line)".into()));
    }
    if magic.len() < MAGIC.len() {
        return Err(bad("truncated".into()));
    }
    let header_length = input.u64().map_err(truncated)?;
    let fixed = MAGIC.len() as u64 + 8 + 8;
    if header_length > length.saturating_sub(fixed) {
        return Err(bad("truncated (header longer than the file)".into()));
    }
    let mut header = vec![0; header_length as usize];
    input.exact(&mut header).map_err(truncated)?;
    let header: Header = serde_json::from_slice(&header)
        .map_err(|e| bad(format!("header: line {}: {e}", e.line())))?;
    if header.format != FORMAT && header.format != FNV_FORMAT {
        return Err(bad(format!(
            "format {} (this polyrsa reads formats {FNV_FORMAT} and {FORMAT})",
            header.format
        )));
    }
    input.hash.keep(header.format);
    let per_item = values_per_item(header.config.precision);
    let expected = header
        .figure_count
        .checked_mul(8 * per_item as u64 + 8)
        .and_then(|f| {
            header
                .voxel_count
                .checked_mul(8 * per_item as u64)
                .map(|v| (f, v))
        })
        .and_then(|(f, v)| f.checked_add(v))
        .and_then(|arrays| arrays.checked_add(fixed + header_length));
    if expected != Some(length) {
        return Err(bad(format!(
            "{length} bytes, but its header announces {} figures and {} voxels: the file is \
             truncated or damaged",
            header.figure_count, header.voxel_count
        )));
    }
    let figure_values = input
        .f64s(header.figure_count as usize * per_item)
        .map_err(truncated)?;
    let times = input
        .f64s(header.figure_count as usize)
        .map_err(truncated)?;
    let voxel_values = input
        .f64s(header.voxel_count as usize * per_item)
        .map_err(truncated)?;
    let computed = input.hash.value();
    let mut stored = [0u8; 8];
    input.inner.read_exact(&mut stored).map_err(truncated)?;
    if u64::from_le_bytes(stored) != computed {
        return Err(bad("checksum mismatch: the file is damaged".into()));
    }

    let config = config_of(&header.config).map_err(bad)?;
    config.validate().map_err(|e| bad(e.to_string()))?;
    if !header.series.contains(config.seed) {
        return Err(bad(format!(
            "seed {} is not in its series (seeds from {}, {} packings)",
            config.seed, header.series.first_seed, header.series.collectors
        )));
    }
    if header.stop == StopReason::Saturated {
        return Err(bad("the packing is saturated: nothing to resume".into()));
    }
    let mut params: Params = config.params();
    params.voxel_side = header.voxel_side;
    params.voxel_angle = header.voxel_angle;
    params.fine_voxels = header.fine_voxels;
    params.cover_depth = header.cover_depth;
    if header.start
        && (header.figure_count != 0 || header.voxel_count != 0 || !header.iterations.is_empty())
    {
        return Err(bad(
            "a starting state with figures, voxels or iterations".into()
        ));
    }
    let single = match config.precision {
        PrecisionKind::F64 => None,
        PrecisionKind::F32 if header.start => Some(Arrays {
            figures: Vec::new(),
            voxels: initial_voxels::<Single>(&params),
        }),
        PrecisionKind::F32 => {
            Some(single_arrays(&config, &figure_values, &voxel_values).map_err(bad)?)
        }
    };
    let (figures, remaining_voxels) = match &single {
        None => (
            figure_values
                .chunks_exact(3)
                .map(|v| Figure {
                    x: v[0],
                    y: v[1],
                    angle: v[2],
                })
                .collect(),
            match header.start {
                true => initial_voxels::<Double>(&params),
                false => voxel_values
                    .chunks_exact(3)
                    .map(|v| Voxel {
                        x: v[0],
                        y: v[1],
                        angle: v[2],
                    })
                    .collect(),
            },
        ),
        Some(single) => (
            single
                .figures
                .iter()
                .map(|f| Single::figure_in_world(&params, f))
                .collect(),
            single
                .voxels
                .iter()
                .map(|v| Single::voxel_in_world(&params, v))
                .collect(),
        ),
    };
    let outcome = Outcome {
        params,
        figures,
        times,
        iterations: header.iterations,
        stop: header.stop,
        total_seconds: header.total_seconds,
        splits_refused: header.splits_refused,
        remaining_voxels,
        single,
        backend: "saved",
        device: header.device,
    };
    Ok(SavedPacking {
        config,
        series: header.series,
        outcome,
        backend: header.backend,
    })
}

/// An f32 run's arrays from a state file's numbers, each (cell, x, y, angle): a cell of the
/// world and fractions that are f32 values in [0, 1], or the file is not one polyrsa wrote.
fn single_arrays(
    config: &Config,
    figures: &[f64],
    voxels: &[f64],
) -> std::result::Result<SingleArrays, String> {
    let cells = config.cells_x as u64 * config.cells_y as u64;
    let item = |kind: &str,
                index: usize,
                v: &[f64]|
     -> std::result::Result<(u32, f32, f32, f32), String> {
        let fraction = |x: f64| (x as f32) as f64 == x && (0.0..=1.0).contains(&x);
        let cell_ok = v[0].fract() == 0.0 && v[0] >= 0.0 && (v[0] as u64) < cells;
        match cell_ok && fraction(v[1]) && fraction(v[2]) && fraction(v[3]) {
            true => Ok((v[0] as u32, v[1] as f32, v[2] as f32, v[3] as f32)),
            false => Err(format!(
                "{kind} {}: not a cell of the world and f32 fractions",
                index + 1
            )),
        }
    };
    let mut out = SingleArrays::default();
    for (i, v) in figures.chunks_exact(4).enumerate() {
        let (cell, x, y, angle) = item("figure", i, v)?;
        out.figures.push(single::Figure { cell, x, y, angle });
    }
    for (i, v) in voxels.chunks_exact(4).enumerate() {
        let (cell, x, y, angle) = item("voxel", i, v)?;
        out.voxels.push(single::Voxel { cell, x, y, angle });
    }
    Ok(out)
}

/// A fresh packing's voxels, one per cell (the kernels' rule, build P).
fn initial_voxels<P: Precision>(params: &Params) -> Vec<P::Voxel> {
    let cells = params.cells_x as usize * params.cells_y as usize;
    crate::kernel::initial_voxels::<P>(&P::kernel_params(params), cells)
}

fn saved_config(config: &Config) -> SavedConfig {
    SavedConfig {
        disks: config.shape.disks().to_vec(),
        cells_x: config.cells_x,
        cells_y: config.cells_y,
        cell_size: config.cell_size,
        added: config.added,
        threshold: config.threshold,
        voxel_cap: config.voxel_cap,
        seed: config.seed,
        max_iterations: config.max_iterations,
        max_seconds: config.max_seconds,
        pipeline: config.pipeline,
        precision: config.precision,
        boundary: config.boundary,
        auto: config.auto.clone(),
    }
}

/// The configuration a state or series file stores, its shape rebuilt to the same bits and
/// validated (a message for the caller to name the file in).
fn config_of(c: &SavedConfig) -> std::result::Result<Config, String> {
    let shape = Shape::from_centred_disks(c.disks.clone()).map_err(|e| format!("shape: {e}"))?;
    let same_bits = shape.disks().len() == c.disks.len()
        && shape.disks().iter().zip(&c.disks).all(|(a, b)| {
            a.x.to_bits() == b.x.to_bits()
                && a.y.to_bits() == b.y.to_bits()
                && a.r.to_bits() == b.r.to_bits()
        });
    if !same_bits {
        return Err(
            "shape: its disks do not rebuild to the same bits (not a file polyrsa wrote)".into(),
        );
    }
    let config = Config {
        shape,
        cells_x: c.cells_x,
        cells_y: c.cells_y,
        cell_size: c.cell_size,
        added: c.added,
        threshold: c.threshold,
        voxel_cap: c.voxel_cap,
        seed: c.seed,
        max_iterations: c.max_iterations,
        max_seconds: c.max_seconds,
        pipeline: c.pipeline,
        precision: c.precision,
        boundary: c.boundary,
        auto: c.auto.clone(),
    };
    config.validate().map_err(|e| e.to_string())?;
    Ok(config)
}

/// `series.json`: what every packing of a series starts from (the first seed's configuration)
/// and the series, written when the series starts and kept while the folder lives, so that a
/// resume can make the packings that never started (a series stopped by --max-seconds, or
/// ended by a failure, leaves no state file for them). Small JSON; the limits in it are
/// those of the invocation that wrote it (a resume applies its own).
pub struct SeriesFile {
    pub config: Config,
    pub series: Series,
    /// the voxel cap the series started with, when a `--resume --voxel-cap` changed it since:
    /// the packings made under the new cap differ from those of an uninterrupted series
    pub voxel_cap_changed_from: Option<u64>,
    /// the formats of the packing files (`run --packing-format`), which a resume keeps
    pub packing_formats: Vec<PackingFormat>,
    /// accuracy mode (`run --until-se E`), which a resume keeps: the series' `collectors` is
    /// its upper bound until the target is reached, then the stopping count
    pub until_se: Option<UntilSe>,
}

/// Accuracy mode (`run --until-se E`): packings in seed order until the standard error of
/// theta over them (every one saturated, at least [`UntilSe::LEAST`]) is at most `target`, or
/// `upper_bound` packings have been made.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UntilSe {
    pub target: f64,
    pub upper_bound: u64,
}

impl UntilSe {
    /// The least packings the rule looks at.
    pub const LEAST: u64 = 10;
    /// The upper bound where `--collectors` is not given.
    pub const DEFAULT_UPPER_BOUND: u64 = 100_000;
}

#[derive(Serialize, Deserialize)]
struct SeriesHeader {
    format: u32,
    version: String,
    config: SavedConfig,
    series: Series,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    voxel_cap_changed_from: Option<u64>,
    /// absent: csv alone (the default, and every file written before the formats existed)
    #[serde(
        default = "crate::formats::csv_only",
        skip_serializing_if = "crate::formats::only_csv"
    )]
    packing_formats: Vec<PackingFormat>,
    /// absent: not accuracy mode (and every file written before it existed)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    until_se: Option<UntilSe>,
}

/// The series file of a run folder.
pub fn series_path(dir: &Path) -> PathBuf {
    dir.join("series.json")
}

pub fn write_series(path: &Path, file: &SeriesFile) -> Result<()> {
    let header = SeriesHeader {
        format: FORMAT,
        version: format!("polyrsa {}", env!("CARGO_PKG_VERSION")),
        config: saved_config(&file.config),
        series: file.series,
        voxel_cap_changed_from: file.voxel_cap_changed_from,
        packing_formats: file.packing_formats.clone(),
        until_se: file.until_se,
    };
    let text = serde_json::to_string_pretty(&header).map_err(|e| Error::encode(path, e))?;
    crate::results::write_atomic(path, text.as_bytes())
}

/// Reads a series file back; damage is an input error naming the file.
pub fn read_series(path: &Path) -> Result<SeriesFile> {
    let bad = |message: String| Error::Input(format!("{}: {message}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let header: SeriesHeader =
        serde_json::from_str(&text).map_err(|e| bad(format!("line {}: {e}", e.line())))?;
    let config = config_of(&header.config).map_err(bad)?;
    if !header.series.contains(config.seed) {
        return Err(bad(format!(
            "seed {} is not in its series (seeds from {}, {} packings)",
            config.seed, header.series.first_seed, header.series.collectors
        )));
    }
    if header.packing_formats.is_empty() {
        return Err(bad("packing_formats: names no format".to_string()));
    }
    Ok(SeriesFile {
        config,
        series: header.series,
        voxel_cap_changed_from: header.voxel_cap_changed_from,
        packing_formats: header.packing_formats,
        until_se: header.until_se,
    })
}
