//! The neighbour grid (thesis 2.2.2, "adjacency matrix"): per cell, the indices of the placed
//! figures whose centre lies in it. With a cell side of at least the enclosing diameter, two
//! figures can only touch when their cells are the same or adjacent (periodically).

use crate::error::{Error, Result};

#[derive(Clone, Debug)]
pub struct NeighbourGrid {
    pub cells_x: u32,
    pub cells_y: u32,
    pub capacity: u32,
    /// number of figures in each cell
    pub counts: Vec<u32>,
    /// `capacity` slots per cell, the first `counts[cell]` in use
    pub entries: Vec<u32>,
}

impl NeighbourGrid {
    /// The most figure centres one cell can hold: the figures are disjoint and lie within R of
    /// their centre, so those centred in a cell of side c fit in a square of side c + 2R, and
    /// their number is at most (c + 2R)^2 / area.
    pub fn capacity_bound(cell_size: f64, enclosing_radius: f64, area: f64) -> u32 {
        let side = cell_size + 2.0 * enclosing_radius;
        ((side * side / area).floor() as u32).saturating_add(1)
    }

    pub fn new(cells_x: u32, cells_y: u32, capacity: u32) -> Self {
        let cells = cells_x as usize * cells_y as usize;
        NeighbourGrid {
            cells_x,
            cells_y,
            capacity,
            counts: vec![0; cells],
            entries: vec![0; cells * capacity as usize],
        }
    }

    /// Bytes the grid needs, for the memory estimate made before a run.
    pub fn bytes(cells_x: u32, cells_y: u32, capacity: u32) -> u64 {
        cells_x as u64 * cells_y as u64 * (capacity as u64 + 1) * 4
    }

    pub fn cell(&self, cell: u32) -> &[u32] {
        let start = cell as usize * self.capacity as usize;
        &self.entries[start..start + self.counts[cell as usize] as usize]
    }

    /// The error of a full cell (here or in a device pipeline's grid insertion).
    pub fn full(capacity: u32) -> Error {
        Error::Failed(format!(
            "a neighbour-grid cell is full ({capacity} figures): the capacity bound was exceeded; \
             this is a bug, please report it (a larger --cell-size avoids it)"
        ))
    }

    /// Adds figure `index` to `cell`. A full cell is an error, never a dropped figure: it means
    /// the geometric bound is wrong, which would be a bug worth hearing about.
    pub fn insert(&mut self, cell: u32, index: u32) -> Result<()> {
        let count = &mut self.counts[cell as usize];
        if *count >= self.capacity {
            return Err(Self::full(self.capacity));
        }
        self.entries[cell as usize * self.capacity as usize + *count as usize] = index;
        *count += 1;
        Ok(())
    }
}
