//! `polyrsa check --exact`: a saturation test that cannot miss a hole, in the manner of RSA3D's
//! test mode. Voxels tile the whole configuration space (x, y, angle); a voxel goes when one
//! placed figure provably covers all of it, and is split otherwise, until none is left (a
//! proof of saturation), a voxel's centre is a free position (a counterexample, reported), or
//! a resource bound is met ("undecided", never "saturated").
//!
//! The geometry is check's own (the standard library's sin/cos, its own bucket grid), shared
//! with nothing in the kernels.
//!
//! Removal bound: for a virtual figure anywhere in a voxel with centre c = (x, y, angle),
//! half-extents (hx, hy, ha), disk i of it at offset d_i from the figure's centre moves from its
//! place at c by at most sqrt(hx^2 + hy^2) + |d_i| ha (a rotation by at most ha moves a point at
//! distance |d_i| by 2 |d_i| sin(ha / 2) <= |d_i| ha). So when, at c, disk i lies closer to disk
//! k of a placed figure than r_i + r_k + clearance by more than that movement and the rounding
//! tolerance, every position in the voxel overlaps that figure and the voxel holds no free point.
//!
//! Boundaries: a free or walled box has no periodic images (only the figures themselves are
//! near a voxel). With walls a voxel also goes when one virtual disk i lies beyond an edge
//! everywhere in it: at the centre its distance to that edge, plus its movement and the
//! tolerance, is below r_i + clearance; and a centre is free only when every disk there clears
//! every edge by r_i + clearance + tolerance.
//!
//! Why single-figure removal ends: in a saturated packing each position is covered; where the
//! boundaries of two figures' excluded regions cross, the positions just outside both must be
//! covered by a third figure, which then covers the crossing point with room to spare (four
//! boundaries through one point of a 3-D space do not happen for positions drawn at random). So
//! every position lies inside some single figure's excluded region by a positive depth, and
//! voxels small enough are each removed by one figure. Slivers covered only by two figures
//! together are handled by going deep (down to [`MIN_EXTENT_RELATIVE`]); a voxel at that bound
//! that neither goes nor has a free centre makes the answer "undecided".

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;

use super::BucketGrid;
use crate::backend::Figure;
use crate::config::Boundary;
use crate::shape::Disk;

/// Rounding tolerance, relative to the length scale (world side + 2 shape diameters): every
/// distance, shift and bound here is computed in double from numbers at most that large, with
/// a few dozen roundings of at most 2^-53 each; 1e-13 is about 450 such roundings.
pub const TOLERANCE_RELATIVE: f64 = 1e-13;

/// The deepest split, as the smallest voxel extent (half-diagonal in x, y, or the largest
/// disk's movement over the angle extent) relative to the shape's enclosing diameter: far
/// above the rounding tolerance (1e-13 of the world), far below any space a figure could use.
pub const MIN_EXTENT_RELATIVE: f64 = 1e-9;

/// How the saturation of one packing turned out.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "verdict")]
pub enum Verdict {
    /// no voxel left: every position overlaps a placed figure
    Saturated,
    /// this position (x, y, angle) overlaps no figure (clears every one by the clearance)
    Free { position: [f64; 3] },
    /// the voxel budget ran out, or voxels at the depth bound could neither be removed nor had
    /// a free centre
    Undecided { reason: String },
}

/// What the exact test did and found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ExactCheck {
    #[serde(flatten)]
    pub verdict: Verdict,
    /// voxels whose centre was tested (each one removed, split, found free or left at the bound)
    pub voxels_tested: u64,
    /// the most splits a voxel took from its starting voxel
    pub deepest_split: u32,
    /// voxels at the depth bound that were neither removable nor free at the centre
    pub voxels_at_bound: u64,
    pub seconds: f64,
    /// the angles the virtual figure took: [0, angle_range)
    pub angle_range: f64,
    /// why that range (the recorded one, verified by check's own symmetry test, or the full
    /// circle)
    pub angle_range_reason: String,
    /// absolute rounding tolerance (a length) every removal and every free verdict keeps
    pub tolerance: f64,
    /// how far a free position must clear every figure (an f32 run's; 0 for f64)
    pub clearance: f64,
}

