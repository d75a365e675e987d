//! Memory needs of a packing, estimated before it starts, so that a run that cannot fit says so
//! up front instead of dying hours later (or being killed by the kernel's OOM killer).
//!
//! Every bound is an upper bound the run cannot exceed: the voxels never outnumber the voxel
//! cap, the figures are disjoint and so at most world area / shape area, the grid is allocated
//! whole at the start.

use crate::config::Config;
use crate::error::{short_number, Error, Result};
use crate::grid::NeighbourGrid;
use crate::kernel::{Figure, Voxel};

const VOXEL: u64 = std::mem::size_of::<Voxel>() as u64;
const FIGURE: u64 = std::mem::size_of::<Figure>() as u64;

/// Bytes one packing may need at most, by what holds them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryNeeds {
    /// the live voxels: a split is allowed while they number at most the cap, so up to 8 x cap
    /// exist after one, next to the cap's worth they were split from: 9 x cap x 24 bytes
    pub voxels: u64,
    /// one stage-E mark per voxel: 8 x cap bytes
    pub voxel_marks: u64,
    /// the neighbour grid: per cell, a count and `cell_capacity` figure indices
    pub grid: u64,
    /// the placed figures and their placement times, with room for a vector's doubling
    pub figures: u64,
    /// K candidates of one iteration
    pub candidates: u64,
    /// the most figures the world can hold (disjoint figures: world area / shape area)
    pub max_figures: u64,
}

impl MemoryNeeds {
    /// The estimate for `config` (which should have passed `Config::validate`).
    pub fn of(config: &Config) -> MemoryNeeds {
        let p = config.params();
        let max_figures = (config.world_area() / config.shape.area())
            .floor()
            .min(1e18) as u64
            + 1;
        // at most `cap` voxels exist; two arrays of them (the live one and the next), a keep
        // mask and a scanned count each
        let cap = config.voxel_cap;
        MemoryNeeds {
            voxels: cap.saturating_mul(2 * VOXEL),
            voxel_marks: cap.saturating_mul(5),
            grid: NeighbourGrid::bytes(p.cells_x, p.cells_y, p.cell_capacity),
            figures: max_figures.saturating_mul(2 * (FIGURE + 8)),
            // an `auto` K grows with the voxels, up to what the cap allows
            candidates: config.added_for(cap) as u64 * FIGURE,
            max_figures,
        }
    }

    /// What the host needs: every array above lives in host memory, whatever the backend
    /// (the CUDA backend downloads the voxels and marks for the squash, as the thesis does).
    pub fn host(&self) -> u64 {
        self.voxels
            .saturating_add(self.voxel_marks)
            .saturating_add(self.grid)
            .saturating_add(self.figures)
            .saturating_add(self.candidates)
    }

    /// What a device holding the whole packing needs: the voxel buffer and the next one (each
    /// up to the cap), the keep masks and counts, the grid, the
    /// figures (grown by doubling) and the candidates with one mark each. For the GPU backend
    /// to compare with the device's free memory; it knows its own buffers best and may refine
    /// this.
    pub fn device(&self) -> u64 {
        self.voxels
            .saturating_add(self.voxel_marks)
            .saturating_add(self.grid)
            .saturating_add(self.max_figures.saturating_mul(2 * FIGURE))
            .saturating_add(self.candidates / FIGURE * (FIGURE + 1))
    }

    /// The largest parts, for messages: "voxels 805 MB, grid 2 MB, ...".
    pub fn breakdown(&self) -> String {
        format!(
            "voxels {} (2 x voxel cap x {VOXEL} bytes), voxel marks {}, neighbour grid {}, \
             figures {}, candidates {}",
            human(self.voxels),
            human(self.voxel_marks),
            human(self.grid),
            human(self.figures),
            human(self.candidates)
        )
    }
}

/// Bytes in a unit a person reads.
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["bytes", "KiB", "MiB", "GiB", "TiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} bytes")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

/// MemAvailable of /proc/meminfo in bytes: what can be allocated without swapping. None
/// where there is no such file (not Linux) or it cannot be read.
pub fn available_host_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_meminfo(&text)
}

/// The MemAvailable line of a /proc/meminfo text, in bytes.
pub fn parse_meminfo(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line["MemAvailable:".len()..].split_whitespace();
    let value: u64 = words.next()?.parse().ok()?;
    match words.next() {
        Some("kB") | None => value.checked_mul(1024),
        Some(_) => None,
    }
}

/// An error if `needs` cannot fit in `available` host bytes; the message says what to change.
pub fn check_fits(config: &Config, needs: &MemoryNeeds, available: u64) -> Result<()> {
    if needs.host() <= available {
        return Ok(());
    }
    let cells = config.cells_x as u64 * config.cells_y as u64;
    let diameter = 2.0 * config.shape.enclosing_radius();
    let large_cells = config.cell_size() > diameter * 1.5;
    let per_voxel = crate::config::BYTES_PER_VOXEL;
    let voxel_bytes = needs.voxels.saturating_add(needs.voxel_marks);
    let rest = needs.host().saturating_sub(voxel_bytes);
    // figures per cell the shape allows: far-apart disks make a huge, nearly empty shape
    let per_cell = diameter * diameter / config.shape.area();
    let (flag, advice) = if per_cell > 1e6 {
        (
            "shape",
            format!(
                "its enclosing diameter {diameter:.3e} is far larger than its area {:.3e} \
                 implies (its disks lie far apart), so even a small world holds more figures \
                 than fit in memory; bring the disks closer together",
                config.shape.area()
            ),
        )
    } else if voxel_bytes >= rest && rest.saturating_add(cells * per_voxel) <= available {
        let most = (available - rest) / per_voxel;
        (
            "--voxel-cap",
            format!(
                "lower --voxel-cap (now {}) to at most {most}; it must stay at least the {cells} \
                 cells of the world",
                config.voxel_cap
            ),
        )
    } else if large_cells {
        (
            "--cell-size",
            format!(
                "use a --cell-size nearer the shape's enclosing diameter {} (now {}), or a \
                 smaller --world",
                short_number(diameter),
                short_number(config.cell_size())
            ),
        )
    } else {
        (
            "--world",
            format!(
                "use a smaller --world (now {}x{})",
                config.cells_x, config.cells_y
            ),
        )
    };
    Err(Error::Input(format!(
        "{flag}: this packing may need {} of memory ({}), but only {} is available; {advice}",
        human(needs.host()),
        needs.breakdown(),
        human(available)
    )))
}

/// `check_fits` against this machine's MemAvailable; passes where that cannot be read.
pub fn check_host(config: &Config) -> Result<()> {
    match available_host_memory() {
        Some(available) => check_fits(config, &MemoryNeeds::of(config), available),
        None => Ok(()),
    }
}
