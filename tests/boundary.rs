//! `--boundary periodic|free|wall` (issue 25): the kernels' edge rules (a shape just inside and
//! just outside a wall, corners, voxels straddling the edge, no minimum image for a free box), in
//! both builds; packings of a free and a walled box on every backend, both pipelines and both
//! precisions, saturated by `polyrsa check`'s own geometry; the checker's own boundary rules
//! (a packing read under the wrong boundary fails); bad input; and shards, merge, resume,
//! checkpoints and f32 with every boundary.

mod common;
use common::{names, polyrsa, read_csv, run_in, run_into, run_into_on, scratch, test_device};

use std::path::Path;

use polyrsa::kernel::{self, single, Double, Precision, Single};
use polyrsa::{Boundary, Config, Figure, Shape, Voxel};

/// A configuration of `shape` in a box of `cells` with `boundary` (the kernels' Params come from
/// it as a run's do).
fn boxed(shape: &str, cells: (u32, u32), boundary: Boundary) -> Config {
    Config {
        shape: Shape::builtin(shape).unwrap(),
        cells_x: cells.0,
        cells_y: cells.1,
        boundary,
        ..Config::default()
    }
}

/// The single build's figure at world position (x, y) and angle (radians), cell-relative as
/// that build keeps it.
fn single_figure(host: &polyrsa::kernel::Params, x: f64, y: f64, angle: f64) -> single::Figure {
    let (cx, cy) = (
        (x / host.cell_size).floor() as u32,
        (y / host.cell_size).floor() as u32,
    );
    single::Figure {
        cell: cy * host.cells_x + cx,
        x: (x / host.cell_size - cx as f64) as f32,
        y: (y / host.cell_size - cy as f64) as f32,
        angle: (angle / host.angle_range) as f32,
    }
}

/// The single build's voxel with its corner at world position (x, y) and angle (radians).
fn single_voxel(host: &polyrsa::kernel::Params, x: f64, y: f64, angle: f64) -> single::Voxel {
    let f = single_figure(host, x, y, angle);
    single::Voxel {
        cell: f.cell,
        x: f.x,
        y: f.y,
        angle: f.angle,
    }
}

/// Does stage B's wall test reject a figure at (x, y, angle), in the build P?
fn outside<P: Precision>(config: &Config, x: f64, y: f64, angle: f64) -> bool {
    let host = config.params();
    match P::KIND {
        kernel::PrecisionKind::F64 => {
            kernel::outside_wall::<Double>(&host, &Figure { x, y, angle })
        }
        kernel::PrecisionKind::F32 => kernel::outside_wall::<Single>(
            &Single::kernel_params(&host),
            &single_figure(&host, x, y, angle),
        ),
    }
}

/// A shape just inside a wall is kept, one just outside is rejected, at each edge and corner,
/// in both builds (the f32 build by more than its margin); a free or periodic box rejects none.
#[test]
fn a_shape_just_inside_a_wall_is_kept_and_one_just_outside_is_rejected() {
    // disks of radius 1/2 in cells of 1: centres from 1/2 to the side less 1/2
    for (epsilon, single) in [(1e-9, false), (1e-4, true)] {
        let wall = boxed("disk", (10, 6), Boundary::Wall);
        let test = |x: f64, y: f64| match single {
            false => outside::<Double>(&wall, x, y, 0.0),
            true => outside::<Single>(&wall, x, y, 0.0),
        };
        let (w, h) = (10.0, 6.0);
        let (inner, outer) = (0.5 + epsilon, 0.5 - epsilon);
        for (x, y) in [
            (inner, 3.0),
            (w - inner, 3.0),
            (5.0, inner),
            (5.0, h - inner),
            (inner, inner),
            (w - inner, h - inner),
            (inner, h - inner),
            (5.0, 3.0),
        ] {
            assert!(
                !test(x, y),
                "single {single}: ({x}, {y}) is inside the walls"
            );
        }
        for (x, y) in [
            (outer, 3.0),
            (w - outer, 3.0),
            (5.0, outer),
            (5.0, h - outer),
            // a corner: inside along one edge, outside along the other
            (inner, outer),
            (w - outer, h - inner),
            (0.0, 0.0),
        ] {
            assert!(
                test(x, y),
                "single {single}: ({x}, {y}) pokes out of the walls"
            );
        }
        for boundary in [Boundary::Free, Boundary::Periodic] {
            let open = boxed("disk", (10, 6), boundary);
            assert!(!outside::<Double>(&open, 0.0, 0.0, 0.0));
            assert!(!outside::<Single>(&open, 0.01, 0.01, 0.0));
        }
    }
    // the dimer x=0.5 (disks of radius 1/3 at 1/6 from the centre): lying along x it needs 1/2
    // from a side wall, standing across it 1/3
    let wall = boxed("dimer_x05", (10, 6), Boundary::Wall);
    let half_pi = std::f64::consts::FRAC_PI_2;
    assert!(!outside::<Double>(&wall, 0.5 + 1e-9, 3.0, 0.0));
    assert!(outside::<Double>(&wall, 0.5 - 1e-9, 3.0, 0.0));
    assert!(!outside::<Double>(&wall, 1.0 / 3.0 + 1e-9, 3.0, half_pi));
    assert!(outside::<Double>(&wall, 0.4, 3.0, 0.0));
    assert!(!outside::<Single>(&wall, 0.5 + 1e-4, 3.0, 0.0));
    assert!(outside::<Single>(&wall, 0.5 - 1e-4, 3.0, 0.0));
    assert!(!outside::<Single>(&wall, 1.0 / 3.0 + 1e-4, 3.0, half_pi));
}

