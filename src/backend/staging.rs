//! Page-locked staging memory for the copies between host arrays and GPU buffers (the thesis
//! pipeline's arrays cross the bus every iteration).

use std::sync::Arc;

use cudarc::driver::{CudaContext, CudaStream, PinnedHostSlice};
use rayon::prelude::*;

use super::cuda::{bytes, bytes_mut, driver_error, GpuBuffer};
use crate::error::Result;
use crate::kernel::device::Element;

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
pub(super) struct Staging {
    pinned: Option<PinnedHostSlice<u8>>,
    unavailable: bool,
    /// bytes copied pageable since the pinned memory last grew
    pageable_bytes: usize,
}

impl Staging {
    pub(super) fn new() -> Self {
        Staging {
            pinned: None,
            unavailable: false,
            pageable_bytes: 0,
        }
    }

    /// At least `len` elements of `T` in pinned memory, or None: copy pageable memory instead.
    fn reserve<T: Element>(&mut self, context: &Arc<CudaContext>, len: usize) -> Option<&mut [T]> {
        let bytes = len * std::mem::size_of::<T>();
        if self.unavailable || bytes < STAGED_BYTES {
            return None;
        }
        if self.pinned.as_ref().is_none_or(|p| p.len() < bytes) {
            let want = bytes + bytes / 2;
            if self.pageable_bytes < PIN_COST_IN_COPIES * want {
                self.pageable_bytes += bytes;
                return None;
            }
            self.pageable_bytes = 0;
            // free the old one first: the host may not lock both
            self.pinned = None;
            // SAFETY: bytes, zeroed before any slice of them is made.
            let allocated =
                unsafe { context.alloc_pinned_with_flags::<u8>(want, 0) }.and_then(|mut p| {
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
        // SAFETY: pinned memory is page-aligned, and T is plain data (Element) of which any
        // bytes are a value.
        Some(unsafe { std::slice::from_raw_parts_mut(slice.as_mut_ptr().cast::<T>(), len) })
    }

    /// `out` becomes `buffer[..len]`.
    pub(super) fn download<T: Element>(
        &mut self,
        stream: &Arc<CudaStream>,
        buffer: &GpuBuffer<T>,
        len: usize,
        out: &mut Vec<T>,
    ) -> Result<()> {
        let Some(staged) = self.reserve::<T>(stream.context(), len) else {
            out.resize(len, T::default());
            if len > 0 {
                stream
                    .memcpy_dtoh(&buffer.bytes(0, len), bytes_mut(out.as_mut_slice()))
                    .map_err(driver_error("download"))?;
            }
            return stream.synchronize().map_err(driver_error("synchronize"));
        };
        stream
            .memcpy_dtoh(&buffer.bytes(0, len), bytes_mut(staged))
            .map_err(driver_error("download"))?;
        stream.synchronize().map_err(driver_error("synchronize"))?;
        out.clear();
        out.par_extend(staged.par_iter().copied());
        Ok(())
    }

    /// `buffer[at..at + data.len()]` becomes `data`.
    pub(super) fn upload<T: Element>(
        &mut self,
        stream: &Arc<CudaStream>,
        data: &[T],
        buffer: &mut GpuBuffer<T>,
        at: usize,
    ) -> Result<()> {
        let mut target = buffer.bytes_mut(at, data.len());
        let Some(staged) = self.reserve::<T>(stream.context(), data.len()) else {
            return stream
                .memcpy_htod(bytes(data), &mut target)
                .map_err(driver_error("upload"));
        };
        const PART: usize = 1 << 16;
        staged
            .par_chunks_mut(PART)
            .zip(data.par_chunks(PART))
            .for_each(|(to, from)| to.copy_from_slice(from));
        stream
            .memcpy_htod(bytes(staged), &mut target)
            .map_err(driver_error("upload"))?;
        // the next copy writes the staging memory again
        stream.synchronize().map_err(driver_error("synchronize"))
    }
}
