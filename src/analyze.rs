//! `polyrsa analyze`: the numbers an RSA paper reports, from run folders already written. The
//! packings of every folder are pooled (one configuration, no seed twice) and give:
//! - theta_sat over the saturated packings (the same [`Statistics`] as `run` and `compare`);
//! - the mean kinetics theta(t) on a log grid of dimensionless time, with its standard error;
//! - Feder's law theta_inf - theta(t) ~ A t^(-1/d): d from the slope of the adsorption rate on
//!   log-log axes (which does not need theta_inf), then theta_inf from theta against t^(-1/d),
//!   both with jackknife errors over the packings;
//! - the pair correlation g(r) of the centres, and for shapes with an orientation the
//!   orientational correlation of pairs and a uniformity check of the angles.

use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::backend::Figure;
use crate::check::OVERLAP_TOLERANCE;
use crate::config::Boundary;
use crate::error::{Error, Result};
use crate::pictures::Format;
use crate::results::{self, Configuration, RecordedGeometry, Statistics};
use crate::shape::{Disk, Shape};

/// One saturated packing of the pool.
pub struct Sample {
    pub seed: u64,
    pub folder: usize,
    pub figures: Vec<Figure>,
    /// dimensionless times of placement, non-decreasing
    pub times: Vec<f64>,
    pub density: f64,
}

/// The packings of one configuration, from one or more folders, sorted by seed so that the
/// result does not depend on how the seeds were split between folders.
pub struct Pool {
    pub folders: Vec<PathBuf>,
    pub configuration: Configuration,
    pub world: [f64; 2],
    /// what lies beyond the box's edges (every folder's the same)
    pub boundary: Boundary,
    /// packings found, saturated or not
    pub packings: u64,
    pub samples: Vec<Sample>,
}

/// What makes two runs the same physical system: the shape, the world and the orientations.
/// K, T, the voxel cap, the backend and the pipeline change how a packing is found, not its
/// statistics, so folders that differ only in those pool.
fn same_system(a: &Configuration, b: &Configuration) -> Option<&'static str> {
    if a.fig_radiuses != b.fig_radiuses || a.fig_positions != b.fig_positions {
        Some("shape")
    } else if a.cell_num_world_size != b.cell_num_world_size || a.cell_size != b.cell_size {
        Some("world")
    } else if a.angle_range != b.angle_range {
        Some("angle range")
    } else if a.boundary != b.boundary {
        Some("boundary")
    } else {
        None
    }
}

/// Reads the folders into one pool; refuses two configurations or a seed met twice, naming
/// both folders.
pub fn load(dirs: &[PathBuf]) -> Result<Pool> {
    struct Found {
        seed: u64,
        folder: usize,
        density: f64,
        path: PathBuf,
        /// the figures results.json says the file holds
        fig_num: u64,
    }
    let mut configuration: Option<(usize, Configuration)> = None;
    let mut geometry: Option<RecordedGeometry> = None;
    let mut found: Vec<Found> = Vec::new();
    let mut packings = 0;
    for (folder, dir) in dirs.iter().enumerate() {
        let file = dir.join("results.json");
        let results = results::read_results(&file)?;
        if results.runs.is_empty() {
            return Err(Error::Input(format!("{}: holds no runs", file.display())));
        }
        for (index, run) in results.runs.iter().enumerate() {
            let c = &run.configuration;
            // a damaged geometry is refused naming its field, before it can size anything
            let recorded =
                results::recorded_geometry(run, &format!("{}: run {index}", file.display()))?;
            geometry.get_or_insert(recorded);
            match &configuration {
                None => configuration = Some((folder, c.clone())),
                Some((first, known)) => {
                    if let Some(what) = same_system(known, c) {
                        return Err(Error::Input(format!(
                            "{} and {} hold runs of different configurations (the {what} differs): \
                             analyze pools packings of one configuration only",
                            dirs[*first].display(),
                            dir.display()
                        )));
                    }
                }
            }
            let seed = c.seed.unwrap_or(index as u64);
            if let Some(other) = found.iter().find(|f| f.seed == seed) {
                return Err(Error::Input(format!(
                    "seed {seed} is in both {} and {}: a packing counted twice would bias every \
                     statistic",
                    dirs[other.folder].display(),
                    dir.display()
                )));
            }
            packings += 1;
            if run.summary.saturated == Some(true) {
                found.push(Found {
                    seed,
                    folder,
                    density: run.summary.density,
                    path: results::packing_path(dir, &results, index),
                    fig_num: run.summary.fig_num,
                });
            }
        }
    }
    let (_, configuration) = configuration.expect("at least one run was read");
    let RecordedGeometry {
        disks,
        world,
        boundary,
    } = geometry.expect("at least one run was read");
    if found.is_empty() {
        return Err(Error::Input(format!(
            "none of the {packings} packing(s) in {} is saturated: nothing to analyse (finish them \
             with `polyrsa run --resume`)",
            dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
        )));
    }
    found.sort_by_key(|f| f.seed);
    let samples = found
        .into_par_iter()
        .map(|f| {
            let rows = results::read_packing_rows(&f.path)?;
            let mut times = rows.times.ok_or_else(|| {
                Error::Input(format!(
                    "{}: no times of placement (no time column): the kinetics need the times that \
                     `polyrsa run` writes",
                    f.path.display()
                ))
            })?;
            trusted_rows(&f.path, &rows.figures, f.fig_num, &disks, world, boundary)?;
            times.sort_by(f64::total_cmp);
            Ok(Sample {
                seed: f.seed,
                folder: f.folder,
                figures: rows.figures,
                times,
                density: f.density,
            })
        })
        .collect::<Result<Vec<Sample>>>()?;
    Ok(Pool {
        folders: dirs.to_vec(),
        configuration,
        world,
        boundary,
        packings,
        samples,
    })
}

