//! The bottom layer: the kernels' interface, shared by every other module. The C structs of
//! kernels/rsa.h (bindgen's mirror, `rsa_sys`), the kernel sources and names that NVRTC gets,
//! and the kernels' single-item functions on the host (the same C, built by build.rs), so that
//! host stage C, the neighbour grid, pictures and tests use the kernels' own rules rather than
//! a second copy in Rust.

pub mod device;
pub mod lanes;
mod precision;
#[allow(clippy::all)]
mod rsa_sys;
#[allow(clippy::all)]
mod rsa_sys_single;

pub use precision::{
    single_margins, Arrays, Double, HostArrays, HostKernels, Precision, PrecisionKind, Single,
    SingleArrays,
};
/// The double build's types: world coordinates, what the host keeps and shows.
pub use rsa_sys::{
    Figure, Params, Voxel, RSA_BLOCK_SIZE, RSA_BOUNDARY_FREE, RSA_BOUNDARY_PERIODIC,
    RSA_BOUNDARY_WALL, RSA_CANDIDATE_ACCEPTED, RSA_CANDIDATE_REJECTED_EXISTING,
    RSA_CANDIDATE_REJECTED_NEW, RSA_CANDIDATE_UNDECIDED, RSA_COUNTERS, RSA_COUNTER_ACCEPTED,
    RSA_COUNTER_COVER_DEPTH, RSA_COUNTER_ERROR, RSA_COUNTER_KEPT, RSA_COUNTER_KEPT_FINE,
    RSA_COUNTER_ROUNDS_MORE, RSA_COUNTER_SPLIT_BEGIN, RSA_COUNTER_SPLIT_END, RSA_COUNTER_UNDECIDED,
    RSA_ERROR_CELL_FULL, RSA_MAX_COVER_DEPTH, RSA_MAX_DISKS, RSA_X_BUCKETS,
};

const SOURCES: [(&str, &str); 6] = [
    ("rsa.h", include_str!("../../kernels/rsa.h")),
    ("kernels.h", include_str!("../../kernels/kernels.h")),
    ("philox.h", include_str!("../../kernels/philox.h")),
    ("geometry.h", include_str!("../../kernels/geometry.h")),
    ("stages.h", include_str!("../../kernels/stages.h")),
    ("stages.cu", include_str!("../../kernels/stages.cu")),
];

/// The single build's types (cell-relative positions, kernels/rsa.h).
pub mod single {
    pub use super::rsa_sys_single::{Figure, Params, Voxel};
}

/// The block-level kernels of stages.cu beside the kernel table: the GPU's scan, and its
/// batched form for lanes (the CPU emulation scans on the host).
pub const SCAN_KERNELS: [&str; 4] = [
    "rsa_scan_tiles",
    "rsa_scan_add",
    "rsa_batch_scan_tiles",
    "rsa_batch_scan_add",
];

/// stages.cu with its headers spliced in place of the `#include "..."` lines (NVRTC takes one
/// string; the include guards are kept, and each header goes in once).
pub fn kernel_source() -> String {
    fn splice(name: &str, out: &mut String, done: &mut Vec<String>) {
        if done.iter().any(|d| d == name) {
            return;
        }
        done.push(name.to_string());
        let text = SOURCES
            .iter()
            .find(|(n, _)| *n == name)
            .map_or("", |(_, t)| t);
        for line in text.lines() {
            let included = line
                .trim()
                .strip_prefix("#include \"")
                .and_then(|rest| rest.strip_suffix('"'));
            match included {
                Some(header) if SOURCES.iter().any(|(n, _)| *n == header) => {
                    splice(header, out, done)
                }
                _ => {
                    out.push_str(line);
                    out.push('\n');
                }
            }
        }
    }
    let mut out = String::new();
    splice("stages.cu", &mut out, &mut Vec::new());
    out
}

/// The kernels' overlap test, double build (tests and pictures; host stage C goes through
/// [`Precision::HOST`], so that B and C agree to the last bit in either precision).
pub fn figures_overlap(params: &Params, a: &Figure, b: &Figure) -> bool {
    // SAFETY: plain reads of three valid structs.
    unsafe { (Double::HOST.figures_overlap)(params, a, b) != 0 }
}

/// The kernels' stage-E test of one fine voxel against one figure, without the grid (tests).
pub fn voxel_blocked_by<P: Precision>(
    params: &P::Params,
    voxel: &P::Voxel,
    figure: &P::Figure,
) -> bool {
    // SAFETY: plain reads of three valid structs; disk_count <= RSA_MAX_DISKS is checked at setup.
    unsafe { (P::HOST.voxel_blocked_by)(params, voxel, figure) != 0 }
}

/// Does stage E's certificate for the union of the figures of `grid` remove the voxel (of the
/// fine size)? (the kernels' rsa_voxel_union_blocked, for tests)
pub fn voxel_union_blocked<P: Precision>(
    params: &P::Params,
    voxel: &P::Voxel,
    figures: &[P::Figure],
    grid: &crate::grid::NeighbourGrid,
) -> bool {
    // SAFETY: the grid's lists index `figures` (the grid was built from them) and hold
    // `params.cell_capacity` slots per cell, as the C function reads them.
    unsafe {
        (P::HOST.voxel_union_blocked)(
            params,
            voxel,
            figures.as_ptr(),
            grid.counts.as_ptr(),
            grid.entries.as_ptr(),
        ) != 0
    }
}