/// The range of angles the virtual figure must take: the recorded angle range when check's own
/// test finds that rotating the shape by it maps the shape onto itself (then [0, range) holds
/// every orientation), else the full circle. Returns the range, the extra length error the
/// symmetry leaves (rotations by multiples of the range, each off by the measured mismatch),
/// and the reason.
pub fn angle_range_for(disks: &[Disk], recorded: Option<f64>) -> (f64, f64, String) {
    let full = std::f64::consts::TAU;
    let Some(range) = recorded.filter(|r| r.is_finite() && *r > 0.0 && *r < full) else {
        return (full, 0.0, "the full circle".to_string());
    };
    let scale = disks
        .iter()
        .map(|d| d.x.hypot(d.y) + d.r)
        .fold(0.0, f64::max);
    let (s, c) = range.sin_cos();
    // each rotated disk's distance to the nearest disk of the shape, radius difference included
    let mismatch = disks
        .iter()
        .map(|d| {
            let (x, y) = (d.x * c - d.y * s, d.x * s + d.y * c);
            disks
                .iter()
                .map(|e| (x - e.x).hypot(y - e.y) + (d.r - e.r).abs())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    let turns = (full / range).ceil();
    // twice the measured mismatch: the measurement rounds too
    let error = 2.0 * mismatch * turns;
    if error <= 1e-9 * scale {
        (
            range,
            error,
            "the recorded angle range: a symmetry of the shape by check's own test".to_string(),
        )
    } else {
        (
            full,
            0.0,
            format!(
                "the full circle: the recorded angle range {range} is not a symmetry of the \
                 shape by check's own test"
            ),
        )
    }
}

/// A disk of a placed figure's periodic image near a voxel: its centre (shifted to that image)
/// and radius.
#[derive(Clone, Copy)]
struct Near {
    x: f64,
    y: f64,
    r: f64,
}

#[derive(Clone, Copy)]
struct Voxel {
    lo: [f64; 3],
    hi: [f64; 3],
    depth: u32,
}

/// Everything fixed during one exact test.
struct Space<'a> {
    disks: &'a [Disk],
    /// |d_i|: how far each disk's centre lies from the figure's centre
    offsets: Vec<f64>,
    largest_offset: f64,
    /// with walls, the box's sides (every disk must lie inside); None for the other boundaries
    walls: Option<[f64; 2]>,
    clearance: f64,
    tolerance: f64,
    min_extent: f64,
    budget: u64,
    // shared progress
    tested: AtomicU64,
    deepest: AtomicU64,
    at_bound: AtomicU64,
    out_of_budget: AtomicBool,
    /// a free centre was found: every thread stops (which one is reported can then depend on
    /// the threads' timing; each is checked free the same way)
    found_free: AtomicBool,
    free: Mutex<Vec<(usize, [f64; 3])>>,
}

/// Per-thread scratch for the voxels on the current path, one level after another: for each
/// disk of the virtual figure, the placed disks that may still touch it somewhere in the voxel
/// (`ranges` holds one (start, end) into `near` per virtual disk and level).
struct Scratch {
    near: Vec<Near>,
    ranges: Vec<(usize, usize)>,
}

impl Space<'_> {
    /// Tests `voxel`, whose per-disk lists start at `scratch.ranges[level..]`, then its children
    /// (depth first). Returns false when the test must stop (the budget, or a free point found).
    fn visit(&self, root: usize, voxel: Voxel, level: usize, scratch: &mut Scratch) -> bool {
        if self.out_of_budget.load(Ordering::Relaxed) || self.found_free.load(Ordering::Relaxed) {
            return false;
        }
        if self.tested.fetch_add(1, Ordering::Relaxed) >= self.budget {
            self.out_of_budget.store(true, Ordering::Relaxed);
            return false;
        }
        self.deepest
            .fetch_max(voxel.depth as u64, Ordering::Relaxed);
        let centre: [f64; 3] =
            std::array::from_fn(|a| voxel.lo[a] + (voxel.hi[a] - voxel.lo[a]) * 0.5);
        let half: [f64; 3] =
            std::array::from_fn(|a| (centre[a] - voxel.lo[a]).max(voxel.hi[a] - centre[a]));
        let spread = half[0].hypot(half[1]);
        let turn = half[2];
        let (s, c) = centre[2].sin_cos();
        let (near_end, ranges_end) = (scratch.near.len(), scratch.ranges.len());
        let mut free = true;
        // Does what lies `distance` from virtual disk i at the voxel's centre exclude the disk
        // (`contact`: the least distance that does not) at every position of the voxel? Near it
        // at the centre, it keeps the centre from being free.
        let mut excludes = |distance: f64, contact: f64, movement: f64| {
            if distance < contact + self.tolerance {
                free = false;
            }
            distance + movement < contact
        };
        let mut covered = false;
        'disks: for (i, d) in self.disks.iter().enumerate() {
            // virtual disk i at the voxel's centre, and how far it can move within the voxel
            let p = [centre[0] + d.x * c - d.y * s, centre[1] + d.x * s + d.y * c];
            let movement = spread + self.offsets[i] * turn + self.tolerance;
            if let Some(world) = self.walls {
                // disk i out of the box at every position of the voxel
                let edge = p[0].min(world[0] - p[0]).min(p[1]).min(world[1] - p[1]);
                if excludes(edge, d.r + self.clearance, movement) {
                    covered = true;
                    break 'disks;
                }
            }
            let (from, to) = scratch.ranges[level + i];
            let start = scratch.near.len();
            for k in from..to {
                let q = scratch.near[k];
                let (ex, ey) = (q.x - p[0], q.y - p[1]);
                let distance = (ex * ex + ey * ey).sqrt();
                let contact = d.r + q.r + self.clearance;
                // this placed disk overlaps disk i at every position of the voxel
                if excludes(distance, contact, movement) {
                    covered = true;
                    break 'disks;
                }
                // a disk that stays clear of disk i everywhere in this voxel stays clear in
                // its children (each child's centre lies within the difference of the two
                // movements of the parent's)
                if distance < contact + movement {
                    scratch.near.push(q);
                }
            }
            scratch.ranges.push((start, scratch.near.len()));
        }
        if covered {
            scratch.near.truncate(near_end);
            scratch.ranges.truncate(ranges_end);
            return true;
        }
        let mut keep_going = true;
        let angle_term = self.largest_offset * turn;
        if free {
            let mut found = self.free.lock().unwrap_or_else(|e| e.into_inner());
            found.push((root, centre));
            self.found_free.store(true, Ordering::Relaxed);
            keep_going = false;
        } else if spread.max(angle_term) < self.min_extent {
            self.at_bound.fetch_add(1, Ordering::Relaxed);
        } else {
            // split the dimensions that decide the bound: x and y together, the angle alone,
            // or all three when their parts are alike (a disk at the centre never splits the
            // angle)
            let split_xy = spread >= 0.5 * angle_term;
            let split_angle = angle_term >= 0.5 * spread;
            let halves = |a: usize, split: bool| -> [(f64, f64); 2] {
                let mid = voxel.lo[a] + (voxel.hi[a] - voxel.lo[a]) * 0.5;
                match split {
                    true => [(voxel.lo[a], mid), (mid, voxel.hi[a])],
                    false => [(voxel.lo[a], voxel.hi[a]); 2],
                }
            };
            let count = |split: bool| if split { 2 } else { 1 };
            let (xs, ys, angles) = (
                halves(0, split_xy),
                halves(1, split_xy),
                halves(2, split_angle),
            );
            'children: for &(x0, x1) in &xs[..count(split_xy)] {
                for &(y0, y1) in &ys[..count(split_xy)] {
                    for &(a0, a1) in &angles[..count(split_angle)] {
                        let child = Voxel {
                            lo: [x0, y0, a0],
                            hi: [x1, y1, a1],
                            depth: voxel.depth + 1,
                        };
                        if !self.visit(root, child, ranges_end, scratch) {
                            keep_going = false;
                            break 'children;
                        }
                    }
                }
            }
        }
        scratch.near.truncate(near_end);
        scratch.ranges.truncate(ranges_end);
        keep_going
    }
}

