//! The GPU gives the same packings as the CPU emulation, row for row (bit for bit). Its GPU
//! tests are `test_device!(name, gpu_only)` tests: `name::cuda` runs when a CUDA device is usable
//! and says plainly that it was skipped when not (with POLYRSA_REQUIRE_GPU=1 it fails instead).
//! On a GPU machine: tests/gpu-suite.sh (tests/common/mod.rs says how).

mod common;

use common::test_device;
use polyrsa::Backend;

test_device!(pipelines_equal_cpu_packings_bit_for_bit, gpu_only);
/// Both pipelines on the GPU make the CPU emulation's packing, bit for bit, in both precisions:
/// shapes x seeds, with a voxel cap that cuts splits short in some (two voxel sizes). GPU only:
/// on the CPU it would compare the CPU emulation with itself, for minutes on 2 cores; engine.rs's
/// both_pipelines_make_the_same_packing_bit_for_bit compares the CPU's two pipelines (and, on
/// the GPU, the GPU's with the CPU's, for other shapes and caps).
fn pipelines_equal_cpu_packings_bit_for_bit(backend: &mut dyn Backend) {
    use common::{assert_same_packing, both_pipelines, config, pack};
    use polyrsa::kernel::PrecisionKind;

    let on = backend.name();
    let mut compared = 0;
    for (shape, cells, added, cap, precision) in [
        ("dimer_x05", 40, 2048, None, PrecisionKind::F64),
        ("dimer_x09", 40, 2048, None, PrecisionKind::F64),
        ("fibrinogen", 8, 512, None, PrecisionKind::F64),
        ("disk", 50, 1024, None, PrecisionKind::F64),
        ("dimer_x05", 100, 4096, None, PrecisionKind::F64),
        (
            "dimer_x05",
            30,
            1024,
            Some(30 * 30 * 24),
            PrecisionKind::F64,
        ),
        ("dimer_x05", 40, 2048, None, PrecisionKind::F32),
        ("fibrinogen", 8, 512, None, PrecisionKind::F32),
        ("disk", 50, 1024, None, PrecisionKind::F32),
        ("dimer_x05", 100, 4096, None, PrecisionKind::F32),
        (
            "dimer_x05",
            30,
            1024,
            Some(30 * 30 * 24),
            PrecisionKind::F32,
        ),
    ] {
        for seed in [1u64, 2, 3] {
            let mut c = config(shape, cells, seed);
            c.precision = precision;
            c.added = added;
            if let Some(cap) = cap {
                c.voxel_cap = cap;
            }
            let cpu = pack(&c);
            let (device, thesis) = both_pipelines(&c, backend);
            let what = format!("{shape} {} seed {seed}", precision.name());
            assert!(cpu.saturated(), "{what}");
            assert_same_packing(&cpu, &device, &format!("{what}: {on} device"));
            assert_same_packing(&cpu, &thesis, &format!("{what}: {on} thesis"));
            compared += cpu.figures.len();
            eprintln!(
                "{shape} {cells}^2 {} seed {seed}: {} figures identical (cpu, {on} device, {on} thesis; {:.3} s / {:.3} s on {on})",
                precision.name(),
                cpu.figures.len(),
                device.total_seconds,
                thesis.total_seconds
            );
        }
    }
    assert!(compared > 10_000);
}

test_device!(two_workers_on_one_device_write_the_files_of_one, gpu_only);
/// Issue 12 on one GPU: two workers sharing it (`--devices 0,0`) make the series one worker
/// makes, file for file (each packing depends only on its seed). GPU only: shards.rs tests the
/// CPU's workers side by side (`--packings-at-once`) in seconds, where this takes a minute.
fn two_workers_on_one_device_write_the_files_of_one(backend: &mut dyn Backend) {
    use polyrsa::series::{Options, Plan};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let on = backend.name();
    let make = |name: &str, workers: usize| {
        let dir = common::scratch(&format!("{name}-{on}"));
        // on the GPU, select opens device 0 each time: the workers share it
        let mut backends: Vec<Box<dyn Backend>> = (0..workers)
            .map(|_| common::another_like(backend))
            .collect();
        let plan = Plan::fresh(common::config("dimer_x05", 100, 7), 6, &dir, false).unwrap();
        let quiet = Options {
            quiet: true,
            ..Options::default()
        };
        plan.run(&mut backends, &quiet, &Arc::new(AtomicBool::new(false)))
            .unwrap();
        dir
    };
    let (one, two) = (make("one-worker", 1), make("two-workers", 2));
    for seed in 7..13 {
        let file = format!("packing_{seed}.csv");
        let a = std::fs::read(one.join(&file)).unwrap();
        let b = std::fs::read(two.join(&file)).unwrap();
        assert!(a == b, "{file} differs between one and two workers");
    }
    eprintln!(
        "{on}: the 6 packings of two workers on one device equal those of one, byte for byte"
    );
}

