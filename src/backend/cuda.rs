//! The GPU backend: the kernels of kernels/stages.cu compiled by NVRTC for the device's own
//! compute capability (FMA contraction off, so results match the host build bit for bit; the PTX
//! is cached on disk, src/backend/ptx_cache.rs) and launched through cudarc in
//! RSA_BLOCK_SIZE-thread blocks. Two pipelines: the thesis's (its stages through [`Backend`],
//! what host stage C and E-squash need crossing the bus) and [`CudaDevicePipeline`], whose state
//! stays on the GPU for the whole packing.

use std::sync::Arc;

use cudarc::driver::sys::CUevent_flags;
use cudarc::driver::{
    CudaContext, CudaEvent, CudaFunction, CudaSlice, CudaStream, DeviceRepr, LaunchConfig,
    PinnedHostSlice, PushKernelArg, ValidAsZeroBits,
};
use cudarc::nvrtc::{compile_ptx_with_opts, CompileOptions, Ptx};
use rayon::prelude::*;

use super::ptx_cache::{self, CacheOutcome};
use super::{
    cpu, kernel_source, Backend, PackingState, Params, ThesisStages, KERNELS, RSA_BLOCK_SIZE,
    RSA_ERROR_CELL_FULL, RSA_MAX_DISKS,
};
use crate::engine::StageTimes;
use crate::error::{Error, Result};
use crate::kernel::{single, Arrays, Double, Figure, Precision, PrecisionKind, Single, Voxel};
use crate::pipeline::{
    decide_split, grid_of, start_arrays, CandidateFates, IterationPlan, Pipeline, PipelineKind,
    Resident, Split, StepReport, ThesisPipeline,
};

// SAFETY: plain #[repr(C)] structs of numbers (bindgen mirrors of kernels/rsa.h).
unsafe impl DeviceRepr for Params {}
unsafe impl DeviceRepr for Figure {}
unsafe impl DeviceRepr for Voxel {}
unsafe impl DeviceRepr for single::Params {}
unsafe impl DeviceRepr for single::Figure {}
unsafe impl DeviceRepr for single::Voxel {}
// SAFETY: all-zero bits are valid values of these number-only structs.
unsafe impl ValidAsZeroBits for Figure {}
unsafe impl ValidAsZeroBits for Voxel {}
unsafe impl ValidAsZeroBits for single::Figure {}
unsafe impl ValidAsZeroBits for single::Voxel {}

/// A build of the kernels whose arrays can live in GPU memory.
pub trait DevicePrecision:
    Precision<
    Figure: DeviceRepr + ValidAsZeroBits,
    Voxel: DeviceRepr + ValidAsZeroBits,
    Params: DeviceRepr,
>
{
}
impl DevicePrecision for Double {}
impl DevicePrecision for Single {}

const NVRTC_MISSING: &str =
    "libnvrtc (CUDA runtime compiler) was not found; add /usr/local/cuda/lib64 to LD_LIBRARY_PATH";

/// Is libnvrtc loadable? (checked before anything calls into it: cudarc panics otherwise)
pub fn nvrtc_present() -> bool {
    // SAFETY: only tries to dlopen the library.
    unsafe { cudarc::nvrtc::sys::is_culib_present() }
}

/// One build of the kernels: the precision, and the disks the per-thread arrays of stage E
/// hold (RSA_LOCAL_DISKS, kernels/rsa.h): a size class of at least the shape's disks, since
/// arrays for 64 disks make a 2.6 KB stack frame per thread, reserved for every thread the
/// device can hold (192 bytes for the class of 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Build {
    pub precision: PrecisionKind,
    pub local_disks: u32,
}

impl Build {
    /// The build for a shape of `disk_count` disks: the smallest class that holds them.
    pub fn new(precision: PrecisionKind, disk_count: u32) -> Build {
        let local_disks = [4, 16, RSA_MAX_DISKS]
            .into_iter()
            .find(|&class| disk_count <= class)
            .unwrap_or(RSA_MAX_DISKS);
        Build {
            precision,
            local_disks,
        }
    }

    /// The NVRTC options that select it (beside the architecture and --fmad=false): the single
    /// build defines RSA_SINGLE (kernels/rsa.h).
    fn options(&self) -> Vec<String> {
        let mut options = vec![format!("-DRSA_LOCAL_DISKS={}", self.local_disks)];
        if self.precision == PrecisionKind::F32 {
            options.push("-DRSA_SINGLE".to_string());
        }
        options
    }
}

/// kernels/stages.cu compiled by NVRTC for `arch` (e.g. "compute_90") as `build`, FMA
/// contraction off so that results match the host build bit for bit. Needs libnvrtc, not a GPU.
pub fn compile_kernels(arch: &'static str, build: Build) -> Result<Ptx> {
    if !nvrtc_present() {
        return Err(Error::Failed(NVRTC_MISSING.into()));
    }
    let options = CompileOptions {
        arch: Some(arch),
        fmad: Some(false),
        name: Some("stages.cu".into()),
        options: build.options(),
        ..Default::default()
    };
    compile_ptx_with_opts(kernel_source(), options).map_err(|e| {
        Error::Failed(format!(
            "NVRTC could not compile kernels/stages.cu ({}): {e}",
            build.precision.name()
        ))
    })
}

fn driver_error(what: &str) -> impl Fn(cudarc::driver::DriverError) -> Error + '_ {
    move |e| Error::Failed(format!("CUDA {what}: {e}"))
}

