//! `polyrsa compare A.json B.json ...`: results.json files of any runs, polyrsa's or the thesis
//! code's, side by side per configuration, with ratios; `--plot` redraws the thesis's figures
//! 4.7 (time against world size) and 4.8/4.9 (time by stage, and stage shares).
//!
//! The files are read leniently (serde_json::Value): the thesis's own results.json has only its
//! keys (no `added`/`time` per iteration, no `saturated`), and a missing optional key is shown
//! as "-" rather than refused. A missing required key is an error that names the file and key.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use super::{colour, save, DrawResult, Format, Picture, Written, STAGE_NAMES};
use crate::error::{Error, Result};

#[derive(clap::Args, Clone, Debug)]
pub struct CompareArgs {
    /// results.json files (or folders holding one), polyrsa's or the thesis code's; LABEL=FILE
    /// names the input in the table and the legend
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Also draw figure 4.7 (time against world size) to FILE (.png or .svg) and figures
    /// 4.8/4.9 (stage times and shares) to FILE_stages
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// An extra line for figure 4.7 from a CSV of world size, seconds (e.g. the thesis's
    /// results_sizes_avg.csv or rsa3d.csv): LABEL=FILE; repeatable
    #[arg(long, value_name = "LABEL=FILE")]
    pub series: Vec<String>,
    /// Extra rows for figures 4.8/4.9 from a CSV of world size, then seconds of generation,
    /// reject vs existing, split, reject voxels, whole iteration (the thesis's results.csv; reject
    /// vs new is the whole less the others): LABEL=FILE; repeatable
    #[arg(long, value_name = "LABEL=FILE")]
    pub stages: Vec<String>,
    /// Width of the pictures in pixels
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u32).range(300..=8000))]
    pub width: u32,
}

/// One iteration of a run, as the charts need it.
#[derive(Clone, Debug, Default)]
pub struct IterationRow {
    /// seconds in stages A..E, then the iteration's whole time
    pub timers: [f64; 6],
    pub voxel_num: f64,
    pub fig_num: f64,
    pub density: f64,
    /// dimensionless time (polyrsa's files only)
    pub time: Option<f64>,
}

/// One run of a results.json, read leniently.
#[derive(Clone, Debug)]
pub struct RunData {
    pub cells: [u64; 2],
    pub cell_size: f64,
    pub added: u64,
    pub threshold: f64,
    pub fig_area: f64,
    /// the shape, for grouping: disks as (x, y, r) rounded
    pub shape: String,
    pub disk_count: usize,
    pub seed: Option<u64>,
    pub version: String,
    pub fig_num: f64,
    pub density: f64,
    pub total_time: f64,
    /// seconds summed over the iterations: stages A..E, then "other" (total less the stages)
    pub stages: [f64; 6],
    pub iterations: Vec<IterationRow>,
    pub iteration_count: u64,
    pub saturated: Option<bool>,
}

impl RunData {
    pub fn world_side(&self) -> f64 {
        ((self.cells[0] * self.cells[1]) as f64).sqrt()
    }
}

struct Reader<'a> {
    path: &'a Path,
}

impl Reader<'_> {
    fn fail(&self, key: &str, what: &str) -> Error {
        Error::Input(format!("{}: {key}: {what}", self.path.display()))
    }
    fn get<'v>(&self, value: &'v Value, parent: &str, key: &str) -> Result<&'v Value> {
        value
            .get(key)
            .ok_or_else(|| self.fail(&format!("{parent}.{key}"), "missing"))
    }
    fn number(&self, value: &Value, parent: &str, key: &str) -> Result<f64> {
        self.get(value, parent, key)?
            .as_f64()
            .filter(|v| v.is_finite())
            .ok_or_else(|| self.fail(&format!("{parent}.{key}"), "not a number"))
    }
    fn array<'v>(&self, value: &'v Value, parent: &str, key: &str) -> Result<&'v Vec<Value>> {
        self.get(value, parent, key)?
            .as_array()
            .ok_or_else(|| self.fail(&format!("{parent}.{key}"), "not a list"))
    }
}

