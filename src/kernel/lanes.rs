//! Several packings in one launch: the packings a series runs side by side become lanes of one
//! shared [`Device`]. Each lane is a `Device` to its packing's pipeline, which runs unchanged;
//! its buffers are the shared device's, and everything but a kernel-table launch goes straight
//! to the shared device in the lane's order. A table launch parks until every lane with a
//! packing in progress has parked one or is waiting for the device; then the parked launches of
//! the kernel first in the table are issued, as one batched launch (kernels/kernels.h,
//! RsaBatchEntry), and the others stay parked. The table lists the kernels in the order an
//! iteration launches them, so the lanes behind catch up with those ahead and from then on go
//! in step, each launch one batched launch for all (a packing that starts, or one whose stage C
//! needed a round more, falls in again within an iteration). When no lane has made progress for
//! [`GATHER`] while one is busy on the host (writing a checkpoint, say), every parked launch is
//! issued, so that it delays no one. The per-item bodies run over each packing's own Params,
//! arguments and buffers, so every packing is bit for bit the one made alone. A lane's packing
//! waits for its launch to be issued (not run), so its order on the shared device is its own.

use std::ffi::c_void;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::device::{BatchEntry, Device, Element, RawBatch, RawLaunch, Stop, ALL};
use super::PrecisionKind;
use crate::error::{Error, Result};

/// How long the parked launches wait without progress, while a lane is busy on the host, before
/// they are issued without it.
const GATHER: Duration = Duration::from_micros(200);

/// What a lane has parked: a table launch or a scan, at its place in the iteration (`order`:
/// twice the kernel's index in the table, or for a scan one more than its lane's last kernel's).
struct Parked {
    ticket: u64,
    order: usize,
    work: Work,
}

enum Work {
    Launch(Launch),
    /// the scan of `count` u32 at `address` (Device::scan_batch_raw)
    Scan {
        address: u64,
        count: usize,
    },
}

/// A table launch: its kernel, build, items, and copies of its Params and argument struct (in
/// 8-byte words: C's alignment of both).
struct Launch {
    kernel: usize,
    precision: PrecisionKind,
    items: u32,
    params: Vec<u64>,
    params_size: usize,
    arguments: Vec<u64>,
    /// the lane's stop, for a device that checks it during the launch
    stop: Stop,
}

impl Parked {
    /// What may go in one batched launch: one kernel in one build, or scans at one place.
    fn group(&self) -> (usize, bool) {
        match &self.work {
            Work::Launch(launch) => (self.order, launch.precision == PrecisionKind::F32),
            Work::Scan { .. } => (self.order, false),
        }
    }
}

/// What became of a parked launch once issued.
#[derive(Clone)]
enum Outcome {
    Done,
    /// its packing's stop came during the launch (Error::Stopped)
    Stopped,
    Failed(String),
}

impl Outcome {
    fn of(result: Result<()>) -> Self {
        match result {
            Ok(()) => Outcome::Done,
            Err(Error::Stopped) => Outcome::Stopped,
            Err(error) => Outcome::Failed(error.to_string()),
        }
    }

    fn into_result(self) -> Result<()> {
        match self {
            Outcome::Done => Ok(()),
            Outcome::Stopped => Err(Error::Stopped),
            Outcome::Failed(message) => Err(Error::Failed(message)),
        }
    }
}

/// The launches parked and what became of those issued.
#[derive(Default)]
struct Queue {
    /// lanes with a packing in progress
    active: usize,
    /// lanes waiting for the device (a download, a counter read): each will be back soon, so
    /// the parked wait for them beyond GATHER (they wait on work already issued, not on the
    /// parked launches)
    on_device: usize,
    parked: Vec<Parked>,
    /// issued launches' outcomes, by ticket, until their lanes collect them
    issued: Vec<(u64, Outcome)>,
    next_ticket: u64,
    /// when a lane last parked, was issued a launch or came back from the device
    progress: Option<Instant>,
    /// batched launches issued, and the launches in them (for tests and traces)
    batches: u64,
    batched_launches: u64,
}

/// The device the lanes share.
pub struct Shared<D: Device> {
    device: Mutex<D>,
    queue: Mutex<Queue>,
    wake: Condvar,
    /// the operations the lanes' pipelines asked for that a device of their own would have
    /// made (launches, scans, copies, counter reads, event records), and those the shared
    /// device made for them
    asked: AtomicU64,
    made: AtomicU64,
}

impl<D: Device> Shared<D> {
    pub fn new(device: D) -> Arc<Self> {
        Arc::new(Shared {
            device: Mutex::new(device),
            queue: Mutex::new(Queue::default()),
            wake: Condvar::new(),
            asked: AtomicU64::new(0),
            made: AtomicU64::new(0),
        })
    }