/// Inputs of one exact test.
pub struct ExactInput<'a> {
    pub disks: &'a [Disk],
    pub world: [f64; 2],
    pub figures: &'a [Figure],
    pub recorded_angle_range: Option<f64>,
    /// the box's edges: images only for periodic, disks kept inside for wall
    pub boundary: Boundary,
    pub clearance: f64,
    /// at most this many voxels tested
    pub budget: u64,
}

/// Runs the exact saturation test of one packing on all cores.
pub fn exact_saturation(input: &ExactInput) -> ExactCheck {
    let start = Instant::now();
    let disks = input.disks;
    let world = input.world;
    let offsets: Vec<f64> = disks.iter().map(|d| d.x.hypot(d.y)).collect();
    let largest_offset = offsets.iter().copied().fold(0.0, f64::max);
    let radius = disks
        .iter()
        .map(|d| d.x.hypot(d.y) + d.r)
        .fold(0.0, f64::max);
    let (angle_range, symmetry_error, angle_range_reason) =
        angle_range_for(disks, input.recorded_angle_range);
    let scale = world[0].max(world[1]) + 4.0 * radius + input.clearance;
    let tolerance = TOLERANCE_RELATIVE * scale + symmetry_error;
    let reach = 2.0 * radius + input.clearance;
    // figure centres wrapped into the world (check refuses rows outside it; this keeps the grid
    // indices sound whatever comes)
    let centres: Vec<[f64; 2]> = input
        .figures
        .iter()
        .map(|f| [f.x.rem_euclid(world[0]), f.y.rem_euclid(world[1])])
        .collect();
    let placed: Vec<Vec<[f64; 2]>> = input
        .figures
        .iter()
        .zip(&centres)
        .map(|(f, centre)| {
            let (s, c) = f.angle.sin_cos();
            disks
                .iter()
                .map(|d| [centre[0] + d.x * c - d.y * s, centre[1] + d.x * s + d.y * c])
                .collect()
        })
        .collect();
    // the bucket grid, buckets at least `reach` wide and no more buckets than about four per
    // figure (a huge world with few figures needs no fine grid); each bucket is a starting
    // voxel in x and y
    let buckets = BucketGrid::sides(world, reach, input.figures.len());
    let width = [world[0] / buckets[0] as f64, world[1] / buckets[1] as f64];
    let of: Vec<usize> = centres
        .iter()
        .map(|centre| {
            let b = |a: usize| ((centre[a] / width[a]) as usize).min(buckets[a] - 1);
            b(1) * buckets[0] + b(0)
        })
        .collect();
    let grid = BucketGrid::new(&of, buckets[0] * buckets[1]);
    // the bucket side's half-diagonal, and starting angle slices of a similar size
    let spread0 = (0.5 * width[0]).hypot(0.5 * width[1]);
    let slices = match largest_offset > 0.0 {
        true => {
            ((largest_offset * angle_range / (2.0 * spread0)).ceil() as usize).clamp(1, 1 << 16)
        }
        false => 1,
    };
    let edge = |i: usize, n: usize, total: f64| -> f64 {
        if i == n {
            total
        } else {
            total * i as f64 / n as f64
        }
    };
    let min_extent = MIN_EXTENT_RELATIVE * 2.0 * radius;
    let space = Space {
        disks,
        offsets,
        largest_offset,
        walls: (input.boundary == Boundary::Wall).then_some(world),
        clearance: input.clearance,
        tolerance,
        min_extent: min_extent.max(1e3 * tolerance),
        budget: input.budget,
        tested: AtomicU64::new(0),
        deepest: AtomicU64::new(0),
        at_bound: AtomicU64::new(0),
        out_of_budget: AtomicBool::new(false),
        found_free: AtomicBool::new(false),
        free: Mutex::new(Vec::new()),
    };
    let roots = buckets[0] * buckets[1] * slices;
    (0..roots).into_par_iter().for_each_init(
        || Scratch {
            near: Vec::new(),
            ranges: Vec::new(),
        },
        |scratch, root| {
            let slice = root % slices;
            let bucket = root / slices;
            let (bx, by) = (bucket % buckets[0], bucket / buckets[0]);
            let voxel = Voxel {
                lo: [
                    edge(bx, buckets[0], world[0]),
                    edge(by, buckets[1], world[1]),
                    edge(slice, slices, angle_range),
                ],
                hi: [
                    edge(bx + 1, buckets[0], world[0]),
                    edge(by + 1, buckets[1], world[1]),
                    edge(slice + 1, slices, angle_range),
                ],
                depth: 0,
            };
            // every image of every figure whose centre may lie within reach of this voxel: the
            // buckets up to `steps` away, wrapping around the world with the image's shift
            let distance = reach + spread0 + tolerance;
            // (one bucket more than the distance needs: a centre on a bucket edge may round into
            // the next bucket)
            let steps = width.map(|w| (distance / w + 0.5).ceil() as i64 + 1);
            scratch.near.clear();
            scratch.ranges.clear();
            let centre = [
                0.5 * (voxel.lo[0] + voxel.hi[0]),
                0.5 * (voxel.lo[1] + voxel.hi[1]),
            ];
            for oy in -steps[1]..=steps[1] {
                for ox in -steps[0]..=steps[0] {
                    let at = |b: usize, o: i64, n: usize, w: f64| {
                        let raw = b as i64 + o;
                        let wrapped = raw.rem_euclid(n as i64);
                        (wrapped as usize, (raw - wrapped) / n as i64, w)
                    };
                    let (cx, wraps_x, wx) = at(bx, ox, buckets[0], world[0]);
                    let (cy, wraps_y, wy) = at(by, oy, buckets[1], world[1]);
                    if !input.boundary.is_periodic() && (wraps_x != 0 || wraps_y != 0) {
                        // no images beyond a free or walled box's edges
                        continue;
                    }
                    let shift = [wraps_x as f64 * wx, wraps_y as f64 * wy];
                    for &j in grid.figures(cy * buckets[0] + cx) {
                        let (dx, dy) = (
                            centres[j][0] + shift[0] - centre[0],
                            centres[j][1] + shift[1] - centre[1],
                        );
                        if dx * dx + dy * dy >= distance * distance {
                            continue;
                        }
                        scratch
                            .near
                            .extend(placed[j].iter().zip(disks).map(|(q, d)| Near {
                                x: q[0] + shift[0],
                                y: q[1] + shift[1],
                                r: d.r,
                            }));
                    }
                }
            }
            // (the same image twice only when the scan wraps the whole world; harmless)
            let all = (0, scratch.near.len());
            scratch.ranges.extend(std::iter::repeat_n(all, disks.len()));
            space.visit(root, voxel, 0, scratch);
        },
    );
    let free = space
        .free
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .min_by_key(|(root, _)| *root);
    let voxels_at_bound = space.at_bound.load(Ordering::Relaxed);
    let tested = space.tested.load(Ordering::Relaxed).min(input.budget);
    let verdict = match free {
        Some((_, position)) => Verdict::Free { position },
        None if space.out_of_budget.load(Ordering::Relaxed) => Verdict::Undecided {
            reason: format!("the budget of {} voxels ran out", input.budget),
        },
        None if voxels_at_bound > 0 => Verdict::Undecided {
            reason: format!(
                "{voxels_at_bound} voxel{} at the depth bound (extent {:.1e}) neither covered by \
                 one figure nor free at the centre",
                if voxels_at_bound == 1 { "" } else { "s" },
                space.min_extent
            ),
        },
        None => Verdict::Saturated,
    };
    ExactCheck {
        verdict,
        voxels_tested: tested,
        deepest_split: space.deepest.load(Ordering::Relaxed) as u32,
        voxels_at_bound,
        seconds: start.elapsed().as_secs_f64(),
        angle_range,
        angle_range_reason,
        tolerance,
        clearance: input.clearance,
    }
}
