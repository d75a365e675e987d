//! No behaviour change (issue 22, item 8): a fixture set of small runs whose packing files and
//! results.json (without what depends on the machine) must stay byte-identical to the committed
//! expected files under tests/fixtures/behaviour/<case>/, which commit 03ece70 wrote.
//!
//! The set: every builtin shape once on the default pipeline and precision; the 4 pipeline x
//! precision combinations on 3 shapes (disk, dimer_x05, config6); explicit K, T and cell size; a
//! voxel-capped run whose splits get refused; a run stopped by `--max-iterations 3` and resumed
//! (both stages checked, and the finished files also against the uninterrupted run's); a
//! `--collectors 3` series; the same series as 2 shards and their merge (each shard and the
//! merged folder checked, the merged one also against the series'). Every case gives
//! `--voxel-cap` explicitly: the automatic cap follows the free memory, which moves between
//! runs and machines, and results.json records it.
//!
//! What is compared, for each case folder:
//! - the set of packing files (`packing.csv`, `packing_SEED.csv`) and results.json written;
//! - every packing file, byte for byte;
//! - results.json parsed with serde_json (with `float_roundtrip`, so every number reads back to
//!   the same bits), less the keys below, its objects' keys sorted, written again with
//!   `serde_json::to_string_pretty`, and compared as text. The expected `results.json` files
//!   are stored in that form (already stripped), not as polyrsa writes them.
//!
//! Keys stripped from results.json, and why (every other key is compared):
//! - `runs[*].iterations[*].timers`: per-stage wall-clock seconds of each iteration;
//! - `runs[*].summary.total_time`: wall-clock seconds of the packing;
//! - `runs[*].configuration.device`: the machine's device ("CPU emulation, 2 threads", a GPU's
//!   name): its thread count and card differ between machines;
//! - `runs[*].configuration.backend`: "cpu" or "cuda", so that one expected set serves both
//!   backends (they make the same packing bit for bit, DESIGN.md); the test checks instead that
//!   it names the backend asked for;
//! - `runs[*].configuration.version`: "polyrsa X.Y.Z", a version bump changes no packing.
//!
//! results.json holds no path and no date. The `time` keys are the RSA's dimensionless time,
//! not wall-clock time, and are compared. A stripped key that is missing is a failure too (the
//! schema changed, which is a behaviour change).
//!
//! The backend is `--backend $POLYRSA_BEHAVIOUR_BACKEND` (default `cpu`). On a GPU machine with
//! cargo, from the repository root:
//!     POLYRSA_BEHAVIOUR_BACKEND=cuda cargo test --release --test behaviour
//! With binaries built elsewhere and carried over (the paths that cargo compiles into the test
//! need not exist there): `$POLYRSA_BEHAVIOUR_BINARY` names the polyrsa binary to run, and the
//! expected files are read from ./tests/fixtures/behaviour when the current folder has them:
//!     cargo build --release && cargo test --release --test behaviour --no-run
//!     mkdir -p .device-bin && cp target/release/polyrsa .device-bin/polyrsa
//!     cp "$(ls -t target/release/deps/behaviour-* | grep -v '\.d$' | head -1)" .device-bin/test-behaviour
//!     # on the GPU machine, in the repository root:
//!     POLYRSA_BEHAVIOUR_BACKEND=cuda POLYRSA_BEHAVIOUR_BINARY=.device-bin/polyrsa .device-bin/test-behaviour
//! The default-precision cases pick f64 automatically on the CPU and on GPUs with fast FP64
//! (H100 and the like); on other GPUs `auto` picks f32 and those cases differ by design.
//!
//! Regenerating the expected files (a change that alters packings on purpose does this in the
//! same commit, and its message says why; the thesis pipeline's files stay as they are for good):
//!     POLYRSA_BEHAVIOUR_BLESS=1 cargo test --no-default-features --test behaviour
//! then review `git diff tests/fixtures/behaviour`. Blessing rewrites every case folder; a case
//! removed from this file must have its folder removed by hand (a test fails on strays).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde_json::Value;