/// Stage E's wall test of a fine voxel with lower corner (x, y, angle) and the given sides, in
/// the double build and (the same box as fractions of its cell) the single build.
fn voxel_goes(config: &Config, corner: [f64; 3], side: f64, angle_width: f64) -> [bool; 2] {
    let mut host = config.params();
    host.voxel_side = side;
    host.voxel_angle = angle_width;
    let double = kernel::voxel_outside_wall::<Double>(
        &Double::kernel_params(&host),
        &Voxel {
            x: corner[0],
            y: corner[1],
            angle: corner[2],
        },
    );
    let single = kernel::voxel_outside_wall::<Single>(
        &Single::kernel_params(&host),
        &single_voxel(&host, corner[0], corner[1], corner[2]),
    );
    [double, single]
}

/// A voxel goes when every position in it pokes out of a wall, stays when it straddles the edge
/// of the allowed region (some position fits) or lies inside it; angles count (a dimer lying
/// along x needs more room than one standing across).
#[test]
fn a_voxel_goes_only_when_every_position_in_it_pokes_out_of_a_wall() {
    let disk = boxed("disk", (10, 6), Boundary::Wall);
    let all = std::f64::consts::TAU;
    // beyond the edge 1/2 (its far side on the edge: only the edge itself would fit)
    assert_eq!(voxel_goes(&disk, [0.25, 3.0, 0.0], 0.25, all), [true; 2]);
    assert_eq!(voxel_goes(&disk, [9.5, 3.0, 0.0], 0.25, all), [true; 2]);
    assert_eq!(voxel_goes(&disk, [5.0, 0.0, 0.0], 0.25, all), [true; 2]);
    // straddling the edge, and inside
    assert_eq!(voxel_goes(&disk, [0.375, 3.0, 0.0], 0.25, all), [false; 2]);
    assert_eq!(
        voxel_goes(&disk, [9.375, 5.375, 0.0], 0.25, all),
        [false; 2]
    );
    assert_eq!(voxel_goes(&disk, [0.5, 0.5, 0.0], 0.25, all), [false; 2]);
    // a corner voxel inside along x but out along y
    assert_eq!(voxel_goes(&disk, [0.5, 0.125, 0.0], 0.25, all), [true; 2]);

    let dimer = boxed("dimer_x05", (10, 6), Boundary::Wall);
    let pi = std::f64::consts::PI;
    // every angle: out when one disk is out at every angle (x + 1/6 below 1/3)
    assert_eq!(voxel_goes(&dimer, [0.0, 3.0, 0.0], 0.125, pi), [true; 2]);
    assert_eq!(voxel_goes(&dimer, [0.25, 3.0, 0.0], 0.25, pi), [false; 2]);
    // the test is per disk, so conservative: in [0, 1/4] each disk alone fits at some angle
    // (the other one then pokes out); the voxel stays, to be split in angle
    assert_eq!(voxel_goes(&dimer, [0.0, 3.0, 0.0], 0.25, pi), [false; 2]);
    assert_eq!(voxel_goes(&dimer, [0.0, 3.0, 0.0], 0.25, 0.5), [true; 2]);
    // nearly along x (angles 0 to 0.1): needs x >= 1/3 + cos(t)/6, about 0.499
    assert_eq!(voxel_goes(&dimer, [0.25, 3.0, 0.0], 0.25, 0.1), [false; 2]);
    assert_eq!(voxel_goes(&dimer, [0.25, 3.0, 0.0], 0.1875, 0.1), [true; 2]);
    // the same boxes are never removed by a free or periodic box's edges
    for boundary in [Boundary::Free, Boundary::Periodic] {
        let open = boxed("dimer_x05", (10, 6), boundary);
        assert_eq!(voxel_goes(&open, [0.0, 3.0, 0.0], 0.25, pi), [false; 2]);
    }
}

