//! The polyrsa command line (clap). All the work is in the library.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use polyrsa::backend::{self, BackendKind};
use polyrsa::engine::{self, Config};
use polyrsa::pictures::{self, snapshot};
use polyrsa::results::{self, ResultsFile, RunRecord};
use polyrsa::{check, Error, Result, Shape};

#[derive(Parser)]
#[command(name = "polyrsa", version, about = "Saturated random sequential adsorption (RSA) packings of polydisks", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate saturated packings (default: the thesis case, dimer x=0.5 on 75x75 cells)
    Run(RunArgs),
    /// Verify a written packing: no overlaps, counts and density consistent, saturation probe
    Check(CheckArgs),
    /// Reproduce the thesis's timing experiments on the current backend
    Bench(BenchArgs),
    /// Draw a packing (PNG and SVG), or with --iteration the stages of one iteration
    Draw(polyrsa::pictures::draw::DrawArgs),
    /// Plot a results.json: time per stage, voxels and figures per iteration; density against time
    Plot(polyrsa::pictures::plot::PlotArgs),
    /// Compare results.json files side by side per configuration; --plot redraws thesis figures 4.7-4.9
    Compare(polyrsa::pictures::compare::CompareArgs),
}

#[derive(Args)]
struct RunArgs {
    /// Builtin shape: disk, dimer_x01, dimer_x05, dimer_x09, fibrinogen, config1..config7
    #[arg(long, default_value = "dimer_x05", conflicts_with_all = ["shape_file", "polydisk"])]
    shape: String,
    /// JSON shape file: a list of disks [{"r":..,"x":..,"y":..}, ...]
    #[arg(long, value_name = "FILE", conflicts_with = "polydisk")]
    shape_file: Option<PathBuf>,
    /// RSA3D polydisk attribute string: "n xy|rt c1 c2 r ...", e.g. "2 xy -0.5 0 1 0.5 0 1"
    #[arg(long, value_name = "ATTRIBUTES", allow_hyphen_values = true)]
    polydisk: Option<String>,
    /// World size in cells: CX or CXxCY (periodic boundaries)
    #[arg(long, default_value = "75", value_parser = parse_world)]
    world: (u32, u32),
    /// Cell side (default: the shape's enclosing diameter 2R; must be at least that)
    #[arg(long)]
    cell_size: Option<f64>,
    /// K: candidate shapes generated per iteration
    #[arg(long, default_value_t = 4096)]
    added: u32,
    /// T: split the voxels when the rejected fraction of an iteration exceeds T (0..1)
    #[arg(long, default_value_t = 0.9)]
    threshold: f64,
    /// Most voxels a split may create; a split over the cap is refused (and counted), never warped
    #[arg(long, default_value_t = 1 << 24)]
    voxel_cap: u64,
    /// Seed of the counter-based random stream: the same seed gives the same packing
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where the kernels run
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    backend: BackendKind,
    /// Independent packings with seeds seed..seed+N-1; prints theta mean +- standard error
    #[arg(long, default_value_t = 1)]
    collectors: u64,
    /// Stop a packing (not saturated) after this many iterations
    #[arg(long)]
    max_iterations: Option<u64>,
    /// Stop a packing (not saturated) after this many seconds
    #[arg(long)]
    max_seconds: Option<f64>,
    /// Output folder for results.json and packing.csv (packing_SEED.csv with --collectors)
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// No progress line on stderr
    #[arg(long)]
    quiet: bool,
    /// Write every iteration's state to OUT/snapshots/ (for `polyrsa draw --iteration N`; small worlds)
    #[arg(long)]
    snapshots: bool,
}

#[derive(Args)]
struct CheckArgs {
    /// Folder written by `polyrsa run`
    dir: PathBuf,
    /// Random trial insertions of the saturation probe, per packing
    #[arg(long, default_value_t = 100_000)]
    probes: u64,
    /// Seed of the probe's random trials
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(Args)]
struct BenchArgs {
    #[command(subcommand)]
    experiment: BenchExperiment,
    /// Where the kernels run
    #[arg(long, value_enum, default_value_t = BackendKind::Auto, global = true)]
    backend: BackendKind,
    /// Packings per configuration (seeds 0..trials-1)
    #[arg(long, default_value_t = 5, global = true)]
    trials: u32,
    /// Saturation-probe trials per packing in the in-process check
    #[arg(long, default_value_t = 20_000, global = true)]
    probes: u64,
    /// Output folder (results.json, runs.csv and the thesis's CSV forms)
    #[arg(long, global = true)]
    out: Option<PathBuf>,
    /// Shape (builtin name); the thesis used dimer_x05
    #[arg(long, default_value = "dimer_x05", global = true)]
    shape: String,
}