/// The kernels for `arch` in `precision`, from the on-disk cache when a sound entry exists for
/// exactly this source, these options, this architecture and this polyrsa (a damaged entry is
/// rebuilt).
fn cached_kernels(arch: &'static str, build: Build) -> Result<Ptx> {
    let source = kernel_source();
    let dir = ptx_cache::default_dir();
    let options = build.options().join(" ");
    let key = [
        source.as_str(),
        "--fmad=false",
        options.as_str(),
        arch,
        env!("CARGO_PKG_VERSION"),
    ];
    let (ptx, outcome) = ptx_cache::cached_ptx(dir.as_deref(), &key, || {
        compile_kernels(arch, build).map(|ptx| ptx.to_src())
    })?;
    if outcome == CacheOutcome::Uncached {
        if let Some(dir) = dir {
            crate::tell!(
                "warning: could not cache the compiled kernels in {} (set POLYRSA_CACHE_DIR to \
                 a writable folder, or to \"\" to stop trying)",
                dir.display()
            );
        }
    }
    Ok(Ptx::from_src(ptx))
}

/// One handle per kernel of stages.cu (KERNELS order), of one build.
struct Kernels {
    generate: CudaFunction,
    reject_against_existing: CudaFunction,
    split_voxels: CudaFunction,
    reject_voxels: CudaFunction,
    count_buckets: CudaFunction,
    fill_buckets: CudaFunction,
    resolve_candidates: CudaFunction,
    accepted_flags: CudaFunction,
    place_candidates: CudaFunction,
    count_placed: CudaFunction,
    split_and_reject_voxels: CudaFunction,
    write_kept_voxels: CudaFunction,
    scan_tiles: CudaFunction,
    scan_add: CudaFunction,
    /// stage E with the union test (p.cover_depth > 0): its own kernels, so that the common
    /// case keeps the registers of the single-figure test
    reject_voxels_covered: CudaFunction,
    split_and_reject_voxels_covered: CudaFunction,
}

/// Words per tile of rsa_scan_tiles (RSA_SCAN_TILE in stages.cu).
const SCAN_TILE: usize = RSA_BLOCK_SIZE as usize * 4;

fn grid_for(count: usize) -> LaunchConfig {
    let blocks = count.div_ceil(RSA_BLOCK_SIZE as usize) as u32;
    LaunchConfig {
        grid_dim: (blocks.max(1), 1, 1),
        block_dim: (RSA_BLOCK_SIZE, 1, 1),
        shared_mem_bytes: 0,
    }
}

/// Launches `function` over `items` threads with the listed arguments, which must match the
/// kernel's signature in stages.cu.
macro_rules! launch {
    ($stream:expr, $function:expr, $items:expr, [$($arg:expr),* $(,)?]) => {{
        let mut builder = $stream.launch_builder(&$function);
        $( builder.arg($arg); )*
        // SAFETY: the arguments follow the kernel's signature (stages.cu); every buffer holds
        // at least the items the kernel indexes.
        unsafe { builder.launch(grid_for($items)) }
            .map(|_| ())
            .map_err(driver_error(concat!("launch of ", stringify!($function))))
    }};
}

/// Makes `slot` hold at least `len` elements, without keeping its contents.
fn ensure<T: DeviceRepr + ValidAsZeroBits>(
    stream: &Arc<CudaStream>,
    slot: &mut Option<CudaSlice<T>>,
    len: usize,
) -> Result<()> {
    if slot.as_ref().is_none_or(|s| s.len() < len) {
        *slot = None; // free the old one first: the device may not hold both
        *slot = Some(
            stream
                .alloc_zeros::<T>(len.max(1))
                .map_err(driver_error("allocation"))?,
        );
    }
    Ok(())
}

/// Makes `slot` hold at least `len` elements, keeping the first `used`; grows by half again so
/// that appending stays cheap.
fn grow<T: DeviceRepr + ValidAsZeroBits>(
    stream: &Arc<CudaStream>,
    slot: &mut CudaSlice<T>,
    len: usize,
    used: usize,
) -> Result<()> {
    if slot.len() < len {
        let mut grown = stream
            .alloc_zeros::<T>(len + len / 2)
            .map_err(driver_error("allocation"))?;
        if used > 0 {
            stream
                .memcpy_dtod(&slot.slice(..used), &mut grown.slice_mut(..used))
                .map_err(driver_error("copy"))?;
        }
        *slot = grown;
    }
    Ok(())
}

fn buffer<T>(slot: &Option<CudaSlice<T>>) -> Result<&CudaSlice<T>> {
    slot.as_ref()
        .ok_or_else(|| Error::Failed("CUDA buffer used before upload".into()))
}

fn buffer_mut<T>(slot: &mut Option<CudaSlice<T>>) -> Result<&mut CudaSlice<T>> {
    slot.as_mut()
        .ok_or_else(|| Error::Failed("CUDA buffer used before upload".into()))
}

fn upload<T: DeviceRepr + ValidAsZeroBits>(
    stream: &Arc<CudaStream>,
    data: &[T],
    spare: usize,
) -> Result<CudaSlice<T>> {
    let mut slice = stream
        .alloc_zeros::<T>((data.len() + spare).max(1))
        .map_err(driver_error("allocation"))?;
    if !data.is_empty() {
        stream
            .memcpy_htod(data, &mut slice.slice_mut(..data.len()))
            .map_err(driver_error("upload"))?;
    }
    Ok(slice)
}

fn download<T: DeviceRepr + Default + Clone>(
    stream: &Arc<CudaStream>,
    slice: &CudaSlice<T>,
    len: usize,
) -> Result<Vec<T>> {
    let mut out = Vec::new();
    download_into(stream, slice, len, &mut out)?;
    Ok(out)
}