/// Refuses (exit 2, naming the file and the rows) a packing file whose rows cannot be the
/// packing results.json describes: another number of rows than its `fig_num` (a truncated file,
/// or rows added), or two figures that overlap. Every statistic would be silently wrong with
/// them: 49 duplicated rows made g(0.01) 74.7. The overlap test ([`overlapping_rows`]) has
/// check's tolerance for the last bits of sin and cos; an f32 run's shapes keep their overlap margin apart, far above it, so no overlap of a
/// packing polyrsa wrote is left to explain.
fn trusted_rows(
    path: &Path,
    figures: &[Figure],
    fig_num: u64,
    disks: &[Disk],
    world: [f64; 2],
    boundary: Boundary,
) -> Result<()> {
    if figures.len() as u64 != fig_num {
        return Err(Error::Input(format!(
            "{}: {} rows, but results.json records fig_num {fig_num} for this packing: the file \
             was cut or added to (polyrsa check says more)",
            path.display(),
            figures.len()
        )));
    }
    let pairs = overlapping_rows(figures, disks, world, boundary);
    if let Some(&(a, b)) = pairs.first() {
        return Err(Error::Input(format!(
            "{}: rows {} and {} overlap{}: no packing polyrsa writes has overlapping figures \
             (duplicated or edited rows?); `polyrsa check` lists them",
            path.display(),
            a + 1,
            b + 1,
            match pairs.len() {
                1 => String::new(),
                n => format!(" ({n} overlapping pairs in all)"),
            }
        )));
    }
    Ok(())
}

/// The pairs of figures (indices, first < second, in index order) that overlap by more than
/// check's [`OVERLAP_TOLERANCE`]: a bucket grid of the centres, buckets at least the contact
/// distance of the enclosing circles wide, keeps only the pairs closer than that, and those get
/// the exact disk-pair test (minimum images in a periodic box only). (check's [`crate::check::Verifier`]
/// answers the same but allocates per query: 0.4 s per 100,000 figures, against a few
/// hundredths here, and analyze reads many packings.)
fn overlapping_rows(
    figures: &[Figure],
    disks: &[Disk],
    world: [f64; 2],
    boundary: Boundary,
) -> Vec<(usize, usize)> {
    let radius = disks
        .iter()
        .map(|d| d.x.hypot(d.y) + d.r)
        .fold(0.0, f64::max);
    let contact = 2.0 * radius;
    // each figure's disk centres relative to its own centre, rotated
    let offsets: Vec<[f64; 2]> = figures
        .iter()
        .flat_map(|f| {
            let (sin, cos) = f.angle.sin_cos();
            disks
                .iter()
                .map(move |d| [d.x * cos - d.y * sin, d.x * sin + d.y * cos])
        })
        .collect();
    let k = disks.len();
    // (a free or walled box has no images: a figure in a bucket across the edge is far)
    let minimum_image = |d: f64, w: f64| match boundary.is_periodic() {
        true => d - w * (d / w).round(),
        false => d,
    };
    let overlap = |i: usize, j: usize| {
        let dx = minimum_image(figures[j].x - figures[i].x, world[0]);
        let dy = minimum_image(figures[j].y - figures[i].y, world[1]);
        if dx * dx + dy * dy >= contact * contact {
            return false;
        }
        (0..k).any(|a| {
            (0..k).any(|b| {
                let (p, q) = (offsets[i * k + a], offsets[j * k + b]);
                let (ex, ey) = (dx + q[0] - p[0], dy + q[1] - p[1]);
                1.0 - (ex * ex + ey * ey).sqrt() / (disks[a].r + disks[b].r) > OVERLAP_TOLERANCE
            })
        })
    };
    // buckets at least `contact` wide, at least 3 a side (else one bucket holds everything and
    // every pair is tried), and no more than about four per figure
    let most = (4 * figures.len()).max(16) as f64;
    let fit = world.map(|w| (w / contact).floor().clamp(1.0, most));
    let shrink = ((fit[0] * fit[1]) / most).sqrt().max(1.0);
    let side = match fit.map(|n| (n / shrink).floor() as usize) {
        [x, y] if x >= 3 && y >= 3 => [x, y],
        _ => [1, 1],
    };
    let bucket_of = |f: &Figure| {
        let b = |v: f64, w: f64, n: usize| ((v.rem_euclid(w) / w * n as f64) as usize).min(n - 1);
        [b(f.x, world[0], side[0]), b(f.y, world[1], side[1])]
    };
    let mut start = vec![0usize; side[0] * side[1] + 1];
    for f in figures {
        let [bx, by] = bucket_of(f);
        start[by * side[0] + bx + 1] += 1;
    }
    for b in 1..start.len() {
        start[b] += start[b - 1];
    }
    let mut next = start.clone();
    let mut sorted = vec![0usize; figures.len()];
    for (i, f) in figures.iter().enumerate() {
        let [bx, by] = bucket_of(f);
        sorted[next[by * side[0] + bx]] = i;
        next[by * side[0] + bx] += 1;
    }
    let neighbours: &[(usize, usize)] = if side == [1, 1] {
        &[(0, 0)]
    } else {
        // the bucket itself and 4 of its 8 neighbours: each unordered pair of buckets once
        &[(0, 0), (1, 0), (side[0] - 1, 1), (0, 1), (1, 1)]
    };
    let mut pairs: Vec<(usize, usize)> = (0..side[0] * side[1])
        .into_par_iter()
        .flat_map_iter(|home| {
            let (hx, hy) = (home % side[0], home / side[0]);
            let mine = &sorted[start[home]..start[home + 1]];
            let mut found = Vec::new();
            for &(dx, dy) in neighbours {
                let other = (hy + dy) % side[1] * side[0] + (hx + dx) % side[0];
                let theirs = &sorted[start[other]..start[other + 1]];
                for (n, &i) in mine.iter().enumerate() {
                    let partners = if other == home {
                        &theirs[n + 1..]
                    } else {
                        theirs
                    };
                    for &j in partners {
                        if overlap(i, j) {
                            found.push((i.min(j), i.max(j)));
                        }
                    }
                }
            }
            found
        })
        .collect();
    pairs.sort_unstable();
    pairs
}

/// theta(t) at one time of the grid, over the saturated packings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    pub t: f64,
    pub theta: Statistics,
}

/// Figures placed by each grid time, per packing: `counts[p][k]`.
fn counts_on(samples: &[Sample], grid: &[f64]) -> Vec<Vec<u64>> {
    samples
        .par_iter()
        .map(|s| {
            grid.iter()
                .map(|&t| s.times.partition_point(|&x| x <= t) as u64)
                .collect()
        })
        .collect()
}

