//! `polyrsa run --snapshots`: the state of every iteration, one small JSON file each, so that
//! `polyrsa draw --iteration N` can show its stages (thesis figures 3.2-3.7).
//!
//! `OUT/snapshots/iteration_NNNNN.json` (`OUT/snapshots_SEED/` with `--collectors`) holds:
//! - `iteration`, `cells` [CX, CY], `cell_size`, `angle_range`, `added` (K)
//! - `voxel_side`, `voxel_angle`: the voxel sizes after this iteration; `split`: whether this
//!   iteration split the voxels (stage D)
//! - `first_new`, `fig_num`: placed figures before and after this iteration
//! - `candidates`: stage A's K candidates [x, y, angle] in order (f32 precision: for pictures)
//!   and `fate`: one letter each, `B` rejected against the existing figures, `C` rejected
//!   against other new ones, `P` placed. The placed figures of a packing are the `P`
//!   candidates of its snapshots in order.
//! - `generated_positions`: true: every candidate is where stage A drew it (the stages keep
//!   their verdicts in a status array beside the candidates). Snapshots of older versions,
//!   whose stage B overwrote rejected candidates with -1, may say false.
//! - `voxels`: those left after stage E as whole multiples [i, j, k] of (voxel_side,
//!   voxel_side, voxel_angle): exact and compact.
//!
//! Snapshots are for small worlds (a picture of each iteration); a 75x75 run writes megabytes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::backend::{
    Figure, Params, Voxel, RSA_CANDIDATE_ACCEPTED, RSA_CANDIDATE_REJECTED_EXISTING,
};
use crate::engine::IterationView;
use crate::error::{Error, Result};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Snapshot {
    pub iteration: u64,
    pub cells: [u32; 2],
    pub cell_size: f64,
    pub angle_range: f64,
    pub added: u64,
    pub voxel_side: f64,
    pub voxel_angle: f64,
    pub split: bool,
    pub first_new: u64,
    pub fig_num: u64,
    pub generated_positions: bool,
    pub fate: String,
    pub candidates: Vec<[f32; 3]>,
    pub voxels: Vec<[u32; 3]>,
}

/// What became of one candidate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    RejectedExisting,
    RejectedNew,
    Placed,
}

impl Snapshot {
    pub fn fates(&self) -> impl Iterator<Item = Fate> + '_ {
        self.fate.bytes().map(|b| match b {
            b'B' => Fate::RejectedExisting,
            b'C' => Fate::RejectedNew,
            _ => Fate::Placed,
        })
    }

    /// Candidates as figures, with their fates.
    pub fn candidate_figures(&self) -> impl Iterator<Item = (Figure, Fate)> + '_ {
        self.candidates
            .iter()
            .map(|c| Figure {
                x: c[0] as f64,
                y: c[1] as f64,
                angle: c[2] as f64,
            })
            .zip(self.fates())
    }

    /// The figures placed in this iteration, in placement order.
    pub fn placed(&self) -> impl Iterator<Item = Figure> + '_ {
        self.candidate_figures()
            .filter(|(_, fate)| *fate == Fate::Placed)
            .map(|(f, _)| f)
    }

    /// The voxels left after this iteration, in world coordinates.
    pub fn voxel_positions(&self) -> Vec<Voxel> {
        voxels_from_indices(&self.voxels, self.voxel_side, self.voxel_angle)
    }
}

pub(crate) fn voxels_from_indices(indices: &[[u32; 3]], side: f64, angle: f64) -> Vec<Voxel> {
    indices
        .iter()
        .map(|&[i, j, k]| Voxel {
            x: i as f64 * side,
            y: j as f64 * side,
            angle: k as f64 * angle,
        })
        .collect()
}

/// The folder the snapshots of one packing go to.
/// The folder the snapshots of packing `seed` of a series of `collectors` go to (the naming
/// rule of results::per_packing).
pub fn snapshot_dir(out: &Path, collectors: u64, seed: u64) -> PathBuf {
    crate::results::per_packing(out, "snapshots", "", collectors, seed)
}