#[derive(Subcommand)]
enum BenchExperiment {
    /// Thesis Fig 4.2: world 25/50/75/100 x K 512*{1,2,4,8,16} x T {0.1,0.3,0.5,0.7,0.9}
    Sweep {
        #[arg(long, value_delimiter = ',', default_value = "25,50,75,100")]
        worlds: Vec<u32>,
        #[arg(long, value_delimiter = ',', default_value = "512,1024,2048,4096,8192")]
        added: Vec<u32>,
        #[arg(long, value_delimiter = ',', default_value = "0.1,0.3,0.5,0.7,0.9")]
        thresholds: Vec<f64>,
    },
    /// Thesis Fig 4.7: worlds 25..250 step 25 (--max-world for more), T 0.98, K 1024*s/25, cap 5e5
    Sizes {
        #[arg(long, default_value_t = 250)]
        max_world: u32,
        #[arg(long, default_value_t = 25)]
        step: u32,
    },
}

fn bench_command(args: &BenchArgs) -> Result<()> {
    let base = Config {
        shape: Shape::builtin(&args.shape)?,
        ..Config::default()
    };
    let mut backend =
        backend::select(args.backend, &mut |warning| eprintln!("warning: {warning}"))?;
    eprintln!("bench on {} ({})", backend.name(), backend.device());
    let (configs, name, writer): (Vec<Config>, &str, polyrsa::bench::CsvWriter) =
        match &args.experiment {
            BenchExperiment::Sweep {
                worlds,
                added,
                thresholds,
            } => (
                polyrsa::bench::sweep_configs(&base, worlds, added, thresholds),
                "sweep",
                polyrsa::bench::write_sweep_csvs,
            ),
            BenchExperiment::Sizes { max_world, step } => {
                if *step == 0 {
                    return Err(Error::Input("--step: must be at least 1".into()));
                }
                let worlds: Vec<u32> = (1..)
                    .map(|k| k * step)
                    .take_while(|s| s <= max_world)
                    .collect();
                (
                    polyrsa::bench::sizes_configs(&base, &worlds),
                    "sizes",
                    polyrsa::bench::write_sizes_csvs,
                )
            }
        };
    for config in &configs {
        config.validate()?;
    }
    if args.trials == 0 {
        return Err(Error::Input("--trials: must be at least 1".into()));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("results/bench-{name}-{}", backend.name())));
    prepare_out(&out)?;
    let rows = polyrsa::bench::run_series(
        &configs,
        args.trials,
        args.probes,
        backend.as_mut(),
        &out,
        writer,
    )?;
    eprintln!("wrote {}", out.display());
    polyrsa::bench::check_all_verified(&rows)
}

fn parse_world(text: &str) -> std::result::Result<(u32, u32), String> {
    let parse = |s: &str| {
        s.trim().parse::<u32>().map_err(|_| {
            format!(
                "{s:?} is not a whole number of cells (expected CX or CXxCY, e.g. 100 or 100x50)"
            )
        })
    };
    match text.split_once(['x', 'X']) {
        Some((x, y)) => Ok((parse(x)?, parse(y)?)),
        None => parse(text).map(|n| (n, n)),
    }
}

fn shape_of(args: &RunArgs) -> Result<Shape> {
    if let Some(path) = &args.shape_file {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Input(format!("--shape-file {}: {e}", path.display())))?;
        return Ok(Shape::from_json(&text, &path.display().to_string())?);
    }
    if let Some(attributes) = &args.polydisk {
        return Ok(Shape::from_rsa3d(attributes)?);
    }
    Ok(Shape::builtin(&args.shape)?)
}

/// Creates the output folder and proves it writable before any work starts.
fn prepare_out(dir: &Path) -> Result<()> {
    let fail = |e: std::io::Error| {
        Error::Input(format!("--out {}: cannot write there: {e}", dir.display()))
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(".polyrsa-write-test");
    std::fs::write(&probe, b"").map_err(fail)?;
    std::fs::remove_file(&probe).map_err(fail)
}

fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}").expect("valid template"),
    );
    bar
}