    /// The device operations the lanes asked for so far, and those the shared device made.
    pub fn operations(&self) -> (u64, u64) {
        (
            self.asked.load(Ordering::Relaxed),
            self.made.load(Ordering::Relaxed),
        )
    }

    /// The shared device, for one operation that it makes as asked.
    fn device_for_one(&self) -> MutexGuard<'_, D> {
        self.asked.fetch_add(1, Ordering::Relaxed);
        self.made.fetch_add(1, Ordering::Relaxed);
        self.device()
    }

    /// Batched launches issued so far, and the launches they held.
    pub fn batches(&self) -> (u64, u64) {
        let queue = lock(&self.queue);
        (queue.batches, queue.batched_launches)
    }

    fn device(&self) -> MutexGuard<'_, D> {
        lock(&self.device)
    }

    /// Issues the parked work first in the iteration (`all`: all parked work): the launches of
    /// one kernel and build together as one batched launch (a lone one as itself), the scans of
    /// one place as one batched scan. Called with the queue locked.
    fn issue(&self, queue: &mut Queue, all: bool) {
        let mut parked = std::mem::take(&mut queue.parked);
        parked.sort_by_key(|p| (p.group(), p.ticket));
        let mut device = self.device();
        let mut rest = &parked[..];
        while let Some(first) = rest.first() {
            let same = rest
                .iter()
                .take_while(|p| p.group() == first.group())
                .count();
            let (group, later) = rest.split_at(same);
            rest = later;
            let outcomes = issue_group(&mut *device, group);
            self.made.fetch_add(1, Ordering::Relaxed);
            if group.len() > 1 {
                queue.batches += 1;
                queue.batched_launches += group.len() as u64;
            }
            queue
                .issued
                .extend(group.iter().map(|p| p.ticket).zip(outcomes));
            if !all {
                break;
            }
        }
        let issued = parked.len() - rest.len();
        queue.parked = parked.into_iter().skip(issued).collect();
        queue.progress = Some(Instant::now());
    }
}

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    // a lane that panicked left nothing half-done that the others read: go on
    mutex
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Issues `group` (launches of one kernel and build, or scans) on `device`: alone, or as one
/// batched launch; what became of each of the group.
fn issue_group<D: Device>(device: &mut D, group: &[Parked]) -> Vec<Outcome> {
    if let Work::Scan { .. } = group[0].work {
        let scans: Vec<(u64, usize)> = group
            .iter()
            .filter_map(|p| match p.work {
                Work::Scan { address, count } => Some((address, count)),
                Work::Launch { .. } => None,
            })
            .collect();
        // SAFETY: each lane's buffer, borrowed by its Lane::scan until this is issued
        let result = unsafe { device.scan_batch_raw(&scans) };
        return vec![Outcome::of(result); group.len()];
    }
    let launches: Vec<&Launch> = group
        .iter()
        .filter_map(|p| match &p.work {
            Work::Launch(launch) => Some(launch),
            Work::Scan { .. } => None,
        })
        .collect();
    let first = launches[0];
    let kernel = ALL[first.kernel];
    if let [only] = launches[..] {
        // the lane's stop, for a device that checks it during the launch (the CPU's)
        device.watch(only.stop.clone());
        // SAFETY: the copies of the lane's Params and arguments, whose buffers its pipeline
        // keeps alive and untouched until the launch is issued and after (in stream order).
        let result = unsafe {
            device.launch_raw(RawLaunch {
                kernel,
                precision: only.precision,
                params: only.params.as_ptr().cast::<c_void>(),
                params_size: only.params_size,
                arguments: only.arguments.as_ptr().cast::<c_void>(),
                items: only.items as usize,
            })
        };
        device.watch(Stop::default());
        return vec![Outcome::of(result)];
    }
    let mut params: Vec<u8> = Vec::with_capacity(launches.len() * first.params_size);
    let mut arguments: Vec<u8> = Vec::with_capacity(launches.len() * kernel.arguments_size);
    for launch in &launches {
        params.extend_from_slice(&words_as_bytes(&launch.params)[..first.params_size]);
        arguments.extend_from_slice(&words_as_bytes(&launch.arguments)[..kernel.arguments_size]);
    }
    let params = aligned(&params);
    let arguments = aligned(&arguments);
    let items: Vec<u32> = launches.iter().map(|l| l.items).collect();
    let stops: Vec<Stop> = launches.iter().map(|l| l.stop.clone()).collect();
    let (entries, blocks) = BatchEntry::layout(&items);
    // SAFETY: as above, for every packing of the group; `params` and `arguments` hold C's
    // arrays of them (each struct's size is a multiple of its alignment, at most 8).
    let result = unsafe {
        device.launch_batch_raw(RawBatch {
            kernel,
            precision: first.precision,
            entries: &entries,
            blocks,
            params: params.as_ptr().cast::<c_void>(),
            arguments: arguments.as_ptr().cast::<c_void>(),
            stops: &stops,
        })
    };
    match result {
        Ok(stopped) => stopped
            .into_iter()
            .map(|s| if s { Outcome::Stopped } else { Outcome::Done })
            .collect(),
        Err(error) => vec![Outcome::of(Err(error)); group.len()],
    }
}

