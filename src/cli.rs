//! Every command-line type in one place: the clap structs of all subcommands, their value
//! parsers, and their conversion into the library's typed requests (`AnalyzeRequest`,
//! `BenchRequest`, `DrawRequest`, `PlotRequest`, `CompareRequest`, `MergeRequest`,
//! `SeriesRequest`). main.rs parses, converts and dispatches; no other module of the library
//! names a clap type, so the requests are also the API a binding calls (ripgrep's one flag
//! layer).

use std::path::PathBuf;

use clap::builder::PossibleValue;
use clap::{Args, Parser, Subcommand};

use crate::analyze::AnalyzeRequest;
use crate::backend::{AtOnce, BackendKind, Devices};
use crate::bench::{BenchRequest, Experiment};
use crate::config::Boundary;
use crate::error::{Error, Result};
use crate::formats::{ConvertRequest, PackingFormat};
use crate::kernel::PrecisionKind;
use crate::merge::MergeRequest;
use crate::pictures::compare::CompareRequest;
use crate::pictures::draw::DrawRequest;
use crate::pictures::plot::PlotRequest;
use crate::pictures::Format;
use crate::pipeline::PipelineKind;
use crate::series::{self, FreshSeries, Limits, Options, SeriesRequest, Start};
use crate::shape::Shape;

#[derive(Parser)]
#[command(name = "polyrsa", version, about = "Saturated random sequential adsorption (RSA) packings of polydisks", long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
// (made once per process: its size does not matter)
#[allow(clippy::large_enum_variant)]
pub enum Command {
    /// Generate saturated packings (default: the thesis case, dimer x=0.5 on 75x75 cells)
    Run(RunArgs),
    /// Verify a written packing, each of its files: no overlaps, counts, density, times in order,
    /// saturation probe and exact test
    Check(CheckArgs),
    /// Reproduce the thesis's timing experiments on the current backend
    Bench(BenchArgs),
    /// Draw a packing (PNG and SVG), or with --iteration the stages of one iteration
    Draw(DrawArgs),
    /// Plot a results.json: time per stage, voxels and figures per iteration; density against time
    Plot(PlotArgs),
    /// Compare results.json files side by side per configuration; --plot redraws thesis figures 4.7-4.9
    Compare(CompareArgs),
    /// The numbers an RSA paper reports, from run folders: theta_sat +- SE, theta(t) and
    /// Feder's law (d, theta_inf), g(r), orientations; tables, CSV, pictures, analysis.json
    Analyze(AnalyzeArgs),
    /// Join the folders of a series' shards (`run --shard I/N`) into the folder one run writes
    Merge(MergeArgs),
    /// Convert a packing file to another format: csv, npy, xyz or gsd, each known by its
    /// extension (gsd and xyz take the shape and box from the results.json beside IN)
    #[command(long_about = CONVERT_ABOUT)]
    Convert(ConvertArgs),
}

const CONVERT_ABOUT: &str = "Convert a packing file to another format, each known by its \
extension: .csv (x,y,angle,time), .npy (float64 (N, 4): x, y, angle, time), .xyz (extended XYZ \
for OVITO and ASE) or .gsd (a HOOMD-blue frame with the polydisks as a SphereUnion, for OVITO and \
HOOMD-blue). Every format but gsd's float32 chunks holds the rows exactly, and polyrsa's gsd files \
hold them exactly too (log/particles/polyrsa/packing), so csv -> npy/xyz/gsd -> csv gives the same \
file. gsd and xyz record the shape and the box, which are taken from the run's results.json beside \
IN (or --results FILE). OUT is never overwritten without --force; IN is never changed.";

#[derive(Args)]
pub struct ConvertArgs {
    /// The packing file to read (packing.csv, packing_SEED.npy, ...)
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// The file to write; its extension names the format (.csv, .npy, .xyz, .gsd)
    #[arg(value_name = "OUT")]
    pub output: PathBuf,
    /// The run's results.json, for the shape and box of gsd and xyz output [default: the
    /// results.json beside IN]
    #[arg(long, value_name = "FILE")]
    pub results: Option<PathBuf>,
    /// Replace OUT if it exists
    #[arg(long)]
    pub force: bool,
}

impl ConvertArgs {
    pub fn request(&self) -> ConvertRequest {
        ConvertRequest {
            input: self.input.clone(),
            output: self.output.clone(),
            results: self.results.clone(),
            force: self.force,
        }
    }
}

#[derive(Args)]
pub struct MergeArgs {
    /// The shards' output folders, every one finished
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// The merged folder (new or empty of run files)
    #[arg(long)]
    pub out: PathBuf,
    /// Merge the shards given even if some of the series' shards are missing: the result
    /// (results.json's series and the line on stdout) says it is partial
    #[arg(long)]
    pub partial: bool,
}

