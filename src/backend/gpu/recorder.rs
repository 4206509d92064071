//! The command recorder: ops record dispatches (and copies) into a pending list; one
//! submission sends them all when a tensor is read back, so a whole training step is one
//! submission. With `GpuOptions::sync_each_op` every op is submitted and waited for, so that an
//! error names its kernel.
use super::ops::Uniform;
use super::*;

/// One recorded command. Consecutive dispatches share a compute pass; wgpu inserts the barriers
/// that their buffer usage needs.
pub(super) enum Command {
    Dispatch {
        pipeline: Arc<wgpu::ComputePipeline>,
        bind_group: wgpu::BindGroup,
        groups: [u32; 3],
        kernel: String,
    },
    /// `size` bytes from `src` at `src_offset` to `dst` at `dst_offset` (offsets and size in
    /// bytes, multiples of 4).
    Copy {
        src: wgpu::Buffer,
        src_offset: u64,
        dst: wgpu::Buffer,
        dst_offset: u64,
        size: u64,
    },
    Clear {
        dst: wgpu::Buffer,
        size: u64,
    },
    /// A row-major buffer into a texture from its row `origin_y` on: `extent` texels of 16
    /// bytes, `bytes_per_row` a multiple of 256.
    CopyToTexture {
        src: wgpu::Buffer,
        dst: wgpu::Texture,
        bytes_per_row: u32,
        extent: [u32; 3],
        origin_y: u32,
    },
}

