//! Recording is separate from execution: a `Recorder` collects dispatches, fills and copies
//! into one command buffer, with a barrier after each and optional GPU timestamps per named
//! stage; `submit` runs it and waits.
use super::{c_name, Buffer, Device, Shared, Texels};
use crate::Result;
use ash::vk;
use persona_kernels::{Kernel, Push, Spec as _};
use std::collections::{HashMap, HashSet};
use std::sync::Arc;

/// Milliseconds per stage, in first-seen order (stages recorded twice are summed).
#[derive(Clone, Debug, Default)]
pub struct StageTimes(pub Vec<(String, f64)>);

impl StageTimes {
    pub fn total(&self) -> f64 {
        self.0.iter().map(|(_, t)| t).sum()
    }
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, t)| *t)
    }
}

/// Timestamps per recording (a batched network backward at 152k Gaussians takes about 800
/// stage changes). The last is kept for the end, so a recording with more stage changes still
/// has its times: the stages past the limit count in the last one stamped.
const MAX_QUERIES: u32 = 4096;

/// How much work a dispatch covers: work items along x, or a 2D extent (pixels).
#[derive(Clone, Copy, Debug)]
pub enum Items {
    X(u64),
    XY(u32, u32),
}

impl From<u64> for Items {
    fn from(n: u64) -> Items {
        Items::X(n)
    }
}
impl From<u32> for Items {
    fn from(n: u32) -> Items {
        Items::X(n as u64)
    }
}
impl From<usize> for Items {
    fn from(n: usize) -> Items {
        Items::X(n as u64)
    }
}
impl From<(u32, u32)> for Items {
    fn from((w, h): (u32, u32)) -> Items {
        Items::XY(w, h)
    }
}

impl Items {
    /// Workgroups for `kernel`: items over its items per workgroup; a 1D count past 65,535
    /// groups spreads over y (kernels flatten it with `flat_workgroup`).
    pub fn groups(self, kernel: &Kernel) -> [u32; 3] {
        let [px, py] = kernel.items_per_group;
        match self {
            Items::X(n) => {
                let groups = n.div_ceil(px as u64);
                let x = groups.min(65535) as u32;
                let y = if x == 0 { 0 } else { groups.div_ceil(x as u64) as u32 };
                [x, y, 1]
            }
            Items::XY(w, h) => [w.div_ceil(px), h.div_ceil(py), 1],
        }
    }
}

pub struct Recorder {
    shared: Arc<Shared>,
    cmd: vk::CommandBuffer,
    queries: Option<vk::QueryPool>,
    /// (stage name, index of the timestamp written when it began)
    stages: Vec<(String, u32)>,
    /// The stage `stage` began last (with `Shared::kernel_stages`, each dispatch's name starts
    /// with it).
    stage: String,
    next_query: u32,
    label_open: bool,
    /// Buffers (by start address) written / read since the last barrier.
    written: HashSet<u64>,
    read: HashSet<u64>,
    /// Every buffer the recording uses, held until its fence.
    keep: HashMap<u64, Buffer>,
    barriers: u32,
    commands: u32,
}

impl Device {
    /// Starts a command buffer.
    pub fn recorder(&self) -> Result<Recorder> {
        let shared = self.shared.clone();
        let d = &shared.device;
        let cmd = {
            let pool = shared.command_pool.lock().unwrap();
            let ai = vk::CommandBufferAllocateInfo::default()
                .command_pool(*pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(1);
            // SAFETY: the pool is locked while in use.
            unsafe { d.allocate_command_buffers(&ai)?[0] }
        };
        let bi = vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        // SAFETY: a freshly allocated command buffer.
        unsafe { d.begin_command_buffer(cmd, &bi)? };
        let mut rec = Recorder { shared, cmd, queries: None, stages: Vec::new(), stage: String::new(), next_query: 0, label_open: false, written: HashSet::new(), read: HashSet::new(), keep: HashMap::new(), barriers: 0, commands: 0 };
        // With earlier work still running (frames in flight), this recording starts after it: one
        // barrier orders it after everything submitted before on the queue.
        if rec.shared.counters.in_flight.load(std::sync::atomic::Ordering::Relaxed) > 0 {
            rec.barrier();
        }
        Ok(rec)
    }
}

impl Recorder {
    /// Turns on GPU timestamps: `stage` then marks where each named stage begins.
    pub fn with_timestamps(mut self) -> Result<Self> {
        if !self.shared.info.timestamps {
            return Ok(self);
        }
        let qi = vk::QueryPoolCreateInfo::default().query_type(vk::QueryType::TIMESTAMP).query_count(MAX_QUERIES);
        // SAFETY: valid create info; the pool is reset before use below.
        let pool = unsafe { self.shared.device.create_query_pool(&qi, None)? };
        // SAFETY: recording state; resetting the whole pool before any write.
        unsafe { self.shared.device.cmd_reset_query_pool(self.cmd, pool, 0, MAX_QUERIES) };
        self.queries = Some(pool);
        Ok(self)
    }

