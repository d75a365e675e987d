//! The GPU-only code compiles on any machine: the host compiler reads kernels/stages.cu (with
//! its headers spliced in exactly as NVRTC receives them) under a shim that defines the CUDA
//! qualifiers and built-ins, so a syntax or type error in a kernel fails CI without a GPU.

use std::process::Command;

fn compiler() -> String {
    std::env::var("CXX").unwrap_or_else(|_| "g++".to_string())
}

#[test]
fn stages_cu_compiles_under_the_host_shim() {
    let dir = std::env::temp_dir().join(format!("polyrsa-kernels-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let source = dir.join("stages_spliced.cu");
    std::fs::write(&source, polyrsa::backend::kernel_source()).unwrap();
    let shim = concat!(env!("CARGO_MANIFEST_DIR"), "/kernels/cuda_shim.h");
    let output = Command::new(compiler())
        .args([
            "-fsyntax-only",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-x",
            "c++",
            "-include",
            shim,
        ])
        .arg(&source)
        .output()
        .expect("a C++ compiler (g++) is installed");
    assert!(
        output.status.success(),
        "stages.cu does not compile:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn the_spliced_source_holds_every_header_once_and_every_kernel() {
    let source = polyrsa::backend::kernel_source();
    assert!(
        !source.contains("#include \""),
        "an include was left for NVRTC, which has no headers"
    );
    for guard in [
        "POLYRSA_RSA_H",
        "POLYRSA_PHILOX_H",
        "POLYRSA_GEOMETRY_H",
        "POLYRSA_STAGES_H",
    ] {
        assert_eq!(
            source.matches(&format!("#define {guard}")).count(),
            1,
            "{guard}"
        );
    }
    for kernel in polyrsa::backend::KERNELS {
        assert!(
            source.contains(&format!("RSA_KERNEL {kernel}(")),
            "{kernel}"
        );
    }
    assert!(source.contains("#define RSA_BLOCK_SIZE 512"));
}