/// [`download`] into `out`, reusing its memory: the thesis stages bring the candidates and the
/// voxels down every iteration, and fresh pages for each copy (faulted in as the copy writes
/// them) cost more than the copy (measured on an H100: 250^2 cells, 0.65 s against 0.45 s).
fn download_into<T: DeviceRepr + Default + Clone>(
    stream: &Arc<CudaStream>,
    slice: &CudaSlice<T>,
    len: usize,
    out: &mut Vec<T>,
) -> Result<()> {
    out.resize(len, T::default());
    if len > 0 {
        stream
            .memcpy_dtoh(&slice.slice(..len), out.as_mut_slice())
            .map_err(driver_error("download"))?;
    }
    stream.synchronize().map_err(driver_error("synchronize"))?;
    Ok(())
}

/// Arrays below this many bytes cross pageable: staged, the thesis pipeline's small packings
/// were up to 2x slower on an H200 (bench sweep, worlds 25^2 and 50^2: the staging and the
/// wake-ups of the cores for the copies cost more than a pageable copy of a few hundred KB),
/// while its 7M-voxel arrays went 2.45x faster.
const STAGED_BYTES: usize = 2 << 20;

/// Locking host memory costs about as much as 8 pageable copies of it save by being staged. On
/// an H100, growing the staging memory to 288 MB took about 150 ms (0.5 ms per MB); a staged
/// copy of 37 MB took 0.054 ms per MB there (results/h100-device-pipeline/2026-12-14-h100-small),
/// a pageable one 0.083 down and 0.15 up on an H200 (2026-12-13-h200-diag).
const PIN_COST_IN_COPIES: usize = 8;

/// Page-locked host memory that one of the thesis stages' arrays crosses the bus through, every
/// iteration, once it is at least [`STAGED_BYTES`]. The driver copies pageable memory through a
/// small pinned buffer of its own: on an H200, 12 GB/s down and 6.8 GB/s up, against 54 GB/s
/// both ways from pinned memory (144 MiB, results/h100-device-pipeline/2026-12-13-h200-diag).
/// The copies between this memory and the host's arrays run on all cores. It grows by half
/// again as the array does, but only once the pageable copies since it last grew have cost what
/// locking the memory does (the ski-rental rule: at most twice the best choice in hindsight).
/// Locking at every growth made the short packings slower: a 50^2 packing whose voxels grew
/// from 20,000 to 8M spent 367 ms of its 434 locking memory. With the rule it took 0.21 s
/// against 0.32 s, while long packings that lock late paid 7-11% more (100^2, K 512, T 0.1:
/// 0.92 s against 0.86 s; 1000^2 with the defaults: 2.80 s against 2.52 s; H100,
/// results/h100-device-pipeline/2026-12-14-h100-rental). Where the host cannot lock more
/// memory, the copies go pageable.
struct Staging<T> {
    pinned: Option<PinnedHostSlice<T>>,
    unavailable: bool,
    /// bytes copied pageable since the pinned memory last grew
    pageable_bytes: usize,
}

impl<T: DeviceRepr + ValidAsZeroBits + Default + Copy + Send + Sync> Staging<T> {
    fn new() -> Self {
        Staging {
            pinned: None,
            unavailable: false,
            pageable_bytes: 0,
        }
    }

    /// At least `len` elements of pinned memory, or None: copy pageable memory instead.
    fn reserve(&mut self, context: &Arc<CudaContext>, len: usize) -> Option<&mut [T]> {
        let bytes = len * std::mem::size_of::<T>();
        if self.unavailable || bytes < STAGED_BYTES {
            return None;
        }
        if self.pinned.as_ref().is_none_or(|p| p.len() < len) {
            let want = len + len / 2;
            if self.pageable_bytes < PIN_COST_IN_COPIES * want * std::mem::size_of::<T>() {
                self.pageable_bytes += bytes;
                return None;
            }
            self.pageable_bytes = 0;
            // free the old one first: the host may not lock both
            self.pinned = None;
            // SAFETY: T is plain data, and the memory is zeroed before any slice of it is made.
            let allocated =
                unsafe { context.alloc_pinned_with_flags::<T>(want, 0) }.and_then(|mut p| {
                    unsafe { std::ptr::write_bytes(p.as_mut_ptr()?, 0, want) };
                    Ok(p)
                });
            match allocated {
                Ok(p) => self.pinned = Some(p),
                Err(_) => {
                    self.unavailable = true;
                    return None;
                }
            }
        }
        let slice = self.pinned.as_mut()?.as_mut_slice().ok()?;
        Some(&mut slice[..len])
    }

    /// `out` becomes the first `len` elements of `slice`.
    fn download(
        &mut self,
        stream: &Arc<CudaStream>,
        slice: &CudaSlice<T>,
        len: usize,
        out: &mut Vec<T>,
    ) -> Result<()> {
        let Some(staged) = self.reserve(stream.context(), len) else {
            return download_into(stream, slice, len, out);
        };
        stream
            .memcpy_dtoh(&slice.slice(..len), staged)
            .map_err(driver_error("download"))?;
        stream.synchronize().map_err(driver_error("synchronize"))?;
        out.clear();
        out.par_extend(staged.par_iter().copied());
        Ok(())
    }

