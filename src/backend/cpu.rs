//! The CPU emulation: the kernels' range functions (kernels/cpu.c, the per-item bodies of
//! kernels/kernels.h compiled by the host C compiler, build.rs) run over ranges of items on all
//! cores, host memory playing the device's. Ranges play the part of CUDA blocks; the results do
//! not depend on how the items are split. Both pipelines run here as they run on the GPU: this
//! file only implements [`Device`].

use std::ffi::c_void;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use super::Backend;
use crate::error::{Error, Result};
use crate::kernel::device::{
    BatchEntry, Device, Element, HostBatchRange, HostRange, RawBatch, RawLaunch, Stop, MARKS,
};
use crate::kernel::PrecisionKind;
pub use crate::kernel::{figures_overlap, philox, sincos, voxel_blocked_by};
use crate::pipeline::{self, Pipeline, PipelineRequest};

/// Items per rayon task: large enough to amortise scheduling, small enough to balance load.
const CHUNK: usize = 256;

/// `len` elements of zero bytes from the allocator's zeroed memory, or None when the memory is
/// not there (a failed allocation is an error, not an abort). Large blocks come from the
/// operating system already zero and are not written twice (`vec![T::default(); len]` wrote
/// every byte of the voxel arrays once before the kernels wrote them again: 1% of the thesis
/// case's instructions).
fn zeroed<T: Element>(len: usize) -> Option<Vec<T>> {
    let layout = std::alloc::Layout::array::<T>(len).ok()?;
    if layout.size() == 0 {
        return Some(Vec::new());
    }
    // SAFETY: the layout's size is not zero.
    let pointer = unsafe { std::alloc::alloc_zeroed(layout) }.cast::<T>();
    if pointer.is_null() {
        return None;
    }
    // SAFETY: the global allocator gave `pointer` for an array of `len` T (the layout a Vec of
    // capacity `len` has), and its zero bytes are `len` valid values (Element's contract).
    Some(unsafe { Vec::from_raw_parts(pointer, len, len) })
}

/// Exclusive prefix sum in place; returns the total. (Integer sums: the result does not depend
/// on how the work is split, so it equals the GPU's scan.)
pub fn exclusive_scan(data: &mut [u32]) -> u32 {
    const PART: usize = 1 << 16;
    let totals: Vec<u32> = data
        .par_chunks(PART)
        .map(|part| part.iter().fold(0u32, |sum, v| sum.wrapping_add(*v)))
        .collect();
    let mut offsets = Vec::with_capacity(totals.len());
    let mut total = 0u32;
    for t in totals {
        offsets.push(total);
        total = total.wrapping_add(t);
    }
    data.par_chunks_mut(PART)
        .zip(offsets)
        .for_each(|(part, mut running)| {
            for v in part {
                let value = *v;
                *v = running;
                running = running.wrapping_add(value);
            }
        });
    total
}

/// Host memory as a device's: buffers are vectors, a launch is the kernel's range function over
/// CHUNK-sized ranges on all cores, and the timers are the host's clock.
pub struct CpuDevice {
    marks: [Instant; MARKS],
    stop: Stop,
}

impl Default for CpuDevice {
    fn default() -> Self {
        CpuDevice {
            marks: [Instant::now(); MARKS],
            stop: Stop::default(),
        }
    }
}

/// The launch's pointers, shared by the threads as a CUDA grid shares device memory: every item
/// writes only its own elements, or goes through the kernels' atomics.
#[derive(Clone, Copy)]
struct LaunchPointers {
    params: *const c_void,
    arguments: *const c_void,
}
// SAFETY: see above; the pointees outlive the parallel loop.
unsafe impl Send for LaunchPointers {}
unsafe impl Sync for LaunchPointers {}

impl LaunchPointers {
    /// The items [first, first + count) (a method, so that closures capture the whole Sync
    /// struct, not its raw fields).
    ///
    /// # Safety
    /// As [`Device::launch_raw`].
    unsafe fn run(self, range: HostRange, first: usize, count: usize) {
        range(self.params, self.arguments, first as u32, count as u32)
    }
}

/// A batched launch's pointers, shared by the threads as [`LaunchPointers`] are.
#[derive(Clone, Copy)]
struct BatchPointers {
    entries: *const BatchEntry,
    count: u32,
    params: *const c_void,
    arguments: *const c_void,
}
// SAFETY: as LaunchPointers.
unsafe impl Send for BatchPointers {}
unsafe impl Sync for BatchPointers {}

