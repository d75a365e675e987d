//! Issue 26 ("Trust, round two"), the series part: nothing lost, nothing half-done. A series that
//! fails in the middle records what it did not make and `--resume` makes it; the output folder
//! is locked while a run uses it; `--force` and the default folder's replacement remove only
//! polyrsa's own files; one SIGINT is one interrupt; `--max-seconds` bounds the invocation; a
//! huge `--collectors` allocates nothing per packing up front.

mod common;

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use common::{config, polyrsa, polyrsa_binary, run_in};
use polyrsa::backend::cpu::CpuBackend;
use polyrsa::series::{End, Limits, Options, Plan};

/// A scratch folder removed when the test ends, passed or failed (common::scratch's guard).
fn scratch(name: &str) -> common::Scratch {
    common::scratch(&format!("trust-{name}"))
}

fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn resume(dir: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["run", "--backend", "cpu", "--quiet", "--resume"];
    args.push(dir.to_str().unwrap());
    args.extend_from_slice(extra);
    polyrsa(&args)
}

/// The packing files of two folders are the same, byte for byte.
fn assert_same_file(a: &Path, b: &Path, name: &str) {
    let read = |dir: &Path| {
        std::fs::read(dir.join(name))
            .unwrap_or_else(|e| panic!("{}: {e}", dir.join(name).display()))
    };
    assert!(read(a) == read(b), "{name} differs between {a:?} and {b:?}");
}

