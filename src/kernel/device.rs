//! What a device must offer to run the kernels (the [`Device`] trait: buffers, a kernel launched
//! over a range of items, the scan, counters, timers), and the kernel table: one typed argument
//! struct per argument list of kernels/kernels.h and one [`Kernel`] constant per kernel, made by
//! build.rs from that header. The pipelines (src/pipeline/) are written once over `Device`; the
//! CPU emulation and CUDA (src/backend/) implement it.

use std::ffi::c_void;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use super::{Precision, PrecisionKind};
use crate::error::{Error, Result};

/// Plain data that crosses to a device as bytes: numbers and the `#[repr(C)]` structs of
/// kernels/rsa.h.
///
/// # Safety
/// Every bit pattern of the type's size, all zeros included, is a valid value, and it has no
/// padding that a copy must not read.
pub unsafe trait Element: Copy + Default + Send + Sync + 'static {}

// SAFETY: numbers; the structs of rsa.h are numbers of one width each (no padding).
unsafe impl Element for u8 {}
unsafe impl Element for u32 {}
unsafe impl Element for u64 {}
unsafe impl Element for super::Figure {}
unsafe impl Element for super::Voxel {}
unsafe impl Element for super::single::Figure {}
unsafe impl Element for super::single::Voxel {}

/// The raw C function of a kernel on the host (kernels/cpu.c): the items [first, first + count).
pub type HostRange = unsafe extern "C" fn(*const c_void, *const c_void, u32, u32);

/// One packing of a batched launch (kernels/kernels.h, RsaBatchEntry): its items fill the blocks
/// from `first_block` on.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BatchEntry {
    pub first_block: u32,
    pub items: u32,
}

// SAFETY: two u32, no padding.
unsafe impl Element for BatchEntry {}

impl BatchEntry {
    /// The entries of packings of `items` items each, and the blocks they fill in all: each
    /// packing starts a block of its own.
    pub fn layout(items: &[u32]) -> (Vec<BatchEntry>, u32) {
        let block = super::RSA_BLOCK_SIZE;
        let mut blocks = 0u32;
        let entries = items
            .iter()
            .map(|&items| {
                let entry = BatchEntry {
                    first_block: blocks,
                    items,
                };
                blocks += items.div_ceil(block);
                entry
            })
            .collect();
        (entries, blocks)
    }
}

/// The raw C function of a kernel's batched form on the host (kernels/cpu.c,
/// rsa_cpu_batch_<name>): the blocks [first_block, first_block + blocks) of a batch of `count`
/// packings.
pub type HostBatchRange =
    unsafe extern "C" fn(*const BatchEntry, *const c_void, *const c_void, u32, u32, u32);

/// A kernel of kernels/kernels.h.
pub struct KernelInfo {
    /// its `__global__` name in stages.cu ...
    pub name: &'static str,
    /// ... and its batched form's (several packings in one launch)
    pub batch_name: &'static str,
    /// its place in kernels.h (and in [`ALL`])
    pub index: usize,
    /// the bytes of its argument struct (the GPU's second kernel parameter)
    pub arguments_size: usize,
    /// its range function in the double and the single build of cpu.c ...
    pub host: [HostRange; 2],
    /// ... and its batched form's
    pub batch_host: [HostBatchRange; 2],
}

impl KernelInfo {
    /// The range function of `precision`'s build.
    pub fn host(&self, precision: PrecisionKind) -> HostRange {
        match precision {
            PrecisionKind::F64 => self.host[0],
            PrecisionKind::F32 => self.host[1],
        }
    }

    /// The batched range function of `precision`'s build.
    pub fn batch_host(&self, precision: PrecisionKind) -> HostBatchRange {
        match precision {
            PrecisionKind::F64 => self.batch_host[0],
            PrecisionKind::F32 => self.batch_host[1],
        }
    }
}

/// A kernel whose arguments are the list `L` (a marker type of the generated table): only
/// arguments of that list launch it.
pub struct Kernel<L> {
    info: KernelInfo,
    list: PhantomData<fn() -> L>,
}

impl<L> Kernel<L> {
    pub const fn new(info: KernelInfo) -> Self {
        Kernel {
            info,
            list: PhantomData,
        }
    }

    pub const fn info(&self) -> &KernelInfo {
        &self.info
    }
}

/// The filled arguments of one argument list, for device `D` in build `P`.
pub trait Arguments<D: Device + ?Sized, P: Precision> {
    /// which kernels take them
    type List;
    /// their C layout, with the device's addresses of the buffers
    type Raw: Copy;
    fn raw(&mut self) -> Self::Raw;
}