#[derive(Args)]
pub struct RunArgs {
    /// Builtin shape: disk, dimer_x01, dimer_x05, dimer_x09, fibrinogen, config1..config7
    #[arg(long, default_value = "dimer_x05", conflicts_with_all = ["shape_file", "polydisk"])]
    pub shape: String,
    /// JSON shape file: a list of disks [{"r":..,"x":..,"y":..}, ...]
    #[arg(long, value_name = "FILE", conflicts_with = "polydisk")]
    pub shape_file: Option<PathBuf>,
    /// RSA3D polydisk attribute string: "n xy|rt c1 c2 r ...", e.g. "2 xy -0.5 0 1 0.5 0 1"
    #[arg(long, value_name = "ATTRIBUTES", allow_hyphen_values = true)]
    pub polydisk: Option<String>,
    /// World size in cells: CX or CXxCY, e.g. 400x20 (a strip); --boundary says what lies
    /// beyond its edges
    #[arg(long, allow_negative_numbers = true, default_value = "75", value_parser = parse_world)]
    pub world: (u32, u32),
    /// What lies beyond the box's edges: periodic (the box tiles the plane), free (RSA3D's: a
    /// shape's centre lies in the box, which it may stick out of) or wall (every disk inside the
    /// box). theta is N x shape area / box area in every case (whole shapes)
    #[arg(long, value_enum, default_value_t = Boundary::Periodic)]
    pub boundary: Boundary,
    /// Cell side (default: the shape's enclosing diameter 2R; must be at least that)
    #[arg(long, allow_negative_numbers = true)]
    pub cell_size: Option<f64>,
    /// K: candidate shapes generated per iteration [default: auto: about one per cell in
    /// multiples of 4096, at least 4096 (the thesis's, at 75x75 cells), and at least one per
    /// 32 voxels as they multiply; a given K stays fixed]
    #[arg(long, allow_negative_numbers = true)]
    pub added: Option<u32>,
    /// T: split the voxels when the rejected fraction of an iteration exceeds T (0 <= T < 1)
    /// [default: auto: 1 - 6.4/sqrt(K), the thesis's 0.9 at K = 4096]
    #[arg(long, allow_negative_numbers = true)]
    pub threshold: Option<f64>,
    /// Voxel cap: at most this many voxels exist; a split that would pass it splits only what
    /// fits (voxels of two sizes) and counts the refusal in results.json [default: auto: what
    /// half the device's free memory holds]. With --resume: a new cap for the packings from
    /// now on, when the stored one no longer fits the free memory (they then differ from an
    /// uninterrupted run's; results.json records the change)
    #[arg(long, allow_negative_numbers = true)]
    pub voxel_cap: Option<u64>,
    /// Seed of the counter-based random stream: the same seed gives the same packing
    #[arg(long, allow_negative_numbers = true, default_value_t = 0)]
    pub seed: u64,
    /// Where the kernels run [default: auto; with --resume: the backend the run started on]
    #[arg(long, value_enum)]
    pub backend: Option<BackendKind>,
    /// Which pipeline: both make the same packing, bit for bit
    #[arg(long, value_enum, default_value_t = PipelineKind::Device)]
    pub pipeline: PipelineKind,
    /// The kernels' arithmetic: f64 (world coordinates), or f32 (cell-relative positions, the
    /// shapes widened by a few 1e-6 of their size to cover rounding) for GPUs whose FP64 is
    /// slow [default: auto: f64 on the CPU and on GPUs of compute capability 6.0, 7.0, 8.0,
    /// 9.0; f32 on the others]
    #[arg(long, value_enum)]
    pub precision: Option<PrecisionKind>,
    /// Independent packings with seeds seed..seed+N-1; prints theta mean +- standard error
    /// [default: 1; with --until-se, the upper bound 100000]
    #[arg(long, allow_negative_numbers = true)]
    pub collectors: Option<u64>,
    /// Accuracy mode: make packings in seed order until the standard error of theta over them
    /// (every one saturated, at least 10) is at most E, e.g. 1e-4; --collectors is then the
    /// upper bound. The rule is applied in seed order, so the packings, and where the series
    /// stops, do not depend on --packings-at-once or --devices (packings made past the stopping
    /// seed are not kept); results.json's series records the target and whether it was
    /// reached. A packing stopped by --max-iterations ends the series' new packings (the rule
    /// cannot look past it). Not with --shard; a resume keeps the target and the upper bound
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    pub until_se: Option<f64>,
    /// Stop a packing (not saturated, state saved for --resume) once it has made this many iterations
    #[arg(long, allow_negative_numbers = true)]
    pub max_iterations: Option<u64>,
    /// Stop the run after this many seconds of this invocation: the packings in progress stop
    /// within about a second (not saturated, state saved for --resume; an unfinished iteration is
    /// dropped and made again by the resume) and no other starts (results.json lists the seeds
    /// not made; --resume makes them)
    #[arg(long, allow_negative_numbers = true)]
    pub max_seconds: Option<f64>,
    /// Make N packings of the series side by side on each device, each taking the next seed
    /// as soon as it ends: on the CPU as lanes of one device, whose launches of one kernel go
    /// together as one batched launch; on a GPU each on a stream of its own (POLYRSA_LANES=1:
    /// lanes there too, not yet run on a GPU). `auto`: on a GPU enough for
    /// about 500^2 cells in flight (at most 16, one per GiB of free memory, and no more than
    /// --collectors), on the CPU 1. The files are the same as one at a time; the packings share
    /// the free memory (and the `auto` --voxel-cap it makes) [default: auto]
    #[arg(long, value_name = "N|auto", default_value = "auto", value_parser = parse_at_once)]
    pub packings_at_once: AtOnce,
    /// GPUs for the series' packings, --packings-at-once of them on each at a time: `all`, or
    /// device numbers such as 0,2 (a number may repeat: 0,0 doubles GPU 0's share). The files
    /// are the same as with one GPU [default: GPU 0 only]
    #[arg(long, value_name = "LIST", value_parser = parse_devices)]
    pub devices: Option<Devices>,
    /// Make only shard I of N of the series (I from 1 to N): the I-th of N contiguous blocks of
    /// the --collectors seeds, e.g. one per Slurm array task; `polyrsa merge` joins the shards'
    /// folders into what one run of the whole series writes
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    pub shard: Option<(u64, u64)>,
    /// Save the packing in progress to its state file every S seconds (0: after every
    /// iteration), so that a SIGKILL, a crash or a preemption loses at most S seconds of work;
    /// `--resume` continues from the last save and still ends with the uninterrupted packing
    #[arg(
        long,
        value_name = "S",
        allow_negative_numbers = true,
        default_value_t = series::DEFAULT_CHECKPOINT_SECONDS
    )]
    pub checkpoint_seconds: f64,
    /// Output folder for results.json and packing.csv (packing_SEED.csv with --collectors)
    /// [default: out, where a finished run is replaced, with a notice; an unfinished one is
    /// kept]
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Formats of the packing files, comma-separated, each written beside the others
    /// (packing.csv, packing.npy, packing.xyz, packing.gsd; packing_SEED.* with --collectors);
    /// every one holds a row per shape in placement order: x, y (world coordinates, the world
    /// from 0 to its sides), angle (radians) and the dimensionless time of placement. check,
    /// analyze, draw and merge read whichever is present; `polyrsa convert` turns one into
    /// another. A resume keeps the formats of the run it continues
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        value_name = "LIST",
        default_values_t = [PackingFormat::Csv]
    )]
    pub packing_format: Vec<PackingFormat>,
    /// Replace the files of an earlier run in --out (results.json, packings, state files, and
    /// the files polyrsa wrote in snapshots/, pictures/ and analysis/; a file of yours there
    /// stays), which polyrsa otherwise refuses to touch
    #[arg(long)]
    pub force: bool,
    /// No progress line on stderr
    #[arg(long)]
    pub quiet: bool,
    /// Write every iteration's state to OUT/snapshots/ (for `polyrsa draw --iteration N`; small worlds)
    #[arg(long)]
    pub snapshots: bool,
    /// Continue the interrupted (or limit-stopped) run in OUTDIR from its state files; the result
    /// is the packing an uninterrupted run would have made. Only --backend, --devices,
    /// --max-iterations, --max-seconds, --checkpoint-seconds, --packings-at-once, --quiet,
    /// --log-iterations and --voxel-cap may be given with it (limits apply afresh;
    /// --max-iterations counts the iterations before the resume too)
    #[arg(long, value_name = "OUTDIR", conflicts_with_all = [
        "shape", "shape_file", "polydisk", "world", "cell_size", "added", "threshold",
        "seed", "collectors", "out", "snapshots", "force", "shard", "pipeline",
        "precision", "packing_format", "until_se", "boundary",
    ])]
    pub resume: Option<PathBuf>,
    /// One line per finished iteration on stderr instead of the progress line (for logs)
    #[arg(long)]
    pub log_iterations: bool,
    /// Testing: act as if interrupted once this many iterations have finished in this process
    #[arg(long, hide = true)]
    pub interrupt_after_iterations: Option<u64>,
}

