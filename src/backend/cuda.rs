//! The GPU backend: the kernels of kernels/stages.cu compiled by NVRTC for the device's own
//! compute capability (FMA contraction off, so results match the host build bit for bit; the PTX
//! is cached on disk, src/backend/ptx_cache.rs), loaded by name from the kernel table and
//! launched through cudarc in RSA_BLOCK_SIZE-thread blocks. Both pipelines run here as they run
//! on the CPU: this file only implements [`Device`] (and opens the CUDA driver and NVRTC); its
//! scan, a tiled one of several launches, is in cuda/scan.rs.

use std::ffi::c_void;
use std::marker::PhantomData;
use std::sync::{Arc, Mutex, MutexGuard};

use super::nvrtc::{cached_kernels, NVRTC_MISSING};
pub use super::nvrtc::{
    compile_kernels, compile_kernels_with, nvrtc_present, Build, EXTRA_DEFINES,
};
use super::staging::Staging;
use super::Backend;
use crate::error::{Error, Result};
use crate::kernel::device::{self as table, Device, Element, RawBatch, RawLaunch, Stop, MARKS};
use crate::kernel::{PrecisionKind, RSA_BLOCK_SIZE, SCAN_KERNELS};
use crate::pipeline::{self, Pipeline, PipelineRequest};
use cudarc::driver::sys::CUevent_flags;
use cudarc::driver::{
    CudaContext, CudaEvent, CudaFunction, CudaSlice, CudaStream, DevicePtr, LaunchConfig,
};

mod scan;

pub(super) fn driver_error(what: &str) -> impl Fn(cudarc::driver::DriverError) -> Error + '_ {
    move |e| Error::device(format!("CUDA {what}"), e)
}

/// Bytes of freed GPU memory the stream-ordered allocator keeps for the next allocations.
/// Its default keeps none: every wait for the stream hands freed buffers back to the driver, and
/// the next buffer that grows (the voxels after a split, the stage C arrays of a larger batch)
/// maps fresh memory. A small bound next to the half of the free memory the `auto` cap leaves.
const POOL_KEPT: u64 = 1 << 30;

/// Makes the device's default memory pool keep up to `bytes` of freed memory.
fn keep_freed_memory(context: &CudaContext, bytes: u64) -> Result<()> {
    use cudarc::driver::sys;
    let mut pool: sys::CUmemoryPool = std::ptr::null_mut();
    let mut threshold = bytes;
    // SAFETY: `pool` and `threshold` outlive the calls; the attribute's value is a u64.
    unsafe {
        sys::cuDeviceGetDefaultMemPool(&mut pool, context.cu_device())
            .result()
            .map_err(driver_error("memory pool"))?;
        sys::cuMemPoolSetAttribute(
            pool,
            sys::CUmemPool_attribute::CU_MEMPOOL_ATTR_RELEASE_THRESHOLD,
            (&mut threshold as *mut u64).cast(),
        )
        .result()
        .map_err(driver_error("memory pool"))
    }
}

pub struct CudaBackend {
    device_name: String,
    context: Arc<CudaContext>,
    stream: Arc<CudaStream>,
    arch: &'static str,
    /// the compute capability, for `--precision auto`
    capability: (u32, u32),
    /// each build's kernels, compiled (or read from the cache) when a pipeline first needs them
    loaded: Vec<Arc<Kernels>>,
    /// the page-locked staging memory of every pipeline of this backend: kept from packing to
    /// packing of a series or a bench, so that the memory is locked (and the ski-rental rule's
    /// pageable copies counted) once, not in every packing; where the host refused to lock
    /// memory, the backend's copies stay pageable from then on
    staging: Arc<Mutex<Staging>>,
}

/// One build's kernels: those of the kernel table (in its order), their batched forms, and the
/// scan.
struct Kernels {
    build: Build,
    table: Vec<CudaFunction>,
    batch: Vec<CudaFunction>,
    scan_tiles: CudaFunction,
    scan_add: CudaFunction,
    batch_scan_tiles: CudaFunction,
    batch_scan_add: CudaFunction,
}

/// How many CUDA devices the driver lists (0 when the libraries are missing).
pub fn device_count() -> Result<u32> {
    // SAFETY: only tries to dlopen the libraries.
    if !unsafe { cudarc::driver::sys::is_culib_present() } {
        return Err(Error::Failed(
            "the NVIDIA driver library libcuda.so was not found".into(),
        ));
    }
    Ok(CudaContext::device_count()
        .map_err(driver_error("driver"))?
        .max(0) as u32)
}