impl BatchPointers {
    /// The blocks [first, first + count) of the batch.
    ///
    /// # Safety
    /// As [`Device::launch_batch_raw`].
    unsafe fn run(self, range: HostBatchRange, first: u32, count: u32) {
        range(
            self.entries,
            self.params,
            self.arguments,
            self.count,
            first,
            count,
        )
    }
}

impl CpuDevice {
    /// Runs `task(first, count)` over `0..total` in parts of `part` on all cores until a stop
    /// is due (then the parts not yet begun are left: [`Error::Stopped`]).
    fn parallel(
        &self,
        total: usize,
        part: usize,
        task: impl Fn(usize, usize) + Sync,
    ) -> Result<()> {
        // A stop that comes during the launch leaves the ranges not yet begun (one long
        // iteration of a many-disk shape is minutes on two cores); the pipeline then abandons
        // the iteration, so what the ranges already wrote is never used.
        let stopped = AtomicBool::new(false);
        let stop = &self.stop;
        (0..total.div_ceil(part)).into_par_iter().for_each(|chunk| {
            if stopped.load(Ordering::Relaxed) || stop.due() {
                stopped.store(true, Ordering::Relaxed);
                return;
            }
            let first = chunk * part;
            task(first, part.min(total - first));
        });
        match stopped.into_inner() {
            true => Err(Error::Stopped),
            false => Ok(()),
        }
    }
}

impl Device for CpuDevice {
    type Buffer<T: Element> = Vec<T>;

    fn name(&self) -> &'static str {
        "cpu"
    }

    fn alloc<T: Element>(&mut self, len: usize) -> Result<Vec<T>> {
        zeroed(len).ok_or_else(|| {
            Error::Failed(format!(
                "the CPU emulation could not allocate {len} elements of {} bytes (out of memory; \
                 a smaller --world or --voxel-cap needs less)",
                std::mem::size_of::<T>()
            ))
        })
    }

    fn capacity<T: Element>(buffer: &Vec<T>) -> usize {
        buffer.len()
    }

    fn address<T: Element>(buffer: &Vec<T>) -> u64 {
        buffer.as_ptr() as u64
    }

    fn address_mut<T: Element>(buffer: &mut Vec<T>) -> u64 {
        buffer.as_mut_ptr() as u64
    }

    fn upload<T: Element>(&mut self, data: &[T], buffer: &mut Vec<T>, at: usize) -> Result<()> {
        buffer[at..at + data.len()].copy_from_slice(data);
        Ok(())
    }

    fn download<T: Element>(
        &mut self,
        buffer: &Vec<T>,
        len: usize,
        out: &mut Vec<T>,
    ) -> Result<()> {
        out.clear();
        out.extend_from_slice(&buffer[..len]);
        Ok(())
    }

    fn copy<T: Element>(
        &mut self,
        from: &Vec<T>,
        from_index: usize,
        to: &mut Vec<T>,
        to_index: usize,
        len: usize,
    ) -> Result<()> {
        to[to_index..to_index + len].copy_from_slice(&from[from_index..from_index + len]);
        Ok(())
    }

    fn zero<T: Element>(&mut self, buffer: &mut Vec<T>, begin: usize, end: usize) -> Result<()> {
        buffer[begin..end].fill(T::default());
        Ok(())
    }

    unsafe fn launch_raw(&mut self, launch: RawLaunch<'_>) -> Result<()> {
        let range = launch.kernel.host(launch.precision);
        let items = launch.items;
        let pointers = LaunchPointers {
            params: launch.params,
            arguments: launch.arguments,
        };
        self.parallel(items, CHUNK, |first, count| {
            // SAFETY: the caller's contract (launch_raw): valid pointers, buffers that hold
            // every element these items index.
            unsafe { pointers.run(range, first, count) }
        })
    }

    unsafe fn launch_batch_raw(&mut self, batch: RawBatch<'_>) -> Result<Vec<bool>> {
        let range = batch.kernel.batch_host(batch.precision);
        let pointers = BatchPointers {
            entries: batch.entries.as_ptr(),
            count: batch.entries.len() as u32,
            params: batch.params,
            arguments: batch.arguments,
        };
        // a block (RSA_BLOCK_SIZE items, of one packing) per task; a packing whose stop comes
        // during the launch leaves its blocks not yet begun, as a launch alone does (parallel)
        let stopped: Vec<AtomicBool> = batch.entries.iter().map(|_| false.into()).collect();
        (0..batch.blocks).into_par_iter().for_each(|block| {
            // the packing whose blocks hold `block` (the entries are in block order)
            let packing = batch
                .entries
                .partition_point(|e| e.first_block <= block)
                .saturating_sub(1);
            if stopped[packing].load(Ordering::Relaxed)
                || batch.stops.get(packing).is_some_and(Stop::due)
            {
                stopped[packing].store(true, Ordering::Relaxed);
                return;
            }
            // SAFETY: the caller's contract (launch_batch_raw), for every packing.
            unsafe { pointers.run(range, block, 1) }
        });
        Ok(stopped.into_iter().map(AtomicBool::into_inner).collect())
    }

    fn scan(&mut self, data: &mut Vec<u32>, count: usize) -> Result<()> {
        exclusive_scan(&mut data[..count]);
        Ok(())
    }

    unsafe fn scan_batch_raw(&mut self, scans: &[(u64, usize)]) -> Result<()> {
        for &(address, count) in scans {
            // SAFETY: the caller's: a live buffer of this device (a Vec's elements, whose
            // address is the host address) with at least `count` elements, overlapping no other.
            let data = unsafe { std::slice::from_raw_parts_mut(address as *mut u32, count) };
            exclusive_scan(data);
        }
        Ok(())
    }

    fn read_counters<const N: usize>(&mut self, counters: &Vec<u32>) -> Result<[u32; N]> {
        let mut values = [0u32; N];
        values.copy_from_slice(&counters[..N]);
        Ok(values)
    }

    fn synchronize(&mut self) -> Result<()> {
        Ok(())
    }

    fn mark(&mut self, index: usize) -> Result<()> {
        self.marks[index] = Instant::now();
        Ok(())
    }

    fn seconds_between(&mut self, from: usize, to: usize) -> Result<f64> {
        Ok(self.marks[to]
            .saturating_duration_since(self.marks[from])
            .as_secs_f64())
    }

    fn watch(&mut self, stop: Stop) {
        self.stop = stop;
    }

    fn stop(&self) -> &Stop {
        &self.stop
    }
}

