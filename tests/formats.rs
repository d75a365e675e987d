//! The field's file formats (issue 24, item 2): `run --packing-format csv,npy,xyz,gsd` writes
//! each packing in every format asked for, side by side; check, analyze, draw and merge read a
//! folder of any one of them; `polyrsa convert` turns one into another; a resume keeps the
//! formats; bad input is an error naming the flag or the file. The GSD and NPY files are also
//! read by the gsd and numpy Python packages (.ci/run installs them; in CI a missing package
//! fails the test instead of skipping it).

mod common;
use common::{names, polyrsa, run_in, run_into, scratch};

use std::path::Path;
use std::process::Output;

use polyrsa::results::{read_packing_rows, PackingRows};

fn stderr_of(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn stdout_of(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn bits(rows: &PackingRows) -> Vec<[u64; 4]> {
    let times = rows.times.as_ref().expect("times");
    rows.figures
        .iter()
        .zip(times)
        .map(|(f, t)| [f.x.to_bits(), f.y.to_bits(), f.angle.to_bits(), t.to_bits()])
        .collect()
}

fn read(path: &Path) -> PackingRows {
    read_packing_rows(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn results_json(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap()
}

/// Runs `script` with python3 (its arguments after it): None when python3 or `modules` are
/// missing outside CI (the test then says it skipped); in CI (`CI` set, as .ci/run runs) a
/// missing package fails the test, since .ci/run installs them.
fn python(modules: &str, script: &str, args: &[&str]) -> Option<Output> {
    let probe = std::process::Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output();
    let usable = probe.as_ref().is_ok_and(|o| o.status.success());
    if !usable {
        let why = match &probe {
            Ok(o) => stderr_of(o),
            Err(e) => e.to_string(),
        };
        if std::env::var_os("CI").is_some() {
            panic!(
                "python3 cannot import {modules} ({why}); .ci/run installs them: \
                 python3 -m pip install gsd numpy"
            );
        }
        eprintln!(
            "SKIPPED: python3 cannot import {modules} ({}); pip install gsd numpy to run this \
             check (in CI it fails instead)",
            why.trim()
        );
        return None;
    }
    let output = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    Some(output)
}

#[test]
fn every_format_is_written_beside_the_others_and_reads_back_bit_for_bit() {
    let dir = scratch("formats-all");
    run_into(
        &dir,
        &["--world", "8", "--packing-format", "csv,gsd,npy,xyz"],
    );
    assert_eq!(
        names(&dir),
        [
            "packing.csv",
            "packing.gsd",
            "packing.npy",
            "packing.xyz",
            "results.json",
            "series.json"
        ]
    );
    let csv = read(&dir.join("packing.csv"));
    assert!(csv.figures.len() > 20);
    for format in ["npy", "xyz", "gsd"] {
        let other = read(&dir.join(format!("packing.{format}")));
        assert_eq!(
            bits(&other),
            bits(&csv),
            "packing.{format} against packing.csv"
        );
    }
    // results.json's series records them (the thesis's fields untouched)
    let results = results_json(&dir);
    assert_eq!(
        results["series"]["packing_formats"],
        serde_json::json!(["csv", "npy", "xyz", "gsd"])
    );
    assert!(results["runs"][0]["configuration"]["fig_radiuses"].is_array());
    // the default writes csv alone and records nothing new
    let plain = scratch("formats-default");
    run_into(&plain, &["--world", "8"]);
    assert_eq!(
        names(&plain),
        ["packing.csv", "results.json", "series.json"]
    );
    assert!(results_json(&plain)["series"]
        .get("packing_formats")
        .is_none());
    assert!(!std::fs::read_to_string(plain.join("series.json"))
        .unwrap()
        .contains("packing_formats"));
}

#[test]
fn the_npy_file_has_a_version_1_header_for_float64_rows_of_four() {
    let dir = scratch("formats-npy-header");
    run_into(&dir, &["--world", "8", "--packing-format", "npy"]);
    let bytes = std::fs::read(dir.join("packing.npy")).unwrap();
    let rows = read(&dir.join("packing.npy")).figures.len();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00", "magic and version 1.0");
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + header_len) % 64, 0, "the data start 64-byte aligned");
    let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
    assert!(header.contains("'descr': '<f8'"), "{header}");
    assert!(header.contains("'fortran_order': False"), "{header}");
    assert!(
        header.contains(&format!("'shape': ({rows}, 4)")),
        "{header}"
    );
    assert!(header.ends_with('\n'));
    assert_eq!(bytes.len(), 10 + header_len + rows * 4 * 8);
}

#[test]
fn the_gsd_and_npy_files_read_in_python_as_hoomd_and_numpy_expect() {
    let dir = scratch("formats-python");
    run_into(
        &dir,
        &[
            "--world",
            "8x6",
            "--shape",
            "config3",
            "--packing-format",
            "csv,gsd,npy",
        ],
    );
    let script = r#"
import json, math, sys
import numpy as np
import gsd.hoomd
d = sys.argv[1]
run = json.load(open(d + "/results.json"))["runs"][0]["configuration"]
lx = run["cell_num_world_size"][0] * run["cell_size"]
ly = run["cell_num_world_size"][1] * run["cell_size"]
lines = open(d + "/packing.csv").read().split("\n")[1:]
rows = [[float(v) for v in l.split(",")] for l in lines if l]
n = len(rows)
exact = np.array(rows, dtype=np.float64)

a = np.load(d + "/packing.npy")
assert a.dtype == np.float64 and a.shape == (n, 4), (a.dtype, a.shape)
assert np.array_equal(a, exact), "npy != csv"

with gsd.hoomd.open(d + "/packing.gsd", "r") as t:
    assert len(t) == 1, len(t)
    f = t[0]
box = f.configuration.box
assert f.configuration.dimensions == 2, f.configuration.dimensions
assert np.allclose(box, [lx, ly, 0, 0, 0, 0], rtol=1e-7, atol=0), box
assert f.particles.N == n, (f.particles.N, n)
assert list(f.particles.types) == ["A"], f.particles.types
assert (f.particles.typeid == 0).all()
p = f.particles.position
assert p.dtype == np.float32 and p.shape == (n, 3)
assert (p[:, 2] == 0).all()
assert (p[:, 0] >= -lx / 2).all() and (p[:, 0] < lx / 2).all()
assert (p[:, 1] >= -ly / 2).all() and (p[:, 1] < ly / 2).all()
for i, (x, y, angle, time) in enumerate(rows):
    for k, (v, side) in enumerate([(x, lx), (y, ly)]):
        want = v - side / 2
        got = float(p[i, k])
        # float32 of the centred value, or its periodic image where rounding reached L/2
        assert abs(got - want) <= 2e-7 * side or abs(abs(got - want) - side) <= 2e-7 * side, (i, k, got, want)
    q = f.particles.orientation[i]
    want = [math.cos(angle / 2), 0, 0, math.sin(angle / 2)]
    assert np.allclose(q, want, atol=2e-7), (i, q, want)
    assert abs(np.linalg.norm(q) - 1) < 1e-6
shape = f.particles.type_shapes
assert len(shape) == 1 and shape[0]["type"] == "SphereUnion", shape
centers = [[x, y, 0.0] for x, y in run["fig_positions"]]
diameters = [2 * r for r in run["fig_radiuses"]]
assert shape[0]["centers"] == centers, (shape[0]["centers"], centers)
assert shape[0]["diameters"] == diameters, (shape[0]["diameters"], diameters)
assert np.array_equal(f.log["particles/polyrsa/packing"], exact)
print("ok", n)
"#;
    let Some(output) = python("gsd.hoomd, numpy", script, &[dir.to_str().unwrap()]) else {
        return;
    };
    assert!(
        output.status.success() && stdout_of(&output).starts_with("ok"),
        "python: {}{}",
        stdout_of(&output),
        stderr_of(&output)
    );
}

#[test]
fn the_xyz_file_is_extended_xyz_with_the_box_and_named_columns() {
    let dir = scratch("formats-xyz");
    run_into(&dir, &["--world", "8x6", "--packing-format", "xyz,csv"]);
    let text = std::fs::read_to_string(dir.join("packing.xyz")).unwrap();
    let results = results_json(&dir);
    let c = &results["runs"][0]["configuration"];
    let side =
        |k: usize| c["cell_num_world_size"][k].as_f64().unwrap() * c["cell_size"].as_f64().unwrap();
    let mut lines = text.lines();
    let n: usize = lines.next().unwrap().parse().unwrap();
    assert_eq!(n, read(&dir.join("packing.csv")).figures.len());
    let comment = lines.next().unwrap();
    assert!(
        comment.contains(&format!(
            "Lattice=\"{} 0 0 0 {} 0 0 0 0\"",
            side(0),
            side(1)
        )),
        "{comment}"
    );
    assert!(
        comment.contains("Properties=species:S:1:pos:R:3:orientation:R:4:angle:R:1:time:R:1"),
        "{comment}"
    );
    assert!(comment.contains("pbc=\"T T F\""), "{comment}");
    let row: Vec<&str> = lines.next().unwrap().split_whitespace().collect();
    assert_eq!(row.len(), 10, "{row:?}");
    assert_eq!((row[0], row[3], row[4], row[5]), ("A", "0", "0", "0"));
    let angle: f64 = row[8].parse().unwrap();
    let (qz, qw): (f64, f64) = (row[6].parse().unwrap(), row[7].parse().unwrap());
    assert!((qz - (angle / 2.0).sin()).abs() < 1e-15 && (qw - (angle / 2.0).cos()).abs() < 1e-15);
}

/// check, analyze and draw on a folder holding only one format, and the same numbers as from
/// the csv of the same series.
#[test]
fn check_analyze_and_draw_read_a_folder_of_npy_or_gsd_or_xyz_alone() {
    let csv = scratch("formats-alone-csv");
    let series = ["--world", "7", "--collectors", "3", "--seed", "4"];
    run_into(&csv, &series);
    let analysed = |dir: &Path| {
        let output = polyrsa(&["analyze", dir.to_str().unwrap(), "--json", "--no-pictures"]);
        assert!(output.status.success(), "{}", stderr_of(&output));
        let mut json: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        // the folders' names differ; the numbers must not
        json.as_object_mut().unwrap().remove("folders");
        json.as_object_mut().unwrap().remove("inputs");
        json
    };
    let reference = analysed(&csv);
    for format in ["npy", "gsd", "xyz"] {
        let dir = scratch(&format!("formats-alone-{format}"));
        let mut args = series.to_vec();
        args.extend(["--packing-format", format]);
        run_into(&dir, &args);
        let files: Vec<String> = names(&dir)
            .into_iter()
            .filter(|n| n.starts_with("packing"))
            .collect();
        assert_eq!(
            files,
            (4..7)
                .map(|s| format!("packing_{s}.{format}"))
                .collect::<Vec<_>>()
        );
        let check = polyrsa(&["check", dir.to_str().unwrap()]);
        assert!(
            check.status.success(),
            "check {format}: {}{}",
            stdout_of(&check),
            stderr_of(&check)
        );
        assert!(
            stdout_of(&check).contains("3 packings checked: all passed"),
            "{}",
            stdout_of(&check)
        );
        assert_eq!(analysed(&dir), reference, "analyze of the {format} folder");
        let draw = polyrsa(&[
            "draw",
            dir.to_str().unwrap(),
            "--format",
            "png",
            "--seed",
            "5",
        ]);
        assert!(draw.status.success(), "{}", stderr_of(&draw));
        assert!(dir.join("pictures/packing_5.png").is_file());
    }
}

/// Shards written as npy and gsd merge into the folder one run with those formats writes, byte
/// for byte, and the merged folder checks.
#[test]
fn merge_keeps_every_format_present() {
    let formats = ["--packing-format", "npy,gsd"];
    let series = ["--world", "6", "--collectors", "4", "--seed", "2"];
    let whole = scratch("formats-merge-whole");
    let mut args = series.to_vec();
    args.extend(formats);
    run_into(&whole, &args);
    let shards: Vec<_> = (1..=2)
        .map(|i| {
            let dir = scratch(&format!("formats-merge-shard{i}"));
            let shard = format!("{i}/2");
            let mut args = args.clone();
            args.extend(["--shard", shard.as_str()]);
            run_into(&dir, &args);
            dir
        })
        .collect();
    let merged = scratch("formats-merge-out");
    let output = polyrsa(&[
        "merge",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let packings = |dir: &Path| -> Vec<String> {
        names(dir)
            .into_iter()
            .filter(|n| n.starts_with("packing"))
            .collect()
    };
    assert_eq!(packings(&merged), packings(&whole));
    assert_eq!(packings(&merged).len(), 8);
    for name in packings(&whole) {
        assert_eq!(
            std::fs::read(merged.join(&name)).unwrap(),
            std::fs::read(whole.join(&name)).unwrap(),
            "{name}"
        );
    }
    assert_eq!(
        results_json(&merged)["series"]["packing_formats"],
        serde_json::json!(["npy", "gsd"])
    );
    let check = polyrsa(&["check", merged.to_str().unwrap()]);
    assert!(check.status.success(), "{}", stdout_of(&check));

    // a damaged gsd in a shard is refused, naming it, and nothing is merged
    let damaged = shards[1].join("packing_5.gsd");
    let bytes = std::fs::read(&damaged).unwrap();
    std::fs::write(&damaged, &bytes[..bytes.len() / 2]).unwrap();
    let again = scratch("formats-merge-damaged");
    let output = polyrsa(&[
        "merge",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2), "{}", stderr_of(&output));
    assert!(
        stderr_of(&output).contains("packing_5.gsd"),
        "{}",
        stderr_of(&output)
    );
    assert!(!again.exists() || names(&again).is_empty());
}

#[test]
fn convert_round_trips_every_format_to_the_same_csv() {
    let dir = scratch("formats-convert");
    run_into(&dir, &["--world", "8", "--shape", "fibrinogen"]);
    let csv = dir.join("packing.csv");
    let original = std::fs::read(&csv).unwrap();
    let path = |name: &str| dir.join(name);
    let convert = |from: &Path, to: &Path| {
        let output = polyrsa(&["convert", from.to_str().unwrap(), to.to_str().unwrap()]);
        assert!(output.status.success(), "{}", stderr_of(&output));
        output
    };
    for format in ["npy", "xyz", "gsd"] {
        let other = path(&format!("c.{format}"));
        let said = convert(&csv, &other);
        assert!(stdout_of(&said).contains("wrote"), "{}", stdout_of(&said));
        let back = path(&format!("back-{format}.csv"));
        convert(&other, &back);
        assert_eq!(
            std::fs::read(&back).unwrap(),
            original,
            "csv -> {format} -> csv"
        );
    }
    // and between the other formats
    convert(&path("c.gsd"), &path("d.npy"));
    assert_eq!(
        std::fs::read(path("d.npy")).unwrap(),
        std::fs::read(path("c.npy")).unwrap()
    );
    convert(&path("c.npy"), &path("d.xyz"));
    assert_eq!(
        std::fs::read(path("d.xyz")).unwrap(),
        std::fs::read(path("c.xyz")).unwrap()
    );
    convert(&path("c.xyz"), &path("d.gsd"));
    assert_eq!(
        std::fs::read(path("d.gsd")).unwrap(),
        std::fs::read(path("c.gsd")).unwrap()
    );
    // the same bytes as run writes
    let run = scratch("formats-convert-run");
    run_into(
        &run,
        &[
            "--world",
            "8",
            "--shape",
            "fibrinogen",
            "--packing-format",
            "gsd,xyz",
        ],
    );
    assert_eq!(
        std::fs::read(run.join("packing.gsd")).unwrap(),
        std::fs::read(path("c.gsd")).unwrap()
    );
    assert_eq!(
        std::fs::read(run.join("packing.xyz")).unwrap(),
        std::fs::read(path("c.xyz")).unwrap()
    );
}

#[test]
fn convert_refuses_bad_input_naming_the_file_and_never_overwrites() {
    let dir = scratch("formats-convert-bad");
    run_into(&dir, &["--world", "6"]);
    let p = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let refused = |args: &[&str], names: &str| {
        let mut all = vec!["convert"];
        all.extend_from_slice(args);
        let output = polyrsa(&all);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(names), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    };
    refused(&[&p("packing.csv"), &p("out.txt")], "out.txt");
    refused(&[&p("missing.csv"), &p("out.npy")], "missing.csv");
    refused(&[&p("packing.csv"), &p("packing.csv")], "packing.csv");
    // an existing OUT stays as it was without --force
    std::fs::write(dir.join("mine.npy"), b"my data").unwrap();
    refused(&[&p("packing.csv"), &p("mine.npy")], "--force");
    assert_eq!(std::fs::read(dir.join("mine.npy")).unwrap(), b"my data");
    let forced = polyrsa(&["convert", &p("packing.csv"), &p("mine.npy"), "--force"]);
    assert!(forced.status.success(), "{}", stderr_of(&forced));
    // gsd and xyz need the run's results.json: a lone file is refused, naming where it looked
    let lone = scratch("formats-convert-lone");
    std::fs::create_dir_all(&lone).unwrap();
    std::fs::copy(dir.join("packing.csv"), lone.join("packing.csv")).unwrap();
    let lone_csv = lone.join("packing.csv");
    let lone_results = lone.join("results.json");
    for out in ["p.gsd", "p.xyz"] {
        refused(
            &[lone_csv.to_str().unwrap(), lone.join(out).to_str().unwrap()],
            lone_results.to_str().unwrap(),
        );
    }
    // ... and goes with --results
    let given = polyrsa(&[
        "convert",
        lone_csv.to_str().unwrap(),
        lone.join("p.gsd").to_str().unwrap(),
        "--results",
        &p("results.json"),
    ]);
    assert!(given.status.success(), "{}", stderr_of(&given));
    // npy needs none
    let npy = polyrsa(&[
        "convert",
        lone_csv.to_str().unwrap(),
        lone.join("p.npy").to_str().unwrap(),
    ]);
    assert!(npy.status.success(), "{}", stderr_of(&npy));
    // files that do not parse
    let good_gsd = lone.join("p.gsd");
    let gsd = std::fs::read(&good_gsd).unwrap();
    let mut damaged = gsd.clone();
    // the first index entry's chunk name id, far past the names there are
    damaged[256 + 28] = 0xff;
    damaged[256 + 29] = 0xff;
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("text.gsd", b"not a gsd file at all".to_vec()),
        ("cut.gsd", gsd[..gsd.len() / 3].to_vec()),
        ("index.gsd", damaged),
        ("text.npy", b"x,y,angle,time\n1,2,3,4\n".to_vec()),
        (
            "cut.npy",
            std::fs::read(lone.join("p.npy")).unwrap()[..200].to_vec(),
        ),
        (
            "short.xyz",
            b"3\nProperties=species:S:1:pos:R:3\nA 1 2 0\n".to_vec(),
        ),
        ("word.xyz", b"two\n\n".to_vec()),
        ("bad.csv", b"x,y,angle,time\n1,2,three,4\n".to_vec()),
        // no header, or another table's (read as packings of 0 and of 1 row before 2026-12-18)
        ("empty.csv", Vec::new()),
        ("other.csv", b"a,b,c\n1,2,3\n".to_vec()),
        // a number the header does not name (accepted and dropped before 2026-12-18)
        (
            "extra.csv",
            b"x,y,angle,time\n1,2,3,4\n1,2,3,4,5\n".to_vec(),
        ),
    ];
    for (name, bytes) in cases {
        std::fs::write(lone.join(name), &bytes).unwrap();
        refused(
            &[
                lone.join(name).to_str().unwrap(),
                lone.join("o.npy").to_str().unwrap(),
            ],
            name,
        );
        assert!(!lone.join("o.npy").exists());
        // the input is never touched
        assert_eq!(std::fs::read(lone.join(name)).unwrap(), bytes);
    }
}

#[test]
fn a_resume_keeps_the_formats_and_ends_with_the_uninterrupted_files() {
    let args = ["--world", "9", "--seed", "3", "--packing-format", "npy,gsd"];
    let whole = scratch("formats-resume-whole");
    run_into(&whole, &args);
    let dir = scratch("formats-resume");
    let mut stopped = args.to_vec();
    stopped.extend(["--max-iterations", "2"]);
    run_into(&dir, &stopped);
    assert!(dir.join("state.bin").exists());
    assert!(dir.join("packing.npy").exists() && dir.join("packing.gsd").exists());
    // the formats are the run's own: --packing-format with --resume is refused
    let refused = polyrsa(&[
        "run",
        "--resume",
        dir.to_str().unwrap(),
        "--packing-format",
        "csv",
    ]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr_of(&refused));
    assert!(stderr_of(&refused).contains("--packing-format"));
    let resumed = polyrsa(&["run", "--resume", dir.to_str().unwrap(), "--quiet"]);
    assert!(resumed.status.success(), "{}", stderr_of(&resumed));
    assert_eq!(
        names(&dir),
        ["packing.gsd", "packing.npy", "results.json", "series.json"]
    );
    for name in ["packing.npy", "packing.gsd"] {
        assert_eq!(
            std::fs::read(dir.join(name)).unwrap(),
            std::fs::read(whole.join(name)).unwrap(),
            "{name}"
        );
    }
    assert_eq!(
        results_json(&dir)["series"]["packing_formats"],
        serde_json::json!(["npy", "gsd"])
    );
}

#[test]
fn a_folder_holding_packings_of_any_format_is_a_run_and_force_removes_only_those() {
    let dir = scratch("formats-force");
    run_into(&dir, &["--world", "6", "--packing-format", "xyz"]);
    std::fs::write(dir.join("notes.npy"), b"mine").unwrap();
    let refused = run_in(&dir, &["--world", "6"]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr_of(&refused));
    assert!(
        stderr_of(&refused).contains("packing.xyz"),
        "{}",
        stderr_of(&refused)
    );
    let forced = run_in(&dir, &["--world", "6", "--force"]);
    assert!(forced.status.success(), "{}", stderr_of(&forced));
    assert_eq!(
        names(&dir),
        ["notes.npy", "packing.csv", "results.json", "series.json"]
    );
    // a packing file of any format without its record is never overwritten by a resume
    let lost = scratch("formats-lost-record");
    run_into(
        &lost,
        &[
            "--world",
            "9",
            "--packing-format",
            "gsd",
            "--max-iterations",
            "1",
        ],
    );
    std::fs::remove_file(lost.join("results.json")).unwrap();
    std::fs::remove_file(lost.join("state.bin")).unwrap();
    let resumed = polyrsa(&["run", "--resume", lost.to_str().unwrap()]);
    assert_eq!(resumed.status.code(), Some(2), "{}", stderr_of(&resumed));
    assert!(
        stderr_of(&resumed).contains("packing.gsd"),
        "{}",
        stderr_of(&resumed)
    );
}

#[test]
fn an_unknown_format_is_refused_naming_the_flag() {
    let dir = scratch("formats-unknown");
    for list in ["csv,parquet", "", "csv,,npy"] {
        let output = run_in(&dir, &["--world", "6", "--packing-format", list]);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{list:?}: {}",
            stderr_of(&output)
        );
        assert!(
            stderr_of(&output).contains("--packing-format"),
            "{list:?}: {}",
            stderr_of(&output)
        );
        assert!(!dir.exists(), "a refused run leaves no folder");
    }
    // the same format twice is one file
    run_into(&dir, &["--world", "6", "--packing-format", "npy,npy,csv"]);
    assert_eq!(
        names(&dir),
        ["packing.csv", "packing.npy", "results.json", "series.json"]
    );
}

#[test]
fn a_run_whose_csv_would_pass_a_gigabyte_says_so_once_naming_npy() {
    // 40x40 cells of side 100: about 1.7e7 dimers at saturation, about 1.3 GB of csv (stopped
    // at once: the note comes before any work)
    let dir = scratch("formats-large");
    let big = [
        "--world",
        "40",
        "--cell-size",
        "100",
        "--max-seconds",
        "0.001",
    ];
    let output = run_in(&dir, &big);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let stderr = stderr_of(&output);
    assert_eq!(
        stderr.matches("packing.csv will be about").count(),
        1,
        "{stderr}"
    );
    assert!(stderr.contains("--packing-format npy"), "{stderr}");
    assert!(stderr.contains("GB"), "{stderr}");
    // not for npy alone, nor for a small world
    let npy = scratch("formats-large-npy");
    let mut args = big.to_vec();
    args.extend(["--packing-format", "npy"]);
    let output = run_in(&npy, &args);
    assert!(!stderr_of(&output).contains("GB"), "{}", stderr_of(&output));
    let small = scratch("formats-small");
    let output = run_in(&small, &["--world", "6"]);
    assert!(!stderr_of(&output).contains("GB"), "{}", stderr_of(&output));
}

#[test]
fn the_help_explains_the_flag_and_the_subcommand() {
    let run = stdout_of(&polyrsa(&["run", "--help"]));
    for word in [
        "--packing-format",
        "csv",
        "npy",
        "xyz",
        "gsd",
        "SphereUnion",
    ] {
        assert!(run.contains(word), "run --help lacks {word}: {run}");
    }
    let convert = stdout_of(&polyrsa(&["convert", "--help"]));
    for word in ["IN", "OUT", "--results", "--force", ".gsd", "results.json"] {
        assert!(
            convert.contains(word),
            "convert --help lacks {word}: {convert}"
        );
    }
}

/// A packing stopped before its first iteration has no rows: every format writes it and reads
/// it back as empty, times included.
#[test]
fn an_empty_packing_round_trips_in_every_format() {
    let dir = scratch("formats-empty");
    let output = run_in(
        &dir,
        &[
            "--world",
            "6",
            "--max-seconds",
            "0.0001",
            "--packing-format",
            "csv,npy,xyz,gsd",
        ],
    );
    assert!(output.status.success(), "{}", stderr_of(&output));
    let csv = std::fs::read(dir.join("packing.csv")).unwrap();
    assert_eq!(csv, b"x,y,angle,time\n");
    for format in ["npy", "xyz", "gsd"] {
        let rows = read(&dir.join(format!("packing.{format}")));
        assert!(rows.figures.is_empty(), "{format}");
        assert_eq!(rows.times.as_deref(), Some(&[][..]), "{format}: no times");
        let back = dir.join(format!("back-{format}.csv"));
        let done = polyrsa(&[
            "convert",
            dir.join(format!("packing.{format}")).to_str().unwrap(),
            back.to_str().unwrap(),
        ]);
        assert!(done.status.success(), "{}", stderr_of(&done));
        assert_eq!(std::fs::read(&back).unwrap(), csv, "{format}");
    }
}

/// A run that wrote several formats is checked in each of them (each file may be damaged on
/// its own): one packing, two files; a damaged npy beside a good csv fails, naming the npy.
#[test]
fn check_reads_every_format_a_run_wrote() {
    let dir = scratch("formats-check-both");
    run_into(&dir, &["--world", "9", "--packing-format", "csv,npy"]);
    let check = polyrsa(&["check", dir.to_str().unwrap()]);
    assert!(check.status.success(), "{}", stdout_of(&check));
    let stdout = stdout_of(&check);
    assert!(
        stdout.contains("packing.csv")
            && stdout.contains("packing.npy")
            && stdout.contains("1 packing (2 files) checked: all passed"),
        "{stdout}"
    );
    let npy = dir.join("packing.npy");
    let bytes = std::fs::read(&npy).unwrap();
    std::fs::write(&npy, &bytes[..bytes.len() - 8]).unwrap();
    let check = polyrsa(&["check", dir.to_str().unwrap()]);
    assert_eq!(check.status.code(), Some(1), "{}", stdout_of(&check));
    let stdout = stdout_of(&check);
    assert!(
        stdout.contains("packing.npy: cannot be checked")
            && stdout.contains("1 packing (2 files) checked: 0 passed, 1 FAILED"),
        "{stdout}"
    );
}