    /// Begins a named stage (ending the previous one): a debug label and, with timestamps on,
    /// a timestamp.
    pub fn stage(&mut self, name: &str) {
        self.stage = name.to_string();
        self.begin_stage(name);
    }

    fn begin_stage(&mut self, name: &str) {
        self.close_label();
        if let Some(du) = &self.shared.debug_utils {
            let n = c_name(name);
            // SAFETY: recording state; the label is closed before the next one or at submit.
            unsafe { du.cmd_begin_debug_utils_label(self.cmd, &vk::DebugUtilsLabelEXT::default().label_name(&n)) };
            self.label_open = true;
        }
        if self.next_query + 1 < MAX_QUERIES {
            if let Some(q) = self.stamp() {
                self.stages.push((name.to_string(), q));
            }
        }
    }

    fn close_label(&mut self) {
        if self.label_open {
            if let Some(du) = &self.shared.debug_utils {
                // SAFETY: matches the begin in `stage`.
                unsafe { du.cmd_end_debug_utils_label(self.cmd) };
            }
            self.label_open = false;
        }
    }

    fn stamp(&mut self) -> Option<u32> {
        let pool = self.queries?;
        if self.next_query >= MAX_QUERIES {
            return None;
        }
        let q = self.next_query;
        self.next_query += 1;
        // SAFETY: the query was reset at the start of this command buffer and is written once.
        unsafe { self.shared.device.cmd_write_timestamp(self.cmd, vk::PipelineStageFlags::BOTTOM_OF_PIPE, pool, q) };
        Some(q)
    }

    /// Whether a kernel with a texel variant reads `buffers` as texels: in a CPU device's
    /// layout (a texel fetch is a gather there, a storage load a loop over the lanes), when
    /// every one of them fits the device's texel limit.
    pub fn texel_layout(&self, buffers: &[&Buffer]) -> bool {
        self.shared.info.cpu_layouts && buffers.iter().all(|b| b.fits_texel_view())
    }

    /// `texel_layout` where the driver also loops over the lanes for storage loads
    /// (`DeviceInfo::lane_loops`): the texel variants that pay on Mesa 22.3 and cost on Mesa
    /// 25.0.7, whose storage loads gather and whose texel fetches are a function call each
    /// (`lbs_fwd` and the L1 loss measured 20-50% slower there; the normals', the
    /// Laplacian's and `lbs_bwd_transforms`' pay there since their vec3 views: `vec4_texels`).
    pub fn lane_texels(&self, buffers: &[&Buffer]) -> bool {
        self.shared.info.lane_loops && self.texel_layout(buffers)
    }

    /// `lane_texels`, or `texel_layout` where the texel variant's fetches read four floats
    /// (or three: vec3 views) each (`vec4`): on Mesa 25.0.7 one vec4 fetch (a helper call)
    /// costs less than the four gathers of its storage loads (`deform_bwd_reduce_tiles` 0.72,
    /// `adam_step` 0.6, `blur` 0.68, `ssim_grad_y` 0.75 at three channels, `normals_fwd` with
    /// vec3s 0.85, `laplacian_reg` 0.72 of their time there), where a float's does not.
    pub fn vec4_texels(&self, buffers: &[&Buffer], vec4: bool) -> bool {
        self.lane_texels(buffers) || (vec4 && self.texel_layout(buffers))
    }

    /// Whether a kernel may take values from another lane by subgroup broadcast rather than
    /// fetch them again: where the driver gathers for a broadcast (not `DeviceInfo::lane_loops`,
    /// whose broadcasts are loops over the lanes too; the CPU rasterizers' BROADCAST).
    pub fn broadcasts_gather(&self) -> bool {
        !self.shared.info.lane_loops && self.shared.info.subgroup_broadcast
    }

