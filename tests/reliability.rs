//! Interruption, resume, limits, atomic writes and memory estimates (issue 5): an interrupted
//! or limit-stopped run, resumed, gives the uninterrupted packing row for row. The tests that
//! pack run on every backend (`test_device!`: the CPU emulation, and the GPU where there is
//! one), those that run the binary with its `--backend`; the signal tests stay on the CPU
//! emulation, where a run is slow enough for a signal to land mid-run.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::{config, pack_on, polyrsa, run_in, run_on, scratch, test_device};
use polyrsa::backend::cpu::CpuBackend;
use polyrsa::engine::{self, Config, Outcome, StopReason};
use polyrsa::memory::{self, MemoryNeeds};
use polyrsa::state::{self, Series};
use polyrsa::Backend;
use polyrsa::Shape;

fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// `polyrsa run --backend ON --quiet --resume DIR EXTRA...`
fn resume(on: &str, dir: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "run",
        "--backend",
        on,
        "--quiet",
        "--resume",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    polyrsa(&args)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every iteration's data and the summary's counts must be the reference's, to the bit (timers
/// and total_time excepted: they are wall-clock).
fn assert_same_results(reference: &Path, resumed: &Path) {
    let (a, b) = (
        json(&reference.join("results.json")),
        json(&resumed.join("results.json")),
    );
    let (runs_a, runs_b) = (a["runs"].as_array().unwrap(), b["runs"].as_array().unwrap());
    assert_eq!(runs_a.len(), runs_b.len());
    for (ra, rb) in runs_a.iter().zip(runs_b) {
        let (ia, ib) = (
            ra["iterations"].as_array().unwrap(),
            rb["iterations"].as_array().unwrap(),
        );
        assert_eq!(ia.len(), ib.len(), "iteration count");
        for (k, (x, y)) in ia.iter().zip(ib).enumerate() {
            assert_eq!(x["data"], y["data"], "iteration {k}");
        }
        for key in [
            "fig_num",
            "density",
            "voxel_fraction",
            "saturated",
            "iterations",
            "time",
            "stop",
            "interrupted",
            "splits_refused",
            "remaining_voxels",
        ] {
            assert_eq!(ra["summary"][key], rb["summary"][key], "summary.{key}");
        }
        assert_eq!(ra["configuration"]["seed"], rb["configuration"]["seed"]);
    }
}

fn assert_same_packing(reference: &Path, resumed: &Path, file: &str) {
    let a = std::fs::read_to_string(reference.join(file)).unwrap();
    let b = std::fs::read_to_string(resumed.join(file)).unwrap();
    assert!(a.lines().count() > 100, "{file}: a real packing");
    assert_eq!(a.lines().count(), b.lines().count(), "{file}: rows");
    for (k, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        assert_eq!(x, y, "{file}: row {k}");
    }
}

/// The uninterrupted run on the backend `on`, in a scratch folder of its own.
fn reference(on: &str, name: &str, extra: &[&str]) -> common::Scratch {
    let dir = scratch(&format!("{name}-{on}"));
    let output = run_on(on, &dir, extra);
    assert!(output.status.success(), "{}", stderr(&output));
    dir
}

fn state_files(dir: &Path) -> Vec<PathBuf> {
    state::state_files(dir).unwrap()
}

test_device!(resuming_an_interruption_at_any_iteration_gives_the_uninterrupted_packing);
fn resuming_an_interruption_at_any_iteration_gives_the_uninterrupted_packing(
    backend: &mut dyn Backend,
) {
    let on = backend.name();
    let world = ["--world", "30", "--seed", "3"];
    let full = reference(on, "points-ref", &world);
    let iterations = json(&full.join("results.json"))["runs"][0]["summary"]["iterations"]
        .as_u64()
        .unwrap();
    assert!(iterations >= 8, "{iterations} iterations: too few to test");
    for point in [0, 1, 4, iterations / 2 + 1, iterations - 1] {
        let dir = scratch(&format!("points-{point}-{on}"));
        let n = point.to_string();
        let mut args = world.to_vec();
        args.extend(["--interrupt-after-iterations", &n]);
        let output = run_on(on, &dir, &args);
        assert_eq!(output.status.code(), Some(130), "{}", stderr(&output));
        let summary = &json(&dir.join("results.json"))["runs"][0]["summary"];
        assert_eq!(summary["saturated"], false);
        assert_eq!(summary["interrupted"], true);
        assert_eq!(summary["stop"], "interrupted");
        assert_eq!(summary["iterations"], point);
        assert!(dir.join("packing.csv").exists());
        assert_eq!(state_files(&dir), vec![dir.join("state.bin")]);
        // the partial packing is the reference's first rows
        let partial = std::fs::read_to_string(dir.join("packing.csv")).unwrap();
        let whole = std::fs::read_to_string(full.join("packing.csv")).unwrap();
        assert!(whole.starts_with(&partial), "point {point}: a prefix");

        let output = resume(on, &dir, &[]);
        assert!(
            output.status.success(),
            "point {point}: {}",
            stderr(&output)
        );
        assert_same_packing(&full, &dir, "packing.csv");
        assert_same_results(&full, &dir);
        assert!(
            state_files(&dir).is_empty(),
            "the state goes once saturated"
        );
    }
}

test_device!(a_run_interrupted_twice_resumes_twice_to_the_same_packing);
fn a_run_interrupted_twice_resumes_twice_to_the_same_packing(backend: &mut dyn Backend) {
    let on = backend.name();
    let world = ["--world", "25", "--shape", "dimer_x09"];
    let full = reference(on, "twice-ref", &world);
    let dir = scratch(&format!("twice-{on}"));
    let mut args = world.to_vec();
    args.extend(["--interrupt-after-iterations", "2"]);
    assert_eq!(run_on(on, &dir, &args).status.code(), Some(130));
    let output = resume(on, &dir, &["--interrupt-after-iterations", "3"]);
    assert_eq!(output.status.code(), Some(130), "{}", stderr(&output));
    assert_eq!(
        json(&dir.join("results.json"))["runs"][0]["summary"]["iterations"],
        5
    );
    assert!(resume(on, &dir, &[]).status.success());
    assert_same_packing(&full, &dir, "packing.csv");
    assert_same_results(&full, &dir);
}

/// Starts a real run, waits for `after` iterations to be reported on stderr, sends `signal`.
fn signal_a_run(dir: &Path, args: &[&str], after: u64, signal: &str) -> std::process::Output {
    let out = ["--out", dir.to_str().unwrap()];
    signal_polyrsa(&[&out[..], args].concat(), after, signal)
}

/// `polyrsa run --backend cpu --log-iterations ARGS`, sent `signal` once iteration `after - 1`
/// (0-based) is reported on stderr.
fn signal_polyrsa(args: &[&str], after: u64, signal: &str) -> std::process::Output {
    signal_polyrsa_timed(args, after, signal).0
}

/// [`signal_polyrsa`], and the seconds from the signal to the run's exit.
fn signal_polyrsa_timed(args: &[&str], after: u64, signal: &str) -> (std::process::Output, f64) {
    let mut child = Command::new(common::polyrsa_binary())
        .args(["run", "--backend", "cpu", "--log-iterations"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("polyrsa starts");
    let (seen, lines) = common::stderr_until(&mut child, &format!("iteration {} done", after - 1));
    let status = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let signalled = std::time::Instant::now();
    let rest: Vec<String> = lines.map_while(|l| l.ok()).collect();
    let mut output = child.wait_with_output().unwrap();
    let seconds = signalled.elapsed().as_secs_f64();
    output.stderr = [seen, rest].concat().join("\n").into_bytes();
    (output, seconds)
}

#[test]
fn a_limit_or_an_interrupt_inside_a_long_iteration_is_honoured_within_about_a_second() {
    // fibrinogen at 40^2 on the CPU: from the fifth iteration on, each takes tens of seconds on
    // 2 cores (several on 16), so both stops land inside one; before, each waited for its end
    let args = ["--shape", "fibrinogen", "--world", "40", "--seed", "3"];
    let dir = scratch("limit-inside");
    let started = std::time::Instant::now();
    let output = run_on("cpu", &dir, &[&args[..], &["--max-seconds", "3"]].concat());
    let took = started.elapsed().as_secs_f64();
    assert!(output.status.success(), "{}", stderr(&output));
    let summary = &json(&dir.join("results.json"))["runs"][0]["summary"];
    assert_eq!(summary["stop"], "time_limit");
    assert!(took < 3.0 + 2.5, "--max-seconds 3 took {took:.1} s");
    assert!(dir.join("state.bin").exists());

    let dir = scratch("interrupt-inside");
    let out = ["--out", dir.to_str().unwrap()];
    let (output, after_signal) = signal_polyrsa_timed(&[&out[..], &args[..]].concat(), 5, "-INT");
    let log = stderr(&output);
    assert_eq!(output.status.code(), Some(130), "{log}");
    assert!(
        after_signal < 2.0,
        "exit {after_signal:.1} s after SIGINT: {log}"
    );
    let summary = &json(&dir.join("results.json"))["runs"][0]["summary"];
    assert_eq!(summary["interrupted"], true);
    // the iteration the signal came in was dropped: the state is the one after iteration 4
    assert_eq!(summary["iterations"], 5, "{log}");
    assert!(dir.join("state.bin").exists());
}

#[test]
fn sigint_and_sigterm_to_a_real_run_save_a_state_that_resumes_exactly() {
    // big enough to take a second or more on 2 cores, so the signal lands mid-run
    let world = ["--world", "70", "--seed", "11"];
    let full = reference("cpu", "signal-ref", &world);
    let total = json(&full.join("results.json"))["runs"][0]["summary"]["iterations"]
        .as_u64()
        .unwrap();
    for (signal, after) in [("-INT", 2), ("-TERM", 6)] {
        assert!(after + 2 < total);
        let dir = scratch(&format!("signal{signal}"));
        let output = signal_a_run(&dir, &world, after, signal);
        let log = stderr(&output);
        assert_eq!(output.status.code(), Some(130), "{signal}: {log}");
        assert!(log.contains("interrupted"), "{log}");
        assert!(log.contains("--resume"), "{log}");
        assert!(!log.contains("panicked"), "{log}");
        let summary = &json(&dir.join("results.json"))["runs"][0]["summary"];
        assert_eq!(summary["saturated"], false);
        assert_eq!(summary["interrupted"], true);
        let done = summary["iterations"].as_u64().unwrap();
        assert!(done >= after && done < total, "{signal}: stopped at {done}");
        assert!(dir.join("state.bin").exists() && dir.join("packing.csv").exists());
        // nothing half-written is left behind
        for entry in std::fs::read_dir(&dir).unwrap() {
            let name = entry.unwrap().file_name().into_string().unwrap();
            assert!(!name.contains(".tmp"), "{name}");
        }
        let output = resume("cpu", &dir, &[]);
        assert!(output.status.success(), "{}", stderr(&output));
        assert_same_packing(&full, &dir, "packing.csv");
        assert_same_results(&full, &dir);
    }
}

test_device!(collectors_resume_the_interrupted_packing_and_never_rewrite_finished_ones);
fn collectors_resume_the_interrupted_packing_and_never_rewrite_finished_ones(
    backend: &mut dyn Backend,
) {
    let on = backend.name();
    // one packing at a time (a GPU's auto runs these three side by side, as lanes: an
    // interruption then leaves each of them unfinished, tests/shards.rs)
    let series = [
        "--world",
        "15",
        "--collectors",
        "3",
        "--seed",
        "7",
        "--packings-at-once",
        "1",
    ];
    let full = reference(on, "series-ref", &series);
    let results = json(&full.join("results.json"));
    let first = results["runs"][0]["summary"]["iterations"]
        .as_u64()
        .unwrap();
    // interrupted in the second packing (seed 8)
    let dir = scratch(&format!("series-{on}"));
    let point = (first + 2).to_string();
    let mut args = series.to_vec();
    args.extend(["--interrupt-after-iterations", &point]);
    let output = run_on(on, &dir, &args);
    assert_eq!(output.status.code(), Some(130), "{}", stderr(&output));
    let partial = json(&dir.join("results.json"));
    let runs = partial["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["summary"]["saturated"], true);
    assert_eq!(runs[1]["summary"]["interrupted"], true);
    assert_eq!(runs[1]["summary"]["iterations"], 2);
    assert_eq!(state_files(&dir), vec![dir.join("state_8.bin")]);
    assert!(!dir.join("packing_9.csv").exists());
    let finished = dir.join("packing_7.csv");
    let before = std::fs::metadata(&finished).unwrap().modified().unwrap();
    let bytes = std::fs::read(&finished).unwrap();

    let output = resume(on, &dir, &[]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(
        std::fs::metadata(&finished).unwrap().modified().unwrap(),
        before,
        "a finished packing was rewritten"
    );
    assert_eq!(std::fs::read(&finished).unwrap(), bytes);
    for seed in 7..10 {
        assert_same_packing(&full, &dir, &format!("packing_{seed}.csv"));
    }
    assert_same_results(&full, &dir);
    assert!(state_files(&dir).is_empty());
    assert!(String::from_utf8_lossy(&output.stdout).contains("3 packings"));
    // resuming a finished run is nothing to do, and says so
    let again = resume(on, &dir, &[]);
    assert!(again.status.success());
    assert!(
        stderr(&again).contains("nothing to resume"),
        "{}",
        stderr(&again)
    );
}

test_device!(limits_end_unsaturated_with_the_state_saved_and_resume_to_the_full_packing);
fn limits_end_unsaturated_with_the_state_saved_and_resume_to_the_full_packing(
    backend: &mut dyn Backend,
) {
    let on = backend.name();
    let world = ["--world", "20", "--shape", "disk"];
    let full = reference(on, "limits-ref", &world);
    for (limit, value, stop) in [
        ("--max-iterations", "3", "iteration_limit"),
        ("--max-seconds", "0.000001", "time_limit"),
    ] {
        let dir = scratch(&format!("limit{limit}-{on}"));
        let mut args = world.to_vec();
        args.extend([limit, value]);
        let output = run_on(on, &dir, &args);
        assert!(output.status.success(), "{limit}: {}", stderr(&output));
        assert!(stderr(&output).contains("--resume"), "{}", stderr(&output));
        let summary = &json(&dir.join("results.json"))["runs"][0]["summary"];
        assert_eq!(summary["saturated"], false, "{limit}");
        assert_eq!(summary["interrupted"], false, "{limit}");
        assert_eq!(summary["stop"], stop, "{limit}");
        assert!(
            dir.join("state.bin").exists(),
            "{limit}: the state is saved"
        );
        if limit == "--max-iterations" {
            assert_eq!(summary["iterations"], 3);
            // a limit at or below what is done stops at once, still resumable
            let output = resume(on, &dir, &["--max-iterations", "3"]);
            assert!(output.status.success());
            assert!(dir.join("state.bin").exists());
        }
        let output = resume(on, &dir, &[]);
        assert!(output.status.success(), "{}", stderr(&output));
        assert_same_packing(&full, &dir, "packing.csv");
        assert_same_results(&full, &dir);
    }
}

test_device!(the_series_api_interrupts_resumes_and_refuses_like_the_cli);
/// The series API the CLI uses, called directly: an interrupted series leaves the state of
/// the packing in progress (none of the finished one), and its resume writes what an
/// uninterrupted series writes; a used folder is refused unless forced.
fn the_series_api_interrupts_resumes_and_refuses_like_the_cli(backend: &mut dyn Backend) {
    use polyrsa::series::{End, Limits, Options, Plan};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let on = backend.name();
    let run = |plan: Plan, options: &Options| {
        let mut workers = vec![common::another_like(backend)];
        plan.run(&mut workers, options, &Arc::new(AtomicBool::new(false)))
            .unwrap()
    };
    let base = config("dimer_x05", 12, 4);
    let whole = scratch(&format!("series-api-whole-{on}"));
    let plan = Plan::fresh(base.clone(), 2, &whole, false).unwrap();
    let End::Finished(summary) = run(plan, &Options::default()) else {
        panic!("an uninterrupted series ends finished")
    };
    assert!(summary.complete(), "{summary:?}");
    assert!(polyrsa::series::verdict(&summary, &whole).contains("2 packings, all saturated"));
    assert!(state_files(&whole).is_empty());
    let error = Plan::fresh(base.clone(), 2, &whole, false).err().unwrap();
    assert!(error.to_string().contains("--force"), "{error}");

    // interrupted in the second packing (seed 5; the first takes 9 iterations)
    let parted = scratch(&format!("series-api-parted-{on}"));
    let plan = Plan::fresh(base, 2, &parted, false).unwrap();
    assert_eq!(
        plan.series(),
        Series {
            first_seed: 4,
            collectors: 2
        }
    );
    let interrupted = Options {
        interrupt_after_iterations: Some(12),
        ..Options::default()
    };
    assert!(matches!(run(plan, &interrupted), End::Interrupted));
    assert_eq!(state_files(&parted), vec![parted.join("state_5.bin")]);
    let plan = Plan::resume(&parted, Limits::default()).unwrap().unwrap();
    assert_eq!(plan.started_on(), common::kind_of(backend));
    assert!(matches!(run(plan, &Options::default()), End::Finished(s) if s.complete()));
    assert_same_results(&whole, &parted);
    for file in ["packing_4.csv", "packing_5.csv"] {
        assert_same_packing(&whole, &parted, file);
    }
    assert!(state_files(&parted).is_empty());
    assert!(Plan::resume(&parted, Limits::default()).unwrap().is_none());
}

/// A backend whose device is lost before any packing begins: `pipeline` fails as a lost GPU's
/// does (a runtime error), everything else is the CPU's.
struct LostDevice(CpuBackend);

impl polyrsa::Backend for LostDevice {
    fn name(&self) -> &'static str {
        "cuda"
    }
    fn device(&self) -> String {
        "a lost device".into()
    }
    fn free_memory(&self) -> Option<u64> {
        self.0.free_memory()
    }
    fn auto_precision(&self) -> polyrsa::kernel::PrecisionKind {
        self.0.auto_precision()
    }
    fn pipeline(
        &mut self,
        _request: polyrsa::pipeline::PipelineRequest,
    ) -> polyrsa::Result<Box<dyn polyrsa::pipeline::Pipeline + '_>> {
        Err(polyrsa::Error::device(
            "CUDA context",
            "CUDA_ERROR_DEVICE_UNAVAILABLE",
        ))
    }
}

#[test]
fn a_device_that_fails_before_the_packing_leaves_a_starting_state_that_resumes() {
    use polyrsa::series::{End, Limits, Options, Plan};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let stop = Arc::new(AtomicBool::new(false));
    let base = config("dimer_x05", 16, 3);
    let whole = scratch("lost-device-whole");
    let plan = Plan::fresh(base.clone(), 1, &whole, false).unwrap();
    let mut cpu: Vec<Box<dyn polyrsa::Backend>> = vec![Box::new(CpuBackend::new())];
    assert!(matches!(
        plan.run(&mut cpu, &Options::default(), &stop),
        Ok(End::Finished(_))
    ));

    let lost = scratch("lost-device");
    let plan = Plan::fresh(base, 1, &lost, false).unwrap();
    let mut workers: Vec<Box<dyn polyrsa::Backend>> = vec![Box::new(LostDevice(CpuBackend::new()))];
    let error = plan
        .run(&mut workers, &Options::default(), &stop)
        .err()
        .unwrap();
    let message = error.to_string();
    assert!(
        message.contains("CUDA_ERROR_DEVICE_UNAVAILABLE"),
        "{message}"
    );
    assert!(message.contains("--resume"), "{message}");
    assert_eq!(state_files(&lost), vec![lost.join("state.bin")]);
    assert!(!lost.join("packing.csv").exists());

    let plan = Plan::resume(&lost, Limits::default()).unwrap().unwrap();
    assert!(
        matches!(plan.run(&mut cpu, &Options::default(), &stop), Ok(End::Finished(s)) if s.complete())
    );
    assert_same_packing(&whole, &lost, "packing.csv");
    assert!(state_files(&lost).is_empty());
}

test_device!(engine_resume_from_every_iteration_matches_an_uninterrupted_run);
/// The library's resume: stop at every iteration in turn, resume, get the same outcome bits.
fn engine_resume_from_every_iteration_matches_an_uninterrupted_run(backend: &mut dyn Backend) {
    for (shape, cells, seed) in [("dimer_x05", 14, 1), ("disk", 12, 2), ("config3", 6, 3)] {
        let mut c = config(shape, cells, seed);
        c.added = 512;
        let full = pack_on(&c, backend);
        assert!(full.saturated());
        for stop_at in 1..full.iterations.len() as u64 {
            let partial = engine::run(
                &Config {
                    max_iterations: Some(stop_at),
                    ..c.clone()
                },
                backend,
                None,
                &mut |_| {},
            )
            .unwrap();
            assert_eq!(partial.stop, StopReason::IterationLimit);
            let resumed = engine::resume(&c, partial, backend, None, &mut |_| {}).unwrap();
            assert_same_outcome(&full, &resumed, &format!("{shape} at {stop_at}"));
        }
    }
}

test_device!(a_stop_inside_an_iteration_restores_the_state_before_it);
/// A stop that comes inside an iteration (here at the k-th check a launch makes, for k over the
/// whole packing: in every stage, in stage C after figures were placed, after stage D's split)
/// abandons it, and the pipeline is back at the state before it: the state it saves is, bit for
/// bit, the one saved at that iteration boundary (figures, times, voxels, level) and resumes to
/// the uninterrupted packing, and the same pipeline, going on, makes that packing too (its
/// grid and level restored in place). Both pipelines, both precisions.
fn a_stop_inside_an_iteration_restores_the_state_before_it(backend: &mut dyn Backend) {
    stop_inside_an_iteration(backend);
    // the same on a lane of a shared device (--packings-at-once > 1), alone on it: its launches
    // go to the device as they come, with the lane's stop
    let mut lanes =
        polyrsa::backend::workers_with(common::another_like(backend), 2, None, true).unwrap();
    assert!(lanes[0].lanes().is_some(), "a lane");
    stop_inside_an_iteration(lanes[0].as_mut());
}

fn stop_inside_an_iteration(backend: &mut dyn Backend) {
    use polyrsa::kernel::device::Stop;
    use polyrsa::kernel::PrecisionKind;
    use polyrsa::pipeline::PipelineKind;
    use std::sync::atomic::AtomicU64;
    use std::sync::Arc;
    let voxel_bits = |o: &Outcome| {
        let voxels = o.remaining_voxels.iter();
        let bits = voxels.map(|v| (v.x.to_bits(), v.y.to_bits(), v.angle.to_bits()));
        (bits.collect::<Vec<_>>(), format!("{:?}", o.single))
    };
    for pipeline in [PipelineKind::Device, PipelineKind::Thesis] {
        for precision in [PrecisionKind::F64, PrecisionKind::F32] {
            let c = Config {
                added: 512,
                pipeline,
                precision,
                ..config("dimer_x05", 14, 7)
            };
            let full = pack_on(&c, backend);
            assert!(full.saturated());
            let mut abandoned = 0;
            for checks in (0..).map(|k| 1 + 3 * k) {
                let what = format!("{pipeline:?} {precision:?}, stop at check {checks}");
                let mut packing = engine::Packing::new(&c, backend).unwrap();
                packing.watch(Stop {
                    after_checks: Some(Arc::new(AtomicU64::new(checks))),
                    ..Stop::default()
                });
                let mut done = 0;
                while packing.stop_reason(None).is_none() && packing.step(&mut |_| {}).unwrap() {
                    done += 1;
                }
                if packing.stop_reason(None) == Some(StopReason::Saturated) {
                    break; // past the packing's last launch
                }
                abandoned += 1;
                let mut saved = packing.outcome_so_far(StopReason::Interrupted).unwrap();
                packing.watch(Stop::default());
                while packing.stop_reason(None).is_none() {
                    assert!(packing.step(&mut |_| {}).unwrap(), "{what}");
                }
                let went_on = packing.outcome_so_far(StopReason::Saturated).unwrap();
                drop(packing); // it holds the backend
                assert_same_outcome(&full, &went_on, &format!("{what}: going on"));

                let boundary = state_after(&c, done, backend);
                // the same state; only the reason it stopped differs
                saved.stop = boundary.stop;
                assert_same_outcome(&saved, &boundary, &what);
                assert_eq!(voxel_bits(&saved), voxel_bits(&boundary), "{what}: voxels");
                let level = |o: &Outcome| format!("{:?}", o.params);
                assert_eq!(level(&saved), level(&boundary), "{what}: level");
                saved.stop = StopReason::Interrupted;
                let resumed = engine::resume(&c, saved, backend, None, &mut |_| {}).unwrap();
                assert_same_outcome(&full, &resumed, &format!("{what}: resumed"));
            }
            // the stops fell all over the packing (each iteration has several launches)
            assert!(
                abandoned > full.iterations.len(),
                "{pipeline:?} {precision:?}"
            );
        }
    }
}

test_device!(a_stop_inside_a_batched_launch_stops_only_its_own_packing);
/// Two packings as lanes of one device, their launches batched: a stop that comes to one of
/// them inside an iteration (at the k-th check, over many k) abandons that packing's iteration
/// only, restoring the state before it, while the other packing, in the same batched launches,
/// goes on to the packing it makes alone. Both pipelines.
fn a_stop_inside_a_batched_launch_stops_only_its_own_packing(backend: &mut dyn Backend) {
    use polyrsa::kernel::device::Stop;
    use polyrsa::pipeline::PipelineKind;
    use std::sync::atomic::AtomicU64;
    use std::sync::Arc;
    for pipeline in [PipelineKind::Device, PipelineKind::Thesis] {
        let goes_on = Config {
            added: 512,
            pipeline,
            ..config("dimer_x05", 14, 7)
        };
        let stopped = Config {
            seed: 8,
            ..goes_on.clone()
        };
        let full = pack_on(&goes_on, backend);
        let mut lanes =
            polyrsa::backend::workers_with(common::another_like(backend), 2, None, true).unwrap();
        let (first, second) = match &mut lanes[..] {
            [a, b] => (a.as_mut(), b.as_mut()),
            _ => unreachable!("two workers"),
        };
        // stop points spread over all the checks the stopped packing makes alone: a GPU checks
        // once a launch, the CPU emulation also once a range of items, so many more
        let made = {
            let left = Arc::new(AtomicU64::new(u64::MAX));
            let mut packing = engine::Packing::new(&stopped, &mut *second).unwrap();
            packing.watch(Stop {
                after_checks: Some(left.clone()),
                ..Stop::default()
            });
            while packing.stop_reason(None).is_none() {
                assert!(packing.step(&mut |_| {}).unwrap(), "{pipeline:?}");
            }
            u64::MAX - left.load(std::sync::atomic::Ordering::Relaxed)
        };
        assert!(made >= 40, "{pipeline:?}: {made} checks");
        let mut stops = 0;
        for checks in (0..40).map(|k| 1 + k * made / 40) {
            let what = format!("{pipeline:?}, the other stopped at check {checks}");
            let (went_on, (saved, done)) = std::thread::scope(|scope| {
                let other = scope.spawn(|| {
                    let mut packing = engine::Packing::new(&stopped, &mut *second).unwrap();
                    packing.watch(Stop {
                        after_checks: Some(Arc::new(AtomicU64::new(checks))),
                        ..Stop::default()
                    });
                    let mut done = 0;
                    while packing.stop_reason(None).is_none() && packing.step(&mut |_| {}).unwrap()
                    {
                        done += 1;
                    }
                    let saved = match packing.stop_reason(None) {
                        Some(StopReason::Saturated) => None,
                        _ => Some(packing.outcome_so_far(StopReason::Interrupted).unwrap()),
                    };
                    (saved, done)
                });
                let went_on = pack_on(&goes_on, &mut *first);
                (went_on, other.join().unwrap())
            });
            assert_same_outcome(&full, &went_on, &what);
            let Some(mut saved) = saved else { continue };
            stops += 1;
            let boundary = state_after(&stopped, done, backend);
            saved.stop = boundary.stop;
            assert_same_outcome(&saved, &boundary, &format!("{what}: its state"));
        }
        assert!(stops > 10, "{pipeline:?}: {stops} stops");
        let counts = first.lanes().unwrap();
        let (batches, launches) = (counts.batches, counts.batched);
        assert!(
            batches > 0,
            "{pipeline:?}: {launches} launches in {batches} batches"
        );
        eprintln!("{pipeline:?}: {stops} stops inside an iteration; {launches} launches went in {batches} batched ones");
    }
}

/// The state of `config`'s packing after `done` iterations (at the boundary a stop inside the
/// next one must restore).
fn state_after(config: &Config, done: u64, backend: &mut dyn Backend) -> Outcome {
    match done {
        0 => engine::Packing::new(config, backend)
            .unwrap()
            .outcome_so_far(StopReason::IterationLimit)
            .unwrap(),
        _ => pack_on(
            &Config {
                max_iterations: Some(done),
                ..config.clone()
            },
            backend,
        ),
    }
}

fn assert_same_outcome(a: &Outcome, b: &Outcome, what: &str) {
    assert_eq!(a.stop, b.stop, "{what}");
    assert_eq!(a.figures.len(), b.figures.len(), "{what}");
    for (x, y) in a.figures.iter().zip(&b.figures) {
        assert_eq!(
            (x.x.to_bits(), x.y.to_bits(), x.angle.to_bits()),
            (y.x.to_bits(), y.y.to_bits(), y.angle.to_bits()),
            "{what}"
        );
    }
    let bits = |v: &[f64]| v.iter().map(|t| t.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.times), bits(&b.times), "{what}: times");
    assert_eq!(a.iterations.len(), b.iterations.len(), "{what}");
    for (x, y) in a.iterations.iter().zip(&b.iterations) {
        assert_eq!(x.data.fig_num, y.data.fig_num, "{what}");
        assert_eq!(x.data.voxel_num, y.data.voxel_num, "{what}");
        assert_eq!(x.data.time.to_bits(), y.data.time.to_bits(), "{what}");
    }
    assert_eq!(a.splits_refused, b.splits_refused, "{what}");
    assert_eq!(a.params.voxel_side.to_bits(), b.params.voxel_side.to_bits());
}

test_device!(the_starting_state_stores_no_voxels_and_resumes_to_the_same_packing);
/// The starting state (written before the first iteration, so that a crash leaves something to
/// resume) stores no voxels: reading makes the configuration's initial ones again, in either
/// precision, and the resumed packing is the uninterrupted one, bit for bit.
fn the_starting_state_stores_no_voxels_and_resumes_to_the_same_packing(backend: &mut dyn Backend) {
    use polyrsa::kernel::PrecisionKind;
    let dir = scratch(&format!("start-state-{}", backend.name()));
    std::fs::create_dir_all(&dir).unwrap();
    let series = Series {
        first_seed: 4,
        collectors: 1,
    };
    for precision in [PrecisionKind::F64, PrecisionKind::F32] {
        let c = Config {
            precision,
            ..config("dimer_x05", 24, 4)
        };
        let mut packing = engine::Packing::new(&c, backend).unwrap();
        let path = dir.join("state.bin");
        state::write_start(&path, &c, &series, &packing.starting_outcome()).unwrap();
        assert!(
            std::fs::metadata(&path).unwrap().len() < 4096,
            "{precision:?}: voxels were stored"
        );
        let stored = packing.outcome_so_far(StopReason::Interrupted).unwrap();
        drop(packing); // it holds the backend, which the resume below takes
        let saved = state::read_state(&path).unwrap();
        assert_eq!(saved.outcome.remaining_voxels.len(), 24 * 24);
        let bits = |o: &Outcome| {
            o.remaining_voxels
                .iter()
                .map(|v| (v.x.to_bits(), v.y.to_bits(), v.angle.to_bits()))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&saved.outcome), bits(&stored), "{precision:?}");
        assert_eq!(
            saved
                .outcome
                .single
                .as_ref()
                .map(|s| format!("{:?}", s.voxels)),
            stored.single.as_ref().map(|s| format!("{:?}", s.voxels)),
            "{precision:?}: the f32 arrays"
        );
        let resumed = engine::resume(&c, saved.outcome, backend, None, &mut |_| {}).unwrap();
        assert!(resumed.saturated());
        assert_same_outcome(&pack_on(&c, backend), &resumed, "resumed from the start");
    }
}

/// A format-3 state file made format 2: the header says 2 and the last 8 bytes hold FNV-1a 64
/// of all before them (computed here, not by polyrsa).
fn format_2_of(format_3: &[u8]) -> Vec<u8> {
    let text = String::from_utf8_lossy(format_3);
    let at = text
        .find("\"format\":3")
        .expect("the header names its format")
        + 9;
    let mut bytes = format_3.to_vec();
    bytes[at] = b'2';
    let body = bytes.len() - 8;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in &bytes[..body] {
        hash = (hash ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    bytes[body..].copy_from_slice(&hash.to_le_bytes());
    bytes
}

test_device!(the_state_file_reads_back_bit_for_bit_and_rejects_damage);
fn the_state_file_reads_back_bit_for_bit_and_rejects_damage(backend: &mut dyn Backend) {
    let dir = scratch(&format!("state-file-{}", backend.name()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut c = config("fibrinogen", 8, 5);
    c.max_iterations = Some(4);
    c.cell_size = Some(1.25);
    let outcome = pack_on(&c, backend);
    assert!(!outcome.remaining_voxels.is_empty() && !outcome.figures.is_empty());
    let series = Series {
        first_seed: 3,
        collectors: 4,
    };
    let path = state::state_path(&dir, &series, 5);
    assert_eq!(path, dir.join("state_5.bin"));
    state::write_state(&path, &c, &series, &outcome).unwrap();
    let saved = state::read_state(&path).unwrap();
    assert_eq!(saved.series, series);
    assert_eq!(saved.config.shape, c.shape);
    for (a, b) in saved.config.shape.disks().iter().zip(c.shape.disks()) {
        assert_eq!(
            (a.x.to_bits(), a.y.to_bits(), a.r.to_bits()),
            (b.x.to_bits(), b.y.to_bits(), b.r.to_bits())
        );
    }
    assert_eq!(saved.config.cell_size, Some(1.25));
    assert_eq!(saved.config.max_iterations, Some(4));
    assert_eq!(saved.config.seed, 5);
    assert_same_outcome(&outcome, &saved.outcome, "read back");
    let vbits = |o: &Outcome| {
        o.remaining_voxels
            .iter()
            .map(|v| (v.x.to_bits(), v.y.to_bits(), v.angle.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(vbits(&outcome), vbits(&saved.outcome));
    assert_eq!(
        saved.outcome.params.voxel_angle.to_bits(),
        outcome.params.voxel_angle.to_bits()
    );
    assert_eq!(saved.outcome.total_seconds, outcome.total_seconds);
    for (x, y) in saved.outcome.iterations.iter().zip(&outcome.iterations) {
        assert_eq!(x.data.density.to_bits(), y.data.density.to_bits());
        assert_eq!(x.timers.iteration.to_bits(), y.timers.iteration.to_bits());
    }

    let bytes = std::fs::read(&path).unwrap();
    // a format-2 file (FNV-1a checksum, as polyrsa wrote before format 3) still reads back
    let old = dir.join("state_7.bin");
    std::fs::write(&old, format_2_of(&bytes)).unwrap();
    assert_same_outcome(
        &outcome,
        &state::read_state(&old).unwrap().outcome,
        "format 2",
    );
    let damaged = dir.join("state_6.bin");
    for (what, content) in [
        ("checksum", {
            let mut b = bytes.clone();
            let k = b.len() - 100;
            b[k] ^= 1;
            b
        }),
        ("truncated", bytes[..bytes.len() - 7].to_vec()),
        ("truncated", bytes[..30].to_vec()),
        ("not a polyrsa state file", b"hello".to_vec()),
        ("not a polyrsa state file", Vec::new()),
    ] {
        std::fs::write(&damaged, &content).unwrap();
        let error = state::read_state(&damaged).err().expect("damage is found");
        assert_eq!(error.exit_code(), 2);
        let message = error.to_string();
        assert!(message.contains("state_6.bin"), "{message}");
        assert!(
            message.contains(what) || message.contains("damaged"),
            "{what}: {message}"
        );
    }
}

#[test]
fn a_shape_rebuilt_from_its_centred_disks_is_the_same_to_the_bit() {
    let mut shapes: Vec<Shape> = Shape::builtin_names()
        .iter()
        .map(|n| Shape::builtin(n).unwrap())
        .collect();
    shapes.push(Shape::from_rsa3d("3 xy 0.1 0.2 0.3 -0.7 0.05 0.2 0.3 -0.9 0.45").unwrap());
    shapes.push(Shape::from_rsa3d("2 rt 1e3 0.5 7 2e3 2.5 1").unwrap());
    let bits = |s: &Shape| {
        s.disks()
            .iter()
            .map(|d| (d.x.to_bits(), d.y.to_bits(), d.r.to_bits()))
            .collect::<Vec<_>>()
    };
    let mut recentring_moved_one = false;
    for shape in shapes {
        let again = Shape::from_centred_disks(shape.disks().to_vec()).unwrap();
        assert_eq!(again, shape);
        assert_eq!(bits(&again), bits(&shape));
        assert_eq!(
            again.enclosing_radius().to_bits(),
            shape.enclosing_radius().to_bits()
        );
        assert_eq!(again.area().to_bits(), shape.area().to_bits());
        // why the state file does not use Shape::new: centring again moves disks by rounding
        recentring_moved_one |= bits(&Shape::new(shape.disks().to_vec()).unwrap()) != bits(&shape);
    }
    assert!(recentring_moved_one);
}

#[test]
fn atomic_writes_leave_the_old_file_or_the_new_never_a_part() {
    let dir = scratch("atomic");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("results.json");
    polyrsa::results::write_atomic(&path, b"old").unwrap();
    let failed = polyrsa::results::write_atomic_with(&path, &mut |out| {
        out.write_all(b"new, half written")?;
        Err(std::io::Error::other("disk full"))
    });
    let error = failed.expect_err("the failure is reported");
    assert_eq!(error.exit_code(), 3);
    assert!(error.to_string().contains("results.json") && error.to_string().contains("disk full"));
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names, vec!["results.json"], "no temporary left behind");
    polyrsa::results::write_atomic(&path, b"new").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"new");
}

#[test]
fn memory_is_estimated_up_front_and_a_run_that_cannot_fit_says_so() {
    let c = Config::default();
    let needs = MemoryNeeds::of(&c);
    let cap = c.voxel_cap;
    // at most `cap` voxels: two arrays of them, a keep mask and a scanned count each
    assert_eq!(needs.voxels, cap * 2 * 24);
    assert_eq!(needs.voxel_marks, cap * 5);
    assert_eq!(needs.candidates, 4096 * 24);
    let area = c.shape.area();
    assert_eq!(needs.max_figures, (75.0 * 75.0 / area).floor() as u64 + 1);
    assert!(needs.host() > needs.voxels + needs.grid && needs.device() > needs.voxels);
    assert!(memory::check_fits(&c, &needs, needs.host()).is_ok());
    let error = memory::check_fits(&c, &needs, needs.host() - 1).unwrap_err();
    assert_eq!(error.exit_code(), 2);
    let message = error.to_string();
    assert!(
        message.contains("--voxel-cap")
            && message.contains("memory")
            && message.contains("available"),
        "{message}"
    );
    assert_eq!(
        memory::parse_meminfo("MemTotal: 100 kB\nMemAvailable:   2048 kB\n"),
        Some(2048 * 1024)
    );
    assert_eq!(memory::parse_meminfo("MemTotal: 100 kB\n"), None);
    assert!(memory::available_host_memory().is_some_and(|b| b > 0));
    // sized from this host's free memory, so that it cannot fit wherever the test runs: a
    // voxel cap that alone needs more than is free, then a world whose grid and figures do
    // (some 130 bytes a cell for dimers), each refused before anything runs
    let available = memory::available_host_memory().unwrap();
    let cap = (available / 53 + available / 200).min(polyrsa::config::MAX_VOXEL_CAP);
    let side = ((available as f64 / 60.0).sqrt().ceil() as u64).min(46_340);
    for (flag, args) in [
        (
            "--voxel-cap",
            vec![
                "--voxel-cap".to_string(),
                cap.to_string(),
                "--world".into(),
                "100".into(),
            ],
        ),
        ("--world", vec!["--world".to_string(), side.to_string()]),
    ] {
        let world_needs = || {
            let c = Config {
                cells_x: side as u32,
                cells_y: side as u32,
                ..Config::default()
            }
            .with_choices(None, None, None, available);
            MemoryNeeds::of(&c).host()
        };
        match flag {
            "--voxel-cap" if cap * 53 <= available => continue, // more than the largest cap needs
            "--world" if world_needs() <= available + available / 4 => continue, // nor the largest world
            _ => {}
        }
        let dir = scratch("memory");
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let output = run_in(&dir, &args);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{args:?}: {}",
            stderr(&output)
        );
        assert!(
            stderr(&output).contains(flag),
            "{args:?}: {}",
            stderr(&output)
        );
        assert!(stderr(&output).contains("memory"), "{}", stderr(&output));
        assert!(!dir.join("results.json").exists());
    }
}

#[test]
fn bad_resumes_exit_2_and_name_the_folder_or_file() {
    let empty = scratch("resume-empty");
    std::fs::create_dir_all(&empty).unwrap();
    let damaged = scratch("resume-damaged");
    std::fs::create_dir_all(&damaged).unwrap();
    std::fs::write(damaged.join("state.bin"), b"polyrsa state v1\nxx").unwrap();
    let missing = "/nonexistent/polyrsa-resume";
    for (args, needle) in [
        (vec!["run", "--resume", missing], missing.to_string()),
        (
            vec!["run", "--resume", empty.to_str().unwrap()],
            "no state file".to_string(),
        ),
        (
            vec!["run", "--resume", damaged.to_str().unwrap()],
            "state.bin".to_string(),
        ),
        (
            vec!["run", "--resume", empty.to_str().unwrap(), "--world", "10"],
            "--world".to_string(),
        ),
        (
            vec!["run", "--resume", empty.to_str().unwrap(), "--seed", "1"],
            "--seed".to_string(),
        ),
    ] {
        let output = polyrsa(&args);
        let message = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {message}");
        assert!(message.contains(&needle), "{args:?}: {message}");
        assert!(!message.contains("panicked"), "{args:?}: {message}");
    }
}

/// SIGKILL gives no chance to save: with checkpoints after every iteration, each kill loses at
/// most the iteration in progress, each resume goes on from the last checkpoint, and the end is
/// the uninterrupted packing, bit for bit.
#[test]
fn sigkill_loses_only_the_work_since_the_last_checkpoint() {
    let world = ["--world", "70", "--seed", "11"];
    let full = reference("cpu", "kill-ref", &world);
    let total = json(&full.join("results.json"))["runs"][0]["summary"]["iterations"]
        .as_u64()
        .unwrap();
    assert!(
        total >= 8,
        "the case needs iterations to kill between: {total}"
    );
    let dir = scratch("kill");
    let every = ["--checkpoint-seconds", "0"];
    let killed = signal_a_run(&dir, &[&world[..], &every[..]].concat(), 2, "-KILL");
    assert_eq!(killed.status.code(), None, "killed by the signal");
    let mut resumed_at = Vec::new();
    for after in [total / 2, total * 3 / 4] {
        let resume = ["--resume", dir.to_str().unwrap()];
        let killed = signal_polyrsa(&[&resume[..], &every[..]].concat(), after, "-KILL");
        assert_eq!(killed.status.code(), None, "killed by the signal");
        let text = stderr(&killed);
        let at: u64 = text
            .split("resuming at iteration ")
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no resume line: {text}"));
        resumed_at.push((after, at));
    }
    // after "iteration k done" at most that iteration's checkpoint can be missing
    assert!(resumed_at[0].1 >= 1, "{resumed_at:?}");
    assert!(resumed_at[1].1 >= resumed_at[0].0 - 1, "{resumed_at:?}");
    let output = resume("cpu", &dir, &[]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_same_packing(&full, &dir, "packing.csv");
    assert_same_results(&full, &dir);
}

/// A failure in the middle of a packing (here: the state file cannot be written, as when a disk
/// fills or a device faults) exits 3 with a message naming the last checkpoint and how to go
/// on; the checkpoint resumes to the uninterrupted packing.
#[test]
fn a_failure_mid_packing_exits_3_and_names_the_last_checkpoint() {
    let world = ["--world", "70", "--seed", "11"];
    let full = reference("cpu", "fault-ref", &world);
    let dir = scratch("fault");
    let mut child = Command::new(common::polyrsa_binary())
        .args([
            "run",
            "--backend",
            "cpu",
            "--log-iterations",
            "--checkpoint-seconds",
            "0",
        ])
        .args(world)
        .arg("--out")
        .arg(&dir)
        .stderr(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("polyrsa starts");
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    for line in lines.by_ref() {
        if line.unwrap().contains("iteration 1 done") {
            break;
        }
    }
    // the next checkpoint's temporary file cannot be created: a folder stands in its way
    let blocker = dir.join(format!("state.bin.tmp{}", child.id()));
    // (a checkpoint being written right now holds that name for a moment: wait it out)
    while let Err(e) = std::fs::create_dir(&blocker) {
        assert_eq!(e.kind(), std::io::ErrorKind::AlreadyExists, "{e}");
        std::thread::sleep(std::time::Duration::from_micros(200));
    }
    let rest: Vec<String> = lines.map_while(|l| l.ok()).collect();
    let status = child.wait().unwrap();
    let text = rest.join("\n");
    assert_eq!(status.code(), Some(3), "{text}");
    assert!(
        text.contains("last checkpoint is in") && text.contains("--resume"),
        "{text}"
    );
    std::fs::remove_dir(&blocker).unwrap();
    let output = resume("cpu", &dir, &[]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_same_packing(&full, &dir, "packing.csv");
}
