//! `polyrsa bench`: the thesis's timing experiments (chapter 4) on the current backend. Every
//! run is verified in-process (overlap check and saturation probe, the code of `polyrsa check`)
//! and the files are written after each run, so an interrupted bench keeps what it measured.

use std::path::{Path, PathBuf};

use crate::backend::{AtOnce, Backend, BackendKind};
use crate::check::Verifier;
use crate::engine::{self, Config};
use crate::error::{Error, Result};
use crate::kernel::PrecisionKind;
use crate::pipeline::PipelineKind;
use crate::results::{write_atomic, write_results, ResultsFile, RunRecord};
use crate::shape::Shape;

/// Which of the thesis's experiments (with `bench scale`, ours) a bench runs.
#[derive(Clone, Debug)]
pub enum Experiment {
    /// thesis figure 4.2: worlds x K x T
    Sweep {
        worlds: Vec<u32>,
        added: Vec<u32>,
        thresholds: Vec<f64>,
    },
    /// thesis figure 4.7: worlds step, 2 step, ... up to max_world
    Sizes { max_world: u32, step: u32 },
    /// the scaling with the `auto` K, T and cap, per pipeline
    Scale {
        worlds: Vec<u32>,
        thesis_seconds: f64,
    },
    /// each shape at about `target` shapes per packing (the world chosen per shape), default
    /// flags: time and voxels per shape against the thesis's dimer (issue 27's table)
    Shapes {
        shapes: Vec<(String, Shape)>,
        target: u64,
    },
    /// issue 23's series: per world a series of about `cells_per_series / cells` packings,
    /// made as `run` makes them with each of `at_once` (packings side by side): collectors and
    /// shapes per second, the packing time apart from writing files
    Series {
        worlds: Vec<u32>,
        cells_per_series: u64,
        at_once: Vec<AtOnce>,
    },
}

impl Experiment {
    /// `bench sweep` with the thesis's values: worlds 25..100, K 512..8192, T 0.1..0.9.
    pub fn thesis_sweep() -> Experiment {
        Experiment::Sweep {
            worlds: vec![25, 50, 75, 100],
            added: vec![512, 1024, 2048, 4096, 8192],
            thresholds: vec![0.1, 0.3, 0.5, 0.7, 0.9],
        }
    }
}

/// A whole `polyrsa bench` as asked for: the experiment, the backend, the runs' shape, pipeline
/// and precision, and how each run is measured and where the files go. [`run`] carries it out;
/// `BenchRequest::default()` is `polyrsa bench sweep` with no flags.
#[derive(Clone, Debug)]
pub struct BenchRequest {
    pub experiment: Experiment,
    /// where the kernels run
    pub backend: BackendKind,
    /// packings per configuration (seeds 0..trials-1)
    pub trials: u32,
    /// saturation-probe trials per packing in the in-process check
    pub probes: u64,
    /// output folder (results.json, runs.csv and the thesis's CSV forms); None:
    /// results/bench-EXPERIMENT-BACKEND
    pub out: Option<PathBuf>,
    /// the runs' shape (`bench shapes`: each of its own); the thesis used dimer_x05
    pub shape: Shape,
    /// its name in the tables
    pub shape_name: String,
    /// the pipeline of every run; None: `bench scale` runs both, the others the device pipeline
    pub pipeline: Option<PipelineKind>,
    /// the kernels' arithmetic; None: the backend's choice
    pub precision: Option<PrecisionKind>,
    /// write into an `out` that holds a run's files (replacing its results.json)
    pub force: bool,
}

impl Default for BenchRequest {
    fn default() -> Self {
        BenchRequest {
            experiment: Experiment::thesis_sweep(),
            backend: BackendKind::Auto,
            trials: 5,
            probes: 20_000,
            out: None,
            shape: Config::default().shape,
            shape_name: "dimer_x05".into(),
            pipeline: None,
            precision: None,
            force: false,
        }
    }
}