    /// The subgroup's size where `broadcasts_gather`, else 0: for kernels that share one
    /// fetch among the lanes by broadcasts from constant lanes (they check it against
    /// gl_SubgroupSize too).
    pub fn broadcast_lanes(&self) -> u32 {
        if self.broadcasts_gather() && self.shared.info.subgroup_size <= 64 { self.shared.info.subgroup_size } else { 0 }
    }

    /// `kernel` (the `_texels` variant of `push`'s kernel) reading `texels` where `lane_texels`
    /// holds for their buffers, or `vec4_texels` where every view holds vec4s (on Mesa 25.0.7
    /// `unpack_features_bwd` 0.6 and `mesh_mask` 0.75 of their time), else `push`'s own kernel
    /// with its storage loads.
    pub fn dispatch_lane_texels<P: Push>(&mut self, kernel: &Kernel, push: &P, texels: &[Texels], items: impl Into<Items>) -> Result<()> {
        self.dispatch_lane_texels_spec(kernel, push, &Default::default(), texels, items)
    }

    /// `dispatch_lane_texels` with specialization constants (both kernels take them).
    pub fn dispatch_lane_texels_spec<P: Push>(&mut self, kernel: &Kernel, push: &P, spec: &P::Spec, texels: &[Texels], items: impl Into<Items>) -> Result<()> {
        let vec4 = texels.iter().all(|t| t.floats_per_texel() == 4);
        self.dispatch_vec4_texels_spec(kernel, push, spec, texels, vec4, items)
    }

    /// `dispatch_lane_texels_spec` where the caller says whether the texel variant's fetches
    /// read four floats each (`vec4_texels`), for views of mixed widths.
    pub fn dispatch_vec4_texels_spec<P: Push>(&mut self, kernel: &Kernel, push: &P, spec: &P::Spec, texels: &[Texels], vec4: bool, items: impl Into<Items>) -> Result<()> {
        let buffers: Vec<&Buffer> = texels.iter().map(|t| t.buffer).collect();
        if self.vec4_texels(&buffers, vec4) {
            self.dispatch_texels(kernel, push, spec, texels, items)
        } else {
            self.dispatch_spec(push, spec, items)
        }
    }

    /// The device this recording is for (to allocate buffers a pass grows as it meets larger
    /// inputs).
    pub fn device(&self) -> Device {
        Device { shared: self.shared.clone() }
    }

    /// Dispatches `push`'s kernel over `items` work items (the kernel's items per workgroup,
    /// from its SPIR-V, give the workgroups; past 65,535 they spread over y and kernels flatten
    /// them with `flat_workgroup`).
    pub fn dispatch<P: Push>(&mut self, push: &P, items: impl Into<Items>) -> Result<()> {
        self.dispatch_kernel(&P::KERNEL, push, &P::Spec::default(), items)
    }

    /// `dispatch` with specialization constants.
    pub fn dispatch_spec<P: Push>(&mut self, push: &P, spec: &P::Spec, items: impl Into<Items>) -> Result<()> {
        self.dispatch_kernel(&P::KERNEL, push, spec, items)
    }

