//! Issue 26, item 19: what polyrsa says, end to end through the binary (so that each test can
//! be run against an older binary with POLYRSA_BIN, and fails there).

mod common;
use common::{polyrsa, run_in, run_into, scratch};

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A usage error is the first thing said: no "no GPU" warning before it (the warning is for
/// runs that go on to use the CPU emulation).
#[test]
fn a_usage_error_comes_first_and_alone() {
    let dir = scratch("messages-usage");
    let out = dir.to_str().unwrap();
    let args = ["run", "--backend", "auto", "--world", "0", "--out", out];
    assert_usage_error_first_and_alone(&args, "error: --world");
}

/// The same for `bench`: a bad --trials is said first and alone, before any "no GPU" warning.
#[test]
fn a_bench_usage_error_comes_first_and_alone() {
    let dir = scratch("messages-bench-usage");
    let out = dir.to_str().unwrap();
    let args = [
        "bench",
        "scale",
        "--backend",
        "auto",
        "--trials",
        "0",
        "--out",
        out,
    ];
    assert_usage_error_first_and_alone(&args, "error: --trials");
}

/// `polyrsa ARGS` exits 2, its stderr starts with `error`, and no warning comes with it.
fn assert_usage_error_first_and_alone(args: &[&str], error: &str) {
    let output = polyrsa(args);
    assert_eq!(output.status.code(), Some(2));
    let stderr = text(&output.stderr);
    assert!(stderr.starts_with(error), "the error comes first: {stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
}

/// The NOT FINAL verdict says how many packings are saturated in words that fit the numbers.
#[test]
fn an_unsaturated_verdict_reads_right() {
    let (one, two) = (scratch("messages-one"), scratch("messages-two"));
    let single = run_in(&one, &["--world", "20", "--max-iterations", "1"]);
    let stdout = text(&single.stdout);
    assert!(
        stdout.contains("theta: none, the packing is not saturated: NOT FINAL"),
        "{stdout}"
    );
    assert!(!stdout.contains("from the 0"), "{stdout}");
    let series = run_in(
        &two,
        &[
            "--world",
            "20",
            "--max-iterations",
            "1",
            "--collectors",
            "2",
        ],
    );
    let stdout = text(&series.stdout);
    assert!(
        stdout.contains("none of the 2 packings is saturated: NOT FINAL"),
        "{stdout}"
    );
    for dir in [one, two] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// `check` of a series ends with one summary line naming the packings that failed.
#[test]
fn check_ends_with_a_summary_line() {
    let dir = scratch("messages-check");
    run_into(&dir, &["--world", "12", "--collectors", "3", "--seed", "4"]);
    let d = dir.to_str().unwrap();
    let ok = polyrsa(&["check", d, "--probes", "1000"]);
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    let stdout = text(&ok.stdout);
    assert_eq!(
        stdout.lines().last(),
        Some("3 packings checked: all passed"),
        "{stdout}"
    );
    std::fs::remove_file(dir.join("packing_5.csv")).unwrap();
    let bad = polyrsa(&["check", d, "--probes", "1000"]);
    assert_eq!(bad.status.code(), Some(1));
    let stdout = text(&bad.stdout);
    assert_eq!(
        stdout.lines().last(),
        Some("3 packings checked: 2 passed, 1 FAILED (seed 5)"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `draw --iteration N` past the last iteration says so, with the numbering (from 0).
#[test]
fn draw_iteration_past_the_last_says_so() {
    let dir = scratch("messages-draw");
    run_into(&dir, &["--world", "8", "--added", "512", "--snapshots"]);
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let made = results["runs"][0]["summary"]["iterations"]
        .as_u64()
        .unwrap();
    let d = dir.to_str().unwrap();
    let output = polyrsa(&["draw", d, "--iteration", "99", "--format", "png"]);
    assert_eq!(output.status.code(), Some(2));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("--iteration 99: past the last iteration")
            && stderr.contains(&format!("(0 to {})", made - 1))
            && !stderr.contains("missing"),
        "{stderr}"
    );
    // the last one is drawn
    let last = (made - 1).to_string();
    let output = polyrsa(&["draw", d, "--iteration", &last, "--format", "png"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

/// analyze: one packing has no standard error (and says so once), and a cut --r-max is said.
#[test]
fn analyze_says_what_it_could_not_do() {
    let dir = scratch("messages-analyze");
    run_into(&dir, &["--world", "20"]);
    let output = polyrsa(&[
        "analyze",
        dir.to_str().unwrap(),
        "--no-pictures",
        "--r-max",
        "100",
    ]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let stdout = text(&output.stdout);
    assert!(
        stdout.contains("(one saturated packing: no standard error or sd)")
            && !stdout.contains("sd -"),
        "{stdout}"
    );
    assert!(
        stdout.contains("--r-max 100 enclosing diameters is cut to 10.0000"),
        "{stdout}"
    );
    let analysis: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("analysis/analysis.json")).unwrap())
            .unwrap();
    assert!(analysis["g_r_note"].is_string(), "{analysis}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Found by a bad-input hunt (2026-12-18): `bench sizes` built its list of worlds before any
/// check, so a huge --max-world aborted on memory or, with a --step that wrapped the counter,
/// never ended; a list with no world said "wrote" and wrote nothing; a --checkpoint-seconds past
/// what a Duration holds panicked in the packing's thread. Each is now exit 2 naming the flag.
#[test]
fn bench_sizes_worlds_and_checkpoint_seconds_out_of_range_are_refused_naming_the_flag() {
    let dir = scratch("messages-ranges");
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let sizes = |extra: &[&str]| {
        let mut args = vec!["bench", "sizes", "--backend", "cpu", "--trials", "1"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out]);
        polyrsa(&args)
    };
    for (extra, expected) in [
        (
            &["--max-world", "4294967290", "--step", "10"][..],
            "--max-world",
        ),
        (
            &["--max-world", "4294967295", "--step", "4294967295"][..],
            "--max-world",
        ),
        (
            &["--max-world", "46341", "--step", "1000"][..],
            "--max-world",
        ),
        (&["--max-world", "10", "--step", "100"][..], "--max-world"),
        (&["--max-world", "0"][..], "--max-world"),
        (&["--max-world", "2", "--step", "1"][..], "--step"),
    ] {
        let output = sizes(extra);
        let stderr = text(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(
            stderr.starts_with(&format!("error: {expected}")),
            "{extra:?}: {stderr}"
        );
        assert!(!dir.join("out").exists(), "{extra:?}: nothing is written");
    }
    for seconds in ["1e20", "1e300", "18446744073709551615"] {
        let output = polyrsa(&[
            "run",
            "--backend",
            "cpu",
            "--world",
            "5",
            "--checkpoint-seconds",
            seconds,
            "--out",
            out,
        ]);
        let stderr = text(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{seconds}: {stderr}");
        assert!(stderr.contains("--checkpoint-seconds"), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

/// `plot` of a results.json whose cell_size is 0 drew the kinetics chart over an infinite range
/// of densities and never ended (found by the same hunt); it is now exit 2 naming the fields.
#[test]
fn plot_refuses_a_cell_size_that_gives_no_density() {
    let dir = scratch("messages-plot-cell-size");
    let out = dir.to_str().unwrap();
    let made = polyrsa(&[
        "run",
        "--backend",
        "cpu",
        "--world",
        "5",
        "--quiet",
        "--out",
        out,
    ]);
    assert_eq!(made.status.code(), Some(0), "{}", text(&made.stderr));
    let results = dir.join("results.json");
    let json = std::fs::read_to_string(&results).unwrap();
    let start = json.find("\"cell_size\": ").unwrap() + "\"cell_size\": ".len();
    let end = start + json[start..].find([',', '\n']).unwrap();
    std::fs::write(&results, format!("{}0{}", &json[..start], &json[end..])).unwrap();
    let output = polyrsa(&["plot", out, "--format", "svg"]);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cell_size 0"), "{stderr}");
}

/// A bench's refusal names the bench's flag, not `run`'s that its configurations were checked
/// by (`bench sweep --worlds 0` said `--world`, found by the bad-input hunt).
#[test]
fn a_bench_refusal_names_the_benchs_own_flag() {
    let dir = scratch("messages-bench-flags");
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    for (args, expected) in [
        (&["sweep", "--worlds", "0"][..], "error: --worlds:"),
        (&["sweep", "--thresholds", "1"][..], "error: --thresholds:"),
        (
            &["scale", "--thesis-seconds", "0"][..],
            "error: --thesis-seconds:",
        ),
        (&["series", "--worlds", "2"][..], "error: --worlds:"),
        (
            &["shapes", "--target", "18446744073709551615"][..],
            "error: --target",
        ),
    ] {
        let mut all = vec!["bench"];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--backend", "cpu", "--out", out]);
        let output = polyrsa(&all);
        let stderr = text(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.starts_with(expected), "{args:?}: {stderr}");
    }
}
