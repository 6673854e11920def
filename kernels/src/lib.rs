//! The kernels of the persona engine: SPIR-V compiled from `glsl/` at build time, the Rust side
//! of each kernel generated from its SPIR-V (push structs, buffer-reference types with their
//! access, specialization constants, workgroup sizes, the GLSL constants), and the CPU twin of
//! each kernel (`cpu`).
pub mod cpu;
pub mod lpips;
pub mod net;
mod table;
pub use table::*;

/// Bytes of a slice of plain values (for uploads).
pub fn bytemuck_cast<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// One compiled kernel, as `build.rs` reflected it from its SPIR-V.
#[derive(Clone, Copy, Debug)]
pub struct Kernel {
    /// The stage's one name: `.comp` file, binding, CPU twin, debug label, bench stage.
    pub name: &'static str,
    /// SPIR-V bytes (little endian words).
    pub spirv: &'static [u8],
    /// Size of the shader's push-constant block in bytes.
    pub push_size: u32,
    /// The generated push struct this kernel takes (variants share their base's).
    pub push_type: &'static str,
    /// Workgroup size.
    pub local_size: [u32; 3],
    /// Work items one workgroup covers along x and y: the kernel's `ITEMS_PER_GROUP` (and
    /// `ITEMS_PER_GROUP_Y`), else its workgroup size.
    pub items_per_group: [u32; 2],
    /// Uniform buffers at set 0, bindings 0.. (pushed with VK_KHR_push_descriptor).
    pub uniform_buffers: u32,
    /// Storage images at set 0, bindings after the uniform buffers (pushed too).
    pub storage_images: u32,
    /// Uniform texel buffers (R32_SFLOAT views) at set 0, bindings after the storage images.
    pub texel_buffers: u32,
}

impl Kernel {
    pub fn name(&self) -> &'static str {
        self.name
    }
}

/// A buffer reference in a push struct: a device address whose element type and access come
/// from the GLSL block it points to.
pub trait BufferRef: Copy {
    type Elem;
    /// Whether some kernel may write through this type (read-only types are `...In`).
    const WRITES: bool;
    fn from_address(address: u64) -> Self;
    fn address(self) -> u64;
}

/// Specialization constants of a kernel: `(constant_id, value)` pairs.
pub trait Spec: Copy + Default + std::fmt::Debug {
    fn values(&self) -> Vec<(u32, u32)>;
}

/// The specialization of a kernel that has none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct NoSpec;
impl Spec for NoSpec {
    fn values(&self) -> Vec<(u32, u32)> {
        Vec::new()
    }
}

/// A generated push struct: it knows its kernel, its specialization constants and which
/// buffers the kernel reads and writes through it.
pub trait Push: bytemuck::Pod {
    const KERNEL: Kernel;
    type Spec: Spec;
    /// Calls `f(address, writes)` for each buffer reference (address 0: none).
    fn buffers(&self, f: &mut dyn FnMut(u64, bool));
}

mod gen {
    include!(concat!(env!("OUT_DIR"), "/kernels_gen.rs"));
}
pub use gen::*;

/// The `const uint` values of the GLSL sources: `common/*.glsl` at the top, each kernel's own
/// in a module named after it.
pub mod consts {
    include!(concat!(env!("OUT_DIR"), "/consts_gen.rs"));
}
