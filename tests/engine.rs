//! The engine on every backend (`test_device!`: the CPU emulation, and the GPU where there is
//! one): overlap-free, saturated, deterministic, physically right; the GPU's packings are the
//! CPU emulation's, bit for bit.

mod common;

use common::{
    assert_matches_cpu, assert_same_packing, both_pipelines, brute_force_overlaps, config,
    overlap_depth, pack_on, test_device,
};
use polyrsa::backend::cpu;
use polyrsa::check::Verifier;
use polyrsa::engine::{self, Config, StopReason};
use polyrsa::kernel::Double;
use polyrsa::{Backend, Figure, Shape, Voxel};
use rand::{Rng, SeedableRng};

fn world(outcome: &polyrsa::Outcome) -> (f64, f64) {
    (outcome.params.world_x, outcome.params.world_y)
}

test_device!(packings_have_no_overlap_by_brute_force);
fn packings_have_no_overlap_by_brute_force(backend: &mut dyn Backend) {
    let mut checked = 0;
    for (shape, cells) in [
        ("dimer_x05", 14),
        ("dimer_x09", 14),
        ("dimer_x01", 12),
        ("disk", 16),
        ("fibrinogen", 6),
    ] {
        for seed in [1, 2] {
            let mut c = config(shape, cells, seed);
            c.added = 512;
            let outcome = pack_on(&c, backend);
            assert!(outcome.saturated(), "{shape} seed {seed} did not saturate");
            assert!(
                outcome.figures.len() > 20,
                "{shape}: only {} figures",
                outcome.figures.len()
            );
            let overlaps = brute_force_overlaps(&c.shape, world(&outcome), &outcome.figures);
            assert!(
                overlaps.is_empty(),
                "{shape} seed {seed}: overlapping pairs {overlaps:?}"
            );
            checked += outcome.figures.len();
        }
    }
    assert!(checked > 1000);
}

test_device!(the_order_of_a_shapes_disks_does_not_change_its_packing);
/// Stages B and E look at a figure's disks in windows of x (the disks sorted by x, kernels'
/// `disk_by_x`), skipping only pairs that cannot touch: so listing the disks in another order
/// (a sorted order that is then not the identity) gives the same packing, overlap-free. A wrong
/// window or sort would skip touching pairs: overlaps, or voxels kept that one figure blocks.
fn the_order_of_a_shapes_disks_does_not_change_its_packing(backend: &mut dyn Backend) {
    let chain: Vec<polyrsa::Disk> = (0..10)
        .map(|k| polyrsa::Disk {
            x: -0.45 + 0.1 * k as f64,
            y: 0.0,
            r: 0.05,
        })
        .collect();
    let fibrinogen = Shape::builtin("fibrinogen")
        .expect("builtin")
        .disks()
        .to_vec();
    for (name, disks, cells) in [("fibrinogen", fibrinogen, 6), ("chain", chain, 8)] {
        // a fixed shuffle: every disk moves
        let n = disks.len();
        let shuffled: Vec<_> = (0..n).map(|k| disks[(7 * k + 3) % n]).collect();
        assert_ne!(shuffled, disks);
        for seed in [1u64, 2] {
            let mut c = config("dimer_x05", cells, seed);
            c.shape = Shape::from_centred_disks(disks.clone()).expect("shape");
            let ordered = pack_on(&c, backend);
            c.shape = Shape::from_centred_disks(shuffled.clone()).expect("shape");
            let other = pack_on(&c, backend);
            assert!(
                ordered.saturated() && other.saturated(),
                "{name} seed {seed}"
            );
            // the figures bit for bit (the placement times use the shape's area, a sum over its
            // disks whose last bit depends on their order)
            let bits = |o: &polyrsa::Outcome| {
                o.figures
                    .iter()
                    .map(|f| [f.x.to_bits(), f.y.to_bits(), f.angle.to_bits()])
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&ordered), bits(&other), "{name} {cells}^2 seed {seed}");
            let overlaps = brute_force_overlaps(&c.shape, world(&other), &other.figures);
            assert!(overlaps.is_empty(), "{name} seed {seed}: {overlaps:?}");
        }
    }
}