    /// `target[..data.len()]` becomes `data`.
    fn upload(
        &mut self,
        stream: &Arc<CudaStream>,
        data: &[T],
        target: &mut CudaSlice<T>,
    ) -> Result<()> {
        let mut target = target.slice_mut(..data.len());
        let Some(staged) = self.reserve(stream.context(), data.len()) else {
            return stream
                .memcpy_htod(data, &mut target)
                .map_err(driver_error("upload"));
        };
        const PART: usize = 1 << 16;
        staged
            .par_chunks_mut(PART)
            .zip(data.par_chunks(PART))
            .for_each(|(to, from)| to.copy_from_slice(from));
        stream
            .memcpy_htod(&*staged, &mut target)
            .map_err(driver_error("upload"))?;
        // the next copy writes the staging memory again
        stream.synchronize().map_err(driver_error("synchronize"))
    }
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
    loaded: Vec<(Build, Kernels)>,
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
        // One stream, used in order: the per-buffer events cudarc records for cross-stream
        // safety would only add cost to every launch.
        // SAFETY: nothing here uses a second stream.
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
            stream: context.default_stream(),
            context,
            arch,
            capability: (major as u32, minor as u32),
            loaded: Vec::new(),
        })
    }

    /// Makes the kernels of `build` ready (NVRTC or the cache, then the module load).
    fn load(&mut self, build: Build) -> Result<()> {
        if self.loaded.iter().any(|(b, _)| *b == build) {
            return Ok(());
        }
        let ptx = cached_kernels(self.arch, build)?;
        crate::trace("kernels read or compiled");
        let module = self
            .context
            .load_module(ptx)
            .map_err(driver_error("module load"))?;
        let function = |index: usize| {
            module
                .load_function(KERNELS[index])
                .map_err(driver_error("kernel lookup"))
        };
        let kernels = Kernels {
            generate: function(0)?,
            reject_against_existing: function(1)?,
            split_voxels: function(2)?,
            reject_voxels: function(3)?,
            count_buckets: function(4)?,
            fill_buckets: function(5)?,
            resolve_candidates: function(6)?,
            accepted_flags: function(7)?,
            place_candidates: function(8)?,
            count_placed: function(9)?,
            split_and_reject_voxels: function(10)?,
            write_kept_voxels: function(11)?,
            scan_tiles: function(12)?,
            scan_add: function(13)?,
            reject_voxels_covered: function(14)?,
            split_and_reject_voxels_covered: function(15)?,
        };
        self.loaded.push((build, kernels));
        crate::trace("kernels loaded");
        Ok(())
    }

    /// The kernels of precision P for a shape of `disk_count` disks ([`CudaBackend::load`] made
    /// them ready before any pipeline).
    fn kernels<P: Precision>(&self, disk_count: u32) -> Result<&Kernels> {
        let build = Build::new(P::KIND, disk_count);
        self.loaded
            .iter()
            .find(|(b, _)| *b == build)
            .map(|(_, kernels)| kernels)
            .ok_or_else(|| Error::Failed(format!("the {} kernels are not loaded", P::KIND.name())))
    }

    fn sync(&self) -> Result<()> {
        self.stream
            .synchronize()
            .map_err(driver_error("synchronize"))
    }

    /// Exclusive scan in place of `data[..count]`; `levels` holds the tile totals of each level,
    /// grown here before any launch, so that the recursion allocates nothing.
    fn scan(
        &self,
        data: &mut CudaSlice<u32>,
        count: usize,
        levels: &mut Vec<CudaSlice<u32>>,
    ) -> Result<()> {
        let mut tiles = count;
        for level in 0.. {
            tiles = tiles.div_ceil(SCAN_TILE).max(1);
            if levels.len() <= level {
                levels.push(
                    self.stream
                        .alloc_zeros::<u32>(tiles)
                        .map_err(driver_error("allocation"))?,
                );
            } else if levels[level].len() < tiles {
                levels[level] = self
                    .stream
                    .alloc_zeros::<u32>(tiles + tiles / 2)
                    .map_err(driver_error("allocation"))?;
            }
            if tiles == 1 {
                break;
            }
        }
        self.scan_levels(data, count, levels)
    }

    fn scan_levels(
        &self,
        data: &mut CudaSlice<u32>,
        count: usize,
        levels: &mut [CudaSlice<u32>],
    ) -> Result<()> {
        let tiles = count.div_ceil(SCAN_TILE).max(1);
        let (totals, deeper) = levels
            .split_first_mut()
            .ok_or_else(|| Error::Failed("scan levels not prepared".into()))?;
        let count32 = count as u32;
        // integer kernels, the same in both builds: whichever is loaded
        let (_, k) = self
            .loaded
            .first()
            .ok_or_else(|| Error::Failed("no kernels are loaded".into()))?;
        launch!(
            self.stream,
            k.scan_tiles,
            tiles * RSA_BLOCK_SIZE as usize,
            [&mut *data, &count32, &mut *totals]
        )?;
        if tiles > 1 {
            self.scan_levels(totals, tiles, deeper)?;
            launch!(
                self.stream,
                k.scan_add,
                count,
                [&mut *data, &count32, &*totals]
            )?;
        }
        Ok(())
    }

    /// Brings `N` counters down: one copy, one wait for the stream.
    fn read_counters<const N: usize>(&self, counters: &CudaSlice<u32>) -> Result<[u32; N]> {
        let mut values = [0u32; N];
        self.stream
            .memcpy_dtoh(&counters.slice(..N), &mut values)
            .map_err(driver_error("download of the counters"))?;
        self.sync()?;
        Ok(values)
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

    fn pipeline(
        &mut self,
        kind: PipelineKind,
        precision: PrecisionKind,
        params: Params,
        start: Option<Resident>,
    ) -> Result<Box<dyn Pipeline + '_>> {
        self.load(Build::new(precision, params.disk_count))?;
        let backend = &*self;
        Ok(match (kind, precision) {
            (PipelineKind::Device, PrecisionKind::F64) => {
                Box::new(CudaDevicePipeline::<Double>::new(backend, params, start)?)
            }
            (PipelineKind::Device, PrecisionKind::F32) => {
                Box::new(CudaDevicePipeline::<Single>::new(backend, params, start)?)
            }
            (PipelineKind::Thesis, PrecisionKind::F64) => Box::new(ThesisPipeline::<Double>::new(
                Box::new(CudaThesisStages::new(backend, params.disk_count)?),
                params,
                start,
            )?),
            (PipelineKind::Thesis, PrecisionKind::F32) => Box::new(ThesisPipeline::<Single>::new(
                Box::new(CudaThesisStages::new(backend, params.disk_count)?),
                params,
                start,
            )?),
        })
    }
}

