//! `run --until-se E` (accuracy mode): packings in seed order until the standard error of theta
//! over them is at most E (at least 10 packings; --collectors the upper bound). The stopping
//! count is computed here independently from the densities of an ordinary `--collectors N` run
//! of the same seeds (the packings are the same), and must not depend on --packings-at-once,
//! nor on an interruption and its resume.

mod common;
use common::{names, polyrsa, run_in, scratch};

use std::path::Path;

/// Small worlds (about 100 dimers a packing, a few ms each) and an explicit cap: the auto cap
/// follows the free memory, which moves between runs.
const WORLD: [&str; 6] = ["--world", "10", "--seed", "5", "--voxel-cap", "40000"];
/// The reference series' length, and the upper bound of the accuracy runs.
const COLLECTORS: u64 = 40;

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = WORLD.to_vec();
    args.extend_from_slice(extra);
    args
}

/// The standard error of the mean, the textbook way (sample standard deviation / sqrt(n)).
fn standard_error(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    variance.sqrt() / n.sqrt()
}

/// An ordinary series of COLLECTORS packings, a target between the standard errors of its
/// prefixes, and where the rule must stop: the first k >= 10 whose prefix meets it.
struct Reference {
    dir: common::Scratch,
    densities: Vec<f64>,
    iterations: Vec<u64>,
    target: f64,
    stop: u64,
}

fn reference(name: &str) -> Reference {
    let dir = scratch(name);
    let collectors = COLLECTORS.to_string();
    let output = run_in(&dir, &args(&["--collectors", &collectors]));
    assert!(output.status.success(), "{}", stderr(&output));
    let results = json(&dir.join("results.json"));
    let runs = results["runs"].as_array().unwrap();
    assert_eq!(runs.len() as u64, COLLECTORS);
    assert!(runs.iter().all(|r| r["summary"]["saturated"] == true));
    let densities: Vec<f64> = runs
        .iter()
        .map(|r| r["summary"]["density"].as_f64().unwrap())
        .collect();
    let iterations = runs
        .iter()
        .map(|r| r["summary"]["iterations"].as_u64().unwrap())
        .collect();
    let errors: Vec<f64> = (10..=densities.len())
        .map(|k| standard_error(&densities[..k]))
        .collect();
    let (low, high) = errors
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &e| (l.min(e), h.max(e)));
    let target = (low + high) / 2.0;
    let stop = 10 + errors.iter().position(|&e| e <= target).unwrap() as u64;
    assert!(
        stop > 10 && stop < COLLECTORS,
        "the reference's errors {errors:?} make a weak test (stop at {stop})"
    );
    Reference {
        dir,
        densities,
        iterations,
        target,
        stop,
    }
}

/// The files an accuracy run stopping after `count` packings from seed 5 leaves.
fn expected_names(count: u64) -> Vec<String> {
    let mut names: Vec<String> = (5..5 + count).map(|s| format!("packing_{s}.csv")).collect();
    names.extend(["results.json".to_string(), "series.json".to_string()]);
    names.sort();
    names
}