    /// `dispatch_spec` of a variant of `push`'s kernel (the same source built with a macro).
    pub fn dispatch_kernel<P: Push>(&mut self, kernel: &Kernel, push: &P, spec: &P::Spec, items: impl Into<Items>) -> Result<()> {
        let groups = items.into().groups(kernel);
        if groups.contains(&0) {
            return Ok(());
        }
        self.order(&push_access(push, &[]));
        self.bind(kernel, &spec.values(), push)?;
        // SAFETY: recording state with a bound compute pipeline.
        unsafe { self.shared.device.cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]) };
        Ok(())
    }

    /// Dispatches a kernel that also reads uniform buffers (set 0, bindings in order): each is a
    /// buffer and a byte range (at most 64 KiB, as `maxUniformBufferRange` allows everywhere).
    pub fn dispatch_uniform<P: Push>(&mut self, push: &P, spec: &P::Spec, uniforms: &[(&Buffer, u64, u64)], items: impl Into<Items>) -> Result<()> {
        self.dispatch_bound(&P::KERNEL, push, spec, uniforms, &[], items)
    }

    /// Dispatches `kernel` (`push`'s or a variant of it) with uniform texel buffers (set 0,
    /// bindings after any uniform buffers, in order): each buffer read whole as floats, vec4s or
    /// u32s (`Texels`, `BufferInner::texel_view`), ordered and kept alive like the push
    /// constants' buffers.
    pub fn dispatch_texels<P: Push>(&mut self, kernel: &Kernel, push: &P, spec: &P::Spec, texels: &[Texels], items: impl Into<Items>) -> Result<()> {
        self.dispatch_bound(kernel, push, spec, &[], texels, items)
    }

    /// `dispatch_uniform` and `dispatch_texels` in one: `kernel`'s uniform buffers, then its
    /// texel buffers.
    pub fn dispatch_bound<P: Push>(&mut self, kernel: &Kernel, push: &P, spec: &P::Spec, uniforms: &[(&Buffer, u64, u64)], texels: &[Texels], items: impl Into<Items>) -> Result<()> {
        let groups = items.into().groups(kernel);
        if groups.contains(&0) {
            return Ok(());
        }
        self.bound(kernel, push, spec, uniforms, texels, Launch::Groups(groups))
    }

    /// `dispatch_texels` with workgroup counts a kernel wrote to `args` at `offset`.
    pub fn dispatch_indirect_texels<P: Push>(&mut self, kernel: &Kernel, push: &P, spec: &P::Spec, texels: &[Texels], args: &Buffer, offset: u64) -> Result<()> {
        self.bound(kernel, push, spec, &[], texels, Launch::Indirect(args, offset))
    }

    fn bound<P: Push>(&mut self, kernel: &Kernel, push: &P, spec: &P::Spec, uniforms: &[(&Buffer, u64, u64)], texels: &[Texels], launch: Launch) -> Result<()> {
        assert_eq!(kernel.push_type, P::KERNEL.push_type, "{} takes other push constants", kernel.name());
        assert_eq!(uniforms.len() as u32, kernel.uniform_buffers, "uniform buffers of {}", kernel.name());
        assert_eq!(kernel.storage_images, 0, "{} writes images (dispatch_images)", kernel.name());
        assert_eq!(texels.len() as u32, kernel.texel_buffers, "texel buffers of {}", kernel.name());
        let views = texels.iter().map(|t| t.buffer.texel_view(t.format)).collect::<Result<Vec<_>>>()?;
        let spec = spec.values();
        let mut reads: Vec<u64> = uniforms.iter().map(|(b, _, _)| b.address()).chain(texels.iter().map(|t| t.buffer.address())).collect();
        if let Launch::Indirect(args, _) = launch {
            reads.push(args.address());
        }
        self.order(&push_access(push, &reads));
        self.bind(kernel, &spec, push)?;
        let p = self.shared.pipelines.lock().unwrap().get(&self.shared.device, kernel, &spec)?;
        let infos: Vec<[vk::DescriptorBufferInfo; 1]> = uniforms.iter().map(|(b, off, range)| [vk::DescriptorBufferInfo { buffer: b.raw(), offset: *off, range: *range }]).collect();
        let view_infos: Vec<[vk::BufferView; 1]> = views.iter().map(|&v| [v]).collect();
        let mut writes: Vec<vk::WriteDescriptorSet> = infos
            .iter()
            .enumerate()
            .map(|(i, info)| vk::WriteDescriptorSet::default().dst_binding(i as u32).descriptor_type(vk::DescriptorType::UNIFORM_BUFFER).buffer_info(info))
            .collect();
        let at = uniforms.len() as u32;
        writes.extend(view_infos.iter().enumerate().map(|(i, v)| {
            vk::WriteDescriptorSet::default().dst_binding(at + i as u32).descriptor_type(vk::DescriptorType::UNIFORM_TEXEL_BUFFER).texel_buffer_view(v)
        }));
        let pd = &self.shared.push_descriptor;
        // A kernel without descriptors pushes none (an empty push is invalid, and lavapipe
        // crashed on one).
        if !writes.is_empty() {
            // SAFETY: recording state; the layout's set 0 was created for push descriptors with
            // these bindings, and the buffers (and with them the views) outlive the submission:
            // the caller holds the uniform buffers, this recording keeps the texel buffers.
            unsafe {
                pd.cmd_push_descriptor_set(self.cmd, vk::PipelineBindPoint::COMPUTE, p.layout, 0, &writes);
            }
        }
        match launch {
            // SAFETY: recording state with the pipeline and its descriptors bound.
            Launch::Groups(g) => unsafe { self.shared.device.cmd_dispatch(self.cmd, g[0], g[1], g[2]) },
            // SAFETY: as above; `args` has INDIRECT_BUFFER usage and room for 3 u32 at `offset`.
            Launch::Indirect(args, offset) => unsafe { self.shared.device.cmd_dispatch_indirect(self.cmd, args.raw(), offset) },
        }
        Ok(())
    }

    /// The live engine buffer that holds device address `address` (to read a push constant's
    /// array as texels: its buffer and the array's offset in it).
    pub fn buffer_at(&self, address: u64) -> Option<Buffer> {
        Buffer::at_address(&self.shared, address)
    }

    /// Dispatches a kernel that writes storage images (set 0, bindings in order): each a view
    /// of an image in `vk::ImageLayout::GENERAL` that the caller keeps alive until the fence.
    pub fn dispatch_images<P: Push>(&mut self, kernel: &Kernel, push: &P, views: &[vk::ImageView], items: impl Into<Items>) -> Result<()> {
        assert_eq!(kernel.push_type, P::KERNEL.push_type, "{} takes other push constants", kernel.name());
        assert_eq!(views.len() as u32, kernel.storage_images, "storage images of {}", kernel.name());
        let groups = items.into().groups(kernel);
        if groups.contains(&0) {
            return Ok(());
        }
        // Images are outside the buffer tracking: order the dispatch after everything before.
        self.order(&push_access(push, &[]));
        self.barrier_all();
        self.bind(kernel, &[], push)?;
        let p = self.shared.pipelines.lock().unwrap().get(&self.shared.device, kernel, &[])?;
        let infos: Vec<[vk::DescriptorImageInfo; 1]> = views.iter().map(|&v| [vk::DescriptorImageInfo { sampler: vk::Sampler::null(), image_view: v, image_layout: vk::ImageLayout::GENERAL }]).collect();
        let writes: Vec<vk::WriteDescriptorSet> = infos
            .iter()
            .enumerate()
            .map(|(i, info)| vk::WriteDescriptorSet::default().dst_binding(kernel.uniform_buffers + i as u32).descriptor_type(vk::DescriptorType::STORAGE_IMAGE).image_info(info))
            .collect();
        // SAFETY: recording state; set 0 of the layout was made for push descriptors with these
        // bindings; the caller keeps the views alive until the fence.
        unsafe {
            self.shared.push_descriptor.cmd_push_descriptor_set(self.cmd, vk::PipelineBindPoint::COMPUTE, p.layout, 0, &writes);
            self.shared.device.cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]);
        }
        Ok(())
    }

    /// Moves a host's image between layouts (whole colour image), ordered after every earlier
    /// command and before every later one.
    pub fn image_layout(&mut self, image: vk::Image, from: vk::ImageLayout, to: vk::ImageLayout) {
        if from == to {
            return;
        }
        self.barriers += 1;
        let range = vk::ImageSubresourceRange { aspect_mask: vk::ImageAspectFlags::COLOR, base_mip_level: 0, level_count: 1, base_array_layer: 0, layer_count: 1 };
        let b = [vk::ImageMemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE)
            .dst_access_mask(vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE)
            .old_layout(from)
            .new_layout(to)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .image(image)
            .subresource_range(range)];
        // SAFETY: recording state; the host owns the image and names its current layout.
        unsafe {
            self.shared.device.cmd_pipeline_barrier(self.cmd, vk::PipelineStageFlags::ALL_COMMANDS, vk::PipelineStageFlags::ALL_COMMANDS, vk::DependencyFlags::empty(), &[], &[], &b)
        };
    }

    /// A barrier ordering everything before it against everything after it.
    fn barrier_all(&mut self) {
        self.barrier();
        self.written.clear();
        self.read.clear();
    }

    fn bind<P: bytemuck::Pod>(&mut self, kernel: &Kernel, spec: &[(u32, u32)], push: &P) -> Result<()> {
        assert!(std::mem::size_of::<P>() as u32 >= kernel.push_size, "push constants of {}", kernel.name());
        if self.shared.kernel_stages {
            let name = if self.shared.each_dispatch { format!("{:03}.{}.{}", self.stages.len(), self.stage, kernel.name()) } else { format!("{}.{}", self.stage, kernel.name()) };
            self.begin_stage(&name);
        }
        let p = self.shared.pipelines.lock().unwrap().get(&self.shared.device, kernel, spec)?;
        let d = &self.shared.device;
        // SAFETY: recording state; pipeline and layout are live for the device's lifetime.
        unsafe {
            d.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::COMPUTE, p.pipeline);
            if kernel.push_size > 0 {
                let bytes = &bytemuck::bytes_of(push)[..kernel.push_size as usize];
                d.cmd_push_constants(self.cmd, p.layout, vk::ShaderStageFlags::COMPUTE, 0, bytes);
            }
        }
        Ok(())
    }

    /// Dispatches with workgroup counts a kernel wrote to `args` at `offset`.
    pub fn dispatch_indirect<P: Push>(&mut self, push: &P, args: &Buffer, offset: u64) -> Result<()> {
        self.dispatch_indirect_spec(push, &P::Spec::default(), args, offset)
    }

    /// `dispatch_indirect` with specialization constants.
    pub fn dispatch_indirect_spec<P: Push>(&mut self, push: &P, spec: &P::Spec, args: &Buffer, offset: u64) -> Result<()> {
        self.order(&push_access(push, &[args.address()]));
        self.bind(&P::KERNEL, &spec.values(), push)?;
        // SAFETY: recording state; `args` has INDIRECT_BUFFER usage and room for 3 u32.
        unsafe { self.shared.device.cmd_dispatch_indirect(self.cmd, args.raw(), offset) };
        Ok(())
    }

    /// Fills `size` bytes (whole buffer with `vk::WHOLE_SIZE`) with a repeated u32.
    pub fn fill(&mut self, buf: &Buffer, value: u32) {
        self.order(&[(buf.address(), true)]);
        // SAFETY: recording state; the buffer has TRANSFER_DST usage.
        unsafe { self.shared.device.cmd_fill_buffer(self.cmd, buf.raw(), 0, vk::WHOLE_SIZE, value) };
    }

    /// Writes `bytes` (at most 65,536, a multiple of 4) into `buf` at `offset` inside the command
    /// stream: per-frame constants need no staging submit and no host-visible memory.
    pub fn update(&mut self, buf: &Buffer, offset: u64, bytes: &[u8]) {
        assert!(bytes.len() <= 65536 && bytes.len() % 4 == 0 && offset % 4 == 0, "update of {} bytes", bytes.len());
        assert!(offset + bytes.len() as u64 <= buf.size(), "update past the end of {}", buf.name());
        if bytes.is_empty() {
            return;
        }
        self.order(&[(buf.address(), true)]);
        // SAFETY: recording state; the buffer has TRANSFER_DST usage; size and offset checked.
        unsafe { self.shared.device.cmd_update_buffer(self.cmd, buf.raw(), offset, bytes) };
    }

    pub fn copy(&mut self, src: &Buffer, src_offset: u64, dst: &Buffer, dst_offset: u64, size: u64) {
        if size == 0 {
            return;
        }
        self.order(&[(src.address(), false), (dst.address(), true)]);
        let region = [vk::BufferCopy { src_offset, dst_offset, size }];
        // SAFETY: recording state; both buffers have transfer usage; the caller keeps the ranges in bounds.
        unsafe { self.shared.device.cmd_copy_buffer(self.cmd, src.raw(), dst.raw(), &region) };
    }

    /// Orders the next command after earlier ones from what it reads and writes (addresses
    /// anywhere inside a buffer): a barrier only where it reads or writes a buffer written since
    /// the last barrier, or writes one read since then. It also keeps each buffer alive until
    /// the fence. An address of no live engine buffer is ordered after everything.
    fn order(&mut self, access: &[(u64, bool)]) {
        self.commands += 1;
        let mut keys = Vec::with_capacity(access.len());
        let mut hazard = false;
        for &(address, writes) in access {
            if address == 0 {
                continue;
            }
            let key = match Buffer::at_address(&self.shared, address) {
                Some(b) => {
                    let key = b.address();
                    self.keep.entry(key).or_insert(b);
                    key
                }
                None => {
                    hazard = true;
                    address
                }
            };
            hazard |= self.written.contains(&key) || (writes && self.read.contains(&key));
            keys.push((key, writes));
        }
        if hazard {
            self.barrier();
            self.written.clear();
            self.read.clear();
        }
        for (key, writes) in keys {
            if writes {
                self.written.insert(key);
            } else {
                self.read.insert(key);
            }
        }
    }

    /// Barriers this recording holds so far.
    pub fn barriers(&self) -> u32 {
        self.barriers
    }

    /// Makes every earlier write visible to every later read, indirect arguments included.
    fn barrier(&mut self) {
        self.barriers += 1;
        let mb = [vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE)
            .dst_access_mask(
                vk::AccessFlags::SHADER_READ
                    | vk::AccessFlags::SHADER_WRITE
                    | vk::AccessFlags::INDIRECT_COMMAND_READ
                    | vk::AccessFlags::TRANSFER_READ
                    | vk::AccessFlags::TRANSFER_WRITE,
            )];
        // SAFETY: recording state; a plain global memory barrier.
        unsafe {
            self.shared.device.cmd_pipeline_barrier(
                self.cmd,
                vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER,
                vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::DRAW_INDIRECT,
                vk::DependencyFlags::empty(),
                &mb,
                &[],
                &[],
            )
        };
    }

    /// Runs the recorded work, waits for it, and returns the stage times (empty without
    /// timestamps).
    pub fn submit(self) -> Result<StageTimes> {
        self.submit_async()?.wait()
    }

    /// Starts the recorded work and returns at once; the caller may record the next frame
    /// while this one runs. The recording's buffers stay alive until `InFlight::wait` (or
    /// its drop, which waits).
    pub fn submit_async(self) -> Result<InFlight> {
        self.submit_with(&[], &[])
    }

    /// `submit_async` that first waits for each timeline semaphore to reach its value and
    /// signals each `(semaphore, value)` of `signals` when done (a host's synchronisation; the
    /// host enabled `timelineSemaphore`).
    pub fn submit_with(mut self, waits: &[(vk::Semaphore, u64)], signals: &[(vk::Semaphore, u64)]) -> Result<InFlight> {
        self.close_label();
        let end_q = self.stamp();
        let d = &self.shared.device;
        // SAFETY: recording state.
        unsafe { d.end_command_buffer(self.cmd)? };
        // SAFETY: valid create info.
        let fence = unsafe { d.create_fence(&vk::FenceCreateInfo::default(), None)? };
        let cmds = [self.cmd];
        let wait_sems: Vec<vk::Semaphore> = waits.iter().map(|w| w.0).collect();
        let wait_values: Vec<u64> = waits.iter().map(|w| w.1).collect();
        let wait_stages = vec![vk::PipelineStageFlags::ALL_COMMANDS; waits.len()];
        let signal_sems: Vec<vk::Semaphore> = signals.iter().map(|s| s.0).collect();
        let signal_values: Vec<u64> = signals.iter().map(|s| s.1).collect();
        let mut timeline = vk::TimelineSemaphoreSubmitInfo::default().wait_semaphore_values(&wait_values).signal_semaphore_values(&signal_values);
        let mut submit = vk::SubmitInfo::default().command_buffers(&cmds).wait_semaphores(&wait_sems).wait_dst_stage_mask(&wait_stages).signal_semaphores(&signal_sems);
        if !waits.is_empty() || !signals.is_empty() {
            submit = submit.push_next(&mut timeline);
        }
        let si = [submit];
        let result = {
            // The pool lock also serialises queue access (queues are externally synchronised).
            let _pool = self.shared.command_pool.lock().unwrap();
            // SAFETY: the command buffer is complete; the fence is unsignalled.
            unsafe { d.queue_submit(self.shared.queue, &si, fence) }
        };
        if let Err(e) = result {
            // SAFETY: the submit failed, so the fence is not in use.
            unsafe { d.destroy_fence(fence, None) };
            return Err(e.into());
        }
        use std::sync::atomic::Ordering::Relaxed;
        self.shared.counters.in_flight.fetch_add(1, Relaxed);
        self.shared.counters.barriers.fetch_add(self.barriers as u64, Relaxed);
        self.shared.counters.commands.fetch_add(self.commands as u64, Relaxed);
        Ok(InFlight { rec: Some(self), fence, end_q, waited: false })
    }
}