#[derive(Args)]
pub struct CheckArgs {
    /// Folder written by `polyrsa run`
    pub dir: PathBuf,
    /// Random trial insertions of the saturation probe, per packing
    #[arg(long, default_value_t = 100_000)]
    pub probes: u64,
    /// Seed of the probe's random trials
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run the exact saturation test (voxels over all positions and angles: a proof, or a free
    /// position) whatever the size; "undecided" then fails [default: on where figures x
    /// disks per figure^2 is at most 300,000: a few seconds]
    #[arg(long, conflicts_with = "no_exact")]
    pub exact: bool,
    /// Skip the exact saturation test (the probe only)
    #[arg(long)]
    pub no_exact: bool,
    /// Voxels the exact test may examine per packing before it answers "undecided"
    #[arg(long, default_value_t = 200_000_000)]
    pub exact_voxels: u64,
}

#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub experiment: BenchExperiment,
    /// Where the kernels run
    #[arg(long, value_enum, default_value_t = BackendKind::Auto, global = true)]
    pub backend: BackendKind,
    /// Packings per configuration (seeds 0..trials-1)
    #[arg(long, default_value_t = 5, global = true)]
    pub trials: u32,
    /// Saturation-probe trials per packing in the in-process check
    #[arg(long, default_value_t = 20_000, global = true)]
    pub probes: u64,
    /// Output folder (results.json, runs.csv and the thesis's CSV forms)
    #[arg(long, global = true)]
    pub out: Option<PathBuf>,
    /// Write into an --out that holds a run's files, replacing its results.json and removing
    /// its packing and state files
    #[arg(long, global = true)]
    pub force: bool,
    /// Shape (builtin name); the thesis used dimer_x05
    #[arg(long, default_value = "dimer_x05", global = true)]
    pub shape: String,
    /// Pipeline of every run (bench scale runs both unless this is given)
    #[arg(long, value_enum, global = true)]
    pub pipeline: Option<PipelineKind>,
    /// The kernels' arithmetic, as for `run` [default: auto]
    #[arg(long, value_enum, global = true)]
    pub precision: Option<PrecisionKind>,
}

