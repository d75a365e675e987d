//! The f32 build of the kernels (`--precision f32`, kernels/rsa.h): its packings are overlap-free
//! when checked in double and truly saturated, its two pipelines agree bit for bit, it resumes
//! bit for bit, its geometry keeps its precision far from the origin of a large world, and its
//! stage E never removes a voxel that holds a position clear of every figure by twice the
//! overlap margin (what `polyrsa check` probes for). The packing tests run on every backend
//! (`test_device!`: the CPU emulation, and the GPU where there is one).

mod common;

use common::{
    assert_matches_cpu, assert_same_packing, both_pipelines, config, overlap_depth, pack_on,
    run_into_on, run_on, scratch, test_device,
};
use polyrsa::check::{probe, Verifier};
use polyrsa::kernel::{self, single, Precision, PrecisionKind, Single};
use polyrsa::Backend;
use rand::{Rng, SeedableRng};

/// The smallest disk radius of a shape (2 r_min turns a relative overlap depth into a length).
fn smallest_radius(shape: &polyrsa::Shape) -> f64 {
    shape
        .disks()
        .iter()
        .map(|d| d.r)
        .fold(f64::INFINITY, f64::min)
}

fn f32_config(shape: &str, cells: u32, seed: u64) -> polyrsa::Config {
    polyrsa::Config {
        precision: PrecisionKind::F32,
        ..config(shape, cells, seed)
    }
}

test_device!(f32_packings_are_overlap_free_in_double_saturated_and_the_same_in_both_pipelines);
fn f32_packings_are_overlap_free_in_double_saturated_and_the_same_in_both_pipelines(
    backend: &mut dyn Backend,
) {
    for (shape, cells, added, seed) in [
        ("dimer_x05", 30, 1024, 1u64),
        ("dimer_x09", 30, 1024, 2),
        ("disk", 40, 1024, 3),
        ("fibrinogen", 6, 256, 4),
    ] {
        let mut c = f32_config(shape, cells, seed);
        c.added = added;
        let (device, thesis) = both_pipelines(&c, backend);
        assert!(device.saturated(), "{shape}: not saturated");
        assert_same_packing(&device, &thesis, &format!("{shape}: f32 device vs thesis"));
        assert_matches_cpu(&c, backend, &device, &format!("{shape}: f32"));
        let p = &device.params;
        let world = (p.world_x, p.world_y);
        let margin = c.overlap_margin().expect("f32 has a margin");
        // every pair, in double with the standard library's sin/cos: the closest disks still
        // keep most of the margin apart (no tolerance at all)
        let mut closest = f64::INFINITY;
        let figures = &device.figures;
        for i in 0..figures.len() {
            for j in i + 1..figures.len() {
                let depth = overlap_depth(&c.shape, world, &figures[i], &figures[j]);
                closest = closest.min(-depth);
            }
        }
        let r_min = smallest_radius(&c.shape);
        assert!(
            closest * 2.0 * r_min > 0.5 * margin,
            "{shape}: two disks only {:e} apart (margin {margin:e})",
            closest * 2.0 * r_min
        );
        // the probe finds no space the f32 kernels could have filled
        let verifier = Verifier::new(c.shape.disks(), [world.0, world.1], figures)
            .with_clearance(polyrsa::check::probe_clearance("f32", Some(margin)));
        assert_eq!(
            probe(&verifier, [world.0, world.1], 200_000, seed),
            0,
            "{shape}"
        );
    }
}

test_device!(f32_and_f64_are_different_streams_of_the_same_physics);
fn f32_and_f64_are_different_streams_of_the_same_physics(backend: &mut dyn Backend) {
    // not a statistical test (results/f32 has that): the f32 run is its own packing, dense as
    // the f64 one within a few percent, and records its precision
    let c64 = config("dimer_x05", 40, 7);
    let c32 = f32_config("dimer_x05", 40, 7);
    let (a, b) = (pack_on(&c64, backend), pack_on(&c32, backend));
    assert!(a.saturated() && b.saturated());
    assert!(a.figures.len() != b.figures.len() || a.figures[0].x != b.figures[0].x);
    let (na, nb) = (a.figures.len() as f64, b.figures.len() as f64);
    assert!((na - nb).abs() / na < 0.05, "{na} against {nb} shapes");
    assert!(b.single.is_some() && a.single.is_none());
}