/// A submitted recording: `wait` for its fence, then read what it wrote.
pub struct InFlight {
    rec: Option<Recorder>,
    fence: vk::Fence,
    end_q: Option<u32>,
    waited: bool,
}

impl InFlight {
    /// Waits for the work and returns its stage times (empty without timestamps).
    pub fn wait(mut self) -> Result<StageTimes> {
        self.wait_fence()?;
        let rec = self.rec.as_ref().unwrap();
        let d = &rec.shared.device;
        let mut times = StageTimes::default();
        if let (Some(pool), Some(end)) = (rec.queries, self.end_q) {
            let mut raw = vec![0u64; end as usize + 1];
            // SAFETY: queries 0..=end were written in this submission, which finished.
            unsafe { d.get_query_pool_results(pool, 0, &mut raw, vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT)? };
            let period = rec.shared.info.timestamp_period_ns;
            for (i, (name, q)) in rec.stages.iter().enumerate() {
                let next = rec.stages.get(i + 1).map(|s| s.1).unwrap_or(end);
                let ms = raw[next as usize].saturating_sub(raw[*q as usize]) as f64 * period / 1e6;
                match times.0.iter_mut().find(|(n, _)| n == name) {
                    Some(e) => e.1 += ms,
                    None => times.0.push((name.clone(), ms)),
                }
            }
        }
        Ok(times)
    }