#[derive(Subcommand)]
pub enum BenchExperiment {
    /// Thesis Fig 4.2: world 25/50/75/100 x K 512*{1,2,4,8,16} x T {0.1,0.3,0.5,0.7,0.9}
    Sweep {
        /// World sides in cells
        #[arg(long, value_delimiter = ',', default_value = "25,50,75,100")]
        worlds: Vec<u32>,
        /// K values (candidates per iteration)
        #[arg(long, value_delimiter = ',', default_value = "512,1024,2048,4096,8192")]
        added: Vec<u32>,
        /// T values (split thresholds)
        #[arg(long, value_delimiter = ',', default_value = "0.1,0.3,0.5,0.7,0.9")]
        thresholds: Vec<f64>,
    },
    /// Thesis Fig 4.7: worlds 25..250 step 25 (--max-world for more), T 0.98, K 1024*s/25, cap 5e5 (8 per cell past 250)
    Sizes {
        /// Largest world side in cells
        #[arg(long, default_value_t = 250)]
        max_world: u32,
        /// Step between world sides
        #[arg(long, default_value_t = 25)]
        step: u32,
    },
    /// Scaling with the default (auto) K, T and voxel cap: time per shape against shapes, both
    /// pipelines
    Scale {
        /// World sides in cells
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "100,250,500,1000,2000,3162"
        )]
        worlds: Vec<u32>,
        /// Thesis-pipeline runs stop (unsaturated, overlap-checked) after this many seconds
        #[arg(long, default_value_t = 60.0)]
        thesis_seconds: f64,
    },
    /// Time and voxels per shape for each shape at about --target shapes per packing (the world
    /// chosen per shape), default flags, against the thesis's dimer: results_shapes.csv
    Shapes {
        /// Builtin shapes to run (default: every builtin)
        #[arg(long, value_delimiter = ',')]
        shapes: Option<Vec<String>>,
        /// More shapes as NAME=ATTRIBUTES (RSA3D polydisk strings, as run's --polydisk);
        /// repeat for several [default: a 10-disk straight chain of touching disks]
        #[arg(
            long = "polydisk",
            value_name = "NAME=ATTRIBUTES",
            default_value = "chain10=10 xy -0.45 0 0.05 -0.35 0 0.05 -0.25 0 0.05 -0.15 0 0.05 -0.05 0 0.05 0.05 0 0.05 0.15 0 0.05 0.25 0 0.05 0.35 0 0.05 0.45 0 0.05"
        )]
        polydisks: Vec<String>,
        /// Shapes per packing the world is chosen for (the packings hold this many to twice it)
        #[arg(long, default_value_t = 30_000)]
        target: u64,
    },
    /// Long series of small worlds: per world a series of --cells-per-series / cells packings
    /// (seeds 0, 1, ...), made as `run` makes them with each --at-once; collectors and shapes
    /// per second with the packing time apart from writing files (start-up not counted), every
    /// packing checked from its file, and for packings side by side as lanes the device
    /// operations they asked for and those made: results_series.csv, the packings in
    /// series-WORLD-ATONCE/
    Series {
        /// World sides in cells
        #[arg(long, value_delimiter = ',', default_value = "25,50,100,250,500,1000")]
        worlds: Vec<u32>,
        /// Cells of all the packings of one series together (world 100: 10^7 is 1000 packings)
        #[arg(long, default_value_t = 10_000_000)]
        cells_per_series: u64,
        /// --packings-at-once settings to compare, each a number or auto
        #[arg(long, value_delimiter = ',', default_value = "1,auto", value_parser = parse_at_once)]
        at_once: Vec<AtOnce>,
    },
}

