//! The command line end to end: files written, their schema, determinism, `check`.

mod common;
use common::{polyrsa, run_in, run_into, scratch};

use std::path::Path;

/// The results.json of a run folder, parsed.
fn results_of(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap()
}

fn stderr_of(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn results_json_has_the_thesis_schema_with_the_right_types() {
    let dir = scratch("schema");
    run_into(&dir, &["--world", "12", "--added", "512"]);
    let text = std::fs::read_to_string(dir.join("results.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let run = &json["runs"][0];
    let c = &run["configuration"];
    for key in ["fig_radiuses", "fig_positions", "cell_num_world_size"] {
        assert!(c[key].is_array(), "configuration.{key}");
    }
    assert!(c["fig_positions"][0]
        .as_array()
        .is_some_and(|p| p.len() == 2 && p[0].is_f64()));
    assert_eq!(c["cell_num_world_size"], serde_json::json!([12, 12]));
    for key in [
        "cell_size",
        "voxel_removal_treshold",
        "voxel_num_treshold",
        "fig_area",
        "fig_radius",
        "angle_range",
    ] {
        assert!(c[key].is_number(), "configuration.{key}");
    }
    assert_eq!(c["added_fig_num"], 512);
    for key in ["version", "backend", "device", "pipeline"] {
        assert!(c[key].is_string(), "configuration.{key}");
    }
    assert_eq!(c["seed"], 0);
    let iterations = run["iterations"].as_array().unwrap();
    assert!(!iterations.is_empty());
    for it in iterations {
        for key in [
            "generation",
            "reject_vs_existing",
            "reject_vs_new",
            "split_voxels",
            "reject_voxels",
            "iteration",
        ] {
            assert!(
                it["timers"][key].as_f64().is_some_and(|t| t >= 0.0),
                "timers.{key}"
            );
        }
        for key in ["voxel_num", "fig_num", "added"] {
            assert!(it["data"][key].is_u64(), "data.{key}");
        }
        for key in ["voxel_fraction", "density", "time"] {
            assert!(it["data"][key].is_number(), "data.{key}");
        }
    }
    let s = &run["summary"];
    for key in ["voxel_fraction", "density", "total_time", "time"] {
        assert!(s[key].is_number(), "summary.{key}");
    }
    assert!(s["fig_num"].is_u64() && s["iterations"].is_u64());
    assert_eq!(s["saturated"], true);
    let rows = std::fs::read_to_string(dir.join("packing.csv")).unwrap();
    assert!(rows.starts_with("x,y,angle,time\n"));
    assert_eq!(
        rows.lines().count() as u64 - 1,
        s["fig_num"].as_u64().unwrap()
    );
}

#[test]
fn the_same_seed_writes_an_identical_packing_csv() {
    let (a, b, c) = (scratch("seed-a"), scratch("seed-b"), scratch("seed-c"));
    run_into(&a, &["--world", "15", "--seed", "5"]);
    run_into(&b, &["--world", "15", "--seed", "5"]);
    run_into(&c, &["--world", "15", "--seed", "6"]);
    let read = |d: &Path| std::fs::read(d.join("packing.csv")).unwrap();
    assert_eq!(read(&a), read(&b));
    assert_ne!(read(&a), read(&c));
}

#[test]
fn collectors_write_one_packing_per_seed_and_report_the_mean() {
    let dir = scratch("collectors");
    let output = run_in(
        &dir,
        &[
            "--shape",
            "disk",
            "--world",
            "10",
            "--collectors",
            "3",
            "--seed",
            "7",
        ],
    );
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("+-") && stdout.contains("3 packings"),
        "{stdout}"
    );
    for seed in 7..10 {
        assert!(dir.join(format!("packing_{seed}.csv")).exists());
    }
    let json = results_of(&dir);
    let seeds: Vec<u64> = json["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["configuration"]["seed"].as_u64().unwrap())
        .collect();
    assert_eq!(seeds, vec![7, 8, 9]);
    let check = polyrsa(&["check", dir.to_str().unwrap(), "--probes", "20000"]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
}

#[test]
fn check_passes_a_real_packing_and_catches_a_planted_overlap() {
    let dir = scratch("check");
    run_into(&dir, &["--world", "15", "--shape", "dimer_x09"]);
    let ok = polyrsa(&["check", dir.to_str().unwrap(), "--probes", "50000"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("0 overlapping pairs"));
    // duplicate the first shape slightly displaced: an overlap, and a count that no longer matches
    let path = dir.join("packing.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let first: Vec<f64> = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let planted = format!("{text}{},{},{},0\n", first[0] + 0.01, first[1], first[2]);
    std::fs::write(&path, planted).unwrap();
    let bad = polyrsa(&["check", dir.to_str().unwrap(), "--probes", "1000"]);
    assert_eq!(bad.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&bad.stdout);
    assert!(
        !stdout.contains(" 0 overlapping pairs")
            && stdout.contains("counts DIFFER")
            && stdout.contains("FAILED"),
        "{stdout}"
    );
    // the planted row (the last) and the first are named
    let rows = text.lines().count() - 1;
    assert!(
        stdout.contains(&format!("overlapping: rows 1 and {}", rows + 1)),
        "{stdout}"
    );
}

/// The rows of a packing file are in placement order: a time that falls, or a negative one,
/// fails the check naming the row; a results.json whose precision is neither f64 nor f32 (on
/// which the probe's clearance depends) cannot be checked.
#[test]
fn check_catches_impossible_times_and_an_unknown_precision() {
    let dir = scratch("check-times");
    run_into(&dir, &["--world", "10"]);
    let path = dir.join("packing.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let check = || {
        let output = polyrsa(&["check", dir.to_str().unwrap(), "--probes", "1000"]);
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        (output.status.code(), stdout)
    };
    let (code, stdout) = check();
    assert_eq!(code, Some(0), "{stdout}");
    assert!(!stdout.contains("BAD TIME"), "{stdout}");
    // the times of rows 2 and 3 swapped: row 3's falls below row 2's
    let mut lines: Vec<Vec<String>> = text
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    let (second, third) = (lines[2][3].clone(), lines[3][3].clone());
    assert!(second.parse::<f64>().unwrap() < third.parse::<f64>().unwrap());
    lines[2][3] = third;
    lines[3][3] = second;
    // and row 5's negative
    lines[5][3] = "-1".to_string();
    let joined: Vec<String> = lines.iter().map(|l| l.join(",")).collect();
    std::fs::write(&path, joined.join("\n") + "\n").unwrap();
    let (code, stdout) = check();
    assert_eq!(code, Some(1), "{stdout}");
    assert!(stdout.contains("2 rows with a BAD TIME"), "{stdout}");
    assert!(
        stdout.contains("row 3 of") && stdout.contains("row 5 of"),
        "{stdout}"
    );
    assert!(
        !stdout.contains("row 2 of") && !stdout.contains("row 4 of"),
        "{stdout}"
    );
    std::fs::write(&path, &text).unwrap();
    let results = dir.join("results.json");
    let recorded = std::fs::read_to_string(&results).unwrap();
    assert!(recorded.contains("\"precision\": \"f64\""));
    std::fs::write(
        &results,
        recorded.replace("\"precision\": \"f64\"", "\"precision\": \"f16\""),
    )
    .unwrap();
    let (code, stdout) = check();
    assert_eq!(code, Some(1), "{stdout}");
    assert!(
        stdout.contains("cannot be checked") && stdout.contains("precision \"f16\""),
        "{stdout}"
    );
}

/// check reports every bad packing file of a series, not only the first, and goes on with the
/// others.
#[test]
fn check_reports_every_missing_packing_of_a_series() {
    let dir = scratch("check-series");
    run_into(&dir, &["--world", "10", "--collectors", "4"]);
    std::fs::remove_file(dir.join("packing_1.csv")).unwrap();
    std::fs::write(dir.join("packing_3.csv"), "x,y,angle,time\n1,2\n").unwrap();
    let bad = polyrsa(&["check", dir.to_str().unwrap(), "--probes", "1000"]);
    assert_eq!(bad.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&bad.stdout);
    assert!(
        stdout.contains("packing_1.csv") && stdout.contains("packing_3.csv"),
        "{stdout}"
    );
    assert_eq!(stdout.matches(": ok").count(), 2, "{stdout}");
}

#[test]
fn bad_input_exits_2_and_names_the_flag() {
    let dir = scratch("bad");
    let out = dir.to_str().unwrap();
    for (args, needle) in [
        (vec!["run", "--world", "2", "--out", out], "--world"),
        (vec!["run", "--world", "ten", "--out", out], "--world"),
        (vec!["run", "--threshold", "2", "--out", out], "--threshold"),
        (vec!["run", "--added", "0", "--out", out], "--added"),
        (vec!["run", "--shape", "nonsense", "--out", out], "nonsense"),
        (
            vec!["run", "--collectors", "0", "--out", out],
            "--collectors",
        ),
        (vec!["check", "/nonexistent/polyrsa"], "results.json"),
    ] {
        let output = polyrsa(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

/// A closed stdout and stderr (`polyrsa ... 2>&1 | head -1`) never panic the program: the
/// series runs to its end and every file is written whole. (Both pipes are closed before the
/// program writes a byte.)
#[test]
fn closed_output_pipes_never_panic_or_lose_the_packings() {
    use std::process::{Command, Stdio};
    let dir = common::scratch("closed-pipes");
    let run = |args: &[&str]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_polyrsa"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("polyrsa starts");
        drop(child.stdout.take());
        drop(child.stderr.take());
        child.wait().expect("polyrsa ends")
    };
    let out = dir.to_str().unwrap();
    let status = run(&[
        "run",
        "--backend",
        "cpu",
        "--world",
        "8",
        "--collectors",
        "3",
        "--log-iterations",
        "--out",
        out,
    ]);
    assert_eq!(status.code(), Some(0), "run: {status:?}");
    for seed in 0..3 {
        assert!(
            dir.join(format!("packing_{seed}.csv")).exists(),
            "seed {seed}"
        );
    }
    let status = run(&["check", out, "--probes", "1000"]);
    assert_eq!(status.code(), Some(0), "check: {status:?}");
}

/// A series cut short says so on stdout, not only on stderr, and results.json holds a series
/// summary a script can read (packings, saturated, theta over the saturated ones).
#[test]
fn unsaturated_series_say_not_final_on_stdout_and_in_results_json() {
    let dir = scratch("not-final");
    let out = dir.to_str().unwrap();
    let output = run_in(
        &dir,
        &[
            "--world",
            "20",
            "--collectors",
            "3",
            "--max-iterations",
            "3",
        ],
    );
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("NOT FINAL") && stdout.contains("--resume"),
        "{stdout}"
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("stopped at --max-iterations"), "{stderr}");
    assert!(!stderr.contains("IterationLimit"), "{stderr}");
    let results = results_of(&dir);
    let series = &results["series"];
    assert_eq!(series["collectors"], 3);
    assert_eq!(series["packings"], 3);
    assert_eq!(series["saturated"], 0);
    assert!(series["theta"].is_null());

    let output = polyrsa(&["run", "--resume", out, "--backend", "cpu", "--quiet"]);
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("3 packings, all saturated"), "{stdout}");
    let results = results_of(&dir);
    let series = &results["series"];
    assert_eq!(series["saturated"], 3);
    let densities: Vec<f64> = results["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["summary"]["density"].as_f64().unwrap())
        .collect();
    let mean = densities.iter().sum::<f64>() / 3.0;
    approx::assert_relative_eq!(
        series["theta"]["mean"].as_f64().unwrap(),
        mean,
        max_relative = 1e-12
    );
    assert!(series["theta"]["se"].as_f64().unwrap() > 0.0);
}

/// One naming rule: a 3-packing series interrupted during its first packing holds one run in
/// results.json, and check and draw still find its file (packing_0.csv, not packing.csv); draw
/// names the picture after it (packing_0.svg).
#[test]
fn readers_find_the_packing_of_an_interrupted_series() {
    let dir = scratch("interrupted-series");
    let out = dir.to_str().unwrap();
    let output = run_in(
        &dir,
        &[
            "--world",
            "20",
            "--collectors",
            "3",
            "--interrupt-after-iterations",
            "2",
        ],
    );
    assert_eq!(output.status.code(), Some(130));
    assert!(dir.join("packing_0.csv").exists() && !dir.join("packing.csv").exists());
    let check = polyrsa(&["check", out, "--probes", "100"]);
    assert_eq!(check.status.code(), Some(0), "{}", stderr_of(&check));
    let draw = polyrsa(&["draw", out, "--format", "svg"]);
    assert_eq!(draw.status.code(), Some(0), "{}", stderr_of(&draw));
    // its picture is named as its packing file is
    assert!(dir.join("pictures/packing_0.svg").exists());
    assert!(!dir.join("pictures/packing.svg").exists());
}

/// A folder holding another run's files is never silently overwritten or mixed: a re-run is
/// refused (exit 2, naming --resume and --force) and leaves the state file alone; --force
/// removes that run's files first, so no stale packing outlives its results.json.
#[test]
fn a_used_out_folder_is_refused_unless_forced() {
    let dir = scratch("used-out");
    let first = run_in(
        &dir,
        &[
            "--world",
            "12",
            "--collectors",
            "5",
            "--seed",
            "100",
            "--max-iterations",
            "2",
        ],
    );
    assert!(first.status.success());
    assert!(dir.join("state_104.bin").exists());
    let again = run_in(&dir, &["--world", "12"]);
    let stderr = stderr_of(&again);
    assert_eq!(again.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--resume") && stderr.contains("--force"),
        "{stderr}"
    );
    assert!(
        dir.join("state_104.bin").exists(),
        "a refused run must not touch the state"
    );
    let forced = run_in(
        &dir,
        &[
            "--world",
            "12",
            "--collectors",
            "2",
            "--seed",
            "100",
            "--force",
        ],
    );
    assert!(forced.status.success(), "{}", stderr_of(&forced));
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "packing_100.csv",
            "packing_101.csv",
            "results.json",
            "series.json"
        ]
    );
}

/// `--resume` keeps the backend the run started on unless --backend is given: no GPU probe
/// (and no fall-back warning) for a run that started on the CPU.
#[test]
fn resume_keeps_the_backend_the_run_started_on() {
    let dir = scratch("resume-backend");
    let out = dir.to_str().unwrap();
    let first = run_in(&dir, &["--world", "20", "--max-iterations", "2"]);
    assert!(first.status.success());
    let resumed = polyrsa(&["run", "--resume", out, "--quiet"]);
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
    let results = std::fs::read_to_string(dir.join("results.json")).unwrap();
    assert!(results.contains("\"backend\": \"cpu\""), "{results}");
}

/// $POLYRSA_TRACE times the phases of a run on stderr, in order, and without it nothing is said.
#[test]
fn polyrsa_trace_times_the_phases_of_a_run() {
    let dir = scratch("trace");
    let args = [
        "run",
        "--backend",
        "cpu",
        "--world",
        "12",
        "--quiet",
        "--out",
    ];
    let run = |trace: bool| {
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_polyrsa"));
        command.args(args).arg(&dir).arg("--force");
        if trace {
            command.env("POLYRSA_TRACE", "1");
        } else {
            command.env_remove("POLYRSA_TRACE");
        }
        stderr_of(&command.output().expect("polyrsa runs"))
    };
    assert!(!run(false).contains("trace "));
    let traced = run(true);
    let phases: Vec<(f64, &str)> = traced
        .lines()
        .filter_map(|line| line.strip_prefix("trace "))
        .map(|rest| {
            let (ms, what) = rest.split_once(" ms ").expect("trace <ms> ms <what>");
            (ms.parse().expect("milliseconds"), what)
        })
        .collect();
    // the phases, without the events between them (stage C needing more rounds, which
    // depends on the order its items ran in)
    let names: Vec<&str> = phases
        .iter()
        .map(|p| p.1)
        .filter(|what| !what.contains("stage C needs more"))
        .collect();
    let expected = [
        "main",
        "building the pipeline",
        "pipeline built",
        "packing started",
        "first iteration",
        "last iteration",
    ];
    assert_eq!(&names[..6], &expected, "{traced}");
    assert_eq!(names.last(), Some(&"done"), "{traced}");
    assert!(phases.windows(2).all(|w| w[0].0 <= w[1].0), "{traced}");
}

/// The device pipeline launches stage C's rounds ahead of its one host wait per iteration (4 in
/// a packing's first, then one more than the last iteration needed, as the device counted
/// them); each iteration they fall short of waits again (a trace event). How many rounds an
/// iteration needs depends on the order its items ran in, so this bounds a rate: 10 packings of
/// 100^2 fell short in 1-4 of 192 iterations, against 25 when the rounds started at 1 and only
/// grew, and 23 with as many as the last iteration needed (a counter that never counts leaves
/// 2 rounds, which falls short as often).
#[test]
fn stage_c_rounds_launched_ahead_rarely_fall_short() {
    let dir = scratch("rounds-ahead");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_polyrsa"))
        .args(["run", "--backend", "cpu", "--world", "100"])
        .args(["--collectors", "10", "--packings-at-once", "1"])
        .args(["--quiet", "--force", "--out"])
        .arg(&dir)
        .env("POLYRSA_TRACE", "1")
        .output()
        .expect("polyrsa runs");
    assert!(output.status.success(), "{}", stderr_of(&output));
    let traced = stderr_of(&output);
    let short = traced.matches("stage C needs more than").count();
    let results = results_of(&dir);
    let runs = results["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 10);
    let iterations: u64 = runs
        .iter()
        .map(|run| run["summary"]["iterations"].as_u64().expect("iterations"))
        .sum();
    assert!(iterations >= 150, "{iterations} iterations");
    assert!(
        short * 20 <= iterations as usize,
        "stage C fell short in {short} of {iterations} iterations:\n{traced}"
    );
}