/// The thesis pipeline's parallel stages on the GPU, with the device copies of what they use;
/// what host stage C and E-squash need crosses the bus every iteration, as in the thesis.
pub struct CudaThesisStages<'a, P: DevicePrecision> {
    backend: &'a CudaBackend,
    kernels: &'a Kernels,
    figures: Option<CudaSlice<P::Figure>>,
    cell_counts: Option<CudaSlice<u32>>,
    cell_entries: Option<CudaSlice<u32>>,
    voxels: Option<CudaSlice<P::Voxel>>,
    split: Option<CudaSlice<P::Voxel>>,
    voxel_count: usize,
    candidates: Option<CudaSlice<P::Figure>>,
    status: Option<CudaSlice<u32>>,
    rejected: Option<CudaSlice<u8>>,
    /// the host sides of the copies: candidates, the u32 arrays (status and grid), voxels, marks
    staged_figures: Staging<P::Figure>,
    staged_words: Staging<u32>,
    staged_voxels: Staging<P::Voxel>,
    staged_marks: Staging<u8>,
}

impl<'a, P: DevicePrecision> CudaThesisStages<'a, P> {
    fn new(backend: &'a CudaBackend, disk_count: u32) -> Result<Self> {
        Ok(CudaThesisStages {
            backend,
            kernels: backend.kernels::<P>(disk_count)?,
            figures: None,
            cell_counts: None,
            cell_entries: None,
            voxels: None,
            split: None,
            voxel_count: 0,
            candidates: None,
            status: None,
            rejected: None,
            staged_figures: Staging::new(),
            staged_words: Staging::new(),
            staged_voxels: Staging::new(),
            staged_marks: Staging::new(),
        })
    }
}

impl<P: DevicePrecision> ThesisStages<P> for CudaThesisStages<'_, P> {
    fn generate(
        &mut self,
        state: &mut PackingState<P>,
        iteration: u64,
        count: usize,
    ) -> Result<()> {
        let stream = self.backend.stream.clone();
        let (kernels, params) = (self.kernels, P::kernel_params(&state.params));
        ensure(&stream, &mut self.candidates, count)?;
        let (voxel_count, count32) = (self.voxel_count as u32, count as u32);
        launch!(
            stream,
            kernels.generate,
            count,
            [
                &params,
                buffer(&self.voxels)?,
                &voxel_count,
                &iteration,
                &count32,
                buffer_mut(&mut self.candidates)?,
            ]
        )?;
        state.candidates.resize(count, P::Figure::default());
        self.backend.sync()
    }

    fn reject_against_existing(&mut self, state: &mut PackingState<P>) -> Result<()> {
        let stream = self.backend.stream.clone();
        let (kernels, params) = (self.kernels, P::kernel_params(&state.params));
        let count = state.candidates.len();
        ensure(&stream, &mut self.status, count)?;
        let count32 = count as u32;
        launch!(
            stream,
            kernels.reject_against_existing,
            count,
            [
                &params,
                buffer(&self.figures)?,
                buffer(&self.cell_counts)?,
                buffer(&self.cell_entries)?,
                &count32,
                buffer(&self.candidates)?,
                buffer_mut(&mut self.status)?,
            ]
        )?;
        self.staged_figures.download(
            &stream,
            buffer(&self.candidates)?,
            count,
            &mut state.candidates,
        )?;
        self.staged_words.download(
            &stream,
            buffer(&self.status)?,
            count,
            &mut state.candidate_status,
        )?;
        Ok(())
    }

    fn figures_added(&mut self, state: &PackingState<P>, first_new: usize) -> Result<()> {
        let stream = self.backend.stream.clone();
        let total = state.figures.len();
        // grow by doubling so that appending stays cheap; keep what is already there
        if self.figures.as_ref().is_none_or(|s| s.len() < total) {
            self.figures = Some(upload(&stream, &state.figures, total.max(1024))?);
        } else if total > first_new {
            stream
                .memcpy_htod(
                    &state.figures[first_new..],
                    &mut buffer_mut(&mut self.figures)?.slice_mut(first_new..total),
                )
                .map_err(driver_error("upload of figures"))?;
        }
        ensure(&stream, &mut self.cell_counts, state.grid.counts.len())?;
        let counts = buffer_mut(&mut self.cell_counts)?;
        self.staged_words
            .upload(&stream, &state.grid.counts, counts)?;
        ensure(&stream, &mut self.cell_entries, state.grid.entries.len())?;
        let entries = buffer_mut(&mut self.cell_entries)?;
        self.staged_words
            .upload(&stream, &state.grid.entries, entries)?;
        self.backend.sync()
    }

    fn split_voxels(&mut self, state: &mut PackingState<P>, split: Split) -> Result<()> {
        let stream = self.backend.stream.clone();
        let (kernels, params) = (self.kernels, P::kernel_params(&state.params));
        let count = self.voxel_count;
        let after = split.count_after(count as u64) as usize;
        ensure(&stream, &mut self.split, after)?;
        let count32 = count as u32;
        launch!(
            stream,
            kernels.split_voxels,
            count,
            [
                &params,
                buffer(&self.voxels)?,
                &count32,
                &split.begin,
                &split.end,
                buffer_mut(&mut self.split)?,
            ]
        )?;
        std::mem::swap(&mut self.voxels, &mut self.split);
        self.voxel_count = after;
        self.backend.sync()
    }

    fn reject_voxels(&mut self, state: &mut PackingState<P>) -> Result<()> {
        let stream = self.backend.stream.clone();
        let (kernels, params) = (self.kernels, P::kernel_params(&state.params));
        let count = self.voxel_count;
        ensure(&stream, &mut self.rejected, count)?;
        let count32 = count as u32;
        let kernel = match state.params.cover_depth {
            0 => &kernels.reject_voxels,
            _ => &kernels.reject_voxels_covered,
        };
        launch!(
            stream,
            kernel,
            count,
            [
                &params,
                buffer(&self.voxels)?,
                &count32,
                buffer(&self.figures)?,
                buffer(&self.cell_counts)?,
                buffer(&self.cell_entries)?,
                buffer_mut(&mut self.rejected)?,
            ]
        )?;
        // the thesis squashes on the host: voxels and marks come back
        let voxels = buffer(&self.voxels)?;
        self.staged_voxels
            .download(&stream, voxels, count, &mut state.voxels)?;
        let marks = buffer(&self.rejected)?;
        self.staged_marks
            .download(&stream, marks, count, &mut state.voxel_rejected)
    }

    fn voxels_squashed(&mut self, state: &PackingState<P>) -> Result<()> {
        let stream = self.backend.stream.clone();
        let count = state.voxels.len();
        if count > 0 {
            ensure(&stream, &mut self.voxels, count)?;
            let voxels = buffer_mut(&mut self.voxels)?;
            self.staged_voxels.upload(&stream, &state.voxels, voxels)?;
        }
        self.voxel_count = count;
        self.backend.sync()
    }
}

