//! `polyrsa check`: verification of a written packing that shares no code with the engine (its
//! own geometry with the standard library's sin/cos and its own bucket grid): every pair
//! overlap-free under the run's boundary (minimum images only for a periodic box; with walls,
//! every disk inside the box), counts and density consistent with results.json, and
//! a saturation probe of uniform random trial insertions, and the exact saturation test of
//! [`exact`] (voxels over the whole configuration space: a proof, or a free position).

pub mod exact;

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rayon::prelude::*;

use crate::backend::Figure;
use crate::cli::CheckArgs;
use crate::config::Boundary;
use crate::error::{short_number, Error, Result};
use crate::results::{
    packing_files, packing_path, read_packing_rows, read_results, recorded_geometry,
    RecordedGeometry,
};
use crate::shape::Disk;

pub use exact::{ExactCheck, Verdict};

/// The figures of each bucket of a grid over the world, in figure order (one array, not a vector
/// a bucket: a check of 10^7 figures made 10^7 of them): [`Verifier`]'s, and the exact test's.
#[derive(Default)]
pub(crate) struct BucketGrid {
    /// bucket b's figures are entries[start[b]..start[b + 1]]
    start: Vec<usize>,
    entries: Vec<usize>,
}

impl BucketGrid {
    /// Buckets a side for a grid whose buckets are at least `reach` wide and no more than about
    /// four a figure: a huge world with few figures needs no fine grid, and must not allocate one.
    pub(crate) fn sides(world: [f64; 2], reach: f64, figures: usize) -> [usize; 2] {
        let most = (4 * figures).max(16) as f64;
        let fit = world.map(|w| (w / reach).floor().clamp(1.0, most));
        // keep the product bounded too
        let shrink = ((fit[0] * fit[1]) / most).sqrt().max(1.0);
        fit.map(|n| ((n / shrink).floor() as usize).max(1))
    }

    /// The grid of `buckets` buckets where figure i lies in bucket of[i] (a counting sort,
    /// stable: each bucket's figures in figure order).
    pub(crate) fn new(of: &[usize], buckets: usize) -> BucketGrid {
        let mut start = vec![0usize; buckets + 1];
        for &b in of {
            start[b + 1] += 1;
        }
        for b in 1..start.len() {
            start[b] += start[b - 1];
        }
        let mut fill = start.clone();
        let mut entries = vec![0usize; of.len()];
        for (index, &b) in of.iter().enumerate() {
            entries[fill[b]] = index;
            fill[b] += 1;
        }
        BucketGrid { start, entries }
    }

    /// Bucket b's figures.
    pub(crate) fn figures(&self, b: usize) -> &[usize] {
        &self.entries[self.start[b]..self.start[b + 1]]
    }
}

/// A world (periodic, free or walled) holding placed polydisks, with a bucket grid for neighbour
/// queries.
pub struct Verifier {
    disks: Vec<Disk>,
    reach: f64,
    world: [f64; 2],
    buckets: [usize; 2],
    grid: BucketGrid,
    /// absolute disk centres, figure j's at placed[j * disks.len()..(j + 1) * disks.len()]
    /// (flat: a check of 10^7 figures made 10^7 small vectors)
    placed: Vec<[f64; 2]>,
    centres: Vec<[f64; 2]>,
    /// how far a trial must clear every placed disk to fit ([`Verifier::with_clearance`])
    clearance: f64,
    /// periodic unless [`Verifier::with_boundary`] says otherwise
    boundary: Boundary,
}

impl Verifier {
    pub fn new(disks: &[Disk], world: [f64; 2], figures: &[Figure]) -> Verifier {
        let radius = disks
            .iter()
            .map(|d| d.x.hypot(d.y) + d.r)
            .fold(0.0, f64::max);
        let reach = 2.0 * radius;
        // (the 3x3 scan is complete with buckets `reach` wide; with fewer than 3 a side it
        // scans them all)
        let buckets = BucketGrid::sides(world, reach, figures.len());
        let mut verifier = Verifier {
            disks: disks.to_vec(),
            reach,
            world,
            buckets,
            grid: BucketGrid::default(),
            placed: Vec::new(),
            centres: figures.iter().map(|f| [f.x, f.y]).collect(),
            clearance: 0.0,
            boundary: Boundary::Periodic,
        };
        // on all cores: a check of a large packing is mostly this and the pair scan
        let k = disks.len();
        let mut placed = vec![[0.0; 2]; figures.len() * k];
        if k > 0 {
            placed
                .par_chunks_mut(k)
                .zip(figures.par_iter())
                .for_each(|(out, f)| verifier.disk_centres_into(f, out));
        }
        verifier.placed = placed;
        let of: Vec<usize> = figures
            .par_iter()
            .map(|f| verifier.bucket(f.x, f.y))
            .collect();
        verifier.grid = BucketGrid::new(&of, buckets[0] * buckets[1]);
        verifier
    }

