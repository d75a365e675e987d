//! `polyrsa compare A.json B.json ...`: results.json files of any runs, polyrsa's or the thesis
//! code's, side by side per configuration, with ratios; `--plot` redraws the thesis's figures
//! 4.7 (time against world size) and 4.8/4.9 (time by stage, and stage shares).
//!
//! The files are read through the schema of `polyrsa::results` ([`ResultsFile`]), the types
//! `run` writes and `draw`, `check` and `analyze` read, so that no two commands read a file
//! differently. The thesis code's own files fit it but for two things, made good before the
//! schema sees them (see `fill_thesis_gaps`): `version` is a number there (1.0), and the file it
//! committed, Code/Data/results.json, has no `summary.total_time` (which its later Launcher.py
//! reads). An error names the file and the key to blame.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::{colour, save, tick_label, DrawResult, Format, Picture, Ticks, Written, STAGE_NAMES};
use crate::engine::IterationRecord;
use crate::error::{Error, Result};
use crate::results::{Configuration, ResultsFile, RunRecord, SeriesSummary, Statistics, Summary};

/// One run of a results.json, with what the table and the charts derive from it.
#[derive(Clone, Debug)]
pub struct RunData {
    pub record: RunRecord,
    /// the shape, for grouping: each disk as (x, y) r, rounded
    pub shape: String,
    /// seconds summed over the iterations: stages A..E, then "other" (total less the stages)
    pub stages: [f64; 6],
}

/// An iteration's seconds in stages A..E, then its whole time.
pub fn timers(iteration: &IterationRecord) -> [f64; 6] {
    let t = &iteration.timers;
    [
        t.generation,
        t.reject_vs_existing,
        t.reject_vs_new,
        t.split_voxels,
        t.reject_voxels,
        t.iteration,
    ]
}

impl RunData {
    pub fn of(record: &RunRecord) -> RunData {
        let c = &record.configuration;
        let shape: Vec<String> = c
            .fig_radiuses
            .iter()
            .zip(&c.fig_positions)
            .map(|(r, [x, y])| format!("({:.4},{:.4}) r {r:.4}", x + 0.0, y + 0.0))
            .collect();
        let mut stages = [0.0; 6];
        for it in &record.iterations {
            for (stage, t) in stages.iter_mut().zip(&timers(it)[..5]) {
                *stage += t;
            }
        }
        stages[5] = (record.summary.total_time - stages[..5].iter().sum::<f64>()).max(0.0);
        RunData {
            record: record.clone(),
            shape: shape.join(" "),
            stages,
        }
    }

    pub fn cells(&self) -> [u32; 2] {
        self.record.configuration.cell_num_world_size
    }

    pub fn world_side(&self) -> f64 {
        let [x, y] = self.cells();
        (f64::from(x) * f64::from(y)).sqrt()
    }

    pub fn disk_count(&self) -> usize {
        self.record.configuration.fig_radiuses.len()
    }

    /// The dimensionless time at the end of each iteration, where the file has it: polyrsa's
    /// files do (and say so with `summary.time`); in the thesis code's files the schema's
    /// per-iteration `time` is only its default, 0.
    pub fn times(&self) -> Option<Vec<f64>> {
        self.record.summary.time?;
        Some(
            self.record
                .iterations
                .iter()
                .map(|it| it.data.time)
                .collect(),
        )
    }
}

/// A results.json read through the schema, and what had to be made good for it.
pub struct Loaded {
    /// the results.json read (a folder's results.json where a folder was named)
    pub file: PathBuf,
    pub results: ResultsFile,
    /// keys the file lacked and what stands in for them, for people
    pub notes: Vec<String>,
}

impl Loaded {
    pub fn runs(&self) -> Vec<RunData> {
        self.results.runs.iter().map(RunData::of).collect()
    }
}