/// A log grid from the decade of the first placement to the last time of any packing.
fn time_grid(samples: &[Sample], points_per_decade: u32) -> Vec<f64> {
    let first = samples
        .iter()
        .filter_map(|s| s.times.iter().copied().find(|&t| t > 0.0))
        .fold(f64::INFINITY, f64::min);
    let last = samples
        .iter()
        .filter_map(|s| s.times.last().copied())
        .fold(0.0, f64::max);
    if !first.is_finite() || last <= first {
        return Vec::new();
    }
    let start = first.log10().floor();
    let step = 1.0 / points_per_decade as f64;
    let points = ((last.log10() - start) / step).ceil() as usize + 1;
    (0..points)
        .map(|k| 10f64.powf(start + k as f64 * step).min(last))
        .collect()
}

/// Feder's law fitted to the pooled kinetics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KineticsFit {
    /// exponent of theta_inf - theta(t) ~ A t^(-1/d): the number of degrees of freedom
    pub d: f64,
    pub d_se: Option<f64>,
    pub theta_inf: f64,
    pub theta_inf_se: Option<f64>,
    pub amplitude: f64,
    /// the fitted times [t0, t1]
    pub window: [f64; 2],
    /// rate bins in the window (each with at least MIN_EVENTS placements, pooled)
    pub bins: usize,
    /// groups of packings of the jackknife behind the errors
    pub jackknife_groups: usize,
    /// how the window was chosen
    pub window_rule: String,
    /// why the fit may not be the asymptotic law
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caveat: Option<String>,
}

/// The asymptotic regime starts when the mean packing lacks this fraction of its final count
/// or less. Earlier, the local exponent of disks still drifts: 2.03 over t in [1, 10], 2.13 in
/// [10, 100], in polyrsa's packings and in a brute-force RSA without voxels alike
/// (results/analyze/README.md); theta_sat - theta = 0.5% is reached near t = 10^4.
const WINDOW_START_GAP: f64 = 0.005;
/// ...or, when that leaves less before the window's end, this many decades before the end.
const WINDOW_DECADES: f64 = 1.0;
/// ...and ends when a mean packing has fewer figures than this still to come: then the few
/// targets left in a finite world die out faster than the infinite-world law.
const WINDOW_END_REMAINING: f64 = 20.0;
/// A rate bin holds at least this many placements over all packings (Poisson error <= 20%).
const MIN_EVENTS: u64 = 25;
/// The fit needs this many rate bins spread over at least this many decades.
const MIN_BINS: usize = 4;
const MIN_DECADES: f64 = 0.5;
/// Delete-one jackknife up to this many packings (the error of a mean then equals its standard
/// error exactly); beyond, groups of packings.
const MAX_JACKKNIFE_GROUPS: usize = 1000;