/// `bytes` in 8-byte words (so that C may read doubles and addresses from them).
fn aligned(bytes: &[u8]) -> Vec<u64> {
    let mut words = vec![0u64; bytes.len().div_ceil(8)];
    words_as_bytes_mut(&mut words)[..bytes.len()].copy_from_slice(bytes);
    words
}

/// A copy of the `size` bytes at `from`, in 8-byte words.
///
/// # Safety
/// `from` points at `size` readable bytes.
unsafe fn copy_words(from: *const c_void, size: usize) -> Vec<u64> {
    // SAFETY: the caller's.
    aligned(unsafe { std::slice::from_raw_parts(from.cast::<u8>(), size) })
}

fn words_as_bytes(words: &[u64]) -> &[u8] {
    // SAFETY: any u64 is 8 readable bytes.
    unsafe { std::slice::from_raw_parts(words.as_ptr().cast(), words.len() * 8) }
}

fn words_as_bytes_mut(words: &mut [u64]) -> &mut [u8] {
    // SAFETY: any 8 bytes are a u64.
    unsafe { std::slice::from_raw_parts_mut(words.as_mut_ptr().cast(), words.len() * 8) }
}

/// One packing's view of the shared device. Its stage timers are not kept (the marks of several
/// packings on one stream would time each other's work): [`Device::seconds_between`] is 0.
pub struct Lane<D: Device> {
    shared: Arc<Shared<D>>,
    stop: Stop,
    /// the table index of its last launch (a scan's place follows it)
    last_kernel: usize,
}

impl<D: Device> Lane<D> {
    /// A lane with a packing in progress until it is dropped.
    pub fn new(shared: Arc<Shared<D>>) -> Self {
        lock(&shared.queue).active += 1;
        Lane {
            shared,
            stop: Stop::default(),
            last_kernel: 0,
        }
    }

    /// Parks `work` at its place `order` until it is issued (see the module's header); what
    /// became of it.
    fn park(&self, order: usize, work: Work) -> Result<()> {
        self.shared.asked.fetch_add(1, Ordering::Relaxed);
        let shared = &*self.shared;
        let mut queue = lock(&shared.queue);
        let ticket = queue.next_ticket;
        queue.next_ticket += 1;
        queue.parked.push(Parked {
            ticket,
            order,
            work,
        });
        queue.progress = Some(Instant::now());
        loop {
            if let Some(at) = queue.issued.iter().position(|(t, _)| *t == ticket) {
                let (_, outcome) = queue.issued.swap_remove(at);
                return outcome.into_result();
            }
            if queue.parked.len() >= queue.active {
                // every lane is here: the kernel first in the table goes, the rest wait
                shared.issue(&mut queue, false);
                shared.wake.notify_all();
                continue;
            }
            // lanes neither parked nor waiting for the device: busy on the host
            let away = queue
                .active
                .saturating_sub(queue.parked.len() + queue.on_device);
            let deadline = queue.progress.unwrap_or_else(Instant::now) + GATHER;
            let now = Instant::now();
            if away > 0 && now >= deadline {
                shared.issue(&mut queue, true);
                shared.wake.notify_all();
                continue;
            }
            queue = if away > 0 {
                match shared.wake.wait_timeout(queue, deadline - now) {
                    Ok((queue, _)) => queue,
                    Err(poisoned) => poisoned.into_inner().0,
                }
            } else {
                // only lanes waiting for the device keep the parked: each notifies when it is
                // back (and then parks, or goes to the host)
                shared
                    .wake
                    .wait(queue)
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
            };
        }
    }

    /// `operation` on the shared device, counted as a wait for it (see Queue::on_device).
    fn waiting_on_device<T>(&self, operation: impl FnOnce(&mut D) -> T) -> T {
        lock(&self.shared.queue).on_device += 1;
        let outcome = operation(&mut self.shared.device_for_one());
        let mut queue = lock(&self.shared.queue);
        queue.on_device -= 1;
        queue.progress = Some(Instant::now());
        drop(queue);
        // the parked may have waited for this lane only to come back
        self.shared.wake.notify_all();
        outcome
    }
}

