//! The library's typed requests (issue 22, item 5): every command can be carried out without
//! clap, as a binding would, with the command line's defaults; and the errors of a failure keep
//! their cause.

mod common;

use std::error::Error as _;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::Parser;
use common::scratch;
use polyrsa::analyze::AnalyzeRequest;
use polyrsa::cli::{Cli, Command};
use polyrsa::merge::MergeRequest;
use polyrsa::series::{self, End, FreshSeries, Options, SeriesRequest, Start};
use polyrsa::{BackendKind, Error, Shape};

fn quiet_series(out: &Path, collectors: u64, shard: Option<(u64, u64)>) -> SeriesRequest {
    SeriesRequest {
        start: Start::Fresh(FreshSeries {
            shape: Shape::builtin("disk").unwrap(),
            world: (6, 6),
            seed: 11,
            collectors,
            shard,
            out: out.to_path_buf(),
            ..FreshSeries::default()
        }),
        backend: Some(BackendKind::Cpu),
        options: Options {
            quiet: true,
            ..SeriesRequest::default().options
        },
        ..SeriesRequest::default()
    }
}

fn finished(request: &SeriesRequest) -> polyrsa::results::SeriesSummary {
    let stop = Arc::new(AtomicBool::new(false));
    match series::run(request, &stop) {
        Ok(Some(End::Finished(summary))) => summary,
        other => panic!("expected a finished series, got {other:?}"),
    }
}

/// A series in two shards, merged and analysed, through the requests alone: the merged folder
/// holds the packings one run of the whole series writes, and the analysis pools all four.
#[test]
fn a_sharded_series_merges_and_analyses_through_the_library_requests() {
    let whole = scratch("request-whole");
    let summary = finished(&quiet_series(&whole, 4, None));
    assert_eq!((summary.packings, summary.saturated), (4, 4));

    let (first, second) = (scratch("request-shard-1"), scratch("request-shard-2"));
    assert_eq!(finished(&quiet_series(&first, 4, Some((1, 2)))).packings, 2);
    assert_eq!(
        finished(&quiet_series(&second, 4, Some((2, 2)))).packings,
        2
    );
    let merged = scratch("request-merged");
    let summary = polyrsa::merge::run(&MergeRequest {
        dirs: vec![second.clone(), first.clone()],
        out: merged.clone(),
        partial: false,
    })
    .expect("the shards merge");
    assert!(summary.complete());
    assert_eq!(summary.packings, 4);
    for seed in 11..15 {
        let name = format!("packing_{seed}.csv");
        assert_eq!(
            std::fs::read(merged.join(&name)).unwrap(),
            std::fs::read(whole.join(&name)).unwrap(),
            "{name}"
        );
    }

    let request = AnalyzeRequest {
        dirs: vec![merged.clone()],
        formats: Vec::new(),
        ..AnalyzeRequest::default()
    };
    let analysis = polyrsa::analyze::run(&request).expect("analyze");
    assert_eq!((analysis.file.packings, analysis.file.saturated), (4, 4));
    assert!(merged.join("analysis").join("analysis.json").is_file());
    let theta = analysis
        .file
        .theta
        .expect("theta of four saturated packings");
    let expected = summary.theta.expect("the merged series' theta");
    assert!(
        (theta.mean - expected.mean).abs() < 1e-12,
        "{theta:?} {expected:?}"
    );
}

/// A resume request with nothing left to do says so (None) instead of failing.
#[test]
fn a_resume_request_of_a_finished_series_has_nothing_to_do() {
    let dir = scratch("request-resume-finished");
    finished(&quiet_series(&dir, 1, None));
    let resume = SeriesRequest {
        start: Start::Resume(dir.to_path_buf()),
        ..quiet_series(Path::new("unused"), 1, None)
    };
    let stop = Arc::new(AtomicBool::new(false));
    assert!(matches!(series::run(&resume, &stop), Ok(None)));
}