pub fn parse_world(text: &str) -> std::result::Result<(u32, u32), String> {
    let parse = |s: &str| {
        s.trim().parse::<u32>().map_err(|e| match e.kind() {
            std::num::IntErrorKind::PosOverflow => {
                let side = crate::config::LARGEST_SQUARE_SIDE;
                format!(
                    "{s:?} cells is more than this build can index (at most {side}x{side} cells)"
                )
            }
            _ => format!(
                "{s:?} is not a whole number of cells (expected CX or CXxCY, e.g. 100 or 100x50)"
            ),
        })
    };
    match text.split_once(['x', 'X']) {
        Some((x, y)) => Ok((parse(x)?, parse(y)?)),
        None => parse(text).map(|n| (n, n)),
    }
}

pub fn parse_at_once(text: &str) -> std::result::Result<AtOnce, String> {
    if text.trim() == "auto" {
        return Ok(AtOnce::Auto);
    }
    match text.trim().parse::<usize>() {
        Ok(n) if (1..=4096).contains(&n) => Ok(AtOnce::Count(n)),
        _ => Err(format!(
            "{text:?} is not a number of packings from 1 to 4096, or auto"
        )),
    }
}

pub fn parse_devices(text: &str) -> std::result::Result<Devices, String> {
    if text.trim() == "all" {
        return Ok(Devices::All);
    }
    let list = text
        .split(',')
        .map(|d| {
            d.trim().parse::<u32>().map_err(|_| {
                format!("{d:?} is not a device number (expected all, or a list such as 0,2)")
            })
        })
        .collect::<std::result::Result<Vec<u32>, String>>()?;
    match list.len() {
        1..=64 => Ok(Devices::List(list)),
        n => Err(format!("{n} devices: at most 64")),
    }
}

pub fn parse_shard(text: &str) -> std::result::Result<(u64, u64), String> {
    let wrong = || format!("{text:?} is not I/N (shard I of N, e.g. 3/10)");
    let (i, n) = text.split_once('/').ok_or_else(wrong)?;
    Ok((
        i.trim().parse().map_err(|_| wrong())?,
        n.trim().parse().map_err(|_| wrong())?,
    ))
}

#[derive(clap::Args, Clone, Debug)]
pub struct DrawArgs {
    /// Folder written by `polyrsa run` (results.json, packing.csv, and snapshots/ for --iteration)
    pub dir: PathBuf,
    /// Draw the six stages of this iteration (0-based) instead of the final packing: the
    /// thesis's figures 3.2-3.7. Needs a run made with `--snapshots`
    #[arg(long)]
    pub iteration: Option<u64>,
    /// Which packing of a `--collectors` run, by seed (default: the first)
    #[arg(long)]
    pub seed: Option<u64>,
    /// Draw the neighbour-grid cells
    #[arg(long)]
    pub cells: bool,
    /// Draw each figure's bounding (enclosing) circle
    #[arg(long)]
    pub bounding_circles: bool,
    /// Draw only this part of the world, X0,Y0,X1,Y1 in world length units (for large packings)
    #[arg(long, value_parser = parse_window, allow_hyphen_values = true)]
    pub window: Option<[f64; 4]>,
    /// Width of each picture in pixels
    #[arg(long, default_value_t = 800, value_parser = clap::value_parser!(u32).range(200..=8000))]
    pub width: u32,
    /// Output folder (default: DIR/pictures)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// File formats to write
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Format::Png, Format::Svg])]
    pub format: Vec<Format>,
}

fn parse_window(text: &str) -> std::result::Result<[f64; 4], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| format!("{s:?} is not a number"))
        })
        .collect::<std::result::Result<_, _>>()?;
    match values[..] {
        [x0, y0, x1, y1] if values.iter().all(|v| v.is_finite()) && x1 > x0 && y1 > y0 => {
            Ok([x0, y0, x1, y1])
        }
        _ => Err(format!(
            "{text:?}: expected X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0, e.g. 0,0,10,10"
        )),
    }
}