/// Copies `source[index]` into `counters[slot]` on the stream, to come down with the others.
fn gather(
    stream: &Arc<CudaStream>,
    source: &CudaSlice<u32>,
    index: usize,
    counters: &mut CudaSlice<u32>,
    slot: usize,
) -> Result<()> {
    stream
        .memcpy_dtod(
            &source.slice(index..index + 1),
            &mut counters.slice_mut(slot..slot + 1),
        )
        .map_err(driver_error("copy of a counter"))
}

/// Slots of [`CudaDevicePipeline::counters`]: what the host reads back per iteration, in two
/// reads (one after stage C, one after stage E), each one copy and one wait.
const UNDECIDED: usize = 0; // candidates still undecided after the last round of stage C
const ERROR: usize = 1; // RSA_ERROR_* flags
const ACCEPTED: usize = 2; // candidates stage C accepted
const KEPT: usize = 3; // voxels left after stage E
const KEPT_FINE: usize = 4; // ... and the fine ones among them
const COUNTERS: usize = 5;

/// The device pipeline on the GPU: every array of the packing stays in GPU memory; per
/// iteration the host reads back a few counters (stage C's undecided count, the accepted count,
/// the error flag, the voxels left and the fine ones among them) in two waits. The stage times
/// come from events on the stream, so timing a stage does not stop the GPU.
pub struct CudaDevicePipeline<'a, P: DevicePrecision> {
    backend: &'a CudaBackend,
    kernels: &'a Kernels,
    /// the host's parameters (double, world units); `kernel_params` is this build's of them
    params: Params,
    kernel_params: P::Params,
    figure_count: usize,
    voxel_count: usize,
    figures: CudaSlice<P::Figure>,
    /// each figure's attempt number in its batch; the host makes the placement times of them
    attempts: CudaSlice<u32>,
    /// the placement times of the figures brought down so far ...
    times: Vec<f64>,
    /// ... and, for those placed since, each iteration's (figure count after it, time before
    /// it, time per attempt)
    batches: Vec<(usize, f64, f64)>,
    cell_counts: CudaSlice<u32>,
    cell_entries: CudaSlice<u32>,
    voxels: CudaSlice<P::Voxel>,
    spare: Option<CudaSlice<P::Voxel>>,
    keep: Option<CudaSlice<u8>>,
    kept: Option<CudaSlice<u32>>,
    candidates: Option<CudaSlice<P::Figure>>,
    status: Option<CudaSlice<u32>>,
    bucket_start: Option<CudaSlice<u32>>,
    bucket_fill: Option<CudaSlice<u32>>,
    bucket_entries: Option<CudaSlice<u32>>,
    rank: Option<CudaSlice<u32>>,
    /// see [`COUNTERS`]
    counters: CudaSlice<u32>,
    scan_levels: Vec<CudaSlice<u32>>,
    candidate_count: usize,
    /// the rounds of stage C the last iteration needed: launched before the first read, since
    /// a round after the last is a no-op and costs less than a wait for the host
    rounds: usize,
    /// recorded before stage A and after stages A, B, C and E: the stage times
    marks: [CudaEvent; 5],
}

impl<'a, P: DevicePrecision> CudaDevicePipeline<'a, P> {
    fn new(backend: &'a CudaBackend, params: Params, start: Option<Resident>) -> Result<Self> {
        let stream = &backend.stream;
        let (Arrays { figures, voxels }, times) = start_arrays::<P>(&params, start)?;
        let grid = grid_of::<P>(&params, &figures)?;
        let figure_count = figures.len();
        let spare = 1024 + figure_count;
        let event = || {
            let timed = Some(CUevent_flags::CU_EVENT_DEFAULT);
            backend
                .context
                .new_event(timed)
                .map_err(driver_error("event"))
        };
        Ok(CudaDevicePipeline {
            backend,
            kernels: backend.kernels::<P>(params.disk_count)?,
            params,
            kernel_params: P::kernel_params(&params),
            figure_count,
            voxel_count: voxels.len(),
            figures: upload(stream, &figures, spare)?,
            attempts: upload(stream, &vec![0u32; figure_count], spare)?,
            times,
            batches: Vec::new(),
            cell_counts: upload(stream, &grid.counts, 0)?,
            cell_entries: upload(stream, &grid.entries, 0)?,
            voxels: upload(stream, &voxels, 0)?,
            spare: None,
            keep: None,
            kept: None,
            candidates: None,
            status: None,
            bucket_start: None,
            bucket_fill: None,
            bucket_entries: None,
            rank: None,
            counters: upload(stream, &[0u32; COUNTERS], 0)?,
            scan_levels: Vec::new(),
            candidate_count: 0,
            rounds: 1,
            marks: [event()?, event()?, event()?, event()?, event()?],
        })
    }