/// Weighted least squares y = a + b x; None when the points cannot fix a line.
fn weighted_line(points: &[(f64, f64, f64)]) -> Option<(f64, f64)> {
    let w: f64 = points.iter().map(|p| p.2).sum();
    let mx = points.iter().map(|p| p.2 * p.0).sum::<f64>() / w;
    let my = points.iter().map(|p| p.2 * p.1).sum::<f64>() / w;
    let sxx: f64 = points.iter().map(|p| p.2 * (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| p.2 * (p.0 - mx) * (p.1 - my)).sum();
    (w > 0.0 && sxx > 0.0).then(|| (my - sxy / sxx * mx, sxy / sxx))
}

/// One fit of (d, theta_inf, A) to the packings `use_packing` selects, on fixed rate bins
/// (pairs of grid indices) and fixed window grid points.
fn fit_once(
    counts: &[Vec<u64>],
    use_packing: &dyn Fn(usize) -> bool,
    grid: &[f64],
    bins: &[(usize, usize)],
    window: (usize, usize),
    per_figure: f64,
) -> Option<(f64, f64, f64)> {
    let chosen: Vec<&Vec<u64>> = counts
        .iter()
        .enumerate()
        .filter(|(p, _)| use_packing(*p))
        .map(|(_, c)| c)
        .collect();
    let n = chosen.len() as f64;
    if chosen.is_empty() {
        return None;
    }
    // mean placements per packing in each bin, and the variance of that mean
    let rates: Vec<(f64, f64, f64, f64)> = bins
        .iter()
        .map(|&(a, b)| {
            let d: Vec<f64> = chosen.iter().map(|c| (c[b] - c[a]) as f64).collect();
            let mean = d.iter().sum::<f64>() / n;
            let var = if chosen.len() > 1 {
                d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n
            } else {
                mean // Poisson, for a single packing
            };
            (grid[a], grid[b], mean, var)
        })
        .collect();
    if rates.iter().any(|r| r.2 <= 0.0) {
        return None;
    }
    // the rate falls as t^-s, s = 1 + 1/d; each bin's mean rate is the law's value at a point
    // t* inside the bin that depends on s: start at the geometric middle, refine twice
    let mut s: f64 = 1.5;
    for _ in 0..3 {
        let points: Vec<(f64, f64, f64)> = rates
            .iter()
            .map(|&(a, b, mean, var)| {
                let rate = mean / (b - a);
                let law_mean = if (s - 1.0).abs() < 1e-9 {
                    (b / a).ln() / (b - a)
                } else {
                    (a.powf(1.0 - s) - b.powf(1.0 - s)) / ((s - 1.0) * (b - a))
                };
                let t_star = law_mean.powf(-1.0 / s);
                (t_star.ln(), rate.ln(), mean * mean / var.max(1e-300))
            })
            .collect();
        let (_, slope) = weighted_line(&points)?;
        s = -slope;
        if !(s > 1.0 && s.is_finite()) {
            return None;
        }
    }
    let d = 1.0 / (s - 1.0);
    // theta against x = t^(-1/d): a line whose intercept is theta_inf and slope -A
    let points: Vec<(f64, f64, f64)> = (window.0..=window.1)
        .map(|k| {
            let theta: Vec<f64> = chosen.iter().map(|c| c[k] as f64 * per_figure).collect();
            let st = Statistics::of(&theta).expect("packings chosen");
            let se = st.se.unwrap_or(0.0);
            let weight = if se > 0.0 { 1.0 / (se * se) } else { 1.0 };
            (grid[k].powf(-1.0 / d), st.mean, weight)
        })
        .collect();
    let (theta_inf, slope) = weighted_line(&points)?;
    Some((d, theta_inf, -slope))
}

/// Fits Feder's law, or says why the data cannot support a fit.
pub fn fit_kinetics(
    counts: &[Vec<u64>],
    finals: &[u64],
    grid: &[f64],
    per_figure: f64,
) -> std::result::Result<KineticsFit, String> {
    let packings = counts.len();
    if packings < 2 {
        return Err(format!(
            "{packings} saturated packing(s): the fit needs at least 2 (and its errors many more)"
        ));
    }
    let mean_at = |k: usize| counts.iter().map(|c| c[k] as f64).sum::<f64>() / packings as f64;
    let final_mean = finals.iter().sum::<u64>() as f64 / packings as f64;
    let end = (0..grid.len())
        .rev()
        .find(|&k| final_mean - mean_at(k) >= WINDOW_END_REMAINING);
    // the start: where the mean packing lacks WINDOW_START_GAP of its figures, or, in a world
    // too small for that to leave WINDOW_DECADES before the end, that many decades before it
    let start = end.and_then(|end| {
        let gap =
            (0..grid.len()).find(|&k| final_mean - mean_at(k) <= WINDOW_START_GAP * final_mean)?;
        let decades_before = grid.partition_point(|&t| t < grid[end] / 10f64.powf(WINDOW_DECADES));
        Some((gap.min(decades_before), gap))
    });
    let (Some((start, asymptotic_start)), Some(end)) = (start, end) else {
        return Err(format!(
            "no late-time window: the mean packing never has {WINDOW_END_REMAINING} figures \
             still to come after the first placements (a larger world gives one)"
        ));
    };
    let decades = if end > start {
        (grid[end] / grid[start]).log10()
    } else {
        0.0
    };
    // rate bins: consecutive grid intervals merged until each holds MIN_EVENTS placements
    let mut bins = Vec::new();
    let mut a = start;
    for b in start + 1..=end {
        let events: u64 = counts.iter().map(|c| c[b] - c[a]).sum();
        if events >= MIN_EVENTS {
            bins.push((a, b));
            a = b;
        }
    }
    if bins.len() < MIN_BINS || decades < MIN_DECADES {
        return Err(format!(
            "the late-time window [{:.3e}, {:.3e}] spans {decades:.2} decades and {} rate bins of \
             at least {MIN_EVENTS} placements; the fit needs {MIN_DECADES} decades and {MIN_BINS} \
             bins: more packings or a larger world",
            grid[start],
            grid[end],
            bins.len()
        ));
    }
    let window = (start, end);
    let Some((d, theta_inf, amplitude)) =
        fit_once(counts, &|_| true, grid, &bins, window, per_figure)
    else {
        return Err(
            "the adsorption rate does not fall in the late-time window: no power law to fit".into(),
        );
    };
    // jackknife over groups of packings: the points of theta(t) are correlated in time (the
    // same packings make every point), which a least-squares error would ignore
    let groups = packings.min(MAX_JACKKNIFE_GROUPS);
    let estimates: Vec<(f64, f64)> = (0..groups)
        .into_par_iter()
        .filter_map(|g| {
            fit_once(
                counts,
                &|p| p % groups != g,
                grid,
                &bins,
                window,
                per_figure,
            )
            .map(|(d, theta_inf, _)| (d, theta_inf))
        })
        .collect();
    let jackknife = |values: Vec<f64>| -> Option<f64> {
        if values.len() != groups || groups < 2 {
            return None;
        }
        let g = groups as f64;
        let mean = values.iter().sum::<f64>() / g;
        Some(((g - 1.0) / g * values.iter().map(|v| (v - mean).powi(2)).sum::<f64>()).sqrt())
    };
    let caveat = (start < asymptotic_start).then(|| {
        format!(
            "the window starts at t = {:.3e}, before the asymptotic regime (the mean packing lacks \
             {:.2}% of its figures there, more than {}%): d may be biased; a larger world moves \
             the window later",
            grid[start],
            100.0 * (final_mean - mean_at(start)) / final_mean,
            WINDOW_START_GAP * 100.0
        )
    });
    Ok(KineticsFit {
        caveat,
        d,
        d_se: jackknife(estimates.iter().map(|e| e.0).collect()),
        theta_inf,
        theta_inf_se: jackknife(estimates.iter().map(|e| e.1).collect()),
        amplitude,
        window: [grid[start], grid[end]],
        bins: bins.len(),
        jackknife_groups: groups,
        window_rule: format!(
            "from the mean packing lacking {}% of its figures (or {WINDOW_DECADES} decade(s) before \
             the end, if earlier) to its having {WINDOW_END_REMAINING} still to come; rate bins of at \
             least {MIN_EVENTS} placements",
            WINDOW_START_GAP * 100.0
        ),
    })
}

/// The pair correlation of the centres, and for shapes with an orientation <cos(n dphi)> of the
/// pairs at each distance (n: the shape's symmetry order).
#[derive(Clone, Debug)]
pub struct PairCorrelation {
    pub bin_width: f64,
    pub g: Vec<f64>,
    pub orientation: Option<Vec<f64>>,
}

impl PairCorrelation {
    pub fn r(&self, bin: usize) -> f64 {
        (bin as f64 + 0.5) * self.bin_width
    }
}

/// Counts of ordered pairs per distance bin of one packing, with the sum of cos(n dphi). In a
/// periodic box every figure is a pair's first member, distances are minimum images; in a free
/// or walled one (`inner`: Some(margin)) there are no images, and the first member is a figure
/// whose centre lies at least `margin` from every edge, so that its whole window of distances
/// lies inside the box (minus sampling: no edge correction is needed).
fn pair_histogram(
    figures: &[Figure],
    world: [f64; 2],
    r_max: f64,
    bins: usize,
    order: u32,
    inner: Option<f64>,
) -> (Vec<u64>, Vec<f64>) {
    // how many of a pair's two orders are counted: both in a periodic box, else one for each
    // member whose window lies inside
    let first = |a: &[f64; 3]| match inner {
        None => 1,
        Some(margin) => u64::from(inside_by(a[0], a[1], world, margin)),
    };
    // buckets at least r_max wide, so that a bucket and its 8 neighbours hold every partner;
    // with fewer than 3 per side a neighbour would be met twice, so one bucket holds everything
    // and no more than about four per figure: a huge world with few figures (a results.json
    // whose cell_size and density were both changed) must not allocate billions of buckets
    let most = (4 * figures.len()).max(16) as f64;
    let fit = world.map(|w| (w / r_max).floor().clamp(1.0, most));
    let shrink = ((fit[0] * fit[1]) / most).sqrt().max(1.0);
    let per_side = match fit.map(|n| (n / shrink).floor() as usize) {
        [x, y] if x >= 3 && y >= 3 => [x, y],
        // (a narrow world: one bucket in all, every pair by its minimum image)
        _ => [1, 1],
    };
    let bucket_of = |f: &Figure| {
        let b = |v: f64, w: f64, n: usize| ((v.rem_euclid(w) / w * n as f64) as usize).min(n - 1);
        b(f.y, world[1], per_side[1]) * per_side[0] + b(f.x, world[0], per_side[0])
    };
    // the figures in bucket order (a counting sort): bucket b holds sorted[start[b]..start[b+1]],
    // as (x, y, angle) with x, y inside the world
    let mut start = vec![0usize; per_side[0] * per_side[1] + 1];
    for f in figures {
        start[bucket_of(f) + 1] += 1;
    }
    for b in 1..start.len() {
        start[b] += start[b - 1];
    }
    let mut next = start.clone();
    let mut sorted = vec![[0.0; 3]; figures.len()];
    for f in figures {
        let b = bucket_of(f);
        sorted[next[b]] = [f.x.rem_euclid(world[0]), f.y.rem_euclid(world[1]), f.angle];
        next[b] += 1;
    }
    // each unordered pair once: a bucket with itself and with 4 of its 8 neighbours; a
    // neighbour across the world's edge is shifted by the world's side (the minimum image, as
    // buckets are at least r_max wide and r_max is at most half the world)
    let offsets: &[(isize, isize)] = if per_side == [1, 1] {
        &[(0, 0)]
    } else {
        &[(0, 0), (1, 0), (-1, 1), (0, 1), (1, 1)]
    };
    let (r2_max, scale) = (r_max * r_max, bins as f64 / r_max);
    let n = order as f64;
    let empty = || (vec![0u64; bins], vec![0f64; bins]);
    let (count, cos) = (0..per_side[0] * per_side[1])
        .into_par_iter()
        .fold(empty, |(mut count, mut cos), home| {
            let (hx, hy) = ((home % per_side[0]) as isize, (home / per_side[0]) as isize);
            let mine = &sorted[start[home]..start[home + 1]];
            for &(dx, dy) in offsets {
                let wrap = |h: isize, d: isize, side: usize, length: f64| {
                    let k = h + d;
                    let side = side as isize;
                    if side == 1 {
                        (0, 0.0)
                    } else if k < 0 {
                        ((k + side) as usize, -length)
                    } else if k >= side {
                        ((k - side) as usize, length)
                    } else {
                        (k as usize, 0.0)
                    }
                };
                let (bx, shift_x) = wrap(hx, dx, per_side[0], world[0]);
                let (by, shift_y) = wrap(hy, dy, per_side[1], world[1]);
                if inner.is_some() && (shift_x != 0.0 || shift_y != 0.0) {
                    // no images beyond a free or walled box's edges
                    continue;
                }
                let other = by * per_side[0] + bx;
                let theirs = &sorted[start[other]..start[other + 1]];
                let same = other == home;
                for (i, a) in mine.iter().enumerate() {
                    let partners = if same { &theirs[i + 1..] } else { theirs };
                    for b in partners {
                        let (mut ddx, mut ddy) = (b[0] + shift_x - a[0], b[1] + shift_y - a[1]);
                        if same && per_side == [1, 1] && inner.is_none() {
                            // one bucket: the minimum image directly
                            ddx -= world[0] * (ddx / world[0]).round();
                            ddy -= world[1] * (ddy / world[1]).round();
                        }
                        let r2 = ddx * ddx + ddy * ddy;
                        let weight = first(a) + first(b);
                        if r2 < r2_max && weight > 0 {
                            let bin = ((r2.sqrt() * scale) as usize).min(bins - 1);
                            count[bin] += weight;
                            if order > 0 {
                                cos[bin] += weight as f64 * (n * (b[2] - a[2])).cos();
                            }
                        }
                    }
                }
            }
            (count, cos)
        })
        .reduce(empty, |(mut c, mut s), (c2, s2)| {
            c.iter_mut().zip(c2).for_each(|(a, b)| *a += b);
            s.iter_mut().zip(s2).for_each(|(a, b)| *a += b);
            (c, s)
        });
    (count, cos)
}

/// Is the point (x, y) at least `margin` from every edge of the box?
fn inside_by(x: f64, y: f64, world: [f64; 2], margin: f64) -> bool {
    x >= margin && x <= world[0] - margin && y >= margin && y <= world[1] - margin
}

/// g(r) pooled over the packings: the pairs counted in each annulus over the pairs an ideal gas
/// of the same number density would put there, so g -> 1 at large r. A free or walled box has
/// no images, and its density near the edges is not the bulk's: there the first member of a
/// pair is a figure at least r_max from every edge (its window lies inside the box, so nothing
/// is missing from it and no edge correction is needed; [`pair_histogram`]), and the ideal gas
/// has the density of those figures' region, N_inner / ((W - 2 r_max)(H - 2 r_max)). (Its
/// windows still reach the edge layer at the largest r, whose density differs: g there carries
/// a trace of it.)
pub fn pair_correlation(
    samples: &[Sample],
    world: [f64; 2],
    boundary: Boundary,
    r_max: f64,
    bins: usize,
    order: u32,
) -> PairCorrelation {
    let inner = (!boundary.is_periodic()).then_some(r_max);
    let area = match inner {
        None => world[0] * world[1],
        Some(margin) => (world[0] - 2.0 * margin) * (world[1] - 2.0 * margin),
    };
    let width = r_max / bins as f64;
    let mut counts = vec![0u64; bins];
    let mut cos = vec![0f64; bins];
    let mut ideal = vec![0f64; bins];
    for s in samples {
        let (c, k) = pair_histogram(&s.figures, world, r_max, bins, order, inner);
        let n = match inner {
            None => s.figures.len(),
            Some(margin) => s
                .figures
                .iter()
                .filter(|f| inside_by(f.x, f.y, world, margin))
                .count(),
        } as f64;
        for b in 0..bins {
            counts[b] += c[b];
            cos[b] += k[b];
            let (r0, r1) = (b as f64 * width, (b + 1) as f64 * width);
            ideal[b] += n * (n - 1.0) / area * PI * (r1 * r1 - r0 * r0);
        }
    }
    PairCorrelation {
        bin_width: width,
        g: counts
            .iter()
            .zip(&ideal)
            .map(|(&c, &i)| if i > 0.0 { c as f64 / i } else { 0.0 })
            .collect(),
        orientation: (order > 0).then(|| {
            counts
                .iter()
                .zip(&cos)
                .map(|(&c, &s)| if c > 0 { s / c as f64 } else { f64::NAN })
                .collect()
        }),
    }
}

/// Bins of the density profile per enclosing diameter, and how far from the edge it goes: RSA's
/// edge layer (the ordering a wall or a free edge starts) fades within a few diameters.
pub const PROFILE_BINS_PER_DIAMETER: u32 = 10;
pub const PROFILE_DIAMETERS: f64 = 10.0;

/// One bin of the density profile of a free or walled box: centres whose distance to the box's
/// nearest edge lies in [from, to), per unit area of the band of the box at those distances,
/// times the shape's area (the packing fraction a packing that dense would have: the bulk's
/// tends to theta_inf), its mean and standard error over the packings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileBin {
    pub from: f64,
    pub to: f64,
    pub theta: Statistics,
}

