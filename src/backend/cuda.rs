//! The GPU backend: the kernels of kernels/stages.cu compiled by NVRTC for the device's own
//! compute capability (FMA contraction off, so results match the host build bit for bit) and
//! launched through cudarc in RSA_BLOCK_SIZE-thread blocks. Figures, grid and voxels stay on the
//! device between iterations; what host stage C and E-squash need crosses the bus, as in the
//! thesis.

use std::sync::Arc;

use cudarc::driver::{
    CudaContext, CudaFunction, CudaSlice, CudaStream, DeviceRepr, LaunchConfig, PushKernelArg,
    ValidAsZeroBits,
};
use cudarc::nvrtc::{compile_ptx_with_opts, CompileOptions, Ptx};

use super::{kernel_source, Backend, Figure, PackingState, Params, Voxel, KERNELS, RSA_BLOCK_SIZE};
use crate::error::{Error, Result};

// SAFETY: plain #[repr(C)] structs of numbers (bindgen mirror of kernels/rsa.h).
unsafe impl DeviceRepr for Params {}
unsafe impl DeviceRepr for Figure {}
unsafe impl DeviceRepr for Voxel {}
// SAFETY: all-zero bits are valid values of these number-only structs.
unsafe impl ValidAsZeroBits for Figure {}
unsafe impl ValidAsZeroBits for Voxel {}

const NVRTC_MISSING: &str =
    "libnvrtc (CUDA runtime compiler) was not found; add /usr/local/cuda/lib64 to LD_LIBRARY_PATH";

/// Is libnvrtc loadable? (checked before anything calls into it: cudarc panics otherwise)
pub fn nvrtc_present() -> bool {
    // SAFETY: only tries to dlopen the library.
    unsafe { cudarc::nvrtc::sys::is_culib_present() }
}

/// kernels/stages.cu compiled by NVRTC for `arch` (e.g. "compute_90"), FMA contraction off so
/// that results match the host build bit for bit. Needs libnvrtc, not a GPU.
pub fn compile_kernels(arch: &'static str) -> Result<Ptx> {
    if !nvrtc_present() {
        return Err(Error::Runtime(NVRTC_MISSING.into()));
    }
    let options = CompileOptions {
        arch: Some(arch),
        fmad: Some(false),
        name: Some("stages.cu".into()),
        ..Default::default()
    };
    compile_ptx_with_opts(kernel_source(), options)
        .map_err(|e| Error::Runtime(format!("NVRTC could not compile kernels/stages.cu: {e}")))
}

fn driver_error(what: &str) -> impl Fn(cudarc::driver::DriverError) -> Error + '_ {
    move |e| Error::Runtime(format!("CUDA {what}: {e}"))
}

/// A device buffer that grows (never shrinks) to the size a run needs.
struct Buffer<T> {
    slice: Option<CudaSlice<T>>,
}

impl<T: DeviceRepr + ValidAsZeroBits> Buffer<T> {
    fn new() -> Self {
        Buffer { slice: None }
    }

    fn ensure(&mut self, stream: &Arc<CudaStream>, len: usize) -> Result<&mut CudaSlice<T>> {
        if self.slice.as_ref().is_none_or(|s| s.len() < len) {
            self.slice = None; // free the old one first: the device may not hold both
            self.slice = Some(
                stream
                    .alloc_zeros::<T>(len.max(1))
                    .map_err(driver_error("allocation"))?,
            );
        }
        Ok(self.slice.as_mut().expect("allocated above"))
    }

    fn get(&self) -> Result<&CudaSlice<T>> {
        self.slice
            .as_ref()
            .ok_or_else(|| Error::Runtime("CUDA buffer used before upload".into()))
    }
}

pub struct CudaBackend {
    device_name: String,
    stream: Arc<CudaStream>,
    generate: CudaFunction,
    reject_against_existing: CudaFunction,
    split_voxels: CudaFunction,
    reject_voxels: CudaFunction,
    figures: Buffer<Figure>,
    cell_counts: Buffer<u32>,
    cell_entries: Buffer<u32>,
    voxels: Buffer<Voxel>,
    split: Buffer<Voxel>,
    voxel_count: usize,
    candidates: Buffer<Figure>,
    rejected: Buffer<u8>,
}

