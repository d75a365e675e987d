//! polyrsa._polyrsa: the few entry points the Python package (python/polyrsa/__init__.py) is
//! built on. Each takes plain values, runs polyrsa's own library code (the CLI's typed requests:
//! the same arguments make the same packing, bit for bit) with the GIL released, and returns
//! numpy arrays and results.json's text. Errors: bad input raises ValueError with the CLI's
//! message, a device or file failure RuntimeError, Ctrl-C KeyboardInterrupt (the packing stops
//! within about a second; with `out` its state is saved for `--resume`).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use polyrsa::backend::{self, BackendKind};
use polyrsa::engine::{self, StopReason};
use polyrsa::formats::PackingFormat;
use polyrsa::kernel::PrecisionKind;
use polyrsa::pipeline::PipelineKind;
use polyrsa::results::{self, RunRecord};
use polyrsa::series::{self, End, FreshSeries, Limits, Options, SeriesRequest, Start};
use polyrsa::shape::{Disk, Shape};
use polyrsa::{Boundary, Figure};

/// polyrsa's error as the Python exception a user of the CLI would expect.
fn to_python(error: polyrsa::Error) -> PyErr {
    match &error {
        polyrsa::Error::Stopped => PyKeyboardInterrupt::new_err(error.to_string()),
        _ if error.exit_code() == 2 => PyValueError::new_err(error.to_string()),
        _ => PyRuntimeError::new_err(error.to_string()),
    }
}

/// Runs `work` on a thread of its own with the GIL released, looking for Ctrl-C every 0.1 s:
/// then `interrupt` is set (the packing stops within about a second, saving its state where it
/// has a folder), the work is waited for, and KeyboardInterrupt is raised.
fn without_gil<T: Send + 'static>(
    py: Python<'_>,
    work: impl FnOnce(Arc<AtomicBool>) -> polyrsa::Result<T> + Send + 'static,
) -> PyResult<T> {
    let interrupt = Arc::new(AtomicBool::new(false));
    let (sender, receiver) = mpsc::channel();
    // (a Receiver may be used from one thread at a time: the lock lets the wait move off the GIL)
    let receiver = std::sync::Mutex::new(receiver);
    let flag = interrupt.clone();
    let worker = std::thread::spawn(move || {
        let _ = sender.send(work(flag));
    });
    loop {
        let waited = py.detach(|| {
            let receiver = receiver.lock().unwrap_or_else(|e| e.into_inner());
            receiver.recv_timeout(Duration::from_millis(100))
        });
        match waited {
            Ok(result) => {
                let _ = worker.join();
                return result.map_err(to_python);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if let Err(signal) = py.check_signals() {
                    interrupt.store(true, Ordering::SeqCst);
                    py.detach(|| {
                        let receiver = receiver.lock().unwrap_or_else(|e| e.into_inner());
                        let _ = receiver.recv();
                    });
                    let _ = worker.join();
                    return Err(signal);
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let _ = worker.join();
                return Err(PyRuntimeError::new_err("polyrsa's worker thread panicked"));
            }
        }
    }
}

fn backend_kind(name: &str) -> PyResult<BackendKind> {
    match name {
        "auto" => Ok(BackendKind::Auto),
        "cpu" => Ok(BackendKind::Cpu),
        "cuda" | "gpu" => Ok(BackendKind::Cuda),
        other => Err(PyValueError::new_err(format!(
            "backend: {other:?} is not one of auto, cpu, cuda"
        ))),
    }
}

fn pipeline_kind(name: &str) -> PyResult<PipelineKind> {
    match name {
        "device" => Ok(PipelineKind::Device),
        "thesis" => Ok(PipelineKind::Thesis),
        other => Err(PyValueError::new_err(format!(
            "pipeline: {other:?} is not one of device, thesis"
        ))),
    }
}

fn precision_kind(name: Option<&str>) -> PyResult<Option<PrecisionKind>> {
    match name {
        None | Some("auto") => Ok(None),
        Some("f64") => Ok(Some(PrecisionKind::F64)),
        Some("f32") => Ok(Some(PrecisionKind::F32)),
        Some(other) => Err(PyValueError::new_err(format!(
            "precision: {other:?} is not one of auto, f64, f32"
        ))),
    }
}

fn boundary_kind(name: &str) -> PyResult<Boundary> {
    Boundary::ALL
        .into_iter()
        .find(|b| b.name() == name)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "boundary: {name:?} is not one of periodic, free, wall"
            ))
        })
}