/// Reads a results.json (or the one in a folder) through the schema.
pub fn load(path: &Path) -> Result<Loaded> {
    let file = if path.is_dir() {
        path.join("results.json")
    } else {
        path.to_path_buf()
    };
    let fail = |key: &str, what: &str| Error::Input(format!("{}: {key}: {what}", file.display()));
    let text = super::read_input(&file)?;
    let mut json: Value = serde_json::from_str(&text).map_err(|e| {
        Error::Input(format!(
            "{}: line {}: not JSON: {e}",
            file.display(),
            e.line()
        ))
    })?;
    let runs = match json.get("runs") {
        None => return Err(fail("runs", "missing")),
        Some(Value::Array(runs)) => runs,
        Some(_) => return Err(fail("runs", "not a list")),
    };
    if runs.is_empty() {
        return Err(fail("runs", "holds no runs"));
    }
    for (i, run) in runs.iter().enumerate() {
        for part in ["configuration", "iterations", "summary"] {
            if run.get(part).is_none() {
                return Err(fail(&format!("runs[{i}].{part}"), "missing"));
            }
        }
    }
    let notes = fill_thesis_gaps(&mut json)
        .into_iter()
        .map(|note| format!("{}: {note}", file.display()))
        .collect();
    let results: ResultsFile = serde_json::from_value(json.clone()).map_err(|e| {
        let (key, what) = locate(&json).unwrap_or_else(|| ("runs".into(), e.to_string()));
        fail(&key, &what)
    })?;
    for (i, run) in results.runs.iter().enumerate() {
        let c = &run.configuration;
        if c.fig_radiuses.is_empty() || c.fig_radiuses.len() != c.fig_positions.len() {
            return Err(fail(
                &format!("runs[{i}].configuration.fig_positions"),
                "must have one [x, y] per radius",
            ));
        }
        if c.cell_num_world_size.contains(&0) {
            return Err(fail(
                &format!("runs[{i}].configuration.cell_num_world_size"),
                "expected [CX, CY] in cells, neither 0",
            ));
        }
    }
    Ok(Loaded {
        file,
        results,
        notes,
    })
}

/// Makes good, in place, what the thesis code's own results.json has otherwise than the schema
/// (jakubwida/MasterThesis Code/Data/results.json): `configuration.version` written as a
/// number, 1.0, becomes the string "1.0"; a summary without `total_time` gets the sum of its
/// iterations' `timers.iteration` (what the thesis code timed per iteration). Returns a note for
/// each kind of gap filled where people should know: the stand-in total.
fn fill_thesis_gaps(json: &mut Value) -> Vec<String> {
    let mut summed = 0;
    let Some(runs) = json.get_mut("runs").and_then(Value::as_array_mut) else {
        return Vec::new();
    };
    let count = runs.len();
    for run in runs.iter_mut() {
        if let Some(version) = run.pointer_mut("/configuration/version") {
            if let Value::Number(n) = version {
                *version = Value::String(n.to_string());
            }
        }
        let iteration_seconds: Option<f64> =
            run.get("iterations").and_then(Value::as_array).map(|its| {
                its.iter()
                    .filter_map(|it| it.pointer("/timers/iteration")?.as_f64())
                    .sum()
            });
        if let (Some(Value::Object(summary)), Some(seconds)) =
            (run.get_mut("summary"), iteration_seconds)
        {
            if !summary.contains_key("total_time") {
                summary.insert("total_time".into(), seconds.into());
                summed += 1;
            }
        }
    }
    let mut notes = Vec::new();
    if summed > 0 {
        notes.push(format!(
            "summary.total_time missing from {summed} of {count} runs (as in the thesis code's \
             Code/Data/results.json): the sum of their iterations' times stands in"
        ));
    }
    notes
}

/// The key to blame, and what is wrong with it, where `json` does not fit [`ResultsFile`].
fn locate(json: &Value) -> Option<(String, String)> {
    if let Some(series) = json.get("series") {
        if let Some(found) = blame::<Option<SeriesSummary>>(series, "series") {
            return Some(found);
        }
    }
    for (i, run) in json.get("runs")?.as_array()?.iter().enumerate() {
        let at = format!("runs[{i}]");
        let found = blame::<Configuration>(&run["configuration"], &format!("{at}.configuration"))
            .or_else(|| match &run["iterations"] {
                Value::Array(its) => its.iter().enumerate().find_map(|(j, it)| {
                    blame::<IterationRecord>(it, &format!("{at}.iterations[{j}]"))
                }),
                other => blame::<Vec<IterationRecord>>(other, &format!("{at}.iterations")),
            })
            .or_else(|| blame::<Summary>(&run["summary"], &format!("{at}.summary")));
        if found.is_some() {
            return found;
        }
    }
    None
}

