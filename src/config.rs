//! One packing's inputs and their validation (DESIGN.md "Contracts"), and the kernels' view of
//! them (`Params`).

use crate::error::short_number;
use crate::error::{Error, Result};
use crate::grid::NeighbourGrid;
use crate::kernel::PrecisionKind;
use crate::kernel::{Params, RSA_MAX_DISKS, RSA_X_BUCKETS};
use crate::pipeline::PipelineKind;
use crate::shape::Shape;

/// The largest voxel cap: voxel indices and the scans over them are 32-bit.
pub const MAX_VOXEL_CAP: u64 = (u32::MAX / 2) as u64;

/// The most cells a world may have: cell indices are 32-bit in the kernels, with a bit to spare.
pub const MAX_CELLS: u64 = (u32::MAX / 2) as u64;

/// The side of the largest square world of at most [`MAX_CELLS`] cells.
pub const LARGEST_SQUARE_SIDE: u32 = 46_340;
const _: () = assert!(
    (LARGEST_SQUARE_SIDE as u64).pow(2) <= MAX_CELLS
        && (LARGEST_SQUARE_SIDE as u64 + 1).pow(2) > MAX_CELLS
);

/// Bytes one voxel can take at the cap in either pipeline: the voxel array and the next one
/// (split output or compaction target), its keep mask and its scanned count. (A double-build
/// voxel; the single build's is smaller, so this bounds both.)
pub const BYTES_PER_VOXEL: u64 = 2 * std::mem::size_of::<crate::kernel::Voxel>() as u64 + 1 + 4;

/// `auto` K: about one candidate per cell in multiples of 4096, at least the thesis's 4096 (so
/// the thesis case, 75x75 cells, keeps its K). A large world needs a large batch to keep the
/// device busy; stage C's conflicts stay sparse at one candidate per cell.
pub fn auto_added(cells: u64) -> u32 {
    let k = (cells / 4096).max(1) * 4096;
    k.min(MAX_ADDED as u64) as u32
}

/// Voxels per attempt beyond which an `auto` K grows with the voxel count ([`Config::added_for`]).
/// Stage E tests every voxel each iteration, so K attempts among n voxels spend at most about
/// n / K voxel tests per attempt; beyond this the voxels, not the attempts, take the time. It
/// binds only where splits keep nearly every child: measured at the defaults, the peak is 45 voxels
/// per attempt for the thesis case, 9 at 1000^2 cells, 1.7 for disks at 100^2, while fibrinogen at
/// 60^2 kept 97% of the children of each split from 3600 voxels to 28M in five iterations (at 5-7%
/// success: voxels of a thin shape are covered only once small) with K fixed at 4096.
pub const VOXELS_PER_ATTEMPT: u64 = 32;

/// `auto` T for a batch of K: split once fewer than 6.4 sqrt(K) of the K candidates succeed.
/// At the thesis's K = 4096 that is its T = 0.9; a larger batch measures the success rate more
/// finely, so it can wait for a lower one, and splits (which multiply the voxels) come later.
/// A smaller batch keeps the thesis's 0.9: the formula would fall to 0 at K = 41, and a split
/// after any rejection multiplies voxels that are still mostly free (measured: `--world 30
/// --added 64` passed 10^8 voxels in 9 iterations at T = 0.2; at 0.9 it saturates).
pub fn auto_threshold(added: u32) -> f64 {
    (1.0 - 6.4 / f64::from(added.max(4096)).sqrt()).clamp(0.0, 0.999)
}

/// `auto` voxel cap: what half of `memory` bytes (the device's free memory, or the host's for
/// the CPU emulation) holds, within the kernels' limit. It bounds memory only: a split that would
/// pass it splits what fits (src/pipeline/mod.rs).
pub fn auto_voxel_cap(cells: u64, memory: u64) -> u64 {
    (memory / 2 / BYTES_PER_VOXEL).clamp(cells.min(MAX_VOXEL_CAP), MAX_VOXEL_CAP)
}