test_device!(packings_batched_as_lanes_are_those_made_alone);
/// Issue 23: a series whose packings run as lanes of one device (`--packings-at-once` > 1, the
/// table launches of the packings in progress batched into one launch each) writes, file for
/// file, what one packing at a time writes, in both pipelines and both precisions, and the
/// launches were in fact batched.
fn packings_batched_as_lanes_are_those_made_alone(backend: &mut dyn Backend) {
    use polyrsa::kernel::PrecisionKind;
    use polyrsa::pipeline::PipelineKind;
    use polyrsa::series::{Options, Plan};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let on = backend.name();
    let quiet = Options {
        quiet: true,
        ..Options::default()
    };
    for (pipeline, precision, shape) in [
        (PipelineKind::Device, PrecisionKind::F64, "dimer_x05"),
        (PipelineKind::Device, PrecisionKind::F32, "config3"),
        (PipelineKind::Thesis, PrecisionKind::F64, "disk"),
    ] {
        let what = format!("{} {} {shape}", pipeline.name(), precision.name());
        let make = |name: &str, at_once: usize| {
            let dir = common::scratch(&format!("lanes-{name}-{on}"));
            let workers =
                polyrsa::backend::workers_with(common::another_like(backend), at_once, None, true)
                    .expect("workers");
            let mut workers = workers;
            let config = polyrsa::Config {
                pipeline,
                precision,
                ..common::config(shape, 30, 3)
            };
            let plan = Plan::fresh(config, 7, &dir, false).unwrap();
            plan.run(&mut workers, &quiet, &Arc::new(AtomicBool::new(false)))
                .unwrap();
            (dir, workers[0].lanes())
        };
        let (alone, none) = make("alone", 1);
        assert_eq!(none, None, "{what}: one at a time is no lane");
        let (lanes, batched) = make("three", 3);
        let counts = batched.expect("three at once are lanes");
        let (batches, launches) = (counts.batches, counts.batched);
        assert!(
            batches > 0 && launches >= 2 * batches,
            "{what}: {batches} batches of {launches} launches"
        );
        // fewer operations on the shared device than the packings asked for
        assert!(counts.made < counts.asked, "{what}: {counts:?}");
        for seed in 3..10 {
            let file = format!("packing_{seed}.csv");
            let a = std::fs::read(alone.join(&file)).unwrap();
            let b = std::fs::read(lanes.join(&file)).unwrap();
            assert!(a == b, "{what}: {file} differs between alone and as lanes");
        }
        eprintln!(
            "{on} {what}: 7 packings as 3 lanes ({launches} launches and scans in {batches} batched ones; {} device operations asked for, {} made) equal those made alone",
            counts.asked, counts.made
        );
    }
}

/// Without a usable GPU, `--backend cuda` is a runtime failure (exit 3) that names what is
/// missing, and `--backend auto` falls back to the CPU with a one-line warning.
#[test]
fn without_a_gpu_cuda_exits_3_and_auto_falls_back() {
    let dir = common::scratch("gpu-fallback");
    let run = |backend: &str| {
        std::process::Command::new(common::polyrsa_binary())
            .args([
                "run",
                "--world",
                "6",
                "--quiet",
                "--backend",
                backend,
                "--out",
            ])
            .arg(&dir)
            .output()
            .expect("polyrsa runs")
    };
    let cuda = run("cuda");
    if cuda.status.success() {
        eprintln!("SKIPPED without_a_gpu_cuda_exits_3_and_auto_falls_back: a GPU is usable here");
        return;
    }
    let stderr = String::from_utf8_lossy(&cuda.stderr);
    assert_eq!(cuda.status.code(), Some(3), "{stderr}");
    assert!(
        !dir.exists(),
        "a failed start must leave no empty --out behind"
    );
    assert!(
        [
            "libcuda",
            "libnvrtc",
            "device",
            "without the `cuda` feature"
        ]
        .iter()
        .any(|what| stderr.contains(what)),
        "the message must name what is missing: {stderr}"
    );
    let auto = run("auto");
    let stderr = String::from_utf8_lossy(&auto.stderr);
    assert!(auto.status.success(), "{stderr}");
    assert_eq!(stderr.matches("warning:").count(), 1, "{stderr}");
    assert!(stderr.contains("using the CPU emulation"), "{stderr}");
    let results = std::fs::read_to_string(dir.join("results.json")).unwrap();
    assert!(results.contains("\"backend\": \"cpu\""));
}