/// Where `value` (at `path`) fails to read as a T: the key and serde's words, None if it reads.
fn blame<T: DeserializeOwned>(value: &Value, path: &str) -> Option<(String, String)> {
    let error_of = |v: &Value| {
        serde_json::from_value::<T>(v.clone())
            .err()
            .map(|e| e.to_string())
    };
    let message = error_of(value)?;
    Some(blame_in(value, path, &message, &error_of))
}

/// serde names a missing key but not where, and a value of the wrong type but not its key; so
/// the blame is found by changing the document. A missing key is missing from the object (this
/// one or one inside it) where adding it changes the error. Otherwise the key or list item to
/// blame is the one whose removal changes the error (serde stops at the first bad value, and
/// reports absent keys only after reading the rest, so removing any other leaves the error).
fn blame_in(
    value: &Value,
    path: &str,
    message: &str,
    error_of: &dyn Fn(&Value) -> Option<String>,
) -> (String, String) {
    if let Some(key) = message
        .strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next())
    {
        let at = missing_from(value, path, key, message, error_of);
        return (
            at.unwrap_or_else(|| format!("{path}.{key}")),
            "missing".into(),
        );
    }
    let length = |m: &str| m.starts_with("invalid length");
    for (child, at) in children(value, path) {
        let removed = error_of(&without(value, &child));
        if removed.as_deref() != Some(message) {
            let sub = child_value(value, &child);
            // a list of the wrong length: removing an item changes only the length named, or
            // the item is a number; the list is to blame, not the item
            let scalar = !(sub.is_array() || sub.is_object());
            if length(message) && (removed.as_deref().is_some_and(length) || scalar) {
                break;
            }
            let inner = |sub: &Value| error_of(&replaced(value, &child, sub));
            return blame_in(&sub, &at, message, &inner);
        }
    }
    (path.to_string(), message.to_string())
}

fn missing_from(
    value: &Value,
    path: &str,
    key: &str,
    message: &str,
    error_of: &dyn Fn(&Value) -> Option<String>,
) -> Option<String> {
    if let Value::Object(map) = value {
        let mut with = map.clone();
        with.insert(key.to_string(), Value::Null);
        if error_of(&Value::Object(with)).as_deref() != Some(message) {
            return Some(format!("{path}.{key}"));
        }
    }
    children(value, path).into_iter().find_map(|(child, at)| {
        let inner = |sub: &Value| error_of(&replaced(value, &child, sub));
        missing_from(&child_value(value, &child), &at, key, message, &inner)
    })
}

/// A key of an object or an index of a list.
#[derive(Clone)]
enum Child {
    Key(String),
    Index(usize),
}

fn children(value: &Value, path: &str) -> Vec<(Child, String)> {
    match value {
        Value::Object(map) => map
            .keys()
            .map(|k| (Child::Key(k.clone()), format!("{path}.{k}")))
            .collect(),
        Value::Array(items) => (0..items.len())
            .map(|i| (Child::Index(i), format!("{path}[{i}]")))
            .collect(),
        _ => Vec::new(),
    }
}

fn child_value(value: &Value, child: &Child) -> Value {
    match child {
        Child::Key(k) => value[k.as_str()].clone(),
        Child::Index(i) => value[*i].clone(),
    }
}

fn without(value: &Value, child: &Child) -> Value {
    let mut v = value.clone();
    match (child, &mut v) {
        (Child::Key(k), Value::Object(map)) => {
            map.remove(k);
        }
        (Child::Index(i), Value::Array(items)) => {
            items.remove(*i);
        }
        _ => {}
    }
    v
}

fn replaced(value: &Value, child: &Child, sub: &Value) -> Value {
    let mut v = value.clone();
    match child {
        Child::Key(k) => v[k.as_str()] = sub.clone(),
        Child::Index(i) => v[*i] = sub.clone(),
    }
    v
}

