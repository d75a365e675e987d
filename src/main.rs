//! The polyrsa command line: the flags parsed (their clap types are all in polyrsa::cli), turned
//! into the library's inputs, signals, and exit codes: 0 done, 1 a check failed, 2 bad input,
//! 3 a failure while running, 130 interrupted. All the work is in the library (`run`: polyrsa::series).

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clap::Parser;

use polyrsa::backend::{self, Backend, BackendKind};
use polyrsa::cli::{BenchArgs, BenchExperiment, CheckArgs, Cli, Command, RunArgs};
use polyrsa::pictures;
use polyrsa::pipeline::PipelineKind;
use polyrsa::series::{self, End, Plan};
use polyrsa::{bench, check, Config, Error, Result, Shape};

fn bench_command(args: &BenchArgs) -> Result<()> {
    let experiment = match &args.experiment {
        BenchExperiment::Sweep {
            worlds,
            added,
            thresholds,
        } => bench::Experiment::Sweep {
            worlds: worlds.clone(),
            added: added.clone(),
            thresholds: thresholds.clone(),
        },
        BenchExperiment::Sizes { max_world, step } => bench::Experiment::Sizes {
            max_world: *max_world,
            step: *step,
        },
        BenchExperiment::Scale {
            worlds,
            thesis_seconds,
        } => bench::Experiment::Scale {
            worlds: worlds.clone(),
            thesis_seconds: *thesis_seconds,
        },
    };
    let mut backend = select_backend(args.backend)?;
    let bench = bench::Bench {
        experiment,
        base: Config {
            shape: Shape::builtin(&args.shape)?,
            pipeline: args.pipeline.unwrap_or(PipelineKind::Device),
            precision: args.precision.unwrap_or(backend.auto_precision()),
            ..Config::default()
        },
        pipeline: args.pipeline,
        trials: args.trials,
        probes: args.probes,
        out: args.out.clone(),
    };
    bench::command(&bench, backend.as_mut())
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

/// The configuration `run`'s flags ask for, on `backend`: its free memory sizes the `auto`
/// voxel cap, and it knows the `auto` precision. series::Plan::fresh validates it.
fn run_config(args: &RunArgs, backend: &dyn Backend) -> Result<Config> {
    let (cells_x, cells_y) = args.world;
    let memory = backend.free_memory().unwrap_or(1 << 30);
    let mut config = Config {
        shape: shape_of(args)?,
        cells_x,
        cells_y,
        cell_size: args.cell_size,
        seed: args.seed,
        pipeline: args.pipeline,
        precision: args.precision.unwrap_or(backend.auto_precision()),
        max_iterations: args.max_iterations,
        max_seconds: args.max_seconds,
        ..Config::default()
    }
    .with_choices(args.added, args.threshold, args.voxel_cap, memory);
    if args.precision.is_none() {
        config.auto.push("precision".to_string());
    }
    Ok(config)
}

fn select_backend(kind: BackendKind) -> Result<Box<dyn Backend>> {
    backend::select(kind, &mut |warning| polyrsa::tell!("warning: {warning}"))
}

/// SIGINT and SIGTERM set the returned flag, which the engine polls between iterations; a
/// second signal quits at once (files already written stay as they were: writes are atomic).
fn interrupt_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let handler_flag = flag.clone();
    let installed = ctrlc::set_handler(move || {
        if handler_flag.swap(true, Ordering::SeqCst) {
            polyrsa::tell!(
                "\npolyrsa: interrupted again: quitting without saving the current packing"
            );
            std::process::exit(130);
        }
        polyrsa::tell!(
            "\npolyrsa: interrupted: finishing the current iteration, then saving the state \
             (interrupt again to quit at once without saving)"
        );
    });
    if let Err(e) = installed {
        polyrsa::tell!(
            "warning: no handler for Ctrl-C ({e}); an interrupted run cannot be resumed"
        );
    }
    flag
}

/// Runs (or resumes) a series; true when it was interrupted (exit 130).
fn run_command(args: &RunArgs) -> Result<bool> {
    if !(args.checkpoint_seconds.is_finite() && args.checkpoint_seconds >= 0.0) {
        return Err(Error::Input(format!(
            "--checkpoint-seconds: {} must be a finite number of seconds, at least 0",
            polyrsa::error::short_number(args.checkpoint_seconds)
        )));
    }
    let (plan, backend) = match &args.resume {
        Some(dir) => {
            let limits = series::Limits {
                max_iterations: args.max_iterations,
                max_seconds: args.max_seconds,
            };
            let Some(plan) = Plan::resume(dir, limits)? else {
                return Ok(false);
            };
            // a resume keeps the backend the packings ran on unless --backend says otherwise
            let backend = select_backend(args.backend.unwrap_or(plan.started_on()))?;
            (plan, backend)
        }
        None => {
            // the `auto` voxel cap depends on the memory of the device in use
            let backend = select_backend(args.backend.unwrap_or(BackendKind::Auto))?;
            let config = run_config(args, backend.as_ref())?;
            let (config, collectors) = match args.shard {
                Some((index, count)) => {
                    let (offset, share) =
                        polyrsa::merge::shard_seeds(args.collectors, index, count)?;
                    let seed = args.seed.checked_add(offset).ok_or_else(|| {
                        Error::Input(format!("--seed {}: too large for --shard", args.seed))
                    })?;
                    (Config { seed, ..config }, share)
                }
                None => (config, args.collectors),
            };
            let plan = Plan::fresh(config, collectors, &args.out, args.force)?;
            (plan, backend)
        }
    };
    let out = plan.out().to_path_buf();
    let mut workers = backend::workers(
        backend,
        args.packings_at_once as usize,
        args.devices.as_ref(),
    )?;
    let options = series::Options {
        checkpoint_seconds: Some(args.checkpoint_seconds),
        snapshots: args.snapshots,
        quiet: args.quiet,
        log_iterations: args.log_iterations,
        interrupt_after_iterations: args.interrupt_after_iterations,
    };
    let end = plan.run(&mut workers, &options, &interrupt_flag())?;
    // The process ends next, and the driver frees a CUDA context with it, so the backends are
    // not torn down first: their release was part of the 77-80 ms from the last iteration to
    // the end of `run` (H200, POLYRSA_TRACE; not measured apart from writing the files).
    std::mem::forget(workers);
    match end {
        End::Finished(summary) => {
            polyrsa::say!("{}", series::verdict(&summary, &out));
            Ok(false)
        }
        End::Interrupted => Ok(true),
    }
}

fn check_command(args: &CheckArgs) -> Result<bool> {
    check::command(args)
}

fn main() -> ExitCode {
    polyrsa::trace("main");
    let cli = Cli::parse();
    let outcome = match &cli.command {
        Command::Run(args) => match run_command(args) {
            Ok(true) => return ExitCode::from(130),
            other => other.map(|_| true),
        },
        Command::Check(args) => check_command(args),
        Command::Bench(args) => bench_command(args).map(|()| true),
        Command::Draw(args) => pictures::draw::command(args).map(|()| true),
        Command::Plot(args) => pictures::plot::command(args).map(|()| true),
        Command::Compare(args) => pictures::compare::command(args).map(|()| true),
        Command::Analyze(args) => polyrsa::analyze::command(args).map(|()| true),
        Command::Merge(args) => polyrsa::merge::merge(&args.dirs, &args.out).map(|summary| {
            polyrsa::say!("{}", series::verdict(&summary, &args.out));
            true
        }),
    };
    polyrsa::trace("done");
    match outcome {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(error) => {
            polyrsa::tell!("error: {error}");
            ExitCode::from(error.exit_code() as u8)
        }
    }
}