#[derive(clap::Args, Clone, Debug)]
pub struct PlotArgs {
    /// results.json, or the folder `polyrsa run` wrote it into (the thesis code's files work too)
    pub input: PathBuf,
    /// Which run of the file (0-based) the per-iteration chart shows
    #[arg(long, default_value_t = 0)]
    pub run: usize,
    /// Output folder (default: the input's folder/pictures)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Width of the pictures in pixels
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u32).range(300..=8000))]
    pub width: u32,
    /// File formats to write
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Format::Png, Format::Svg])]
    pub format: Vec<Format>,
}

#[derive(clap::Args, Clone, Debug)]
pub struct CompareArgs {
    /// results.json files (or folders holding one), polyrsa's or the thesis code's; LABEL=FILE
    /// names the input in the table and the legend
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Also draw figure 4.7 (time against world size) to FILE (.png or .svg) and figures
    /// 4.8/4.9 (stage times and shares) to FILE_stages
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// An extra line for figure 4.7 from a CSV of world size, seconds (e.g. the thesis's
    /// results_sizes_avg.csv or rsa3d.csv): LABEL=FILE; repeatable
    #[arg(long, value_name = "LABEL=FILE")]
    pub series: Vec<String>,
    /// Extra rows for figures 4.8/4.9 from a CSV of world size, then seconds of generation,
    /// reject vs existing, split, reject voxels, whole iteration (the thesis's results.csv; reject
    /// vs new is the whole less the others): LABEL=FILE; repeatable
    #[arg(long, value_name = "LABEL=FILE")]
    pub stages: Vec<String>,
    /// Width of the pictures in pixels
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u32).range(300..=8000))]
    pub width: u32,
}

#[derive(clap::Args, Clone, Debug)]
pub struct AnalyzeArgs {
    /// Run folders written by `polyrsa run` (results.json and the packing files); the packings
    /// of all of them are pooled
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output folder for analysis.json, the CSV files and the pictures (default: DIR/analysis
    /// for one folder; needed for several)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print analysis.json on stdout instead of the table
    #[arg(long)]
    pub json: bool,
    /// Largest distance of g(r), in enclosing diameters (at most half the world's side)
    #[arg(long, default_value_t = 5.0)]
    pub r_max: f64,
    /// Bins of g(r) per enclosing diameter
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub bins_per_diameter: u32,
    /// Points of theta(t) per decade of dimensionless time
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(2..=1000))]
    pub points_per_decade: u32,
    /// Width of the pictures in pixels
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u32).range(300..=8000))]
    pub width: u32,
    /// Picture formats to write (none: `--format ''` is refused; use --no-pictures)
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Format::Png, Format::Svg])]
    pub format: Vec<Format>,
    /// Write no pictures
    #[arg(long)]
    pub no_pictures: bool,
}

/// The formats' names on the command line: png, svg (the library's Format knows no clap).
impl clap::ValueEnum for Format {
    fn value_variants<'a>() -> &'a [Self] {
        &[Format::Png, Format::Svg]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.extension()))
    }
}

/// The packing formats' names on the command line, with what each holds.
impl clap::ValueEnum for PackingFormat {
    fn value_variants<'a>() -> &'a [Self] {
        &PackingFormat::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.name()).help(match self {
            PackingFormat::Csv => "text: x,y,angle,time, one row per shape (the default)",
            PackingFormat::Npy => {
                "NumPy: one float64 array of shape (N, 4), columns x, y, angle, time (large \
                 packings: 32 bytes a shape, numpy.load reads it)"
            }
            PackingFormat::Xyz => {
                "extended XYZ for OVITO and ASE: species, pos (z = 0), orientation quaternion \
                 (x, y, z, w), angle, time; Lattice is the box"
            }
            PackingFormat::Gsd => {
                "GSD (HOOMD schema) for OVITO and HOOMD-blue: the box, float32 positions centred \
                 on it, orientations as quaternions about z, the shape as a SphereUnion of its \
                 disks, and the exact rows as log/particles/polyrsa/packing"
            }
        }))
    }
}

// The library's choices as clap values: their names and help live here, in the flag layer.
impl clap::ValueEnum for BackendKind {
    fn value_variants<'a>() -> &'a [Self] {
        &[BackendKind::Auto, BackendKind::Cpu, BackendKind::Cuda]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(match self {
            BackendKind::Auto => PossibleValue::new("auto")
                .help("the GPU if one works, else the CPU emulation (with a warning)"),
            BackendKind::Cpu => {
                PossibleValue::new("cpu").help("the CPU emulation (all cores, via rayon)")
            }
            BackendKind::Cuda => PossibleValue::new("cuda")
                .alias("gpu")
                .help("an NVIDIA GPU through cudarc and NVRTC (`gpu` is taken for it too)"),
        })
    }
}