/// Without minimum images, figures at opposite edges of a free or walled box are far apart;
/// in a periodic box they touch across the edge.
#[test]
fn opposite_edges_meet_only_in_a_periodic_box() {
    let a = Figure {
        x: 0.2,
        y: 3.0,
        angle: 0.0,
    };
    let b = Figure {
        x: 9.9,
        y: 3.1,
        angle: 0.0,
    };
    for (boundary, overlap) in [
        (Boundary::Periodic, true),
        (Boundary::Free, false),
        (Boundary::Wall, false),
    ] {
        let config = boxed("disk", (10, 6), boundary);
        let p = config.params();
        assert_eq!(kernel::figures_overlap(&p, &a, &b), overlap, "{boundary:?}");
        let (fa, fb) = (
            single_figure(&p, a.x, a.y, 0.0),
            single_figure(&p, b.x, b.y, 0.0),
        );
        let single = Single::kernel_params(&p);
        let mut grid = polyrsa::grid::NeighbourGrid::new(p.cells_x, p.cells_y, p.cell_capacity);
        grid.insert(kernel::figure_cell::<Single>(&single, &fb), 0)
            .unwrap();
        assert_eq!(
            kernel::overlaps_placed::<Single>(&single, &[fb], &grid, &fa, 0),
            overlap,
            "{boundary:?}, f32"
        );
    }
}

