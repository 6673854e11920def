//! GPU buffers: device memory reached by device address, with uploads and downloads that go
//! straight through the mapping when the memory is host-visible (lavapipe, integrated GPUs)
//! and through a staging buffer otherwise.
use super::{c_name, Device, Shared};
use crate::{Error, Result};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// A storage buffer owned by the engine. Cloning shares it (a recording holds clones of the
/// buffers it uses until its fence); dropping the last clone frees its memory.
#[derive(Clone)]
pub struct Buffer(Arc<BufferInner>);

impl std::ops::Deref for Buffer {
    type Target = BufferInner;
    fn deref(&self) -> &BufferInner {
        &self.0
    }
}

impl Buffer {
    /// The live buffer whose memory holds device address `address` (push constants name
    /// buffers by address; a recording finds them here to order and keep them).
    pub(crate) fn at_address(shared: &Shared, address: u64) -> Option<Buffer> {
        let map = shared.buffers.lock().unwrap();
        let (_, (end, weak)) = map.range(..=address).next_back()?;
        if address >= *end {
            return None;
        }
        weak.upgrade().map(Buffer)
    }
}

/// The buffer itself, behind `Buffer`'s shared handle.
pub struct BufferInner {
    shared: Arc<Shared>,
    raw: vk::Buffer,
    allocation: Option<Allocation>,
    size: u64,
    address: u64,
    name: String,
    /// The buffer as texels of each `TexelFormat`, each view made on first use (`texel_view`).
    texel_views: [std::sync::OnceLock<vk::BufferView>; 6],
}

impl Buffer {
    /// A device-local buffer of `size` bytes (at least 16, so empty inputs still have an address).
    pub fn new(dev: &Device, name: &str, size: u64) -> Result<Buffer> {
        Self::with_location(dev, name, size, MemoryLocation::GpuOnly)
    }

    fn with_location(dev: &Device, name: &str, size: u64, location: MemoryLocation) -> Result<Buffer> {
        let shared = dev.shared.clone();
        let max = shared.info.max_allocation;
        if max > 0 && size > max {
            return Err(Error::Limit { what: format!("buffer {name}"), size, limit: max });
        }
        // Whole 16-byte words, so kernels may read the last partial uvec4 of a u32 array.
        let size = size.max(16).next_multiple_of(16);
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::INDIRECT_BUFFER
            | vk::BufferUsageFlags::UNIFORM_BUFFER
            | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        let info = vk::BufferCreateInfo::default().size(size).usage(usage).sharing_mode(vk::SharingMode::EXCLUSIVE);
        let d = &shared.device;
        // SAFETY: valid device and create info.
        let raw = unsafe { d.create_buffer(&info, None)? };
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { d.get_buffer_memory_requirements(raw) };
        let alloc = shared.allocator.lock().unwrap().allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let allocation = match alloc {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: the buffer is unused and unbound.
                unsafe { d.destroy_buffer(raw, None) };
                return Err(e.into());
            }
        };
        // SAFETY: memory and offset come from an allocation made for these requirements.
        unsafe { d.bind_buffer_memory(raw, allocation.memory(), allocation.offset())? };
        // SAFETY: the buffer has SHADER_DEVICE_ADDRESS usage and bound memory.
        let address = unsafe { d.get_buffer_device_address(&vk::BufferDeviceAddressInfo::default().buffer(raw)) };
        if let Some(du) = &shared.debug_utils {
            let cname = c_name(name);
            let ni = vk::DebugUtilsObjectNameInfoEXT::default().object_handle(raw).object_name(&cname);
            // SAFETY: naming a live object.
            let _ = unsafe { du.set_debug_utils_object_name(&ni) };
        }
        let inner = Arc::new(BufferInner { shared: shared.clone(), raw, allocation: Some(allocation), size, address, name: name.into(), texel_views: Default::default() });
        shared.buffers.lock().unwrap().insert(address, (address + size, Arc::downgrade(&inner)));
        Ok(Buffer(inner))
    }

    /// A device buffer holding `data`.
    pub fn from_slice<T: bytemuck::Pod>(dev: &Device, name: &str, data: &[T]) -> Result<Buffer> {
        let b = Buffer::new(dev, name, std::mem::size_of_val(data) as u64)?;
        b.write(dev, 0, bytemuck::cast_slice(data))?;
        Ok(b)
    }

}

impl BufferInner {
    pub fn address(&self) -> u64 {
        self.address
    }
    /// This buffer as a kernel's buffer reference (the push struct's field type decides which).
    pub fn gpu<R: persona_kernels::BufferRef>(&self) -> R {
        R::from_address(self.address)
    }

    /// A buffer reference `offset` bytes into this buffer.
    pub fn gpu_at<R: persona_kernels::BufferRef>(&self, offset: u64) -> R {
        assert!(offset < self.size, "offset {offset} past the end of {}", self.name);
        R::from_address(self.address + offset)
    }

    pub fn size(&self) -> u64 {
        self.size
    }
    pub fn name(&self) -> &str {
        &self.name
    }
    pub(crate) fn raw(&self) -> vk::Buffer {
        self.raw
    }