#[derive(Default)]
pub struct CpuBackend;

impl CpuBackend {
    pub fn new() -> Self {
        CpuBackend
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn device(&self) -> String {
        format!("CPU emulation, {} threads", rayon::current_num_threads())
    }

    fn free_memory(&self) -> Option<u64> {
        crate::memory::available_host_memory()
    }

    /// The CPU's FP64 runs at its FP32 rate per element of work that matters here.
    fn auto_precision(&self) -> PrecisionKind {
        PrecisionKind::F64
    }

    fn pipeline(&mut self, request: PipelineRequest) -> Result<Box<dyn Pipeline + '_>> {
        pipeline::on_device(CpuDevice::default(), request)
    }
}

impl super::lanes::LaneHost for CpuBackend {
    type Device = CpuDevice;
    /// the CPU emulation runs every build (each launch names its precision)
    type Build = ();

    fn build(&self, _request: &PipelineRequest) {}

    fn device_for(&mut self, _request: &PipelineRequest) -> Result<CpuDevice> {
        Ok(CpuDevice::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::Voxel;

    #[test]
    fn buffers_start_zero_and_memory_that_is_not_there_is_an_error() {
        let mut device = CpuDevice::default();
        let voxels: Vec<Voxel> = device.alloc(100_000).unwrap();
        assert_eq!(voxels.len(), 100_000);
        assert!(voxels
            .iter()
            .all(|v| v.x == 0.0 && v.y == 0.0 && v.angle == 0.0));
        let none: Vec<u32> = device.alloc(0).unwrap();
        assert!(none.is_empty());
        // more bytes than an array may have, and more than the allocator gives (about 7e18):
        // refused with a message, not an abort
        for len in [usize::MAX / 4, usize::MAX / 64] {
            let error = device.alloc::<Voxel>(len).unwrap_err();
            assert!(error.to_string().contains("could not allocate"), "{error}");
        }
    }
}