/// Carries out `request` on the backend it names: every configuration `trials` times, each
/// verified, the files rewritten after each run; an error if any run failed its check.
pub fn run(request: &BenchRequest) -> Result<()> {
    // the backend's warning (no usable GPU) waits until the request passed its checks, so that
    // a usage error comes first and alone (as `run` does)
    let mut warnings = Vec::new();
    let mut backend =
        crate::backend::select(request.backend, &mut |w| warnings.push(w.to_string()))?;
    let bench = Bench {
        experiment: request.experiment.clone(),
        base: Config {
            shape: request.shape.clone(),
            pipeline: request.pipeline.unwrap_or(PipelineKind::Device),
            precision: request.precision.unwrap_or(backend.auto_precision()),
            ..Config::default()
        },
        shape_name: request.shape_name.clone(),
        pipeline: request.pipeline,
        trials: request.trials,
        probes: request.probes,
        out: request.out.clone(),
        force: request.force,
        warnings,
    };
    command(&bench, backend.as_mut())
}

/// A whole `polyrsa bench` on a chosen backend: the experiment, the configuration its runs
/// start from (shape and pipeline), and how each is measured and where the files go.
#[derive(Clone, Debug)]
pub struct Bench {
    pub experiment: Experiment,
    pub base: Config,
    /// the name of `base.shape` in the tables
    pub shape_name: String,
    /// the pipeline of every run; None: `bench scale` runs both, the others `base.pipeline`
    pub pipeline: Option<PipelineKind>,
    /// packings per configuration (seeds 0..trials-1)
    pub trials: u32,
    /// saturation-probe trials per packing in the in-process check
    pub probes: u64,
    /// default: results/bench-EXPERIMENT-BACKEND
    pub out: Option<PathBuf>,
    /// write into an `out` that holds a run's files ([`check_out`])
    pub force: bool,
    /// what choosing the backend warned of, told once the bench's checks have passed
    pub warnings: Vec<String>,
}

/// Refuses (bad input naming --force) an `out` that holds a run's files, whose results.json
/// the bench's would replace, as `run` refuses: a bench's own earlier folder (its results.json
/// has no series summary, and runs.csv is beside it) is simply rewritten. With `force` the
/// run's packing, state and series files go too, so that the folder is not half a run and half a
/// bench (series.json included); folders (pictures, snapshots) are left alone.
pub fn check_out(out: &Path, force: bool) -> Result<()> {
    let earlier = crate::results::run_files(out)?;
    let results_path = out.join("results.json");
    let earlier_bench = earlier.iter().all(|path| *path == results_path)
        && out.join("runs.csv").is_file()
        && crate::results::read_results(&results_path).is_ok_and(|file| file.series.is_none());
    if earlier.is_empty() || earlier_bench {
        return Ok(());
    }
    if !force {
        let names: Vec<String> = earlier
            .iter()
            .take(4)
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        let more = if earlier.len() > 4 { ", ..." } else { "" };
        return Err(Error::Input(format!(
            "--out {}: holds the files of a run ({}{more}), whose results.json the bench would \
             replace; choose another --out, or pass --force to replace them",
            out.display(),
            names.join(", ")
        )));
    }
    for path in &earlier {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        // series.json too: a run's description of its series (src/series), which would make
        // the folder read as a run's again
        let is_packing_or_state = name.is_some_and(|name| {
            crate::results::is_packing_file(&name)
                || crate::results::is_per_packing(&name, "state", ".bin")
                || name == "series.json"
        });
        if is_packing_or_state && path.is_file() {
            std::fs::remove_file(path).map_err(|e| {
                Error::Input(format!("--force: cannot remove {}: {e}", path.display()))
            })?;
        }
    }
    Ok(())
}