impl CudaBackend {
    /// Opens device 0 (the kernels are loaded when a pipeline first needs them).
    pub fn new() -> Result<Self> {
        CudaBackend::on_device(0)
    }

    /// Opens device `ordinal`; the kernels are loaded when a pipeline first needs them. Every
    /// missing piece is an error that names it, never a panic.
    pub fn on_device(ordinal: u32) -> Result<Self> {
        // SAFETY: only tries to dlopen the libraries.
        if !unsafe { cudarc::driver::sys::is_culib_present() } {
            return Err(Error::Failed(
                "the NVIDIA driver library libcuda.so was not found".into(),
            ));
        }
        if !nvrtc_present() {
            return Err(Error::Failed(NVRTC_MISSING.into()));
        }
        let count = CudaContext::device_count().map_err(driver_error("driver"))?;
        if count < 1 {
            return Err(Error::Failed("no CUDA device is present".into()));
        }
        if ordinal as i32 >= count {
            return Err(Error::Input(format!(
                "--devices: there is no GPU {ordinal}; this machine has {count} (0 to {})",
                count - 1
            )));
        }
        crate::trace("CUDA driver and NVRTC found");
        let context = CudaContext::new(ordinal as usize).map_err(driver_error("context"))?;
        crate::trace("CUDA context");
        // One stream per backend, used in order: the per-buffer events cudarc records for
        // cross-stream safety would only add cost to every launch.
        // SAFETY: a backend's buffers are used on its own stream only.
        unsafe { context.disable_event_tracking() };
        if context.has_async_alloc() {
            keep_freed_memory(&context, POOL_KEPT)?;
        }
        let device_name = context.name().map_err(driver_error("device query"))?;
        let (major, minor) = context
            .compute_capability()
            .map_err(driver_error("device query"))?;
        let arch: &'static str = Box::leak(format!("compute_{major}{minor}").into_boxed_str());
        Ok(CudaBackend {
            device_name: format!("{device_name} (sm_{major}{minor}, device {ordinal})"),
            // a stream of its own, not the legacy default stream: the packings of several
            // backends on one GPU (--packings-at-once, --devices 0,0) then run side by side
            // instead of each waiting for the others' launches
            stream: context.new_stream().map_err(driver_error("stream"))?,
            context,
            arch,
            capability: (major as u32, minor as u32),
            loaded: Vec::new(),
            staging: Arc::new(Mutex::new(Staging::new())),
        })
    }

    /// Makes the kernels of `build` ready (NVRTC or the cache, then the module load), each
    /// looked up by its name.
    fn load(&mut self, build: Build) -> Result<()> {
        if self.loaded.iter().any(|k| k.build == build) {
            return Ok(());
        }
        let ptx = cached_kernels(self.arch, build)?;
        crate::trace("kernels read or compiled");
        let module = self
            .context
            .load_module(ptx)
            .map_err(driver_error("module load"))?;
        let function = |name: &str| {
            module
                .load_function(name)
                .map_err(|e| Error::device(format!("CUDA kernel lookup of {name}"), e))
        };
        let table = table::ALL
            .iter()
            .map(|kernel| function(kernel.name))
            .collect::<Result<Vec<_>>>()?;
        let batch = table::ALL
            .iter()
            .map(|kernel| function(kernel.batch_name))
            .collect::<Result<Vec<_>>>()?;
        self.loaded.push(Arc::new(Kernels {
            build,
            table,
            batch,
            scan_tiles: function(SCAN_KERNELS[0])?,
            scan_add: function(SCAN_KERNELS[1])?,
            batch_scan_tiles: function(SCAN_KERNELS[2])?,
            batch_scan_add: function(SCAN_KERNELS[3])?,
        }));
        crate::trace("kernels loaded");
        Ok(())
    }
}

impl Backend for CudaBackend {
    fn name(&self) -> &'static str {
        "cuda"
    }

    fn device(&self) -> String {
        self.device_name.clone()
    }

    fn free_memory(&self) -> Option<u64> {
        self.stream.context().bind_to_thread().ok()?;
        cudarc::driver::result::mem_get_info()
            .ok()
            .map(|(free, _total)| free as u64)
    }

    fn auto_precision(&self) -> PrecisionKind {
        PrecisionKind::for_compute_capability(self.capability.0, self.capability.1)
    }

    fn pipeline(&mut self, request: PipelineRequest) -> Result<Box<dyn Pipeline + '_>> {
        let build = Build::new(request.precision, request.constants.disk_count);
        self.load(build)?;
        let device = CudaDevice::new(self, build)?;
        pipeline::on_device(device, request)
    }
}