/// `dir` holds the accuracy run that `reference` predicts: the first `stop` packings of the
/// reference, byte for byte, and nothing past them; results.json's series records the target
/// as reached.
fn assert_stopped_as_predicted(reference: &Reference, dir: &Path) {
    assert_eq!(names(dir), expected_names(reference.stop));
    for seed in 5..5 + reference.stop {
        let name = format!("packing_{seed}.csv");
        assert_eq!(
            std::fs::read(dir.join(&name)).unwrap(),
            std::fs::read(reference.dir.join(&name)).unwrap(),
            "{name}"
        );
    }
    let results = json(&dir.join("results.json"));
    let series = &results["series"];
    assert_eq!(series["collectors"], reference.stop);
    assert_eq!(series["packings"], reference.stop);
    assert_eq!(series["saturated"], reference.stop);
    assert!(series.get("unfinished").is_none(), "{series}");
    assert_eq!(
        series["until_se"]["target"].as_f64(),
        Some(reference.target)
    );
    assert_eq!(series["until_se"]["upper_bound"], COLLECTORS);
    assert_eq!(series["until_se"]["reached"], true);
    let se = series["theta"]["se"].as_f64().unwrap();
    assert!(se <= reference.target, "{se} > {}", reference.target);
    let expected = standard_error(&reference.densities[..reference.stop as usize]);
    assert!(
        (se - expected).abs() <= 1e-12 * expected,
        "{se} vs {expected}"
    );
    let densities: Vec<f64> = results["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["summary"]["density"].as_f64().unwrap())
        .collect();
    assert_eq!(densities, reference.densities[..reference.stop as usize]);
    // series.json: the stopping count, and the target for a resume
    let stored = json(&dir.join("series.json"));
    assert_eq!(stored["series"]["collectors"], reference.stop);
    assert_eq!(
        stored["until_se"]["target"].as_f64(),
        Some(reference.target)
    );
}

#[test]
fn stops_at_the_first_prefix_meeting_the_rule_whatever_the_batching() {
    let reference = reference("until-ref");
    let target = reference.target.to_string();
    let collectors = COLLECTORS.to_string();
    let mut outputs = Vec::new();
    for at_once in ["1", "3"] {
        let dir = scratch(&format!("until-at-once-{at_once}"));
        let output = run_in(
            &dir,
            &args(&[
                "--until-se",
                &target,
                "--collectors",
                &collectors,
                "--packings-at-once",
                at_once,
            ]),
        );
        assert!(output.status.success(), "{}", stderr(&output));
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        assert!(
            stdout.contains(&format!("{} packings, all saturated", reference.stop))
                && stdout.contains(&format!("--until-se {target}: reached")),
            "{stdout}"
        );
        assert_stopped_as_predicted(&reference, &dir);
        // a resume of the finished series has nothing to do
        let again = polyrsa(&[
            "run",
            "--backend",
            "cpu",
            "--quiet",
            "--resume",
            dir.to_str().unwrap(),
        ]);
        assert!(again.status.success(), "{}", stderr(&again));
        assert!(
            stderr(&again).contains("nothing to resume"),
            "{}",
            stderr(&again)
        );
        assert_eq!(names(&dir), expected_names(reference.stop));
        outputs.push((dir, stdout));
    }
    assert_eq!(outputs[0].1, outputs[1].1, "the verdict line");
}

#[test]
fn interrupted_then_resumed_gives_the_files_of_an_uninterrupted_run() {
    let reference = reference("until-int-ref");
    let target = reference.target.to_string();
    let collectors = COLLECTORS.to_string();
    let whole = scratch("until-int-whole");
    let output = run_in(
        &whole,
        &args(&["--until-se", &target, "--collectors", &collectors]),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert_stopped_as_predicted(&reference, &whole);
    // the iterations of the packings kept: an interruption before their sum stops the series
    // before its end
    let total: u64 = reference.iterations[..reference.stop as usize].iter().sum();
    let mut interrupted = 0;
    // (where packings past the stopping seed were kept when interrupted: their files must go
    // in the resume; how often that happens depends on the threads' timing)
    let mut past = 0;
    let mut points = vec![1, total / 4, total / 2, 3 * total / 4];
    points.extend((total.saturating_sub(40)..total).step_by(4));
    for point in points {
        let dir = scratch(&format!("until-int-{point}"));
        let n = point.to_string();
        let output = run_in(
            &dir,
            &args(&[
                "--until-se",
                &target,
                "--collectors",
                &collectors,
                "--packings-at-once",
                "3",
                "--interrupt-after-iterations",
                &n,
            ]),
        );
        match output.status.code() {
            Some(130) => interrupted += 1,
            // (the packing interrupted may have been in its last iteration)
            Some(0) => {}
            other => panic!("point {point}: exit {other:?}: {}", stderr(&output)),
        }
        past += names(&dir)
            .iter()
            .filter(|name| {
                let seed = name
                    .trim_start_matches("packing_")
                    .trim_start_matches("state_")
                    .split('.')
                    .next()
                    .and_then(|s| s.parse::<u64>().ok());
                seed.is_some_and(|seed| seed >= 5 + reference.stop)
            })
            .count();
        let output = polyrsa(&[
            "run",
            "--backend",
            "cpu",
            "--quiet",
            "--packings-at-once",
            "2",
            "--resume",
            dir.to_str().unwrap(),
        ]);
        assert!(
            output.status.success(),
            "point {point}: {}",
            stderr(&output)
        );
        assert_stopped_as_predicted(&reference, &dir);
        assert_eq!(
            json(&dir.join("results.json"))["series"],
            json(&whole.join("results.json"))["series"],
            "point {point}"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("series.json")).unwrap(),
            std::fs::read_to_string(whole.join("series.json")).unwrap(),
            "point {point}"
        );
    }
    assert!(interrupted >= 3, "only {interrupted} runs were interrupted");
    eprintln!("{past} files past the stopping seed before a resume removed them");
}

#[test]
fn the_upper_bound_ends_the_series_with_the_target_not_reached() {
    let dir = scratch("until-bound");
    let output = run_in(&dir, &args(&["--until-se", "1e-9", "--collectors", "12"]));
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("12 packings, all saturated")
            && stdout.contains("--until-se 0.000000001: NOT reached")
            && stdout.contains("upper bound of 12 packings"),
        "{stdout}"
    );
    assert_eq!(names(&dir), expected_names(12));
    let series = &json(&dir.join("results.json"))["series"];
    assert_eq!(series["collectors"], 12);
    assert_eq!(series["saturated"], 12);
    assert_eq!(series["until_se"]["target"].as_f64(), Some(1e-9));
    assert_eq!(series["until_se"]["upper_bound"], 12);
    assert_eq!(series["until_se"]["reached"], false);
}

