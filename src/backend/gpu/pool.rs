//! A pool of storage buffers, bucketed by size. A tensor's buffer goes back to its bucket when
//! the last handle drops, so a training step that allocates the same shapes every step allocates
//! nothing after the first. A buffer returned while queued commands still use it is safe to hand
//! out again: commands run in recording order, and bind groups keep the buffer alive.
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};

/// Storage buffers are allocated in multiples of this, so near sizes share a bucket.
const GRANULE: u64 = 256;

#[derive(Default)]
struct Buckets {
    free: HashMap<u64, Vec<wgpu::Buffer>>,
    bytes_live: u64,
    bytes_free: u64,
    /// the most the pool has held at once (live and free buffers), since creation or
    /// [`BufferPool::reset_peak`]
    bytes_peak: u64,
    allocations: u64,
    reuses: u64,
}

#[derive(Clone)]
pub struct BufferPool {
    device: wgpu::Device,
    max_binding: u64,
    inner: Arc<Mutex<Buckets>>,
}

/// A pooled buffer; returns itself to the pool on drop.
pub struct PooledBuffer {
    buffer: Option<wgpu::Buffer>,
    size: u64,
    pool: Arc<Mutex<Buckets>>,
}

impl PooledBuffer {
    pub fn buffer(&self) -> &wgpu::Buffer {
        self.buffer.as_ref().expect("buffer present until drop")
    }
    pub fn size(&self) -> u64 {
        self.size
    }
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        if let (Some(buf), Ok(mut b)) = (self.buffer.take(), self.pool.lock()) {
            b.bytes_live -= self.size;
            b.bytes_free += self.size;
            b.free.entry(self.size).or_default().push(buf);
        }
    }
}

#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct PoolStats {
    pub bytes_live: u64,
    pub bytes_free: u64,
    /// the most device memory the pool has held at once: the peak a run needs from the device
    /// for tensors (pipelines, uniforms and staging buffers come on top)
    pub bytes_peak: u64,
    pub allocations: u64,
    pub reuses: u64,
}

impl BufferPool {
    pub fn new(device: wgpu::Device, max_binding: u64) -> Self {
        BufferPool { device, max_binding, inner: Arc::default() }
    }

    /// A storage buffer of at least `bytes`, reused when one is free. `what` names the tensor in
    /// the error if the device is out of memory or the size exceeds the binding limit.
    pub fn get(&self, bytes: u64, what: &str) -> Result<PooledBuffer> {
        let size = bytes.max(4).div_ceil(GRANULE) * GRANULE;
        if size > self.max_binding {
            return Err(Error::OutOfMemory {
                context: format!(
                    "allocating {what}: larger than this adapter's storage binding limit of {} MiB",
                    self.max_binding >> 20
                ),
                bytes: size,
            });
        }
        let reused = {
            let mut b = self.inner.lock().unwrap();
            let r = b.free.get_mut(&size).and_then(Vec::pop);
            if r.is_some() {
                b.bytes_free -= size;
                b.reuses += 1;
            }
            r
        };
        let buffer = match reused {
            Some(buf) => buf,
            None => self.allocate(size, what)?,
        };
        let mut b = self.inner.lock().unwrap();
        b.bytes_live += size;
        b.bytes_peak = b.bytes_peak.max(b.bytes_live + b.bytes_free);
        Ok(PooledBuffer { buffer: Some(buffer), size, pool: self.inner.clone() })
    }

    fn allocate(&self, size: u64, what: &str) -> Result<wgpu::Buffer> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(what),
            size,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            // Free cached buffers and report; the caller decides whether to retry smaller.
            self.trim();
            return Err(Error::OutOfMemory {
                context: format!("allocating {what} ({e})"),
                bytes: size,
            });
        }
        self.inner.lock().unwrap().allocations += 1;
        Ok(buffer)
    }

    /// Drops every free buffer.
    pub fn trim(&self) {
        let mut b = self.inner.lock().unwrap();
        b.free.clear();
        b.bytes_free = 0;
    }

    /// Starts a new peak from what the pool holds now.
    pub fn reset_peak(&self) {
        let mut b = self.inner.lock().unwrap();
        b.bytes_peak = b.bytes_live + b.bytes_free;
    }

    pub fn stats(&self) -> PoolStats {
        let b = self.inner.lock().unwrap();
        PoolStats {
            bytes_live: b.bytes_live,
            bytes_free: b.bytes_free,
            bytes_peak: b.bytes_peak,
            allocations: b.allocations,
            reuses: b.reuses,
        }
    }
}
