//! `--profile`: every dispatch timed with timestamp queries and summed by kernel.
use std::collections::HashMap;

use super::{Command, GpuBackend};
use crate::error::{Error, Result};

/// Summed GPU time of one kernel id under `--profile`.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct KernelTime {
    pub kernel: String,
    pub dispatches: u64,
    pub total_ms: f64,
}

impl GpuBackend {
    /// Starts timing every dispatch with timestamp queries (needs TIMESTAMP_QUERY_INSIDE_PASSES).
    /// Each submission then waits for its timestamps, so use this to find slow kernels, not to
    /// measure throughput.
    pub fn enable_profiling(&self) -> Result<()> {
        let need = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES;
        if !self.ctx.device.features().contains(need) {
            return Err(Error::Invalid(format!(
                "{} has no timestamp queries inside passes; --profile is unavailable",
                self.ctx.info.name
            )));
        }
        *self.ctx.profile.lock().unwrap() = Some(HashMap::new());
        Ok(())
    }

    /// Per-kernel GPU time so far, slowest first.
    pub fn profile_report(&self) -> Vec<KernelTime> {
        let mut v: Vec<KernelTime> = self
            .ctx
            .profile
            .lock()
            .unwrap()
            .as_ref()
            .map(|m| m.values().cloned().collect())
            .unwrap_or_default();
        v.sort_by(|a, b| b.total_ms.total_cmp(&a.total_ms));
        v
    }

    pub(super) fn record_profile(&self, cmds: &[Command], read: &wgpu::Buffer) -> Result<()> {
        let slice = read.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu {
            context: "waiting for timestamps".into(),
            detail: e.to_string(),
        })?;
        let view = slice.get_mapped_range().map_err(|e| Error::Gpu {
            context: "reading timestamps".into(),
            detail: e.to_string(),
        })?;
        let ticks: &[u64] = bytemuck::cast_slice(&view);
        let period_ns = self.ctx.queue.get_timestamp_period() as f64;
        let mut guard = self.ctx.profile.lock().unwrap();
        let map = guard.get_or_insert_with(HashMap::new);
        let kernels = cmds.iter().filter_map(|c| {
            if let Command::Dispatch { kernel, .. } = c {
                Some(kernel)
            } else {
                None
            }
        });
        for (k, pair) in kernels.zip(ticks.chunks(2)) {
            let e = map
                .entry(k.clone())
                .or_insert_with(|| KernelTime { kernel: k.clone(), ..Default::default() });
            e.dispatches += 1;
            e.total_ms += pair[1].saturating_sub(pair[0]) as f64 * period_ns * 1e-6;
        }
        drop(view);
        read.unmap();
        Ok(())
    }
}
