//! The GPU gives the same packings as the CPU emulation, row for row (bit for bit). Runs when a
//! CUDA device is usable and says plainly that it was skipped when not; build it with the
//! default features and run the test binary on a GPU machine.

mod common;

#[cfg(feature = "cuda")]
#[test]
fn gpu_packings_equal_cpu_packings_row_for_row() {
    use common::{config, pack};
    use polyrsa::backend::cuda::CudaBackend;
    use polyrsa::engine;

    let mut gpu = match CudaBackend::new() {
        Ok(backend) => backend,
        Err(reason) => {
            eprintln!(
                "SKIPPED gpu_packings_equal_cpu_packings_row_for_row: no usable GPU: {reason}"
            );
            return;
        }
    };
    eprintln!("GPU: {}", polyrsa::Backend::device(&gpu));
    let mut compared = 0;
    for (shape, cells, added) in [
        ("dimer_x05", 40, 2048),
        ("dimer_x09", 40, 2048),
        ("fibrinogen", 8, 512),
        ("disk", 50, 1024),
    ] {
        for seed in [1u64, 2, 3] {
            let mut c = config(shape, cells, seed);
            c.added = added;
            let cpu = pack(&c);
            let on_gpu = engine::run(&c, &mut gpu, None, &mut |_| {}).expect("GPU run");
            assert!(cpu.saturated() && on_gpu.saturated(), "{shape} seed {seed}");
            assert_eq!(
                cpu.figures.len(),
                on_gpu.figures.len(),
                "{shape} seed {seed}: figure counts differ"
            );
            for (row, (a, b)) in cpu.figures.iter().zip(&on_gpu.figures).enumerate() {
                let same = a.x.to_bits() == b.x.to_bits()
                    && a.y.to_bits() == b.y.to_bits()
                    && a.angle.to_bits() == b.angle.to_bits();
                assert!(
                    same,
                    "{shape} seed {seed}: row {row} differs: cpu {a:?} gpu {b:?}"
                );
            }
            assert_eq!(cpu.iterations.len(), on_gpu.iterations.len());
            for (a, b) in cpu.iterations.iter().zip(&on_gpu.iterations) {
                assert_eq!(
                    a.data.voxel_num, b.data.voxel_num,
                    "{shape} seed {seed}: voxel counts differ"
                );
            }
            compared += cpu.figures.len();
            eprintln!(
                "{shape} seed {seed}: {} figures identical",
                cpu.figures.len()
            );
        }
    }
    assert!(compared > 10_000);
}

#[cfg(not(feature = "cuda"))]
#[test]
fn gpu_packings_equal_cpu_packings_row_for_row() {
    eprintln!(
        "SKIPPED gpu_packings_equal_cpu_packings_row_for_row: built without the `cuda` feature"
    );
}

/// Without a usable GPU, `--backend cuda` is a runtime failure (exit 3) that names what is
/// missing, and `--backend auto` falls back to the CPU with a one-line warning.
#[test]
fn without_a_gpu_cuda_exits_3_and_auto_falls_back() {
    let dir = std::env::temp_dir().join(format!("polyrsa-gpu-fallback-{}", std::process::id()));
    let run = |backend: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_polyrsa"))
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

/// NVRTC accepts the kernels as the GPU backend feeds them (needs libnvrtc, not a GPU: CI can
/// install it from the nvidia-cuda-nvrtc wheel). Skipped, visibly, when libnvrtc is absent.
#[cfg(feature = "cuda")]
#[test]
fn nvrtc_compiles_the_kernels() {
    use polyrsa::backend::cuda;
    if !cuda::nvrtc_present() {
        eprintln!("SKIPPED nvrtc_compiles_the_kernels: libnvrtc not found");
        return;
    }
    for arch in ["compute_80", "compute_90"] {
        let ptx = cuda::compile_kernels(arch).unwrap_or_else(|e| panic!("{arch}: {e}"));
        let text = ptx.to_src();
        for kernel in polyrsa::backend::KERNELS {
            assert!(
                text.contains(&format!(".entry {kernel}(")),
                "{arch}: no entry {kernel}"
            );
        }
        // --fmad=false: no fused multiply-add may appear in double precision
        assert!(
            !text.contains("fma.rn.f64"),
            "{arch}: FMA contraction is not off"
        );
    }
}
