//! The GPU's scan (in place, exclusive prefix sums of u32 counts: the compactions' offsets),
//! alone or batched: rsa_scan_tiles scans each tile of SCAN_TILE words and writes the tile's
//! total, the totals are scanned the same way one level deeper, and rsa_scan_add adds them back
//! to their tiles. A batch makes each level of all its scans in one batched launch.

use cudarc::driver::CudaFunction;

use super::{bytes, CudaDevice, GpuBuffer};
use crate::error::{Error, Result};
use crate::kernel::device::{BatchEntry, Device, Element};
use crate::kernel::RSA_BLOCK_SIZE;

impl CudaDevice {
    /// The scan of `data[..count]` alone ([`Device::scan`]).
    pub(super) fn scan_one(&mut self, data: &mut GpuBuffer<u32>, count: usize) -> Result<()> {
        // the totals' buffers of every level, grown before any launch
        let mut tiles = count;
        for level in 0.. {
            tiles = tiles.div_ceil(SCAN_TILE).max(1);
            self.scan_totals(level, tiles)?;
            if tiles == 1 {
                break;
            }
        }
        let mut levels = std::mem::take(&mut self.scan_levels);
        let result = self.scan_level(CudaDevice::address_mut(data), count, &mut levels);
        self.scan_levels = levels;
        result
    }

    /// The scan of `data[..count]` given the tile totals' buffers of each level.
    fn scan_level(&self, data: u64, count: usize, levels: &mut [GpuBuffer<u32>]) -> Result<()> {
        let tiles = count.div_ceil(SCAN_TILE).max(1);
        let (totals, deeper) = levels
            .split_first_mut()
            .ok_or_else(|| Error::Failed("scan levels not prepared".into()))?;
        let (mut data_address, mut count32) = (data, count as u32);
        let mut totals_address = CudaDevice::address(totals);
        let mut arguments = [
            (&mut data_address as *mut u64).cast(),
            (&mut count32 as *mut u32).cast(),
            (&mut totals_address as *mut u64).cast(),
        ];
        // SAFETY: rsa_scan_tiles(uint32_t *data, uint32_t count, uint32_t *tile_totals), with
        // `tiles` totals (stages.cu)
        unsafe {
            self.run(
                &self.kernels.scan_tiles,
                tiles * RSA_BLOCK_SIZE as usize,
                &mut arguments,
            )?
        };
        if tiles > 1 {
            self.scan_level(totals_address, tiles, deeper)?;
            // SAFETY: rsa_scan_add(uint32_t *data, uint32_t count, const uint32_t *tile_offsets)
            unsafe { self.run(&self.kernels.scan_add, count, &mut arguments)? };
        }
        Ok(())
    }

    /// The tile totals' buffer of scan level `level`, grown to hold `tiles` (shared by scans
    /// alone and batched ones: both go in stream order); its address.
    fn scan_totals(&mut self, level: usize, tiles: usize) -> Result<u64> {
        if self.scan_levels.len() <= level {
            let buffer = self.alloc(tiles)?;
            self.scan_levels.push(buffer);
        } else if self.scan_levels[level].len < tiles {
            self.scan_levels[level] = self.alloc(tiles + tiles / 2)?;
        }
        Ok(CudaDevice::address(&self.scan_levels[level]))
    }

    /// The scans of `scans` (addresses and counts) as batched launches: every scan's tiles in
    /// one rsa_batch_scan_tiles, the tile totals of those with more than one tile scanned the
    /// same way (one level deeper), then their totals added back in one rsa_batch_scan_add.
    pub(super) fn scan_batch_level(&mut self, scans: &[(u64, usize)], level: usize) -> Result<()> {
        let tiles: Vec<usize> = scans
            .iter()
            .map(|&(_, count)| count.div_ceil(SCAN_TILE).max(1))
            .collect();
        let total: usize = tiles.iter().sum();
        let totals = self.scan_totals(level, total)?;
        let mut arguments = Vec::with_capacity(scans.len());
        let mut first_tile = 0;
        for (&(data, count), &t) in scans.iter().zip(&tiles) {
            arguments.push(ScanArguments {
                data,
                count: count as u32,
                padding: 0,
                tile_totals: totals + 4 * first_tile as u64,
            });
            first_tile += t;
        }
        // a scan's tiles are its blocks: as many items as would fill them
        let tile_items: Vec<u32> = tiles.iter().map(|&t| t as u32 * RSA_BLOCK_SIZE).collect();
        let (entries, _) = BatchEntry::layout(&tile_items);
        self.launch_scan_batch(
            &self.kernels.batch_scan_tiles.clone(),
            &entries,
            &arguments,
            total,
        )?;
        // the scans of more than one tile: their totals, scanned, are the tiles' offsets
        let deeper: Vec<usize> = (0..scans.len()).filter(|&k| tiles[k] > 1).collect();
        if deeper.is_empty() {
            return Ok(());
        }
        let totals_scans: Vec<(u64, usize)> = deeper
            .iter()
            .map(|&k| (arguments[k].tile_totals, tiles[k]))
            .collect();
        self.scan_batch_level(&totals_scans, level + 1)?;
        let added: Vec<ScanArguments> = deeper.iter().map(|&k| arguments[k]).collect();
        let items: Vec<u32> = added.iter().map(|a| a.count).collect();
        let (entries, blocks) = BatchEntry::layout(&items);
        self.launch_scan_batch(
            &self.kernels.batch_scan_add.clone(),
            &entries,
            &added,
            blocks as usize,
        )
    }

    /// One batched scan kernel over `blocks` blocks.
    fn launch_scan_batch(
        &mut self,
        function: &CudaFunction,
        entries: &[BatchEntry],
        scans: &[ScanArguments],
        blocks: usize,
    ) -> Result<()> {
        let [mut entries_address, mut scans_address] =
            self.upload_blob([bytes(entries), bytes(scans)])?;
        let mut count = entries.len() as u32;
        let mut values = [
            (&mut entries_address as *mut u64).cast(),
            (&mut scans_address as *mut u64).cast(),
            (&mut count as *mut u32).cast(),
        ];
        // SAFETY: rsa_batch_scan_tiles and rsa_batch_scan_add are (const RsaBatchEntry *, const
        // RsaScanArgs *, uint32_t n) (stages.cu); the blob holds both arrays.
        unsafe { self.run(function, blocks * RSA_BLOCK_SIZE as usize, &mut values) }
    }
}

/// One scan of a batch, as stages.cu's RsaScanArgs: the array, its length, its tile totals.
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct ScanArguments {
    data: u64,
    count: u32,
    /// C's padding before the next pointer, spelled out (Element has none)
    padding: u32,
    tile_totals: u64,
}

// SAFETY: numbers, without padding.
unsafe impl Element for ScanArguments {}

/// Words per tile of rsa_scan_tiles (RSA_SCAN_TILE in stages.cu).
const SCAN_TILE: usize = RSA_BLOCK_SIZE as usize * 4;