fn run_command(args: &RunArgs) -> Result<()> {
    let (cells_x, cells_y) = args.world;
    let base = Config {
        shape: shape_of(args)?,
        cells_x,
        cells_y,
        cell_size: args.cell_size,
        added: args.added,
        threshold: args.threshold,
        voxel_cap: args.voxel_cap,
        seed: args.seed,
        max_iterations: args.max_iterations,
        max_seconds: args.max_seconds,
    };
    base.validate()?;
    if args.collectors == 0 {
        return Err(Error::Input("--collectors: must be at least 1".into()));
    }
    prepare_out(&args.out)?;
    let mut backend =
        backend::select(args.backend, &mut |warning| eprintln!("warning: {warning}"))?;
    let bar = progress_bar(args.quiet);
    let mut results = ResultsFile { runs: Vec::new() };
    let mut densities = Vec::new();
    for collector in 0..args.collectors {
        let config = Config {
            seed: args.seed.wrapping_add(collector),
            ..base.clone()
        };
        let label = if args.collectors > 1 {
            format!("packing {}/{} ", collector + 1, args.collectors)
        } else {
            String::new()
        };
        let mut snapshots = match args.snapshots {
            true => Some(snapshot::SnapshotWriter::create(&snapshot::snapshot_dir(
                &args.out,
                (args.collectors > 1).then_some(config.seed),
            ))?),
            false => None,
        };
        let outcome = engine::run(&config, backend.as_mut(), None, &mut |view| {
            if let Some(writer) = snapshots.as_mut() {
                writer.observe(view);
            }
            let d = &view.record.data;
            bar.set_message(format!(
                "{label}shapes {} voxels {} density {:.5}",
                d.fig_num, d.voxel_num, d.density
            ));
            bar.tick();
        })?;
        if let Some(writer) = snapshots {
            writer.finish()?;
        }
        let record = RunRecord::new(&config, &outcome);
        let packing = if args.collectors > 1 {
            args.out.join(format!("packing_{}.csv", config.seed))
        } else {
            args.out.join("packing.csv")
        };
        results::write_packing(&packing, &outcome.figures, &outcome.times)?;
        densities.push(record.summary.density);
        let s = &record.summary;
        bar.suspend(|| {
            eprintln!(
                "{label}seed {}: {} shapes, density {:.6}, {} iterations, {:.3} s, {}",
                config.seed,
                s.fig_num,
                s.density,
                outcome.iterations.len(),
                s.total_time,
                if outcome.saturated() {
                    "saturated".to_string()
                } else {
                    format!("NOT saturated ({:?})", outcome.stop)
                }
            )
        });
        results.runs.push(record);
        // rewritten after every packing so that an interrupted series keeps what is finished
        results::write_results(&args.out.join("results.json"), &results)?;
    }
    bar.finish_and_clear();
    if densities.len() > 1 {
        let n = densities.len() as f64;
        let mean = densities.iter().sum::<f64>() / n;
        let variance = densities.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0);
        println!(
            "theta = {mean:.6} +- {:.6} (standard error, {} packings)",
            (variance / n).sqrt(),
            densities.len()
        );
    } else {
        println!("theta = {:.6}", densities[0]);
    }
    Ok(())
}

fn check_command(args: &CheckArgs) -> Result<bool> {
    let checks = check::check_dir(&args.dir, args.probes, args.seed)?;
    let mut all = true;
    for c in &checks {
        let seed = c.seed.map_or(String::new(), |s| format!("seed {s}: "));
        println!(
            "{seed}{} shapes, {} overlapping pairs, counts {}, density {}, area {}, probe {}/{} trials fit{}: {}",
            c.figures,
            c.overlapping_pairs,
            if c.count_matches { "match" } else { "DIFFER" },
            if c.density_matches { "matches" } else { "DIFFERS" },
            if c.area_matches { "matches" } else { "DIFFERS" },
            c.probe_free,
            c.probe_trials,
            if c.claimed_saturated { " (claimed saturated)" } else { "" },
            if c.passed() { "ok" } else { "FAILED" }
        );
        all &= c.passed();
    }
    Ok(all)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match &cli.command {
        Command::Run(args) => run_command(args).map(|()| true),
        Command::Check(args) => check_command(args),
        Command::Bench(args) => bench_command(args).map(|()| true),
        Command::Draw(args) => pictures::draw::command(args).map(|()| true),
        Command::Plot(args) => pictures::plot::command(args).map(|()| true),
        Command::Compare(args) => pictures::compare::command(args).map(|()| true),
    };
    match outcome {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(error) => {
            eprintln!("error: {error}");
            ExitCode::from(error.exit_code() as u8)
        }
    }
}
