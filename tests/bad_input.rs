//! The catalogue of bad inputs (issue 5): each exits 2 with a message that names the flag, file
//! or line at fault and the reason, and none panics. Then property tests: no shape string and
//! no shape JSON, however mangled, panics the parsers.

use std::path::Path;
use std::process::Command;

use polyrsa::memory::{self, MemoryNeeds};
use polyrsa::{Config, Disk, Shape};
use proptest::prelude::*;

mod common;

/// An empty scratch folder, created, removed when the test ends (common::Scratch).
fn scratch(name: &str) -> common::Scratch {
    let dir = common::scratch(&format!("bad-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn file(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// A voxel cap (at `--world 100`) and a world side (with the `auto` cap) whose memory estimates
/// exceed this host's MemAvailable by a quarter, by the very estimate `run` refuses with, so
/// that these cases are refused wherever the tests run and never start. None where the build's
/// limits (the largest cap, the largest world) cannot ask for that much.
fn beyond_memory() -> (Option<u64>, Option<u32>) {
    let available = memory::available_host_memory().expect("MemAvailable in /proc/meminfo");
    let too_much = available.saturating_add(available / 4);
    let needs = |side: u32, cap: Option<u64>| {
        let config = Config {
            cells_x: side,
            cells_y: side,
            ..Config::default()
        }
        .with_choices(None, None, cap, available);
        MemoryNeeds::of(&config).host()
    };
    let cap = too_much / polyrsa::config::BYTES_PER_VOXEL + 1;
    let cap =
        (cap <= polyrsa::config::MAX_VOXEL_CAP && needs(100, Some(cap)) > too_much).then_some(cap);
    let mut side = ((too_much / 200) as f64).sqrt() as u32;
    while side <= 46_340 && needs(side, None) <= too_much {
        side += side / 20 + 1;
    }
    let side = (side <= 46_340).then_some(side);
    (cap, side)
}

#[test]
fn every_bad_input_exits_2_naming_where_and_why_without_a_panic() {
    let dir = scratch("catalogue");
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let empty = file(&dir, "empty.json", "[]");
    let zero_radius = file(&dir, "zero.json", "[\n  {\"r\": 0, \"x\": 0, \"y\": 0}\n]");
    let negative_radius = file(
        &dir,
        "negative.json",
        "[\n  {\"r\": 1, \"x\": 0, \"y\": 0},\n  {\"r\": -2, \"x\": 1, \"y\": 0}\n]",
    );
    let infinite_radius = file(
        &dir,
        "infinite.json",
        "[\n  {\"r\": 1, \"x\": 0, \"y\": 0},\n  {\"r\": 1e999, \"x\": 0, \"y\": 0}\n]",
    );
    let malformed = file(&dir, "malformed.json", "[\n  {\"r\": 1, \"x\": 0,\n");
    let missing_key = file(&dir, "missing.json", "[\n  {\"r\": 1, \"x\": 0}\n]");
    let wrong_type = file(
        &dir,
        "type.json",
        "[\n  {\"r\": 1, \"x\": 0, \"y\": 0},\n  {\"r\": \"one\", \"x\": 0, \"y\": 0}\n]",
    );
    let not_a_list = file(&dir, "object.json", "{\"r\": 1, \"x\": 0, \"y\": 0}");
    let unknown_key = file(
        &dir,
        "key.json",
        "[{\"r\": 1, \"x\": 0, \"y\": 0, \"z\": 0}]",
    );
    let a_file = file(&dir, "a_file", "");
    let a_file_below = format!("{a_file}/out");
    let nowhere = dir.join("no_such.json");
    let nowhere = nowhere.to_str().unwrap();
    #[rustfmt::skip]
    let mut cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        // shapes
        (vec!["--shape-file", &empty], vec!["empty.json", "line 1", "at least one disk"]),
        (vec!["--polydisk", "0 xy"], vec!["--polydisk", "at least 1"]),
        (vec!["--shape-file", &zero_radius], vec!["zero.json", "line 2", "disk 1", "radius"]),
        (vec!["--shape-file", &negative_radius], vec!["negative.json", "line 3", "disk 2", "radius", "-2"]),
        (vec!["--shape-file", &infinite_radius], vec!["infinite.json", "line 3", "out of range"]),
        (vec!["--polydisk", "1 xy 0 0 0"], vec!["--polydisk", "disk 1", "radius"]),
        (vec!["--polydisk", "1 xy 0 0 -1"], vec!["--polydisk", "disk 1", "radius"]),
        (vec!["--polydisk", "1 xy 0 0 NaN"], vec!["--polydisk", "token 5", "finite"]),
        (vec!["--polydisk", "1 xy 0 0 inf"], vec!["--polydisk", "token 5", "finite"]),
        (vec!["--polydisk", "1 xy NaN 0 1"], vec!["--polydisk", "token 3", "finite"]),
        (vec!["--polydisk", "1 xy 0 nan 1"], vec!["--polydisk", "token 4", "finite"]),
        (vec!["--polydisk", "1 xy 0 0 1e-300"], vec!["--polydisk", "out of the computable range"]),
        (vec!["--shape-file", &malformed], vec!["malformed.json", "line 3", "EOF"]),
        (vec!["--shape-file", &missing_key], vec!["missing.json", "line 2", "missing key \"y\""]),
        (vec!["--shape-file", &wrong_type], vec!["type.json", "line 3", "invalid type"]),
        (vec!["--shape-file", &not_a_list], vec!["object.json", "line 1", "list of disks"]),
        (vec!["--shape-file", &unknown_key], vec!["key.json", "unknown key \"z\""]),
        (vec!["--shape-file", nowhere], vec!["--shape-file", "no_such.json", "No such file"]),
        (vec!["--polydisk", "2 xy 0 0 1"], vec!["--polydisk", "expected 6 numbers", "found 3"]),
        (vec!["--polydisk", "1 xy 0 0 1 2 3"], vec!["--polydisk", "expected 3 numbers", "found 5"]),
        (vec!["--polydisk", "1 ab 0 0 1"], vec!["--polydisk", "\"ab\"", "unknown coordinate format"]),
        (vec!["--polydisk", "two xy 0 0 1"], vec!["--polydisk", "\"two\"", "number of disks"]),
        (vec!["--polydisk", ""], vec!["--polydisk", "empty"]),
        (vec!["--polydisk", "65 xy"], vec!["--polydisk", "at most 64"]),
        (vec!["--shape", "nonsense"], vec!["unknown builtin", "\"nonsense\"", "dimer_x05"]),
        // world, cells, batch, threshold, cap
        (vec!["--world", "2"], vec!["--world", "2x2", "at least 3x3"]),
        (vec!["--world", "10x2"], vec!["--world", "10x2", "at least 3x3"]),
        (vec!["--world", "2x10"], vec!["--world", "2x10", "at least 3x3"]),
        (vec!["--world", "ten"], vec!["--world", "\"ten\"", "whole number"]),
        (vec!["--world", "-5"], vec!["--world"]),
        (vec!["--world", "100000"], vec!["--world", "more than this build can index"]),
        // past u32: the same words, not "not a whole number" (the bad-input hunt, 2026-12-18)
        (vec!["--world", "4294967296"], vec!["--world", "more than this build can index"]),
        (vec!["--world", "10x99999999999"], vec!["--world", "more than this build can index"]),
        (vec!["--cell-size", "0.5"], vec!["--cell-size", "0.5", "enclosing diameter"]),
        (vec!["--cell-size", "-1"], vec!["--cell-size", "-1", "enclosing diameter"]),
        (vec!["--cell-size", "nan"], vec!["--cell-size", "NaN"]),
        (vec!["--cell-size", "inf"], vec!["--cell-size", "inf", "not a finite length"]),
        (vec!["--cell-size", "1e300"], vec!["--cell-size", "overflow"]),
        (vec!["--cell-size", "1e6"], vec!["memory", "--cell-size"]),
        (vec!["--added", "0"], vec!["--added", "between 64 and"]),
        // a batch this small splits on noise (103 s and 3e7 voxels at 10x10 cells before)
        (vec!["--world", "10", "--added", "1"], vec!["--added", "1 must", "between 64 and", "noise"]),
        (vec!["--added", "63"], vec!["--added", "63", "between 64 and"]),
        (vec!["--added", "4000000000"], vec!["--added", "between 64 and"]),
        (vec!["--threshold", "1e300"], vec!["--threshold", "1e300", "below 1"]),
        (vec!["--max-seconds", "-1e300"], vec!["--max-seconds", "-1e300"]),
        (vec!["--added", "-3"], vec!["--added", "-3"]),
        (vec!["--added", "99999999999"], vec!["--added", "99999999999"]),
        (vec!["--threshold", "1.5"], vec!["--threshold", "1.5", "below 1"]),
        (vec!["--threshold", "1"], vec!["--threshold", "1", "never split"]),
        (vec!["--threshold", "-0.1"], vec!["--threshold", "-0.1", "below 1"]),
        (vec!["--threshold", "nan"], vec!["--threshold", "NaN", "below 1"]),
        (vec!["--threshold", "high"], vec!["--threshold", "high"]),
        (vec!["--world", "100", "--voxel-cap", "100"], vec!["--voxel-cap", "100", "initial voxel count 10000"]),
        // advice that can be followed: a shape of far-apart disks is blamed, not the world
        (vec!["--polydisk", "2 xy 0 0 1 1e10 0 1"], vec!["shape", "disks lie far apart"]),
        // seed, limits, collectors
        (vec!["--seed", "abc"], vec!["--seed", "abc", "invalid digit"]),
        (vec!["--seed", "-1"], vec!["--seed", "-1"]),
        (vec!["--seed", "1.5"], vec!["--seed", "1.5"]),
        (vec!["--seed", "99999999999999999999999"], vec!["--seed", "too large"]),
        (vec!["--max-seconds", "0"], vec!["--max-seconds", "positive"]),
        (vec!["--max-seconds", "-5"], vec!["--max-seconds", "positive"]),
        (vec!["--max-seconds", "inf"], vec!["--max-seconds", "positive"]),
        (vec!["--max-iterations", "0"], vec!["--max-iterations", "at least 1"]),
        (vec!["--collectors", "0"], vec!["--collectors", "at least 1"]),
        // output folder
        (vec!["--out", &a_file], vec!["--out", "a_file", "cannot write"]),
        (vec!["--out", &a_file_below], vec!["--out", "a_file/out", "cannot write"]),
        (vec!["--out", "/proc/polyrsa-cannot-be-made"], vec!["--out", "/proc/polyrsa-cannot-be-made"]),
        (vec!["--out", "/proc/self"], vec!["--out", "/proc/self", "cannot write"]),
    ];
    let (cap, side) = beyond_memory();
    let (cap, side) = (cap.map(|c| c.to_string()), side.map(|s| s.to_string()));
    if let Some(cap) = &cap {
        cases.push((
            vec!["--voxel-cap", cap, "--world", "100"],
            vec!["--voxel-cap", "memory", "available"],
        ));
    }
    if let Some(side) = &side {
        cases.push((
            vec!["--world", side],
            vec!["--world", "memory", "available"],
        ));
    }
    for (extra, needles) in cases {
        let mut args = vec!["run", "--backend", "cpu", "--quiet"];
        // a small world and a scratch folder, unless the case gives its own
        for (flag, value) in [("--world", "5"), ("--out", out)] {
            if !extra.contains(&flag) {
                args.extend([flag, value]);
            }
        }
        let output = Command::new(env!("CARGO_BIN_EXE_polyrsa"))
            .args(&args)
            .args(&extra)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{extra:?}: {stderr}");
        for needle in needles {
            assert!(
                stderr.contains(needle),
                "{extra:?}: {needle:?} not in {stderr}"
            );
        }
        assert!(!stderr.contains("panicked"), "{extra:?}: {stderr}");
        assert!(
            !dir.join("out").join("results.json").exists(),
            "{extra:?} wrote results"
        );
    }
}

/// A number written out in hundreds of digits (a shape file's 10^300, a token of 400 digits) is
/// reported short, never in full (issue 9, item 7).
#[test]
fn huge_numbers_in_shape_errors_are_reported_short() {
    let dir = scratch("huge-numbers");
    let digits = |n: usize| format!("1{}", "0".repeat(n));
    let negative = file(
        &dir,
        "negative.json",
        &format!(
            "[\n  {{\"r\": 1, \"x\": 0, \"y\": 0}},\n  {{\"r\": -{}, \"x\": 0, \"y\": 0}}\n]",
            digits(300)
        ),
    );
    let huge = file(
        &dir,
        "huge.json",
        &format!("[{{\"r\": {}, \"x\": 0, \"y\": 0}}]", digits(300)),
    );
    let radius = format!("1 xy 0 0 -{}", digits(300));
    let infinite = format!("1 xy 0 0 {}", digits(400));
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["--shape-file", &negative],
            vec![
                "negative.json",
                "line 3",
                "disk 2",
                "radius",
                "(got -1e300)",
            ],
        ),
        (
            vec!["--shape-file", &huge],
            vec![
                "huge.json",
                "out of the computable range",
                "enclosing radius 1e300",
            ],
        ),
        (
            vec!["--polydisk", &radius],
            vec!["--polydisk", "disk 1", "(got -1e300)"],
        ),
        (
            vec!["--polydisk", &infinite],
            vec!["--polydisk", "token 5", "(401 characters)", "finite"],
        ),
    ];
    for (extra, needles) in cases {
        let output = Command::new(env!("CARGO_BIN_EXE_polyrsa"))
            .args([
                "run",
                "--backend",
                "cpu",
                "--quiet",
                "--world",
                "5",
                "--out",
            ])
            .arg(dir.join("out"))
            .args(&extra)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{stderr}");
        for needle in needles {
            assert!(stderr.contains(needle), "{needle:?} not in {stderr}");
        }
        let longest_digits = stderr
            .split(|c: char| !c.is_ascii_digit())
            .map(str::len)
            .max()
            .unwrap_or(0);
        assert!(longest_digits <= 20, "a long number in {stderr}");
    }
    for (x, short) in [
        (-2.0, "-2"),
        (0.5, "0.5"),
        (1e300, "1e300"),
        (-1e-300, "-1e-300"),
        (2.0000000000000004, "2"),
        (123456.789012345, "123457"),
        (0.000123456789012, "0.000123457"),
        (1.2345678901234e-7, "1.23457e-7"),
        (f64::INFINITY, "inf"),
    ] {
        assert_eq!(polyrsa::error::short_number(x), short, "{x}");
    }
}