impl GpuBackend {
    pub(super) fn uniform(&self, words: &[u32]) -> wgpu::Buffer {
        let mut padded = words.to_vec();
        padded.resize(words.len().div_ceil(4).max(1) * 4, 0);
        let mut cache = self.ctx.uniforms.lock().unwrap();
        if let Some(b) = cache.get(&padded) {
            return b.clone();
        }
        if cache.len() > 8192 {
            cache.clear(); // bind groups keep the buffers they use alive
        }
        let buf = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("params"),
            size: (padded.len() * 4) as u64,
            usage: wgpu::BufferUsages::UNIFORM,
            mapped_at_creation: true,
        });
        buf.slice(..)
            .get_mapped_range_mut()
            .expect("mapped at creation")
            .copy_from_slice(bytemuck::cast_slice(&padded));
        buf.unmap();
        cache.insert(padded, buf.clone());
        buf
    }

    /// How many commands (dispatches and copies) have been recorded on this backend so far, with
    /// each upload into an existing buffer counted as one.
    pub fn commands_recorded(&self) -> u64 {
        self.ctx.recorded.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Records one dispatch of `id` with its uniform and storage bindings.
    pub(crate) fn launch(
        &self,
        id: &KernelId,
        params: &impl Uniform,
        bindings: Bindings,
        groups: [u32; 3],
    ) -> Result<()> {
        self.dispatch(id, id.to_string(), params.words(), &buffer_resources(bindings), groups)
    }

    /// Records one dispatch of `id` under the label `id[variant]` in profiles, for a kernel
    /// that runs two ways from one pipeline (a flag in its uniform).
    pub(crate) fn launch_variant(
        &self,
        id: &KernelId,
        variant: &str,
        params: &impl Uniform,
        bindings: Bindings,
        groups: [u32; 3],
    ) -> Result<()> {
        self.dispatch(
            id,
            format!("{id}[{variant}]"),
            params.words(),
            &buffer_resources(bindings),
            groups,
        )
    }

    /// Records one dispatch whose bindings may include textures.
    pub(crate) fn launch_resources(
        &self,
        id: &KernelId,
        params: &impl Uniform,
        bindings: &[(u32, Resource)],
        groups: [u32; 3],
    ) -> Result<()> {
        self.dispatch(id, id.to_string(), params.words(), bindings, groups)
    }

    pub(super) fn dispatch(
        &self,
        id: &KernelId,
        label: String,
        params: &[u32],
        bindings: &[(u32, Resource)],
        groups: [u32; 3],
    ) -> Result<()> {
        let pipeline = self.ctx.pipelines.get(id)?;
        let uniform = self.uniform(params);
        let mut entries =
            vec![wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }];
        entries.extend(bindings.iter().map(|(i, r)| wgpu::BindGroupEntry {
            binding: *i,
            resource: match r {
                Resource::Buffer(b) => b.as_entire_binding(),
                Resource::Texture(v) => wgpu::BindingResource::TextureView(v),
            },
        }));
        let scope = self.ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let bind_group = self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu {
                context: format!("binding buffers for kernel {id}"),
                detail: e.to_string(),
            });
        }
        self.record(Command::Dispatch { pipeline, bind_group, groups, kernel: label })
    }

    pub(super) fn record(&self, cmd: Command) -> Result<()> {
        self.ctx.recorded.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        if let (Some(seen), Command::Dispatch { kernel, .. }) = (&self.ctx.first_dispatch_log, &cmd)
        {
            if seen.lock().unwrap().insert(kernel.clone()) {
                let kernel = kernel.clone();
                self.wait_idle()?;
                self.ctx.pending.lock().unwrap().push(cmd);
                let started = std::time::Instant::now();
                self.wait_idle()?;
                eprintln!(
                    "first dispatch of {kernel}: {:.0} ms",
                    started.elapsed().as_secs_f64() * 1e3
                );
                return Ok(());
            }
        }
        let len = {
            let mut p = self.ctx.pending.lock().unwrap();
            p.push(cmd);
            p.len()
        };
        // Bound the recording so a long loop without readback cannot grow it forever; under
        // profiling, so that its two timestamps per dispatch fit one query set (4096 queries).
        let limit = if self.ctx.profile.lock().unwrap().is_some() { 2048 } else { 4096 };
        if self.ctx.sync_each_op || len >= limit {
            self.submit_pending()?;
        }
        Ok(())
    }

    /// Encodes and submits everything recorded so far, as one command buffer. The recording lock
    /// is held until the submit: an upload through `queue.write_buffer` (which runs before the
    /// next submission's commands) must never slip between taking the commands and submitting
    /// them, or it could be overwritten by older commands on a reused buffer.
    pub(super) fn submit_pending(&self) -> Result<()> {
        let mut pending = self.ctx.pending.lock().unwrap();
        let cmds = std::mem::take(&mut *pending);
        if cmds.is_empty() {
            return Ok(());
        }
        let dev = &self.ctx.device;
        let validation = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = dev.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("gpu-style step"),
        });
        let profiling = self.ctx.profile.lock().unwrap().is_some();
        let n_dispatch =
            cmds.iter().filter(|c| matches!(c, Command::Dispatch { .. })).count() as u32;
        let queries = (profiling && n_dispatch > 0).then(|| {
            dev.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("profile"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * n_dispatch,
            })
        });
        let mut q = 0u32;
        let mut i = 0;
        while i < cmds.len() {
            match &cmds[i] {
                Command::Dispatch { .. } => {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: None,
                        timestamp_writes: None,
                    });
                    while let Some(Command::Dispatch { pipeline, bind_group, groups, .. }) =
                        cmds.get(i)
                    {
                        pass.set_pipeline(pipeline);
                        pass.set_bind_group(0, bind_group, &[]);
                        if let Some(qs) = &queries {
                            pass.write_timestamp(qs, q);
                        }
                        pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
                        if let Some(qs) = &queries {
                            pass.write_timestamp(qs, q + 1);
                            q += 2;
                        }
                        i += 1;
                    }
                }
                Command::Copy { src, src_offset, dst, dst_offset, size } => {
                    enc.copy_buffer_to_buffer(src, *src_offset, dst, *dst_offset, *size);
                    i += 1;
                }
                Command::Clear { dst, size } => {
                    enc.clear_buffer(dst, 0, Some(*size));
                    i += 1;
                }
                Command::CopyToTexture { src, dst, bytes_per_row, extent, origin_y } => {
                    enc.copy_buffer_to_texture(
                        wgpu::TexelCopyBufferInfo {
                            buffer: src,
                            layout: wgpu::TexelCopyBufferLayout {
                                offset: 0,
                                bytes_per_row: Some(*bytes_per_row),
                                rows_per_image: Some(extent[1]),
                            },
                        },
                        wgpu::TexelCopyTextureInfo {
                            texture: dst,
                            mip_level: 0,
                            origin: wgpu::Origin3d { x: 0, y: *origin_y, z: 0 },
                            aspect: wgpu::TextureAspect::All,
                        },
                        wgpu::Extent3d {
                            width: extent[0],
                            height: extent[1],
                            depth_or_array_layers: extent[2],
                        },
                    );
                    i += 1;
                }
            }
        }
        let resolved = queries.as_ref().map(|qs| {
            let size = 8 * 2 * n_dispatch as u64;
            let resolve = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let read = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            enc.resolve_query_set(qs, 0..2 * n_dispatch, &resolve, 0);
            enc.copy_buffer_to_buffer(&resolve, 0, &read, 0, size);
            read
        });
        self.ctx.queue.submit([enc.finish()]);
        drop(pending);
        if let Some(read) = resolved {
            self.record_profile(&cmds, &read)?;
        }
        let oom_err = pollster::block_on(oom.pop());
        let val_err = pollster::block_on(validation.pop());
        if let Some(e) = oom_err {
            return Err(Error::OutOfMemory {
                context: format!("running {}", kernel_summary(&cmds)),
                bytes: 0,
            }
            .with_detail(e));
        }
        if let Some(e) = val_err {
            return Err(Error::Gpu {
                context: format!("submission of {}", kernel_summary(&cmds)),
                detail: e.to_string(),
            });
        }
        Ok(())
    }
}

pub(super) fn kernel_summary(cmds: &[Command]) -> String {
    let mut names: Vec<&str> = cmds
        .iter()
        .filter_map(|c| {
            if let Command::Dispatch { kernel, .. } = c {
                Some(kernel.as_str())
            } else {
                None
            }
        })
        .collect();
    names.dedup();
    names.truncate(12);
    format!("{} commands (kernels {})", cmds.len(), names.join(", "))
}
