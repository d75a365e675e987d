//! Helpers shared by the integration tests: an independent brute-force geometry (the standard
//! library's sin/cos, every pair, no grid), a quick way to run a packing, and `test_device!`,
//! which makes one packing-level test body into a test for every backend.
//!
//! # Tests for every backend
//!
//! `test_device!(name);` next to `fn name(backend: &mut dyn polyrsa::Backend)` makes the tests
//! `name::cpu` and `name::cuda` (as candle's `test_device!` does). `name::cpu` always runs.
//! `name::cuda` runs the body on the GPU when `polyrsa::backend::select(BackendKind::Cuda)`
//! opens one, and otherwise prints `SKIPPED name::cuda: ...` and passes, so that CI (no GPU,
//! `--no-default-features`) runs the CPU variants only. With `POLYRSA_REQUIRE_GPU=1` a missing
//! GPU fails every cuda variant instead (as HOOMD-blue's GPU-required fixture does): on a GPU
//! machine a skip must not pass for a result. Tests that run the binary take the backend's name
//! (`backend.name()`) as their `--backend`. `test_device!(name, gpu_only);` makes `name::cuda`
//! alone, for a body whose CPU variant would only repeat another test at great cost.
//!
//! # The GPU suite
//!
//! Every cuda variant of every test file, on a GPU machine, in one command:
//!
//! ```text
//! tests/gpu-suite.sh build target/gpu-suite   # here: release test binaries with the cuda feature
//! tests/gpu-suite.sh run target/gpu-suite     # there: POLYRSA_REQUIRE_GPU=1, one test at a time
//! ```
//!
//! `build` runs `cargo test --release --no-run`, copies the test binaries and the polyrsa
//! binary (stripped of debug information, to travel light) into the folder; `run` runs each test
//! binary's `::cuda` tests with `POLYRSA_REQUIRE_GPU=1`,
//! `LD_LIBRARY_PATH=/usr/local/cuda/lib64` and `--test-threads=1` (one GPU, one test at a time),
//! points the tests that run the binary at the folder's polyrsa (`POLYRSA_BIN`: the path cargo
//! compiled in is this machine's) and prints a line for each binary with GPU tests, its
//! failures, and a total; it exits non-zero if any test failed or none ran. The folder is about
//! 36 MB; through the device machine: carry `target/gpu-suite`, run
//! `LOGS=$OUT tests/gpu-suite.sh run target/gpu-suite` (the logs come back).
// each test file takes what it needs of these (and some not the macro)
#![allow(dead_code, unused_macros)]

use polyrsa::backend::cpu::CpuBackend;
use polyrsa::engine::{self, Config, Outcome};
use polyrsa::{Backend, BackendKind, Figure, Shape};