/// Runs `bench` on `backend`: every configuration `trials` times, each verified, the files
/// rewritten after each run; an error if any run failed its check.
pub fn command(bench: &Bench, backend: &mut dyn Backend) -> Result<()> {
    if let Experiment::Series {
        worlds,
        cells_per_series,
        at_once,
    } = &bench.experiment
    {
        return series_command(bench, backend, worlds, *cells_per_series, at_once);
    }
    let base = &bench.base;
    let memory = backend.free_memory().unwrap_or(1 << 30);
    let (configs, name, writer): (Vec<Config>, &str, CsvWriter) = match &bench.experiment {
        Experiment::Sweep {
            worlds,
            added,
            thresholds,
        } => (
            sweep_configs(base, worlds, added, thresholds),
            "sweep",
            write_sweep_csvs,
        ),
        Experiment::Sizes { max_world, step } => {
            use crate::config::LARGEST_SQUARE_SIDE;
            if *step < 3 {
                return Err(Error::Input(format!(
                    "--step: {step} must be at least 3 (the worlds are --step, 2 x --step, ... \
                     cells a side, and a world needs at least 3x3 cells)"
                )));
            }
            // checked before the list of worlds is made (Config::validate checks each world)
            if *max_world > LARGEST_SQUARE_SIDE {
                return Err(Error::Input(format!(
                    "--max-world: {max_world} is more than this build can index (at most \
                     {LARGEST_SQUARE_SIDE}, a world of {LARGEST_SQUARE_SIDE}x{LARGEST_SQUARE_SIDE} cells)"
                )));
            }
            if step > max_world {
                return Err(Error::Input(format!(
                    "--max-world: {max_world} is below --step {step}: no world to run"
                )));
            }
            let worlds: Vec<u32> = (1..=max_world / step).map(|k| k * step).collect();
            (sizes_configs(base, &worlds), "sizes", write_sizes_csvs)
        }
        Experiment::Scale {
            worlds,
            thesis_seconds,
        } => {
            let pipelines = match bench.pipeline {
                Some(one) => vec![one],
                None => vec![PipelineKind::Device, PipelineKind::Thesis],
            };
            (
                scale_configs(base, worlds, &pipelines, memory, *thesis_seconds),
                "scale",
                write_scale_csvs,
            )
        }
        Experiment::Series { .. } => unreachable!("bench series returned above"),
        Experiment::Shapes { shapes, target } => {
            if *target == 0 {
                return Err(Error::Input("--target: must be at least 1 shape".into()));
            }
            let configs = shapes
                .iter()
                .map(|(_, shape)| shapes_config(base, shape, *target));
            let configs = configs.map(|c| c.with_choices(None, None, None, memory));
            (configs.collect(), "shapes", write_shapes_csvs)
        }
    };
    let labels: Vec<String> = match &bench.experiment {
        Experiment::Shapes { shapes, .. } => shapes.iter().map(|(n, _)| n.clone()).collect(),
        _ => vec![bench.shape_name.clone(); configs.len()],
    };
    for config in &configs {
        config
            .validate()
            .map_err(|e| in_bench_flags(e, &bench.experiment))?;
    }
    if bench.trials == 0 {
        return Err(Error::Input("--trials: must be at least 1".into()));
    }
    let out = open_out(bench, backend, name)?;
    let runs = Runs {
        configs: &configs,
        labels: &labels,
        trials: bench.trials,
        probes: bench.probes,
    };
    let rows = run_series(&runs, backend, &out, writer)?;
    crate::tell!("wrote {}", out.display());
    check_all_verified(&rows)
}

/// A configuration's refusal ([`Config::validate`], which speaks of `run`'s flags) in the
/// words of the bench's own flags: `--worlds 0` is named as `--worlds`, not `--world`.
fn in_bench_flags(error: Error, experiment: &Experiment) -> Error {
    let Error::Input(message) = error else {
        return error;
    };
    let renames: &[(&str, &str)] = match experiment {
        Experiment::Sweep { .. } => &[("--world:", "--worlds:"), ("--threshold:", "--thresholds:")],
        Experiment::Scale { .. } => &[
            ("--world:", "--worlds:"),
            ("--max-seconds:", "--thesis-seconds:"),
        ],
        Experiment::Series { .. } => &[("--world:", "--worlds:")],
        Experiment::Sizes { .. } => &[("--world:", "--max-world / --step:")],
        Experiment::Shapes { .. } => &[("--world:", "--target (the world it makes):")],
    };
    let message = renames
        .iter()
        .find_map(|(run, bench)| {
            message
                .strip_prefix(run)
                .map(|rest| format!("{bench}{rest}"))
        })
        .unwrap_or(message);
    Error::Input(message)
}

/// The bench's output folder (default results/bench-NAME-BACKEND), checked ([`check_out`]) and
/// made, once the bench's own checks have passed: then its warnings are told.
fn open_out(bench: &Bench, backend: &dyn Backend, name: &str) -> Result<PathBuf> {
    let out = bench
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("results/bench-{name}-{}", backend.name())));
    check_out(&out, bench.force)?;
    for warning in &bench.warnings {
        crate::tell!("warning: {warning}");
    }
    crate::tell!("bench {name} on {} ({})", backend.name(), backend.device());
    crate::series::prepare_out(&out)?;
    Ok(out)
}

/// Writes a bench's CSV files from the rows so far.
pub type CsvWriter = fn(&Path, &[BenchRow]) -> Result<()>;