/// Reads every run of a results.json (or of the one in a folder).
pub fn load(path: &Path) -> Result<Vec<RunData>> {
    let file = if path.is_dir() {
        path.join("results.json")
    } else {
        path.to_path_buf()
    };
    let text = super::read_input(&file)?;
    let json: Value = serde_json::from_str(&text).map_err(|e| {
        Error::Input(format!(
            "{}: line {}: not JSON: {e}",
            file.display(),
            e.line()
        ))
    })?;
    let r = Reader { path: &file };
    let runs = r.array(&json, "", "runs")?;
    if runs.is_empty() {
        return Err(r.fail("runs", "holds no runs"));
    }
    runs.iter()
        .enumerate()
        .map(|(i, run)| read_run(&r, run, &format!("runs[{i}]")))
        .collect()
}

fn read_run(r: &Reader, run: &Value, at: &str) -> Result<RunData> {
    let c = r.get(run, at, "configuration")?;
    let at_c = format!("{at}.configuration");
    let radii = r.array(c, &at_c, "fig_radiuses")?;
    let positions = r.array(c, &at_c, "fig_positions")?;
    if radii.is_empty() || radii.len() != positions.len() {
        return Err(r.fail(
            &format!("{at_c}.fig_positions"),
            "must have one [x, y] per radius",
        ));
    }
    let mut shape = Vec::new();
    for (radius, position) in radii.iter().zip(positions) {
        let radius = radius
            .as_f64()
            .ok_or_else(|| r.fail(&format!("{at_c}.fig_radiuses"), "not numbers"))?;
        let xy = position
            .as_array()
            .filter(|p| p.len() == 2)
            .and_then(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
            .ok_or_else(|| r.fail(&format!("{at_c}.fig_positions"), "not [x, y] pairs"))?;
        shape.push(format!(
            "({:.4},{:.4}) r {:.4}",
            xy.0 + 0.0,
            xy.1 + 0.0,
            radius
        ));
    }
    let cells: Vec<u64> = r
        .array(c, &at_c, "cell_num_world_size")?
        .iter()
        .filter_map(|v| v.as_f64().map(|v| v as u64))
        .collect();
    let cells = match cells[..] {
        [x, y] if x > 0 && y > 0 => [x, y],
        [x] if x > 0 => [x, x],
        _ => {
            return Err(r.fail(
                &format!("{at_c}.cell_num_world_size"),
                "expected [CX, CY] in cells",
            ))
        }
    };
    let s = r.get(run, at, "summary")?;
    let at_s = format!("{at}.summary");
    let mut iterations = Vec::new();
    let mut stages = [0.0; 6];
    for (i, it) in r.array(run, at, "iterations")?.iter().enumerate() {
        let at_i = format!("{at}.iterations[{i}]");
        let t = r.get(it, &at_i, "timers")?;
        let at_t = format!("{at_i}.timers");
        let mut timers = [0.0; 6];
        for (k, key) in [
            "generation",
            "reject_vs_existing",
            "reject_vs_new",
            "split_voxels",
            "reject_voxels",
            "iteration",
        ]
        .iter()
        .enumerate()
        {
            timers[k] = r.number(t, &at_t, key)?;
        }
        for k in 0..5 {
            stages[k] += timers[k];
        }
        let d = r.get(it, &at_i, "data")?;
        let at_d = format!("{at_i}.data");
        iterations.push(IterationRow {
            timers,
            voxel_num: r.number(d, &at_d, "voxel_num")?,
            fig_num: r.number(d, &at_d, "fig_num")?,
            density: r.number(d, &at_d, "density")?,
            time: d.get("time").and_then(Value::as_f64),
        });
    }
    let total_time = r.number(s, &at_s, "total_time")?;
    stages[5] = (total_time - stages[..5].iter().sum::<f64>()).max(0.0);
    Ok(RunData {
        cells,
        cell_size: r.number(c, &at_c, "cell_size")?,
        added: r.number(c, &at_c, "added_fig_num")? as u64,
        threshold: r.number(c, &at_c, "voxel_removal_treshold")?,
        fig_area: r.number(c, &at_c, "fig_area")?,
        disk_count: shape.len(),
        shape: shape.join(" "),
        seed: c.get("seed").and_then(Value::as_u64),
        version: c
            .get("version")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string(),
        fig_num: r.number(s, &at_s, "fig_num")?,
        density: r.number(s, &at_s, "density")?,
        total_time,
        stages,
        iteration_count: s
            .get("iterations")
            .and_then(Value::as_u64)
            .unwrap_or(iterations.len() as u64),
        iterations,
        saturated: s.get("saturated").and_then(Value::as_bool),
    })
}

/// What makes two runs comparable: the same shape, world, K and T.
#[derive(Clone, Debug, PartialEq)]
struct ConfigKey {
    shape: String,
    disk_count: usize,
    cells: [u64; 2],
    added: u64,
    threshold: f64,
}

impl ConfigKey {
    fn of(run: &RunData) -> ConfigKey {
        ConfigKey {
            shape: run.shape.clone(),
            disk_count: run.disk_count,
            cells: run.cells,
            added: run.added,
            threshold: run.threshold,
        }
    }
}

/// One input file, its short name and its runs.
pub struct Input {
    pub label: String,
    pub runs: Vec<RunData>,
}

/// Short names for the inputs: file names, or parent/file where file names repeat.
fn labels(paths: &[PathBuf]) -> Vec<String> {
    let name = |p: &Path| {
        let p = if p.is_dir() {
            p.join("results.json")
        } else {
            p.to_path_buf()
        };
        p.file_name().map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    };
    let with_parent = |p: &Path| {
        let p = if p.is_dir() {
            p.join("results.json")
        } else {
            p.to_path_buf()
        };
        let parent = p
            .parent()
            .and_then(Path::file_name)
            .map(|n| n.to_string_lossy().into_owned());
        match parent {
            Some(parent) => format!("{parent}/{}", name(&p)),
            None => p.display().to_string(),
        }
    };
    let names: Vec<String> = paths.iter().map(|p| name(p)).collect();
    let unique = names
        .iter()
        .enumerate()
        .all(|(i, n)| !names[..i].contains(n));
    if unique {
        return names;
    }
    let mut long: Vec<String> = paths.iter().map(|p| with_parent(p)).collect();
    for i in 0..long.len() {
        if long[..i].contains(&long[i]) {
            long[i] = format!("{} #{}", long[i], i + 1);
        }
    }
    long
}

/// Reads the inputs; `LABEL=FILE` names an input's column and line (a path that exists as
/// given is always taken whole).
pub fn load_inputs(paths: &[PathBuf]) -> Result<Vec<Input>> {
    let mut named = Vec::new();
    let mut files = Vec::new();
    for path in paths {
        let text = path.to_string_lossy();
        match text.split_once('=') {
            Some((label, file)) if !path.exists() && !label.is_empty() && !file.is_empty() => {
                named.push(Some(label.to_string()));
                files.push(PathBuf::from(file));
            }
            _ => {
                named.push(None);
                files.push(path.clone());
            }
        }
    }
    let labels = labels(&files);
    files
        .iter()
        .zip(labels.into_iter().zip(named))
        .map(|(path, (label, name))| {
            Ok(Input {
                label: name.unwrap_or(label),
                runs: load(path)?,
            })
        })
        .collect()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

fn number(v: f64) -> String {
    if !v.is_finite() {
        "-".to_string()
    } else if v == v.round() && v.abs() < 1e9 {
        format!("{v:.0}")
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else if v.abs() >= 100.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.4}")
    }
}

/// The side-by-side table, one block per configuration.
pub fn table(inputs: &[Input]) -> String {
    let mut keys: Vec<ConfigKey> = Vec::new();
    for run in inputs.iter().flat_map(|i| &i.runs) {
        let key = ConfigKey::of(run);
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    let mut out = String::new();
    for (k, input) in inputs.iter().enumerate() {
        out.push_str(&format!(
            "{} = {} ({} runs)\n",
            (b'A' + (k % 26) as u8) as char,
            input.label,
            input.runs.len()
        ));
    }
    out.push('\n');
    for key in &keys {
        let columns: Vec<(&str, Vec<&RunData>)> = inputs
            .iter()
            .map(|i| {
                (
                    i.label.as_str(),
                    i.runs
                        .iter()
                        .filter(|r| ConfigKey::of(r) == *key)
                        .collect::<Vec<_>>(),
                )
            })
            .filter(|(_, runs)| !runs.is_empty())
            .collect();
        out.push_str(&format!(
            "== {} disk{} [{}], {}x{} cells, K = {}, T = {} ==\n",
            key.disk_count,
            if key.disk_count == 1 { "" } else { "s" },
            key.shape,
            key.cells[0],
            key.cells[1],
            key.added,
            key.threshold
        ));
        let letter = |label: &str| {
            inputs
                .iter()
                .position(|i| i.label == label)
                .map_or('?', |k| (b'A' + (k % 26) as u8) as char)
        };
        let mut header = vec![String::new()];
        header.extend(columns.iter().map(|(label, _)| letter(label).to_string()));
        header.extend(
            columns
                .iter()
                .skip(1)
                .map(|(label, _)| format!("{}/{}", letter(label), letter(columns[0].0))),
        );
        let mut rows: Vec<Vec<String>> = vec![header];
        let numeric = |name: &str, value: &dyn Fn(&RunData) -> f64, ratio: bool| {
            let means: Vec<f64> = columns
                .iter()
                .map(|(_, runs)| mean(runs.iter().map(|r| value(r))))
                .collect();
            let mut row = vec![name.to_string()];
            row.extend(means.iter().map(|&m| number(m)));
            for &m in &means[1..] {
                row.push(if ratio && means[0] != 0.0 {
                    format!("{:.3}", m / means[0])
                } else {
                    String::new()
                });
            }
            row
        };
        let mut runs_row = vec!["runs".to_string()];
        runs_row.extend(columns.iter().map(|(_, runs)| runs.len().to_string()));
        rows.push(runs_row);
        rows.push(numeric("figures", &|r| r.fig_num, true));
        rows.push(numeric("density", &|r| r.density, true));
        rows.push(numeric("total time (s)", &|r| r.total_time, true));
        for (k, stage) in STAGE_NAMES.iter().enumerate() {
            rows.push(numeric(&format!("  {stage} (s)"), &|r| r.stages[k], true));
        }
        rows.push(numeric("iterations", &|r| r.iteration_count as f64, true));
        let mut saturated = vec!["saturated".to_string()];
        for (_, runs) in &columns {
            let known: Vec<bool> = runs.iter().filter_map(|r| r.saturated).collect();
            saturated.push(if known.is_empty() {
                "-".to_string()
            } else {
                format!("{}/{}", known.iter().filter(|&&s| s).count(), runs.len())
            });
        }
        rows.push(saturated);
        let widths: Vec<usize> = (0..rows[0].len())
            .map(|c| {
                rows.iter()
                    .map(|r| r.get(c).map_or(0, |s| s.chars().count()))
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        for row in &rows {
            let mut line = String::new();
            for (c, cell) in row.iter().enumerate() {
                if c == 0 {
                    line.push_str(&format!("{cell:<w$}", w = widths[0]));
                } else {
                    line.push_str(&format!("  {cell:>w$}", w = widths[c]));
                }
            }
            out.push_str(line.trim_end());
            out.push('\n');
        }
        out.push('\n');
    }
    out
}

/// A line of figure 4.7: world side (cells) against seconds.
#[derive(Clone, Debug)]
pub struct SizeSeries {
    pub label: String,
    /// (world side, mean seconds), sorted by side
    pub means: Vec<(f64, f64)>,
    /// every run's (world side, seconds)
    pub points: Vec<(f64, f64)>,
}

/// Stage times of one source for figures 4.8/4.9: per world side, mean seconds of A..E, other.
#[derive(Clone, Debug)]
pub struct StageSeries {
    pub label: String,
    pub rows: Vec<(f64, [f64; 6])>,
}

fn by_side(runs: &[RunData]) -> Vec<(f64, Vec<&RunData>)> {
    let mut sides: Vec<(f64, Vec<&RunData>)> = Vec::new();
    for run in runs {
        let side = run.world_side();
        match sides.iter_mut().find(|(s, _)| (*s - side).abs() < 1e-9) {
            Some((_, list)) => list.push(run),
            None => sides.push((side, vec![run])),
        }
    }
    sides.sort_by(|a, b| a.0.total_cmp(&b.0));
    sides
}

pub fn size_series(input: &Input) -> SizeSeries {
    let sides = by_side(&input.runs);
    SizeSeries {
        label: input.label.clone(),
        means: sides
            .iter()
            .map(|(s, runs)| (*s, mean(runs.iter().map(|r| r.total_time))))
            .collect(),
        points: input
            .runs
            .iter()
            .map(|r| (r.world_side(), r.total_time))
            .collect(),
    }
}

pub fn stage_series(input: &Input) -> StageSeries {
    StageSeries {
        label: input.label.clone(),
        rows: by_side(&input.runs)
            .iter()
            .map(|(s, runs)| {
                let mut stages = [0.0; 6];
                for (k, stage) in stages.iter_mut().enumerate() {
                    *stage = mean(runs.iter().map(|r| r.stages[k]));
                }
                (*s, stages)
            })
            .collect(),
    }
}

fn split_label(spec: &str, flag: &str) -> Result<(String, PathBuf)> {
    match spec.split_once('=') {
        Some((label, file)) if !label.trim().is_empty() && !file.trim().is_empty() => {
            Ok((label.trim().to_string(), PathBuf::from(file.trim())))
        }
        _ => Err(Error::Input(format!(
            "{flag} {spec:?}: expected LABEL=FILE"
        ))),
    }
}

/// Rows of numbers of a headerless CSV, each with at least `columns` values.
fn read_csv(path: &Path, columns: usize) -> Result<Vec<Vec<f64>>> {
    let text = super::read_input(path)?;
    let mut rows = Vec::new();
    for (number, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let values: Option<Vec<f64>> = line
            .split(',')
            .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        match values {
            Some(values) if values.len() >= columns => rows.push(values),
            // a header line
            None if number == 0 => {}
            _ => {
                return Err(Error::Input(format!(
                    "{}: line {}: expected {columns} comma-separated numbers, found {line:?}",
                    path.display(),
                    number + 1
                )))
            }
        }
    }
    if rows.is_empty() {
        return Err(Error::Input(format!(
            "{}: no rows of numbers",
            path.display()
        )));
    }
    Ok(rows)
}

/// `--series LABEL=FILE`: world side, seconds per row (several rows per side are averaged).
pub fn csv_size_series(spec: &str) -> Result<SizeSeries> {
    let (label, path) = split_label(spec, "--series")?;
    let points: Vec<(f64, f64)> = read_csv(&path, 2)?.iter().map(|r| (r[0], r[1])).collect();
    let mut sides: Vec<f64> = points.iter().map(|p| p.0).collect();
    sides.sort_by(f64::total_cmp);
    sides.dedup();
    let means = sides
        .iter()
        .map(|&s| (s, mean(points.iter().filter(|p| p.0 == s).map(|p| p.1))))
        .collect::<Vec<_>>();
    Ok(SizeSeries {
        label,
        means,
        points,
    })
}

/// `--stages LABEL=FILE`: the thesis's results.csv (side, A, B, D, E, whole; C = whole - rest).
pub fn csv_stage_series(spec: &str) -> Result<StageSeries> {
    let (label, path) = split_label(spec, "--stages")?;
    let mut rows: Vec<(f64, [f64; 6])> = read_csv(&path, 6)?
        .iter()
        .map(|r| {
            let reject_new = (r[5] - r[1] - r[2] - r[3] - r[4]).max(0.0);
            (r[0], [r[1], r[2], reject_new, r[3], r[4], 0.0])
        })
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(StageSeries { label, rows })
}

/// Figure 4.7: time against world size, one line per input.
pub struct TimePicture {
    pub series: Vec<SizeSeries>,
    pub width: u32,
}

impl Picture for TimePicture {
    fn size(&self) -> (u32, u32) {
        (self.width, self.width * 5 / 8)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let all: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().chain(&s.means))
            .copied()
            .collect();
        let positive: Vec<f64> = all.iter().map(|p| p.1).filter(|&t| t > 0.0).collect();
        let t_min = positive
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
            .min(1.0);
        let t_max = positive
            .iter()
            .copied()
            .fold(0.0, f64::max)
            .max(t_min * 10.0);
        let s_max = all.iter().map(|p| p.0).fold(1.0, f64::max);
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Execution time against world size (cf. thesis figure 4.7)",
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..s_max * 1.05, (t_min / 2.0..t_max * 2.0).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("world size (cells per side)")
            .y_desc("time per packing (s, log scale)")
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        for (i, s) in self.series.iter().enumerate() {
            let c = super::LINE_COLOURS[i % super::LINE_COLOURS.len()];
            chart.draw_series(
                s.points
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&(x, y)| Circle::new((x, y), 2, c.mix(0.45).filled())),
            )?;
            chart
                .draw_series(LineSeries::new(
                    s.means.iter().copied().filter(|p| p.1 > 0.0),
                    c.stroke_width(2),
                ))?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            chart.draw_series(
                s.means
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&(x, y)| Circle::new((x, y), 4, c.filled())),
            )?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()?;
        Ok(Some(super::pixel_box(chart.plotting_area())))
    }
}

/// Figures 4.8 (stage seconds per world size) and 4.9 (stage shares), one row per source.
pub struct StagesPicture {
    pub series: Vec<StageSeries>,
    pub width: u32,
}

impl Picture for StagesPicture {
    fn size(&self) -> (u32, u32) {
        (
            self.width,
            60 + self.series.len().max(1) as u32 * (self.width * 3 / 8),
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let body = root.titled(
            "Time by stage against world size (cf. thesis figures 4.8, 4.9)",
            ("sans-serif", 20).into_font(),
        )?;
        let (body, legend) = body.split_vertically(body.dim_in_pixel().1.saturating_sub(30));
        let rows = body.split_evenly((self.series.len().max(1), 2));
        let mut first = None;
        for (i, s) in self.series.iter().enumerate() {
            for share in [false, true] {
                let area = &rows[i * 2 + usize::from(share)];
                let bars: Vec<(f64, [f64; 6])> = s
                    .rows
                    .iter()
                    .map(|&(side, stages)| {
                        let total: f64 = stages.iter().sum();
                        let scale = if share && total > 0.0 {
                            100.0 / total
                        } else {
                            1.0
                        };
                        (side, stages.map(|t| t * scale))
                    })
                    .collect();
                let top = bars
                    .iter()
                    .map(|(_, st)| st.iter().sum::<f64>())
                    .fold(0.0, f64::max);
                let top = if share { 100.0 } else { top.max(1e-9) * 1.08 };
                let n = bars.len();
                let mut chart = ChartBuilder::on(area)
                    .caption(
                        format!(
                            "{}: {}",
                            s.label,
                            if share {
                                "share of the time"
                            } else {
                                "seconds per packing"
                            }
                        ),
                        ("sans-serif", 15),
                    )
                    .margin(8)
                    .x_label_area_size(40)
                    .y_label_area_size(60)
                    .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..top)?;
                let labels: Vec<String> = bars.iter().map(|(side, _)| format!("{side}")).collect();
                chart
                    .configure_mesh()
                    .disable_x_mesh()
                    .x_labels(n.max(1))
                    .x_label_formatter(&|x| {
                        let i = x.round();
                        if (x - i).abs() < 1e-6 && i >= 0.0 {
                            labels.get(i as usize).cloned().unwrap_or_default()
                        } else {
                            String::new()
                        }
                    })
                    .x_desc("world size (cells per side)")
                    .y_desc(if share { "share (%)" } else { "time (s)" })
                    .label_style(("sans-serif", 12))
                    .axis_desc_style(("sans-serif", 13))
                    .light_line_style(WHITE)
                    .draw()?;
                for (x, (_, stages)) in bars.iter().enumerate() {
                    let mut bottom = 0.0;
                    for (k, &t) in stages.iter().enumerate() {
                        let x = x as f64;
                        chart.draw_series(std::iter::once(Rectangle::new(
                            [(x - 0.35, bottom), (x + 0.35, bottom + t)],
                            colour::STAGES[k].filled(),
                        )))?;
                        bottom += t;
                    }
                }
                first.get_or_insert(super::pixel_box(chart.plotting_area()));
            }
        }
        stage_legend(&legend)?;
        Ok(first)
    }
}

/// One row of stage colours and names across the bottom.
pub(crate) fn stage_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let width = area.dim_in_pixel().0 as i32;
    let step = (width - 20) / STAGE_NAMES.len() as i32;
    for (k, name) in STAGE_NAMES.iter().enumerate() {
        let x = 10 + k as i32 * step;
        area.draw(&Rectangle::new(
            [(x, 8), (x + 14, 22)],
            colour::STAGES[k].filled(),
        ))?;
        area.draw(&Text::new(
            *name,
            (x + 19, 8),
            ("sans-serif", 13).into_font(),
        ))?;
    }
    Ok(())
}

/// `polyrsa compare`: prints the table and, with `--plot`, draws the figures.
pub fn compare(args: &CompareArgs) -> Result<(String, Vec<Written>)> {
    let inputs = load_inputs(&args.inputs)?;
    let text = table(&inputs);
    let mut written = Vec::new();
    if let Some(plot) = &args.plot {
        let format = Format::of(plot).ok_or_else(|| {
            Error::Input(format!(
                "--plot {}: the file name must end in .png or .svg",
                plot.display()
            ))
        })?;
        let mut sizes: Vec<SizeSeries> = inputs.iter().map(size_series).collect();
        for spec in &args.series {
            sizes.push(csv_size_series(spec)?);
        }
        let mut stages: Vec<StageSeries> = inputs.iter().map(stage_series).collect();
        for spec in &args.stages {
            stages.push(csv_stage_series(spec)?);
        }
        written.push(save(
            &TimePicture {
                series: sizes,
                width: args.width,
            },
            plot,
            format,
        )?);
        let stem = plot
            .file_stem()
            .map_or_else(|| "compare".into(), |s| s.to_string_lossy().into_owned());
        let stages_path = plot.with_file_name(format!("{stem}_stages.{}", format.extension()));
        written.push(save(
            &StagesPicture {
                series: stages,
                width: args.width,
            },
            &stages_path,
            format,
        )?);
    }
    Ok((text, written))
}

pub fn command(args: &CompareArgs) -> Result<()> {
    let (text, written) = compare(args)?;
    crate::say!("{}", text.trim_end_matches('\n'));
    for w in written {
        crate::say!("wrote {} ({}x{})", w.path.display(), w.size.0, w.size.1);
    }
    Ok(())
}