/// Packing formats by name ("csv", "npy", "xyz", "gsd"), as `--packing-format` takes them.
fn formats_of(names: Vec<String>, what: &str) -> PyResult<Vec<PackingFormat>> {
    let formats = names
        .iter()
        .map(|name| {
            PackingFormat::from_name(name).ok_or_else(|| {
                PyValueError::new_err(format!("{what}: {name:?} is not one of csv, npy, xyz, gsd"))
            })
        })
        .collect::<PyResult<Vec<_>>>()?;
    polyrsa::formats::normalise(&formats).map_err(|_| {
        PyValueError::new_err(format!("{what}: name at least one of csv, npy, xyz, gsd"))
    })
}

/// The shape: a builtin name, the CLI's --polydisk string, or a list of (x, y, r) disks.
fn shape_of(name: Option<String>, polydisk: Option<&Bound<'_, PyAny>>) -> PyResult<Shape> {
    let shape = match (name, polydisk) {
        (Some(_), Some(_)) => {
            return Err(PyValueError::new_err("give shape or polydisk, not both"))
        }
        (_, Some(polydisk)) => match polydisk.extract::<String>() {
            Ok(attributes) => Shape::from_rsa3d(&attributes),
            Err(_) => {
                let disks: Vec<(f64, f64, f64)> = polydisk.extract().map_err(|_| {
                    PyValueError::new_err(
                        "polydisk: expected the CLI's string (\"2 xy -0.5 0 1 0.5 0 1\") or a \
                         list of (x, y, r)",
                    )
                })?;
                Shape::new(
                    disks
                        .into_iter()
                        .map(|(x, y, r)| Disk { x, y, r })
                        .collect(),
                )
            }
        },
        (name, None) => Shape::builtin(name.as_deref().unwrap_or("dimer_x05")),
    };
    shape.map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The columns of a packing, as numpy arrays that own them.
type Columns<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

fn columns<'py>(py: Python<'py>, figures: &[Figure], times: Vec<f64>) -> Columns<'py> {
    let x = figures.iter().map(|f| f.x).collect::<Vec<_>>();
    let y = figures.iter().map(|f| f.y).collect::<Vec<_>>();
    let angle = figures.iter().map(|f| f.angle).collect::<Vec<_>>();
    (
        PyArray1::from_vec(py, x),
        PyArray1::from_vec(py, y),
        PyArray1::from_vec(py, angle),
        PyArray1::from_vec(py, times),
    )
}

fn json_of(record: &RunRecord) -> PyResult<String> {
    serde_json::to_string(record).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// One packing: (x, y, angle, time, the run's results.json record as text). Without `out` it
/// runs in memory ([`engine::run`], with the configuration `polyrsa run` makes of the same
/// flags); with `out` it runs as `polyrsa run --out OUT` does (files, a state file while it
/// runs, `--resume` after an interruption) and the packing is read back from its files.
#[pyfunction]
#[pyo3(signature = (shape, polydisk, world, seed, backend, pipeline, precision, added, threshold, voxel_cap, max_seconds, max_iterations, out, force, packing_formats, boundary))]
#[allow(clippy::too_many_arguments)]
fn pack<'py>(
    py: Python<'py>,
    shape: Option<String>,
    polydisk: Option<&Bound<'py, PyAny>>,
    world: (u32, u32),
    seed: u64,
    backend: &str,
    pipeline: &str,
    precision: Option<&str>,
    added: Option<u32>,
    threshold: Option<f64>,
    voxel_cap: Option<u64>,
    max_seconds: Option<f64>,
    max_iterations: Option<u64>,
    out: Option<PathBuf>,
    force: bool,
    packing_formats: Vec<String>,
    boundary: &str,
) -> PyResult<(Columns<'py>, String)> {
    let packing_formats = formats_of(packing_formats, "packing_format")?;
    if out.is_none() && packing_formats != polyrsa::formats::csv_only() {
        return Err(PyValueError::new_err(
            "packing_format: the files need a folder: give out=, or use Packing.save",
        ));
    }
    let fresh = FreshSeries {
        packing_formats,
        shape: shape_of(shape, polydisk)?,
        world,
        boundary: boundary_kind(boundary)?,
        added,
        threshold,
        voxel_cap,
        seed,
        pipeline: pipeline_kind(pipeline)?,
        precision: precision_kind(precision)?,
        collectors: 1,
        out: out.clone().unwrap_or_default(),
        force,
        replace_finished: false,
        ..FreshSeries::default()
    };
    let limits = Limits {
        max_iterations,
        max_seconds,
        voxel_cap: None,
    };
    let kind = backend_kind(backend)?;
    match out {
        None => {
            let (outcome, record) = without_gil(py, move |interrupt| {
                let mut backend = backend::select(kind, &mut |w| polyrsa::tell!("warning: {w}"))?;
                let memory = backend.free_memory().unwrap_or(1 << 30);
                let config = fresh.config(backend.as_ref(), limits, memory);
                config.validate()?;
                let outcome =
                    engine::run(&config, backend.as_mut(), Some(&interrupt), &mut |_| {})?;
                if outcome.stop == StopReason::Interrupted {
                    return Err(polyrsa::Error::Stopped);
                }
                let record = RunRecord::new(&config, &outcome);
                Ok((outcome, record))
            })?;
            let json = json_of(&record)?;
            Ok((columns(py, &outcome.figures, outcome.times), json))
        }
        Some(dir) => {
            let request = SeriesRequest {
                start: Start::Fresh(fresh),
                backend: Some(kind),
                limits,
                options: run_options(),
                ..SeriesRequest::default()
            };
            let folder = dir.clone();
            let end = without_gil(py, move |interrupt| series::run(&request, &interrupt))?;
            if matches!(end, Some(End::Interrupted)) {
                return Err(PyKeyboardInterrupt::new_err(format!(
                    "interrupted: the state is saved in {}; continue with polyrsa.resume or \
                     polyrsa run --resume {}",
                    folder.display(),
                    folder.display()
                )));
            }
            let mut packings = read(py, dir)?;
            packings
                .pop()
                .map(|(_, columns, json)| (columns, json))
                .ok_or_else(|| PyRuntimeError::new_err("the run wrote no packing"))
        }
    }
}

