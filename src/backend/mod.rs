//! Backends run the kernels: the CPU emulation (the range functions over rayon) or CUDA. Each
//! implements the kernels' [`Device`](crate::kernel::device::Device) and opens either pipeline
//! of src/pipeline/ on it, in either build of the kernels (`--precision`); the pipelines are
//! written once, over `Device`.

pub mod cpu;
#[cfg(feature = "cuda")]
pub mod cuda;
pub mod lanes;
#[cfg(feature = "cuda")]
mod nvrtc;
pub mod ptx_cache;
#[cfg(feature = "cuda")]
mod staging;

pub use crate::kernel::{
    Figure, Params, Voxel, RSA_CANDIDATE_ACCEPTED, RSA_CANDIDATE_REJECTED_EXISTING,
    RSA_CANDIDATE_REJECTED_NEW, RSA_CANDIDATE_UNDECIDED,
};

#[cfg(not(feature = "cuda"))]
use crate::error::Error;
use crate::error::Result;
use crate::kernel::PrecisionKind;
use crate::pipeline::{Pipeline, PipelineRequest};

/// Send: a series hands each of its workers' backends to a thread of its own (src/series/schedule.rs).
pub trait Backend: Send {
    /// "cpu" or "cuda"
    fn name(&self) -> &'static str;
    /// what runs the kernels, for results.json
    fn device(&self) -> String;
    /// bytes free where the device pipeline keeps its state (the `auto` voxel cap uses half)
    fn free_memory(&self) -> Option<u64>;
    /// The precision `--precision auto` takes here: f64 on the CPU and on GPUs with fast FP64.
    fn auto_precision(&self) -> PrecisionKind;
    /// The pipeline `request` asks for, on this backend.
    fn pipeline(&mut self, request: PipelineRequest) -> Result<Box<dyn Pipeline + '_>>;
    /// For a lane of a shared device (src/backend/lanes.rs): what the lanes of that device
    /// have done so far; None for a device of its own.
    fn lanes(&self) -> Option<LaneCounts> {
        None
    }
}

/// What the lanes of one shared device have done ([`Backend::lanes`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LaneCounts {
    /// batched launches (and scans), and the launches (and scans) they held
    pub batches: u64,
    pub batched: u64,
    /// device operations (calls of the Device interface, a scan being one) the packings asked
    /// for, and those the shared device made for them
    pub asked: u64,
    pub made: u64,
}

/// `--backend` (src/cli.rs gives clap its names and help).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// the GPU if one works, else the CPU emulation (with a warning)
    Auto,
    /// the CPU emulation (all cores, via rayon)
    Cpu,
    /// an NVIDIA GPU through cudarc and NVRTC (`gpu` is taken for it too)
    Cuda,
}

/// The backend for `kind`. `warn` receives the one-line notice when `auto` falls back.
pub fn select(kind: BackendKind, warn: &mut dyn FnMut(&str)) -> Result<Box<dyn Backend>> {
    match kind {
        BackendKind::Cpu => Ok(Box::new(cpu::CpuBackend::new())),
        BackendKind::Cuda => cuda_backend(),
        BackendKind::Auto => match cuda_backend() {
            Ok(backend) => Ok(backend),
            Err(error) => {
                warn(&format!("no usable GPU ({error}); using the CPU emulation"));
                Ok(Box::new(cpu::CpuBackend::new()))
            }
        },
    }
}

#[cfg(feature = "cuda")]
fn cuda_backend() -> Result<Box<dyn Backend>> {
    Ok(Box::new(cuda::CudaBackend::new()?))
}

#[cfg(not(feature = "cuda"))]
fn cuda_backend() -> Result<Box<dyn Backend>> {
    Err(no_cuda())
}

#[cfg(not(feature = "cuda"))]
fn no_cuda() -> Error {
    Error::Failed("this polyrsa was built without the `cuda` feature".to_string())
}

/// `--devices`: which GPUs a series uses, one packing on each at a time.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Devices {
    /// every GPU the driver lists
    All,
    /// these device numbers (one may repeat: two workers share that GPU)
    List(Vec<u32>),
}

/// `--packings-at-once`: how many packings of a series run side by side on each device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AtOnce {
    /// [`auto_at_once`]'s choice
    Auto,
    /// this many (at least 1)
    Count(usize),
}

