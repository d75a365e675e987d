//! `polyrsa bench shapes` (issue 27's table): a row per shape with its time and voxels per
//! shape against the thesis's dimer, the world chosen per shape; bad shape lists are usage
//! errors naming the flag.

mod common;
use common::{polyrsa, scratch};

fn stderr_of(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn bench_shapes_writes_a_row_per_shape_with_time_and_voxels_per_shape() {
    let dir = scratch("bench-shapes");
    let target = 200;
    let output = polyrsa(&[
        "bench",
        "shapes",
        "--backend",
        "cpu",
        "--trials",
        "1",
        "--target",
        &target.to_string(),
        "--shapes",
        "disk,dimer_x05,config3",
        "--polydisk",
        "chain3=3 xy -0.2 0 0.1 0 0 0.1 0.2 0 0.1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let table = std::fs::read_to_string(dir.join("results_shapes.csv")).unwrap();
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let names: Vec<&str> = rows.iter().map(|r| r[column("shape")]).collect();
    assert_eq!(names, ["disk", "dimer_x05", "config3", "chain3"]);
    let disks: Vec<&str> = rows.iter().map(|r| r[column("disks")]).collect();
    assert_eq!(disks, ["1", "2", "4", "3"]);
    for row in &rows {
        let number = |name: &str| row[column(name)].parse::<f64>().unwrap();
        let shapes = number("shapes");
        // the world is chosen for the target at the lowest builtin coverage
        assert!(
            shapes >= 0.8 * target as f64 && shapes <= 2.5 * target as f64,
            "{row:?}"
        );
        assert_eq!(row[column("verified")], "true", "{row:?}");
        let per_shape = number("us_per_shape");
        assert!((per_shape - number("seconds") * 1e6 / shapes).abs() <= 1e-3 * per_shape);
        // every voxel that existed was live after some iteration, and the first holds a cell each
        let world = number("world");
        assert!(number("peak_voxels") >= 1.0);
        assert!(number("voxel_iterations_per_shape") * shapes >= world * world);
        assert!(number("peak_voxels_per_shape") <= number("voxel_iterations_per_shape"));
    }
    // the dimer is the reference: its ratio is 1
    assert_eq!(rows[1][column("us_per_shape_over_dimer")], "1.000");
}

#[test]
fn bench_shapes_refuses_unknown_shapes_and_bad_polydisks_naming_the_flag() {
    let dir = scratch("bench-shapes-bad");
    for (extra, flag) in [
        (&["--shapes", "disk,nonesuch"][..], "--shapes"),
        (&["--polydisk", "2 xy 0 0 1 1 0 1"][..], "--polydisk"),
        (&["--polydisk", "bad=2 xy 0 0"][..], "--polydisk bad"),
        // a name that is empty, would break results_shapes.csv's fields, or comes twice
        (
            &["--polydisk", "=2 xy -0.25 0 0.25 0.25 0 0.25"][..],
            "NAME must be",
        ),
        (
            &["--polydisk", "a,b=2 xy -0.25 0 0.25 0.25 0 0.25"][..],
            "NAME must be",
        ),
        (
            &["--shapes", "dimer_x05,dimer_x05"][..],
            "dimer_x05 is named twice",
        ),
        (
            &[
                "--shapes",
                "disk",
                "--polydisk",
                "disk=2 xy -0.25 0 0.25 0.25 0 0.25",
            ][..],
            "disk is named twice",
        ),
        (&["--target", "0"][..], "--target"),
    ] {
        let mut args = vec!["bench", "shapes", "--backend", "cpu"];
        args.extend_from_slice(extra);
        args.extend(["--out", dir.to_str().unwrap()]);
        let output = polyrsa(&args);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{extra:?}: {}",
            stderr_of(&output)
        );
        assert!(
            stderr_of(&output).contains(flag),
            "{extra:?}: {}",
            stderr_of(&output)
        );
        assert!(!dir.exists(), "{extra:?}: nothing is written");
    }
}

/// `polyrsa bench series` (issue 23): a row per world and --at-once setting, the packing time
/// apart from writing files, every packing of the series checked from its file (each series'
/// folder holds what `run` writes: one packing file per seed); the same packings whatever
/// --at-once; bad values are usage errors naming the flag.
#[test]
fn bench_series_writes_a_row_per_world_and_setting_with_every_packing_checked() {
    let dir = scratch("bench-series");
    let output = polyrsa(&[
        "bench",
        "series",
        "--backend",
        "cpu",
        "--trials",
        "1",
        "--worlds",
        "8,16",
        "--cells-per-series",
        "768",
        "--at-once",
        "1,2,auto",
        "--probes",
        "500",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let table = std::fs::read_to_string(dir.join("results_series.csv")).unwrap();
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let keys: Vec<(&str, &str, &str, &str)> = rows
        .iter()
        .map(|r| {
            (
                r[column("world")],
                r[column("at_once")],
                r[column("side_by_side")],
                r[column("collectors")],
            )
        })
        .collect();
    // 768 cells: 12 packings of 8^2, 3 of 16^2; auto is 1 on the CPU
    assert_eq!(
        keys,
        [
            ("8", "1", "1", "12"),
            ("8", "2", "2", "12"),
            ("8", "auto", "1", "12"),
            ("16", "1", "1", "3"),
            ("16", "2", "2", "3"),
            ("16", "auto", "1", "3")
        ]
    );
    for row in &rows {
        assert_eq!(row[column("verified")], "true", "{row:?}");
        // two at once on the CPU are lanes of one device, which make fewer device operations
        // than the packings ask for
        let lanes = row[column("side_by_side")] != "1";
        assert_eq!(row[column("lanes")], lanes.to_string(), "{row:?}");
        if lanes {
            let asked: u64 = row[column("operations_asked")].parse().unwrap();
            let made: u64 = row[column("operations_made")].parse().unwrap();
            assert!(made < asked, "{row:?}");
        } else {
            assert_eq!(row[column("operations_asked")], "", "{row:?}");
        }
        let packing: f64 = row[column("packing_seconds")].parse().unwrap();
        let files: f64 = row[column("files_seconds")].parse().unwrap();
        let total: f64 = row[column("total_seconds")].parse().unwrap();
        let shapes: f64 = row[column("shapes")].parse().unwrap();
        assert!(packing > 0.0 && files > 0.0 && total >= packing, "{row:?}");
        let per_second: f64 = row[column("shapes_per_second")].parse().unwrap();
        assert!(
            (per_second * packing / shapes - 1.0).abs() < 1e-9,
            "{row:?}"
        );
    }
    for seed in 0..12 {
        let name = format!("packing_{seed}.csv");
        let one = std::fs::read(dir.join("series-8-1").join(&name)).unwrap();
        let two = std::fs::read(dir.join("series-8-2").join(&name)).unwrap();
        assert!(
            one == two,
            "{name}: one at a time and two side by side differ"
        );
    }
    for (flag, value, says) in [
        ("--at-once", "0", "--at-once"),
        ("--at-once", "some", "--at-once"),
        ("--cells-per-series", "0", "--cells-per-series"),
        ("--worlds", "0", "--worlds"),
    ] {
        let output = polyrsa(&[
            "bench",
            "series",
            "--backend",
            "cpu",
            flag,
            value,
            "--out",
            dir.join("refused").to_str().unwrap(),
        ]);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{flag} {value}: {stderr}");
        assert!(stderr.contains(says), "{flag} {value}: {stderr}");
    }
}