fn grid_for(count: usize) -> LaunchConfig {
    let blocks = count.div_ceil(RSA_BLOCK_SIZE as usize) as u32;
    LaunchConfig {
        grid_dim: (blocks.max(1), 1, 1),
        block_dim: (RSA_BLOCK_SIZE, 1, 1),
        shared_mem_bytes: 0,
    }
}

impl CudaBackend {
    /// Opens device 0. Every missing piece is an error that names it, never a panic.
    pub fn new() -> Result<Self> {
        // SAFETY: only tries to dlopen the libraries.
        if !unsafe { cudarc::driver::sys::is_culib_present() } {
            return Err(Error::Runtime(
                "the NVIDIA driver library libcuda.so was not found".into(),
            ));
        }
        if !nvrtc_present() {
            return Err(Error::Runtime(NVRTC_MISSING.into()));
        }
        let count = CudaContext::device_count().map_err(driver_error("driver"))?;
        if count < 1 {
            return Err(Error::Runtime("no CUDA device is present".into()));
        }
        let context = CudaContext::new(0).map_err(driver_error("context"))?;
        let device_name = context.name().map_err(driver_error("device query"))?;
        let (major, minor) = context
            .compute_capability()
            .map_err(driver_error("device query"))?;
        let arch: &'static str = Box::leak(format!("compute_{major}{minor}").into_boxed_str());
        let ptx = compile_kernels(arch)?;
        let module = context
            .load_module(ptx)
            .map_err(driver_error("module load"))?;
        let function = |name: &str| {
            module
                .load_function(name)
                .map_err(driver_error("kernel lookup"))
        };
        Ok(CudaBackend {
            device_name: format!("{device_name} (sm_{major}{minor})"),
            stream: context.default_stream(),
            generate: function(KERNELS[0])?,
            reject_against_existing: function(KERNELS[1])?,
            split_voxels: function(KERNELS[2])?,
            reject_voxels: function(KERNELS[3])?,
            figures: Buffer::new(),
            cell_counts: Buffer::new(),
            cell_entries: Buffer::new(),
            voxels: Buffer::new(),
            split: Buffer::new(),
            voxel_count: 0,
            candidates: Buffer::new(),
            rejected: Buffer::new(),
        })
    }

    fn sync(&self) -> Result<()> {
        self.stream
            .synchronize()
            .map_err(driver_error("synchronize"))
    }
}