    fn mapped(&self) -> Option<std::ptr::NonNull<std::ffi::c_void>> {
        self.allocation.as_ref().and_then(|a| a.mapped_ptr())
    }

}

impl Buffer {
    /// Writes `bytes` at `offset`. The GPU must not be using the buffer.
    pub fn write(&self, dev: &Device, offset: u64, bytes: &[u8]) -> Result<()> {
        assert!(offset + bytes.len() as u64 <= self.size, "write past the end of {}", self.name);
        if bytes.is_empty() {
            return Ok(());
        }
        if let Some(p) = self.mapped() {
            // SAFETY: the range is inside the mapped allocation (asserted), memory is
            // host-coherent as gpu-allocator maps it, and no GPU work touches it now.
            unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), (p.as_ptr() as *mut u8).add(offset as usize), bytes.len()) };
            return Ok(());
        }
        let staging = Buffer::with_location(dev, "staging_upload", bytes.len() as u64, MemoryLocation::CpuToGpu)?;
        staging.write(dev, 0, bytes)?;
        let mut rec = dev.recorder()?;
        rec.copy(&staging, 0, self, offset, bytes.len() as u64);
        rec.submit()?;
        Ok(())
    }

    /// Reads `len` bytes at `offset`. Waits for nothing: call after the work that wrote it.
    pub fn read(&self, dev: &Device, offset: u64, len: u64) -> Result<Vec<u8>> {
        assert!(offset + len <= self.size, "read past the end of {}", self.name);
        if let Some(p) = self.mapped() {
            let mut out = vec![0u8; len as usize];
            // SAFETY: range inside the mapped allocation; the GPU work that wrote it finished.
            unsafe { std::ptr::copy_nonoverlapping((p.as_ptr() as *const u8).add(offset as usize), out.as_mut_ptr(), len as usize) };
            return Ok(out);
        }
        let staging = Buffer::with_location(dev, "staging_download", len, MemoryLocation::GpuToCpu)?;
        let mut rec = dev.recorder()?;
        rec.copy(self, offset, &staging, 0, len);
        rec.submit()?;
        staging.read(dev, 0, len)
    }

    /// The first `count` elements as `T`.
    pub fn read_vec<T: bytemuck::Pod>(&self, dev: &Device, count: usize) -> Result<Vec<T>> {
        let bytes = self.read(dev, 0, (count * std::mem::size_of::<T>()) as u64)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}

impl BufferInner {
    /// Whether `texel_view` can cover the whole buffer (`maxTexelBufferElements` floats).
    pub fn fits_texel_view(&self) -> bool {
        self.size <= self.shared.info.max_texel_elements as u64 * 4
    }

    /// The whole buffer as a uniform texel buffer of floats (R32_SFLOAT), vec4s
    /// (R32G32B32A32_SFLOAT), u32s (R32_UINT), uvec4s (R32G32B32A32_UINT) or, where the device
    /// has them, vec3s (R32G32B32_SFLOAT), for kernels that read it with `texelFetch`
    /// (`Recorder::dispatch_texels`): on lavapipe a texel fetch of eight lanes is one gather (a
    /// vec4 texel eight 16-byte loads and a transpose), where a storage load is a loop over the
    /// lanes. Errors when the buffer holds more floats than the device's
    /// `maxTexelBufferElements`.
    pub fn texel_view(&self, format: TexelFormat) -> Result<vk::BufferView> {
        let slot = &self.texel_views[format as usize];
        if let Some(v) = slot.get() {
            return Ok(*v);
        }
        if !self.fits_texel_view() {
            let limit = self.shared.info.max_texel_elements as u64 * 4;
            return Err(Error::Limit { what: format!("texel buffer {}", self.name), size: self.size, limit });
        }
        let (vk_format, texel) = match format {
            TexelFormat::F32 => (vk::Format::R32_SFLOAT, 4),
            TexelFormat::Vec4 => (vk::Format::R32G32B32A32_SFLOAT, 16),
            TexelFormat::U32 => (vk::Format::R32_UINT, 4),
            TexelFormat::UVec4 => (vk::Format::R32G32B32A32_UINT, 16),
            TexelFormat::UVec2 => (vk::Format::R32G32_UINT, 8),
            TexelFormat::Vec3 if self.shared.info.texel_vec3 => (vk::Format::R32G32B32_SFLOAT, 12),
            TexelFormat::Vec3 => return Err(Error::Invalid(format!("texel buffer {} as vec3s: the device has no R32G32B32_SFLOAT texel buffers", self.name))),
        };
        // A vec4 view covers whole texels only (a buffer's size is a multiple of 4 bytes).
        let range = self.size / texel * texel;
        let info = vk::BufferViewCreateInfo::default().buffer(self.raw).format(vk_format).offset(0).range(range);
        // SAFETY: the buffer is live with UNIFORM_TEXEL_BUFFER usage; uniform texel buffers of
        // the 1-, 2- and 4-component formats here are required of every device,
        // R32G32B32_SFLOAT's was checked above; the range is inside the buffer and the limit
        // (a wider view has fewer texels than the float view).
        let view = unsafe { self.shared.device.create_buffer_view(&info, None)? };
        match slot.set(view) {
            Ok(()) => Ok(view),
            Err(view) => {
                // Another thread made one first: keep that.
                // SAFETY: this view was just made and never used.
                unsafe { self.shared.device.destroy_buffer_view(view, None) };
                Ok(*slot.get().unwrap())
            }
        }
    }
}