    fn wait_fence(&mut self) -> Result<()> {
        if self.waited {
            return Ok(());
        }
        self.waited = true;
        let shared = &self.rec.as_ref().unwrap().shared;
        let d = &shared.device;
        // SAFETY: the fence belongs to this device and was submitted.
        let waited = unsafe { d.wait_for_fences(&[self.fence], true, u64::MAX) };
        use std::sync::atomic::Ordering::Relaxed;
        shared.counters.in_flight.fetch_sub(1, Relaxed);
        shared.counters.submits.fetch_add(1, Relaxed);
        // SAFETY: the wait finished (or the device was lost), so the fence is not in use.
        unsafe { d.destroy_fence(self.fence, None) };
        Ok(waited?)
    }
}

impl Drop for InFlight {
    fn drop(&mut self) {
        // The command buffer and the buffers it uses are freed only once the GPU is done.
        let _ = self.wait_fence();
        self.rec.take();
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let d = &self.shared.device;
        // SAFETY: an `InFlight` drops its recorder only after the fence; an unsubmitted buffer
        // was never in use.
        unsafe {
            if let Some(q) = self.queries.take() {
                d.destroy_query_pool(q, None);
            }
            let pool = self.shared.command_pool.lock().unwrap();
            d.free_command_buffers(*pool, &[self.cmd]);
        }
    }
}