impl super::lanes::LaneHost for CudaBackend {
    type Device = CudaDevice;
    type Build = Build;

    fn build(&self, request: &PipelineRequest) -> Build {
        Build::new(request.precision, request.constants.disk_count)
    }

    fn device_for(&mut self, request: &PipelineRequest) -> Result<CudaDevice> {
        let build = self.build(request);
        self.load(build)?;
        CudaDevice::new(self, build)
    }
}

/// `data` as its bytes.
pub(super) fn bytes<T: Element>(data: &[T]) -> &[u8] {
    // SAFETY: T is plain data without padding (Element).
    unsafe { std::slice::from_raw_parts(data.as_ptr().cast(), std::mem::size_of_val(data)) }
}

pub(super) fn bytes_mut<T: Element>(data: &mut [T]) -> &mut [u8] {
    // SAFETY: T is plain data of which any bytes are a value (Element).
    unsafe { std::slice::from_raw_parts_mut(data.as_mut_ptr().cast(), std::mem::size_of_val(data)) }
}

/// `len` elements of `T` in GPU memory, held as bytes (the kernels see the address).
pub struct GpuBuffer<T> {
    bytes: CudaSlice<u8>,
    len: usize,
    element: PhantomData<T>,
}

impl<T: Element> GpuBuffer<T> {
    pub(super) fn bytes(&self, first: usize, len: usize) -> cudarc::driver::CudaView<'_, u8> {
        let size = std::mem::size_of::<T>();
        self.bytes.slice(first * size..(first + len) * size)
    }

    pub(super) fn bytes_mut(
        &mut self,
        first: usize,
        len: usize,
    ) -> cudarc::driver::CudaViewMut<'_, u8> {
        let size = std::mem::size_of::<T>();
        self.bytes.slice_mut(first * size..(first + len) * size)
    }
}

/// One GPU as a [`Device`], with one build's kernels: everything goes in order on the backend's
/// stream, and only downloads and counter reads wait for it. It owns its handles (not a borrow
/// of the backend), so that the lanes of a series may share it across threads.
pub struct CudaDevice {
    stream: Arc<CudaStream>,
    kernels: Arc<Kernels>,
    /// the tile totals of each level of the scan (alone or batched), kept between scans
    scan_levels: Vec<GpuBuffer<u32>>,
    /// the pipeline's stage boundaries, recorded on the stream: timing a stage does not stop
    /// the GPU
    marks: Vec<CudaEvent>,
    /// the backend's: its devices share its one stream, whose copies run one at a time
    /// anyway, so the lock takes no parallelism away
    staging: Arc<Mutex<Staging>>,
    /// a batched launch's entries, Params and arguments (8-byte words: C's alignment of them)
    batch_blob: GpuBuffer<u64>,
    /// checked before each launch (a GPU's launches take milliseconds: none is cut short)
    stop: Stop,
}

impl CudaDevice {
    fn new(backend: &CudaBackend, build: Build) -> Result<Self> {
        let kernels = backend
            .loaded
            .iter()
            .find(|k| k.build == build)
            .cloned()
            .ok_or_else(|| {
                Error::Failed(format!(
                    "the {} kernels are not loaded",
                    build.precision.name()
                ))
            })?;
        let marks = (0..MARKS)
            .map(|_| {
                let timed = Some(CUevent_flags::CU_EVENT_DEFAULT);
                backend
                    .context
                    .new_event(timed)
                    .map_err(driver_error("event"))
            })
            .collect::<Result<_>>()?;
        let batch_blob = GpuBuffer {
            bytes: backend
                .stream
                .alloc_zeros::<u8>(8)
                .map_err(driver_error("allocation"))?,
            len: 1,
            element: PhantomData,
        };
        Ok(CudaDevice {
            stream: backend.stream.clone(),
            kernels,
            scan_levels: Vec::new(),
            marks,
            staging: backend.staging.clone(),
            batch_blob,
            stop: Stop::default(),
        })
    }

    fn stream(&self) -> &Arc<CudaStream> {
        &self.stream
    }

