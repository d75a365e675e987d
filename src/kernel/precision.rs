//! The two builds of the kernels (`--precision`): double, with world coordinates, and single,
//! with cell-relative positions (kernels/rsa.h explains why). Both come from one source: NVRTC
//! gets `-DRSA_SINGLE` for the single build, and build.rs compiles kernels/cpu.c once per
//! precision (`rsa_cpu_*` and `rsa_cpu32_*`). The host keeps its own [`Params`] in double and
//! world units; a pipeline turns it into its build's parameters ([`Precision::kernel_params`])
//! and its arrays into world coordinates ([`Precision::figure_in_world`]) when they come down.

use std::fmt::Debug;

use super::device::Element;
use super::{rsa_sys, rsa_sys_single};
use super::{Figure, Params, Voxel};

/// `--precision`: the arithmetic of every kernel (src/cli.rs gives clap its names and help).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PrecisionKind {
    /// single precision, cell-relative positions (GPUs whose FP64 is slow: GeForce, laptops)
    F32,
    /// double precision, world coordinates (GPUs with fast FP64, and the CPU)
    F64,
}

impl PrecisionKind {
    pub fn name(self) -> &'static str {
        match self {
            PrecisionKind::F32 => "f32",
            PrecisionKind::F64 => "f64",
        }
    }

    /// The `auto` choice for a GPU of compute capability `major.minor`: f64 where FP64 runs at
    /// half the FP32 rate (the data-centre parts: 6.0, 7.0, 8.0, 9.0), f32 on the others
    /// (1/32 to 1/64 of it: GeForce, laptops, the workstation Ada and Blackwell parts).
    pub fn for_compute_capability(major: u32, minor: u32) -> PrecisionKind {
        match (major, minor) {
            (6, 0) | (7, 0) | (8, 0) | (9, 0) => PrecisionKind::F64,
            _ => PrecisionKind::F32,
        }
    }
}

/// The single build's margins (kernels/rsa.h), in lengths: (overlap, voxel). Every coordinate
/// in a test lies within two cells of its frame's origin, so float rounds it by about 2^-24 of
/// the scale S = cell size + shape diameter, and each test's dozen operations by a few 2^-23 S
/// (worst case, about 6e-7 S for the two tests together). The overlap margin m = S / 2^18 is 6
/// times that: an overlap-free packing in double. The voxel margin, 1.5 m, is m / 2 = 2^-19 S
/// (three times the two tests' rounding) above m and as far below 2 m. The shapes widen by
/// 4e-6 S, a few 1e-6 of a radius in theta.
pub fn single_margins(host: &Params) -> (f64, f64) {
    let overlap = (host.cell_size + 2.0 * host.enclosing_radius) / 262144.0;
    (overlap, 1.5 * overlap)
}

/// The kernels' single-item functions on the host (kernels/cpu.c), for one precision: host stage
/// C, the grid, pictures and tests use them. (The range functions of every kernel are in the
/// kernel table, src/kernel/device.rs.)
pub struct HostKernels<P: Precision> {
    /// voxels one split makes of one (rsa_children)
    pub children: unsafe extern "C" fn(*const P::Params) -> u32,
    pub figures_overlap:
        unsafe extern "C" fn(*const P::Params, *const P::Figure, *const P::Figure) -> i32,
    pub overlaps_placed: unsafe extern "C" fn(
        *const P::Params,
        *const P::Figure,
        *const u32,
        *const u32,
        *const P::Figure,
        u32,
    ) -> i32,
    pub figure_cell: unsafe extern "C" fn(*const P::Params, *const P::Figure) -> u32,
    pub voxel_blocked_by:
        unsafe extern "C" fn(*const P::Params, *const P::Voxel, *const P::Figure) -> i32,
    pub voxel_union_blocked: unsafe extern "C" fn(
        *const P::Params,
        *const P::Voxel,
        *const P::Figure,
        *const u32,
        *const u32,
    ) -> i32,
    pub sincos: unsafe extern "C" fn(P::Real, *mut P::Real, *mut P::Real),
    /// stage B's wall test (rsa_outside_wall) and stage E's (rsa_box_outside_wall, a fine voxel)
    pub outside_wall: unsafe extern "C" fn(*const P::Params, *const P::Figure) -> i32,
    pub voxel_outside_wall: unsafe extern "C" fn(*const P::Params, *const P::Voxel) -> i32,
}

/// A build's own figures and voxels.
#[derive(Clone, Debug, Default)]
pub struct Arrays<P: Precision> {
    pub figures: Vec<P::Figure>,
    pub voxels: Vec<P::Voxel>,
}

/// The single build's arrays as it keeps them (cell-relative, exact): a state file stores these
/// beside nothing else, so that a resumed single-precision run goes on bit for bit.
pub type SingleArrays = Arrays<Single>;