/// `polyrsa run --backend cpu --log-iterations ARGS`, its stderr read until iteration `after`
/// (0-based) is reported; the child and the lines read so far.
fn start_until(args: &[&str], after: u64, own_group: bool) -> (std::process::Child, Vec<String>) {
    let mut command = Command::new(polyrsa_binary());
    command
        .args(["run", "--backend", "cpu", "--log-iterations"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if own_group {
        command.process_group(0);
    }
    let mut child = command.spawn().expect("polyrsa starts");
    let (seen, lines) = common::stderr_until(&mut child, &format!("iteration {after} done"));
    // the rest of stderr goes on being read, so the child never blocks on a full pipe
    std::thread::spawn(move || lines.map_while(|l| l.ok()).count());
    (child, seen)
}

fn kill(signal: &str, target: &str) {
    let status = Command::new("kill")
        .args([signal, "--", target])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill {signal} {target}");
}

/// Item 7: `timeout -s INT` sends its signal to the run and then to the run's process group,
/// so one interrupt can arrive as two SIGINTs a moment apart (a terminal's Ctrl-C reaches a
/// process once, but a wrapper script may pass it on too). That is one interrupt: the run
/// saves its state and exits 130, every time, never "interrupted again: quitting".
#[test]
fn one_interrupt_delivered_twice_at_once_still_saves_the_state() {
    for attempt in 0..30 {
        let dir = scratch(&format!("sigint-{attempt}"));
        let args = [
            "--world",
            "40",
            "--seed",
            "3",
            "--out",
            dir.to_str().unwrap(),
        ];
        let mut command = Command::new(polyrsa_binary());
        command
            .args(["run", "--backend", "cpu", "--log-iterations"])
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0);
        let mut child = command.spawn().expect("polyrsa starts");
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let mut seen = Vec::new();
        for line in lines.by_ref() {
            let line = line.unwrap();
            let found = line.contains("iteration 1 done");
            seen.push(line);
            if found {
                break;
            }
        }
        // as GNU timeout does: the process, then its group
        let pid = child.id().to_string();
        kill("-INT", &pid);
        kill("-INT", &format!("-{pid}"));
        seen.extend(lines.map_while(|l| l.ok()));
        let status = child.wait().unwrap();
        let log = seen.join("\n");
        assert_eq!(status.code(), Some(130), "attempt {attempt}: {log}");
        assert!(
            !log.contains("interrupted again"),
            "attempt {attempt}: {log}"
        );
        assert!(dir.join("state.bin").exists(), "attempt {attempt}: {log}");
        let summary = &json(&dir.join("results.json"))["runs"][0]["summary"];
        assert_eq!(summary["interrupted"], true, "attempt {attempt}: {log}");
    }
}

/// Item 2: a second run into a folder in use exits 2 naming the first; once the first is
/// killed (SIGKILL: no chance to clean up), its lock never blocks the folder.
#[test]
fn a_folder_in_use_is_refused_and_a_killed_runs_lock_never_blocks_it() {
    let dir = scratch("lock");
    let out = dir.to_str().unwrap();
    let (mut first, _) = start_until(&["--world", "70", "--seed", "1", "--out", out], 0, false);
    let second = polyrsa(&[
        "run",
        "--backend",
        "cpu",
        "--quiet",
        "--world",
        "20",
        "--seed",
        "2",
        "--out",
        out,
    ]);
    let text = stderr(&second);
    assert_eq!(second.status.code(), Some(2), "{text}");
    assert!(text.contains(&format!("pid {}", first.id())), "{text}");
    // a resume of the folder in use is refused as well
    let resumed = resume(&dir, &[]);
    assert_eq!(resumed.status.code(), Some(2), "{}", stderr(&resumed));
    assert!(stderr(&resumed).contains(&format!("pid {}", first.id())));
    kill("-KILL", &first.id().to_string());
    first.wait().unwrap();
    let resumed = resume(&dir, &[]);
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    assert_eq!(json(&dir.join("results.json"))["series"]["saturated"], 1);
}

/// Item 2: two runs started at once into one new folder: one makes its packing, the other is
/// refused (exit 2); the folder holds the winner's packing only.
#[test]
fn two_runs_started_at_once_into_one_new_folder_never_both_succeed() {
    let dir = scratch("race");
    let out = dir.to_str().unwrap();
    let spawn = |seed: &str| {
        Command::new(polyrsa_binary())
            .args([
                "run",
                "--backend",
                "cpu",
                "--quiet",
                "--world",
                "30",
                "--seed",
                seed,
                "--out",
                out,
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn("1"), spawn("2"));
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let codes = [a.status.code(), b.status.code()];
    assert!(
        codes == [Some(0), Some(2)] || codes == [Some(2), Some(0)],
        "{codes:?}: {} / {}",
        stderr(&a),
        stderr(&b)
    );
    let winner = if a.status.success() { 1 } else { 2 };
    let results = json(&dir.join("results.json"));
    assert_eq!(results["runs"].as_array().unwrap().len(), 1);
    assert_eq!(results["runs"][0]["configuration"]["seed"], winner);
}

/// Item 15: a run refused before any work (here: it cannot fit in memory) leaves no --out
/// folder behind; a user's file that happens to be named like the write probe survives.
#[test]
fn a_refused_run_creates_no_folder_and_a_users_probe_named_file_survives() {
    let parent = scratch("refused");
    let out = parent.join("new").join("deeper");
    let refused = run_in(&out, &["--world", "900000"]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    assert!(!out.exists(), "{}", stderr(&refused));
    assert!(!parent.join("new").exists());

    let used = parent.join("used");
    std::fs::create_dir_all(&used).unwrap();
    std::fs::write(used.join(".polyrsa-write-test"), "mine").unwrap();
    let output = run_in(&used, &["--world", "12"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(
        std::fs::read_to_string(used.join(".polyrsa-write-test")).unwrap(),
        "mine"
    );
}

/// Items 3 and 5: --force removes the files polyrsa wrote (pictures, snapshots, analysis of
/// the old run), never a user's file beside them.
#[test]
fn force_removes_only_polyrsas_own_files() {
    let dir = scratch("force");
    let output = run_in(&dir, &["--world", "12", "--snapshots"]);
    assert!(output.status.success(), "{}", stderr(&output));
    for folder in ["pictures", "analysis"] {
        std::fs::create_dir_all(dir.join(folder)).unwrap();
    }
    let own = [
        "pictures/packing.png",
        "pictures/packing.svg",
        "pictures/iterations.png",
        "pictures/iteration_00000_1_before.png",
        "analysis/analysis.json",
        "analysis/g_r.csv",
        "analysis/theta_t.svg",
    ];
    let users = [
        "pictures/mine.txt",
        "pictures/holiday.png",
        "snapshots/notes.txt",
        "analysis/my_fit.csv",
    ];
    for name in own.iter().chain(&users) {
        std::fs::write(dir.join(name), "x").unwrap();
    }
    let output = run_in(&dir, &["--world", "14", "--force"]);
    assert!(output.status.success(), "{}", stderr(&output));
    for name in users {
        assert!(dir.join(name).exists(), "--force removed the user's {name}");
    }
    for name in own {
        assert!(
            !dir.join(name).exists(),
            "--force left the old run's {name}"
        );
    }
    // the old run's snapshots are gone with it
    assert!(!dir.join("snapshots/iteration_00000.json").exists());
    assert_eq!(
        json(&dir.join("results.json"))["runs"][0]["configuration"]["cell_num_world_size"][0],
        14
    );
}

/// Item 16: the README's first command (`polyrsa run`, into ./out) works every time: a
/// finished run in the default folder is replaced with a notice; an unfinished one is never
/// destroyed without --force (and the advice to resume it is given only then).
#[test]
fn the_default_folder_replaces_a_finished_run_and_keeps_an_unfinished_one() {
    let cwd = scratch("default-out");
    std::fs::create_dir_all(&*cwd).unwrap();
    let run_here = |args: &[&str]| {
        Command::new(polyrsa_binary())
            .current_dir(&*cwd)
            .args(["run", "--backend", "cpu", "--quiet"])
            .args(args)
            .output()
            .unwrap()
    };
    let first = run_here(&["--world", "12"]);
    assert!(first.status.success(), "{}", stderr(&first));
    let second = run_here(&["--world", "13"]);
    assert!(second.status.success(), "{}", stderr(&second));
    assert!(stderr(&second).contains("replac"), "{}", stderr(&second));
    let results = json(&cwd.join("out/results.json"));
    assert_eq!(
        results["runs"][0]["configuration"]["cell_num_world_size"][0],
        13
    );

    // unfinished: kept, and the advice is to resume it
    let stopped = run_here(&["--world", "30", "--max-iterations", "2"]);
    assert!(stopped.status.success(), "{}", stderr(&stopped));
    let refused = run_here(&["--world", "12"]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("--resume"),
        "{}",
        stderr(&refused)
    );
    assert!(cwd.join("out/state.bin").exists());

    // a finished run in a folder named with --out is kept, and resuming it is not the advice
    let named = cwd.join("named");
    assert!(run_in(&named, &["--world", "12"]).status.success());
    let refused = run_in(&named, &["--world", "12"]);
    assert_eq!(refused.status.code(), Some(2));
    let text = stderr(&refused);
    assert!(
        text.contains("--force") && !text.contains("--resume"),
        "{text}"
    );
}

/// Item 11 (in part): --max-seconds bounds the invocation, not each packing: once it has
/// passed (here a microsecond, gone before the first packing ends), no further packing starts; results.json lists the seeds not made, and --resume
/// makes them, to the packings an uninterrupted series makes.
#[test]
fn max_seconds_bounds_the_whole_series_and_resume_makes_the_rest() {
    let whole = scratch("seconds-whole");
    let output = run_in(&whole, &["--world", "14", "--collectors", "3"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let dir = scratch("seconds");
    let output = run_in(
        &dir,
        &[
            "--world",
            "14",
            "--collectors",
            "3",
            "--max-seconds",
            "0.000001",
        ],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let results = json(&dir.join("results.json"));
    assert_eq!(results["series"]["packings"], 1, "{results:#}");
    assert_eq!(results["series"]["unfinished"], serde_json::json!([[0, 2]]));
    assert!(!dir.join("state_1.bin").exists() && !dir.join("packing_1.csv").exists());
    let output = resume(&dir, &[]);
    assert!(output.status.success(), "{}", stderr(&output));
    for seed in 0..3 {
        assert_same_file(&whole, &dir, &format!("packing_{seed}.csv"));
    }
    let results = json(&dir.join("results.json"));
    assert_eq!(results["series"]["saturated"], 3);
    assert!(results["series"].get("unfinished").is_none(), "{results:#}");
}

/// Item 13: `--collectors 2^64-1` allocates nothing per packing up front: under a 3 GB
/// address-space limit it makes packings until --max-seconds, records how many, and resumes.
#[test]
fn a_huge_collectors_streams_its_packings() {
    let dir = scratch("huge");
    let limited = |args: &str| {
        Command::new("sh")
            .arg("-c")
            .arg(format!(
                "ulimit -v 3000000 && exec '{}' run --backend cpu --quiet {args}",
                polyrsa_binary().display()
            ))
            .output()
            .unwrap()
    };
    let out = dir.to_str().unwrap();
    let output = limited(&format!(
        "--world 10 --collectors 18446744073709551615 --max-seconds 1 --out '{out}'"
    ));
    assert!(
        output.status.success(),
        "{:?}: {}",
        output.status,
        stderr(&output)
    );
    let series = &json(&dir.join("results.json"))["series"];
    assert_eq!(series["collectors"], 18446744073709551615u64);
    let made = series["packings"].as_u64().unwrap();
    assert!(made >= 1, "{series:#}");
    let unfinished = series["unfinished"].as_array().unwrap();
    assert!(unfinished.len() <= 2, "{series:#}");
    let output = limited(&format!("--resume '{out}' --max-seconds 1"));
    assert!(
        output.status.success(),
        "{:?}: {}",
        output.status,
        stderr(&output)
    );
    let series = &json(&dir.join("results.json"))["series"];
    assert!(series["packings"].as_u64().unwrap() > made, "{series:#}");
}

/// A CPU backend whose pipelines are refused as bad input (as the memory check refuses a
/// packing when the packings beside it took the memory) once `left` pipelines were built.
struct RefusesAfter {
    cpu: CpuBackend,
    left: usize,
}

impl polyrsa::Backend for RefusesAfter {
    fn name(&self) -> &'static str {
        "cpu"
    }
    fn device(&self) -> String {
        self.cpu.device()
    }
    fn free_memory(&self) -> Option<u64> {
        self.cpu.free_memory()
    }
    fn auto_precision(&self) -> polyrsa::kernel::PrecisionKind {
        self.cpu.auto_precision()
    }
    fn pipeline(
        &mut self,
        request: polyrsa::pipeline::PipelineRequest,
    ) -> polyrsa::Result<Box<dyn polyrsa::pipeline::Pipeline + '_>> {
        if self.left == 0 {
            return Err(polyrsa::Error::Input(
                "--voxel-cap: this packing may need more memory than is available".into(),
            ));
        }
        self.left -= 1;
        self.cpu.pipeline(request)
    }
}

/// Item 1: a series that fails in the middle after making packings is a failure while running
/// (exit 3, not "nothing was run"), says how many it made, records the seeds it did not make,
/// and --resume makes them: the series ends as an uninterrupted one.
#[test]
fn a_series_that_fails_in_the_middle_records_what_is_missing_and_resume_makes_it() {
    let stop = Arc::new(AtomicBool::new(false));
    let quiet = Options {
        quiet: true,
        ..Options::default()
    };
    let base = config("dimer_x05", 12, 4);
    let whole = scratch("middle-whole");
    let plan = Plan::fresh(base.clone(), 5, &whole, false).unwrap();
    let mut cpu: Vec<Box<dyn polyrsa::Backend>> = vec![Box::new(CpuBackend::new())];
    assert!(matches!(
        plan.run(&mut cpu, &quiet, &stop),
        Ok(End::Finished(s)) if s.complete()
    ));

    let dir = scratch("middle");
    let plan = Plan::fresh(base, 5, &dir, false).unwrap();
    let mut failing: Vec<Box<dyn polyrsa::Backend>> = vec![Box::new(RefusesAfter {
        cpu: CpuBackend::new(),
        left: 2,
    })];
    let error = plan
        .run(&mut failing, &quiet, &stop)
        .expect_err("the third packing is refused");
    let message = error.to_string();
    assert_eq!(error.exit_code(), 3, "{message}");
    assert!(message.contains("2 packings"), "{message}");
    assert!(message.contains("--resume"), "{message}");
    let series = &json(&dir.join("results.json"))["series"];
    assert_eq!(series["packings"], 2);
    assert_eq!(
        series["unfinished"],
        serde_json::json!([[6, 8]]),
        "{series:#}"
    );

    let plan = Plan::resume(&dir, Limits::default())
        .unwrap()
        .expect("seeds 6 to 8 are left to make");
    assert!(matches!(
        plan.run(&mut cpu, &quiet, &stop),
        Ok(End::Finished(s)) if s.complete()
    ));
    for seed in 4..9 {
        assert_same_file(&whole, &dir, &format!("packing_{seed}.csv"));
    }
    assert!(Plan::resume(&dir, Limits::default()).unwrap().is_none());
}

/// Item 1: `--resume DIR --voxel-cap N` is accepted; the packings made or continued under the
/// changed cap say so in results.json.
#[test]
fn a_resume_may_change_the_voxel_cap_and_results_record_it() {
    let dir = scratch("cap");
    let output = run_in(
        &dir,
        &[
            "--world",
            "14",
            "--collectors",
            "2",
            "--voxel-cap",
            "400000",
            "--max-iterations",
            "1",
        ],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    // without --voxel-cap the stored cap is kept
    let output = resume(&dir, &["--max-iterations", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let results = json(&dir.join("results.json"));
    for run in results["runs"].as_array().unwrap() {
        assert_eq!(run["configuration"]["voxel_num_treshold"], 400000.0);
        assert!(run["configuration"].get("voxel_cap_changed_from").is_none());
    }
    let output = resume(&dir, &["--voxel-cap", "300000"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let results = json(&dir.join("results.json"));
    for run in results["runs"].as_array().unwrap() {
        assert_eq!(
            run["configuration"]["voxel_num_treshold"], 300000.0,
            "{run:#}"
        );
        assert_eq!(
            run["configuration"]["voxel_cap_changed_from"], 400000,
            "{run:#}"
        );
    }
    assert_eq!(results["series"]["saturated"], 2);
}

/// A state file renamed (state_2.bin moved to state_7.bin) was resumed as seed 2 under its new
/// name, left behind, and the resume ended with exit 3 removing a state_2.bin that was not
/// there (found by a bad-input hunt, 2026-12-18). It is refused before any work, naming both.
#[test]
fn a_renamed_state_file_is_refused_before_any_work() {
    let dir = scratch("renamed-state");
    let made = run_in(
        &dir,
        &["--world", "6", "--collectors", "3", "--max-iterations", "1"],
    );
    assert_eq!(made.status.code(), Some(0), "{}", stderr(&made));
    std::fs::rename(dir.join("state_2.bin"), dir.join("state_7.bin")).unwrap();
    let before = json(&dir.join("results.json"));
    let output = resume(&dir, &[]);
    let message = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{message}");
    assert!(message.contains("state_7.bin"), "{message}");
    assert!(message.contains("state_2.bin"), "{message}");
    assert!(dir.join("state_7.bin").exists(), "the user's file stays");
    assert_eq!(json(&dir.join("results.json")), before, "nothing was made");
    // renamed back, the series resumes and finishes
    std::fs::rename(dir.join("state_7.bin"), dir.join("state_2.bin")).unwrap();
    let output = resume(&dir, &[]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(!dir.join("state_2.bin").exists());
}