/// `--boundary`: what lies beyond the box's edges (kernels/rsa.h, RSA_BOUNDARY_*; src/cli.rs
/// gives clap its names and help). theta is N x shape area / box area in every case (whole
/// shapes, as RSA3D counts them, also those that stick out of a free box).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Boundary {
    /// the box tiles the plane: distances are minimum images (the thesis's)
    #[default]
    Periodic,
    /// RSA3D's `boundaryConditions = free`: a shape's centre lies in the box, nothing lies
    /// beyond it, and a shape may stick out of its edges
    Free,
    /// every disk of a shape lies inside the box
    Wall,
}

impl Boundary {
    pub const ALL: [Boundary; 3] = [Boundary::Periodic, Boundary::Free, Boundary::Wall];

    pub fn name(self) -> &'static str {
        match self {
            Boundary::Periodic => "periodic",
            Boundary::Free => "free",
            Boundary::Wall => "wall",
        }
    }

    /// The boundary a results.json or state file names (absent: periodic, every file written
    /// before boundaries existed); None for a name polyrsa does not write.
    pub fn from_name(name: Option<&str>) -> Option<Boundary> {
        match name {
            None => Some(Boundary::Periodic),
            Some(name) => Boundary::ALL.into_iter().find(|b| b.name() == name),
        }
    }

    pub fn is_periodic(self) -> bool {
        self == Boundary::Periodic
    }

    /// Params.boundary
    pub fn kernel_value(self) -> u32 {
        match self {
            Boundary::Periodic => crate::kernel::RSA_BOUNDARY_PERIODIC,
            Boundary::Free => crate::kernel::RSA_BOUNDARY_FREE,
            Boundary::Wall => crate::kernel::RSA_BOUNDARY_WALL,
        }
    }
}

/// One packing's inputs. `Config::default()` is the thesis's benchmark case.
#[derive(Clone, Debug)]
pub struct Config {
    pub shape: Shape,
    /// world size in cells
    pub cells_x: u32,
    pub cells_y: u32,
    /// cell side; None = the shape's enclosing diameter 2R
    pub cell_size: Option<f64>,
    /// K: candidates generated per iteration
    pub added: u32,
    /// T: split the voxels when the rejected fraction of an iteration exceeds this
    pub threshold: f64,
    /// at most this many voxels exist: a split that would pass it splits only what fits
    pub voxel_cap: u64,
    pub seed: u64,
    /// the device-resident pipeline or the thesis's (same packing, bit for bit)
    pub pipeline: PipelineKind,
    /// the kernels' arithmetic (kernels/rsa.h)
    pub precision: PrecisionKind,
    /// what lies beyond the box's edges
    pub boundary: Boundary,
    /// which of added, threshold, voxel_cap were chosen by polyrsa (`auto`), for results.json
    pub auto: Vec<String>,
    pub max_iterations: Option<u64>,
    pub max_seconds: Option<f64>,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            shape: Shape::builtin("dimer_x05").expect("the builtin catalogue has dimer_x05"),
            cells_x: 75,
            cells_y: 75,
            cell_size: None,
            added: 4096,
            threshold: 0.9,
            voxel_cap: 1 << 22,
            seed: 0,
            pipeline: PipelineKind::Device,
            precision: PrecisionKind::F64,
            boundary: Boundary::Periodic,
            auto: Vec::new(),
            max_iterations: None,
            max_seconds: None,
        }
    }
}

/// The largest K accepted: candidates are indexed by 32-bit counters and held in memory.
pub const MAX_ADDED: u32 = 1 << 26;
/// The smallest K accepted. Measured on 10x10 cells: K = 1 took 103 s and 3e7 voxels, K = 4
/// 0.18 s; on 100x100, K = 16 took 25 s and 4.4e6 voxels, K = 64 4.8 s (the default 4096: 1 s).
pub const MIN_ADDED: u32 = 64;

impl Config {
    /// Fills in K, T and the voxel cap, each from the value given or, where none is (`auto`),
    /// from the world and `memory` (free bytes of the device in use); `auto` lists which.
    pub fn with_choices(
        mut self,
        added: Option<u32>,
        threshold: Option<f64>,
        voxel_cap: Option<u64>,
        memory: u64,
    ) -> Config {
        let cells = self.cells_x as u64 * self.cells_y as u64;
        self.added = added.unwrap_or_else(|| auto_added(cells));
        self.threshold = threshold.unwrap_or_else(|| auto_threshold(self.added));
        self.voxel_cap = voxel_cap.unwrap_or_else(|| auto_voxel_cap(cells, memory));
        self.auto = [
            ("added", added.is_none()),
            ("threshold", threshold.is_none()),
            ("voxel_cap", voxel_cap.is_none()),
        ]
        .into_iter()
        .filter(|(_, chosen)| *chosen)
        .map(|(name, _)| name.to_string())
        .collect();
        self
    }