/// The density against the distance from the box's nearest edge (the number people study with
/// finite surfaces), from the edge to [`PROFILE_DIAMETERS`] enclosing diameters or half the
/// shorter side. The band of the box at distances [d0, d1) from the nearest edge has the area
/// A(d0) - A(d1), A(d) = (W - 2d)(H - 2d).
pub fn density_profile(
    samples: &[Sample],
    world: [f64; 2],
    fig_area: f64,
    diameter: f64,
) -> Vec<ProfileBin> {
    let width = diameter / PROFILE_BINS_PER_DIAMETER as f64;
    let reach = (PROFILE_DIAMETERS * diameter).min(0.5 * world[0].min(world[1]));
    let bins = ((reach / width).floor() as usize).max(1);
    let inner = |d: f64| (world[0] - 2.0 * d).max(0.0) * (world[1] - 2.0 * d).max(0.0);
    let counts: Vec<Vec<u64>> = samples
        .par_iter()
        .map(|s| {
            let mut count = vec![0u64; bins];
            for f in &s.figures {
                let edge = f.x.min(world[0] - f.x).min(f.y).min(world[1] - f.y);
                let bin = (edge / width).floor();
                if bin >= 0.0 && (bin as usize) < bins {
                    count[bin as usize] += 1;
                }
            }
            count
        })
        .collect();
    (0..bins)
        .filter_map(|b| {
            let (from, to) = (b as f64 * width, (b + 1) as f64 * width);
            let band = inner(from) - inner(to);
            let theta: Vec<f64> = counts
                .iter()
                .map(|c| c[b] as f64 / band * fig_area)
                .collect();
            Statistics::of(&theta).map(|theta| ProfileBin { from, to, theta })
        })
        .collect()
}