/// What makes two runs comparable: the same shape, world, K and T.
#[derive(Clone, Debug, PartialEq)]
struct ConfigKey {
    shape: String,
    disk_count: usize,
    cells: [u32; 2],
    added: u32,
    threshold: f64,
}

impl ConfigKey {
    fn of(run: &RunData) -> ConfigKey {
        let c = &run.record.configuration;
        ConfigKey {
            shape: run.shape.clone(),
            disk_count: run.disk_count(),
            cells: c.cell_num_world_size,
            added: c.added_fig_num,
            threshold: c.voxel_removal_treshold,
        }
    }
}

/// One input file, its short name, its runs and the notes on reading it.
pub struct Input {
    pub label: String,
    pub runs: Vec<RunData>,
    pub notes: Vec<String>,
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
            let loaded = load(path)?;
            Ok(Input {
                label: name.unwrap_or(label),
                runs: loaded.runs(),
                notes: loaded.notes,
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

fn iteration_count(run: &RunData) -> u64 {
    run.record
        .summary
        .iterations
        .unwrap_or(run.record.iterations.len() as u64)
}

/// The packing fraction of `runs` as `polyrsa run` states it for a series
/// (results::SeriesSummary::of): over the saturated packings only, by the same
/// [`Statistics::of`]. None where no run says it is saturated (the thesis code's files never do).
pub fn theta(runs: &[&RunData]) -> Option<Statistics> {
    let saturated: Vec<f64> = runs
        .iter()
        .filter(|r| r.record.summary.saturated == Some(true))
        .map(|r| r.record.summary.density)
        .collect();
    Statistics::of(&saturated)
}

/// "theta (saturated)": mean +- standard error per column (the mean alone from one packing, '-'
/// from none), and the ratio of the means.
fn theta_row(columns: &[(&str, Vec<&RunData>)]) -> Vec<String> {
    let thetas: Vec<Option<Statistics>> = columns.iter().map(|(_, runs)| theta(runs)).collect();
    let mut row = vec!["theta (saturated)".to_string()];
    row.extend(thetas.iter().map(|t| match t {
        Some(Statistics {
            mean, se: Some(se), ..
        }) => format!("{mean:.6} +- {se:.6}"),
        Some(t) => format!("{:.6}", t.mean),
        None => "-".to_string(),
    }));
    for t in &thetas[1..] {
        row.push(match (t, &thetas[0]) {
            (Some(t), Some(first)) if first.mean != 0.0 => format!("{:.3}", t.mean / first.mean),
            _ => String::new(),
        });
    }
    row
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
        for note in &input.notes {
            out.push_str(&format!("    note: {note}\n"));
        }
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
        rows.push(numeric(
            "figures",
            &|r| r.record.summary.fig_num as f64,
            true,
        ));
        rows.push(numeric("density", &|r| r.record.summary.density, true));
        rows.push(theta_row(&columns));
        rows.push(numeric(
            "total time (s)",
            &|r| r.record.summary.total_time,
            true,
        ));
        for (k, stage) in STAGE_NAMES.iter().enumerate() {
            rows.push(numeric(&format!("  {stage} (s)"), &|r| r.stages[k], true));
        }
        rows.push(numeric("iterations", &|r| iteration_count(r) as f64, true));
        let mut saturated = vec!["saturated".to_string()];
        for (_, runs) in &columns {
            let known: Vec<bool> = runs
                .iter()
                .filter_map(|r| r.record.summary.saturated)
                .collect();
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
            .map(|(s, runs)| {
                let seconds = runs.iter().map(|r| r.record.summary.total_time);
                (*s, mean(seconds))
            })
            .collect(),
        points: input
            .runs
            .iter()
            .map(|r| (r.world_side(), r.record.summary.total_time))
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
        let seconds = (t_min / 2.0, t_max * 2.0);
        let ticks = Ticks::log(seconds.0, seconds.1, 10);
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Execution time against world size (cf. thesis figure 4.7)",
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..s_max * 1.05, ticks.log_axis(seconds.0, seconds.1))?;
        chart
            .configure_mesh()
            .x_label_formatter(&|x| tick_label(*x))
            .y_label_formatter(&|y| ticks.label(*y))
            .x_desc("world size (cells per side)")
            .y_desc("time per packing (s, log scale)")
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            // the log axis has its own light lines (Ticks); the linear one a few per label
            .x_max_light_lines(4)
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
            let line = chart.draw_series(LineSeries::new(
                s.means.iter().copied().filter(|p| p.1 > 0.0),
                c.stroke_width(2),
            ))?;
            super::legend_line(line, s.label.as_str(), c);
            chart.draw_series(
                s.means
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&(x, y)| Circle::new((x, y), 4, c.filled())),
            )?;
        }
        super::draw_legend_box(&mut chart, SeriesLabelPosition::UpperLeft)?;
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
                let labels: Vec<String> = bars.iter().map(|(side, _)| tick_label(*side)).collect();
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
                    .y_label_formatter(&|y| tick_label(*y))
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
    // each entry is a 14 px box, 5 px, the name; entries are spread over the width, at 13 px
    // where the names fit side by side and smaller where at 13 px they would overlap
    const SWATCH: i32 = 19;
    let names = STAGE_NAMES.len() as i32;
    let widths_at = |size: f64| {
        STAGE_NAMES
            .iter()
            .map(|name| {
                area.estimate_text_size(name, &TextStyle::from(("sans-serif", size).into_font()))
                    .map(|(w, _)| w as i32)
            })
            .collect::<std::result::Result<Vec<i32>, _>>()
    };
    let mut size = 13.0;
    let mut widths = widths_at(size)?;
    let room = |widths: &[i32]| width - 20 - names * SWATCH - widths.iter().sum::<i32>();
    while size > 8.0 && room(&widths) < (names - 1) * 8 {
        size -= 1.0;
        widths = widths_at(size)?;
    }
    let gap = room(&widths).max(0) / (names - 1);
    let mut x = 10;
    for (k, name) in STAGE_NAMES.iter().enumerate() {
        area.draw(&Rectangle::new(
            [(x, 8), (x + 14, 22)],
            colour::STAGES[k].filled(),
        ))?;
        area.draw(&Text::new(
            *name,
            (x + SWATCH, 8),
            ("sans-serif", size).into_font(),
        ))?;
        x += SWATCH + widths[k] + gap;
    }
    Ok(())
}

/// A whole `polyrsa compare`: the results.json files side by side and, with `plot`, the
/// thesis's figures 4.7-4.9. `CompareRequest { inputs, ..Default::default() }` is the command
/// with no flags.
#[derive(Clone, Debug)]
pub struct CompareRequest {
    /// results.json files (or folders holding one), polyrsa's or the thesis code's; LABEL=FILE
    /// names the input in the table and the legend
    pub inputs: Vec<PathBuf>,
    /// also draw figure 4.7 (time against world size) to this file (.png or .svg) and figures
    /// 4.8/4.9 (stage times and shares) to FILE_stages
    pub plot: Option<PathBuf>,
    /// extra lines for figure 4.7, each LABEL=FILE of a CSV of world size, seconds
    pub series: Vec<String>,
    /// extra rows for figures 4.8/4.9, each LABEL=FILE of a CSV of world size, then seconds of
    /// generation, reject vs existing, split, reject voxels, whole iteration
    pub stages: Vec<String>,
    /// width of the pictures in pixels (300 to 8000)
    pub width: u32,
}

impl Default for CompareRequest {
    fn default() -> Self {
        CompareRequest {
            inputs: Vec::new(),
            plot: None,
            series: Vec::new(),
            stages: Vec::new(),
            width: 900,
        }
    }
}

/// `polyrsa compare`: the table and, with `plot`, the figures drawn.
pub fn compare(args: &CompareRequest) -> Result<(String, Vec<Written>)> {
    if args.plot.is_some() {
        crate::error::check_range("--width", args.width, 300..=8000)?;
    }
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

pub fn command(args: &CompareRequest) -> Result<()> {
    let (text, written) = compare(args)?;
    crate::say!("{}", text.trim_end_matches('\n'));
    for w in written {
        crate::say!("wrote {} ({}x{})", w.path.display(), w.size.0, w.size.1);
    }
    Ok(())
}
