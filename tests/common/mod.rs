//! Helpers shared by the integration tests: an independent brute-force geometry (the standard
//! library's sin/cos, every pair, no grid) and a quick way to run a packing.
#![allow(dead_code)]

use polyrsa::backend::cpu::CpuBackend;
use polyrsa::engine::{self, Config, Outcome};
use polyrsa::{Figure, Shape};

pub fn config(shape: &str, cells: u32, seed: u64) -> Config {
    Config {
        shape: Shape::builtin(shape).expect("builtin shape"),
        cells_x: cells,
        cells_y: cells,
        seed,
        ..Config::default()
    }
}

pub fn pack(config: &Config) -> Outcome {
    engine::run(config, &mut CpuBackend::new(), None, &mut |_| {}).expect("run")
}

/// Disk centres and radii of a figure, computed here and not by the kernels.
pub fn disks_of(shape: &Shape, f: &Figure) -> Vec<(f64, f64, f64)> {
    let (s, c) = f.angle.sin_cos();
    shape
        .disks()
        .iter()
        .map(|d| (f.x + d.x * c - d.y * s, f.y + d.x * s + d.y * c, d.r))
        .collect()
}

fn minimum_image(d: f64, length: f64) -> f64 {
    d - length * (d / length).round()
}

/// Largest relative overlap 1 - distance/(r1 + r2) over the disk pairs of two figures in a
/// periodic world (every disk pair, every figure: no shortcut that could hide a bug).
pub fn overlap_depth(shape: &Shape, world: (f64, f64), a: &Figure, b: &Figure) -> f64 {
    let da = disks_of(shape, a);
    let db = disks_of(shape, b);
    let mut depth = f64::NEG_INFINITY;
    for &(ax, ay, ar) in &da {
        for &(bx, by, br) in &db {
            let dx = minimum_image(bx - ax, world.0);
            let dy = minimum_image(by - ay, world.1);
            depth = depth.max(1.0 - (dx * dx + dy * dy).sqrt() / (ar + br));
        }
    }
    depth
}

/// Every overlapping pair, by brute force over all pairs.
pub fn brute_force_overlaps(
    shape: &Shape,
    world: (f64, f64),
    figures: &[Figure],
) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for i in 0..figures.len() {
        for j in i + 1..figures.len() {
            if overlap_depth(shape, world, &figures[i], &figures[j]) > 1e-12 {
                pairs.push((i, j));
            }
        }
    }
    pairs
}

/// The polyrsa binary of this build, run with `args`.
pub fn polyrsa(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_polyrsa"))
        .args(args)
        .output()
        .expect("polyrsa runs")
}

/// An empty scratch folder name, unique to this test process.
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("polyrsa-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// `polyrsa run --backend cpu --quiet --out DIR EXTRA...`, returning its output.
pub fn run_in(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "run",
        "--backend",
        "cpu",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    polyrsa(&args)
}

/// As `run_in`, and the run must succeed.
pub fn run_into(dir: &std::path::Path, extra: &[&str]) {
    let output = run_in(dir, extra);
    assert!(
        output.status.success(),
        "polyrsa run {extra:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Asserts that two runs made the same packing bit for bit: every figure, every placement time,
/// the voxel count and fine size of every iteration, the voxels left.
pub fn assert_same_packing(a: &Outcome, b: &Outcome, what: &str) {
    assert_eq!(
        a.figures.len(),
        b.figures.len(),
        "{what}: figure counts differ"
    );
    for (row, (x, y)) in a.figures.iter().zip(&b.figures).enumerate() {
        let same = x.x.to_bits() == y.x.to_bits()
            && x.y.to_bits() == y.y.to_bits()
            && x.angle.to_bits() == y.angle.to_bits();
        assert!(same, "{what}: row {row} differs: {x:?} against {y:?}");
    }
    let bits = |t: &[f64]| t.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&a.times),
        bits(&b.times),
        "{what}: placement times differ"
    );
    assert_eq!(
        a.iterations.len(),
        b.iterations.len(),
        "{what}: iteration counts differ"
    );
    for (i, (x, y)) in a.iterations.iter().zip(&b.iterations).enumerate() {
        assert_eq!(
            (
                x.data.voxel_num,
                x.data.voxel_fraction.to_bits(),
                x.data.added
            ),
            (
                y.data.voxel_num,
                y.data.voxel_fraction.to_bits(),
                y.data.added
            ),
            "{what}: iteration {i} differs"
        );
    }
    assert_eq!(a.stop, b.stop, "{what}: stop reasons differ");
    assert_eq!(
        a.params.fine_voxels, b.params.fine_voxels,
        "{what}: fine voxels differ"
    );
    assert_eq!(
        a.remaining_voxels.len(),
        b.remaining_voxels.len(),
        "{what}: voxels left differ"
    );
}

/// The same packing on one backend with both pipelines.
pub fn both_pipelines(config: &Config, backend: &mut dyn polyrsa::Backend) -> (Outcome, Outcome) {
    use polyrsa::pipeline::PipelineKind;
    let mut run = |pipeline| {
        let c = Config {
            pipeline,
            ..config.clone()
        };
        engine::run(&c, backend, None, &mut |_| {}).expect("run")
    };
    (run(PipelineKind::Device), run(PipelineKind::Thesis))
}