/// The requests' defaults are the command line's: the command with no flags converts to the
/// request's Default (or, with only its required arguments, to Default with those filled in).
#[test]
fn the_requests_defaults_are_the_command_lines() {
    let parse = |args: &[&str]| Cli::parse_from([&["polyrsa"], args].concat()).command;
    let Command::Run(run) = parse(&["run"]) else {
        panic!("run")
    };
    assert_eq!(
        format!("{:?}", run.request().unwrap()),
        format!("{:?}", SeriesRequest::default())
    );
    let Command::Analyze(analyze) = parse(&["analyze", "d"]) else {
        panic!("analyze")
    };
    assert_eq!(
        format!("{:?}", analyze.request().unwrap()),
        format!(
            "{:?}",
            AnalyzeRequest {
                dirs: vec!["d".into()],
                ..AnalyzeRequest::default()
            }
        )
    );
    let Command::Bench(bench) = parse(&["bench", "sweep"]) else {
        panic!("bench")
    };
    assert_eq!(
        format!("{:?}", bench.request().unwrap()),
        format!("{:?}", polyrsa::bench::BenchRequest::default())
    );
    let Command::Draw(draw) = parse(&["draw", "d"]) else {
        panic!("draw")
    };
    assert_eq!(
        format!("{:?}", draw.request()),
        format!(
            "{:?}",
            polyrsa::pictures::draw::DrawRequest {
                dir: "d".into(),
                ..Default::default()
            }
        )
    );
    let Command::Plot(plot) = parse(&["plot", "d"]) else {
        panic!("plot")
    };
    assert_eq!(
        format!("{:?}", plot.request()),
        format!(
            "{:?}",
            polyrsa::pictures::plot::PlotRequest {
                input: "d".into(),
                ..Default::default()
            }
        )
    );
    let Command::Compare(compare) = parse(&["compare", "d"]) else {
        panic!("compare")
    };
    assert_eq!(
        format!("{:?}", compare.request()),
        format!(
            "{:?}",
            polyrsa::pictures::compare::CompareRequest {
                inputs: vec!["d".into()],
                ..Default::default()
            }
        )
    );
}

/// What clap bounds on the command line, the library refuses too (a binding has no clap), as
/// bad input naming the flag, never a panic.
#[test]
fn a_request_out_of_the_command_lines_bounds_is_bad_input() {
    let dir = scratch("request-bounds");
    let error = polyrsa::analyze::run(&AnalyzeRequest {
        dirs: vec![dir.clone()],
        bins_per_diameter: 0,
        ..AnalyzeRequest::default()
    })
    .err()
    .expect("bins_per_diameter 0 refused");
    assert_eq!(error.exit_code(), 2);
    assert!(error.to_string().contains("--bins-per-diameter"), "{error}");
    let error = polyrsa::pictures::draw::draw(&polyrsa::pictures::draw::DrawRequest {
        dir: dir.clone(),
        window: Some([1.0, 0.0, 0.0, 1.0]),
        ..Default::default()
    })
    .unwrap_err();
    assert_eq!(error.exit_code(), 2);
    assert!(error.to_string().contains("--window"), "{error}");
    let mut request = quiet_series(&dir, 1, None);
    request.options.checkpoint_seconds = Some(f64::NAN);
    let stop = Arc::new(AtomicBool::new(false));
    let error = series::run(&request, &stop).unwrap_err();
    assert!(
        error.to_string().contains("--checkpoint-seconds"),
        "{error}"
    );
}

/// A write that fails keeps the io::Error as its source (a caller can tell a full disk from a
/// lost GPU without reading the message), and the message still names the file and the cause.
#[test]
fn an_io_errors_source_is_the_io_error() {
    let dir = scratch("request-io-error");
    let path = dir.join("no-such-folder").join("results.json");
    let error = polyrsa::results::write_atomic(&path, b"{}").unwrap_err();
    assert!(matches!(error, Error::Io { .. }), "{error:?}");
    assert_eq!(error.exit_code(), 3);
    let source = error
        .source()
        .and_then(|s| s.downcast_ref::<std::io::Error>())
        .expect("the io::Error as the source");
    assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
    let message = error.to_string();
    assert!(
        message.starts_with(&format!("could not write {}: ", path.display())),
        "{message}"
    );
    assert!(message.ends_with(&source.to_string()), "{message}");
}

/// A device error keeps the driver's error as its source, and a packing's error keeps the
/// device error, so the chain leads from "seed S" to the driver.
#[test]
fn a_device_error_keeps_its_cause_through_the_packing_that_failed() {
    let driver = std::io::Error::other("CUDA_ERROR_ILLEGAL_ADDRESS");
    let device = Error::device("CUDA launch", driver);
    assert_eq!(device.exit_code(), 3);
    assert_eq!(
        device.to_string(),
        "CUDA launch: CUDA_ERROR_ILLEGAL_ADDRESS"
    );
    let packing = Error::Packing {
        seed: 7,
        source: Box::new(device),
        advice: "continue with polyrsa run --resume out".into(),
    };
    assert_eq!(packing.exit_code(), 3);
    assert_eq!(
        packing.to_string(),
        "seed 7: CUDA launch: CUDA_ERROR_ILLEGAL_ADDRESS\ncontinue with polyrsa run --resume out"
    );
    let inner = packing
        .source()
        .and_then(|s| s.downcast_ref::<Error>())
        .expect("the device error");
    assert!(matches!(inner, Error::Device { .. }));
    let root = inner.source().expect("the driver's error");
    assert_eq!(root.to_string(), "CUDA_ERROR_ILLEGAL_ADDRESS");
}