/// `test_device!(name);` turns `fn name(backend: &mut dyn polyrsa::Backend)` into the tests
/// `name::cpu` and `name::cuda` (see the module's documentation). Attributes before the name
/// (`#[ignore = "..."]`, say) go to both tests.
///
/// `test_device!(name, gpu_only);` makes `name::cuda` alone, for a body whose CPU variant would
/// only repeat another test at great cost (a comparison of the GPU with the CPU emulation would
/// compare the CPU with itself); say at the body which test covers the CPU.
macro_rules! test_device {
    ($(#[$attribute:meta])* $name:ident) => {
        mod $name {
            $(#[$attribute])*
            #[test]
            fn cpu() {
                $crate::common::on_backend(
                    polyrsa::BackendKind::Cpu,
                    concat!(stringify!($name), "::cpu"),
                    super::$name,
                );
            }

            $crate::common::test_device!(@cuda $(#[$attribute])* $name);
        }
    };
    ($(#[$attribute:meta])* $name:ident, gpu_only) => {
        mod $name {
            $crate::common::test_device!(@cuda $(#[$attribute])* $name);
        }
    };
    (@cuda $(#[$attribute:meta])* $name:ident) => {
        $(#[$attribute])*
        #[test]
        fn cuda() {
            $crate::common::on_backend(
                polyrsa::BackendKind::Cuda,
                concat!(stringify!($name), "::cuda"),
                super::$name,
            );
        }
    };
}
#[allow(unused_imports)] // in the test files that have no test per backend
pub(crate) use test_device;

/// Whether `POLYRSA_REQUIRE_GPU=1`: a GPU test without a GPU then fails instead of skipping.
pub fn gpu_required() -> bool {
    std::env::var("POLYRSA_REQUIRE_GPU").is_ok_and(|value| value == "1")
}

/// The backend of `kind` for the test `test`; None (with a note on stderr) when the test skips
/// because no GPU is usable. Panics, naming the cause, when `POLYRSA_REQUIRE_GPU=1` and the GPU
/// cannot be opened.
pub fn backend_for(kind: BackendKind, test: &str) -> Option<Box<dyn Backend>> {
    let warn = &mut |line: &str| eprintln!("{test}: {line}");
    match (polyrsa::backend::select(kind, warn), kind) {
        (Ok(backend), BackendKind::Cpu) => Some(backend),
        (Ok(backend), _) => {
            eprintln!("{test}: on {}", backend.device());
            Some(backend)
        }
        (Err(error), BackendKind::Cpu) => panic!("{test}: the CPU backend: {error}"),
        (Err(error), _) if gpu_required() => panic!(
            "{test}: POLYRSA_REQUIRE_GPU=1 but no usable GPU: {error} (unset it to skip the \
             GPU tests where there is no GPU)"
        ),
        (Err(error), _) => {
            // straight to stderr, past libtest's capture (which hides a passing test's
            // eprintln!): a skip must show in every run's log, not pass for a GPU result
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED {test}: no usable GPU ({error}); POLYRSA_REQUIRE_GPU=1 makes this a \
                 failure"
            );
            None
        }
    }
}

/// Runs `body` on the backend of `kind` (what `test_device!` expands to), or skips it as
/// `backend_for` says.
pub fn on_backend(kind: BackendKind, test: &str, body: fn(&mut dyn Backend)) {
    if let Some(mut backend) = backend_for(kind, test) {
        body(backend.as_mut());
    }
}

/// The kind of `backend`, from its name ("cpu" or "cuda").
pub fn kind_of(backend: &dyn Backend) -> BackendKind {
    match backend.name() {
        "cpu" => BackendKind::Cpu,
        "cuda" => BackendKind::Cuda,
        other => panic!("a backend named {other:?}"),
    }
}

/// Another backend of `backend`'s kind (a series' second worker: on the GPU, the same device).
pub fn another_like(backend: &dyn Backend) -> Box<dyn Backend> {
    polyrsa::backend::select(kind_of(backend), &mut |_| {}).expect("a second backend of the kind")
}

/// Whether `backend` is the CPU emulation (the reference the other backends must match).
pub fn is_cpu(backend: &dyn Backend) -> bool {
    backend.name() == "cpu"
}

pub fn config(shape: &str, cells: u32, seed: u64) -> Config {
    Config {
        shape: Shape::builtin(shape).expect("builtin shape"),
        cells_x: cells,
        cells_y: cells,
        seed,
        ..Config::default()
    }
}

/// The packing of `config` on the CPU emulation.
pub fn pack(config: &Config) -> Outcome {
    engine::run(config, &mut CpuBackend::new(), None, &mut |_| {}).expect("run")
}

/// The packing of `config` on `backend`.
pub fn pack_on(config: &Config, backend: &mut dyn Backend) -> Outcome {
    engine::run(config, backend, None, &mut |_| {}).expect("run")
}

/// On a backend other than the CPU emulation, `outcome` (made there from `config`) must be the
/// CPU emulation's packing of `config`, bit for bit; on the CPU there is nothing to compare.
pub fn assert_matches_cpu(config: &Config, backend: &dyn Backend, outcome: &Outcome, what: &str) {
    if !is_cpu(backend) {
        assert_same_packing(
            &pack(config),
            outcome,
            &format!("{what}: cpu vs {}", backend.name()),
        );
    }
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
/// The polyrsa binary the tests run: `POLYRSA_BIN` where set (tests/gpu-suite.sh sets it: test
/// binaries carried to another machine find it there), else the one cargo built with them.
pub fn polyrsa_binary() -> std::path::PathBuf {
    match std::env::var_os("POLYRSA_BIN") {
        Some(path) => path.into(),
        None => env!("CARGO_BIN_EXE_polyrsa").into(),
    }
}

pub fn polyrsa(args: &[&str]) -> std::process::Output {
    std::process::Command::new(polyrsa_binary())
        .args(args)
        .output()
        .expect("polyrsa runs")
}

/// A scratch folder's path (not created: a test of `--out` may need it absent), unique to this
/// test process, removed with everything in it when the guard drops: at the end of the test and
/// also when it fails (the panic unwinds through the drop), so that test runs leave nothing in
/// the temporary folder. `POLYRSA_KEEP_SCRATCH=1` keeps them, to look into a failure. The guard
/// derefs to its `PathBuf`, so `&dir` serves where a `&Path` or `&PathBuf` is wanted.
pub struct Scratch(std::path::PathBuf);

impl Scratch {
    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl std::ops::Deref for Scratch {
    type Target = std::path::PathBuf;
    fn deref(&self) -> &std::path::PathBuf {
        &self.0
    }
}

impl AsRef<std::path::Path> for Scratch {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::env::var_os("POLYRSA_KEEP_SCRATCH").is_none() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A scratch folder for `name`, unique to this test process and empty (see [`Scratch`]).
pub fn scratch(name: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("polyrsa-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    Scratch(dir)
}

/// `polyrsa run --backend cpu --quiet --out DIR EXTRA...`, returning its output.
pub fn run_in(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    run_on("cpu", dir, extra)
}

/// `polyrsa run --backend BACKEND --quiet --out DIR EXTRA...`, returning its output.
pub fn run_on(backend: &str, dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "run",
        "--backend",
        backend,
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    polyrsa(&args)
}

/// As `run_in`, and the run must succeed.
pub fn run_into(dir: &std::path::Path, extra: &[&str]) {
    run_into_on("cpu", dir, extra);
}

/// As `run_on`, and the run must succeed.
pub fn run_into_on(backend: &str, dir: &std::path::Path, extra: &[&str]) {
    let output = run_on(backend, dir, extra);
    assert!(
        output.status.success(),
        "polyrsa run --backend {backend} {extra:?}: {}",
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
                x.data.placed
            ),
            (
                y.data.voxel_num,
                y.data.voxel_fraction.to_bits(),
                y.data.placed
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

/// The rows of a CSV file after its header, as numbers (an empty field reads as NaN).
pub fn read_csv(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// The names in `dir`, sorted.
pub fn names(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Reads `child`'s stderr up to the first line holding `marker` (panics if it ends first): the
/// lines read, that one last. The rest of stderr stays for the caller.
pub fn stderr_until(
    child: &mut std::process::Child,
    marker: &str,
) -> (
    Vec<String>,
    std::io::Lines<std::io::BufReader<std::process::ChildStderr>>,
) {
    use std::io::BufRead;
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let mut seen = Vec::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        let found = line.contains(marker);
        seen.push(line);
        if found {
            break;
        }
    }
    assert!(
        seen.last().is_some_and(|l| l.contains(marker)),
        "never saw {marker:?}: {seen:?}"
    );
    (seen, lines)
}