    /// How many figures it holds.
    fn figure_count(&self) -> usize {
        self.centres.len()
    }

    /// Figure j's absolute disk centres.
    fn placed(&self, j: usize) -> &[[f64; 2]] {
        let k = self.disks.len();
        &self.placed[j * k..(j + 1) * k]
    }

    /// A trial fits only when every disk of it is this much (a length) beyond touching: an f32
    /// run's shapes are wider by its overlap margin, so space narrower than that is not space
    /// it could fill (kernels/rsa.h).
    pub fn with_clearance(mut self, clearance: f64) -> Verifier {
        self.clearance = clearance;
        self
    }

    /// The box's edges: free (no images: a figure a world away is far) or walls (a trial must
    /// also keep every disk inside, by the clearance).
    pub fn with_boundary(mut self, boundary: Boundary) -> Verifier {
        self.boundary = boundary;
        self
    }

    /// How far disk centres `a` (radii the shape's) stay inside the box's walls: the smallest
    /// over the disks of (distance to the nearest edge - r) / r, negative for a disk that pokes
    /// out.
    fn wall_margin(&self, a: &[[f64; 2]], extra: f64) -> f64 {
        a.iter()
            .zip(&self.disks)
            .map(|(p, d)| {
                let edge = p[0]
                    .min(self.world[0] - p[0])
                    .min(p[1])
                    .min(self.world[1] - p[1]);
                (edge - d.r - extra) / d.r
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Placed figures with a disk out of the box's walls by more than `tolerance` of its radius
    /// (none unless the boundary is a wall).
    pub fn figures_past_wall(&self, tolerance: f64) -> Vec<usize> {
        if self.boundary != Boundary::Wall {
            return Vec::new();
        }
        (0..self.figure_count())
            .filter(|&i| self.wall_margin(self.placed(i), 0.0) < -tolerance)
            .collect()
    }

    fn disk_centres(&self, f: &Figure) -> Vec<[f64; 2]> {
        let mut out = vec![[0.0; 2]; self.disks.len()];
        self.disk_centres_into(f, &mut out);
        out
    }

    fn disk_centres_into(&self, f: &Figure, out: &mut [[f64; 2]]) {
        let (s, c) = f.angle.sin_cos();
        for (o, d) in out.iter_mut().zip(&self.disks) {
            *o = [f.x + d.x * c - d.y * s, f.y + d.x * s + d.y * c];
        }
    }

    fn bucket_coords(&self, x: f64, y: f64) -> [usize; 2] {
        let b = |v: f64, w: f64, n: usize| ((v.rem_euclid(w) / w * n as f64) as usize).min(n - 1);
        [
            b(x, self.world[0], self.buckets[0]),
            b(y, self.world[1], self.buckets[1]),
        ]
    }

    fn bucket(&self, x: f64, y: f64) -> usize {
        let [bx, by] = self.bucket_coords(x, y);
        by * self.buckets[0] + bx
    }

    /// Indices of placed figures whose centre may lie within `reach` of (x, y).
    /// The figures of the 3x3 buckets around (x, y) (all of them along a side of fewer than 3:
    /// each bucket once either way), bucket by bucket.
    fn near(&self, x: f64, y: f64) -> impl Iterator<Item = usize> + '_ {
        let [bx, by] = self.bucket_coords(x, y);
        let span = |n: usize| if n >= 3 { [n - 1, 0, 1] } else { [0, 1, 2] };
        let [nx, ny] = self.buckets;
        let (sx, sy) = (span(nx), span(ny));
        let (kx, ky) = (nx.min(3), ny.min(3));
        sy.into_iter()
            .take(ky)
            .flat_map(move |dy| {
                sx.into_iter()
                    .take(kx)
                    .map(move |dx| ((by + dy) % ny) * nx + (bx + dx) % nx)
            })
            .flat_map(move |b| self.grid.figures(b).iter().copied())
    }

    /// [`Verifier::near`] in figure order, into `out`.
    fn near_sorted(&self, x: f64, y: f64, out: &mut Vec<usize>) {
        out.clear();
        out.extend(self.near(x, y));
        out.sort_unstable();
    }

    /// The displacement along an axis: the minimum image in a periodic box; as it is in a free or
    /// walled one, where a figure in a bucket the scan wraps around to is a world away.
    fn periodic(&self, d: f64, axis: usize) -> f64 {
        if !self.boundary.is_periodic() {
            return d;
        }
        let w = self.world[axis];
        d - w * (d / w).round()
    }

    /// The deepest relative overlap between the disk centres `a` and placed figure `j`, their
    /// disks widened by `extra` (a length): max over disk pairs of 1 - distance / (r_i + r_k +
    /// extra); <= 0 means no overlap.
    fn overlap_depth(&self, a: &[[f64; 2]], centre: [f64; 2], j: usize, extra: f64) -> f64 {
        let dx = self.periodic(self.centres[j][0] - centre[0], 0);
        let dy = self.periodic(self.centres[j][1] - centre[1], 1);
        let reach = self.reach + extra;
        if dx * dx + dy * dy >= reach * reach {
            return f64::NEG_INFINITY;
        }
        // shift figure j's disks to the minimum image next to `centre`
        let shift = [
            centre[0] + dx - self.centres[j][0],
            centre[1] + dy - self.centres[j][1],
        ];
        let mut depth = f64::NEG_INFINITY;
        for (i, p) in a.iter().enumerate() {
            for (k, q) in self.placed(j).iter().enumerate() {
                let ex = q[0] + shift[0] - p[0];
                let ey = q[1] + shift[1] - p[1];
                let contact = self.disks[i].r + self.disks[k].r + extra;
                depth = depth.max(1.0 - (ex * ex + ey * ey).sqrt() / contact);
            }
        }
        depth
    }

    /// How many pairs of placed figures overlap by more than `tolerance` (relative to the
    /// contact distance; the check's own sin/cos differ from the kernels' in the last bits), and
    /// the first `keep` of them. Only those are kept: a damaged file of n rows in one place has
    /// n^2 / 2 pairs (30,000 rows held 7 GB of them).
    pub fn overlapping_pairs(&self, tolerance: f64, keep: usize) -> (usize, Vec<(usize, usize)>) {
        // blocks of figures on all cores, each with its count and its first `keep` pairs; the
        // blocks' firsts in order hold the first `keep` of all
        const BLOCK: usize = 4096;
        let n = self.figure_count();
        let blocks: Vec<(usize, Vec<(usize, usize)>)> = (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|block| {
                let (mut count, mut first, mut near) = (0, Vec::new(), Vec::new());
                for i in block * BLOCK..((block + 1) * BLOCK).min(n) {
                    let [x, y] = self.centres[i];
                    self.near_sorted(x, y, &mut near);
                    for &j in &near {
                        if j > i
                            && self.overlap_depth(self.placed(i), self.centres[i], j, 0.0)
                                > tolerance
                        {
                            count += 1;
                            if first.len() < keep {
                                first.push((i, j));
                            }
                        }
                    }
                }
                (count, first)
            })
            .collect();
        let count = blocks.iter().map(|(count, _)| count).sum();
        let first = blocks
            .into_iter()
            .flat_map(|(_, first)| first)
            .take(keep)
            .collect();
        (count, first)
    }

    /// Would a figure at `trial` fit (overlap no placed figure, and with walls keep every disk
    /// inside the box)?
    pub fn fits(&self, trial: &Figure) -> bool {
        let disks = self.disk_centres(trial);
        if self.boundary == Boundary::Wall && self.wall_margin(&disks, self.clearance) < 0.0 {
            return false;
        }
        self.near(trial.x, trial.y)
            .all(|j| self.overlap_depth(&disks, [trial.x, trial.y], j, self.clearance) <= 0.0)
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct RunCheck {
    pub seed: Option<u64>,
    /// the run's index in results.json (a run with several packing files has a check for each)
    pub run: usize,
    /// the packing file checked ...
    pub file: String,
    /// ... one of several of its run (then named in the verdict line)
    pub one_of_several: bool,
    /// why the packing could not be checked at all (a missing or unreadable file)
    pub problem: Option<String>,
    pub figures: usize,
    pub overlapping_pairs: usize,
    pub first_overlaps: Vec<(usize, usize)>,
    pub count_matches: bool,
    pub density_matches: bool,
    pub area_matches: bool,
    pub claimed_saturated: bool,
    pub probe_trials: u64,
    pub probe_free: u64,
    /// the kernels' precision the run recorded ("f64" for files without one)
    pub precision: String,
    /// how far a probe trial had to clear every figure to count as free ([`probe_clearance`])
    pub probe_clearance: f64,
    /// the world's sides, x and y
    pub world: [f64; 2],
    /// data rows (numbered from 1) whose centre lies outside the world, the first few, and how
    /// many there are
    pub rows_outside: Vec<usize>,
    pub rows_outside_count: usize,
    /// the box's edges as the run recorded them
    pub boundary: String,
    /// with walls: data rows (from 1) of figures with a disk out of the box, the first few, and
    /// how many there are
    pub rows_past_wall: Vec<usize>,
    pub rows_past_wall_count: usize,
    /// data rows (from 1) whose time of placement cannot be: not finite, negative, or before the
    /// row above's (the rows are in placement order), the first few, and how many there are
    pub rows_bad_time: Vec<usize>,
    pub rows_bad_time_count: usize,
    /// the exact saturation test, when it ran
    pub exact: Option<ExactCheck>,
    /// whether the user asked for the exact test (`--exact`): then "undecided" fails the check
    pub exact_forced: bool,
}

/// Whether `polyrsa check` runs the exact saturation test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExactMode {
    /// for packings whose figures x disks^2 is at most [`EXACT_AUTO_WORK`]
    Auto,
    On,
    Off,
}

/// The largest packing the exact test runs on by default, as figures x disks per figure^2 (its
/// time grows about so: 1 to 2e-5 s per unit on the 2-core development machine, measured for
/// the dimers, config3 and fibrinogen), so that the default check takes a few seconds at most:
/// a dimer packing of 75,000 figures, a fibrinogen packing of 560.
pub const EXACT_AUTO_WORK: usize = 300_000;

/// What `polyrsa check` does for each packing.
#[derive(Clone, Debug)]
pub struct CheckOptions {
    pub probes: u64,
    pub seed: u64,
    pub exact: ExactMode,
    /// voxels the exact test may examine per packing before it answers "undecided"
    pub exact_voxels: u64,
}

impl CheckOptions {
    /// The probe only, as `bench` and the older callers used it.
    pub fn probe_only(probes: u64, seed: u64) -> CheckOptions {
        CheckOptions {
            probes,
            seed,
            exact: ExactMode::Off,
            exact_voxels: 0,
        }
    }
}

/// How many overlapping pairs `check` names (it counts them all).
const FIRST_OVERLAPS: usize = 5;

/// The relative overlap depth below which two figures count as touching, not overlapping: the
/// check's own sin and cos differ from the kernels' in the last bits (both precisions: an f32
/// run's shapes keep their overlap margin apart, far above this).
pub const OVERLAP_TOLERANCE: f64 = 1e-12;

/// The clearance the saturation probe asks of a trial for a run of `precision` with the given
/// overlap margin: none for f64; for f32 twice the margin (its shapes are wider by the margin,
/// and its rounding by less again), so a trial counted free is one the f32 kernels would
/// certainly have accepted.
pub fn probe_clearance(precision: &str, overlap_margin: Option<f64>) -> f64 {
    match precision {
        "f32" => 2.0 * overlap_margin.unwrap_or(0.0),
        _ => 0.0,
    }
}

/// The area of a union of disks by its own method, independent of the engine's (Green's
/// theorem, shape/area.rs): integrate over y the exact length of the union of the chords cut
/// by each horizontal line, with the midpoint rule on `lines` lines. Returns the estimate and
/// a bound on its error.
///
/// Error bound: the chord-length function L(y) is smooth except at disk tops and bottoms,
/// where it behaves like A sqrt(|y - y0|) with A = 2 sqrt(2 r), and at circle intersections,
/// where L' jumps. The midpoint rule errs by at most about A h^1.5 near each sqrt point (2n of
/// them) and by O(h^2) at kinks, so |error| <= 2 n A h^1.5 + O(n^2 h^2).
pub fn scanline_area(disks: &[Disk], lines: usize) -> (f64, f64) {
    let bottom = disks
        .iter()
        .map(|d| d.y - d.r)
        .fold(f64::INFINITY, f64::min);
    let top = disks
        .iter()
        .map(|d| d.y + d.r)
        .fold(f64::NEG_INFINITY, f64::max);
    let h = (top - bottom) / lines as f64;
    let mut intervals: Vec<(f64, f64)> = Vec::with_capacity(disks.len());
    let mut total = 0.0;
    for k in 0..lines {
        let y = bottom + (k as f64 + 0.5) * h;
        intervals.clear();
        for d in disks {
            let t = y - d.y;
            if t.abs() < d.r {
                let half = (d.r * d.r - t * t).sqrt();
                intervals.push((d.x - half, d.x + half));
            }
        }
        intervals.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut length = 0.0;
        let mut current: Option<(f64, f64)> = None;
        for &(a, b) in &intervals {
            current = match current {
                Some((s, e)) if a <= e => Some((s, e.max(b))),
                Some((s, e)) => {
                    length += e - s;
                    Some((a, b))
                }
                None => Some((a, b)),
            };
        }
        if let Some((s, e)) = current {
            length += e - s;
        }
        total += length;
    }
    let n = disks.len() as f64;
    let r_max = disks.iter().map(|d| d.r).fold(0.0, f64::max);
    let bound = 4.0 * (2.0 * r_max).sqrt() * n * h.powf(1.5) + 10.0 * n * n * h * h;
    (total * h, bound)
}

/// Trial insertions uniform over the world and the full circle of angles, on all cores (each
/// block of trials has its own stream, so the count does not depend on the thread count):
/// how many fit.
pub fn probe(verifier: &Verifier, world: [f64; 2], trials: u64, seed: u64) -> u64 {
    use rayon::prelude::*;
    const BLOCK: u64 = 4096;
    (0..trials.div_ceil(BLOCK))
        .into_par_iter()
        .map(|block| {
            let mut rng =
                rand::rngs::StdRng::seed_from_u64(seed ^ block.wrapping_mul(0x9e37_79b9_7f4a_7c15));
            let count = BLOCK.min(trials - block * BLOCK);
            (0..count)
                .filter(|_| {
                    verifier.fits(&Figure {
                        x: rng.random::<f64>() * world[0],
                        y: rng.random::<f64>() * world[1],
                        angle: rng.random::<f64>() * std::f64::consts::TAU,
                    })
                })
                .count() as u64
        })
        .sum()
}

impl RunCheck {
    fn unreadable(run: usize, seed: Option<u64>, path: &Path, problem: String) -> RunCheck {
        RunCheck {
            run,
            seed,
            one_of_several: false,
            file: path.display().to_string(),
            problem: Some(problem),
            figures: 0,
            overlapping_pairs: 0,
            first_overlaps: Vec::new(),
            count_matches: false,
            density_matches: false,
            area_matches: false,
            claimed_saturated: false,
            probe_trials: 0,
            probe_free: 0,
            precision: String::new(),
            probe_clearance: 0.0,
            world: [0.0; 2],
            rows_outside: Vec::new(),
            rows_outside_count: 0,
            boundary: String::new(),
            rows_past_wall: Vec::new(),
            rows_past_wall_count: 0,
            rows_bad_time: Vec::new(),
            rows_bad_time_count: 0,
            exact: None,
            exact_forced: false,
        }
    }

    /// What `polyrsa check` prints for this packing: its verdict line, then one line per
    /// overlapping pair it names (data rows numbered from 1; the header is row 0).
    pub fn report(&self) -> Vec<String> {
        let mut seed = self.seed.map_or(String::new(), |s| format!("seed {s}: "));
        if self.one_of_several && self.problem.is_none() {
            seed = format!("{seed}{}: ", self.file);
        }
        if let Some(problem) = &self.problem {
            return vec![format!(
                "{seed}{}: cannot be checked: {problem}: FAILED",
                self.file
            )];
        }
        let word = |good: bool, yes: &'static str, no: &'static str| if good { yes } else { no };
        let outside = match self.rows_outside_count {
            0 => String::new(),
            n => format!(", {n} row{} OUTSIDE the world", word(n == 1, "", "s")),
        };
        let past_wall = match self.rows_past_wall_count {
            0 => String::new(),
            n => format!(", {n} row{} PAST THE WALL", word(n == 1, "", "s")),
        };
        let bad_time = match self.rows_bad_time_count {
            0 => String::new(),
            n => format!(", {n} row{} with a BAD TIME", word(n == 1, "", "s")),
        };
        let exact = match &self.exact {
            None => String::new(),
            Some(e) => match &e.verdict {
                Verdict::Saturated => ", exact: saturated".to_string(),
                Verdict::Free { .. } => ", exact: NOT saturated".to_string(),
                Verdict::Undecided { .. } => ", exact: undecided".to_string(),
            },
        };
        let mut lines = vec![format!(
            "{seed}{} shapes, {} overlapping pair{}, counts {}, density {}, area {}{outside}\
             {past_wall}{bad_time}, probe {}/{} trials fit{exact}{}: {}",
            self.figures,
            self.overlapping_pairs,
            word(self.overlapping_pairs == 1, "", "s"),
            word(self.count_matches, "match", "DIFFER"),
            word(self.density_matches, "matches", "DIFFERS"),
            word(self.area_matches, "matches", "DIFFERS"),
            self.probe_free,
            self.probe_trials,
            word(self.claimed_saturated, " (claimed saturated)", ""),
            word(self.passed(), "ok", "FAILED")
        )];
        if let Some(e) = &self.exact {
            lines.push(format!(
                "  exact test: {} voxel{} tested, deepest split {}, {:.2} s, angles [0, {}) ({}), \
                 rounding tolerance {:.1e}{}",
                e.voxels_tested,
                word(e.voxels_tested == 1, "", "s"),
                e.deepest_split,
                e.seconds,
                short_number(e.angle_range),
                e.angle_range_reason,
                e.tolerance,
                match e.clearance > 0.0 {
                    true => format!(", clearance {:.3e}", e.clearance),
                    false => String::new(),
                }
            ));
            match &e.verdict {
                Verdict::Saturated => lines.push(
                    "  exact test: no voxel left: every position overlaps a placed figure \
                     (saturated, a proof)"
                        .to_string(),
                ),
                Verdict::Free { position } => lines.push(format!(
                    "  exact test: free position x={}, y={}, angle={}: a figure there overlaps \
                     none{}",
                    position[0],
                    position[1],
                    position[2],
                    match e.clearance > 0.0 {
                        true => " (clearing every figure by the clearance)",
                        false => "",
                    }
                )),
                Verdict::Undecided { reason } => lines.push(format!(
                    "  exact test: undecided: {reason}; saturation is not proven{}",
                    match self.exact_forced {
                        true => " (--exact asked for a proof)",
                        false => " (the probe's verdict stands; --exact makes this a failure)",
                    }
                )),
            }
        }
        for row in &self.rows_past_wall {
            lines.push(format!(
                "  a disk outside the walls of [0, {}] x [0, {}]: row {row} of {}",
                short_number(self.world[0]),
                short_number(self.world[1]),
                self.file
            ));
        }
        for row in &self.rows_bad_time {
            lines.push(format!(
                "  a time of placement that is not finite, negative or before the row above's: \
                 row {row} of {}",
                self.file
            ));
        }
        for row in &self.rows_outside {
            lines.push(format!(
                "  outside the world [0, {}) x [0, {}): row {row} of {}",
                short_number(self.world[0]),
                short_number(self.world[1]),
                self.file
            ));
        }
        if self.probe_clearance > 0.0 {
            lines.push(format!(
                "  {} run: overlaps checked in f64 (relative tolerance {OVERLAP_TOLERANCE:e}); \
                 a probe trial counted free only when it cleared every figure by {:.3e} (twice \
                 the run's overlap margin)",
                self.precision, self.probe_clearance
            ));
        }
        for (a, b) in &self.first_overlaps {
            lines.push(format!(
                "  overlapping: rows {} and {} of {}",
                a + 1,
                b + 1,
                self.file
            ));
        }
        lines
    }

    pub fn passed(&self) -> bool {
        let exact_agrees = match self.exact.as_ref().map(|e| &e.verdict) {
            None | Some(Verdict::Saturated) => true,
            Some(Verdict::Free { .. }) => !self.claimed_saturated,
            Some(Verdict::Undecided { .. }) => !(self.claimed_saturated && self.exact_forced),
        };
        self.problem.is_none()
            && self.overlapping_pairs == 0
            && self.rows_outside_count == 0
            && self.rows_past_wall_count == 0
            && self.rows_bad_time_count == 0
            && self.count_matches
            && self.density_matches
            && self.area_matches
            && (!self.claimed_saturated || self.probe_free == 0)
            && exact_agrees
    }
}

/// `polyrsa check DIR`: checks every packing, prints each one's report, and says whether all
/// passed.
pub fn command(args: &CheckArgs) -> Result<bool> {
    let exact = match (args.exact, args.no_exact) {
        (true, _) => ExactMode::On,
        (_, true) => ExactMode::Off,
        _ => ExactMode::Auto,
    };
    if args.exact_voxels == 0 {
        return Err(Error::Input(
            "--exact-voxels: must be at least 1".to_string(),
        ));
    }
    let options = CheckOptions {
        probes: args.probes,
        seed: args.seed,
        exact,
        exact_voxels: args.exact_voxels,
    };
    let checks = check_dir_with(&args.dir, &options)?;
    for c in &checks {
        for line in c.report() {
            crate::say!("{line}");
        }
    }
    crate::say!("{}", summary(&checks));
    Ok(checks.iter().all(RunCheck::passed))
}

/// The last line of `polyrsa check`: how many packings passed, and which failed (their seeds,
/// the first few), so that a series of 100 need not be read line by line.
pub fn summary(checks: &[RunCheck]) -> String {
    // a packing passes when each of its files does; it is named by its first file that failed
    let mut packings: Vec<(usize, Option<&RunCheck>)> = Vec::new();
    for c in checks {
        let failed = (!c.passed()).then_some(c);
        match packings.last_mut() {
            Some((run, first_failed)) if *run == c.run => {
                *first_failed = first_failed.or(failed);
            }
            _ => packings.push((c.run, failed)),
        }
    }
    let failed: Vec<&RunCheck> = packings.iter().filter_map(|(_, f)| *f).collect();
    let n = packings.len();
    let what = format!(
        "{n} packing{}{}",
        if n == 1 { "" } else { "s" },
        match checks.len() {
            files if files > n => format!(" ({files} files)"),
            _ => String::new(),
        }
    );
    if failed.is_empty() {
        return format!("{what} checked: all passed");
    }
    const NAMED: usize = 10;
    let names: Vec<String> = failed
        .iter()
        .take(NAMED)
        .map(|c| {
            c.seed
                .map_or_else(|| c.file.clone(), |s| format!("seed {s}"))
        })
        .collect();
    format!(
        "{what} checked: {} passed, {} FAILED ({}{})",
        n - failed.len(),
        failed.len(),
        names.join(", "),
        if failed.len() > NAMED { ", ..." } else { "" }
    )
}

/// The data rows (from 1) whose time of placement cannot be: not finite, negative, or before
/// the row above's (a packing file's rows are in placement order, so the times never fall).
fn bad_times(times: &[f64]) -> Vec<usize> {
    let mut latest = 0.0;
    let mut bad = Vec::new();
    for (row, &time) in times.iter().enumerate() {
        if time.is_finite() && time >= latest {
            latest = time;
        } else {
            bad.push(row + 1);
        }
    }
    bad
}

/// Checks every run of the results.json in `dir` against its packing file (the probe only).
pub fn check_dir(dir: &Path, probe_trials: u64, seed: u64) -> Result<Vec<RunCheck>> {
    check_dir_with(dir, &CheckOptions::probe_only(probe_trials, seed))
}

/// Checks every run of the results.json in `dir` against its packing file.
pub fn check_dir_with(dir: &Path, options: &CheckOptions) -> Result<Vec<RunCheck>> {
    let results_path = dir.join("results.json");
    let results = read_results(&results_path)?;
    if results.runs.is_empty() {
        return Err(Error::Input(format!(
            "{}: holds no runs",
            results_path.display()
        )));
    }
    let mut checks = Vec::new();
    for (index, run) in results.runs.iter().enumerate() {
        // every packing file of the run (a run may write several formats, and each may be
        // damaged on its own); the name of the default one when there is none
        let mut paths: Vec<PathBuf> = packing_files(dir, &results, index)
            .into_iter()
            .map(|(_, path)| path)
            .collect();
        if paths.is_empty() {
            paths.push(packing_path(dir, &results, index));
        }
        let c = &run.configuration;
        let what = format!("{}: run {index}", results_path.display());
        let RecordedGeometry {
            disks,
            world,
            boundary,
        } = recorded_geometry(run, &what)?;
        let one_of_several = paths.len() > 1;
        for path in paths {
            let precision = c.precision.clone().unwrap_or_else(|| "f64".to_string());
            if !["f64", "f32"].contains(&precision.as_str()) {
                // the probe's clearance and the overlap tolerance depend on it
                checks.push(RunCheck::unreadable(
                    index,
                    c.seed,
                    &path,
                    format!("{what}: precision {precision:?}: polyrsa's runs are f64 or f32"),
                ));
                continue;
            }
            let (figures, times) = match read_packing_rows(&path) {
                Ok(rows) => (rows.figures, rows.times),
                Err(e) => {
                    // every bad file of a series is reported, not only the first
                    checks.push(RunCheck::unreadable(index, c.seed, &path, e.to_string()));
                    continue;
                }
            };
            // a centre outside the world is a fault of the packing, like an overlap (exit 1, the
            // row named), not of its description: the file reads, and the row can be pointed at.
            // The world's far edge is the same place as 0, so it is accepted.
            let outside: Vec<usize> = figures
                .iter()
                .enumerate()
                .filter(|(_, f)| {
                    !(0.0..=world[0]).contains(&f.x) || !(0.0..=world[1]).contains(&f.y)
                })
                .map(|(row, _)| row + 1)
                .collect();
            let bad_time = bad_times(times.as_deref().unwrap_or(&[]));
            let clearance = probe_clearance(&precision, c.overlap_margin);
            let verifier = Verifier::new(&disks, world, &figures)
                .with_clearance(clearance)
                .with_boundary(boundary);
            let (overlapping_pairs, first_overlaps) =
                verifier.overlapping_pairs(OVERLAP_TOLERANCE, FIRST_OVERLAPS);
            let past_wall: Vec<usize> = verifier
                .figures_past_wall(OVERLAP_TOLERANCE)
                .into_iter()
                .map(|index| index + 1)
                .collect();
            // the area by check's own method; the density from the recorded area, so that it checks
            // the count and the world against the recorded density
            let (area, area_bound) = scanline_area(&disks, 200_000);
            let density = figures.len() as f64 * c.fig_area / (world[0] * world[1]);
            // the full circle, whatever symmetry the run assumed: a wrong symmetry order must not
            // hide free orientations
            let free = probe(
                &verifier,
                world,
                options.probes,
                options.seed.wrapping_add(index as u64),
            );
            let run_exact = match options.exact {
                ExactMode::On => true,
                ExactMode::Off => false,
                ExactMode::Auto => {
                    figures.len().saturating_mul(disks.len() * disks.len()) <= EXACT_AUTO_WORK
                }
            };
            let exact = run_exact.then(|| {
                exact::exact_saturation(&exact::ExactInput {
                    disks: &disks,
                    world,
                    figures: &figures,
                    recorded_angle_range: c.angle_range,
                    boundary,
                    clearance,
                    budget: options.exact_voxels,
                })
            });
            checks.push(RunCheck {
                seed: c.seed,
                one_of_several,
                file: path.display().to_string(),
                problem: None,
                figures: figures.len(),
                overlapping_pairs,
                first_overlaps,
                count_matches: run.summary.fig_num == figures.len() as u64,
                density_matches: (run.summary.density - density).abs()
                    <= 1e-9 * density.max(1e-300),
                area_matches: (c.fig_area - area).abs() <= area_bound,
                claimed_saturated: run.summary.saturated.unwrap_or(false),
                probe_trials: options.probes,
                probe_free: free,
                precision,
                probe_clearance: clearance,
                world,
                rows_outside_count: outside.len(),
                rows_outside: outside.into_iter().take(5).collect(),
                boundary: boundary.name().to_string(),
                rows_past_wall_count: past_wall.len(),
                rows_past_wall: past_wall.into_iter().take(5).collect(),
                rows_bad_time_count: bad_time.len(),
                rows_bad_time: bad_time.into_iter().take(5).collect(),
                exact,
                exact_forced: options.exact == ExactMode::On,
                run: index,
            });
        }
    }
    Ok(checks)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pair scan on all cores (blocks of figures, their bucket grid flat) finds what every
    /// pair, one after another, finds: the count, and the first pairs in (i, j) order, across
    /// blocks too.
    #[test]
    fn overlapping_pairs_are_those_of_every_pair_in_order() {
        let disks = [
            Disk {
                x: -0.25,
                y: 0.0,
                r: 0.25,
            },
            Disk {
                x: 0.25,
                y: 0.0,
                r: 0.25,
            },
        ];
        let world = [60.0, 50.0];
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        // sparse enough that most do not overlap, dense enough that a few hundred pairs do
        let figures: Vec<Figure> = (0..6000)
            .map(|_| Figure {
                x: rng.random::<f64>() * world[0],
                y: rng.random::<f64>() * world[1],
                angle: rng.random::<f64>() * std::f64::consts::TAU,
            })
            .collect();
        let verifier = Verifier::new(&disks, world, &figures);
        let mut every = Vec::new();
        for i in 0..figures.len() {
            for j in i + 1..figures.len() {
                if verifier.overlap_depth(verifier.placed(i), verifier.centres[i], j, 0.0) > 1e-9 {
                    every.push((i, j));
                }
            }
        }
        assert!(every.len() > 100, "{} pairs", every.len());
        assert!(
            every.iter().any(|&(i, _)| i >= 4096),
            "pairs in the second block"
        );
        for keep in [0, 3, every.len() + 5] {
            let (count, first) = verifier.overlapping_pairs(1e-9, keep);
            assert_eq!(count, every.len());
            assert_eq!(first, every[..keep.min(every.len())], "keep {keep}");
        }
    }
}