/// (address, writes) of every buffer a dispatch touches: its push constants' buffer references
/// with the access the shader declares, plus `reads` (uniform buffers, indirect arguments).
fn push_access<P: Push>(push: &P, reads: &[u64]) -> Vec<(u64, bool)> {
    let mut v: Vec<(u64, bool)> = reads.iter().map(|&a| (a, false)).collect();
    push.buffers(&mut |a, w| v.push((a, w)));
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The control for `PERSONA_VALIDATION=sync`: two writes to one buffer with no barrier
    /// between them are reported (so a clean suite under it means the derived barriers hold),
    /// and the recorder's own ordering of the same writes is clean.
    #[test]
    fn synchronisation_validation_sees_a_missing_barrier() {
        let opts = crate::DeviceOptions { validation: true, sync_validation: true, ..Default::default() };
        let dev = match Device::new(&opts) {
            Ok(d) => d,
            Err(crate::Error::NoValidationLayer) if std::env::var("CI").as_deref() != Ok("true") => {
                eprintln!("note: no validation layer; skipped");
                return;
            }
            Err(e) => panic!("{e}"),
        };
        let buf = Buffer::new(&dev, "sync.control", 256).unwrap();
        let mut rec = dev.recorder().unwrap();
        rec.fill(&buf, 1);
        rec.fill(&buf, 2);
        rec.submit().unwrap();
        assert!(dev.validation_messages().is_empty(), "{:?}", dev.validation_messages());
        let mut rec = dev.recorder().unwrap();
        rec.fill(&buf, 1);
        // SAFETY: recording state; the buffer has TRANSFER_DST usage. The missing barrier
        // before this second write is the hazard under test.
        unsafe { rec.shared.device.cmd_fill_buffer(rec.cmd, buf.raw(), 0, vk::WHOLE_SIZE, 2) };
        rec.submit().unwrap();
        let m = dev.validation_messages();
        assert!(m.iter().any(|x| x.contains("SYNC-HAZARD-WRITE-AFTER-WRITE")), "{m:?}");
    }
}

/// How a bound dispatch launches: workgroup counts known when recording, or written by a kernel.
#[derive(Clone, Copy)]
enum Launch<'a> {
    Groups([u32; 3]),
    Indirect(&'a Buffer, u64),
}