/// A series stopped unfinished (here by --max-iterations, before any packing saturates) speaks
/// of the packings made so far, not of the upper bound as if that many had been made.
#[test]
fn an_unfinished_series_speaks_of_the_packings_made() {
    let dir = scratch("until-unfinished");
    let output = run_in(
        &dir,
        &args(&["--until-se", "0.01", "--max-iterations", "2"]),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("the packing made so far is not saturated: NOT FINAL")
            && !stdout.contains("100000"),
        "{stdout}"
    );
}

#[test]
fn a_series_without_until_se_records_none() {
    let dir = scratch("until-none");
    let output = run_in(&dir, &args(&["--collectors", "2"]));
    assert!(output.status.success(), "{}", stderr(&output));
    let results = json(&dir.join("results.json"));
    assert!(results["series"].get("until_se").is_none());
    assert!(json(&dir.join("series.json")).get("until_se").is_none());
}

#[test]
fn bad_targets_and_shards_are_refused_naming_the_flags() {
    let dir = scratch("until-refused");
    for (extra, words) in [
        (vec!["--until-se", "0"], vec!["--until-se 0", "above 0"]),
        (vec!["--until-se", "-1"], vec!["--until-se -1", "above 0"]),
        (vec!["--until-se=-1e-4"], vec!["--until-se", "above 0"]),
        (vec!["--until-se", "nan"], vec!["--until-se", "finite"]),
        (vec!["--until-se", "inf"], vec!["--until-se", "finite"]),
        (
            vec!["--until-se", "1e-4", "--collectors", "20", "--shard", "1/2"],
            vec!["--until-se", "--shard"],
        ),
        (
            vec!["--until-se", "1e-4", "--collectors", "9"],
            vec!["--collectors 9", "--until-se", "at least 10"],
        ),
    ] {
        let output = run_in(&dir, &args(&extra));
        assert_eq!(
            output.status.code(),
            Some(2),
            "{extra:?}: {}",
            stderr(&output)
        );
        let text = stderr(&output);
        for word in words {
            assert!(text.contains(word), "{extra:?}: {text}");
        }
        assert!(!dir.exists(), "{extra:?}: a refused run leaves no folder");
    }
    // a resume keeps the series' target: the flag is not taken beside --resume
    let output = polyrsa(&["run", "--resume", "somewhere", "--until-se", "1e-4"]);
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
}

#[test]
fn a_packing_stopped_by_a_limit_ends_the_new_packings_and_a_resume_goes_on() {
    let dir = scratch("until-limit");
    let output = run_in(
        &dir,
        &args(&[
            "--until-se",
            "1e-9",
            "--collectors",
            "12",
            "--packings-at-once",
            "1",
            "--max-iterations",
            "2",
        ]),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("NOT FINAL") && stdout.contains("not reached yet"),
        "{stdout}"
    );
    let series = &json(&dir.join("results.json"))["series"];
    assert_eq!(series["packings"], 1, "{series}");
    assert_eq!(series["until_se"]["reached"], false);
    assert_eq!(
        names(&dir),
        [
            "packing_5.csv",
            "results.json",
            "series.json",
            "state_5.bin"
        ]
    );
    let output = polyrsa(&[
        "run",
        "--backend",
        "cpu",
        "--quiet",
        "--resume",
        dir.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(names(&dir), expected_names(12));
    let series = &json(&dir.join("results.json"))["series"];
    assert_eq!(series["saturated"], 12);
    assert_eq!(series["until_se"]["reached"], false);
}

#[test]
fn the_help_explains_the_flag() {
    let output = polyrsa(&["run", "--help"]);
    let help = String::from_utf8_lossy(&output.stdout);
    for word in [
        "--until-se <E>",
        "upper bound",
        "seed order",
        "Not with --shard",
    ] {
        assert!(help.contains(word), "run --help lacks {word}: {help}");
    }
}