/// Tokens an RSA3D attribute string may be built of, the troublesome ones included.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("xy".to_string()),
        Just("rt".to_string()),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("5e-324".to_string()),
        Just("1e-200".to_string()),
        Just("0".to_string()),
        Just("-0".to_string()),
        Just("65".to_string()),
        Just("18446744073709551616".to_string()),
        any::<f64>().prop_map(|v| v.to_string()),
        (-3.0..3.0f64).prop_map(|v| v.to_string()),
        (0.01..2.0f64).prop_map(|v| v.to_string()),
        (0u32..5).prop_map(|v| v.to_string()),
        "[a-z+-.]{1,4}",
    ]
}

/// A JSON value for a disk key: numbers of every size, and every wrong type.
fn json_value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>()
            .prop_filter("JSON has no NaN or infinity", |v| v.is_finite())
            .prop_map(|v| format!("{v:e}")),
        (-2.0..2.0f64).prop_map(|v| v.to_string()),
        (0.001..1.0f64).prop_map(|v| v.to_string()),
        Just("1e999".to_string()),
        Just("-1e-999".to_string()),
        Just("0".to_string()),
        Just("null".to_string()),
        Just("\"1\"".to_string()),
        Just("[1]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
    ]
}

fn json_disk() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        4 => Just("r"), 4 => Just("x"), 4 => Just("y"), 1 => Just("z"), 1 => Just("")
    ];
    proptest::collection::vec((key, json_value()), 0..5).prop_map(|pairs| {
        let body: Vec<String> = pairs.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
        format!("{{{}}}", body.join(", "))
    })
}