/// The timer marks a device keeps ([`Device::mark`]): the device pipeline's stage boundaries,
/// before stage A and after A, B, C and E.
pub const MARKS: usize = 5;

/// When a packing must stop launching: an interrupt (the signal handler's flag) or a deadline
/// (`--max-seconds`). Once it is due, every device refuses the next launch ([`launch`] answers
/// [`Error::Stopped`]) and the CPU emulation also leaves the launch in progress after the range
/// of items it is on, so a stop is honoured within a fraction of a second even inside a long
/// iteration; the pipeline then abandons the iteration and is back at its state before it
/// ([`crate::pipeline::Pipeline::step`]).
#[derive(Clone, Debug, Default)]
pub struct Stop {
    pub interrupt: Option<Arc<AtomicBool>>,
    pub deadline: Option<Instant>,
    /// due once this many more checks have been made (a test's way to stop at a chosen point
    /// inside an iteration: every launch checks once, and the CPU once per range of items)
    pub after_checks: Option<Arc<AtomicU64>>,
}

impl Stop {
    /// Whether the packing must stop now.
    pub fn due(&self) -> bool {
        if self
            .interrupt
            .as_ref()
            .is_some_and(|flag| flag.load(Ordering::Relaxed))
        {
            return true;
        }
        if self
            .deadline
            .is_some_and(|deadline| Instant::now() >= deadline)
        {
            return true;
        }
        self.after_checks.as_ref().is_some_and(|left| {
            // saturating: once at zero it stays due
            left.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1))
                .is_err()
        })
    }
}

/// Where the kernels run: the CPU emulation (host memory, rayon over the range functions) or a
/// GPU (its memory, the kernels of stages.cu). Every call is in order: a device may run them
/// asynchronously, and then the reads ([`Device::download`], [`Device::read_counters`]) wait.
pub trait Device {
    /// `len` elements of `T` in the device's memory
    type Buffer<T: Element>;

    /// "cpu" or "cuda"
    fn name(&self) -> &'static str;
    /// `len` zeroed elements.
    fn alloc<T: Element>(&mut self, len: usize) -> Result<Self::Buffer<T>>;
    /// How many elements the buffer holds.
    fn capacity<T: Element>(buffer: &Self::Buffer<T>) -> usize;
    /// The address a kernel reads the buffer at (a host pointer, or a device address).
    fn address<T: Element>(buffer: &Self::Buffer<T>) -> u64;
    /// The address a kernel writes the buffer at.
    fn address_mut<T: Element>(buffer: &mut Self::Buffer<T>) -> u64;
    /// `buffer[at..at + data.len()]` becomes `data`.
    fn upload<T: Element>(
        &mut self,
        data: &[T],
        buffer: &mut Self::Buffer<T>,
        at: usize,
    ) -> Result<()>;
    /// `out` becomes `buffer[..len]` (waits for the work before it).
    fn download<T: Element>(
        &mut self,
        buffer: &Self::Buffer<T>,
        len: usize,
        out: &mut Vec<T>,
    ) -> Result<()>;
    /// `to[to_index..to_index + len]` becomes `from[from_index..from_index + len]`.
    fn copy<T: Element>(
        &mut self,
        from: &Self::Buffer<T>,
        from_index: usize,
        to: &mut Self::Buffer<T>,
        to_index: usize,
        len: usize,
    ) -> Result<()>;
    /// `buffer[begin..end]` becomes zeros.
    fn zero<T: Element>(
        &mut self,
        buffer: &mut Self::Buffer<T>,
        begin: usize,
        end: usize,
    ) -> Result<()>;
    /// Runs one kernel launch ([`RawLaunch`]).
    ///
    /// # Safety
    /// The launch's pointers are valid for the call, and the buffers they name hold every
    /// element the kernel indexes for its items.
    unsafe fn launch_raw(&mut self, launch: RawLaunch<'_>) -> Result<()>;
    /// Runs one kernel over the items of several packings in one launch ([`RawBatch`]); says
    /// for each packing whether its stop came during the launch (its launch is then cut short,
    /// as [`Error::Stopped`] says of a launch alone).
    ///
    /// # Safety
    /// As [`Device::launch_raw`], for each packing of the batch.
    unsafe fn launch_batch_raw(&mut self, batch: RawBatch<'_>) -> Result<Vec<bool>>;
    /// Exclusive prefix sum of `data[..count]` in place. (Integer sums: the result does not
    /// depend on how the work is split, so every device gives the same.)
    fn scan(&mut self, data: &mut Self::Buffer<u32>, count: usize) -> Result<()>;
    /// [`Device::scan`] of several arrays at once (the lanes' scans): each (address, count) is
    /// the address of one of this device's u32 buffers ([`Device::address_mut`]) and the
    /// length of its part to scan.
    ///
    /// # Safety
    /// Each address is that of a live buffer of at least `count` elements, and no two overlap.
    unsafe fn scan_batch_raw(&mut self, scans: &[(u64, usize)]) -> Result<()>;
    /// The counters (kernels/rsa.h, RSA_COUNTER_*): one copy, one wait.
    fn read_counters<const N: usize>(&mut self, counters: &Self::Buffer<u32>) -> Result<[u32; N]>;
    /// Waits for all work so far.
    fn synchronize(&mut self) -> Result<()>;
    /// Records timer `index` after the work so far (the pipeline's stage boundaries).
    fn mark(&mut self, index: usize) -> Result<()>;
    /// Seconds between two marks (both complete by now).
    fn seconds_between(&mut self, from: usize, to: usize) -> Result<f64>;
    /// From now on, launches check `stop` ([`Stop`]).
    fn watch(&mut self, stop: Stop);
    /// What launches check.
    fn stop(&self) -> &Stop;
}

/// One launch as a device receives it: `kernel` of `precision`'s build over `items` items, with
/// `params` and `arguments` pointing at that build's Params and at the kernel's raw argument
/// struct.
pub struct RawLaunch<'a> {
    pub kernel: &'a KernelInfo,
    pub precision: PrecisionKind,
    pub params: *const c_void,
    /// the bytes of that build's Params
    pub params_size: usize,
    pub arguments: *const c_void,
    pub items: usize,
}

/// One batched launch: `kernel` of `precision`'s build over the packings of `entries`
/// ([`BatchEntry::layout`]), `params` and `arguments` pointing at that many Params and raw
/// argument structs side by side (C's arrays of them).
pub struct RawBatch<'a> {
    pub kernel: &'a KernelInfo,
    pub precision: PrecisionKind,
    pub entries: &'a [BatchEntry],
    /// the blocks the entries fill
    pub blocks: u32,
    pub params: *const c_void,
    pub arguments: *const c_void,
    /// each packing's stop: a device that checks for stops during a launch (the CPU
    /// emulation, per block) leaves the rest of a packing whose stop is due, and only that one
    pub stops: &'a [Stop],
}