    /// The staging memory; a copy that failed half-way leaves it as usable as before, so a
    /// poisoned lock is taken over.
    fn locked(staging: &Mutex<Staging>) -> MutexGuard<'_, Staging> {
        staging
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Runs `function` over `items` threads in RSA_BLOCK_SIZE-thread blocks.
    ///
    /// # Safety
    /// `arguments` point at values of the kernel's parameters, in order.
    unsafe fn run(
        &self,
        function: &CudaFunction,
        items: usize,
        arguments: &mut [*mut c_void],
    ) -> Result<()> {
        let blocks = items.div_ceil(RSA_BLOCK_SIZE as usize).max(1) as u32;
        let config = LaunchConfig {
            grid_dim: (blocks, 1, 1),
            block_dim: (RSA_BLOCK_SIZE, 1, 1),
            shared_mem_bytes: 0,
        };
        let stream = self.stream();
        stream
            .context()
            .bind_to_thread()
            .map_err(driver_error("context"))?;
        cudarc::driver::result::launch_kernel(
            function.cu_function(),
            config.grid_dim,
            config.block_dim,
            config.shared_mem_bytes,
            stream.cu_stream(),
            arguments,
        )
        .map_err(driver_error("launch"))
    }

    /// An error unless this device's kernels are the `precision` build (`kernel` launched).
    fn built_for(&self, kernel: &str, precision: PrecisionKind) -> Result<()> {
        if precision == self.kernels.build.precision {
            return Ok(());
        }
        Err(Error::Failed(format!(
            "{kernel}: launched in {} on the {} kernels",
            precision.name(),
            self.kernels.build.precision.name()
        )))
    }

    /// Uploads `parts` side by side (each at an 8-byte boundary: C's alignment of what they
    /// hold) into the batch blob, in stream order; their device addresses.
    pub(super) fn upload_blob<const N: usize>(&mut self, parts: [&[u8]; N]) -> Result<[u64; N]> {
        let words: Vec<usize> = parts.iter().map(|p| p.len().div_ceil(8)).collect();
        let mut blob = vec![0u64; words.iter().sum()];
        let mut at = [0u64; N];
        let mut word = 0;
        for (i, part) in parts.iter().enumerate() {
            bytes_mut(&mut blob[word..word + words[i]])[..part.len()].copy_from_slice(part);
            at[i] = 8 * word as u64;
            word += words[i];
        }
        if self.batch_blob.len < blob.len() {
            self.batch_blob = self.alloc(blob.len() + blob.len() / 2)?;
        }
        CudaDevice::locked(&self.staging).upload(&self.stream, &blob, &mut self.batch_blob, 0)?;
        let base = CudaDevice::address(&self.batch_blob);
        Ok(at.map(|offset| base + offset))
    }
}

impl Device for CudaDevice {
    type Buffer<T: Element> = GpuBuffer<T>;