impl Backend for CudaBackend {
    fn name(&self) -> &'static str {
        "cuda"
    }

    fn device(&self) -> String {
        self.device_name.clone()
    }

    fn generate(&mut self, state: &mut PackingState, iteration: u64, count: usize) -> Result<()> {
        let stream = self.stream.clone();
        let candidates = self.candidates.ensure(&stream, count)?;
        let voxels = self.voxels.get()?;
        let (voxel_count, count32) = (self.voxel_count as u32, count as u32);
        let mut launch = stream.launch_builder(&self.generate);
        launch
            .arg(&state.params)
            .arg(voxels)
            .arg(&voxel_count)
            .arg(&iteration)
            .arg(&count32)
            .arg(candidates);
        // SAFETY: argument types match rsa_generate's signature; buffers hold the counts passed.
        unsafe { launch.launch(grid_for(count)) }
            .map_err(driver_error("launch of rsa_generate"))?;
        state.candidates.resize(count, Figure::default());
        self.sync()
    }

    fn reject_against_existing(&mut self, state: &mut PackingState) -> Result<()> {
        let stream = self.stream.clone();
        let count = state.candidates.len();
        let count32 = count as u32;
        let figures = self.figures.ensure(&stream, 1)?;
        let (counts, entries) = (self.cell_counts.get()?, self.cell_entries.get()?);
        let candidates = self.candidates.ensure(&stream, count)?;
        let mut launch = stream.launch_builder(&self.reject_against_existing);
        launch
            .arg(&state.params)
            .arg(&*figures)
            .arg(counts)
            .arg(entries)
            .arg(&count32)
            .arg(&mut *candidates);
        // SAFETY: argument types match; the grid only holds indices of uploaded figures.
        unsafe { launch.launch(grid_for(count)) }
            .map_err(driver_error("launch of rsa_reject_against_existing"))?;
        stream
            .memcpy_dtoh(&candidates.slice(..count), state.candidates.as_mut_slice())
            .map_err(driver_error("download of candidates"))?;
        self.sync()
    }

    fn figures_added(&mut self, state: &PackingState, first_new: usize) -> Result<()> {
        let stream = self.stream.clone();
        let total = state.figures.len();
        // grow by doubling so that appending stays cheap; keep what is already there
        if self.figures.slice.as_ref().is_none_or(|s| s.len() < total) {
            let capacity = (total * 2).max(1024);
            let mut grown = stream
                .alloc_zeros::<Figure>(capacity)
                .map_err(driver_error("allocation"))?;
            stream
                .memcpy_htod(&state.figures[..], &mut grown.slice_mut(..total))
                .map_err(driver_error("upload of figures"))?;
            self.figures.slice = Some(grown);
        } else if total > first_new {
            let figures = self.figures.ensure(&stream, total)?;
            stream
                .memcpy_htod(
                    &state.figures[first_new..],
                    &mut figures.slice_mut(first_new..total),
                )
                .map_err(driver_error("upload of figures"))?;
        }
        let counts = self.cell_counts.ensure(&stream, state.grid.counts.len())?;
        stream
            .memcpy_htod(
                &state.grid.counts[..],
                &mut counts.slice_mut(..state.grid.counts.len()),
            )
            .map_err(driver_error("upload of grid"))?;
        let entries = self
            .cell_entries
            .ensure(&stream, state.grid.entries.len())?;
        stream
            .memcpy_htod(
                &state.grid.entries[..],
                &mut entries.slice_mut(..state.grid.entries.len()),
            )
            .map_err(driver_error("upload of grid"))?;
        self.sync()
    }

    fn split_voxels(&mut self, state: &mut PackingState) -> Result<()> {
        let stream = self.stream.clone();
        let count = self.voxel_count;
        let count32 = count as u32;
        let split = self.split.ensure(&stream, count * 8)?;
        let voxels = self.voxels.get()?;
        let mut launch = stream.launch_builder(&self.split_voxels);
        launch
            .arg(&state.params)
            .arg(voxels)
            .arg(&count32)
            .arg(&mut *split);
        // SAFETY: `split` holds 8 voxels per parent.
        unsafe { launch.launch(grid_for(count)) }
            .map_err(driver_error("launch of rsa_split_voxels"))?;
        std::mem::swap(&mut self.voxels, &mut self.split);
        self.voxel_count = count * 8;
        self.sync()
    }

    fn reject_voxels(&mut self, state: &mut PackingState) -> Result<()> {
        let stream = self.stream.clone();
        let count = self.voxel_count;
        let count32 = count as u32;
        let rejected = self.rejected.ensure(&stream, count)?;
        let voxels = self.voxels.get()?;
        let figures = self.figures.ensure(&stream, 1)?;
        let (counts, entries) = (self.cell_counts.get()?, self.cell_entries.get()?);
        let mut launch = stream.launch_builder(&self.reject_voxels);
        launch
            .arg(&state.params)
            .arg(voxels)
            .arg(&count32)
            .arg(&*figures)
            .arg(counts)
            .arg(entries)
            .arg(&mut *rejected);
        // SAFETY: argument types match rsa_reject_voxels; one mark per voxel.
        unsafe { launch.launch(grid_for(count)) }
            .map_err(driver_error("launch of rsa_reject_voxels"))?;
        // the thesis squashes on the host: voxels and marks come back
        state.voxels.resize(count, Voxel::default());
        state.voxel_rejected.resize(count, 0);
        stream
            .memcpy_dtoh(&voxels.slice(..count), state.voxels.as_mut_slice())
            .map_err(driver_error("download of voxels"))?;
        stream
            .memcpy_dtoh(
                &rejected.slice(..count),
                state.voxel_rejected.as_mut_slice(),
            )
            .map_err(driver_error("download of voxel marks"))?;
        self.sync()
    }

    fn voxels_squashed(&mut self, state: &PackingState) -> Result<()> {
        let stream = self.stream.clone();
        let count = state.voxels.len();
        if count > 0 {
            let voxels = self.voxels.ensure(&stream, count)?;
            stream
                .memcpy_htod(&state.voxels[..], &mut voxels.slice_mut(..count))
                .map_err(driver_error("upload of voxels"))?;
        }
        self.voxel_count = count;
        // a new run starts with an empty grid: make sure the device has one
        if state.figures.is_empty() {
            self.figures_added(state, 0)?;
        }
        self.sync()
    }
}