/// One measured packing of a bench.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchRow {
    pub pipeline: &'static str,
    /// the shape's name (builtin, or the bench's label for a --polydisk one)
    pub shape: String,
    /// its disks
    pub disks: usize,
    pub world: u32,
    pub added: u32,
    pub threshold: f64,
    pub trial: u32,
    pub seconds: f64,
    pub figures: usize,
    pub density: f64,
    pub iterations: usize,
    pub saturated: bool,
    pub verified: bool,
    /// stopped at --max-seconds (thesis-pipeline runs of `bench scale`)
    pub stopped_at_limit: bool,
    /// seconds per stage, summed over the run
    pub stage_seconds: [f64; 5],
    /// the most voxels left after any iteration, and their sum over the iterations (what
    /// stages A and E work through)
    pub peak_voxels: u64,
    pub voxel_iterations: u64,
}

/// Overlap check and a saturation probe of `probes` trials: `polyrsa check`'s own code.
fn verify(config: &Config, outcome: &engine::Outcome, probes: u64) -> bool {
    let p = &outcome.params;
    let world = [p.world_x, p.world_y];
    let clearance = crate::check::probe_clearance(config.precision.name(), config.overlap_margin());
    let verifier =
        Verifier::new(config.shape.disks(), world, &outcome.figures).with_clearance(clearance);
    verifier
        .overlapping_pairs(crate::check::OVERLAP_TOLERANCE, 0)
        .0
        == 0
        && crate::check::probe(&verifier, world, probes, config.seed ^ 0x5eed) == 0
}

/// What [`run_series`] runs: each configuration (its shape named by the label beside it)
/// `trials` times, seeds seed..seed+trials-1, each checked with `probes` probe trials.
pub struct Runs<'a> {
    pub configs: &'a [Config],
    pub labels: &'a [String],
    pub trials: u32,
    pub probes: u64,
}

/// Runs `runs` in order, printing a table line per run and rewriting `out/results.json` and
/// `out/<csv_name>` after each.
pub fn run_series(
    runs: &Runs,
    backend: &mut dyn Backend,
    out: &Path,
    write_csvs: CsvWriter,
) -> Result<Vec<BenchRow>> {
    let (trials, probes) = (runs.trials, runs.probes);
    let mut rows = Vec::new();
    let mut results = ResultsFile {
        runs: Vec::new(),
        series: None,
    };
    // the pipeline first: `bench scale` runs both, and its rows would not tell them apart
    crate::say!(
        "{:>8} {:>6} {:>6} {:>6} {:>5} {:>10} {:>8} {:>9} {:>5} {:>9}",
        "pipeline",
        "world",
        "K",
        "T",
        "trial",
        "seconds",
        "shapes",
        "density",
        "iter",
        "verified"
    );
    for (config, label) in runs.configs.iter().zip(runs.labels) {
        for trial in 0..trials {
            let config = Config {
                seed: config.seed + trial as u64,
                ..config.clone()
            };
            let outcome = engine::run(&config, backend, None, &mut |_| {})?;
            let verified = outcome.saturated() && verify(&config, &outcome, probes);
            let mut stage_seconds = [0.0; 5];
            for it in &outcome.iterations {
                let t = &it.timers;
                for (sum, v) in stage_seconds.iter_mut().zip([
                    t.generation,
                    t.reject_vs_existing,
                    t.reject_vs_new,
                    t.split_voxels,
                    t.reject_voxels,
                ]) {
                    *sum += v;
                }
            }
            let record = RunRecord::new(&config, &outcome);
            let voxels = outcome.iterations.iter().map(|it| it.data.voxel_num);
            let row = BenchRow {
                pipeline: config.pipeline.name(),
                shape: label.clone(),
                disks: config.shape.disks().len(),
                world: config.cells_x,
                added: config.added,
                threshold: config.threshold,
                trial,
                seconds: outcome.total_seconds,
                figures: outcome.figures.len(),
                density: record.summary.density,
                iterations: outcome.iterations.len(),
                saturated: outcome.saturated(),
                verified,
                stopped_at_limit: outcome.stop == engine::StopReason::TimeLimit,
                stage_seconds,
                peak_voxels: voxels.clone().max().unwrap_or(0),
                voxel_iterations: voxels.sum(),
            };
            crate::say!(
                "{:>8} {:>6} {:>6} {:>6.4} {:>5} {:>10.4} {:>8} {:>9.6} {:>5} {:>9}",
                row.pipeline,
                row.world,
                row.added,
                row.threshold,
                trial,
                row.seconds,
                row.figures,
                row.density,
                row.iterations,
                if verified { "ok" } else { "FAILED" }
            );
            results.runs.push(record);
            rows.push(row);
            write_results(&out.join("results.json"), &results)?;
            write_csvs(out, &rows)?;
        }
    }
    Ok(rows)
}