/// The distribution of orientations modulo the shape's symmetry, against the uniform one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AngleCheck {
    /// the shape's rotational symmetry order n: angles are taken modulo 2 pi / n
    pub order: u32,
    pub counts: Vec<u64>,
    pub chi2: f64,
    pub dof: u32,
    /// Wilson-Hilferty normal score of chi2: |z| < 3 is consistent with uniform angles
    pub z: f64,
    pub uniform: bool,
}

pub const ANGLE_BINS: usize = 36;

pub fn angle_check(samples: &[Sample], order: u32) -> AngleCheck {
    let period = TAU / order.max(1) as f64;
    let mut counts = vec![0u64; ANGLE_BINS];
    for f in samples.iter().flat_map(|s| &s.figures) {
        let bin = (f.angle.rem_euclid(period) / period * ANGLE_BINS as f64) as usize;
        counts[bin.min(ANGLE_BINS - 1)] += 1;
    }
    let total: u64 = counts.iter().sum();
    let expected = total as f64 / ANGLE_BINS as f64;
    let chi2 = if expected > 0.0 {
        counts
            .iter()
            .map(|&c| (c as f64 - expected).powi(2) / expected)
            .sum()
    } else {
        0.0
    };
    let k = (ANGLE_BINS - 1) as f64;
    let z = ((chi2 / k).cbrt() - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt();
    AngleCheck {
        order,
        counts,
        chi2,
        dof: ANGLE_BINS as u32 - 1,
        z,
        uniform: z.abs() < 3.0,
    }
}

/// analysis.json: every number `analyze` reports.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AnalysisFile {
    pub folders: Vec<String>,
    pub world: [f64; 2],
    pub fig_area: f64,
    pub enclosing_diameter: f64,
    /// packings found, and how many of them are saturated (only those are analysed)
    pub packings: u64,
    pub saturated: u64,
    pub theta: Option<Statistics>,
    pub kinetics: Option<KineticsFit>,
    /// why there is no kinetics fit
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kinetics_note: Option<String>,
    /// theta(t) against dimensionless time: t, theta_mean, theta_se
    pub theta_t: String,
    /// g(r): r, r_over_diameter, g[, orientation]
    pub g_r: String,
    pub g_r_max: f64,
    /// why g(r) stops short of the asked `--r-max`
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub g_r_note: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angles: Option<AngleCheck>,
    /// the box's edges (absent: periodic)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary: Option<String>,
    /// a free or walled box's density against the distance to the nearest edge:
    /// distance_from, distance_to, theta_mean, theta_se ([`density_profile`])
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_profile: Option<String>,
    #[serde(default)]
    pub pictures: Vec<String>,
}

/// Everything computed, before it is written.
pub struct Analysis {
    pub file: AnalysisFile,
    pub curve: Vec<CurvePoint>,
    pub pairs: PairCorrelation,
    /// free and walled boxes only
    pub profile: Vec<ProfileBin>,
    pub diameter: f64,
}