impl clap::ValueEnum for crate::pipeline::PipelineKind {
    fn value_variants<'a>() -> &'a [Self] {
        use crate::pipeline::PipelineKind;
        &[PipelineKind::Device, PipelineKind::Thesis]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        use crate::pipeline::PipelineKind;
        Some(match self {
            PipelineKind::Device => PossibleValue::new("device")
                .help("state resident on the device; stage C, grid insertion and squash there too"),
            PipelineKind::Thesis => PossibleValue::new("thesis").help(
                "the thesis's: host stage C and host squash, arrays round-trip every iteration",
            ),
        })
    }
}

impl clap::ValueEnum for crate::kernel::PrecisionKind {
    fn value_variants<'a>() -> &'a [Self] {
        use crate::kernel::PrecisionKind;
        &[PrecisionKind::F32, PrecisionKind::F64]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        use crate::kernel::PrecisionKind;
        Some(match self {
            PrecisionKind::F32 => PossibleValue::new("f32").help(
                "single precision, cell-relative positions (GPUs whose FP64 is slow: GeForce, \
                 laptops)",
            ),
            PrecisionKind::F64 => PossibleValue::new("f64")
                .help("double precision, world coordinates (GPUs with fast FP64, and the CPU)"),
        })
    }
}

impl clap::ValueEnum for Boundary {
    fn value_variants<'a>() -> &'a [Self] {
        &Boundary::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.name()).help(match self {
            Boundary::Periodic => "the box tiles the plane: distances are minimum images",
            Boundary::Free => {
                "RSA3D's free boundary: centres in the box, no images, shapes may stick out"
            }
            Boundary::Wall => "every disk of a shape inside the box",
        }))
    }
}

impl MergeArgs {
    pub fn request(&self) -> MergeRequest {
        MergeRequest {
            dirs: self.dirs.clone(),
            out: self.out.clone(),
            partial: self.partial,
        }
    }
}

impl RunArgs {
    /// The shape `--shape`, `--shape-file` or `--polydisk` names (a file that cannot be read is
    /// bad input naming the flag).
    pub fn shape(&self) -> Result<Shape> {
        if let Some(path) = &self.shape_file {
            let text = crate::shape::read_shape_file(path)?;
            return Ok(Shape::from_json(&text, &path.display().to_string())?);
        }
        if let Some(attributes) = &self.polydisk {
            return Ok(Shape::from_rsa3d(attributes)?);
        }
        Ok(Shape::builtin(&self.shape)?)
    }

    /// The series these flags ask for. With --resume no shape is read (clap refuses the flags
    /// of a new series beside it).
    pub fn request(&self) -> Result<SeriesRequest> {
        let start = match &self.resume {
            Some(dir) => Start::Resume(dir.clone()),
            None => Start::Fresh(FreshSeries {
                shape: self.shape()?,
                world: self.world,
                boundary: self.boundary,
                cell_size: self.cell_size,
                added: self.added,
                threshold: self.threshold,
                voxel_cap: self.voxel_cap,
                seed: self.seed,
                pipeline: self.pipeline,
                precision: self.precision,
                collectors: self.collectors.unwrap_or(match self.until_se {
                    Some(_) => crate::state::UntilSe::DEFAULT_UPPER_BOUND,
                    None => 1,
                }),
                shard: self.shard,
                until_se: self.until_se,
                out: self.out.clone().unwrap_or_else(|| PathBuf::from("out")),
                packing_formats: self.packing_format.clone(),
                force: self.force,
                // the README's first command must work every time on a machine where it worked
                replace_finished: self.out.is_none(),
            }),
        };
        Ok(SeriesRequest {
            start,
            backend: self.backend,
            packings_at_once: self.packings_at_once,
            devices: self.devices.clone(),
            limits: Limits {
                max_iterations: self.max_iterations,
                max_seconds: self.max_seconds,
                voxel_cap: self.resume.as_ref().and(self.voxel_cap),
            },
            options: Options {
                checkpoint_seconds: Some(self.checkpoint_seconds),
                snapshots: self.snapshots,
                quiet: self.quiet,
                silent: false,
                log_iterations: self.log_iterations,
                interrupt_after_iterations: self.interrupt_after_iterations,
            },
        })
    }
}