    /// K for an iteration that starts with `voxels` voxels: the configured K, or, where it is
    /// `auto`, at least one attempt per [`VOXELS_PER_ATTEMPT`] voxels (in multiples of 4096,
    /// rounded down, so a count under twice the bound keeps the world's K).
    pub fn added_for(&self, voxels: u64) -> u32 {
        match self.is_auto("added") {
            true => self.added.max(auto_added(voxels / VOXELS_PER_ATTEMPT)),
            false => self.added,
        }
    }

    /// T for an iteration of `added` candidates: the configured T, or the `auto` T of that K.
    pub fn threshold_for(&self, added: u32) -> f64 {
        match self.is_auto("threshold") {
            true => auto_threshold(added),
            false => self.threshold,
        }
    }

    fn is_auto(&self, name: &str) -> bool {
        self.auto.iter().any(|chosen| chosen == name)
    }

    pub fn cell_size(&self) -> f64 {
        self.cell_size
            .unwrap_or(2.0 * self.shape.enclosing_radius())
    }

    /// 2 pi over the shape's order of rotational symmetry (a centred disk: 2 pi, any angle).
    pub fn angle_range(&self) -> f64 {
        match self.shape.rotational_symmetry() {
            0 | 1 => std::f64::consts::TAU,
            n => std::f64::consts::TAU / n as f64,
        }
    }

    pub fn world_area(&self) -> f64 {
        let c = self.cell_size();
        self.cells_x as f64 * self.cells_y as f64 * c * c
    }

    /// Checks every input against what the algorithm needs; messages name the flag.
    pub fn validate(&self) -> Result<()> {
        let bad = |message: String| Err(Error::Input(message));
        if self.cells_x < 3 || self.cells_y < 3 {
            return bad(format!(
                "--world: {}x{} cells is too small; at least 3x3 cells are needed so that the \
                 periodic neighbourhood of a cell holds nine distinct cells",
                self.cells_x, self.cells_y
            ));
        }
        let cells = self.cells_x as u64 * self.cells_y as u64;
        if cells > MAX_CELLS {
            return bad(format!(
                "--world: {}x{} cells is more than this build can index (at most {MAX_CELLS} \
                 cells, e.g. {LARGEST_SQUARE_SIDE}x{LARGEST_SQUARE_SIDE})",
                self.cells_x, self.cells_y
            ));
        }
        let diameter = 2.0 * self.shape.enclosing_radius();
        let c = self.cell_size();
        if !c.is_finite() {
            return bad(format!(
                "--cell-size: {} is not a finite length (the cell side is at least the shape's \
                 enclosing diameter {diameter})",
                short_number(c)
            ));
        }
        if c <= 0.0 || c < diameter * (1.0 - 1e-12) {
            return bad(format!(
                "--cell-size: {} is below the shape's enclosing diameter {diameter}; the cell \
                 side must be at least 2R so that only adjacent cells can touch",
                short_number(c)
            ));
        }
        if self.added < MIN_ADDED || self.added > MAX_ADDED {
            return bad(format!(
                "--added: {} must be between {MIN_ADDED} and {MAX_ADDED}: each iteration's \
                 rejected fraction decides the split, and a batch of fewer than {MIN_ADDED} \
                 candidates decides on noise, so the voxels multiply without progress",
                self.added
            ));
        }
        if !(0.0..1.0).contains(&self.threshold) {
            return bad(format!(
                "--threshold: {} must be at least 0 and below 1 (at 1 the voxels never split, \
                 and the run could not end)",
                short_number(self.threshold)
            ));
        }
        if self.voxel_cap < cells || self.voxel_cap > MAX_VOXEL_CAP {
            return bad(format!(
                "--voxel-cap: {} must be at least the initial voxel count {cells} (one per cell) \
                 and at most {MAX_VOXEL_CAP} (voxel indices are 32-bit)",
                self.voxel_cap
            ));
        }
        if self.shape.disks().len() > RSA_MAX_DISKS as usize {
            return bad(format!(
                "shape: {} disks, the kernels take at most {RSA_MAX_DISKS}",
                self.shape.disks().len()
            ));
        }
        if !self.world_area().is_finite() {
            return bad(format!(
                "--cell-size: {c:e} makes the world area overflow; use a cell size near the \
                 shape's enclosing diameter {diameter}"
            ));
        }
        if self.max_iterations == Some(0) {
            return bad("--max-iterations: must be at least 1".to_string());
        }
        if let Some(seconds) = self.max_seconds {
            if !(seconds.is_finite() && seconds > 0.0) {
                return bad(format!(
                    "--max-seconds: {} must be a positive, finite number of seconds",
                    short_number(seconds)
                ));
            }
        }
        Ok(())
    }