    fn mark(&self, index: usize) -> Result<()> {
        self.marks[index]
            .record(&self.backend.stream)
            .map_err(driver_error("event record"))
    }

    /// Seconds between marks `from` and `to` (both complete by now).
    fn seconds(&self, from: usize, to: usize) -> Result<f64> {
        self.marks[from]
            .elapsed_ms(&self.marks[to])
            .map(|ms| f64::from(ms) / 1000.0)
            .map_err(driver_error("event timing"))
    }

    /// Stage C on the GPU (see rsa_resolve_candidate): candidate buckets, rounds, ranks, then
    /// the accepted join the figures and the grid. Returns how many were accepted.
    fn reject_against_new(&mut self, plan: &IterationPlan) -> Result<u64> {
        let b = self.backend;
        let (stream, k) = (&b.stream, self.kernels);
        let count = self.candidate_count;
        let count32 = count as u32;
        let bits = cpu::bucket_bits(count);
        let buckets = 1usize << bits;
        ensure(stream, &mut self.bucket_start, buckets + 1)?;
        ensure(stream, &mut self.bucket_fill, buckets)?;
        ensure(stream, &mut self.bucket_entries, count)?;
        ensure(stream, &mut self.rank, count + 1)?;
        let p = &self.kernel_params;
        let (candidates, status) = (buffer(&self.candidates)?, buffer_mut(&mut self.status)?);
        let start = buffer_mut(&mut self.bucket_start)?;
        stream
            .memset_zeros(&mut start.slice_mut(..buckets + 1))
            .map_err(driver_error("memset"))?;
        launch!(
            stream,
            k.count_buckets,
            count,
            [p, candidates, &*status, &count32, &bits, &mut *start]
        )?;
        b.scan(start, buckets + 1, &mut self.scan_levels)?;
        let fill = buffer_mut(&mut self.bucket_fill)?;
        stream
            .memset_zeros(&mut fill.slice_mut(..buckets))
            .map_err(driver_error("memset"))?;
        let entries = buffer_mut(&mut self.bucket_entries)?;
        launch!(
            stream,
            k.fill_buckets,
            count,
            [
                p,
                candidates,
                &*status,
                &count32,
                &bits,
                &*start,
                fill,
                &mut *entries
            ]
        )?;
        // Rounds until one leaves nothing undecided, then the ranks of the accepted; the host
        // reads both at once, so a packing whose batches settle in the rounds of the last one
        // waits once here.
        let (mut rounds, mut ahead) = (0, self.rounds);
        let accepted = loop {
            for _ in 0..ahead {
                stream
                    .memset_zeros(&mut self.counters.slice_mut(UNDECIDED..UNDECIDED + 1))
                    .map_err(driver_error("memset"))?;
                launch!(
                    stream,
                    k.resolve_candidates,
                    count,
                    [
                        p,
                        candidates,
                        &mut *status,
                        &count32,
                        &*start,
                        &*entries,
                        &bits,
                        &mut self.counters
                    ]
                )?;
            }
            rounds += ahead;
            let rank = buffer_mut(&mut self.rank)?;
            launch!(
                stream,
                k.accepted_flags,
                count + 1,
                [&*status, &count32, &mut *rank]
            )?;
            b.scan(rank, count + 1, &mut self.scan_levels)?;
            gather(stream, rank, count, &mut self.counters, ACCEPTED)?;
            let counters: [u32; COUNTERS] = b.read_counters(&self.counters)?;
            if counters[UNDECIDED] == 0 {
                break counters[ACCEPTED] as usize;
            }
            ahead = 1;
        };
        self.rounds = rounds;
        let rank = buffer(&self.rank)?;
        let total = self.figure_count + accepted;
        grow(stream, &mut self.figures, total, self.figure_count)?;
        grow(stream, &mut self.attempts, total, self.figure_count)?;
        let figure_count32 = self.figure_count as u32;
        let mut error = self.counters.slice_mut(ERROR..ERROR + 1);
        launch!(
            stream,
            k.place_candidates,
            count,
            [
                p,
                candidates,
                &*status,
                &count32,
                rank,
                &*start,
                &*entries,
                &bits,
                &figure_count32,
                &mut self.figures,
                &mut self.attempts,
                &self.cell_counts,
                &mut self.cell_entries,
                &mut error,
            ]
        )?;
        launch!(
            stream,
            k.count_placed,
            count,
            [p, candidates, &*status, &count32, &mut self.cell_counts]
        )?;
        // the error flag comes down with stage E's counters (checked in `step`)
        self.figure_count = total;
        if accepted > 0 {
            self.batches.push((total, plan.time, plan.time_step));
        }
        Ok(accepted as u64)
    }