/// Figures and voxels as the host holds them: world coordinates (double), and for the single
/// build its exact arrays beside them.
#[derive(Clone, Debug, Default)]
pub struct HostArrays {
    pub figures: Vec<Figure>,
    pub voxels: Vec<Voxel>,
    pub single: Option<SingleArrays>,
}

/// One build of the kernels: its types (bindgen's mirrors of kernels/rsa.h) and its host entry
/// points.
pub trait Precision: Copy + Default + Send + Sync + 'static {
    const KIND: PrecisionKind;
    /// The finest voxel side this build resolves, as a fraction of a cell: the single build's
    /// dyadic fractions are exact down to 2^-24 (kernels/rsa.h); the double build has no limit
    /// a run reaches.
    const FINEST_VOXEL: f64;
    type Real: Copy + Default + Into<f64> + Send + Sync + 'static;
    type Figure: Element + Debug;
    type Voxel: Element + Debug;
    type Params: Copy + Send + Sync + 'static;
    const HOST: HostKernels<Self>;
    /// This build's parameters for the host's (double, world units).
    fn kernel_params(host: &Params) -> Self::Params;
    /// A figure (or candidate) in world coordinates, as packing.csv, pictures and check see it.
    fn figure_in_world(host: &Params, figure: &Self::Figure) -> Figure;
    /// A voxel's corner in world coordinates.
    fn voxel_in_world(host: &Params, voxel: &Self::Voxel) -> Voxel;
    /// This build's arrays out of the host's (None: the host holds another build's).
    fn own_arrays(host: HostArrays) -> Option<Arrays<Self>>;
    /// The host's view of this build's arrays.
    fn host_arrays(
        host: &Params,
        figures: Vec<Self::Figure>,
        voxels: Vec<Self::Voxel>,
    ) -> HostArrays;
}

/// The double build: the host's own types.
#[derive(Clone, Copy, Debug, Default)]
pub struct Double;

/// The single build (RSA_SINGLE).
#[derive(Clone, Copy, Debug, Default)]
pub struct Single;

/// Declares kernels/cpu.c's entry points of one build (`$prefix`: rsa_cpu_ or rsa_cpu32_) over
/// that build's types, and the [`HostKernels`] table of them.
macro_rules! host_kernels {
    ($module:ident, $types:ident, $marker:ident, $prefix:literal) => {
        mod $module {
            use super::$types::{real, Figure, Params, Voxel};
            use super::{$marker, HostKernels};
            extern "C" {
                #[link_name = concat!($prefix, "children")]
                fn children(p: *const Params) -> u32;
                #[link_name = concat!($prefix, "figures_overlap")]
                fn figures_overlap(p: *const Params, a: *const Figure, b: *const Figure) -> i32;
                #[link_name = concat!($prefix, "overlaps_placed")]
                fn overlaps_placed(
                    p: *const Params,
                    figures: *const Figure,
                    cell_counts: *const u32,
                    cell_entries: *const u32,
                    candidate: *const Figure,
                    first_figure: u32,
                ) -> i32;
                #[link_name = concat!($prefix, "figure_cell")]
                fn figure_cell(p: *const Params, figure: *const Figure) -> u32;
                #[link_name = concat!($prefix, "voxel_blocked_by")]
                fn voxel_blocked_by(
                    p: *const Params,
                    voxel: *const Voxel,
                    figure: *const Figure,
                ) -> i32;
                #[link_name = concat!($prefix, "voxel_union_blocked")]
                fn voxel_union_blocked(
                    p: *const Params,
                    voxel: *const Voxel,
                    figures: *const Figure,
                    cell_counts: *const u32,
                    cell_entries: *const u32,
                ) -> i32;
                #[link_name = concat!($prefix, "sincos")]
                fn sincos(angle: real, sine: *mut real, cosine: *mut real);
                #[link_name = concat!($prefix, "outside_wall")]
                fn outside_wall(p: *const Params, figure: *const Figure) -> i32;
                #[link_name = concat!($prefix, "voxel_outside_wall")]
                fn voxel_outside_wall(p: *const Params, voxel: *const Voxel) -> i32;
            }
            pub const HOST: HostKernels<$marker> = HostKernels {
                children,
                figures_overlap,
                overlaps_placed,
                figure_cell,
                voxel_blocked_by,
                voxel_union_blocked,
                sincos,
                outside_wall,
                voxel_outside_wall,
            };
        }
    };
}

host_kernels!(double_host, rsa_sys, Double, "rsa_cpu_");
host_kernels!(single_host, rsa_sys_single, Single, "rsa_cpu32_");