/// `polyrsa COMMAND A B --out OUT` (merge, analyze: two folders into a third).
fn pair_into(command: &str, a: &Path, b: &Path, out: &Path) -> std::process::Output {
    polyrsa(&[
        command,
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

/// `polyrsa check` of `dir`, with the exact test: (passed, stdout).
fn check(dir: &Path) -> (bool, String) {
    let output = polyrsa(&["check", dir.to_str().unwrap(), "--exact"]);
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
    )
}

/// Packings of a free and of a walled box (rectangles and strips, `--world 400x20` among them;
/// disks, the thesis's dimer and config6) are saturated and pass `check --exact` with check's
/// own geometry; both pipelines and, on this backend, both precisions write the same file as
/// the CPU emulation.
fn free_and_walled_packings_are_saturated_by_checks_own_geometry(
    backend: &mut dyn polyrsa::Backend,
) {
    let name = backend.name();
    for (shape, world) in [
        ("disk", "400x20"),
        ("dimer_x05", "12x9"),
        ("config6", "40x3"),
    ] {
        for boundary in ["free", "wall"] {
            for precision in ["f64", "f32"] {
                let mut files = Vec::new();
                for pipeline in ["device", "thesis"] {
                    let dir = scratch(&format!(
                        "saturated-{shape}-{boundary}-{precision}-{pipeline}"
                    ));
                    let flags = [
                        "--shape",
                        shape,
                        "--world",
                        world,
                        "--seed",
                        "5",
                        "--boundary",
                        boundary,
                        "--precision",
                        precision,
                        "--pipeline",
                        pipeline,
                    ];
                    run_into_on(name, &dir, &flags);
                    let (passed, report) = check(&dir);
                    assert!(passed, "{flags:?}: {report}");
                    assert!(report.contains("exact: saturated"), "{flags:?}: {report}");
                    let results = std::fs::read_to_string(dir.join("results.json")).unwrap();
                    assert!(results.contains(&format!("\"boundary\": \"{boundary}\"")));
                    files.push(std::fs::read(dir.join("packing.csv")).unwrap());
                    if name != "cpu" {
                        let reference = scratch(&format!("saturated-cpu-{shape}-{boundary}"));
                        run_into(&reference, &flags);
                        assert_eq!(
                            files.last(),
                            Some(&std::fs::read(reference.join("packing.csv")).unwrap()),
                            "{flags:?}: {name} against the CPU emulation"
                        );
                    }
                }
                assert_eq!(
                    files[0], files[1],
                    "{shape} {boundary} {precision}: pipelines"
                );
            }
        }
    }
}
test_device!(free_and_walled_packings_are_saturated_by_checks_own_geometry);

/// Rewrites `configuration.boundary` of every run in `dir`'s results.json (None: the key
/// removed, which reads as periodic).
fn record_boundary(dir: &Path, boundary: Option<&str>) {
    let path = dir.join("results.json");
    let mut value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for run in value["runs"].as_array_mut().unwrap() {
        let configuration = run["configuration"].as_object_mut().unwrap();
        match boundary {
            Some(b) => configuration.insert("boundary".into(), b.into()),
            None => configuration.remove("boundary"),
        };
    }
    std::fs::write(&path, serde_json::to_string_pretty(&value).unwrap()).unwrap();
}

/// check's own boundary rules can fail: a free packing read as periodic has shapes that overlap
/// across the edges (the free box let them near both), a walled packing read as free leaves
/// room along the edges (centres there are allowed in a free box), and a walled packing with a
/// shape moved out through the wall fails naming its row.
#[test]
fn check_fails_a_packing_read_under_another_boundary() {
    let free = scratch("wrong-free");
    run_into(
        &free,
        &["--shape", "disk", "--world", "20x10", "--boundary", "free"],
    );
    assert!(check(&free).0);
    record_boundary(&free, None);
    let (passed, report) = check(&free);
    assert!(!passed && report.contains("overlapping: rows"), "{report}");

    let wall = scratch("wrong-wall");
    run_into(
        &wall,
        &[
            "--shape",
            "dimer_x05",
            "--world",
            "20x10",
            "--boundary",
            "wall",
        ],
    );
    assert!(check(&wall).0);
    record_boundary(&wall, Some("free"));
    let (passed, report) = check(&wall);
    assert!(
        !passed && report.contains("exact: NOT saturated"),
        "{report}"
    );

    // the row nearest the left wall, moved to touch x = 0 with its centre
    record_boundary(&wall, Some("wall"));
    let csv = wall.join("packing.csv");
    let mut table = read_csv(&csv);
    let nearest = (0..table.len())
        .min_by(|&a, &b| table[a][0].total_cmp(&table[b][0]))
        .unwrap();
    table[nearest][0] = 0.05;
    let text: String = std::iter::once("x,y,angle,time".to_string())
        .chain(table.iter().map(|r| {
            r.iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(",")
        }))
        .map(|line| line + "\n")
        .collect();
    std::fs::write(&csv, text).unwrap();
    let output = polyrsa(&["check", wall.to_str().unwrap(), "--no-exact"]);
    let report = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(1), "{report}");
    assert!(
        report.contains(&format!(
            "outside the walls of [0, 20] x [0, 10]: row {}",
            nearest + 1
        )),
        "{report}"
    );
}

/// Exit 2 with a message naming the flag or the file: an unknown --boundary, a --boundary
/// beside --resume, a resume whose state files mix boundaries, a merge of shards of different
/// boundaries, a results.json naming a boundary polyrsa does not write.
#[test]
fn mixing_boundaries_or_naming_an_unknown_one_is_refused() {
    let dir = scratch("bad-boundary");
    let output = run_in(&dir, &["--boundary", "torus"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--boundary") && stderr.contains("wall"),
        "{stderr}"
    );
    assert!(!dir.exists());

    // two unfinished series of two packings, periodic and free, the second's state file
    // carried into the first's folder
    let series = [
        "--world",
        "20",
        "--collectors",
        "2",
        "--max-iterations",
        "1",
    ];
    let periodic = scratch("mix-periodic");
    let free = scratch("mix-free");
    run_into(&periodic, &series);
    run_into(&free, &[&series[..], &["--boundary", "free"]].concat());
    let output = polyrsa(&[
        "run",
        "--resume",
        periodic.to_str().unwrap(),
        "--boundary",
        "wall",
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--boundary"));
    std::fs::copy(free.join("state_1.bin"), periodic.join("state_1.bin")).unwrap();
    let output = polyrsa(&["run", "--quiet", "--resume", periodic.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("state_1.bin") && stderr.contains("--boundary free"),
        "{stderr}"
    );

    // the two shards of one series, one made with another boundary
    let shard = ["--world", "10", "--collectors", "2", "--voxel-cap", "10000"];
    let first = scratch("mix-shard-1");
    let second = scratch("mix-shard-2");
    run_into(&first, &[&shard[..], &["--shard", "1/2"]].concat());
    run_into(
        &second,
        &[&shard[..], &["--shard", "2/2", "--boundary", "wall"]].concat(),
    );
    let merged = scratch("mix-merged");
    let output = pair_into("merge", &first, &second, &merged);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--boundary wall"), "{stderr}");
    assert!(!merged.exists());

    record_boundary(&first, Some("torus"));
    let output = polyrsa(&["check", first.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("boundary \"torus\""), "{stderr}");
}

/// For every boundary and both precisions: two shards merged, and a series stopped after two
/// iterations (its state saved by checkpoints after every iteration) and resumed, each give the
/// packing files of one uninterrupted run of the series.
#[test]
fn shards_merge_resume_and_checkpoints_work_with_every_boundary() {
    for boundary in ["periodic", "free", "wall"] {
        for precision in ["f64", "f32"] {
            let series = [
                "--shape",
                "dimer_x05",
                "--world",
                "11x6",
                "--collectors",
                "3",
                "--voxel-cap",
                "20000",
                "--boundary",
                boundary,
                "--precision",
                precision,
            ];
            let what = format!("{boundary} {precision}");
            let whole = scratch(&format!("every-whole-{boundary}-{precision}"));
            run_into(&whole, &series);
            let packings = |dir: &Path| -> Vec<Vec<u8>> {
                (0..3)
                    .map(|seed| std::fs::read(dir.join(format!("packing_{seed}.csv"))).unwrap())
                    .collect()
            };
            let expected = packings(&whole);

            let shards: Vec<_> = (1..=2)
                .map(|i| scratch(&format!("every-shard-{i}-{boundary}-{precision}")))
                .collect();
            for (i, dir) in shards.iter().enumerate() {
                let shard = format!("{}/2", i + 1);
                run_into(dir, &[&series[..], &["--shard", &shard]].concat());
            }
            let merged = scratch(&format!("every-merged-{boundary}-{precision}"));
            let output = pair_into("merge", &shards[0], &shards[1], &merged);
            assert!(output.status.success(), "{what}: {output:?}");
            assert_eq!(packings(&merged), expected, "{what}: merged shards");

            let stopped = scratch(&format!("every-stopped-{boundary}-{precision}"));
            run_into(
                &stopped,
                &[
                    &series[..],
                    &["--max-iterations", "2", "--checkpoint-seconds", "0"],
                ]
                .concat(),
            );
            assert!(
                names(&stopped).contains(&"state_0.bin".to_string()),
                "{what}"
            );
            let output = polyrsa(&["run", "--quiet", "--resume", stopped.to_str().unwrap()]);
            assert!(output.status.success(), "{what}: {output:?}");
            assert_eq!(packings(&stopped), expected, "{what}: resumed");
            let (passed, report) = check(&stopped);
            assert!(passed, "{what}: {report}");
        }
    }
}

/// A free or walled packing's GSD file says so (log/polyrsa/boundary); a periodic one's has no
/// such chunk (HOOMD-blue's box is periodic, so the file is as before). Its XYZ file's pbc is
/// "F F F" (periodic: "T T F").
#[test]
fn gsd_and_xyz_files_record_a_free_or_walled_box() {
    for (boundary, recorded) in [("periodic", false), ("free", true), ("wall", true)] {
        let dir = scratch(&format!("gsd-{boundary}"));
        run_into(
            &dir,
            &[
                "--world",
                "8",
                "--boundary",
                boundary,
                "--packing-format",
                "csv,gsd,xyz",
            ],
        );
        let xyz = std::fs::read_to_string(dir.join("packing.xyz")).unwrap();
        let pbc = if recorded {
            "pbc=\"F F F\""
        } else {
            "pbc=\"T T F\""
        };
        assert!(xyz.lines().nth(1).unwrap().contains(pbc), "{boundary}");
        let bytes = std::fs::read(dir.join("packing.gsd")).unwrap();
        let has = |needle: &[u8]| bytes.windows(needle.len()).any(|w| w == needle);
        assert_eq!(has(b"log/polyrsa/boundary"), recorded, "{boundary}");
        if recorded {
            assert!(has(boundary.as_bytes()), "{boundary}");
        }
    }
}

/// `analyze` of free and walled packings: they are read without minimum images (a free packing
/// has shapes near both edges that a periodic reading would call overlapping), g(r) is 0 below
/// contact and near 1 at large r, and density_profile.csv shows the wall: no centre nearer than
/// a radius, a contact peak above the bulk. A periodic analysis writes no profile, and folders
/// of two boundaries do not pool.
#[test]
fn analyze_reads_free_and_walled_boxes_and_writes_the_density_profile() {
    let mut dirs = Vec::new();
    for boundary in ["free", "wall", "periodic"] {
        let dir = scratch(&format!("analyze-{boundary}"));
        run_into(
            &dir,
            &[
                "--shape",
                "disk",
                "--world",
                "24x20",
                "--collectors",
                "12",
                "--boundary",
                boundary,
            ],
        );
        let out = dir.join("analysis");
        let output = polyrsa(&["analyze", dir.to_str().unwrap(), "--no-pictures"]);
        assert!(output.status.success(), "{boundary}: {output:?}");
        let g = read_csv(&out.join("g_r.csv"));
        // disks of diameter 1: no centre pair closer than 1
        assert!(
            g.iter().filter(|r| r[1] < 0.98).all(|r| r[2] == 0.0),
            "{boundary}"
        );
        let far: Vec<f64> = g.iter().filter(|r| r[1] > 4.0).map(|r| r[2]).collect();
        let mean = far.iter().sum::<f64>() / far.len() as f64;
        assert!(
            (mean - 1.0).abs() < 0.05,
            "{boundary}: g at 4-5 diameters {mean}"
        );
        let profile = out.join("density_profile.csv");
        assert_eq!(profile.exists(), boundary != "periodic", "{boundary}");
        if boundary == "wall" {
            let bins = read_csv(&profile);
            assert!(bins.iter().filter(|b| b[1] <= 0.5).all(|b| b[2] == 0.0));
            let contact = bins.iter().find(|b| b[0] >= 0.5).unwrap()[2];
            assert!(contact > 1.0, "the contact layer: {contact}");
        }
        if boundary == "free" {
            // a free box's centres reach its edge
            assert!(read_csv(&profile)[0][2] > 0.0);
        }
        dirs.push(dir);
    }
    let pooled = scratch("analyze-pooled");
    let output = pair_into("analyze", &dirs[0], &dirs[1], &pooled);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("the boundary differs"), "{stderr}");
}

/// Stage E's union certificate knows the walls: a dimer box next to the left wall, angles
/// around upright, where each disk alone fits at some angle (so the per-disk wall test keeps
/// it) but at every position one of the two pokes out, is removed; the box beside it, which
/// holds positions that fit, is not. In both builds; a free box removes neither.
#[test]
fn the_union_certificate_removes_a_box_that_the_two_disks_of_a_dimer_cover_at_a_wall() {
    let quarter = std::f64::consts::FRAC_PI_4;
    for (boundary, removes) in [(Boundary::Wall, true), (Boundary::Free, false)] {
        let config = boxed("dimer_x05", (10, 6), boundary);
        let mut host = config.params();
        host.voxel_side = 0.25;
        host.voxel_angle = 2.0 * quarter;
        let grid =
            polyrsa::grid::NeighbourGrid::new(host.cells_x, host.cells_y, host.cell_capacity);
        for (x, fits) in [(0.0, false), (0.25, true)] {
            let corner = Voxel {
                x,
                y: 3.0,
                angle: quarter,
            };
            assert!(
                !kernel::voxel_outside_wall::<Double>(&host, &corner),
                "{boundary:?} x = {x}: the per-disk test keeps it"
            );
            let double = kernel::voxel_union_blocked::<Double>(&host, &corner, &[], &grid);
            let single = kernel::voxel_union_blocked::<Single>(
                &Single::kernel_params(&host),
                &single_voxel(&host, x, 3.0, quarter),
                &[],
                &grid,
            );
            let expected = removes && !fits;
            assert_eq!([double, single], [expected; 2], "{boundary:?} x = {x}");
        }
    }
}