impl AtOnce {
    /// The packings side by side on each device for a series of `collectors` packings of
    /// `cells` cells on `backend` with `memory` bytes free: the count asked for, or
    /// [`auto_at_once`]'s choice.
    pub fn resolve(self, backend: &dyn Backend, cells: u64, collectors: u64, memory: u64) -> usize {
        match self {
            AtOnce::Count(n) => n.max(1),
            AtOnce::Auto => auto_at_once(backend, cells, collectors, memory),
        }
    }
}

/// A GPU packing of fewer cells than this leaves the card mostly idle: from about 500^2 cells up
/// the time per shape stops falling (H100, default flags: 0.12-0.16 us per shape from 500^2 up,
/// 0.77-0.89 us at 100^2; results/h100-device-pipeline/2026-12-14-h100-final).
const BUSY_CELLS: u64 = 500 * 500;

/// `auto`'s most packings side by side on one GPU: each is driven by a host thread of its own.
const MOST_AUTO_AT_ONCE: usize = 16;

/// `auto` gives each packing side by side at least this much of the device's free memory.
const LEAST_MEMORY_PER_PACKING: u64 = 1 << 30;

/// What `--packings-at-once auto` makes side by side on each device, for a series of
/// `collectors` packings of `cells` cells each on `backend`, with `memory` bytes free there.
/// On the CPU one (its kernels spread one packing over every core); on a GPU enough packings
/// for about [`BUSY_CELLS`] cells in flight, at most [`MOST_AUTO_AT_ONCE`], the host's cores
/// and one per [`LEAST_MEMORY_PER_PACKING`] of free memory, and never more than the series has.
pub fn auto_at_once(backend: &dyn Backend, cells: u64, collectors: u64, memory: u64) -> usize {
    if backend.name() == "cpu" {
        return 1;
    }
    let filling = BUSY_CELLS.div_ceil(cells.max(1));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    let fitting = (memory / LEAST_MEMORY_PER_PACKING).max(1);
    [
        filling,
        MOST_AUTO_AT_ONCE as u64,
        cores,
        fitting,
        collectors.max(1),
    ]
    .into_iter()
    .min()
    .unwrap_or(1) as usize
}

/// The backends a series runs its packings on, one per worker: `backend` itself when one
/// packing runs at a time; else `at_once` lanes of one device (src/backend/lanes.rs), whose
/// packings' launches go together as batched launches: the CPU emulation's, or GPU 0's (or,
/// see [`lanes_wanted`], `at_once` backends of their own). With `devices`, a device per listed
/// GPU (one listed twice is two devices, two streams, on that GPU), each with `at_once` lanes.
pub fn workers(
    backend: Box<dyn Backend>,
    at_once: usize,
    devices: Option<&Devices>,
) -> Result<Vec<Box<dyn Backend>>> {
    let lanes = lanes_wanted(backend.name());
    workers_with(backend, at_once, devices, lanes)
}

/// [`workers`], as lanes or not as `lanes` says (tests of the lanes on every backend).
pub fn workers_with(
    backend: Box<dyn Backend>,
    at_once: usize,
    devices: Option<&Devices>,
    lanes: bool,
) -> Result<Vec<Box<dyn Backend>>> {
    let at_once = at_once.max(1);
    match (backend.name(), devices) {
        ("cpu", None) if at_once == 1 => Ok(vec![backend]),
        ("cpu", None) if lanes => Ok(boxed(lanes::workers(cpu::CpuBackend::new(), at_once))),
        ("cpu", None) => {
            let mut workers = vec![backend];
            workers
                .extend((1..at_once).map(|_| Box::new(cpu::CpuBackend::new()) as Box<dyn Backend>));
            Ok(workers)
        }
        ("cpu", Some(_)) => Err(crate::error::Error::Input(
            "--devices: the packings run on the CPU emulation (--backend cpu, or no usable GPU); \
             --devices lists GPUs (use --packings-at-once N for CPU packings side by side)"
                .into(),
        )),
        (_, None) if at_once == 1 => Ok(vec![backend]),
        (_, devices) => {
            let ordinals = match devices {
                None => vec![0],
                Some(Devices::All) => all_ordinals()?,
                Some(Devices::List(list)) => list.clone(),
            };
            // every device opens its own backend; the one that chose the configuration (GPU
            // 0's) goes only after them: the backends of a GPU share its primary context,
            // which dropping it first would tear down and make again
            let workers = gpu_workers(&ordinals, at_once, lanes);
            drop(backend);
            workers
        }
    }
}