/// Does stage B reject `figure` for the box's walls (the kernels' rsa_outside_wall; false unless
/// the boundary is a wall)? (for tests)
pub fn outside_wall<P: Precision>(params: &P::Params, figure: &P::Figure) -> bool {
    // SAFETY: plain reads of two valid structs.
    unsafe { (P::HOST.outside_wall)(params, figure) != 0 }
}

/// Does stage E's wall test remove the voxel (of the fine size)? (rsa_box_outside_wall, for tests)
pub fn voxel_outside_wall<P: Precision>(params: &P::Params, voxel: &P::Voxel) -> bool {
    // SAFETY: plain reads of two valid structs.
    unsafe { (P::HOST.voxel_outside_wall)(params, voxel) != 0 }
}

/// The kernels' own sine and cosine, in the build's precision (for tests).
pub fn sincos<P: Precision>(angle: P::Real) -> (P::Real, P::Real) {
    let (mut s, mut c) = (P::Real::default(), P::Real::default());
    // SAFETY: writes two reals through valid pointers.
    unsafe { (P::HOST.sincos)(angle, &mut s, &mut c) };
    (s, c)
}

extern "C" {
    fn rsa_cpu_philox(counter: *const u32, key: *const u32, out: *mut u32);
}

/// The kernels' Philox4x32-10 of one block (for the known-answer test).
pub fn philox(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut out = [0; 4];
    // SAFETY: fixed-size arrays of the lengths the C function reads and writes.
    unsafe { rsa_cpu_philox(counter.as_ptr(), key.as_ptr(), out.as_mut_ptr()) };
    out
}

/// Does a figure of `grid` from index `first_figure` on overlap `candidate`? (the kernels'
/// rsa_overlaps_placed: stage B's test, limited to the newer figures; host stage C asks it)
pub fn overlaps_placed<P: Precision>(
    params: &P::Params,
    figures: &[P::Figure],
    grid: &crate::grid::NeighbourGrid,
    candidate: &P::Figure,
    first_figure: u32,
) -> bool {
    // SAFETY: the grid's lists index `figures` (the grid was built from them) and hold
    // `params.cell_capacity` slots per cell, as the C function reads them.
    unsafe {
        (P::HOST.overlaps_placed)(
            params,
            figures.as_ptr(),
            grid.counts.as_ptr(),
            grid.entries.as_ptr(),
            candidate,
            first_figure,
        ) != 0
    }
}

/// The neighbour-grid cell a figure lies in (the kernels' rule, either build).
pub fn figure_cell<P: Precision>(params: &P::Params, figure: &P::Figure) -> u32 {
    // SAFETY: plain reads of two valid structs.
    unsafe { (P::HOST.figure_cell)(params, figure) }
}

/// Runs kernel `kernel` of build P on the host, on this thread, over `items` items (the few
/// host uses of a kernel outside a pipeline: pictures, a fresh packing's voxels).
///
/// # Safety
/// `arguments` is the kernel's raw argument struct, whose addresses are host pointers to arrays
/// holding every element the kernel indexes for these items.
unsafe fn run_on_host<P: Precision, R>(
    kernel: &device::KernelInfo,
    params: &P::Params,
    arguments: &R,
    items: usize,
) {
    (kernel.host(P::KIND))(
        (params as *const P::Params).cast(),
        (arguments as *const R).cast(),
        0,
        items as u32,
    )
}

/// The initial voxels, one per cell (the kernels' rule, either build).
pub fn initial_voxels<P: Precision>(params: &P::Params, cells: usize) -> Vec<P::Voxel> {
    let mut voxels = vec![P::Voxel::default(); cells];
    let arguments = device::InitialVoxelsRaw {
        voxels: voxels.as_mut_ptr() as u64,
    };
    // SAFETY: writes voxels [0, cells) of a buffer that long.
    unsafe { run_on_host::<P, _>(device::INITIAL_VOXELS.info(), params, &arguments, cells) };
    voxels
}

/// Voxels one split makes of one: 8 (halved x, y and angle), or 4 for a shape that looks the
/// same at every angle, whose angle is never split (the kernels' rsa_children).
pub fn children(params: &Params) -> u64 {
    // SAFETY: a plain read of a valid struct.
    unsafe { (Double::HOST.children)(params) as u64 }
}

/// Stage D on the host, one thread: the voxels [begin, end) split into [`children`] each
/// (pictures).
pub fn split_voxels(params: &Params, voxels: &[Voxel], begin: u32, end: u32) -> Vec<Voxel> {
    let after = voxels.len() + (children(params) as usize - 1) * (end - begin) as usize;
    let mut out = vec![Voxel::default(); after];
    let arguments = device::SplitVoxelsRaw {
        voxels: voxels.as_ptr() as u64,
        split_begin: begin,
        split_end: end,
        split: out.as_mut_ptr() as u64,
    };
    // SAFETY: rsa_split_voxel writes each voxel's outputs inside the `after` voxels of `out`.
    unsafe {
        run_on_host::<Double, _>(
            device::SPLIT_VOXELS.info(),
            params,
            &arguments,
            voxels.len(),
        )
    };
    out
}
