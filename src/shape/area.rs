//! Exact area of a union of disks, by Green's theorem over the boundary of the union.
//!
//! The boundary of a union of disks is made of the arcs of the circles that no other disk
//! covers. Area = (1/2) * integral of (x dy - y dx) along that boundary, counterclockwise
//! around the union and clockwise around its holes. Traversing every uncovered arc
//! counterclockwise about its own disk's centre gives exactly that orientation: the union
//! lies on the inner side of each such arc. For an arc of the circle (cx, cy, r) from angle
//! a to angle b:
//!
//! (1/2) * [ r^2 (b - a) + cx r (sin b - sin a) - cy r (cos b - cos a) ].

use super::Disk;
use std::f64::consts::{PI, TAU};

/// Relative tolerance under which one disk counts as inside another (internally tangent, or
/// protruding by a rounding error). Treating such a disk as covered changes the area by
/// far less than the rounding error of the sum itself.
const CONTAINMENT_TOLERANCE: f64 = 1e-12;

/// The exact area of the union of the disks.
///
/// Identical disks are counted once; a disk inside another, tangent disks and disjoint disks
/// are all handled. Disks of radius 0 add nothing. Returns NaN if any coordinate or radius
/// is not finite or a radius is negative, and 0 for no disks.
pub fn union_area(disks: &[Disk]) -> f64 {
    if disks
        .iter()
        .any(|d| !(d.x.is_finite() && d.y.is_finite() && d.r.is_finite() && d.r >= 0.0))
    {
        return f64::NAN;
    }
    let disks: Vec<Disk> = disks.iter().copied().filter(|d| d.r > 0.0).collect();
    if disks.is_empty() {
        return 0.0;
    }

    // Work about a local origin so that the cx, cy terms, which cancel over closed
    // boundaries, do not swamp the r^2 terms when the shape sits far from (0, 0).
    let (ox, oy) = super::mean_centre(&disks);
    let disks = super::moved_to_origin(&disks, ox, oy);
    let largest_radius = disks.iter().map(|d| d.r).fold(0.0_f64, f64::max);
    let tolerance = CONTAINMENT_TOLERANCE * largest_radius;

    // A disk inside another disk adds nothing to the union; of two coincident disks the
    // first is kept. Containment is transitive, so dropping disks that lie inside dropped
    // disks is also safe.
    let covered: Vec<bool> = (0..disks.len())
        .map(|j| {
            disks.iter().enumerate().any(|(i, outer)| {
                if i == j {
                    return false;
                }
                let inner = &disks[j];
                let contains = inside(inner, outer, tolerance);
                let mutual = contains && inside(outer, inner, tolerance);
                contains && (!mutual || i < j)
            })
        })
        .collect();
    let kept: Vec<Disk> = disks
        .iter()
        .zip(&covered)
        .filter(|(_, &c)| !c)
        .map(|(d, _)| *d)
        .collect();

    // Covered arcs, as (start angle, width), per kept disk. Each crossing point of two
    // circles is computed once, in the frame of the pair, and both circles' arcs end at
    // that same point: the boundary then closes to rounding error. (Computing each circle's
    // half-angle on its own, by acos, leaves gaps of ~1e-8 rad at nearly tangent pairs,
    // and an open boundary makes Green's sum depend on the origin.)
    let mut covered_arcs: Vec<Vec<(f64, f64)>> = vec![Vec::new(); kept.len()];
    for (i, a) in kept.iter().enumerate() {
        for (j, b) in kept.iter().enumerate().skip(i + 1) {
            let dx = b.x - a.x;
            let dy = b.y - a.y;
            let d = dx.hypot(dy);
            if d >= a.r + b.r {
                continue; // disjoint or externally tangent: they share at most one point
            }
            // Neither disk is inside the other (kept disks), so d > tolerance > 0. In the
            // frame with a at the origin and b at (d, 0), the circles cross at (p, +-h),
            // with p + q = d; h from Heron's formula for the triangle (d, r_a, r_b), whose
            // factors are formed directly so that none cancels.
            let difference = (a.r - b.r) * (a.r + b.r);
            let p = (d * d + difference) / (2.0 * d);
            let q = (d * d - difference) / (2.0 * d);
            let heron = (a.r + b.r - d) * (d + a.r - b.r) * (d - a.r + b.r) * (a.r + b.r + d);
            let h = heron.max(0.0).sqrt() / (2.0 * d);
            let towards_b = dy.atan2(dx);
            let half_a = h.atan2(p);
            let half_b = h.atan2(q);
            covered_arcs[i].push((towards_b - half_a, 2.0 * half_a));
            covered_arcs[j].push((towards_b + PI - half_b, 2.0 * half_b));
        }
    }

    let mut area = 0.0;
    let mut intervals: Vec<(f64, f64)> = Vec::with_capacity(2 * kept.len());
    for (disk, arcs) in kept.iter().zip(&covered_arcs) {
        intervals.clear();
        if arcs.iter().any(|&(_, width)| width >= TAU) {
            continue;
        }
        for &(start, width) in arcs {
            let start = start.rem_euclid(TAU);
            let end = start + width;
            if end > TAU {
                intervals.push((start, TAU));
                intervals.push((0.0, end - TAU));
            } else {
                intervals.push((start, end));
            }
        }
        intervals.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Walk the merged covered intervals; the gaps between them are the uncovered arcs.
        let mut cursor = 0.0_f64;
        for &(start, end) in &intervals {
            if start > cursor {
                area += arc_term(disk, cursor, start);
            }
            cursor = cursor.max(end);
        }
        if cursor < TAU {
            area += arc_term(disk, cursor, TAU);
        }
    }
    area
}

/// Whether `inner` lies inside `outer` (up to `tolerance`).
fn inside(inner: &Disk, outer: &Disk, tolerance: f64) -> bool {
    let d = (inner.x - outer.x).hypot(inner.y - outer.y);
    d + inner.r <= outer.r + tolerance
}

/// (1/2) * integral of (x dy - y dx) along the circle of `disk`, counterclockwise from
/// angle a to angle b.
fn arc_term(disk: &Disk, a: f64, b: f64) -> f64 {
    let r = disk.r;
    0.5 * (r * r * (b - a) + disk.x * r * (b.sin() - a.sin()) - disk.y * r * (b.cos() - a.cos()))
}
