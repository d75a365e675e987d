//! `polyrsa check`'s exact saturation test (issue 26 item 8) and its refusal of a damaged
//! geometry or of rows outside the world (item 10), end to end through the binary.

mod common;
use common::{overlap_depth, polyrsa, run_into, scratch};

use std::path::Path;

use polyrsa::{Figure, Shape};

/// A scratch folder removed when the test ends, also when it fails (common::Scratch).
struct Folder(common::Scratch);

impl Folder {
    fn new(name: &str) -> Folder {
        Folder(scratch(name))
    }
    fn arg(&self) -> &str {
        self.0.to_str().unwrap()
    }
}

fn stdout_of(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn stderr_of(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn results_of(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap()
}

fn write_results(dir: &Path, json: &serde_json::Value) {
    std::fs::write(
        dir.join("results.json"),
        serde_json::to_string_pretty(json).unwrap(),
    )
    .unwrap();
}

fn figures_of(dir: &Path) -> Vec<Figure> {
    std::fs::read_to_string(dir.join("packing.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            Figure {
                x: v[0],
                y: v[1],
                angle: v[2],
            }
        })
        .collect()
}

fn world_of(dir: &Path) -> (f64, f64) {
    let c = &results_of(dir)["runs"][0]["configuration"];
    let cell = c["cell_size"].as_f64().unwrap();
    let cells = |k: usize| c["cell_num_world_size"][k].as_f64().unwrap();
    (cells(0) * cell, cells(1) * cell)
}

/// Deletes the last row of packing.csv and fixes the count and the density in results.json to
/// match, as a damaged file that checks cannot tell from its counts would be. Returns the
/// figure removed.
fn remove_last_figure(dir: &Path) -> Figure {
    let path = dir.join("packing.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let removed = figures_of(dir).pop().unwrap();
    lines.pop();
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let mut json = results_of(dir);
    let run = &mut json["runs"][0];
    let area = run["configuration"]["fig_area"].as_f64().unwrap();
    let (wx, wy) = world_of(dir);
    let count = run["summary"]["fig_num"].as_u64().unwrap() - 1;
    run["summary"]["fig_num"] = count.into();
    run["summary"]["density"] = (count as f64 * area / (wx * wy)).into();
    write_results(dir, &json);
    removed
}

/// The free position a failed exact test names: "free position x=X, y=Y, angle=A".
fn free_position(stdout: &str) -> Figure {
    let line = stdout
        .lines()
        .find(|l| l.contains("free position"))
        .unwrap_or_else(|| panic!("no free position named: {stdout}"));
    let value = |key: &str| -> f64 {
        let rest = &line[line.find(key).unwrap() + key.len()..];
        rest.split([',', ':'])
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    };
    Figure {
        x: value("x="),
        y: value("y="),
        angle: value("angle="),
    }
}

/// The deepest overlap of a figure at `trial` with any of `figures`, by brute force (every
/// figure, every disk pair, the tests' own geometry).
fn deepest_overlap(shape: &Shape, world: (f64, f64), figures: &[Figure], trial: &Figure) -> f64 {
    figures
        .iter()
        .map(|f| overlap_depth(shape, world, trial, f))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The cases: a disk, a dimer, a shape of six disks, each in a small world.
const CASES: [(&str, &str); 3] = [("disk", "12"), ("dimer_x05", "12"), ("config6", "10")];

#[test]
fn saturated_packings_pass_the_exact_check() {
    for (shape, world) in CASES {
        let dir = Folder::new(&format!("exact-ok-{shape}"));
        run_into(&dir.0, &["--world", world, "--shape", shape]);
        let check = polyrsa(&["check", dir.arg(), "--exact", "--probes", "1000"]);
        let stdout = stdout_of(&check);
        assert!(check.status.success(), "{shape}: {stdout}");
        assert!(
            stdout.contains("exact: saturated")
                && stdout.contains("saturated, a proof")
                && stdout.contains("voxels tested"),
            "{shape}: {stdout}"
        );
    }
}

/// The case: one figure gone, the counts fixed. The probe misses the hole; the exact
/// test names a position that a brute-force test finds free of every remaining figure, and
/// inside the removed one (the packing was saturated with it).
#[test]
fn one_missing_figure_fails_the_exact_check_and_not_the_probe() {
    for (shape, world) in CASES {
        let dir = Folder::new(&format!("exact-hole-{shape}"));
        run_into(&dir.0, &["--world", world, "--shape", shape]);
        let removed = remove_last_figure(&dir.0);
        let probe = polyrsa(&["check", dir.arg(), "--no-exact", "--probes", "200000"]);
        assert!(
            probe.status.success(),
            "{shape}: the probe caught the hole, so this case shows nothing: {}",
            stdout_of(&probe)
        );
        // the default check runs the exact test on a packing this small
        let check = polyrsa(&["check", dir.arg()]);
        let stdout = stdout_of(&check);
        assert_eq!(check.status.code(), Some(1), "{shape}: {stdout}");
        assert!(
            stdout.contains("exact: NOT saturated") && stdout.contains("FAILED"),
            "{shape}: {stdout}"
        );
        let free = free_position(&stdout);
        let shape_model = Shape::builtin(shape).unwrap();
        let world_size = world_of(&dir.0);
        let figures = figures_of(&dir.0);
        let depth = deepest_overlap(&shape_model, world_size, &figures, &free);
        assert!(
            depth < 0.0,
            "{shape}: the reported position {free:?} overlaps a figure (depth {depth})"
        );
        assert!(
            overlap_depth(&shape_model, world_size, &free, &removed) > 0.0,
            "{shape}: the free position {free:?} is not where the removed figure was"
        );
    }
}

#[test]
fn an_unsaturated_packing_fails_the_exact_check() {
    let dir = Folder::new("exact-unsaturated");
    run_into(&dir.0, &["--world", "15", "--max-iterations", "2"]);
    let shape = Shape::builtin("dimer_x05").unwrap();
    // honestly claimed unsaturated: the exact test finds a free position, and the check, whose
    // claims all hold, passes
    let check = polyrsa(&["check", dir.arg(), "--probes", "1000"]);
    let stdout = stdout_of(&check);
    assert!(check.status.success(), "{stdout}");
    assert!(stdout.contains("exact: NOT saturated"), "{stdout}");
    let free = free_position(&stdout);
    let depth = deepest_overlap(&shape, world_of(&dir.0), &figures_of(&dir.0), &free);
    assert!(depth < 0.0, "{free:?} overlaps a figure (depth {depth})");
    // claimed saturated, it fails
    let mut json = results_of(&dir.0);
    json["runs"][0]["summary"]["saturated"] = true.into();
    write_results(&dir.0, &json);
    let check = polyrsa(&["check", dir.arg(), "--probes", "1000"]);
    let stdout = stdout_of(&check);
    assert_eq!(check.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("exact: NOT saturated"), "{stdout}");
}

/// A budget too small to finish is "undecided", never "saturated": with --exact the check
/// fails; in the default mode the probe's verdict stands and the line says so.
#[test]
fn an_exhausted_budget_is_undecided() {
    let dir = Folder::new("exact-budget");
    run_into(&dir.0, &["--world", "12"]);
    let forced = polyrsa(&[
        "check",
        dir.arg(),
        "--exact",
        "--exact-voxels",
        "50",
        "--probes",
        "1000",
    ]);
    let stdout = stdout_of(&forced);
    assert_eq!(forced.status.code(), Some(1), "{stdout}");
    assert!(
        stdout.contains("exact: undecided") && !stdout.contains("exact: saturated"),
        "{stdout}"
    );
    let auto = polyrsa(&[
        "check",
        dir.arg(),
        "--exact-voxels",
        "50",
        "--probes",
        "1000",
    ]);
    let stdout = stdout_of(&auto);
    assert!(auto.status.success(), "{stdout}");
    assert!(stdout.contains("exact: undecided"), "{stdout}");
    let both = polyrsa(&["check", dir.arg(), "--exact", "--no-exact"]);
    assert_eq!(both.status.code(), Some(2), "{}", stderr_of(&both));
}

/// An f32 run's figures are kept apart by its overlap margin; the exact test asks a free
/// position to clear every figure by the same clearance as the probe, and passes the packing.
#[test]
fn an_f32_packing_passes_the_exact_check_with_its_clearance() {
    let dir = Folder::new("exact-f32");
    run_into(&dir.0, &["--world", "12", "--precision", "f32"]);
    let check = polyrsa(&["check", dir.arg(), "--exact", "--probes", "1000"]);
    let stdout = stdout_of(&check);
    assert!(check.status.success(), "{stdout}");
    assert!(
        stdout.contains("exact: saturated") && stdout.contains("clearance"),
        "{stdout}"
    );
}

/// A damaged cell size is refused with exit 2 naming the field (it crashed with 134 and 101).
#[test]
fn a_bad_geometry_in_results_json_exits_2_naming_the_field() {
    let dir = Folder::new("exact-geometry");
    run_into(&dir.0, &["--world", "10"]);
    let original = results_of(&dir.0);
    for value in [
        serde_json::json!(10000.0),
        serde_json::json!(1e200),
        serde_json::json!(0.1),
        serde_json::json!(-1.0),
        serde_json::json!(0.0),
    ] {
        let mut json = original.clone();
        json["runs"][0]["configuration"]["cell_size"] = value.clone();
        write_results(&dir.0, &json);
        let check = polyrsa(&["check", dir.arg(), "--probes", "1000"]);
        assert_eq!(
            check.status.code(),
            Some(2),
            "cell_size {value}: {}{}",
            stdout_of(&check),
            stderr_of(&check)
        );
        assert!(
            stderr_of(&check).contains("cell_size"),
            "cell_size {value}: {}",
            stderr_of(&check)
        );
    }
    // a world size changed alone also breaks the record's own density
    let mut json = original.clone();
    json["runs"][0]["configuration"]["cell_num_world_size"] = serde_json::json!([4000, 4000]);
    write_results(&dir.0, &json);
    let check = polyrsa(&["check", dir.arg(), "--probes", "1000"]);
    assert_eq!(check.status.code(), Some(2), "{}", stderr_of(&check));
    assert!(stderr_of(&check).contains("cell_num_world_size"));
    // and the untouched file still passes: the refusals above are the damage, not the check
    write_results(&dir.0, &original);
    let check = polyrsa(&["check", dir.arg(), "--probes", "1000"]);
    assert!(check.status.success(), "{}", stdout_of(&check));
}

/// A row whose centre lies outside the world is a fault of the packing: exit 1, the row named.
#[test]
fn a_row_outside_the_world_fails_naming_the_row() {
    let dir = Folder::new("exact-outside");
    run_into(&dir.0, &["--world", "10"]);
    let (wx, wy) = world_of(&dir.0);
    let path = dir.0.join("packing.csv");
    let original = std::fs::read_to_string(&path).unwrap();
    for (row, x, y) in [
        (3, -0.5, None),
        (5, wx + 2.0, None),
        (2, 1.0, Some(wy * 3.0)),
    ] {
        let mut lines: Vec<String> = original.lines().map(str::to_string).collect();
        let mut fields: Vec<String> = lines[row].split(',').map(str::to_string).collect();
        fields[0] = x.to_string();
        if let Some(y) = y {
            fields[1] = y.to_string();
        }
        lines[row] = fields.join(",");
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        let check = polyrsa(&["check", dir.arg(), "--probes", "1000"]);
        let stdout = stdout_of(&check);
        assert_eq!(check.status.code(), Some(1), "row {row}: {stdout}");
        assert!(
            stdout.contains("OUTSIDE the world") && stdout.contains(&format!("row {row} of")),
            "row {row}: {stdout}"
        );
    }
}
