//! The exact minimal enclosing circle of a set of disks.
//!
//! For a centre c, the smallest circle centred at c that contains every disk has radius
//! F(c) = max_i (|c - c_i| + r_i). F is convex, and the minimal enclosing circle is centred
//! at its unique minimiser. That circle is determined by at most three of the disks, to
//! which it is internally tangent (a basis, as for points):
//! - one disk: the circle is that disk (it contains all the others);
//! - two disks: the smallest circle containing both, centred on their line of centres, with
//!   R = (d + r1 + r2) / 2;
//! - three disks: a circle internally tangent to all three, |c - c_i| = R - r_i (an
//!   Apollonius problem; subtracting the equations pairwise leaves two linear equations in
//!   (c, R) and one quadratic).
//!
//! With at most 64 disks every such candidate centre can be tried: the minimal enclosing
//! circle is the candidate with the smallest F(c). Evaluating F at each candidate, rather
//! than trusting the candidate's own radius, makes every candidate a valid enclosing
//! circle, so an inaccurate candidate (a nearly collinear triple) can only lose the
//! comparison; it can never produce a circle that misses a disk. The cost is
//! O(n^3) candidates times O(n), a few million operations for n = 64, once per run.

use super::Disk;

/// The smallest circle containing all the disks, as (cx, cy, R). Exact up to rounding: R is
/// max_i (|c - c_i| + r_i) at the returned centre, so every disk lies inside as computed.
/// Returns (NaN, NaN, NaN) for no disks or for non-finite input.
pub fn minimal_enclosing_circle(disks: &[Disk]) -> (f64, f64, f64) {
    if disks.is_empty()
        || disks
            .iter()
            .any(|d| !(d.x.is_finite() && d.y.is_finite() && d.r.is_finite()))
    {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    // A local origin keeps the squared terms of the Apollonius solution well scaled.
    let (ox, oy) = super::mean_centre(disks);
    let local = super::moved_to_origin(disks, ox, oy);

    let mut best = Best::new(&local);
    for a in &local {
        best.offer(a.x, a.y);
    }
    for (i, a) in local.iter().enumerate() {
        for b in &local[i + 1..] {
            if let Some((x, y)) = pair_centre(a, b) {
                best.offer(x, y);
            }
        }
    }
    for (i, a) in local.iter().enumerate() {
        for (j, b) in local.iter().enumerate().skip(i + 1) {
            for c in &local[j + 1..] {
                for (x, y) in triple_centres(a, b, c).into_iter().flatten() {
                    best.offer(x, y);
                }
            }
        }
    }
    (best.x + ox, best.y + oy, best.radius)
}

/// The best candidate centre so far.
struct Best<'a> {
    disks: &'a [Disk],
    x: f64,
    y: f64,
    radius: f64,
}

impl<'a> Best<'a> {
    fn new(disks: &'a [Disk]) -> Self {
        Best {
            disks,
            x: f64::NAN,
            y: f64::NAN,
            radius: f64::INFINITY,
        }
    }

    fn offer(&mut self, x: f64, y: f64) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        // Stop as soon as this centre cannot win: most candidates fail within a few disks.
        let mut radius = 0.0_f64;
        for d in self.disks {
            radius = radius.max((x - d.x).hypot(y - d.y) + d.r);
            if radius >= self.radius {
                return;
            }
        }
        self.x = x;
        self.y = y;
        self.radius = radius;
    }
}

/// The centre of the smallest circle containing disks a and b, on their line of centres.
/// (When one disk contains the other this point is not the best centre, which is harmless:
/// the larger disk's own centre is a candidate too.)
fn pair_centre(a: &Disk, b: &Disk) -> Option<(f64, f64)> {
    let dx = b.x - a.x;
    let dy = b.y - a.y;
    let d = dx.hypot(dy);
    if d <= 0.0 {
        return None;
    }
    let radius = 0.5 * (d + a.r + b.r);
    let t = (radius - a.r) / d;
    Some((a.x + t * dx, a.y + t * dy))
}

/// Centres of the circles internally tangent to the three disks: |c - c_k| = R - r_k.
///
/// With u_k = c_k - c_a and c' = c - c_a, subtracting the equation for a from those for b
/// and c gives 2 u_k . c' = |u_k|^2 - (r_k^2 - r_a^2) + 2 R (r_k - r_a), so c' = p + R q;
/// then |c'|^2 = (R - r_a)^2 is a quadratic in R. Collinear centres give no candidate: the
/// minimal circle of a collinear basis is centred on the line and determined by two disks.
fn triple_centres(a: &Disk, b: &Disk, c: &Disk) -> [Option<(f64, f64)>; 2] {
    let (u1x, u1y) = (b.x - a.x, b.y - a.y);
    let (u2x, u2y) = (c.x - a.x, c.y - a.y);
    let det = 2.0 * (u1x * u2y - u1y * u2x);
    let scale = (u1x.abs() + u1y.abs()) * (u2x.abs() + u2y.abs());
    if det.is_nan() || det.abs() <= 1e-14 * scale {
        return [None, None];
    }
    // Right-hand sides: constant part k and the part proportional to R.
    let k1 = u1x * u1x + u1y * u1y - (b.r - a.r) * (b.r + a.r);
    let k2 = u2x * u2x + u2y * u2y - (c.r - a.r) * (c.r + a.r);
    let m1 = 2.0 * (b.r - a.r);
    let m2 = 2.0 * (c.r - a.r);
    // Solve [2 u1; 2 u2] v = rhs by Cramer's rule (det is that matrix's determinant / 2),
    // for rhs = k and rhs = m.
    let solve = |s1: f64, s2: f64| -> (f64, f64) {
        ((s1 * u2y - u1y * s2) / det, (u1x * s2 - s1 * u2x) / det)
    };
    let (px, py) = solve(k1, k2);
    let (qx, qy) = solve(m1, m2);
    // (q.q - 1) R^2 + 2 (p.q + r_a) R + (p.p - r_a^2) = 0
    let qa = qx * qx + qy * qy - 1.0;
    let qb = 2.0 * (px * qx + py * qy + a.r);
    let qc = px * px + py * py - a.r * a.r;
    let centre = |radius: f64| -> Option<(f64, f64)> {
        let x = a.x + px + radius * qx;
        let y = a.y + py + radius * qy;
        (radius.is_finite() && x.is_finite() && y.is_finite()).then_some((x, y))
    };
    if qa.abs() <= 1e-14 * (1.0 + qx * qx + qy * qy) {
        if qb == 0.0 {
            return [None, None];
        }
        return [centre(-qc / qb), None];
    }
    let discriminant = qb * qb - 4.0 * qa * qc;
    if discriminant < 0.0 {
        // A tangency that rounding pushed just out of reach: the double root.
        if discriminant > -1e-12 * qb * qb {
            return [centre(-qb / (2.0 * qa)), None];
        }
        return [None, None];
    }
    // The stable form of the two roots (no cancellation between -b and the square root).
    let root = discriminant.sqrt();
    let w = -0.5 * (qb + qb.signum() * root);
    let first = w / qa;
    let second = if w != 0.0 { qc / w } else { -qb / (2.0 * qa) };
    [centre(first), centre(second)]
}