pub fn analyze(
    pool: &Pool,
    r_max_diameters: f64,
    bins_per_diameter: u32,
    points_per_decade: u32,
) -> Result<Analysis> {
    if !(r_max_diameters > 0.0 && r_max_diameters.is_finite()) {
        return Err(Error::Input(format!(
            "--r-max {r_max_diameters}: must be a positive number of enclosing diameters"
        )));
    }
    let c = &pool.configuration;
    let shape = Shape::from_centred_disks(c.disks()).map_err(|e| {
        Error::Input(format!(
            "{}: the shape of results.json: {e}",
            pool.folders[0].display()
        ))
    })?;
    let diameter = 2.0 * shape.enclosing_radius();
    let area = pool.world[0] * pool.world[1];
    let per_figure = c.fig_area / area;
    let samples = &pool.samples;
    let theta = Statistics::of(&samples.iter().map(|s| s.density).collect::<Vec<_>>());

    let grid = time_grid(samples, points_per_decade);
    let counts = counts_on(samples, &grid);
    let curve: Vec<CurvePoint> = grid
        .iter()
        .enumerate()
        .filter_map(|(k, &t)| {
            let theta: Vec<f64> = counts.iter().map(|c| c[k] as f64 * per_figure).collect();
            Statistics::of(&theta).map(|theta| CurvePoint { t, theta })
        })
        .collect();
    let finals: Vec<u64> = samples.iter().map(|s| s.figures.len() as u64).collect();
    let (kinetics, kinetics_note) = match fit_kinetics(&counts, &finals, &grid, per_figure) {
        Ok(fit) => (Some(fit), None),
        Err(note) => (None, Some(note)),
    };

    // distances beyond half the world's side would meet a figure's own periodic images; in a
    // free or walled box, the figures at least r_max from every edge (g's first members) need
    // r_max at most a quarter of the shorter side, which leaves them half of each side
    let periodic = pool.boundary.is_periodic();
    let (fraction, because) = match periodic {
        true => (
            0.5,
            "half the world's shorter side: a longer distance would meet a figure's own \
             periodic image",
        ),
        false => (
            0.25,
            "a quarter of the box's shorter side: g's pairs start from figures at least r_max \
             from every edge, and those need room",
        ),
    };
    let limit = pool.world[0].min(pool.world[1]) * fraction;
    let r_max = (r_max_diameters * diameter).min(limit);
    let g_r_note = (r_max_diameters * diameter > limit).then(|| {
        format!(
            "--r-max {} enclosing diameters is cut to {:.4} ({:.2} diameters), {because}",
            crate::error::short_number(r_max_diameters),
            r_max,
            r_max / diameter
        )
    });
    let bins = ((r_max / diameter * bins_per_diameter as f64).round() as usize).max(1);
    // the orientation matters for g only for shapes with one (disks and concentric disks: order 0)
    let order = shape.rotational_symmetry();
    let pairs = pair_correlation(samples, pool.world, pool.boundary, r_max, bins, order);
    let profile = match periodic {
        true => Vec::new(),
        false => density_profile(samples, pool.world, c.fig_area, diameter),
    };
    let angles = (order > 0).then(|| angle_check(samples, order));
    Ok(Analysis {
        file: AnalysisFile {
            folders: pool
                .folders
                .iter()
                .map(|f| f.display().to_string())
                .collect(),
            world: pool.world,
            fig_area: c.fig_area,
            enclosing_diameter: diameter,
            packings: pool.packings,
            saturated: samples.len() as u64,
            theta,
            kinetics,
            kinetics_note,
            theta_t: "theta_t.csv".into(),
            g_r: "g_r.csv".into(),
            g_r_max: r_max,
            g_r_note,
            angles,
            boundary: (!periodic).then(|| pool.boundary.name().to_string()),
            density_profile: (!periodic).then(|| "density_profile.csv".into()),
            pictures: Vec::new(),
        },
        curve,
        pairs,
        profile,
        diameter,
    })
}

/// Writes analysis.json, theta_t.csv, g_r.csv and angles.csv into the folder `out`.
pub fn write(analysis: &Analysis, out: &Path) -> Result<()> {
    let mut theta_t = String::from("t,theta_mean,theta_se\n");
    for p in &analysis.curve {
        let se = p.theta.se.map_or(String::new(), |se| se.to_string());
        theta_t.push_str(&format!("{},{},{}\n", p.t, p.theta.mean, se));
    }
    results::write_atomic(&out.join(&analysis.file.theta_t), theta_t.as_bytes())?;
    let pairs = &analysis.pairs;
    let mut g_r = String::from(match pairs.orientation {
        Some(_) => "r,r_over_diameter,g,orientation\n",
        None => "r,r_over_diameter,g\n",
    });
    for (b, g) in pairs.g.iter().enumerate() {
        let r = pairs.r(b);
        g_r.push_str(&format!("{r},{},{g}", r / analysis.diameter));
        if let Some(o) = &pairs.orientation {
            g_r.push_str(&format!(
                ",{}",
                if o[b].is_finite() {
                    o[b].to_string()
                } else {
                    String::new()
                }
            ));
        }
        g_r.push('\n');
    }
    results::write_atomic(&out.join(&analysis.file.g_r), g_r.as_bytes())?;
    if let Some(name) = &analysis.file.density_profile {
        let mut text = String::from("distance_from,distance_to,theta_mean,theta_se\n");
        for bin in &analysis.profile {
            let se = bin.theta.se.map_or(String::new(), |se| se.to_string());
            text.push_str(&format!(
                "{},{},{},{se}\n",
                bin.from, bin.to, bin.theta.mean
            ));
        }
        results::write_atomic(&out.join(name), text.as_bytes())?;
    }
    if let Some(angles) = &analysis.file.angles {
        let period = TAU / angles.order as f64;
        let mut text = String::from("angle_from,angle_to,count\n");
        for (b, c) in angles.counts.iter().enumerate() {
            let w = period / angles.counts.len() as f64;
            text.push_str(&format!("{},{},{c}\n", b as f64 * w, (b + 1) as f64 * w));
        }
        results::write_atomic(&out.join("angles.csv"), text.as_bytes())?;
    }
    let path = out.join("analysis.json");
    let json = serde_json::to_string_pretty(&analysis.file).map_err(|e| Error::encode(&path, e))?;
    results::write_atomic(&path, json.as_bytes())
}