test_device!(an_interrupted_f32_run_resumes_to_the_uninterrupted_packing);
fn an_interrupted_f32_run_resumes_to_the_uninterrupted_packing(backend: &mut dyn Backend) {
    let on = backend.name();
    let args = ["--world", "30", "--seed", "5", "--precision", "f32"];
    let full = scratch(&format!("f32-full-{on}"));
    run_into_on(on, &full, &args);
    let dir = scratch(&format!("f32-cut-{on}"));
    let mut cut = args.to_vec();
    cut.extend(["--interrupt-after-iterations", "6"]);
    let output = run_on(on, &dir, &cut);
    assert_eq!(output.status.code(), Some(130));
    let resume = [
        "run",
        "--backend",
        on,
        "--resume",
        dir.to_str().unwrap(),
        "--quiet",
    ];
    let resumed = common::polyrsa(&resume);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let read = |d: &std::path::Path| std::fs::read_to_string(d.join("packing.csv")).unwrap();
    assert_eq!(read(&full), read(&dir), "the resumed f32 packing differs");
    let results = std::fs::read_to_string(dir.join("results.json")).unwrap();
    assert!(results.contains("\"precision\": \"f32\""), "{results}");
    let checked = common::polyrsa(&["check", dir.to_str().unwrap(), "--probes", "20000"]);
    let report = String::from_utf8_lossy(&checked.stdout);
    assert!(checked.status.success(), "{report}");
    assert!(
        report.contains("twice the run's overlap margin"),
        "{report}"
    );
}

/// The f32 figure at fractions (x, y) of `cell`, at fraction `angle` of the angle range.
fn single_figure(cell: u32, x: f32, y: f32, angle: f32) -> single::Figure {
    single::Figure { cell, x, y, angle }
}

#[test]
fn f32_overlaps_keep_their_precision_anywhere_in_a_10_million_cell_world() {
    let mut c = f32_config("dimer_x05", 3162, 0);
    c.cells_y = 3162;
    let host = c.params();
    let p = Single::kernel_params(&host);
    let margin = c.overlap_margin().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let (mut near, mut far) = (0, 0);
    for _ in 0..200_000 {
        // a cell anywhere (the far corner included) and one of its neighbours, across the
        // periodic edge as often as not
        let cx = if rng.random_bool(0.5) {
            3161
        } else {
            rng.random_range(0..3162)
        };
        let cy = rng.random_range(0..3162u32);
        let (dx, dy) = (rng.random_range(0..3) as u32, rng.random_range(0..3) as u32);
        let a = single_figure(cy * 3162 + cx, rng.random(), rng.random(), rng.random());
        let b = single_figure(
            ((cy + dy + 3161) % 3162) * 3162 + (cx + dx + 3161) % 3162,
            rng.random(),
            rng.random(),
            rng.random(),
        );
        let (wa, wb) = (
            Single::figure_in_world(&host, &a),
            Single::figure_in_world(&host, &b),
        );
        // the kernels' answer in f32, and the truth in f64
        // SAFETY: plain reads of three valid structs.
        let f32_overlap = unsafe { (Single::HOST.figures_overlap)(&p, &a, &b) } != 0;
        let depth = overlap_depth(&c.shape, (host.world_x, host.world_y), &wa, &wb);
        let gap = -depth * 2.0 * c.shape.disks()[0].r; // how far apart the closest disks are
        if gap < 0.0 {
            assert!(
                f32_overlap,
                "overlapping in double, not in f32: {a:?} {b:?}"
            );
            near += 1;
        } else if gap > 2.0 * margin {
            assert!(
                !f32_overlap,
                "{gap:e} apart in double, overlapping in f32: {a:?} {b:?}"
            );
            far += 1;
        }
    }
    assert!(near > 1000 && far > 1000, "{near} overlapping, {far} apart");
}

