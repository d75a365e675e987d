//! The workers of a series whose packings side by side share one device as lanes
//! ([`crate::kernel::lanes`]): one backend opens the device once per build of the kernels, and
//! each worker's pipeline runs on a [`Lane`] of it, so that the table launches of the packings
//! in progress go as one batched launch. The same workers serve the CPU emulation and the GPU:
//! CI runs the orchestration the GPU runs.

use std::sync::{Arc, Mutex, MutexGuard};

use super::{Backend, LaneCounts};
use crate::error::Result;
use crate::kernel::device::Device;
use crate::kernel::lanes::{Lane, Shared};
use crate::kernel::PrecisionKind;
use crate::pipeline::{self, Pipeline, PipelineRequest};

/// A backend whose device the lanes of a series can share.
pub trait LaneHost: Backend + 'static {
    /// the device the lanes share
    type Device: Device + Send + 'static;
    /// which kernels a request needs: lanes of one build share a device
    type Build: PartialEq + Copy + Send + 'static;

    fn build(&self, request: &PipelineRequest) -> Self::Build;

    /// A device with the kernels `request` needs.
    fn device_for(&mut self, request: &PipelineRequest) -> Result<Self::Device>;
}

/// The shared device of one build of the kernels.
struct BuildDevice<H: LaneHost> {
    build: H::Build,
    shared: Arc<Shared<H::Device>>,
}

/// What the workers of one device share: its backend and the device of the build in use.
struct Group<H: LaneHost> {
    host: Mutex<H>,
    current: Mutex<Option<BuildDevice<H>>>,
}

/// One worker: a packing at a time, on a lane of its group's device.
pub struct LaneWorker<H: LaneHost> {
    group: Arc<Group<H>>,
}

/// `count` workers sharing `host`'s device.
pub fn workers<H: LaneHost>(host: H, count: usize) -> Vec<LaneWorker<H>> {
    let group = Arc::new(Group {
        host: Mutex::new(host),
        current: Mutex::new(None),
    });
    (0..count.max(1))
        .map(|_| LaneWorker {
            group: group.clone(),
        })
        .collect()
}

impl<H: LaneHost> LaneWorker<H> {
    fn host(&self) -> MutexGuard<'_, H> {
        self.group
            .host
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn current(&self) -> MutexGuard<'_, Option<BuildDevice<H>>> {
        self.group
            .current
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl<H: LaneHost> Backend for LaneWorker<H> {
    fn name(&self) -> &'static str {
        self.host().name()
    }

    fn device(&self) -> String {
        self.host().device()
    }

    fn free_memory(&self) -> Option<u64> {
        self.host().free_memory()
    }

    fn auto_precision(&self) -> PrecisionKind {
        self.host().auto_precision()
    }

    fn pipeline(&mut self, request: PipelineRequest) -> Result<Box<dyn Pipeline + '_>> {
        let shared = {
            let mut host = self.host();
            let build = host.build(&request);
            let mut current = self.current();
            match &*current {
                Some(device) if device.build == build => device.shared.clone(),
                // the first packing, or one of other kernels (lanes of the old build keep
                // their device until they end)
                _ => {
                    let shared = Shared::new(host.device_for(&request)?);
                    *current = Some(BuildDevice {
                        build,
                        shared: shared.clone(),
                    });
                    shared
                }
            }
        };
        pipeline::on_device(Lane::new(shared), request)
    }

    fn lanes(&self) -> Option<LaneCounts> {
        Some(
            self.current()
                .as_ref()
                .map_or_else(LaneCounts::default, |d| {
                    let (batches, batched) = d.shared.batches();
                    let (asked, made) = d.shared.operations();
                    LaneCounts {
                        batches,
                        batched,
                        asked,
                        made,
                    }
                }),
        )
    }
}
