//! Backends run the kernels: the CPU emulation (the range functions over rayon) or CUDA. Each
//! implements the kernels' [`Device`](crate::kernel::device::Device) and opens either pipeline
//! of src/pipeline/ on it, in either build of the kernels (`--precision`); the pipelines are
//! written once, over `Device`.

pub mod cpu;
#[cfg(feature = "cuda")]
pub mod cuda;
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

/// The backends a series runs its packings on, one per worker: `backend` itself, and beside
/// it, with the CPU backend, `cpu_at_once - 1` more CPU backends; with the CUDA backend and
/// `devices`, one CUDA backend per listed device instead.
pub fn workers(
    backend: Box<dyn Backend>,
    cpu_at_once: usize,
    devices: Option<&Devices>,
) -> Result<Vec<Box<dyn Backend>>> {
    match (backend.name(), devices) {
        ("cpu", None) => {
            let mut workers = vec![backend];
            for _ in 1..cpu_at_once.max(1) {
                workers.push(Box::new(cpu::CpuBackend::new()) as Box<dyn Backend>);
            }
            Ok(workers)
        }
        ("cpu", Some(_)) => Err(crate::error::Error::Input(
            "--devices: the packings run on the CPU emulation (--backend cpu, or no usable GPU); \
             --devices lists GPUs (use --packings-at-once N for CPU packings side by side)"
                .into(),
        )),
        (_, None) => Ok(vec![backend]),
        (_, Some(devices)) => {
            // every worker opens its own backend; the one that chose the configuration (device
            // 0's) goes only after them: the backends of a device share its primary context,
            // which dropping it first would tear down and make again
            let workers = gpu_workers(devices);
            drop(backend);
            workers
        }
    }
}

#[cfg(feature = "cuda")]
fn gpu_workers(devices: &Devices) -> Result<Vec<Box<dyn Backend>>> {
    let ordinals = match devices {
        Devices::All => (0..cuda::device_count()?).collect(),
        Devices::List(list) => list.clone(),
    };
    ordinals
        .into_iter()
        .map(|ordinal| Ok(Box::new(cuda::CudaBackend::on_device(ordinal)?) as Box<dyn Backend>))
        .collect()
}

#[cfg(not(feature = "cuda"))]
fn gpu_workers(_devices: &Devices) -> Result<Vec<Box<dyn Backend>>> {
    Err(no_cuda())
}
