//! Rotational symmetry of a centred polydisk, which lets the engine draw orientations from
//! [0, 2 pi / n) instead of [0, 2 pi): fewer voxels for the same angular resolution.

use super::Disk;
use std::f64::consts::TAU;

/// The largest n tried. Any n that divides the true order also works, so a shape of order
/// 24 reports 12 and a shape of order 13 reports 1, both correct (if not the tightest) ranges.
const LARGEST_ORDER: u32 = 12;

/// Relative tolerance (in units of the enclosing radius) for two disks to count as equal.
const TOLERANCE: f64 = 1e-12;

/// The stated tolerance of [`symmetrized`] (in units of the enclosing radius): a shape that a
/// rotation maps onto itself within it is taken as symmetric and made exactly so. A shape file
/// writes numbers to some digits (sqrt(3)/2 as 0.8660254 is off by 3.8e-9); 1e-6 covers seven
/// significant digits with room, and moves no disk by more than 1e-6 R.
pub const STATED_TOLERANCE: f64 = 1e-6;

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

/// The shape made exactly symmetric when a rotation by 2 pi / n maps it onto itself within
/// [`STATED_TOLERANCE`] R but not within the exact test's 1e-12 R: each orbit of n disks
/// (disk k the rotation by k 2 pi / n of disk 0, within the tolerance) is replaced by the exact
/// rotations of its mean (the members rotated back, averaged; radii averaged), a disk on the
/// centre by the centre. Then the engine, which draws angles from [0, 2 pi / n), and check,
/// which verifies that range to 1e-9 R, agree that the shape is symmetric. Disk order is kept;
/// a shape that needs no change (symmetric exactly, or not within the tolerance) is returned
/// as it is, bit for bit.
pub(super) fn symmetrized(disks: Vec<Disk>, enclosing_radius: f64) -> Vec<Disk> {
    let tolerance = STATED_TOLERANCE * enclosing_radius;
    // an exact order stays; only a higher one within the tolerance is worth a change (a
    // hexagon written with 0.8660254 is exactly 2-fold by its signs, and 6-fold to 4e-9)
    let exact = rotational_symmetry(&disks, enclosing_radius);
    if exact == 0 || disks.iter().all(|d| d.x.hypot(d.y) <= tolerance) {
        return disks;
    }
    for n in (exact + 1..=LARGEST_ORDER).rev() {
        if let Some(snapped) = snap(&disks, n, tolerance) {
            return snapped;
        }
    }
    disks
}

fn rotate(d: Disk, angle: f64) -> Disk {
    let (sin, cos) = angle.sin_cos();
    Disk {
        x: d.x * cos - d.y * sin,
        y: d.x * sin + d.y * cos,
        r: d.r,
    }
}

/// The disks made exactly symmetric of order n, or None when rotation by 2 pi / n does not map
/// them onto themselves within `tolerance`.
fn snap(disks: &[Disk], n: u32, tolerance: f64) -> Option<Vec<Disk>> {
    let step = TAU / f64::from(n);
    let mut snapped: Vec<Option<Disk>> = vec![None; disks.len()];
    for first in 0..disks.len() {
        if snapped[first].is_some() {
            continue;
        }
        let d = disks[first];
        if d.x.hypot(d.y) <= tolerance {
            snapped[first] = Some(Disk {
                x: 0.0,
                y: 0.0,
                r: d.r,
            });
            continue;
        }
        // the orbit: for each k, the nearest disk not yet taken to d rotated by k steps
        let mut orbit = vec![first];
        for k in 1..n {
            let target = rotate(d, step * f64::from(k));
            let member = (0..disks.len())
                .filter(|&j| snapped[j].is_none() && !orbit.contains(&j))
                .map(|j| {
                    let e = disks[j];
                    (
                        (e.x - target.x).hypot(e.y - target.y),
                        (e.r - target.r).abs(),
                        j,
                    )
                })
                .filter(|&(distance, radius, _)| distance <= tolerance && radius <= tolerance)
                .min_by(|a, b| a.0.total_cmp(&b.0))?;
            orbit.push(member.2);
        }
        let mut mean = Disk {
            x: 0.0,
            y: 0.0,
            r: 0.0,
        };
        for (k, &j) in orbit.iter().enumerate() {
            let back = rotate(disks[j], -step * k as f64);
            mean.x += back.x / f64::from(n);
            mean.y += back.y / f64::from(n);
            mean.r += back.r / f64::from(n);
        }
        for (k, &j) in orbit.iter().enumerate() {
            snapped[j] = Some(if k == 0 {
                mean
            } else {
                rotate(mean, step * k as f64)
            });
        }
    }
    snapped.into_iter().collect()
}
