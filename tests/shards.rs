//! `run --shard I/N` and `polyrsa merge`: the shards of a series, merged, are the folder one
//! run of the whole series writes, file for file; what cannot be merged is refused.

mod common;
use common::{names, polyrsa, run_into, scratch};

use std::path::Path;

/// results.json without what depends on the machine's speed (per-stage timers, total_time).
fn results_without_timings(dir: &Path) -> serde_json::Value {
    let mut value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    for run in value["runs"].as_array_mut().unwrap() {
        run["summary"].as_object_mut().unwrap().remove("total_time");
        for iteration in run["iterations"].as_array_mut().unwrap() {
            iteration.as_object_mut().unwrap().remove("timers");
        }
    }
    value
}

fn merge(dirs: &[&Path], out: &Path) -> std::process::Output {
    let mut args = vec!["merge".to_string()];
    args.extend(dirs.iter().map(|d| d.display().to_string()));
    args.extend(["--out".to_string(), out.display().to_string()]);
    polyrsa(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

#[test]
fn shards_merged_equal_one_run_file_for_file() {
    // an explicit cap: the auto cap follows the free memory, which moves between runs
    let series = [
        "--world",
        "20",
        "--collectors",
        "7",
        "--seed",
        "3",
        "--voxel-cap",
        "40000",
    ];
    let whole = scratch("shards-whole");
    run_into(&whole, &series);
    let shards: Vec<_> = (1..=3).map(|i| scratch(&format!("shard-{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        let shard = format!("{}/3", i + 1);
        run_into(dir, &[&series[..], &["--shard", &shard]].concat());
    }
    // shards are contiguous blocks of sizes 2, 2, 3 (seeds 3-4, 5-6, 7-9)
    assert_eq!(
        names(&shards[0]),
        [
            "packing_3.csv",
            "packing_4.csv",
            "results.json",
            "series.json"
        ]
    );
    assert_eq!(names(&shards[2]).len(), 5);
    let merged = scratch("shards-merged");
    let refs: Vec<&Path> = shards.iter().rev().map(|p| p.as_path()).collect();
    let output = merge(&refs, &merged);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(String::from_utf8_lossy(&output.stdout).contains("7 packings"));
    // (series.json, which lets a resume make a series' missing packings, is a run's alone:
    // a merge joins finished shards)
    let mut whole_names = names(&whole);
    whole_names.retain(|n| n != "series.json");
    assert_eq!(names(&merged), whole_names);
    for name in names(&whole).iter().filter(|n| n.ends_with(".csv")) {
        assert_eq!(
            std::fs::read(whole.join(name)).unwrap(),
            std::fs::read(merged.join(name)).unwrap(),
            "{name}"
        );
    }
    assert_eq!(
        results_without_timings(&whole),
        results_without_timings(&merged)
    );

    // refused: a seed twice, a gap, a used --out, another series, an unfinished shard
    let again = scratch("shards-again");
    let stderr = |o: std::process::Output| {
        assert_eq!(o.status.code(), Some(2));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let message = stderr(merge(&[&shards[0], &shards[0]], &again));
    assert!(message.contains("seed 3 is in both"), "{message}");
    let message = stderr(merge(&[&shards[0], &shards[2]], &again));
    assert!(message.contains("2/3 (seeds 5-6)"), "{message}");
    let message = stderr(merge(&[&shards[0]], &merged));
    assert!(message.contains("--out"), "{message}");
    let other = scratch("shards-other");
    run_into(
        &other,
        &[
            "--world",
            "21",
            "--seed",
            "5",
            "--collectors",
            "2",
            "--voxel-cap",
            "40000",
        ],
    );
    let message = stderr(merge(&[&shards[0], &other], &again));
    assert!(message.contains("different configurations"), "{message}");
    // the same configuration, a series of other seeds: named by both shards' seeds
    let longer = scratch("shards-longer");
    let longer_series = [&series[..3], &["8", "--seed", "3", "--voxel-cap", "40000"]].concat();
    run_into(&longer, &[&longer_series[..], &["--shard", "3/3"]].concat());
    let message = stderr(merge(&[&shards[0], &longer], &again));
    assert!(message.contains("different series"), "{message}");
    assert!(message.contains("(shard 1/3 of seeds 3-9)"), "{message}");
    assert!(message.contains("(shard 3/3 of seeds 3-10)"), "{message}");
    let unfinished = scratch("shards-unfinished");
    run_into(
        &unfinished,
        &[&series[..], &["--shard", "2/3", "--max-iterations", "2"]].concat(),
    );
    let message = stderr(merge(&[&shards[0], &unfinished], &again));
    assert!(message.contains("--resume"), "{message}");
    let message = stderr(polyrsa(&["run", "--shard", "4/3", "--collectors", "3"]));
    assert!(message.contains("--shard"), "{message}");
    let message = stderr(polyrsa(&["run", "--shard", "2/5", "--collectors", "3"]));
    assert!(message.contains("--collectors"), "{message}");
    for dir in shards
        .iter()
        .chain([&whole, &merged, &other, &longer, &unfinished, &again])
    {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// Shards record which of how many they are and the whole series' seeds; merge refuses a set
/// without its first or last shard (which the seeds alone cannot show) unless asked for a
/// partial merge, which then says so; it refuses a truncated packing file; and a refused or
/// failed merge leaves no --out (nor its staging folder) behind.
#[test]
fn merge_refuses_an_incomplete_set_and_damaged_files() {
    let series = [
        "--world",
        "10",
        "--collectors",
        "7",
        "--seed",
        "3",
        "--voxel-cap",
        "40000",
    ];
    let shards: Vec<_> = (1..=3)
        .map(|i| {
            let dir = scratch(&format!("incomplete-shard-{i}"));
            let which = format!("{i}/3");
            let shard = [&series[..], &["--shard", &which]].concat();
            if i == 3 {
                // stopped, then resumed: the resume keeps the shard's record
                let mut stopped = shard.clone();
                stopped.extend(["--max-iterations", "2"]);
                run_into(&dir, &stopped);
                let output = polyrsa(&["run", "--quiet", "--resume", dir.to_str().unwrap()]);
                assert!(output.status.success());
            } else {
                run_into(&dir, &shard);
            }
            dir
        })
        .collect();
    let results = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap()
    };
    assert_eq!(
        results(&shards[0])["series"]["shard"],
        serde_json::json!({"index": 1, "count": 3, "series_first_seed": 3, "series_collectors": 7})
    );
    assert_eq!(results(&shards[2])["series"]["shard"]["index"], 3);
    let parent = scratch("incomplete-merges");
    std::fs::create_dir_all(&parent).unwrap();
    let merged = parent.join("merged");
    let refused = |dirs: &[&Path], extra: &[&str]| {
        let mut args = vec!["merge".to_string()];
        args.extend(dirs.iter().map(|d| d.display().to_string()));
        args.extend(["--out".to_string(), merged.display().to_string()]);
        args.extend(extra.iter().map(|a| a.to_string()));
        let output = polyrsa(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(
            output.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&output.stdout)
        );
        // nothing half-written: neither --out nor a staging folder beside it
        assert_eq!(names(&parent), Vec::<String>::new());
        String::from_utf8_lossy(&output.stderr).into_owned()
    };
    let message = refused(&[&shards[0], &shards[1]], &[]);
    assert!(message.contains("3/3 (seeds 7-9)"), "{message}");
    assert!(message.contains("--partial"), "{message}");
    let message = refused(&[&shards[1], &shards[2]], &[]);
    assert!(message.contains("1/3 (seeds 3-4)"), "{message}");

    // asked for, a partial merge says so on stdout and in results.json
    let mut args: Vec<String> = ["merge", "--partial", "--out"]
        .iter()
        .map(|a| a.to_string())
        .collect();
    args.push(merged.display().to_string());
    args.extend(
        [&shards[0], &shards[1]]
            .iter()
            .map(|d| d.display().to_string()),
    );
    let output = polyrsa(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(String::from_utf8_lossy(&output.stdout).contains("PARTIAL"));
    let summary = results(&merged)["series"].clone();
    assert_eq!(summary["partial"]["missing_shards"], serde_json::json!([3]));
    assert_eq!(summary["collectors"], 7);
    assert_eq!(summary["packings"], 4);
    std::fs::remove_dir_all(&merged).unwrap();

    // a packing file cut mid-row, then one short of a whole row
    let damaged = shards[2].join("packing_9.csv");
    let whole = std::fs::read(&damaged).unwrap();
    std::fs::write(&damaged, &whole[..whole.len() - 5]).unwrap();
    let all: Vec<&Path> = shards.iter().map(|d| d.as_path()).collect();
    let message = refused(&all, &[]);
    assert!(message.contains("packing_9.csv"), "{message}");
    let text = String::from_utf8(whole.clone()).unwrap();
    let last_row = text.trim_end().rfind('\n').unwrap() + 1;
    std::fs::write(&damaged, &text[..last_row]).unwrap();
    let message = refused(&all, &[]);
    assert!(message.contains("packing_9.csv"), "{message}");
    assert!(message.contains("rows"), "{message}");
    // a packing file gone, in every format: the message names it and the seed
    std::fs::remove_file(&damaged).unwrap();
    let message = refused(&all, &[]);
    assert!(
        message.contains("packing_9.csv: no packing file")
            && message.contains("for seed 9: not merged"),
        "{message}"
    );
    std::fs::write(&damaged, &whole).unwrap();
    let output = merge(&all, &merged);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(!results(&merged)["series"]
        .as_object()
        .unwrap()
        .contains_key("partial"));
}

/// The CPU backend's packings side by side write what one at a time writes, interrupted and
/// resumed too.
#[test]
fn packings_side_by_side_write_the_same_files() {
    let series = ["--world", "20", "--collectors", "6", "--voxel-cap", "40000"];
    let one = scratch("at-once-1");
    run_into(&one, &[&series[..], &["--packings-at-once", "1"]].concat());
    let three = scratch("at-once-3");
    run_into(
        &three,
        &[&series[..], &["--packings-at-once", "3"]].concat(),
    );
    // POLYRSA_LANES=0: each packing side by side on a backend of its own, not as lanes
    let own = scratch("at-once-3-own-backends");
    let output = std::process::Command::new(common::polyrsa_binary())
        .args(["run", "--backend", "cpu", "--quiet", "--out"])
        .arg(&*own)
        .args(series)
        .args(["--packings-at-once", "3"])
        .env("POLYRSA_LANES", "0")
        .output()
        .expect("polyrsa runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    // interrupted while three packings run, then resumed three at a time
    let cut = scratch("at-once-cut");
    let output = common::run_in(
        &cut,
        &[
            &series[..],
            &[
                "--packings-at-once",
                "3",
                "--interrupt-after-iterations",
                "4",
            ],
        ]
        .concat(),
    );
    assert_eq!(
        output.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let states = names(&cut)
        .iter()
        .filter(|n| n.starts_with("state_"))
        .count();
    assert!(states >= 1, "{:?}", names(&cut));
    let resumed = polyrsa(&[
        "run",
        "--backend",
        "cpu",
        "--quiet",
        "--resume",
        cut.to_str().unwrap(),
    ]);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    for dir in [&three, &own, &cut] {
        assert_eq!(names(dir), names(&one));
        for name in names(&one).iter().filter(|n| n.ends_with(".csv")) {
            assert_eq!(
                std::fs::read(one.join(name)).unwrap(),
                std::fs::read(dir.join(name)).unwrap(),
                "{} {name}",
                dir.display()
            );
        }
        assert_eq!(results_without_timings(&one), results_without_timings(dir));
    }
    for dir in [one, three, cut] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// A worker that cannot make packings: every pipeline it is asked for fails, as a GPU that is
/// lost or out of memory would.
struct FailingWorker;

impl polyrsa::Backend for FailingWorker {
    fn name(&self) -> &'static str {
        "cuda"
    }
    fn device(&self) -> String {
        "a device that has failed".into()
    }
    fn free_memory(&self) -> Option<u64> {
        None
    }
    fn auto_precision(&self) -> polyrsa::kernel::PrecisionKind {
        polyrsa::kernel::PrecisionKind::F64
    }
    fn pipeline(
        &mut self,
        _request: polyrsa::pipeline::PipelineRequest,
    ) -> polyrsa::Result<Box<dyn polyrsa::pipeline::Pipeline + '_>> {
        // late enough that the other worker's packing has begun beside it
        std::thread::sleep(std::time::Duration::from_millis(200));
        Err(polyrsa::Error::device("CUDA launch", "device lost"))
    }
}

/// Issue 12, device faults: the packing on a failing worker ends the series with its error, and
/// the packings the other worker made beside it are kept (files, results.json, no state file);
/// none starts after the failure. Each worker takes the next seed when it is free, so the good
/// worker makes one packing or more while the other fails.
#[test]
fn a_failing_worker_leaves_the_other_workers_packings_recorded() {
    use polyrsa::series::{Options, Plan};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let dir = scratch("failing-worker");
    let config = common::config("dimer_x05", 15, 0);
    let plan = Plan::fresh(config, 4, &dir, false).unwrap();
    let mut workers: Vec<Box<dyn polyrsa::Backend>> = vec![
        Box::new(polyrsa::backend::cpu::CpuBackend::new()),
        Box::new(FailingWorker),
    ];
    let error = plan
        .run(
            &mut workers,
            &Options::default(),
            &Arc::new(AtomicBool::new(false)),
        )
        .expect_err("the failing worker's packing fails the series");
    assert!(error.to_string().contains("device lost"), "{error}");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let runs = results["runs"].as_array().unwrap();
    // the good worker made one packing or more while the other failed, each recorded with its
    // file; the failing worker's seed is not among them
    assert!((1..4).contains(&runs.len()), "{runs:?}");
    for run in runs {
        assert_eq!(run["summary"]["saturated"], true);
        let seed = run["configuration"]["seed"].as_u64().unwrap();
        let file = format!("packing_{seed}.csv");
        assert!(dir.join(&file).exists(), "{file}: {:?}", names(&dir));
    }
    let packings = names(&dir)
        .iter()
        .filter(|n| n.starts_with("packing_"))
        .count();
    assert_eq!(packings, runs.len(), "{:?}", names(&dir));
    // the series goes on from there with a working device
    let resumed = polyrsa(&[
        "run",
        "--resume",
        dir.to_str().unwrap(),
        "--backend",
        "cpu",
        "--quiet",
    ]);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let runs = results["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    assert!(runs.iter().all(|r| r["summary"]["saturated"] == true));
}

/// `--devices` lists GPUs: with the CPU emulation it is refused, naming the flag and the CPU's
/// own way (--packings-at-once); a bad list is refused by the parser.
#[test]
fn devices_are_gpus() {
    let dir = scratch("devices-cpu");
    let output = polyrsa(&[
        "run",
        "--backend",
        "cpu",
        "--devices",
        "0,0",
        "--world",
        "10",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--devices") && stderr.contains("--packings-at-once"),
        "{stderr}"
    );
    let output = polyrsa(&["run", "--devices", "0,x", "--world", "10"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not a device number"), "{stderr}");
}

/// `--packings-at-once auto` (the default) makes the files of one at a time, and so do shards
/// made two at a time, merged (their results.json records the auto voxel cap of half the
/// memory each); a count out of range or a word other than auto is refused, naming the flag.
#[test]
fn packings_at_once_takes_auto_and_refuses_bad_counts() {
    let series = ["--world", "12", "--collectors", "3"];
    let one = scratch("at-once-one");
    run_into(&one, &[&series[..], &["--packings-at-once", "1"]].concat());
    let auto = scratch("at-once-auto");
    run_into(
        &auto,
        &[&series[..], &["--packings-at-once", "auto"]].concat(),
    );
    for seed in 0..3 {
        let name = format!("packing_{seed}.csv");
        assert_eq!(
            std::fs::read(one.join(&name)).unwrap(),
            std::fs::read(auto.join(&name)).unwrap(),
            "{name}"
        );
    }
    // shards made two at a time merge into the files of one run one at a time
    let series = ["--world", "12", "--collectors", "5", "--seed", "3"];
    let whole = scratch("at-once-whole");
    run_into(
        &whole,
        &[&series[..], &["--packings-at-once", "1"]].concat(),
    );
    let shards: Vec<_> = ["1/2", "2/2"]
        .iter()
        .map(|shard| {
            let dir = scratch(&format!("at-once-shard-{}", &shard[..1]));
            let flags = ["--shard", shard, "--packings-at-once", "2"];
            run_into(&dir, &[&series[..], &flags[..]].concat());
            dir
        })
        .collect();
    let merged = scratch("at-once-merged");
    let _ = std::fs::remove_dir_all(&merged);
    let output = merge(&[&shards[0], &shards[1]], &merged);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for seed in 3..8 {
        let name = format!("packing_{seed}.csv");
        assert_eq!(
            std::fs::read(whole.join(&name)).unwrap(),
            std::fs::read(merged.join(&name)).unwrap(),
            "{name}"
        );
    }
    // the same theta; the auto voxel cap recorded is each packing's share of the memory
    let theta = |dir: &Path| results_without_timings(dir)["series"]["theta"].clone();
    assert_eq!(theta(&whole), theta(&merged));
    for bad in ["0", "4097", "many"] {
        let output = polyrsa(&["run", "--packings-at-once", bad, "--world", "10"]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{bad}: {stderr}");
        assert!(stderr.contains("--packings-at-once"), "{bad}: {stderr}");
    }
}