/// NVRTC accepts the kernels as the GPU backend feeds them, in both precisions (needs libnvrtc,
/// not a GPU: CI can install it from the nvidia-cuda-nvrtc wheel), and the f32 build is single
/// precision through and through: not one f64 register or instruction in its PTX. Skipped,
/// visibly, when libnvrtc is absent.
#[cfg(feature = "cuda")]
#[test]
fn nvrtc_compiles_the_kernels() {
    use polyrsa::backend::cuda;
    use polyrsa::kernel::PrecisionKind;
    if !cuda::nvrtc_present() {
        eprintln!("SKIPPED nvrtc_compiles_the_kernels: libnvrtc not found");
        return;
    }
    for arch in ["compute_61", "compute_80", "compute_89", "compute_90"] {
        for precision in [PrecisionKind::F64, PrecisionKind::F32] {
            let what = format!("{arch} {}", precision.name());
            // the widest build (a shape of 64 disks); the narrower ones differ in array sizes only
            let build = cuda::Build::new(precision, polyrsa::kernel::RSA_MAX_DISKS);
            let ptx = cuda::compile_kernels(arch, build).unwrap_or_else(|e| panic!("{what}: {e}"));
            let text = ptx.to_src();
            // every kernel of the table, named as the table names it, with its three parameters
            // (Params, the argument struct of the size the Rust side fills, the item count)
            for kernel in polyrsa::kernel::device::ALL {
                let entry = format!(".entry {}(", kernel.name);
                let start = text
                    .find(&entry)
                    .unwrap_or_else(|| panic!("{what}: no entry {}", kernel.name));
                let params = &text[start..start + text[start..].find(')').unwrap()];
                let arguments = format!("{}_param_1[{}]", kernel.name, kernel.arguments_size);
                assert!(
                    params.contains(&arguments)
                        && params.contains(".u32 ")
                        && !params.contains("_param_3"),
                    "{what}: {} takes other parameters than the table's:\n{params}",
                    kernel.name
                );
            }
            for kernel in polyrsa::kernel::SCAN_KERNELS {
                assert!(
                    text.contains(&format!(".entry {kernel}(")),
                    "{what}: no entry {kernel}"
                );
            }
            // --fmad=false: no fused multiply-add may appear in either precision
            assert!(
                !text.contains("fma.rn.f64") && !text.contains("fma.rn.f32"),
                "{what}: FMA contraction is not off"
            );
            let f64_lines: Vec<&str> = text.lines().filter(|l| l.contains(".f64")).collect();
            match precision {
                PrecisionKind::F32 => assert!(
                    f64_lines.is_empty(),
                    "{what}: {} PTX lines use f64, e.g. {:?}",
                    f64_lines.len(),
                    &f64_lines[..f64_lines.len().min(5)]
                ),
                PrecisionKind::F64 => assert!(!f64_lines.is_empty(), "{what}: no f64 at all"),
            }
            eprintln!(
                "{what}: {} PTX lines, {} of them f64",
                text.lines().count(),
                f64_lines.len()
            );
        }
    }
    // POLYRSA_NVRTC_DEFINES's defines reach the build: RSA_MIN_BLOCKS=2 asks every kernel for two
    // blocks per SM (PTX's .minnctapersm), which the default build does not; a malformed entry
    // is an error that names the variable
    let build = cuda::Build::new(PrecisionKind::F64, 2);
    let count = |extra: &str| {
        let text = cuda::compile_kernels_with("compute_90", build, extra)
            .unwrap()
            .to_src();
        (
            text.matches(".entry ").count(),
            text.matches(".minnctapersm 2").count(),
        )
    };
    assert_eq!(count("").1, 0);
    let (entries, bounded) = count("RSA_MIN_BLOCKS=2");
    assert!(entries > polyrsa::kernel::device::ALL.len());
    assert_eq!(bounded, entries, "every kernel asks for two blocks per SM");
    for bad in ["2=RSA", "RSA MIN=-1", "A=b;c", "=3"] {
        let error = cuda::compile_kernels_with("compute_90", build, bad).unwrap_err();
        assert!(
            error.to_string().contains(cuda::EXTRA_DEFINES),
            "{bad}: {error}"
        );
    }
}
