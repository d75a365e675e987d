//! The GPU-only code compiles on any machine: the host compiler reads kernels/stages.cu (with
//! its headers spliced in exactly as NVRTC receives them) under a shim that defines the CUDA
//! qualifiers and built-ins, so a syntax or type error in a kernel fails CI without a GPU.

mod common;

use std::process::Command;

fn compiler() -> String {
    std::env::var("CXX").unwrap_or_else(|_| "g++".to_string())
}

#[test]
fn stages_cu_compiles_under_the_host_shim() {
    let dir = common::scratch("kernels");
    std::fs::create_dir_all(&dir).unwrap();
    let source = dir.join("stages_spliced.cu");
    std::fs::write(&source, polyrsa::kernel::kernel_source()).unwrap();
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
    let source = polyrsa::kernel::kernel_source();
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
    assert!(source.contains("RSA_KERNEL_LIST(RSA_DEFINE_KERNEL)"));
    for kernel in polyrsa::kernel::SCAN_KERNELS {
        assert!(
            source.contains(&format!("RSA_KERNEL {kernel}(")),
            "{kernel}"
        );
    }
    assert!(source.contains("#define RSA_BLOCK_SIZE 512"));
}

/// The preprocessed stages.cu defines a `__global__` wrapper for every kernel of the table, by
/// the name the GPU loads it by, taking the table's argument struct.
#[test]
fn every_kernel_of_the_table_has_its_gpu_wrapper() {
    let dir = common::scratch("wrappers");
    std::fs::create_dir_all(&dir).unwrap();
    let source = dir.join("stages_spliced.cu");
    std::fs::write(&source, polyrsa::kernel::kernel_source()).unwrap();
    let shim = concat!(env!("CARGO_MANIFEST_DIR"), "/kernels/cuda_shim.h");
    let output = Command::new(compiler())
        .args(["-E", "-P", "-x", "c++", "-include", shim])
        .arg(&source)
        .output()
        .expect("a C++ compiler (g++) is installed");
    std::fs::remove_dir_all(&dir).ok();
    assert!(output.status.success());
    let expanded = String::from_utf8_lossy(&output.stdout);
    let mut names = std::collections::BTreeSet::new();
    for (index, kernel) in polyrsa::kernel::device::ALL.iter().enumerate() {
        assert_eq!(kernel.index, index, "{}: out of place", kernel.name);
        assert!(names.insert(kernel.name), "{} twice", kernel.name);
        let wrapper = format!("{}(Params params, rsa_", kernel.name);
        assert!(expanded.contains(&wrapper), "no GPU wrapper {wrapper}");
    }
}

/// The Rust mirrors of the argument structs that build.rs writes have C's sizes, list by list.
#[test]
fn the_argument_structs_have_the_layout_of_c() {
    assert_eq!(
        polyrsa::kernel::device::ARGUMENT_SIZES.to_vec(),
        polyrsa::kernel::device::c_argument_sizes()
    );
}