/// Build P's Params, as its kernels get them (so that a launch knows its build).
#[derive(Clone, Copy)]
pub struct KernelParams<P: Precision>(pub P::Params);

impl<P: Precision> KernelParams<P> {
    /// The kernels' parameters for the host's (double, world units).
    pub fn of(host: &super::Params) -> Self {
        KernelParams(P::kernel_params(host))
    }
}

/// Launches `kernel` over `items` items with `arguments`: the one way a pipeline runs a kernel.
/// The argument struct names every argument of the kernel's list, so a missing, extra or
/// mistyped argument does not compile, and only a kernel of that list takes it.
pub fn launch<D: Device + ?Sized, P: Precision, A: Arguments<D, P>>(
    device: &mut D,
    kernel: &Kernel<A::List>,
    params: &KernelParams<P>,
    arguments: A,
    items: usize,
) -> Result<()> {
    if device.stop().due() {
        return Err(Error::Stopped);
    }
    let params = &params.0;
    let mut arguments = arguments;
    let raw = arguments.raw();
    // SAFETY: `params` is build P's Params and `raw` the kernel's argument struct (the list
    // type ties them); the pipelines size every buffer for the items they launch.
    unsafe {
        device.launch_raw(RawLaunch {
            kernel: kernel.info(),
            precision: P::KIND,
            params: (params as *const P::Params).cast(),
            params_size: std::mem::size_of::<P::Params>(),
            arguments: (&raw as *const A::Raw).cast(),
            items,
        })
    }
}

include!(concat!(env!("OUT_DIR"), "/kernel_table.rs"));

extern "C" {
    fn rsa_cpu_argument_sizes(sizes: *mut u32, capacity: u32) -> u32;
}

/// C's sizes of the argument structs, in kernels.h's order (for the layout test): as many as C
/// has, however many the Rust side has.
pub fn c_argument_sizes() -> Vec<usize> {
    let mut sizes = vec![0u32; ARGUMENT_SIZES.len()];
    // SAFETY: C writes at most `capacity` sizes into the buffer, which holds that many.
    let n = unsafe { rsa_cpu_argument_sizes(sizes.as_mut_ptr(), sizes.len() as u32) } as usize;
    if n > sizes.len() {
        sizes.resize(n, 0);
        // SAFETY: as above, now with room for all n.
        unsafe { rsa_cpu_argument_sizes(sizes.as_mut_ptr(), n as u32) };
    }
    sizes.truncate(n);
    sizes.into_iter().map(|s| s as usize).collect()
}
