//! Rotational symmetry of a centred polydisk, which lets the engine draw orientations from
//! [0, 2 pi / n) instead of [0, 2 pi): fewer voxels for the same angular resolution.

use super::Disk;
use std::f64::consts::TAU;

/// The largest n tried. Any n that divides the true order also works, so a shape of order
/// 24 reports 12 and a shape of order 13 reports 1, both correct (if not the tightest) ranges.
const LARGEST_ORDER: u32 = 12;

/// Relative tolerance (in units of the enclosing radius) for two disks to count as equal.
const TOLERANCE: f64 = 1e-12;

/// See [`super::Shape::rotational_symmetry`]. `disks` are centred on the origin, and
/// `enclosing_radius` sets the scale of the tolerance.
pub(super) fn rotational_symmetry(disks: &[Disk], enclosing_radius: f64) -> u32 {
    let tolerance = TOLERANCE * enclosing_radius;
    if disks.iter().all(|d| d.x.hypot(d.y) <= tolerance) {
        return 0;
    }
    (2..=LARGEST_ORDER)
        .rev()
        .find(|&n| maps_onto_itself(disks, TAU / f64::from(n), tolerance))
        .unwrap_or(1)
}

/// Whether rotating by `angle` maps the set of disks into (and so, the rotation being a
/// bijection of the plane and the sets finite, onto) itself.
fn maps_onto_itself(disks: &[Disk], angle: f64, tolerance: f64) -> bool {
    let (sin, cos) = angle.sin_cos();
    disks.iter().all(|d| {
        let x = d.x * cos - d.y * sin;
        let y = d.x * sin + d.y * cos;
        disks
            .iter()
            .any(|e| (e.x - x).hypot(e.y - y) <= tolerance && (e.r - d.r).abs() <= tolerance)
    })
}