fn csv(path: &Path, header: &str, lines: impl Iterator<Item = String>) -> Result<()> {
    let mut text = format!("{header}\n");
    for line in lines {
        text.push_str(&line);
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

/// Per-run rows with all columns (ours) plus the thesis's own forms.
pub fn write_runs_csv(out: &Path, rows: &[BenchRow]) -> Result<()> {
    csv(
        &out.join("runs.csv"),
        "world,added,threshold,trial,seconds,shapes,density,iterations,saturated,verified,generation,reject_vs_existing,reject_vs_new,split_voxels,reject_voxels,pipeline",
        rows.iter().map(|r| {
            let s = r.stage_seconds;
            format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.world, r.added, r.threshold, r.trial, r.seconds, r.figures, r.density, r.iterations, r.saturated, r.verified, s[0], s[1], s[2], s[3], s[4], r.pipeline
            )
        }),
    )
}

/// Thesis figure 4.2's files: results_WORLD.csv with rows threshold,K,world,seconds (no header,
/// as the thesis's own).
pub fn write_sweep_csvs(out: &Path, rows: &[BenchRow]) -> Result<()> {
    write_runs_csv(out, rows)?;
    let mut worlds: Vec<u32> = rows.iter().map(|r| r.world).collect();
    worlds.dedup();
    for world in worlds {
        let mut text = String::new();
        for r in rows.iter().filter(|r| r.world == world) {
            text.push_str(&format!(
                "{},{},{},{}\n",
                r.threshold, r.added, r.world, r.seconds
            ));
        }
        write_atomic(&out.join(format!("results_{world}.csv")), text.as_bytes())?;
    }
    Ok(())
}

/// Thesis figure 4.7's files: results_sizes.csv (threshold,K,size,seconds) and
/// results_sizes_avg.csv (size,mean seconds), headerless like the thesis's.
pub fn write_sizes_csvs(out: &Path, rows: &[BenchRow]) -> Result<()> {
    write_runs_csv(out, rows)?;
    let mut text = String::new();
    for r in rows {
        text.push_str(&format!(
            "{},{},{},{}\n",
            r.threshold, r.added, r.world, r.seconds
        ));
    }
    write_atomic(&out.join("results_sizes.csv"), text.as_bytes())?;
    let mut average = String::new();
    let mut worlds: Vec<u32> = rows.iter().map(|r| r.world).collect();
    worlds.dedup();
    for world in worlds {
        let times: Vec<f64> = rows
            .iter()
            .filter(|r| r.world == world)
            .map(|r| r.seconds)
            .collect();
        average.push_str(&format!(
            "{},{}\n",
            world,
            times.iter().sum::<f64>() / times.len() as f64
        ));
    }
    write_atomic(&out.join("results_sizes_avg.csv"), average.as_bytes())
}

/// The thesis's cap rule split while at most `cap` voxels existed, so up to 8 x cap could; ours
/// bounds the count itself. Its caps, in ours: 8 x theirs.
const THESIS_CAP_FACTOR: u64 = 8;

/// Thesis figure 4.2: worlds x K x T, voxel cap 1e6.
pub fn sweep_configs(
    base: &Config,
    worlds: &[u32],
    added: &[u32],
    thresholds: &[f64],
) -> Vec<Config> {
    let mut configs = Vec::new();
    for &world in worlds {
        for &threshold in thresholds {
            for &k in added {
                configs.push(Config {
                    cells_x: world,
                    cells_y: world,
                    added: k,
                    threshold,
                    // the thesis's cap for these runs (4.1.2: "more than 1 million")
                    voxel_cap: 1_000_000 * THESIS_CAP_FACTOR,
                    ..base.clone()
                });
            }
        }
    }
    configs
}

/// Thesis figure 4.7: T = 0.98, K = 1024 * s / 25, voxel cap 5e5 (8 per cell beyond 250^2).
pub fn sizes_configs(base: &Config, worlds: &[u32]) -> Vec<Config> {
    worlds
        .iter()
        .map(|&s| Config {
            cells_x: s,
            cells_y: s,
            added: 1024 * s / 25,
            threshold: 0.98,
            // the thesis's 5e5 (8 voxels per cell at 250^2), kept at 8 per cell beyond: a
            // fixed 5e5 refuses every split after the first from 500^2 on and the run crawls
            voxel_cap: 500_000.max(8 * s as u64 * s as u64) * THESIS_CAP_FACTOR,
            ..base.clone()
        })
        .collect()
}

/// The issue-8 scaling bench: worlds with the `auto` K, T and voxel cap (for a device with
/// `memory` free bytes), each pipeline in `pipelines`; thesis-pipeline runs stop after
/// `thesis_seconds` (it takes minutes on large worlds).
pub fn scale_configs(
    base: &Config,
    worlds: &[u32],
    pipelines: &[PipelineKind],
    memory: u64,
    thesis_seconds: f64,
) -> Vec<Config> {
    let mut configs = Vec::new();
    for &s in worlds {
        for &pipeline in pipelines {
            let config = Config {
                cells_x: s,
                cells_y: s,
                pipeline,
                max_seconds: (pipeline == PipelineKind::Thesis).then_some(thesis_seconds),
                ..base.clone()
            };
            configs.push(config.with_choices(None, None, None, memory));
        }
    }
    configs
}

/// `bench scale`'s files: results_scale.csv (pipeline, world, shapes, seconds, us per shape)
/// and scale.png (time per shape against shapes, per pipeline).
pub fn write_scale_csvs(out: &Path, rows: &[BenchRow]) -> Result<()> {
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for r in rows.iter().filter(|r| r.saturated) {
        let point = (r.figures as f64, r.seconds * 1e6 / r.figures.max(1) as f64);
        match series.iter_mut().find(|(label, _)| label == r.pipeline) {
            Some((_, points)) => points.push(point),
            None => series.push((r.pipeline.to_string(), vec![point])),
        }
    }
    crate::pictures::scale::write(
        &crate::pictures::scale::ScalePicture { series },
        &out.join("scale.png"),
    )?;
    csv(
        &out.join("results_scale.csv"),
        "pipeline,world,added,threshold,trial,shapes,seconds,us_per_shape,iterations,saturated,verified",
        rows.iter().map(|r| {
            format!(
                "{},{},{},{},{},{},{},{},{},{},{}",
                r.pipeline,
                r.world,
                r.added,
                r.threshold,
                r.trial,
                r.figures,
                r.seconds,
                r.seconds * 1e6 / r.figures.max(1) as f64,
                r.iterations,
                r.saturated,
                r.verified
            )
        }),
    )
}

/// The coverage `bench shapes` picks a world for: about the lowest of the builtins' saturated
/// coverages (fibrinogen's, 0.30; the others' 0.4 to 0.59), so each packing holds about the
/// target's shapes to twice it.
const EXPECTED_COVERAGE: f64 = 0.3;

/// `base` with `shape` in the square world of about `target` shapes at saturation.
pub fn shapes_config(base: &Config, shape: &Shape, target: u64) -> Config {
    let config = Config {
        shape: shape.clone(),
        ..base.clone()
    };
    let cell = config.cell_size();
    let cells = (target as f64 * shape.area() / EXPECTED_COVERAGE).sqrt() / cell;
    let cells = cells.round().clamp(3.0, 1e5) as u32;
    Config {
        cells_x: cells,
        cells_y: cells,
        ..config
    }
}

/// The thesis's dimer, against which `bench shapes` states each shape's time per shape.
const REFERENCE_SHAPE: &str = "dimer_x05";

/// `bench shapes`' table, results_shapes.csv: per run, the shape, its disks and world, shapes
/// placed, seconds and microseconds per shape (and that over the mean of the dimer_x05 runs,
/// empty without them), the peak voxel count and the voxel-iterations per shape.
pub fn write_shapes_csvs(out: &Path, rows: &[BenchRow]) -> Result<()> {
    write_runs_csv(out, rows)?;
    let per_shape = |r: &BenchRow| r.seconds * 1e6 / r.figures.max(1) as f64;
    let dimer: Vec<f64> = rows
        .iter()
        .filter(|r| r.shape == REFERENCE_SHAPE && r.saturated)
        .map(per_shape)
        .collect();
    let reference = (!dimer.is_empty()).then(|| dimer.iter().sum::<f64>() / dimer.len() as f64);
    csv(
        &out.join("results_shapes.csv"),
        "shape,disks,pipeline,world,trial,shapes,seconds,us_per_shape,us_per_shape_over_dimer,peak_voxels,peak_voxels_per_shape,voxel_iterations_per_shape,iterations,density,saturated,verified",
        rows.iter().map(|r| {
            let shapes = r.figures.max(1) as f64;
            let over = reference.map_or(String::new(), |d| format!("{:.3}", per_shape(r) / d));
            format!(
                "{},{},{},{},{},{},{},{:.4},{},{},{:.3},{:.3},{},{},{},{}",
                r.shape,
                r.disks,
                r.pipeline,
                r.world,
                r.trial,
                r.figures,
                r.seconds,
                per_shape(r),
                over,
                r.peak_voxels,
                r.peak_voxels as f64 / shapes,
                r.voxel_iterations as f64 / shapes,
                r.iterations,
                r.density,
                r.saturated,
                r.verified
            )
        }),
    )
}

/// Every saturated run passed its check, and every unsaturated one is a thesis-pipeline run
/// stopped at its time limit (the only runs a bench lets stop early).
pub fn check_all_verified(rows: &[BenchRow]) -> Result<()> {
    let failed = rows
        .iter()
        .filter(|r| !r.verified && (r.saturated || r.pipeline != "thesis" || !r.stopped_at_limit))
        .count();
    if failed > 0 {
        return Err(Error::Failed(format!(
            "{failed} bench runs ended unsaturated or failed the check"
        )));
    }
    Ok(())
}

/// One series of `bench series`: a world, how many packings side by side, and where the time
/// went (the packings apart from writing their files; start-up not counted).
#[derive(Clone, Debug)]
pub struct SeriesRow {
    pub world: u32,
    /// the --packings-at-once asked for ("1", "auto", ...) and what it made side by side
    pub at_once: String,
    pub side_by_side: usize,
    pub trial: u32,
    pub collectors: u64,
    pub shapes: u64,
    /// from the series' start until its last packing was made
    pub packing_seconds: f64,
    /// writing packing files and results.json beside the packings
    pub files_seconds: f64,
    /// until every file was written
    pub total_seconds: f64,
    pub collectors_per_second: f64,
    pub shapes_per_second: f64,
    pub us_per_shape: f64,
    /// every packing saturated and passed `polyrsa check`'s overlap test and probe
    pub verified: bool,
    /// with packings side by side as lanes of one device: the device operations they asked
    /// for and those the shared device made (None: one at a time, or a backend each)
    pub lanes: Option<crate::backend::LaneCounts>,
}

fn at_once_name(at_once: AtOnce) -> String {
    match at_once {
        AtOnce::Auto => "auto".into(),
        AtOnce::Count(n) => n.to_string(),
    }
}

/// `bench series`: per world and packings-at-once setting, a series made by the series
/// scheduler that `run` uses (Plan::run_timed) into OUT/series-WORLD-ATONCE/, each packing
/// checked from its file afterwards, a row per series in results_series.csv.
fn series_command(
    bench: &Bench,
    backend: &mut dyn Backend,
    worlds: &[u32],
    cells_per_series: u64,
    at_once: &[AtOnce],
) -> Result<()> {
    if worlds.is_empty() || worlds.contains(&0) {
        return Err(Error::Input(
            "--worlds: each world must be at least 1 cell".into(),
        ));
    }
    if cells_per_series == 0 {
        return Err(Error::Input(
            "--cells-per-series: must be at least 1".into(),
        ));
    }
    if bench.trials == 0 {
        return Err(Error::Input("--trials: must be at least 1".into()));
    }
    let kind = match backend.name() {
        "cpu" => BackendKind::Cpu,
        _ => BackendKind::Cuda,
    };
    let configs: Vec<Config> = worlds
        .iter()
        .map(|&world| Config {
            cells_x: world,
            cells_y: world,
            seed: 0,
            ..bench.base.clone()
        })
        .collect();
    for config in &configs {
        config
            .clone()
            .with_choices(None, None, None, 1 << 30)
            .validate()
            .map_err(|e| in_bench_flags(e, &bench.experiment))?;
    }
    let out = open_out(bench, backend, "series")?;
    crate::say!(
        "{:>6} {:>7} {:>5} {:>5} {:>7} {:>10} {:>9} {:>8} {:>8} {:>10} {:>9} {:>8}",
        "world",
        "at_once",
        "made",
        "trial",
        "packngs",
        "shapes",
        "packing_s",
        "files_s",
        "total_s",
        "shapes/s",
        "us/shape",
        "verified"
    );
    let never = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let quiet = crate::series::Options {
        quiet: true,
        silent: true,
        ..crate::series::Options::default()
    };
    let mut rows = Vec::new();
    for config in &configs {
        let (world, cells) = (
            config.cells_x,
            u64::from(config.cells_x) * u64::from(config.cells_y),
        );
        let collectors = (cells_per_series / cells).max(1);
        for &asked in at_once {
            for trial in 0..bench.trials {
                let memory = backend.free_memory().unwrap_or(1 << 30);
                let side_by_side = asked.resolve(backend, cells, collectors, memory);
                let config =
                    config
                        .clone()
                        .with_choices(None, None, None, memory / side_by_side as u64);
                let dir = out.join(format!("series-{world}-{}", at_once_name(asked)));
                let plan = crate::series::Plan::fresh(config, collectors, &dir, true)?;
                let first = crate::backend::select(kind, &mut |_| {})?;
                let mut workers = crate::backend::workers(first, side_by_side, None)?;
                let (end, times) = plan.run_timed(&mut workers, &quiet, &never)?;
                let lanes = workers.first().and_then(|w| w.lanes());
                drop(workers);
                let complete = matches!(&end, crate::series::End::Finished(s) if s.complete());
                let checks = crate::check::check_dir(&dir, bench.probes, 0x5eed)?;
                let shapes: u64 = checks.iter().map(|c| c.figures as u64).sum();
                let row = SeriesRow {
                    world,
                    at_once: at_once_name(asked),
                    side_by_side,
                    trial,
                    collectors,
                    shapes,
                    packing_seconds: times.packings,
                    files_seconds: times.files,
                    total_seconds: times.total,
                    collectors_per_second: collectors as f64 / times.packings,
                    shapes_per_second: shapes as f64 / times.packings,
                    us_per_shape: times.packings * 1e6 / shapes.max(1) as f64,
                    verified: complete
                        && checks.len() as u64 == collectors
                        && checks.iter().all(|c| c.passed()),
                    lanes,
                };
                crate::say!(
                    "{:>6} {:>7} {:>5} {:>5} {:>7} {:>10} {:>9.4} {:>8.4} {:>8.4} {:>10.4e} {:>9.4} {:>8}",
                    row.world,
                    row.at_once,
                    row.side_by_side,
                    row.trial,
                    row.collectors,
                    row.shapes,
                    row.packing_seconds,
                    row.files_seconds,
                    row.total_seconds,
                    row.shapes_per_second,
                    row.us_per_shape,
                    if row.verified { "ok" } else { "FAILED" }
                );
                rows.push(row);
                write_series_csv(&out, &rows)?;
            }
        }
    }
    crate::tell!("wrote {}", out.display());
    match rows.iter().filter(|r| !r.verified).count() {
        0 => Ok(()),
        failed => Err(Error::Failed(format!(
            "{failed} of the {} series had a packing that is not saturated or failed its check",
            rows.len()
        ))),
    }
}

/// `bench series`' file: results_series.csv, a row per series.
pub fn write_series_csv(out: &Path, rows: &[SeriesRow]) -> Result<()> {
    csv(
        &out.join("results_series.csv"),
        "world,at_once,side_by_side,trial,collectors,shapes,packing_seconds,files_seconds,total_seconds,collectors_per_second,shapes_per_second,us_per_shape,verified,lanes,operations_asked,operations_made",
        rows.iter().map(|r| {
            let (asked, made) = r
                .lanes
                .map_or((String::new(), String::new()), |l| (l.asked.to_string(), l.made.to_string()));
            format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{asked},{made}",
                r.world,
                r.at_once,
                r.side_by_side,
                r.trial,
                r.collectors,
                r.shapes,
                r.packing_seconds,
                r.files_seconds,
                r.total_seconds,
                r.collectors_per_second,
                r.shapes_per_second,
                r.us_per_shape,
                r.verified,
                r.lanes.is_some(),
            )
        }),
    )
}