/// How a series run from Python reports: no lines on stderr (Python has the packings), the
/// CLI's checkpoints.
fn run_options() -> Options {
    Options {
        quiet: true,
        silent: true,
        checkpoint_seconds: Some(series::DEFAULT_CHECKPOINT_SECONDS),
        ..Options::default()
    }
}

/// Every packing of a folder `polyrsa run` wrote: (its seed, or None in the thesis's files;
/// columns; its results.json record as text).
#[pyfunction]
fn read(py: Python<'_>, dir: PathBuf) -> PyResult<Vec<(Option<u64>, Columns<'_>, String)>> {
    let results_path = dir.join("results.json");
    let file = results::read_results(&results_path).map_err(to_python)?;
    let mut packings = Vec::new();
    for (index, run) in file.runs.iter().enumerate() {
        let path = results::packing_path(&dir, &file, index);
        let rows = results::read_packing_rows(&path).map_err(to_python)?;
        let times = rows.times.unwrap_or_default();
        packings.push((
            run.configuration.seed,
            columns(py, &rows.figures, times),
            json_of(run)?,
        ));
    }
    Ok(packings)
}

/// Continues the interrupted (or limit-stopped) series in `dir`, as `polyrsa run --resume DIR`.
#[pyfunction]
#[pyo3(signature = (dir, backend=None))]
fn resume(py: Python<'_>, dir: PathBuf, backend: Option<&str>) -> PyResult<bool> {
    let request = SeriesRequest {
        start: Start::Resume(dir),
        backend: backend.map(backend_kind).transpose()?,
        options: run_options(),
        ..SeriesRequest::default()
    };
    let end = without_gil(py, move |interrupt| series::run(&request, &interrupt))?;
    match end {
        Some(End::Interrupted) => Err(PyKeyboardInterrupt::new_err("interrupted again")),
        _ => Ok(true),
    }
}