test_device!(saturated_packings_pass_the_probe);
fn saturated_packings_pass_the_probe(backend: &mut dyn Backend) {
    for (shape, cells) in [
        ("dimer_x05", 20),
        ("disk", 20),
        ("dimer_x09", 16),
        ("config3", 10),
    ] {
        let c = config(shape, cells, 7);
        let outcome = pack_on(&c, backend);
        assert_eq!(outcome.stop, StopReason::Saturated);
        assert!(outcome.remaining_voxels.is_empty());
        let verifier = Verifier::new(
            c.shape.disks(),
            [outcome.params.world_x, outcome.params.world_y],
            &outcome.figures,
        );
        let world = [outcome.params.world_x, outcome.params.world_y];
        let free = polyrsa::check::probe(&verifier, world, 200_000, 11);
        assert_eq!(
            free, 0,
            "{shape}: {free} probe insertions fit in a packing reported saturated"
        );
    }
}

test_device!(the_probe_finds_space_in_an_unsaturated_packing);
fn the_probe_finds_space_in_an_unsaturated_packing(backend: &mut dyn Backend) {
    let mut c = config("dimer_x05", 20, 3);
    c.max_iterations = Some(2);
    let outcome = pack_on(&c, backend);
    assert_eq!(outcome.stop, StopReason::IterationLimit);
    let verifier = Verifier::new(
        c.shape.disks(),
        [outcome.params.world_x, outcome.params.world_y],
        &outcome.figures,
    );
    let world = [outcome.params.world_x, outcome.params.world_y];
    let free = polyrsa::check::probe(&verifier, world, 20_000, 5);
    assert!(free > 0, "a two-iteration packing must still have room");
}

/// Stage E's test is sound: whenever it declares a voxel blocked by a figure, every (x, y,
/// angle) inside the voxel overlaps that figure.
#[test]
fn blocked_voxels_are_blocked_everywhere_inside() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(2024);
    let mut blocked_cases = 0;
    let mut open_cases = 0;
    for trial in 0..400 {
        let shape = if trial % 4 == 0 {
            Shape::builtin(["dimer_x05", "fibrinogen", "config5", "dimer_x09"][trial / 4 % 4])
                .unwrap()
        } else {
            let n = rng.random_range(1..=5);
            let disks = (0..n)
                .map(|_| polyrsa::Disk {
                    x: rng.random_range(-1.0..1.0),
                    y: rng.random_range(-1.0..1.0),
                    r: rng.random_range(0.2..1.0),
                })
                .collect();
            Shape::new(disks).unwrap()
        };
        let mut c = Config {
            shape: shape.clone(),
            cells_x: 5,
            cells_y: 5,
            ..Config::default()
        };
        c.seed = trial as u64;
        let mut p = c.params();
        let cell = p.cell_size;
        p.voxel_side = cell * rng.random_range(0.005..0.1);
        p.voxel_angle = p.angle_range * rng.random_range(0.002..0.05);
        let voxel = Voxel {
            x: rng.random_range(0.0..p.world_x - p.voxel_side),
            y: rng.random_range(0.0..p.world_y - p.voxel_side),
            angle: rng.random_range(0.0..p.angle_range - p.voxel_angle),
        };
        let reach = p.enclosing_radius * 1.2;
        let figure = Figure {
            x: (voxel.x + rng.random_range(-reach..reach)).rem_euclid(p.world_x),
            y: (voxel.y + rng.random_range(-reach..reach)).rem_euclid(p.world_y),
            angle: rng.random_range(0.0..p.angle_range),
        };
        if !cpu::voxel_blocked_by::<Double>(&p, &voxel, &figure) {
            open_cases += 1;
            continue;
        }
        blocked_cases += 1;
        for _ in 0..2000 {
            let inside = Figure {
                x: voxel.x + rng.random::<f64>() * p.voxel_side,
                y: voxel.y + rng.random::<f64>() * p.voxel_side,
                angle: voxel.angle + rng.random::<f64>() * p.voxel_angle,
            };
            let depth = overlap_depth(&shape, (p.world_x, p.world_y), &inside, &figure);
            assert!(depth > 0.0, "trial {trial}: {inside:?} in a voxel declared blocked by {figure:?} does not overlap it");
        }
    }
    assert!(
        blocked_cases > 50 && open_cases > 20,
        "blocked {blocked_cases}, open {open_cases}: the test needs both"
    );
}