/// A fitted value and its jackknife error; the error is missing when a jackknife estimate
/// failed (a group of packings too small to fit on its own).
fn plus_minus(value: f64, se: Option<f64>) -> String {
    match se {
        Some(se) => format!("{value:.6} +- {se:.6}"),
        None => format!("{value:.6} (no error: the jackknife could not refit every group)"),
    }
}

/// The short table `analyze` prints.
pub fn table(file: &AnalysisFile) -> String {
    let mut lines = vec![format!(
        "packings: {} ({} saturated, analysed; {} left out)",
        file.packings,
        file.saturated,
        file.packings - file.saturated
    )];
    match &file.theta {
        Some(t) => lines.push(match (t.se, t.sd) {
            (Some(se), Some(sd)) => format!(
                "theta_sat = {:.6} +- {se:.6} (standard error; sd {sd:.6})",
                t.mean
            ),
            _ => format!(
                "theta_sat = {:.6} (one saturated packing: no standard error or sd)",
                t.mean
            ),
        }),
        None => lines.push("theta_sat: no saturated packing".into()),
    }
    match (&file.kinetics, &file.kinetics_note) {
        (Some(k), _) => {
            lines.push(format!(
                "kinetics: theta_inf - theta(t) ~ A t^(-1/d): d = {}, theta_inf = {}",
                plus_minus(k.d, k.d_se),
                plus_minus(k.theta_inf, k.theta_inf_se)
            ));
            lines.push(format!(
                "  fitted over t in [{:.3e}, {:.3e}], {} rate bins, jackknife over {} groups",
                k.window[0], k.window[1], k.bins, k.jackknife_groups
            ));
            if let Some(caveat) = &k.caveat {
                lines.push(format!("  caution: {caveat}"));
            }
        }
        (None, Some(note)) => lines.push(format!("kinetics: no fit: {note}")),
        (None, None) => {}
    }
    lines.push(format!(
        "g(r) to r = {:.4} ({:.2} enclosing diameters): {}",
        file.g_r_max,
        file.g_r_max / file.enclosing_diameter,
        file.g_r
    ));
    if let Some(note) = &file.g_r_note {
        lines.push(format!("  note: {note}"));
    }
    if let Some(a) = &file.angles {
        lines.push(format!(
            "angles modulo 2 pi / {}: chi2 = {:.1} on {} degrees of freedom, z = {:.2}: {}",
            a.order,
            a.chi2,
            a.dof,
            a.z,
            if a.uniform { "uniform" } else { "NOT uniform" }
        ));
    }
    lines.join("\n")
}

/// A whole `polyrsa analyze`: which run folders to pool, how finely to resolve g(r) and theta(t),
/// and which pictures to write. `AnalyzeRequest { dirs, ..Default::default() }` is the command
/// with no flags.
#[derive(Clone, Debug)]
pub struct AnalyzeRequest {
    /// run folders written by `polyrsa run` (results.json and the packing files), pooled
    pub dirs: Vec<PathBuf>,
    /// output folder for analysis.json, the CSV files and the pictures; None: DIR/analysis for
    /// one folder (needed for several)
    pub out: Option<PathBuf>,
    /// largest distance of g(r), in enclosing diameters (at most half the world's side)
    pub r_max: f64,
    /// bins of g(r) per enclosing diameter (1 to 10000)
    pub bins_per_diameter: u32,
    /// points of theta(t) per decade of dimensionless time (2 to 1000)
    pub points_per_decade: u32,
    /// width of the pictures in pixels (300 to 8000)
    pub width: u32,
    /// the picture formats to write; empty: no pictures
    pub formats: Vec<Format>,
}

impl Default for AnalyzeRequest {
    fn default() -> Self {
        AnalyzeRequest {
            dirs: Vec::new(),
            out: None,
            r_max: 5.0,
            bins_per_diameter: 50,
            points_per_decade: 20,
            width: 900,
            formats: vec![Format::Png, Format::Svg],
        }
    }
}

impl AnalyzeRequest {
    /// Where the files go: `out`, or DIR/analysis for one folder.
    pub fn out_folder(&self) -> Result<PathBuf> {
        match (&self.out, self.dirs.as_slice()) {
            (Some(out), _) => Ok(out.clone()),
            (None, [dir]) => Ok(dir.join("analysis")),
            (None, dirs) => Err(Error::Input(format!(
                "--out: name a folder for the pooled analysis of {} folders",
                dirs.len()
            ))),
        }
    }
}

/// Carries out `request`: pools the packings, analyses them and writes analysis.json, the CSV
/// files and the pictures into [`AnalyzeRequest::out_folder`]; returns the analysis.
pub fn run(request: &AnalyzeRequest) -> Result<Analysis> {
    let out = request.out_folder()?;
    crate::error::check_range("--bins-per-diameter", request.bins_per_diameter, 1..=10000)?;
    crate::error::check_range("--points-per-decade", request.points_per_decade, 2..=1000)?;
    if !request.formats.is_empty() {
        crate::error::check_range("--width", request.width, 300..=8000)?;
    }
    let pool = load(&request.dirs)?;
    let mut analysis = analyze(
        &pool,
        request.r_max,
        request.bins_per_diameter,
        request.points_per_decade,
    )?;
    crate::series::prepare_out(&out)?;
    if !request.formats.is_empty() {
        let written =
            crate::pictures::analysis::draw(&analysis, &out, request.width, &request.formats)?;
        analysis.file.pictures = written
            .iter()
            .map(|w| {
                w.path
                    .file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
            })
            .collect();
    }
    write(&analysis, &out)?;
    Ok(analysis)
}

/// `polyrsa analyze`: [`run`], then the table on stdout (with `json`, analysis.json instead).
pub fn command(request: &AnalyzeRequest, json: bool) -> Result<()> {
    let analysis = run(request)?;
    let out = request.out_folder()?;
    if json {
        crate::say!(
            "{}",
            serde_json::to_string_pretty(&analysis.file)
                .map_err(|e| Error::encode(&out.join("analysis.json"), e))?
        );
    } else {
        crate::say!("{}", table(&analysis.file));
        crate::say!("wrote {}", out.join("analysis.json").display());
    }
    Ok(())
}