impl Precision for Double {
    const KIND: PrecisionKind = PrecisionKind::F64;
    const FINEST_VOXEL: f64 = 0.0;
    type Real = f64;
    type Figure = Figure;
    type Voxel = Voxel;
    type Params = Params;
    const HOST: HostKernels<Double> = double_host::HOST;

    fn kernel_params(host: &Params) -> Params {
        *host
    }

    fn figure_in_world(_host: &Params, figure: &Figure) -> Figure {
        *figure
    }

    fn voxel_in_world(_host: &Params, voxel: &Voxel) -> Voxel {
        *voxel
    }

    fn own_arrays(host: HostArrays) -> Option<Arrays<Double>> {
        host.single.is_none().then_some(Arrays {
            figures: host.figures,
            voxels: host.voxels,
        })
    }

    fn host_arrays(_host: &Params, figures: Vec<Figure>, voxels: Vec<Voxel>) -> HostArrays {
        HostArrays {
            figures,
            voxels,
            single: None,
        }
    }
}

impl Precision for Single {
    const KIND: PrecisionKind = PrecisionKind::F32;
    const FINEST_VOXEL: f64 = 1.0 / 16777216.0;
    type Real = f32;
    type Figure = rsa_sys_single::Figure;
    type Voxel = rsa_sys_single::Voxel;
    type Params = rsa_sys_single::Params;
    const HOST: HostKernels<Single> = single_host::HOST;

    /// Lengths as they are, rounded to float; the voxel sizes as the fractions of the cell and
    /// of the angle range they are (powers of two: exact).
    fn kernel_params(host: &Params) -> rsa_sys_single::Params {
        let disks = |values: &[f64; 64]| values.map(|v| v as f32);
        let (overlap_margin, voxel_margin) = single_margins(host);
        rsa_sys_single::Params {
            disk_count: host.disk_count,
            cells_x: host.cells_x,
            cells_y: host.cells_y,
            cell_capacity: host.cell_capacity,
            first_figure: host.first_figure,
            fine_voxels: host.fine_voxels,
            cover_depth: host.cover_depth,
            split_angle: host.split_angle,
            boundary: host.boundary,
            disk_by_x: host.disk_by_x,
            disk_x_bucket: host.disk_x_bucket,
            disk_x: disks(&host.disk_x),
            disk_y: disks(&host.disk_y),
            disk_r: disks(&host.disk_r),
            disk_distance: disks(&host.disk_distance),
            disk_direction: disks(&host.disk_direction),
            enclosing_radius: host.enclosing_radius as f32,
            disk_r_max: host.disk_r_max as f32,
            disk_y_low: host.disk_y_low as f32,
            disk_y_high: host.disk_y_high as f32,
            disk_x_gap: host.disk_x_gap as f32,
            disk_x_first: host.disk_x_first as f32,
            disk_x_buckets_per_length: host.disk_x_buckets_per_length as f32,
            cell_size: host.cell_size as f32,
            world_x: host.world_x as f32,
            world_y: host.world_y as f32,
            angle_range: host.angle_range as f32,
            voxel_side: (host.voxel_side / host.cell_size) as f32,
            voxel_angle: (host.voxel_angle / host.angle_range) as f32,
            overlap_margin: overlap_margin as f32,
            voxel_margin: voxel_margin as f32,
            seed: host.seed,
        }
    }

    fn figure_in_world(host: &Params, f: &rsa_sys_single::Figure) -> Figure {
        let (x, y) = cell_point_in_world(host, f.cell, f.x, f.y);
        Figure {
            x,
            y,
            angle: f.angle as f64 * host.angle_range,
        }
    }

    fn voxel_in_world(host: &Params, v: &rsa_sys_single::Voxel) -> Voxel {
        let (x, y) = cell_point_in_world(host, v.cell, v.x, v.y);
        Voxel {
            x,
            y,
            angle: v.angle as f64 * host.angle_range,
        }
    }

    fn own_arrays(host: HostArrays) -> Option<Arrays<Single>> {
        host.single
    }

    fn host_arrays(
        host: &Params,
        figures: Vec<Self::Figure>,
        voxels: Vec<Self::Voxel>,
    ) -> HostArrays {
        HostArrays {
            figures: figures
                .iter()
                .map(|f| Single::figure_in_world(host, f))
                .collect(),
            voxels: voxels
                .iter()
                .map(|v| Single::voxel_in_world(host, v))
                .collect(),
            single: Some(Arrays { figures, voxels }),
        }
    }
}

/// World coordinates of the point at fractions (x, y) of `cell`.
fn cell_point_in_world(host: &Params, cell: u32, x: f32, y: f32) -> (f64, f64) {
    let (cx, cy) = (cell % host.cells_x.max(1), cell / host.cells_x.max(1));
    (
        (cx as f64 + x as f64) * host.cell_size,
        (cy as f64 + y as f64) * host.cell_size,
    )
}