    /// The overlap margin of the f32 kernels (their shapes are this much wider, kernels/rsa.h);
    /// None for f64.
    pub fn overlap_margin(&self) -> Option<f64> {
        (self.precision == PrecisionKind::F32)
            .then(|| crate::kernel::single_margins(&self.params()).0)
    }

    /// The kernels' view of this configuration (the host's, double and in world units), with
    /// voxels one cell large.
    pub fn params(&self) -> Params {
        let mut p = Params::default();
        let disks = self.shape.disks();
        p.disk_count = disks.len() as u32;
        for (i, d) in disks.iter().enumerate() {
            p.disk_x[i] = d.x;
            p.disk_y[i] = d.y;
            p.disk_r[i] = d.r;
            p.disk_distance[i] = d.x.hypot(d.y);
            p.disk_direction[i] = d.y.atan2(d.x);
        }
        // stages B and E look at a figure's disks in windows of x (kernels/geometry.h)
        let mut by_x: Vec<u32> = (0..disks.len() as u32).collect();
        by_x.sort_by(|&a, &b| disks[a as usize].x.total_cmp(&disks[b as usize].x));
        p.disk_by_x[..by_x.len()].copy_from_slice(&by_x);
        let c = self.cell_size();
        p.enclosing_radius = self.shape.enclosing_radius();
        p.disk_r_max = disks.iter().map(|d| d.r).fold(0.0, f64::max);
        p.disk_y_low = disks.iter().map(|d| d.y).fold(f64::INFINITY, f64::min);
        p.disk_y_high = disks.iter().map(|d| d.y).fold(f64::NEG_INFINITY, f64::max);
        p.disk_x_gap = by_x
            .windows(2)
            .map(|pair| disks[pair[1] as usize].x - disks[pair[0] as usize].x)
            .fold(0.0, f64::max);
        // the table that starts each window's search in x order (rsa_window_start)
        let first = disks[by_x[0] as usize].x;
        let length = disks[by_x[by_x.len() - 1] as usize].x - first;
        let buckets = RSA_X_BUCKETS as usize;
        p.disk_x_first = first;
        p.disk_x_buckets_per_length = if length > 0.0 {
            buckets as f64 / length
        } else {
            0.0
        };
        for (b, entry) in p.disk_x_bucket[..=buckets].iter_mut().enumerate() {
            let start = first + length * b as f64 / buckets as f64;
            *entry = by_x.partition_point(|&j| disks[j as usize].x <= start) as u32;
        }
        p.cells_x = self.cells_x;
        p.cells_y = self.cells_y;
        p.cell_size = c;
        p.world_x = self.cells_x as f64 * c;
        p.world_y = self.cells_y as f64 * c;
        p.cell_capacity = NeighbourGrid::capacity_bound(c, p.enclosing_radius, self.shape.area());
        p.angle_range = self.angle_range();
        p.voxel_side = c;
        p.voxel_angle = p.angle_range;
        p.fine_voxels = self.cells_x * self.cells_y;
        // a shape that looks the same at every angle gains nothing from splitting the angle
        p.split_angle = (self.shape.rotational_symmetry() != 0) as u32;
        p.boundary = self.boundary.kernel_value();
        p.seed = self.seed;
        p
    }
}