    /// Stages D and E fused (children tested before anything is written), then the
    /// order-preserving compaction: count, scan, scatter.
    fn split_and_reject_voxels(&mut self, split: Option<Split>) -> Result<()> {
        let b = self.backend;
        let (stream, k) = (&b.stream, self.kernels);
        let count = self.voxel_count;
        let count32 = count as u32;
        let (begin, end) = split.map_or((0, 0), |s| (s.begin, s.end));
        let after = split.map_or(count as u64, |s| s.count_after(count as u64)) as usize;
        ensure(stream, &mut self.keep, count)?;
        ensure(stream, &mut self.kept, count + 1)?;
        ensure(stream, &mut self.spare, after)?;
        let p = &self.kernel_params;
        let (keep, kept) = (buffer_mut(&mut self.keep)?, buffer_mut(&mut self.kept)?);
        let kernel = match self.params.cover_depth {
            0 => &k.split_and_reject_voxels,
            _ => &k.split_and_reject_voxels_covered,
        };
        launch!(
            stream,
            kernel,
            count + 1,
            [
                p,
                &self.voxels,
                &count32,
                &begin,
                &end,
                &self.figures,
                &self.cell_counts,
                &self.cell_entries,
                &mut *keep,
                &mut *kept,
            ]
        )?;
        b.scan(kept, count + 1, &mut self.scan_levels)?;
        let fine_end = match split {
            Some(split) => split.end as usize,
            None => (self.params.fine_voxels as usize).min(count),
        };
        gather(stream, kept, count, &mut self.counters, KEPT)?;
        gather(stream, kept, fine_end, &mut self.counters, KEPT_FINE)?;
        let spare = buffer_mut(&mut self.spare)?;
        launch!(
            stream,
            k.write_kept_voxels,
            count,
            [
                p,
                &self.voxels,
                &count32,
                &begin,
                &end,
                &*keep,
                &*kept,
                &mut *spare
            ]
        )?;
        std::mem::swap(&mut self.voxels, spare);
        self.mark(4)?;
        let counters: [u32; COUNTERS] = b.read_counters(&self.counters)?;
        if counters[ERROR] & RSA_ERROR_CELL_FULL != 0 {
            return Err(crate::grid::NeighbourGrid::full(self.params.cell_capacity));
        }
        if let Some(split) = split {
            split.resize(&mut self.params);
        }
        self.params.fine_voxels = counters[KEPT_FINE];
        self.kernel_params = P::kernel_params(&self.params);
        self.voxel_count = counters[KEPT] as usize;
        Ok(())
    }

    /// The placement times of every figure: those of the figures placed since the last call
    /// are made of their attempt numbers, in double (as the CPU emulation makes them).
    fn times(&mut self) -> Result<Vec<f64>> {
        let known = self.times.len();
        if known < self.figure_count {
            let attempts = download(&self.backend.stream, &self.attempts, self.figure_count)?;
            let mut begin = known;
            for &(end, time, step) in &self.batches {
                let times = attempts[begin..end]
                    .iter()
                    .map(|&attempt| time + attempt as f64 * step);
                self.times.extend(times);
                begin = end;
            }
            self.batches.clear();
        }
        Ok(self.times.clone())
    }
}

impl<P: DevicePrecision> Pipeline for CudaDevicePipeline<'_, P> {
    fn params(&self) -> &Params {
        &self.params
    }

    fn voxel_count(&self) -> u64 {
        self.voxel_count as u64
    }

    fn figure_count(&self) -> u64 {
        self.figure_count as u64
    }

    fn step(&mut self, plan: &IterationPlan, timers: &mut StageTimes) -> Result<StepReport> {
        let b = self.backend;
        let (stream, k) = (&b.stream, self.kernels);
        let count = plan.added as usize;
        let count32 = plan.added;
        self.candidate_count = count;
        ensure(stream, &mut self.candidates, count)?;
        ensure(stream, &mut self.status, count)?;

        let voxel_count32 = self.voxel_count as u32;
        self.mark(0)?;
        launch!(
            stream,
            k.generate,
            count,
            [
                &self.kernel_params,
                &self.voxels,
                &voxel_count32,
                &plan.iteration,
                &count32,
                buffer_mut(&mut self.candidates)?,
            ]
        )?;
        self.mark(1)?;
        launch!(
            stream,
            k.reject_against_existing,
            count,
            [
                &self.kernel_params,
                &self.figures,
                &self.cell_counts,
                &self.cell_entries,
                &count32,
                buffer(&self.candidates)?,
                buffer_mut(&mut self.status)?,
            ]
        )?;
        self.mark(2)?;
        let first_new = self.figure_count;
        let accepted = self.reject_against_new(plan)?;
        self.mark(3)?;
        self.params.first_figure = first_new as u32;
        let count = self.voxel_count as u64;
        let (split, outcome) = decide_split::<P>(plan, &mut self.params, count, accepted);
        self.kernel_params = P::kernel_params(&self.params);
        self.split_and_reject_voxels(split)?; // records mark 4 before its read: all are done
        timers.generation = self.seconds(0, 1)?;
        timers.reject_vs_existing = self.seconds(1, 2)?;
        timers.reject_vs_new = self.seconds(2, 3)?;
        timers.reject_voxels = self.seconds(3, 4)?;
        Ok(StepReport {
            accepted,
            split: outcome,
        })
    }

    fn download(&mut self) -> Result<Resident> {
        let times = self.times()?;
        let stream = &self.backend.stream;
        let figures = download(stream, &self.figures, self.figure_count)?;
        let voxels = download(stream, &self.voxels, self.voxel_count)?;
        Ok(Resident {
            arrays: P::host_arrays(&self.params, figures, voxels),
            times,
        })
    }

    fn candidate_fates(&mut self) -> Result<CandidateFates> {
        let stream = &self.backend.stream;
        let count = self.candidate_count;
        let candidates = match &self.candidates {
            Some(c) => download(stream, c, count)?,
            None => Vec::new(),
        };
        let status = match &self.status {
            Some(s) => download(stream, s, count)?,
            None => Vec::new(),
        };
        Ok(CandidateFates::of::<P>(&self.params, &candidates, status))
    }
}