#[test]
fn f32_stage_e_never_removes_a_voxel_holding_a_position_clear_by_twice_the_margin() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(12);
    let (mut blocked, mut tried) = (0, 0);
    for shape in ["dimer_x05", "fibrinogen", "disk"] {
        let c = f32_config(shape, 50, 0);
        let margin = c.overlap_margin().unwrap();
        let r_min = smallest_radius(&c.shape);
        let mut host = c.params();
        for level in 4..12 {
            host.voxel_side = c.params().voxel_side / f64::from(1u32 << level);
            host.voxel_angle = c.params().voxel_angle / f64::from(1u32 << level.min(10));
            let p = Single::kernel_params(&host);
            for _ in 0..3000 {
                let steps = (1u32 << level) as f32;
                let corner =
                    |rng: &mut rand::rngs::StdRng, n: u32| rng.random_range(0..n) as f32 / n as f32;
                let cell = rng.random_range(1..49) * 50 + rng.random_range(1..49);
                let voxel = single::Voxel {
                    cell,
                    x: corner(&mut rng, steps as u32),
                    y: corner(&mut rng, steps as u32),
                    angle: corner(&mut rng, 1u32 << level.min(10)),
                };
                let figure = single_figure(
                    cell + [0, 1, 50, 51][rng.random_range(0..4)],
                    rng.random(),
                    rng.random(),
                    rng.random(),
                );
                tried += 1;
                if !kernel::voxel_blocked_by::<Single>(&p, &voxel, &figure) {
                    continue;
                }
                blocked += 1;
                for _ in 0..200 {
                    let candidate = single_figure(
                        voxel.cell,
                        voxel.x + rng.random::<f32>() * p.voxel_side,
                        voxel.y + rng.random::<f32>() * p.voxel_side,
                        voxel.angle + rng.random::<f32>() * p.voxel_angle,
                    );
                    // in double, with the standard library's sin/cos: the position comes closer
                    // to the figure than twice the overlap margin (check's probe clearance)
                    let (a, b) = (
                        Single::figure_in_world(&host, &candidate),
                        Single::figure_in_world(&host, &figure),
                    );
                    let depth = overlap_depth(&c.shape, (host.world_x, host.world_y), &a, &b);
                    let gap = -depth * 2.0 * r_min;
                    assert!(
                        gap < 2.0 * margin,
                        "{shape}: removed voxel {voxel:?} holds {candidate:?}, {gap:e} clear"
                    );
                }
            }
        }
    }
    assert!(
        blocked > 1000,
        "{blocked} of {tried} voxels blocked: too few to test"
    );
}

#[test]
fn f32_sine_and_cosine_stay_within_a_few_float_ulps() {
    let mut worst: f64 = 0.0;
    for k in 0..200_000 {
        let angle = -13.0 + 26.0 * k as f64 / 200_000.0;
        let a = angle as f32;
        let (s, c) = kernel::sincos::<Single>(a);
        let exact = (a as f64).sin_cos();
        worst = worst
            .max((s as f64 - exact.0).abs())
            .max((c as f64 - exact.1).abs());
    }
    assert!(worst < 4.0 * f32::EPSILON as f64, "worst error {worst:e}");
}

test_device!(f32_packings_that_once_stalled_saturate);
/// Two f32 packings that once stalled. Seed 28 of the thesis case split its last voxels down to
/// 2^-24 of a cell and stayed there; config2 seed 1000 at 30^2 grew 18 million voxels in a
/// sliver between two figures: positions that the overlap test rejected (closer than the
/// overlap margin) and that stage E could not remove while its margin was the smaller one.
/// Now stage E's margin is the larger, and a finest voxel is decided exactly.
fn f32_packings_that_once_stalled_saturate(backend: &mut dyn Backend) {
    for (shape, cells, seed) in [("dimer_x05", 75, 28), ("config2", 30, 1000)] {
        let outcome = pack_on(&f32_config(shape, cells, seed), backend);
        assert!(outcome.saturated(), "{shape} seed {seed}");
        let peak = outcome
            .iterations
            .iter()
            .map(|r| r.data.voxel_num)
            .max()
            .unwrap();
        assert!(
            outcome.iterations.len() < 40 && peak < 2_000_000,
            "{shape} seed {seed}: {peak}"
        );
    }
}

/// The precision (and the pipeline) belong to the packing: `--resume` takes them from the state
/// file and refuses the flags rather than ignoring them.
#[test]
fn resume_refuses_a_precision_or_a_pipeline() {
    for flag in [["--precision", "f32"], ["--pipeline", "thesis"]] {
        let output = common::polyrsa(&["run", "--resume", "/nonexistent", flag[0], flag[1]]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(flag[0]) && stderr.contains("--resume"),
            "{stderr}"
        );
    }
}