impl BenchArgs {
    pub fn request(&self) -> Result<BenchRequest> {
        let experiment = match &self.experiment {
            BenchExperiment::Sweep {
                worlds,
                added,
                thresholds,
            } => Experiment::Sweep {
                worlds: worlds.clone(),
                added: added.clone(),
                thresholds: thresholds.clone(),
            },
            BenchExperiment::Sizes { max_world, step } => Experiment::Sizes {
                max_world: *max_world,
                step: *step,
            },
            BenchExperiment::Scale {
                worlds,
                thesis_seconds,
            } => Experiment::Scale {
                worlds: worlds.clone(),
                thesis_seconds: *thesis_seconds,
            },
            BenchExperiment::Shapes {
                shapes,
                polydisks,
                target,
            } => {
                let names: Vec<String> = match shapes {
                    Some(names) => names.iter().map(|n| n.trim().to_string()).collect(),
                    None => Shape::builtin_names()
                        .iter()
                        .map(|n| n.to_string())
                        .collect(),
                };
                let mut list = Vec::new();
                for name in names {
                    let shape = Shape::builtin(&name)
                        .map_err(|e| Error::Input(format!("--shapes: {e}")))?;
                    list.push((name, shape));
                }
                for entry in polydisks {
                    let Some((name, attributes)) = entry.split_once('=') else {
                        return Err(Error::Input(format!(
                            "--polydisk {entry:?}: expected NAME=ATTRIBUTES, e.g. \
                             chain2=\"2 xy -0.25 0 0.25 0.25 0 0.25\""
                        )));
                    };
                    let name = name.trim();
                    // the name is results_shapes.csv's `shape` field and a row's only key
                    if name.is_empty()
                        || !name
                            .chars()
                            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
                    {
                        return Err(Error::Input(format!(
                            "--polydisk {entry:?}: NAME must be letters, digits, '-', '_' or \
                             '.' (it names the shape's rows of results_shapes.csv)"
                        )));
                    }
                    let shape = Shape::from_rsa3d(attributes)
                        .map_err(|e| Error::Input(format!("--polydisk {name}: {e}")))?;
                    list.push((name.to_string(), shape));
                }
                for (index, (name, _)) in list.iter().enumerate() {
                    if list[..index].iter().any(|(earlier, _)| earlier == name) {
                        return Err(Error::Input(format!(
                            "--shapes/--polydisk: {name} is named twice (each shape's rows of \
                             results_shapes.csv are found by its name)"
                        )));
                    }
                }
                Experiment::Shapes {
                    shapes: list,
                    target: *target,
                }
            }
            BenchExperiment::Series {
                worlds,
                cells_per_series,
                at_once,
            } => Experiment::Series {
                worlds: worlds.clone(),
                cells_per_series: *cells_per_series,
                at_once: at_once.clone(),
            },
        };
        Ok(BenchRequest {
            experiment,
            backend: self.backend,
            trials: self.trials,
            probes: self.probes,
            out: self.out.clone(),
            shape: Shape::builtin(&self.shape)?,
            shape_name: self.shape.clone(),
            pipeline: self.pipeline,
            precision: self.precision,
            force: self.force,
        })
    }
}

impl DrawArgs {
    pub fn request(&self) -> DrawRequest {
        DrawRequest {
            dir: self.dir.clone(),
            iteration: self.iteration,
            seed: self.seed,
            cells: self.cells,
            bounding_circles: self.bounding_circles,
            window: self.window,
            width: self.width,
            out: self.out.clone(),
            format: self.format.clone(),
        }
    }
}

impl PlotArgs {
    pub fn request(&self) -> PlotRequest {
        PlotRequest {
            input: self.input.clone(),
            run: self.run,
            out: self.out.clone(),
            width: self.width,
            format: self.format.clone(),
        }
    }
}

impl CompareArgs {
    pub fn request(&self) -> CompareRequest {
        CompareRequest {
            inputs: self.inputs.clone(),
            plot: self.plot.clone(),
            series: self.series.clone(),
            stages: self.stages.clone(),
            width: self.width,
        }
    }
}

impl AnalyzeArgs {
    /// The request these flags ask for; `--format ''` without --no-pictures is refused (an
    /// empty list would silently write no pictures).
    pub fn request(&self) -> Result<AnalyzeRequest> {
        if !self.no_pictures && self.format.is_empty() {
            return Err(Error::Input(
                "--format: name at least one of png, svg (or give --no-pictures)".into(),
            ));
        }
        Ok(AnalyzeRequest {
            dirs: self.dirs.clone(),
            out: self.out.clone(),
            r_max: self.r_max,
            bins_per_diameter: self.bins_per_diameter,
            points_per_decade: self.points_per_decade,
            width: self.width,
            formats: match self.no_pictures {
                true => Vec::new(),
                false => self.format.clone(),
            },
        })
    }
}