/// The single-run cases: a folder name and the `polyrsa run` flags (besides --backend, --quiet
/// and --out). Kept small: the whole file runs in seconds on 2 cores.
#[rustfmt::skip]
const PLAIN_CASES: &[(&str, &[&str])] = &[
    // every builtin shape, default pipeline (device) and precision (auto: f64 on the CPU)
    ("shape-disk", &["--shape", "disk", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-dimer_x01", &["--shape", "dimer_x01", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-dimer_x05", &["--shape", "dimer_x05", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-dimer_x09", &["--shape", "dimer_x09", "--world", "8", "--voxel-cap", "100000"]),
    // fibrinogen (23 disks) is slow: its smallest world
    ("shape-fibrinogen", &["--shape", "fibrinogen", "--world", "6", "--voxel-cap", "100000"]),
    ("shape-config1", &["--shape", "config1", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-config2", &["--shape", "config2", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-config3", &["--shape", "config3", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-config4", &["--shape", "config4", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-config5", &["--shape", "config5", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-config6", &["--shape", "config6", "--world", "8", "--voxel-cap", "100000"]),
    ("shape-config7", &["--shape", "config7", "--world", "8", "--voxel-cap", "100000"]),
    // both pipelines x both precisions: a disk (its angle is never split), the thesis's dimer,
    // and config6; a rectangular world and seeds other than 0
    ("disk-device-f64", &["--shape", "disk", "--world", "9x7", "--seed", "2", "--pipeline", "device", "--precision", "f64", "--voxel-cap", "100000"]),
    ("disk-device-f32", &["--shape", "disk", "--world", "9x7", "--seed", "2", "--pipeline", "device", "--precision", "f32", "--voxel-cap", "100000"]),
    ("disk-thesis-f64", &["--shape", "disk", "--world", "9x7", "--seed", "2", "--pipeline", "thesis", "--precision", "f64", "--voxel-cap", "100000"]),
    ("disk-thesis-f32", &["--shape", "disk", "--world", "9x7", "--seed", "2", "--pipeline", "thesis", "--precision", "f32", "--voxel-cap", "100000"]),
    ("dimer_x05-device-f64", &["--shape", "dimer_x05", "--world", "9x7", "--seed", "2", "--pipeline", "device", "--precision", "f64", "--voxel-cap", "100000"]),
    ("dimer_x05-device-f32", &["--shape", "dimer_x05", "--world", "9x7", "--seed", "2", "--pipeline", "device", "--precision", "f32", "--voxel-cap", "100000"]),
    ("dimer_x05-thesis-f64", &["--shape", "dimer_x05", "--world", "9x7", "--seed", "2", "--pipeline", "thesis", "--precision", "f64", "--voxel-cap", "100000"]),
    ("dimer_x05-thesis-f32", &["--shape", "dimer_x05", "--world", "9x7", "--seed", "2", "--pipeline", "thesis", "--precision", "f32", "--voxel-cap", "100000"]),
    ("config6-device-f64", &["--shape", "config6", "--world", "9x7", "--seed", "2", "--pipeline", "device", "--precision", "f64", "--voxel-cap", "100000"]),
    ("config6-device-f32", &["--shape", "config6", "--world", "9x7", "--seed", "2", "--pipeline", "device", "--precision", "f32", "--voxel-cap", "100000"]),
    ("config6-thesis-f64", &["--shape", "config6", "--world", "9x7", "--seed", "2", "--pipeline", "thesis", "--precision", "f64", "--voxel-cap", "100000"]),
    ("config6-thesis-f32", &["--shape", "config6", "--world", "9x7", "--seed", "2", "--pipeline", "thesis", "--precision", "f32", "--voxel-cap", "100000"]),
    // K, T and the cell side given, not chosen
    ("explicit-constants", &["--shape", "dimer_x09", "--world", "8", "--seed", "3", "--added", "2048", "--threshold", "0.8", "--cell-size", "1.25", "--voxel-cap", "100000"]),
];

/// A cap so low that splits are refused (the voxel-capped case checks that some were).
#[rustfmt::skip]
const CAPPED: (&str, &[&str]) = (
    "voxel-capped",
    &["--shape", "dimer_x05", "--world", "10", "--seed", "1", "--voxel-cap", "200"],
);

/// The run that `resume` stops after 3 iterations and resumes.
#[rustfmt::skip]
const UNINTERRUPTED: (&str, &[&str]) = (
    "uninterrupted",
    &["--shape", "dimer_x05", "--world", "10", "--seed", "1", "--voxel-cap", "100000"],
);

/// The series that `collectors` makes at once and `shards_and_merge` as two shards.
#[rustfmt::skip]
const SERIES: &[&str] = &[
    "--shape", "dimer_x05", "--world", "10", "--seed", "4", "--collectors", "3", "--voxel-cap",
    "100000",
];

/// The folders of the cases that are not in PLAIN_CASES, for the stray-folder check.
const OTHER_CASE_FOLDERS: &[&str] = &[
    "voxel-capped",
    "uninterrupted",
    "resume-stopped",
    "resume-finished",
    "collectors",
    "shard-1-of-2",
    "shard-2-of-2",
    "merged",
];

fn backend() -> String {
    std::env::var("POLYRSA_BEHAVIOUR_BACKEND").unwrap_or_else(|_| "cpu".to_string())
}

fn blessing() -> bool {
    std::env::var("POLYRSA_BEHAVIOUR_BLESS").is_ok_and(|v| !v.is_empty() && v != "0")
}

/// The expected files: in the current folder's tests/fixtures/behaviour when there is one (cargo
/// runs tests in the package root; a carried test binary runs where the manifest path of its
/// build does not exist), else in the package this test was built from.
fn fixtures() -> PathBuf {
    let here = Path::new("tests/fixtures/behaviour");
    if here.is_dir() {
        return here.to_path_buf();
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/behaviour")
}

/// The polyrsa binary: `$POLYRSA_BEHAVIOUR_BINARY`, else the one cargo built with this test.
fn binary() -> PathBuf {
    std::env::var_os("POLYRSA_BEHAVIOUR_BINARY")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_polyrsa")))
}

/// A scratch folder, removed when dropped: at the end of the test and also when it panics.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let path =
            std::env::temp_dir().join(format!("polyrsa-behaviour-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        Scratch(path)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs the polyrsa binary of this build; an error names the command and holds its stderr.
fn polyrsa(args: &[&str]) -> Result<(), String> {
    let binary = binary();
    let output = std::process::Command::new(&binary)
        .args(args)
        .output()
        .map_err(|e| format!("{} {args:?} did not start: {e}", binary.display()))?;
    if output.status.success() {
        Ok(())
    } else {
        Err(format!(
            "polyrsa {args:?} exited with {}: {}",
            output.status,
            String::from_utf8_lossy(&output.stderr)
        ))
    }
}

/// `polyrsa run --backend B --quiet --out DIR FLAGS...`
fn run_into(dir: &Path, flags: &[&str]) -> Result<(), String> {
    let backend = backend();
    let out = dir.display().to_string();
    let mut args = vec!["run", "--backend", &backend, "--quiet", "--out", &out];
    args.extend_from_slice(flags);
    polyrsa(&args)
}

/// The files of a folder that are compared: results.json and the packing files.
fn compared_files(dir: &Path) -> Result<BTreeSet<String>, String> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| format!("cannot list {}: {e}", dir.display()))?;
    Ok(entries
        .flatten()
        .map(|entry| entry.file_name().to_string_lossy().into_owned())
        .filter(|name| {
            name == "results.json" || (name.starts_with("packing") && name.ends_with(".csv"))
        })
        .collect())
}

/// A JSON value with the keys of every object in sorted order, so that the text does not
/// depend on serde_json's map (a dependency turning on `preserve_order` keeps file order).
fn sorted_keys(value: Value) -> Value {
    match value {
        Value::Object(map) => {
            let mut entries: Vec<(String, Value)> = map.into_iter().collect();
            entries.sort_by(|a, b| a.0.cmp(&b.0));
            Value::Object(
                entries
                    .into_iter()
                    .map(|(key, value)| (key, sorted_keys(value)))
                    .collect(),
            )
        }
        Value::Array(items) => Value::Array(items.into_iter().map(sorted_keys).collect()),
        other => other,
    }
}

/// Removes `key` from the object at `value`, which must hold it.
fn strip(value: &mut Value, key: &str, where_: &str) -> Result<Value, String> {
    value
        .as_object_mut()
        .and_then(|object| object.remove(key))
        .ok_or_else(|| format!("results.json: {where_} has no key {key:?}"))
}

/// results.json as compared (the top comment lists what is stripped and why). `backend`: the
/// backend the run must record, or None for a file already normalised.
fn normalised_results(text: &str, backend: Option<&str>) -> Result<String, String> {
    let mut value: Value =
        serde_json::from_str(text).map_err(|e| format!("results.json does not parse: {e}"))?;
    let runs = value["runs"]
        .as_array_mut()
        .ok_or("results.json has no runs list")?;
    for (index, run) in runs.iter_mut().enumerate() {
        let configuration = &mut run["configuration"];
        let recorded = strip(
            configuration,
            "backend",
            &format!("runs[{index}].configuration"),
        )?;
        if let Some(backend) = backend {
            if recorded != backend {
                return Err(format!(
                    "results.json: runs[{index}] ran on backend {recorded}, not {backend}"
                ));
            }
        }
        for key in ["device", "version"] {
            strip(configuration, key, &format!("runs[{index}].configuration"))?;
        }
        strip(
            &mut run["summary"],
            "total_time",
            &format!("runs[{index}].summary"),
        )?;
        let iterations = run["iterations"].as_array_mut().ok_or(format!(
            "results.json: runs[{index}] has no iterations list"
        ))?;
        for (number, iteration) in iterations.iter_mut().enumerate() {
            strip(
                iteration,
                "timers",
                &format!("runs[{index}].iterations[{number}]"),
            )?;
        }
    }
    serde_json::to_string_pretty(&sorted_keys(value)).map_err(|e| e.to_string())
}

/// The first line where two texts differ, for the failure message.
fn first_difference(expected: &str, actual: &str) -> String {
    let mut expected_lines = expected.lines();
    let mut actual_lines = actual.lines();
    for number in 1.. {
        match (expected_lines.next(), actual_lines.next()) {
            (Some(e), Some(a)) if e == a => continue,
            (None, None) => break,
            (e, a) => {
                return format!(
                    "first difference at line {number}:\n      expected: {}\n      actual:   {}",
                    e.unwrap_or("(end of file)"),
                    a.unwrap_or("(end of file)")
                )
            }
        }
    }
    // the same lines: the difference is in the line endings or a final newline
    "the lines are the same; the line endings or the final newline differ".to_string()
}

/// The compared form of one output file.
fn compared_form(dir: &Path, name: &str) -> Result<String, String> {
    let path = dir.join(name);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    if name == "results.json" {
        normalised_results(&text, Some(&backend()))
    } else {
        Ok(text)
    }
}

/// Compares the output folder `dir` with the expected folder `case` (or, when blessing, writes
/// it). Returns the differences found, one message each, naming the case and the file.
fn check_against(dir: &Path, case: &str) -> Vec<String> {
    let expected_dir = fixtures().join(case);
    let fail = |message: String| vec![format!("case {case}: {message}")];
    let written = match compared_files(dir) {
        Ok(names) => names,
        Err(e) => return fail(e),
    };
    if blessing() {
        let _ = std::fs::remove_dir_all(&expected_dir);
        if let Err(e) = std::fs::create_dir_all(&expected_dir) {
            return fail(format!("cannot create {}: {e}", expected_dir.display()));
        }
        for name in &written {
            let saved = compared_form(dir, name).and_then(|text| {
                std::fs::write(expected_dir.join(name), text).map_err(|e| e.to_string())
            });
            if let Err(e) = saved {
                return fail(format!("{name}: {e}"));
            }
        }
        eprintln!("blessed {}", expected_dir.display());
        return Vec::new();
    }
    let expected = match compared_files(&expected_dir) {
        Ok(names) => names,
        Err(e) => {
            return fail(format!(
                "{e} (no expected files: bless them, see the top of tests/behaviour.rs)"
            ))
        }
    };
    if written != expected {
        return fail(format!(
            "the run wrote {written:?}, the expected folder holds {expected:?}"
        ));
    }
    let mut differences = Vec::new();
    for name in &written {
        let expected_text = match std::fs::read_to_string(expected_dir.join(name)) {
            Ok(text) => text,
            Err(e) => {
                differences.push(format!(
                    "case {case}: {name}: cannot read the expected file: {e}"
                ));
                continue;
            }
        };
        match compared_form(dir, name) {
            Ok(actual) if actual == expected_text => {}
            Ok(actual) => differences.push(format!(
                "case {case}: {name} differs from {}: {}",
                expected_dir.join(name).display(),
                first_difference(&expected_text, &actual)
            )),
            Err(e) => differences.push(format!("case {case}: {name}: {e}")),
        }
    }
    differences
}

/// Runs one single-run case into a scratch folder and compares it.
fn run_case(case: &str, flags: &[&str]) -> Vec<String> {
    let scratch = Scratch::new(case);
    match run_into(scratch.path(), flags) {
        Ok(()) => check_against(scratch.path(), case),
        Err(e) => vec![format!("case {case}: {e}")],
    }
}

fn assert_none(differences: Vec<String>) {
    assert!(
        differences.is_empty(),
        "{} difference(s) from the committed expected files (tests/fixtures/behaviour):\n{}",
        differences.len(),
        differences.join("\n")
    );
}

/// A key of runs[0].summary of a run's results.json, to check that a case does what it says.
fn summary_key(dir: &Path, key: &str) -> Value {
    let text = std::fs::read_to_string(dir.join("results.json")).expect("results.json");
    let value: Value = serde_json::from_str(&text).expect("results.json parses");
    value["runs"][0]["summary"][key].clone()
}

#[test]
fn every_shape_pipeline_and_precision_writes_the_expected_files() {
    assert_none(
        PLAIN_CASES
            .iter()
            .flat_map(|(case, flags)| run_case(case, flags))
            .collect(),
    );
}

#[test]
fn a_voxel_capped_run_writes_the_expected_files() {
    let (case, flags) = CAPPED;
    let scratch = Scratch::new(case);
    run_into(scratch.path(), flags).unwrap();
    let refused = summary_key(scratch.path(), "splits_refused");
    assert!(
        refused.as_u64().is_some_and(|n| n > 0),
        "the cap should refuse splits (splits_refused {refused}): lower it"
    );
    assert_none(check_against(scratch.path(), case));
}

#[test]
fn a_stopped_and_resumed_run_writes_the_uninterrupted_files() {
    let (uninterrupted, flags) = UNINTERRUPTED;
    let mut differences = run_case(uninterrupted, flags);
    let scratch = Scratch::new("resume");
    let dir = scratch.path();
    run_into(dir, &[flags, &["--max-iterations", "3"]].concat()).unwrap();
    assert_eq!(
        summary_key(dir, "stop"),
        "iteration_limit",
        "the run should stop before it is saturated"
    );
    differences.extend(check_against(dir, "resume-stopped"));
    let backend = backend();
    polyrsa(&[
        "run",
        "--resume",
        &dir.display().to_string(),
        "--backend",
        &backend,
        "--quiet",
    ])
    .unwrap();
    differences.extend(check_against(dir, "resume-finished"));
    if !blessing() {
        // the resumed run ends with the uninterrupted run's files
        differences.extend(check_against(dir, uninterrupted));
    }
    assert_none(differences);
}

#[test]
fn a_series_writes_the_expected_files() {
    assert_none(run_case("collectors", SERIES));
}

#[test]
fn shards_and_their_merge_write_the_expected_files() {
    let mut differences = Vec::new();
    let shards: Vec<Scratch> = (1..=2)
        .map(|i| Scratch::new(&format!("shard-{i}-of-2")))
        .collect();
    for (i, shard) in shards.iter().enumerate() {
        let which = format!("{}/2", i + 1);
        run_into(shard.path(), &[SERIES, &["--shard", &which]].concat()).unwrap();
        differences.extend(check_against(
            shard.path(),
            &format!("shard-{}-of-2", i + 1),
        ));
    }
    let merged = Scratch::new("merged");
    let out = merged.path().display().to_string();
    let first = shards[0].path().display().to_string();
    let second = shards[1].path().display().to_string();
    polyrsa(&["merge", &first, &second, "--out", &out]).unwrap();
    differences.extend(check_against(merged.path(), "merged"));
    if !blessing() {
        // the merged shards are the folder one run of the whole series writes
        differences.extend(check_against(merged.path(), "collectors"));
    }
    assert_none(differences);
}

#[test]
fn every_expected_folder_belongs_to_a_case() {
    let known: BTreeSet<&str> = PLAIN_CASES
        .iter()
        .map(|(case, _)| *case)
        .chain(OTHER_CASE_FOLDERS.iter().copied())
        .collect();
    let folders: BTreeSet<String> = std::fs::read_dir(fixtures())
        .expect("tests/fixtures/behaviour exists")
        .flatten()
        .filter(|entry| entry.path().is_dir())
        .map(|entry| entry.file_name().to_string_lossy().into_owned())
        .collect();
    let strays: Vec<&String> = folders
        .iter()
        .filter(|f| !known.contains(f.as_str()))
        .collect();
    assert!(
        strays.is_empty(),
        "tests/fixtures/behaviour holds folders of no case: {strays:?}"
    );
    let missing: Vec<&&str> = known.iter().filter(|k| !folders.contains(**k)).collect();
    assert!(
        missing.is_empty() || blessing(),
        "tests/fixtures/behaviour lacks the expected files of {missing:?}: bless them"
    );
}

#[test]
fn normalising_strips_only_the_listed_keys() {
    // a results.json as polyrsa writes it, cut down: the stripped keys go, every other key stays
    let written = r#"{"runs":[{"configuration":{"seed":1,"backend":"cpu","device":"CPU emulation, 2 threads",
        "version":"polyrsa 0.1.0","pipeline":"device"},"iterations":[{"timers":{"iteration":0.5},
        "data":{"time":1.5,"fig_num":3}}],"summary":{"total_time":0.7,"time":1.5,"fig_num":3}}],
        "series":{"first_seed":1}}"#;
    let normalised = normalised_results(written, Some("cpu")).unwrap();
    let value: Value = serde_json::from_str(&normalised).unwrap();
    let expected: Value = serde_json::from_str(
        r#"{"runs":[{"configuration":{"seed":1,"pipeline":"device"},
        "iterations":[{"data":{"time":1.5,"fig_num":3}}],"summary":{"time":1.5,"fig_num":3}}],
        "series":{"first_seed":1}}"#,
    )
    .unwrap();
    assert_eq!(value, expected);
    // keys sorted: "pipeline" before "seed"
    assert!(normalised.find("\"pipeline\"").unwrap() < normalised.find("\"seed\"").unwrap());
    // another backend than the one asked for, and a missing stripped key, are failures
    assert!(normalised_results(written, Some("cuda")).is_err());
    assert!(normalised_results(&written.replace("\"total_time\":0.7,", ""), None).is_err());
}