/// How a kernel reads a buffer as texels (`Texels`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexelFormat {
    /// One float per texel (R32_SFLOAT).
    F32 = 0,
    /// Four floats per texel (R32G32B32A32_SFLOAT): texel i is floats 4i..4i + 4.
    Vec4 = 1,
    /// One 32-bit unsigned integer per texel (R32_UINT, a `utextureBuffer`).
    U32 = 2,
    /// Four 32-bit unsigned integers per texel (R32G32B32A32_UINT, a `utextureBuffer`).
    UVec4 = 3,
    /// Three floats per texel (R32G32B32_SFLOAT, where `DeviceInfo::texel_vec3`).
    Vec3 = 4,
    /// Two 32-bit unsigned integers per texel (R32G32_UINT, a `utextureBuffer`): the serial
    /// sort's (key, value) pairs.
    UVec2 = 5,
}

/// A buffer bound as a uniform texel buffer (`Recorder::dispatch_texels`), read whole.
#[derive(Clone, Copy)]
pub struct Texels<'a> {
    pub buffer: &'a Buffer,
    pub format: TexelFormat,
}

impl<'a> Texels<'a> {
    /// `buffer` as floats.
    pub fn floats(buffer: &'a Buffer) -> Self {
        Texels { buffer, format: TexelFormat::F32 }
    }

    /// `buffer` as vec4s.
    pub fn vec4s(buffer: &'a Buffer) -> Self {
        Texels { buffer, format: TexelFormat::Vec4 }
    }

    /// `buffer` read from `offset` bytes on: as vec4s where `vec4` holds and the offset is on a
    /// vec4, else as floats; with the offset in its texels (a kernel's `_at` push constant).
    /// `floats_per_texel` tells the kernel which.
    pub fn floats_from(buffer: &'a Buffer, offset: u64, vec4: bool) -> (Self, u32) {
        if vec4 && offset % 16 == 0 {
            (Self::vec4s(buffer), (offset / 16) as u32)
        } else {
            (Self::floats(buffer), (offset / 4) as u32)
        }
    }

    /// A [N, channels] feature buffer as the rasterizers read it: vec4s where `channels` is a
    /// multiple of four (a quarter of the fetches), vec3s for three channels where the device
    /// has such texel buffers (one fetch instead of three: a float texel fetch is a gather,
    /// about 15% of the CPU forward at three channels on Zen 1), else floats. The kernels take
    /// `floats_per_texel` as a specialisation constant.
    pub fn features(buffer: &'a Buffer, channels: u32) -> Self {
        if channels % 4 == 0 {
            Self::vec4s(buffer)
        } else if channels == 3 && buffer.shared.info.texel_vec3 {
            Texels { buffer, format: TexelFormat::Vec3 }
        } else {
            Self::floats(buffer)
        }
    }

    /// Floats per texel of a float format (1, 3 or 4; 0 for the integer formats).
    pub fn floats_per_texel(&self) -> u32 {
        match self.format {
            TexelFormat::F32 => 1,
            TexelFormat::Vec3 => 3,
            TexelFormat::Vec4 => 4,
            TexelFormat::U32 | TexelFormat::UVec2 | TexelFormat::UVec4 => 0,
        }
    }

    /// `buffer` as 32-bit unsigned integers.
    pub fn u32s(buffer: &'a Buffer) -> Self {
        Texels { buffer, format: TexelFormat::U32 }
    }

    /// `buffer` as uvec4s of 32-bit unsigned integers.
    pub fn uvec4s(buffer: &'a Buffer) -> Self {
        Texels { buffer, format: TexelFormat::UVec4 }
    }

    /// `buffer` as uvec2s of 32-bit unsigned integers.
    pub fn uvec2s(buffer: &'a Buffer) -> Self {
        Texels { buffer, format: TexelFormat::UVec2 }
    }
}

impl Drop for BufferInner {
    fn drop(&mut self) {
        for slot in &mut self.texel_views {
            if let Some(v) = slot.take() {
                // SAFETY: as for the buffer below: no recording uses it once the last clone is
                // gone.
                unsafe { self.shared.device.destroy_buffer_view(v, None) };
            }
        }
        self.shared.buffers.lock().unwrap().remove(&self.address);
        if let Some(a) = self.allocation.take() {
            let _ = self.shared.allocator.lock().unwrap().free(a);
        }
        // SAFETY: recordings hold a clone of every buffer they use until their fence, so no GPU
        // work uses the buffer once the last clone is gone.
        unsafe { self.shared.device.destroy_buffer(self.raw, None) };
    }
}