impl<D: Device> Drop for Lane<D> {
    fn drop(&mut self) {
        lock(&self.shared.queue).active -= 1;
        // the lanes parked may now be all there are
        self.shared.wake.notify_all();
    }
}

impl<D: Device> Device for Lane<D> {
    type Buffer<T: Element> = D::Buffer<T>;

    fn name(&self) -> &'static str {
        self.shared.device().name()
    }

    fn alloc<T: Element>(&mut self, len: usize) -> Result<Self::Buffer<T>> {
        self.shared.device_for_one().alloc(len)
    }

    fn capacity<T: Element>(buffer: &Self::Buffer<T>) -> usize {
        D::capacity(buffer)
    }

    fn address<T: Element>(buffer: &Self::Buffer<T>) -> u64 {
        D::address(buffer)
    }

    fn address_mut<T: Element>(buffer: &mut Self::Buffer<T>) -> u64 {
        D::address_mut(buffer)
    }

    fn upload<T: Element>(
        &mut self,
        data: &[T],
        buffer: &mut Self::Buffer<T>,
        at: usize,
    ) -> Result<()> {
        self.waiting_on_device(|device| device.upload(data, buffer, at))
    }

    fn download<T: Element>(
        &mut self,
        buffer: &Self::Buffer<T>,
        len: usize,
        out: &mut Vec<T>,
    ) -> Result<()> {
        self.waiting_on_device(|device| device.download(buffer, len, out))
    }

    fn copy<T: Element>(
        &mut self,
        from: &Self::Buffer<T>,
        from_index: usize,
        to: &mut Self::Buffer<T>,
        to_index: usize,
        len: usize,
    ) -> Result<()> {
        self.shared
            .device_for_one()
            .copy(from, from_index, to, to_index, len)
    }

    fn zero<T: Element>(
        &mut self,
        buffer: &mut Self::Buffer<T>,
        begin: usize,
        end: usize,
    ) -> Result<()> {
        self.shared.device_for_one().zero(buffer, begin, end)
    }

    unsafe fn launch_raw(&mut self, launch: RawLaunch<'_>) -> Result<()> {
        let items = u32::try_from(launch.items)
            .map_err(|_| Error::Failed(format!("{}: too many items", launch.kernel.name)))?;
        // SAFETY: launch_raw's contract: the pointers are valid for the call.
        let (params, arguments) = unsafe {
            (
                copy_words(launch.params, launch.params_size),
                copy_words(launch.arguments, launch.kernel.arguments_size),
            )
        };
        self.last_kernel = launch.kernel.index;
        self.park(
            2 * launch.kernel.index,
            Work::Launch(Launch {
                kernel: launch.kernel.index,
                precision: launch.precision,
                items,
                params,
                params_size: launch.params_size,
                arguments,
                stop: self.stop.clone(),
            }),
        )
    }

    unsafe fn launch_batch_raw(&mut self, batch: RawBatch<'_>) -> Result<Vec<bool>> {
        // SAFETY: the caller's contract, passed on.
        unsafe { self.shared.device().launch_batch_raw(batch) }
    }

    fn scan(&mut self, data: &mut Self::Buffer<u32>, count: usize) -> Result<()> {
        // batched with the other lanes' scans at the same place (`data` stays borrowed until
        // it is issued)
        let address = D::address_mut(data);
        self.park(2 * self.last_kernel + 1, Work::Scan { address, count })
    }

    unsafe fn scan_batch_raw(&mut self, scans: &[(u64, usize)]) -> Result<()> {
        // SAFETY: the caller's contract, passed on.
        unsafe { self.shared.device().scan_batch_raw(scans) }
    }

    fn read_counters<const N: usize>(&mut self, counters: &Self::Buffer<u32>) -> Result<[u32; N]> {
        self.waiting_on_device(|device| device.read_counters(counters))
    }

    fn synchronize(&mut self) -> Result<()> {
        self.waiting_on_device(|device| device.synchronize())
    }

    fn mark(&mut self, _index: usize) -> Result<()> {
        // an event record on a device of its own; none here
        self.shared.asked.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn seconds_between(&mut self, _from: usize, _to: usize) -> Result<f64> {
        Ok(0.0)
    }

    fn watch(&mut self, stop: Stop) {
        self.stop = stop;
    }

    fn stop(&self) -> &Stop {
        &self.stop
    }
}
