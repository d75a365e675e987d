//! The polyrsa command line: the flags parsed (their clap types are all in polyrsa::cli), turned
//! into the library's inputs, signals, and exit codes: 0 done, 1 a check failed, 2 bad input,
//! 3 a failure while running, 130 interrupted. All the work is in the library (`run`: polyrsa::series).

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clap::Parser;

use polyrsa::cli::{CheckArgs, Cli, Command, RunArgs};
use polyrsa::pictures;
use polyrsa::series::{self, End};
use polyrsa::{check, Result};

/// Signals closer together than this are one interrupt: GNU `timeout` sends its signal to the
/// run and then to the run's process group, and a wrapper script may pass a Ctrl-C on to a
/// run that got it already, so one interrupt can arrive twice a moment apart (issue 26: 1 in
/// 12 such interrupts quit without saving). A person who means "quit now" presses again later.
const SAME_INTERRUPT: std::time::Duration = std::time::Duration::from_secs(1);

/// SIGINT and SIGTERM set the returned flag, which the engine polls between iterations; a
/// second interrupt, at least SAME_INTERRUPT after the first, quits at once (files already
/// written stay as they were: writes are atomic).
fn interrupt_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let handler_flag = flag.clone();
    // when the first interrupt came (ctrlc runs the handler on one thread, one call at a time)
    let mut first: Option<std::time::Instant> = None;
    let installed = ctrlc::set_handler(move || {
        match first {
            Some(at) if at.elapsed() >= SAME_INTERRUPT => {
                polyrsa::tell!(
                    "\npolyrsa: interrupted again: quitting without saving the current packing"
                );
                std::process::exit(130);
            }
            // the same interrupt delivered twice: already being handled
            Some(_) => return,
            None => first = Some(std::time::Instant::now()),
        }
        handler_flag.store(true, Ordering::SeqCst);
        polyrsa::tell!(
            "\npolyrsa: interrupted: finishing the current iteration, then saving the state \
             (interrupt again, a second from now or later, to quit at once without saving)"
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
    let request = args.request()?;
    let Some(series::Prepared { plan, mut workers }) = request.prepare()? else {
        return Ok(false);
    };
    let at_once = workers.len();
    let (end, times) = plan.run_timed(&mut workers, &request.options, &interrupt_flag())?;
    if !request.options.quiet {
        polyrsa::tell!(
            "{:.3} s: the packings {:.3} s ({at_once} side by side), writing files {:.3} s beside them",
            times.total,
            times.packings,
            times.files
        );
    }
    if let Some(lanes) = workers.first().and_then(|w| w.lanes()) {
        polyrsa::trace(&format!(
            "lanes: the packings asked for {} device operations, the shared device made {} \
             ({} launches and scans went in {} batched ones)",
            lanes.asked, lanes.made, lanes.batched, lanes.batches
        ));
    }
    // The process ends next, and the driver frees a CUDA context with it, so the backends are
    // not torn down first: their release was part of the 77-80 ms from the last iteration to
    // the end of `run` (H200, POLYRSA_TRACE; not measured apart from writing the files).
    std::mem::forget(workers);
    match end {
        End::Finished(summary) => {
            polyrsa::say!("{}", series::verdict(&summary, request.out()));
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
    polyrsa::ignore_file_size_signal();
    let cli = Cli::parse();
    let outcome = match &cli.command {
        Command::Run(args) => match run_command(args) {
            Ok(true) => return ExitCode::from(130),
            other => other.map(|_| true),
        },
        Command::Check(args) => check_command(args),
        Command::Bench(args) => args
            .request()
            .and_then(|request| polyrsa::bench::run(&request))
            .map(|()| true),
        Command::Draw(args) => pictures::draw::command(&args.request()).map(|()| true),
        Command::Plot(args) => pictures::plot::command(&args.request()).map(|()| true),
        Command::Compare(args) => pictures::compare::command(&args.request()).map(|()| true),
        Command::Analyze(args) => args
            .request()
            .and_then(|request| polyrsa::analyze::command(&request, args.json))
            .map(|()| true),
        Command::Convert(args) => polyrsa::formats::convert(&args.request()).map(|done| {
            polyrsa::say!(
                "wrote {} ({} shapes{})",
                args.output.display(),
                done.rows,
                if done.timed {
                    ""
                } else {
                    ", no times of placement"
                }
            );
            true
        }),
        Command::Merge(args) => polyrsa::merge::run(&args.request()).map(|summary| {
            polyrsa::say!("{}", polyrsa::merge::report(&summary, &args.out));
            true
        }),
    };
    polyrsa::trace("done");
    // a report cut short by a full disk must not exit 0 (a closed pipe is not counted)
    let stdout_failed = polyrsa::stdout_error().inspect(|error| {
        polyrsa::tell!("error: could not write stdout: {error} (the report there is incomplete)")
    });
    match outcome {
        Ok(_) if stdout_failed.is_some() => ExitCode::from(3),
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(error) => {
            polyrsa::tell!("error: {error}");
            ExitCode::from(error.exit_code() as u8)
        }
    }
}