/// `polyrsa analyze`'s numbers (analysis.json) for run folders, as JSON text, with the curves
/// (g_r, theta_t) as columns in place of their CSV files' names.
#[pyfunction]
#[pyo3(signature = (dirs, r_max=5.0, bins_per_diameter=50, points_per_decade=20))]
fn analyze(
    py: Python<'_>,
    dirs: Vec<PathBuf>,
    r_max: f64,
    bins_per_diameter: u32,
    points_per_decade: u32,
) -> PyResult<String> {
    without_gil(py, move |_| {
        polyrsa::error::check_range("bins_per_diameter", bins_per_diameter, 1..=10000)?;
        polyrsa::error::check_range("points_per_decade", points_per_decade, 2..=1000)?;
        let pool = polyrsa::analyze::load(&dirs)?;
        let analysis =
            polyrsa::analyze::analyze(&pool, r_max, bins_per_diameter, points_per_decade)?;
        // analysis.json names the CSV files of the curves; here they come as columns
        let mut file = serde_json::to_value(&analysis.file)
            .map_err(|e| polyrsa::Error::Failed(format!("analysis: {e}")))?;
        let pairs = &analysis.pairs;
        let r: Vec<f64> = (0..pairs.g.len()).map(|bin| pairs.r(bin)).collect();
        let r_over_diameter: Vec<f64> = r.iter().map(|r| r / analysis.diameter).collect();
        file["g_r"] = serde_json::json!({
            "r": r,
            "r_over_diameter": r_over_diameter,
            "g": pairs.g,
            "orientation": pairs.orientation,
        });
        if file["density_profile"].is_string() {
            let profile = &analysis.profile;
            file["density_profile"] = serde_json::json!({
                "distance_from": profile.iter().map(|b| b.from).collect::<Vec<_>>(),
                "distance_to": profile.iter().map(|b| b.to).collect::<Vec<_>>(),
                "theta_mean": profile.iter().map(|b| b.theta.mean).collect::<Vec<_>>(),
                "theta_se": profile.iter().map(|b| b.theta.se).collect::<Vec<_>>(),
            });
        }
        let curve = &analysis.curve;
        file["theta_t"] = serde_json::json!({
            "t": curve.iter().map(|p| p.t).collect::<Vec<_>>(),
            "theta_mean": curve.iter().map(|p| p.theta.mean).collect::<Vec<_>>(),
            "theta_se": curve.iter().map(|p| p.theta.se).collect::<Vec<_>>(),
        });
        Ok(file.to_string())
    })
}

/// Writes a packing's columns into folder `dir` as `polyrsa run` does: packing.FORMAT for each of
/// `formats` (gsd and xyz take the box and the shape from `record`, its results.json record as
/// text) and results.json. Refuses a folder that holds a packing or results.json already.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn save(
    dir: PathBuf,
    x: &Bound<'_, PyArray1<f64>>,
    y: &Bound<'_, PyArray1<f64>>,
    angle: &Bound<'_, PyArray1<f64>>,
    time: &Bound<'_, PyArray1<f64>>,
    record: &str,
    formats: Vec<String>,
) -> PyResult<()> {
    let formats = formats_of(formats, "format")?;
    let (x, y, angle, time) = (x.to_vec()?, y.to_vec()?, angle.to_vec()?, time.to_vec()?);
    if x.len() != y.len() || x.len() != angle.len() || x.len() != time.len() {
        return Err(PyValueError::new_err(
            "x, y, angle and time must have the same length",
        ));
    }
    let run: RunRecord = serde_json::from_str(record)
        .map_err(|e| PyValueError::new_err(format!("results: not a run's record ({e})")))?;
    let geometry = results::recorded_geometry(&run, "results").map_err(to_python)?;
    let figures: Vec<Figure> = (0..x.len())
        .map(|i| Figure {
            x: x[i],
            y: y[i],
            angle: angle[i],
        })
        .collect();
    std::fs::create_dir_all(&dir)
        .map_err(|e| PyValueError::new_err(format!("{}: {e}", dir.display())))?;
    let paths: Vec<PathBuf> = formats
        .iter()
        .map(|f| dir.join(format!("packing.{}", f.name())))
        .chain([dir.join("results.json")])
        .collect();
    if let Some(taken) = paths.iter().find(|p| p.exists()) {
        return Err(PyValueError::new_err(format!(
            "{}: holds a packing already ({}); choose another folder",
            dir.display(),
            taken.display()
        )));
    }
    for (format, path) in formats.iter().zip(&paths) {
        polyrsa::formats::write(path, *format, &figures, Some(&time), &geometry)
            .map_err(to_python)?;
    }
    let file = results::ResultsFile {
        runs: vec![run],
        series: None,
    };
    results::write_results(&dir.join("results.json"), &file).map_err(to_python)
}

/// Accuracy mode's rule (`run --until-se`), as the series applies it: at least
/// UntilSe::LEAST saturated packings in seed order, and the standard error of their theta (as
/// results.json computes it) at most `target`.
#[pyfunction]
fn until_se_met(densities: Vec<f64>, target: f64) -> bool {
    densities.len() as u64 >= polyrsa::state::UntilSe::LEAST
        && results::Statistics::of(&densities)
            .and_then(|s| s.se)
            .is_some_and(|se| se <= target)
}

#[pymodule]
fn _polyrsa(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(pack, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(resume, m)?)?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(save, m)?)?;
    m.add_function(wrap_pyfunction!(until_se_met, m)?)?;
    m.add("UNTIL_SE_LEAST", polyrsa::state::UntilSe::LEAST)?;
    m.add(
        "UNTIL_SE_UPPER_BOUND",
        polyrsa::state::UntilSe::DEFAULT_UPPER_BOUND,
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("BUILTIN_SHAPES", Shape::builtin_names().to_vec())?;
    Ok(())
}