    fn name(&self) -> &'static str {
        "cuda"
    }

    fn alloc<T: Element>(&mut self, len: usize) -> Result<GpuBuffer<T>> {
        let bytes = self
            .stream()
            .alloc_zeros::<u8>((len * std::mem::size_of::<T>()).max(1))
            .map_err(driver_error("allocation"))?;
        Ok(GpuBuffer {
            bytes,
            len,
            element: PhantomData,
        })
    }

    fn capacity<T: Element>(buffer: &GpuBuffer<T>) -> usize {
        buffer.len
    }

    fn address<T: Element>(buffer: &GpuBuffer<T>) -> u64 {
        // no event to wait for: the context's event tracking is off (CudaBackend::on_device)
        buffer.bytes.device_ptr(buffer.bytes.stream()).0
    }

    fn address_mut<T: Element>(buffer: &mut GpuBuffer<T>) -> u64 {
        CudaDevice::address(&*buffer)
    }

    fn upload<T: Element>(
        &mut self,
        data: &[T],
        buffer: &mut GpuBuffer<T>,
        at: usize,
    ) -> Result<()> {
        CudaDevice::locked(&self.staging).upload(&self.stream, data, buffer, at)
    }

    fn download<T: Element>(
        &mut self,
        buffer: &GpuBuffer<T>,
        len: usize,
        out: &mut Vec<T>,
    ) -> Result<()> {
        CudaDevice::locked(&self.staging).download(&self.stream, buffer, len, out)
    }

    fn copy<T: Element>(
        &mut self,
        from: &GpuBuffer<T>,
        from_index: usize,
        to: &mut GpuBuffer<T>,
        to_index: usize,
        len: usize,
    ) -> Result<()> {
        self.stream()
            .memcpy_dtod(
                &from.bytes(from_index, len),
                &mut to.bytes_mut(to_index, len),
            )
            .map_err(driver_error("copy"))
    }

    fn zero<T: Element>(
        &mut self,
        buffer: &mut GpuBuffer<T>,
        begin: usize,
        end: usize,
    ) -> Result<()> {
        self.stream()
            .memset_zeros(&mut buffer.bytes_mut(begin, end - begin))
            .map_err(driver_error("memset"))
    }

    unsafe fn launch_raw(&mut self, launch: RawLaunch<'_>) -> Result<()> {
        let RawLaunch {
            kernel,
            precision,
            params,
            arguments,
            items,
            ..
        } = launch;
        self.built_for(kernel.name, precision)?;
        let mut items32 = items as u32;
        let mut values = [
            params.cast_mut(),
            arguments.cast_mut(),
            (&mut items32 as *mut u32).cast(),
        ];
        // SAFETY: every kernel of the table is (Params, rsa_<list>_args, uint32_t items)
        // (kernels.h), and the caller's pointers are those values (launch_raw's contract).
        unsafe { self.run(&self.kernels.table[kernel.index], items, &mut values) }
    }

    unsafe fn launch_batch_raw(&mut self, batch: RawBatch<'_>) -> Result<Vec<bool>> {
        let RawBatch {
            kernel,
            precision,
            entries,
            blocks,
            params,
            arguments,
            ..
        } = batch;
        self.built_for(kernel.batch_name, precision)?;
        // a GPU's launches are milliseconds: the stops were checked before it (none cut short)
        let none_stopped = vec![false; entries.len()];
        if blocks == 0 {
            return Ok(none_stopped);
        }
        let count = entries.len();
        let params_size = match precision {
            PrecisionKind::F64 => std::mem::size_of::<crate::kernel::Params>(),
            PrecisionKind::F32 => std::mem::size_of::<crate::kernel::single::Params>(),
        };
        // SAFETY: the caller's contract: `count` Params and `count` argument structs there.
        let (params, arguments) = unsafe {
            (
                std::slice::from_raw_parts(params.cast::<u8>(), count * params_size),
                std::slice::from_raw_parts(arguments.cast::<u8>(), count * kernel.arguments_size),
            )
        };
        let [mut entries_address, mut params_address, mut arguments_address] =
            self.upload_blob([bytes(entries), params, arguments])?;
        let mut count32 = count as u32;
        let mut values = [
            (&mut entries_address as *mut u64).cast(),
            (&mut params_address as *mut u64).cast(),
            (&mut arguments_address as *mut u64).cast(),
            (&mut count32 as *mut u32).cast(),
        ];
        // SAFETY: every batched kernel is (const RsaBatchEntry *, const Params *, const
        // rsa_<list>_args *, uint32_t count) (stages.cu), over `blocks` blocks of
        // RSA_BLOCK_SIZE threads; the blob holds those arrays (the caller's contract).
        unsafe {
            self.run(
                &self.kernels.batch[kernel.index],
                blocks as usize * RSA_BLOCK_SIZE as usize,
                &mut values,
            )?
        };
        Ok(none_stopped)
    }

    fn scan(&mut self, data: &mut GpuBuffer<u32>, count: usize) -> Result<()> {
        self.scan_one(data, count)
    }

    unsafe fn scan_batch_raw(&mut self, scans: &[(u64, usize)]) -> Result<()> {
        if scans.is_empty() {
            return Ok(());
        }
        self.scan_batch_level(scans, 0)
    }

    fn read_counters<const N: usize>(&mut self, counters: &GpuBuffer<u32>) -> Result<[u32; N]> {
        let mut values = [0u32; N];
        self.stream()
            .memcpy_dtoh(&counters.bytes(0, N), bytes_mut(&mut values))
            .map_err(driver_error("download of the counters"))?;
        self.synchronize()?;
        Ok(values)
    }

    fn synchronize(&mut self) -> Result<()> {
        self.stream()
            .synchronize()
            .map_err(driver_error("synchronize"))
    }

    fn mark(&mut self, index: usize) -> Result<()> {
        self.marks[index]
            .record(self.stream())
            .map_err(driver_error("event record"))
    }

    fn seconds_between(&mut self, from: usize, to: usize) -> Result<f64> {
        self.marks[from]
            .elapsed_ms(&self.marks[to])
            .map(|ms| f64::from(ms) / 1000.0)
            .map_err(driver_error("event timing"))
    }

    fn watch(&mut self, stop: Stop) {
        self.stop = stop;
    }

    fn stop(&self) -> &Stop {
        &self.stop
    }
}
