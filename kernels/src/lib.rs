//! The kernels of the persona engine: SPIR-V compiled from `glsl/` at build time, one table of
//! every kernel with its push-constant struct, and the CPU twin of each kernel (`cpu`).
pub mod cpu;
mod table;
pub use table::*;

/// Bytes of a slice of plain values (for uploads).
pub fn bytemuck_cast<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// One compiled kernel, as `build.rs` reflected it.
#[derive(Clone, Copy, Debug)]
pub struct KernelSpirv {
    /// The stage's one name: `.comp` file, binding, CPU twin, debug label, bench stage.
    pub name: &'static str,
    /// SPIR-V bytes (little endian words).
    pub spirv: &'static [u8],
    /// Size of the shader's push-constant block in bytes.
    pub push_size: u32,
    /// Workgroup size.
    pub local_size: [u32; 3],
    /// Uniform buffers at set 0, bindings 0.. (pushed with VK_KHR_push_descriptor).
    pub uniform_buffers: u32,
}

mod gen {
    use super::KernelSpirv;
    include!(concat!(env!("OUT_DIR"), "/kernels_gen.rs"));
}