/// Whether packings side by side on a backend named `backend` run as lanes of one device, or
/// each on a backend of its own (a CUDA stream each on a GPU, as before the lanes).
/// `POLYRSA_LANES=1` asks for lanes, `0` for backends of their own; unset, the CPU emulation
/// runs lanes (so that CI tests them) and a GPU runs a stream per packing: lanes are exact on a
/// GPU but slower there (an H200, 10^6 cells of 25^2 worlds 16 at a time: 7.76 s as lanes,
/// 2.55 s a stream each; results/gpu-2026-12-24). One binary can so time both on a GPU.
fn lanes_wanted(backend: &str) -> bool {
    match std::env::var_os("POLYRSA_LANES") {
        Some(value) => value != "0",
        None => backend == "cpu",
    }
}

fn boxed<B: Backend + 'static>(workers: Vec<B>) -> Vec<Box<dyn Backend>> {
    workers
        .into_iter()
        .map(|w| Box::new(w) as Box<dyn Backend>)
        .collect()
}

#[cfg(feature = "cuda")]
fn all_ordinals() -> Result<Vec<u32>> {
    Ok((0..cuda::device_count()?).collect())
}

#[cfg(not(feature = "cuda"))]
fn all_ordinals() -> Result<Vec<u32>> {
    Err(no_cuda())
}

/// `at_once` workers per GPU of `ordinals`: the backend itself, or lanes of it (`lanes`; else
/// `at_once` backends of the GPU).
#[cfg(feature = "cuda")]
fn gpu_workers(ordinals: &[u32], at_once: usize, lanes: bool) -> Result<Vec<Box<dyn Backend>>> {
    let mut workers = Vec::new();
    for &ordinal in ordinals {
        if at_once > 1 && lanes {
            let backend = cuda::CudaBackend::on_device(ordinal)?;
            workers.extend(boxed(lanes::workers(backend, at_once)));
            continue;
        }
        for _ in 0..at_once {
            workers.push(Box::new(cuda::CudaBackend::on_device(ordinal)?) as Box<dyn Backend>);
        }
    }
    Ok(workers)
}

#[cfg(not(feature = "cuda"))]
fn gpu_workers(_ordinals: &[u32], _at_once: usize, _lanes: bool) -> Result<Vec<Box<dyn Backend>>> {
    Err(no_cuda())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A backend that only has a name, for `auto_at_once`'s rule.
    struct Named(&'static str);

    impl Backend for Named {
        fn name(&self) -> &'static str {
            self.0
        }
        fn device(&self) -> String {
            self.0.into()
        }
        fn free_memory(&self) -> Option<u64> {
            None
        }
        fn auto_precision(&self) -> PrecisionKind {
            PrecisionKind::F64
        }
        fn pipeline(&mut self, _request: PipelineRequest) -> Result<Box<dyn Pipeline + '_>> {
            Err(crate::error::Error::Failed("no pipelines here".into()))
        }
    }

    #[test]
    fn auto_at_once_fills_a_gpu_with_small_worlds_within_memory_cores_and_the_series() {
        let gpu = Named("cuda");
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let most = cores.min(MOST_AUTO_AT_ONCE);
        let plenty = 80 << 30;
        // 100^2 cells: 25 would fill the card, within 16 and the host's cores
        assert_eq!(auto_at_once(&gpu, 100 * 100, 1000, plenty), most.min(25));
        // a big world is one at a time; so is a series of one, or 1 GiB free
        assert_eq!(auto_at_once(&gpu, 1000 * 1000, 1000, plenty), 1);
        assert_eq!(auto_at_once(&gpu, 100 * 100, 1, plenty), 1);
        assert_eq!(auto_at_once(&gpu, 100 * 100, 1000, 1 << 30), 1);
        // 250^2: 4 fill it; 3 GiB free hold 3; a series of 2 has 2
        assert_eq!(auto_at_once(&gpu, 250 * 250, 1000, plenty), most.min(4));
        assert_eq!(auto_at_once(&gpu, 250 * 250, 1000, 3 << 30), most.min(3));
        assert_eq!(auto_at_once(&gpu, 250 * 250, 2, plenty), most.min(2));
        // the CPU spreads one packing over its cores
        assert_eq!(auto_at_once(&Named("cpu"), 10 * 10, 1000, plenty), 1);
    }
}