pub fn snapshot_path(dir: &Path, iteration: u64) -> PathBuf {
    dir.join(format!("iteration_{iteration:05}.json"))
}

pub fn read_snapshot(path: &Path) -> Result<Snapshot> {
    let text = super::read_input(path)?;
    let snapshot: Snapshot = serde_json::from_str(&text).map_err(|e| {
        Error::Input(format!(
            "{}: line {}: not a polyrsa snapshot: {e}",
            path.display(),
            e.line()
        ))
    })?;
    if snapshot.fate.len() != snapshot.candidates.len() {
        return Err(Error::Input(format!(
            "{}: {} fates for {} candidates",
            path.display(),
            snapshot.fate.len(),
            snapshot.candidates.len()
        )));
    }
    if !(snapshot.voxel_side > 0.0 && snapshot.cell_size > 0.0 && snapshot.angle_range > 0.0) {
        return Err(Error::Input(format!(
            "{}: voxel and cell sizes must be positive",
            path.display()
        )));
    }
    Ok(snapshot)
}

/// Writes one snapshot per iteration from the engine's observer. Errors are kept and returned
/// by `finish`, since the observer itself cannot fail.
pub struct SnapshotWriter {
    dir: PathBuf,
    /// voxels and sizes as stage A of the coming iteration sees them
    previous: Option<Params>,
    error: Option<Error>,
}

impl SnapshotWriter {
    /// Creates (or empties of old snapshots) the folder.
    pub fn create(dir: &Path) -> Result<SnapshotWriter> {
        super::prepare_dir(dir)?;
        let entries =
            std::fs::read_dir(dir).map_err(|e| Error::Input(format!("{}: {e}", dir.display())))?;
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if name.starts_with("iteration_") && name.ends_with(".json") {
                std::fs::remove_file(entry.path()).map_err(|e| {
                    Error::Input(format!(
                        "{}: cannot remove an old snapshot: {e}",
                        entry.path().display()
                    ))
                })?;
            }
        }
        Ok(SnapshotWriter {
            dir: dir.to_path_buf(),
            previous: None,
            error: None,
        })
    }

    pub fn observe(&mut self, view: &IterationView) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.write(view) {
            self.error = Some(e);
        }
    }

    /// The first error met while writing, if any.
    pub fn finish(self) -> Result<()> {
        self.error.map_or(Ok(()), Err)
    }

    fn write(&mut self, view: &IterationView) -> Result<()> {
        let p = view.params;
        let before = self.previous.take().unwrap_or_else(|| {
            let mut initial = *p;
            initial.voxel_side = p.cell_size;
            initial.voxel_angle = p.angle_range;
            initial
        });
        let fate: String = view
            .candidate_status
            .iter()
            .map(|&status| match status {
                RSA_CANDIDATE_REJECTED_EXISTING => 'B',
                RSA_CANDIDATE_ACCEPTED => 'P',
                _ => 'C',
            })
            .collect();
        let snapshot = Snapshot {
            iteration: view.iteration,
            cells: [p.cells_x, p.cells_y],
            cell_size: p.cell_size,
            angle_range: p.angle_range,
            added: view.candidates.len() as u64,
            voxel_side: p.voxel_side,
            voxel_angle: p.voxel_angle,
            split: p.voxel_side < before.voxel_side,
            first_new: view.first_new as u64,
            fig_num: view.figures.len() as u64,
            generated_positions: true,
            fate,
            candidates: view
                .candidates
                .iter()
                .map(|c| [c.x as f32, c.y as f32, c.angle as f32])
                .collect(),
            voxels: view
                .voxels
                .iter()
                .map(|v| {
                    [
                        (v.x / p.voxel_side).round() as u32,
                        (v.y / p.voxel_side).round() as u32,
                        (v.angle / p.voxel_angle).round() as u32,
                    ]
                })
                .collect(),
        };
        let path = snapshot_path(&self.dir, view.iteration);
        let text = serde_json::to_string(&snapshot).map_err(|e| Error::encode(&path, e))?;
        crate::results::write_atomic(&path, text.as_bytes())?;
        self.previous = Some(*p);
        Ok(())
    }
}