/// What every accepted shape must satisfy, and that a state file rebuilds it exactly.
fn assert_sound(shape: &Shape) {
    assert!(!shape.disks().is_empty());
    let r = shape.enclosing_radius();
    assert!(r.is_finite() && r > 0.0);
    assert!(shape.area().is_finite() && shape.area() > 0.0);
    for d in shape.disks() {
        assert!(d.x.hypot(d.y) + d.r <= r * (1.0 + 1e-12));
    }
    let again = Shape::from_centred_disks(shape.disks().to_vec()).unwrap();
    assert_eq!(&again, shape);
    // a configuration of it validates or refuses, never panics, and so does its estimate
    let config = Config {
        shape: shape.clone(),
        cells_x: 4,
        cells_y: 4,
        ..Config::default()
    };
    if config.validate().is_ok() {
        let _ = polyrsa::memory::MemoryNeeds::of(&config).host();
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn no_text_panics_the_rsa3d_parser(text in any::<String>()) {
        if let Ok(shape) = Shape::from_rsa3d(&text) {
            assert_sound(&shape);
        }
    }

    #[test]
    fn no_token_string_panics_the_rsa3d_parser(
        count in prop_oneof![Just("1".to_string()), Just("2".to_string()), Just("3".to_string()), token()],
        tokens in proptest::collection::vec(token(), 0..14),
    ) {
        let text = format!("{count} {}", tokens.join(" "));
        if let Ok(shape) = Shape::from_rsa3d(&text) {
            assert_sound(&shape);
        }
        let xy = format!("{count} xy {}", tokens.join(" "));
        if let Ok(shape) = Shape::from_rsa3d(&xy) {
            assert_sound(&shape);
        }
    }

    #[test]
    fn no_text_panics_the_json_parser(text in any::<String>()) {
        if let Ok(shape) = Shape::from_json(&text, "fuzz.json") {
            assert_sound(&shape);
        }
    }

    #[test]
    fn no_disk_list_panics_the_json_parser(
        disks in proptest::collection::vec(json_disk(), 0..6),
        newlines in any::<bool>(),
        cut in any::<prop::sample::Index>(),
    ) {
        let separator = if newlines { ",\n" } else { "," };
        let text = format!("[{}]", disks.join(separator));
        match Shape::from_json(&text, "fuzz.json") {
            Ok(shape) => assert_sound(&shape),
            Err(e) => {
                let message = e.to_string();
                prop_assert!(message.contains("fuzz.json: line "), "{}", message);
            }
        }
        // and any prefix of it (a file cut short)
        let mut end = cut.index(text.len() + 1);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        if let Ok(shape) = Shape::from_json(&text[..end], "fuzz.json") {
            assert_sound(&shape);
        }
    }

    #[test]
    fn no_disks_panic_the_shape_constructors(
        disks in proptest::collection::vec((any::<f64>(), any::<f64>(), any::<f64>()), 0..8),
        scale in prop_oneof![Just(1.0), Just(1e-150), Just(1e150), Just(1e300)],
    ) {
        let disks: Vec<Disk> = disks
            .into_iter()
            .map(|(x, y, r)| Disk { x: x * scale, y: y * scale, r: r.abs() * scale })
            .collect();
        if let Ok(shape) = Shape::new(disks.clone()) {
            assert_sound(&shape);
        }
        let _ = Shape::from_centred_disks(disks);
    }

    #[test]
    fn ordinary_disks_make_sound_shapes(
        disks in proptest::collection::vec((-3.0..3.0f64, -3.0..3.0f64, 0.01..2.0f64), 1..10),
    ) {
        let disks: Vec<Disk> = disks.into_iter().map(|(x, y, r)| Disk { x, y, r }).collect();
        let shape = Shape::new(disks).unwrap();
        assert_sound(&shape);
    }
}