test_device!(disks_saturate_at_the_literature_density);
/// Saturated RSA of disks: theta = 0.54707 (Zhang & Torquato 2013; Ciesla & Ziff 2018).
fn disks_saturate_at_the_literature_density(backend: &mut dyn Backend) {
    let packings = 48;
    let densities: Vec<f64> = (0..packings)
        .map(|seed| {
            let mut c = config("disk", 40, 1000 + seed);
            c.added = 1024;
            let outcome = pack_on(&c, backend);
            assert!(outcome.saturated());
            assert!(
                outcome.figures.len() >= 1000,
                "{} disks",
                outcome.figures.len()
            );
            outcome.iterations.last().unwrap().data.density
        })
        .collect();
    let n = densities.len() as f64;
    let mean = densities.iter().sum::<f64>() / n;
    let se = (densities.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    assert!(
        se <= 1e-3,
        "standard error {se} too large for the test to mean anything"
    );
    assert!(
        (mean - 0.54707).abs() <= 3.0 * se,
        "theta = {mean} +- {se}, literature 0.54707"
    );
}

test_device!(the_same_seed_gives_the_same_packing_and_other_seeds_differ);
fn the_same_seed_gives_the_same_packing_and_other_seeds_differ(backend: &mut dyn Backend) {
    let c = config("dimer_x05", 18, 42);
    let a = pack_on(&c, backend);
    let b = pack_on(&c, backend);
    let bits = |o: &polyrsa::Outcome| {
        o.figures
            .iter()
            .map(|f| [f.x.to_bits(), f.y.to_bits(), f.angle.to_bits()])
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    let other = pack_on(
        &Config {
            seed: 43,
            ..c.clone()
        },
        backend,
    );
    assert_ne!(bits(&a), bits(&other));
    // the CPU emulation's result does not depend on how many threads run it (one thread here),
    // and another backend's is the CPU emulation's
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let one_thread = single.install(|| common::pack(&c));
    assert_eq!(bits(&a), bits(&one_thread));
}

test_device!(time_and_counts_are_consistent);
fn time_and_counts_are_consistent(backend: &mut dyn Backend) {
    let c = config("dimer_x09", 15, 9);
    let outcome = pack_on(&c, backend);
    assert_eq!(outcome.times.len(), outcome.figures.len());
    assert!(
        outcome.times.windows(2).all(|w| w[0] < w[1]),
        "placement times must increase"
    );
    let added: u64 = outcome.iterations.iter().map(|r| r.data.placed).sum();
    assert_eq!(added as usize, outcome.figures.len());
    // in the first iteration the voxels cover the world, so time = attempts * area / world area
    let first = &outcome.iterations[0].data;
    let expected = c.added as f64 * c.shape.area() / c.world_area();
    approx::assert_relative_eq!(first.time, expected, max_relative = 1e-12);
}

test_device!(stepping_a_saturated_packing_launches_nothing_and_changes_nothing);
/// A saturated packing has no voxel to throw a shape into: a further step (the library's, on a
/// packing its caller drives) makes no iteration and leaves the packing as it was, on both
/// pipelines (it once launched stage A over zero voxels, reading past their buffer).
fn stepping_a_saturated_packing_launches_nothing_and_changes_nothing(backend: &mut dyn Backend) {
    use polyrsa::pipeline::PipelineKind;
    for pipeline in [PipelineKind::Device, PipelineKind::Thesis] {
        let c = Config {
            pipeline,
            ..config("dimer_x05", 12, 3)
        };
        let mut packing = engine::Packing::new(&c, backend).unwrap();
        while packing.stop_reason(None).is_none() {
            assert!(packing.step(&mut |_| {}).unwrap(), "{pipeline:?}");
        }
        assert_eq!(packing.stop_reason(None), Some(StopReason::Saturated));
        let before = packing.outcome_so_far(StopReason::Saturated).unwrap();
        for _ in 0..3 {
            assert!(!packing.step(&mut |_| {}).unwrap(), "{pipeline:?}");
        }
        let after = packing.outcome_so_far(StopReason::Saturated).unwrap();
        assert_eq!(
            after.iterations.len(),
            before.iterations.len(),
            "{pipeline:?}"
        );
        assert_same_packing(&before, &after, &format!("{pipeline:?}"));
    }
}

test_device!(a_voxel_cap_bounds_memory_but_never_progress);
/// A voxel cap bounds memory, never progress: under caps down to the initial voxel count the
/// runs saturate (splits cut short to two voxel sizes, refused ones deepening stage E's union
/// test), never hold more voxels than the cap, and pass the overlap check and the probe.
fn a_voxel_cap_bounds_memory_but_never_progress(backend: &mut dyn Backend) {
    for (cells, cap_per_cell, seed) in [(10, 1, 4), (20, 1, 5), (30, 1, 1), (30, 2, 1)] {
        let mut c = config("dimer_x05", cells, seed);
        c.added = 1024;
        c.voxel_cap = cap_per_cell * cells as u64 * cells as u64;
        c.max_iterations = Some(5000);
        let outcome = pack_on(&c, backend);
        let what = format!("{cells}^2 cells, cap {}", c.voxel_cap);
        assert!(outcome.saturated(), "{what}: stopped {:?}", outcome.stop);
        assert!(outcome.splits_refused > 0, "{what}: the cap never bound");
        let peak = outcome.iterations.iter().map(|r| r.data.voxel_num).max();
        assert!(peak <= Some(c.voxel_cap), "{what}: {peak:?} voxels");
        assert!(brute_force_overlaps(&c.shape, world(&outcome), &outcome.figures).is_empty());
        let world = [outcome.params.world_x, outcome.params.world_y];
        let verifier = Verifier::new(c.shape.disks(), world, &outcome.figures);
        let free = polyrsa::check::probe(&verifier, world, 100_000, seed);
        assert_eq!(free, 0, "{what}: {free} probe insertions fit");
    }
}

test_device!(both_pipelines_make_the_same_packing_bit_for_bit);
/// The device pipeline (stage C in rounds, grid insertion and squash by scans, split and
/// rejection fused) makes the thesis pipeline's packing bit for bit, on every backend, and on
/// the GPU both are the CPU emulation's: shapes x seeds, with and without a voxel cap that cuts
/// splits short.
fn both_pipelines_make_the_same_packing_bit_for_bit(backend: &mut dyn Backend) {
    let mut compared = 0;
    for (shape, cells, added, cap_per_cell) in [
        ("dimer_x05", 30, 2048, None),
        ("dimer_x09", 24, 1024, None),
        ("dimer_x01", 20, 512, None),
        ("disk", 30, 1024, None),
        ("fibrinogen", 6, 256, None),
        ("config3", 10, 512, None),
        ("dimer_x05", 30, 1024, Some(4)),
        ("dimer_x09", 16, 512, Some(2)),
    ] {
        for seed in [1u64, 2] {
            let mut c = config(shape, cells, seed);
            c.added = added;
            if let Some(per_cell) = cap_per_cell {
                c.voxel_cap = per_cell * cells as u64 * cells as u64;
            }
            let (device, thesis) = both_pipelines(&c, backend);
            assert!(device.saturated(), "{shape} seed {seed}");
            let what = format!("{shape} {cells}^2 seed {seed}");
            assert_same_packing(&device, &thesis, &what);
            assert_matches_cpu(&c, backend, &device, &what);
            compared += device.figures.len();
        }
    }
    assert!(compared > 5000, "{compared}");
}

#[test]
fn philox_matches_the_published_known_answers() {
    // Random123 kat_vectors for philox4x32_10
    assert_eq!(
        cpu::philox([0; 4], [0; 2]),
        [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]
    );
    assert_eq!(
        cpu::philox([u32::MAX; 4], [u32::MAX; 2]),
        [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd]
    );
    assert_eq!(
        cpu::philox(
            [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
            [0xa4093822, 0x299f31d0]
        ),
        [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1]
    );
}

#[test]
fn kernel_sine_and_cosine_are_accurate() {
    let mut worst: f64 = 0.0;
    for k in 0..200_000 {
        let angle = -20.0 + 40.0 * k as f64 / 200_000.0;
        let (s, c) = cpu::sincos::<Double>(angle);
        worst = worst
            .max((s - angle.sin()).abs())
            .max((c - angle.cos()).abs());
    }
    assert!(worst < 1e-15, "worst error {worst}");
}

test_device!(bad_configurations_are_errors_not_panics);
fn bad_configurations_are_errors_not_panics(backend: &mut dyn Backend) {
    let base = config("dimer_x05", 10, 0);
    let cases: Vec<(Config, &str)> = vec![
        (
            Config {
                cells_x: 2,
                ..base.clone()
            },
            "--world",
        ),
        (
            Config {
                cell_size: Some(0.5),
                ..base.clone()
            },
            "--cell-size",
        ),
        (
            Config {
                added: 0,
                ..base.clone()
            },
            "--added",
        ),
        (
            Config {
                threshold: 1.5,
                ..base.clone()
            },
            "--threshold",
        ),
        (
            Config {
                threshold: f64::NAN,
                ..base.clone()
            },
            "--threshold",
        ),
        (
            Config {
                voxel_cap: 10,
                ..base.clone()
            },
            "--voxel-cap",
        ),
    ];
    for (c, flag) in cases {
        let error = engine::run(&c, backend, None, &mut |_| {})
            .err()
            .expect("must fail");
        assert_eq!(error.exit_code(), 2);
        assert!(
            error.to_string().contains(flag),
            "{error} should name {flag}"
        );
    }
}

test_device!(the_sliver_of_seed_4042_goes_within_twice_the_median_peak);
/// Seed 4042 at 100^2 cells (K 4096, T 0.9: the defaults when it was found) ends with every
/// voxel in a sliver that two figures cover together and neither alone: before stage E's union
/// test it never saturated (4.3M voxels, 7000 iterations without an insertion). Now it must
/// saturate with a peak voxel count within 2x the median peak of seeds 4000-4041 (386,282).
fn the_sliver_of_seed_4042_goes_within_twice_the_median_peak(backend: &mut dyn Backend) {
    let mut c = config("dimer_x05", 100, 4042);
    c.added = 4096;
    c.threshold = 0.9;
    c.voxel_cap = 1 << 22;
    c.max_iterations = Some(200);
    let outcome = pack_on(&c, backend);
    assert!(outcome.saturated(), "stopped {:?}", outcome.stop);
    let peak = outcome.iterations.iter().map(|r| r.data.voxel_num).max();
    assert!(peak <= Some(2 * 386_282), "peak {peak:?} voxels");
    assert_eq!(outcome.splits_refused, 0);
}

test_device!(the_three_figure_sliver_of_config5_seed_5063_goes_within_twice_the_median_peak);
/// Config5 seed 5063 at 20^2 cells (the defaults) once stalled where three figures' exclusion
/// zones meet along a curve: 15 splits without an insertion, the voxels doubling per split to
/// 889,786 (median peak of seeds 5000-5999: 7,789), 17.8 s against a median 0.034 s on 2
/// cores. Stage E's certificate for the union of figures (rsa_voxel_union_blocked) removes
/// those voxels: it must saturate with a peak within 2x of that median.
fn the_three_figure_sliver_of_config5_seed_5063_goes_within_twice_the_median_peak(
    backend: &mut dyn Backend,
) {
    let outcome = pack_on(&config("config5", 20, 5063), backend);
    assert!(outcome.saturated(), "stopped {:?}", outcome.stop);
    let peak = outcome.iterations.iter().map(|r| r.data.voxel_num).max();
    assert!(peak <= Some(2 * 7_789), "peak {peak:?} voxels");
    assert!(
        outcome.iterations.len() < 40,
        "{} iterations",
        outcome.iterations.len()
    );
}

/// Stage E's cover depth: 0 while splits pay (single-figure kernels only); 1, the union
/// certificate, after a split that placed nothing; one more level of sub-voxels per split the
/// voxel cap refused, up to RSA_MAX_COVER_DEPTH; back to 0 after a split that placed something.
#[test]
fn the_cover_depth_turns_the_union_test_on_and_sub_voxels_only_for_refused_splits() {
    use polyrsa::kernel::RSA_MAX_COVER_DEPTH;
    use polyrsa::pipeline::{cover_depth, SplitOutcome};
    assert_eq!(cover_depth(0, SplitOutcome::NotAsked, 0), 0);
    assert_eq!(cover_depth(0, SplitOutcome::Done, 5), 0);
    assert_eq!(cover_depth(0, SplitOutcome::Done, 0), 1);
    assert_eq!(
        cover_depth(1, SplitOutcome::Done, 0),
        1,
        "unproductive splits: no sub-voxels"
    );
    assert_eq!(cover_depth(1, SplitOutcome::Refused, 0), 2);
    assert_eq!(cover_depth(3, SplitOutcome::Done, 0), 3);
    let capped = (0..10).fold(0, |d, _| cover_depth(d, SplitOutcome::Refused, 7));
    assert_eq!(capped, RSA_MAX_COVER_DEPTH);
    assert_eq!(cover_depth(capped, SplitOutcome::NotAsked, 0), capped);
    assert_eq!(cover_depth(capped, SplitOutcome::Done, 1), 0);
}

/// A figure of `shape` at angle `angle` whose zone just reaches `point` (x, y, angle) from
/// `direction`, moved out by `clearance` (negative: in), found by bisection on the distance
/// with the kernels' own overlap test.
fn figure_touching(
    params: &polyrsa::backend::Params,
    point: &Figure,
    direction: f64,
    angle: f64,
    clearance: f64,
) -> Figure {
    let at = |s: f64| Figure {
        x: point.x + s * direction.cos(),
        y: point.y + s * direction.sin(),
        angle,
    };
    let (mut inside, mut outside) = (0.0, 4.0 * params.enclosing_radius + 1.0);
    for _ in 0..200 {
        let middle = 0.5 * (inside + outside);
        match polyrsa::kernel::figures_overlap(params, point, &at(middle)) {
            true => inside = middle,
            false => outside = middle,
        }
    }
    at(outside + clearance)
}

/// Stage E's union certificate never removes a voxel that holds a free position, however close
/// to the figures: boxes around a point that two or three figures just miss (by 1e-12 to 1e-6)
/// always stay. And it is not vacuous: around points they just cover, it removes boxes that no
/// single figure blocks. Positions sampled in every removed box overlap some figure.
#[test]
fn the_union_certificate_never_removes_a_free_position() {
    use polyrsa::kernel::{self, Precision};
    let mut rng = rand::rngs::StdRng::seed_from_u64(5063);
    let (mut kept_free, mut union_only) = (0, 0);
    for shape in ["config5", "dimer_x05", "disk", "fibrinogen"] {
        let c = config(shape, 10, 0);
        let mut host = c.params();
        for trial in 0..1500 {
            let level = rng.random_range(6..22);
            host.voxel_side = c.params().voxel_side / f64::from(1u32 << level);
            host.voxel_angle = match host.split_angle {
                0 => c.params().voxel_angle,
                _ => c.params().voxel_angle / f64::from(1u32 << level),
            };
            let p = Double::kernel_params(&host);
            let point = Figure {
                x: rng.random_range(4.0..6.0),
                y: rng.random_range(4.0..6.0),
                angle: rng.random_range(0.0..host.angle_range),
            };
            let free = trial % 2 == 0;
            // two or three figures around the point, from spread directions: a pocket
            let count = rng.random_range(2..4);
            let base = rng.random_range(0.0..std::f64::consts::TAU);
            let figures: Vec<Figure> = (0..count)
                .map(|k| {
                    let depth = 10f64.powf(rng.random_range(-12.0..-6.0));
                    let direction = base
                        + std::f64::consts::TAU * f64::from(k) / f64::from(count)
                        + rng.random_range(-0.3..0.3);
                    let angle = rng.random_range(0.0..host.angle_range);
                    figure_touching(
                        &p,
                        &point,
                        direction,
                        angle,
                        if free { depth } else { -depth },
                    )
                })
                .collect();
            let grid = polyrsa::pipeline::grid_of::<Double>(&host, &figures).expect("grid");
            // the fine voxel of the lattice that holds the point
            let corner = |v: f64, side: f64| (v / side).floor() * side;
            let voxel = Voxel {
                x: corner(point.x, host.voxel_side),
                y: corner(point.y, host.voxel_side),
                angle: corner(point.angle, host.voxel_angle),
            };
            let blocked = kernel::voxel_union_blocked::<Double>(&p, &voxel, &figures, &grid);
            let covers = |f: &Figure| kernel::figures_overlap(&p, f, &point);
            if !figures.iter().any(covers) {
                assert!(
                    !blocked,
                    "{shape}: removed {voxel:?} holding the free {point:?}"
                );
                kept_free += 1;
                continue;
            }
            if !blocked {
                continue;
            }
            if !figures
                .iter()
                .any(|f| kernel::voxel_blocked_by::<Double>(&p, &voxel, f))
            {
                union_only += 1;
            }
            for _ in 0..100 {
                let sample = Figure {
                    x: voxel.x + rng.random::<f64>() * host.voxel_side,
                    y: voxel.y + rng.random::<f64>() * host.voxel_side,
                    angle: voxel.angle + rng.random::<f64>() * host.voxel_angle,
                };
                assert!(
                    figures
                        .iter()
                        .any(|f| kernel::figures_overlap(&p, f, &sample)),
                    "{shape}: removed {voxel:?} holding the free {sample:?}"
                );
            }
        }
    }
    assert!(kept_free > 2000, "{kept_free} free boxes tried");
    assert!(
        union_only > 100,
        "{union_only} boxes removed by the union alone"
    );
}

test_device!(an_auto_batch_grows_with_the_voxels_of_a_thin_shape);
/// An `auto` K grows with the voxels (config::VOXELS_PER_ATTEMPT), so a thin shape, whose
/// splits keep nearly every child, cannot pile up voxels that a fixed K of 4096 attempts
/// barely samples (fibrinogen at 60^2 cells: 28M voxels after five splits, then 80 s an
/// iteration). An explicit K stays fixed; the thesis case keeps its K and T.
fn an_auto_batch_grows_with_the_voxels_of_a_thin_shape(backend: &mut dyn Backend) {
    let auto = config("fibrinogen", 14, 0).with_choices(None, None, Some(1 << 24), 0);
    let fixed = Config {
        added: auto.added,
        threshold: auto.threshold,
        auto: vec!["voxel_cap".into()],
        ..auto.clone()
    };
    assert_eq!((auto.added, auto.added_for(0)), (4096, 4096));
    assert_eq!(fixed.added_for(1 << 24), 4096);
    assert_eq!(fixed.threshold_for(1 << 20), fixed.threshold);
    let thesis = Config::default().with_choices(None, None, None, 1 << 30);
    assert_eq!((thesis.added, thesis.threshold), (4096, 0.9));

    let (grown, kept) = (pack_on(&auto, backend), pack_on(&fixed, backend));
    for (outcome, what) in [(&grown, "auto K"), (&kept, "fixed K")] {
        assert!(outcome.saturated(), "{what}: stopped {:?}", outcome.stop);
        let w = world(outcome);
        assert!(brute_force_overlaps(&auto.shape, w, &outcome.figures).is_empty());
    }
    let mut voxels_before = (14 * 14) as u64;
    let mut largest_k = 0;
    for record in &grown.iterations {
        let k = record.data.attempts;
        assert!(
            voxels_before < 2 * 32 * k,
            "{voxels_before} voxels for K = {k}"
        );
        largest_k = largest_k.max(k);
        voxels_before = record.data.voxel_num;
    }
    assert!(largest_k > 4096, "K never grew");
    assert!(kept.iterations.iter().all(|r| r.data.attempts == 4096));
    let peak = |o: &polyrsa::Outcome| o.iterations.iter().map(|r| r.data.voxel_num).max();
    assert!(
        peak(&grown) < peak(&kept),
        "{:?} vs {:?}",
        peak(&grown),
        peak(&kept)
    );
}
