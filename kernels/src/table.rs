//! The one table of every kernel: its SPIR-V and the `#[repr(C)]` push-constant struct the host
//! fills. Each entry checks at compile time that the struct's size is the shader's block size.
use crate::{gen, KernelSpirv};
use bytemuck::{Pod, Zeroable};

/// A kernel the engine can dispatch, with the byte size of its push constants.
#[derive(Clone, Copy, Debug)]
pub struct Kernel {
    pub spirv: KernelSpirv,
    pub push_size: u32,
}

impl Kernel {
    pub fn name(&self) -> &'static str {
        self.spirv.name
    }
}

macro_rules! kernel_table {
    ($($id:ident = $spv:ident, $push:ty;)*) => {
        $(
            pub const $id: Kernel = Kernel { spirv: gen::$spv, push_size: std::mem::size_of::<$push>() as u32 };
            const _: () = assert!(
                std::mem::size_of::<$push>() as u32 == gen::$spv.push_size,
                concat!("the push-constant struct of ", stringify!($spv), " disagrees with its shader")
            );
        )*
        /// Every kernel, in table order.
        pub const ALL_KERNELS: &[Kernel] = &[$($id),*];
    };
}

kernel_table! {
    PROJECT_FWD = PROJECT_FWD, ProjectFwdPush;
    SORT_SETUP = SORT_SETUP, SortSetupPush;
    SORT_COUNT = SORT_COUNT, SortCountPush;
    SORT_SCATTER = SORT_SCATTER, SortScatterPush;
    SCAN_BLOCKS = SCAN_BLOCKS, ScanPush;
    SCAN_ADD = SCAN_ADD, ScanPush;
    GATHER_COUNTS = GATHER_COUNTS, GatherCountsPush;
    EMIT_ISECTS = EMIT_ISECTS, EmitIsectsPush;
    TILE_RANGES = TILE_RANGES, TileRangesPush;
    RASTERIZE_FWD = RASTERIZE_FWD, RasterizeFwdPush;
    ISECT_GAUSSIANS = ISECT_GAUSSIANS, IsectGaussiansPush;
    RASTERIZE_BWD = RASTERIZE_BWD, RasterizeBwdPush;
    RASTERIZE_BWD_CAS = RASTERIZE_BWD_CAS, RasterizeBwdPush;
    ACCUMULATE_ISECTS = ACCUMULATE_ISECTS, AccumulateIsectsPush;
    PROJECT_BWD = PROJECT_BWD, ProjectBwdPush;
    L1_LOSS = L1_LOSS, L1LossPush;
    SSIM_PREPARE = SSIM_PREPARE, SsimPreparePush;
    BLUR = BLUR, BlurPush;
    SSIM_MAP = SSIM_MAP, SsimMapPush;
    SSIM_GRAD = SSIM_GRAD, SsimGradPush;
    REDUCE_SUM = REDUCE_SUM, ReduceSumPush;
    ADAM_STEP = ADAM_STEP, AdamStepPush;
    COUNT_NONFINITE = COUNT_NONFINITE, CountNonfinitePush;
    ACTIVATE_FWD = ACTIVATE_FWD, ActivateFwdPush;
    ACTIVATE_BWD = ACTIVATE_BWD, ActivateBwdPush;
    LBS_FWD = LBS_FWD, LbsFwdPush;
    LBS_BWD = LBS_BWD, LbsBwdPush;
    LBS_BWD_TRANSFORMS = LBS_BWD_TRANSFORMS, LbsBwdTransformsPush;
    NORMALS_FWD = NORMALS_FWD, NormalsFwdPush;
    NORMALS_BWD_FACES = NORMALS_BWD_FACES, NormalsBwdFacesPush;
    NORMALS_BWD_VERTS = NORMALS_BWD_VERTS, NormalsBwdVertsPush;
    DEFORM_TRIPLANE = DEFORM_TRIPLANE, DeformTriplanePush;
    DEFORM_POSE = DEFORM_POSE, DeformPosePush;
    DEFORM_MLP = DEFORM_MLP, DeformMlpPush;
    PEAK_FMA = PEAK_FMA, PeakFmaPush;
    DEFORM_BWD = DEFORM_BWD, DeformBwdPush;
    DEFORM_BWD_CAS = DEFORM_BWD_CAS, DeformBwdPush;
}

/// Per-frame constants (`glsl/common/frame.glsl`, scalar layout).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct FrameParams {
    /// World-to-camera rotation, row-major.
    pub rot: [f32; 9],
    pub trans: [f32; 3],
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// Variance in px^2 added to every projected covariance.
    pub filter2d: f32,
    /// 1: multiply opacity by sqrt(det S / det S') (Mip-Splatting).
    pub compensation: u32,
    /// World-space variance of the Mip-Splatting 3D filter; 0 turns it off.
    pub filter3d: f32,
    pub near: f32,
    pub width: u32,
    pub height: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
    pub n_gaussians: u32,
    pub channels: u32,
    /// Room for (tile, Gaussian) intersections; more is an overflow.
    pub isect_capacity: u32,
    pub _pad0: u32,
    pub background: [f32; 16],
}

/// Device addresses are `u64`; every push struct lists them before its scalars.
pub type Addr = u64;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ProjectFwdPush {
    pub frame: Addr,
    pub means: Addr,
    pub sigmas: Addr,
    pub opacities: Addr,
    pub splat2d: Addr,
    pub tile_rect: Addr,
    pub tile_counts: Addr,
    pub depth_keys: Addr,
    pub depth_vals: Addr,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SortSetupPush {
    pub src: Addr,
    pub state: Addr,
    pub capacity: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SortCountPush {
    pub keys: Addr,
    pub state: Addr,
    pub hist: Addr,
    pub stride: u32,
    pub shift: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SortScatterPush {
    pub keys_in: Addr,
    pub vals_in: Addr,
    pub state: Addr,
    pub hist: Addr,
    pub keys_out: Addr,
    pub vals_out: Addr,
    pub stride: u32,
    pub shift: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ScanPush {
    pub data: Addr,
    pub sums: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GatherCountsPush {
    pub tile_counts: Addr,
    pub gaussian_from_rank: Addr,
    pub counts_by_rank: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct EmitIsectsPush {
    pub frame: Addr,
    pub gaussian_from_rank: Addr,
    pub isect_offsets: Addr,
    pub tile_rect: Addr,
    pub isect_tiles: Addr,
    pub emit_from_isect: Addr,
    pub gaussian_from_emit: Addr,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct IsectGaussiansPush {
    pub emit_from_isect: Addr,
    pub gaussian_from_emit: Addr,
    pub state: Addr,
    pub gaussian_from_isect: Addr,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct RasterizeBwdPush {
    pub frame: Addr,
    pub tile_ranges: Addr,
    pub gaussian_from_isect: Addr,
    pub emit_from_isect: Addr,
    pub splat2d: Addr,
    pub features: Addr,
    pub transmittance: Addr,
    pub last: Addr,
    pub v_out_features: Addr,
    pub v_out_alpha: Addr,
    pub v_out_depth: Addr,
    pub v_splat: Addr,
    pub v_isect: Addr,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct AccumulateIsectsPush {
    pub gaussian_from_rank: Addr,
    pub isect_offsets: Addr,
    pub counts: Addr,
    pub v_isect: Addr,
    pub v_splat: Addr,
    pub n: u32,
    pub stride: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ProjectBwdPush {
    pub frame: Addr,
    pub means: Addr,
    pub sigmas: Addr,
    pub opacities: Addr,
    pub v_splat: Addr,
    pub v_means: Addr,
    pub v_sigmas: Addr,
    pub v_opacities: Addr,
    pub v_features: Addr,
    pub stride: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct TileRangesPush {
    pub isect_tiles: Addr,
    pub state: Addr,
    pub tile_ranges: Addr,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct RasterizeFwdPush {
    pub frame: Addr,
    pub tile_ranges: Addr,
    pub gaussian_from_isect: Addr,
    pub splat2d: Addr,
    pub features: Addr,
    pub out_features: Addr,
    pub out_alpha: Addr,
    pub out_depth: Addr,
    pub out_transmittance: Addr,
    pub out_last: Addr,
    pub stats: Addr,
}

/// K channels of an image: element (p, k) at `p * stride + offset + k` (`glsl/common/image.glsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ImageView {
    pub stride: u32,
    pub offset: u32,
    pub channels: u32,
    pub pixels: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct L1LossPush {
    pub image: Addr,
    pub target: Addr,
    /// 0: no weight map
    pub weight: Addr,
    /// 0: no mask
    pub mask: Addr,
    pub v_image: Addr,
    pub terms: Addr,
    pub view: ImageView,
    pub grad_scale: f32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SsimPreparePush {
    pub image: Addr,
    pub target: Addr,
    pub planes: Addr,
    pub view: ImageView,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct BlurPush {
    pub src: Addr,
    pub dst: Addr,
    pub planes: u32,
    pub width: u32,
    pub height: u32,
    pub axis: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SsimMapPush {
    pub stats: Addr,
    pub map: Addr,
    pub partials: Addr,
    pub pixels: u32,
    pub channels: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SsimGradPush {
    pub image: Addr,
    pub target: Addr,
    pub partials: Addr,
    pub v_image: Addr,
    pub view: ImageView,
    pub grad_scale: f32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ReduceSumPush {
    pub src: Addr,
    pub dst: Addr,
    pub n: u32,
    pub scale: f32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct AdamStepPush {
    pub param: Addr,
    pub grad: Addr,
    pub m: Addr,
    pub v: Addr,
    pub bad: Addr,
    pub n: u32,
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    /// 1 - beta1^t
    pub bias1: f32,
    /// 1 - beta2^t
    pub bias2: f32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct CountNonfinitePush {
    pub src: Addr,
    pub count: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ActivateFwdPush {
    pub raw: Addr,
    pub out: Addr,
    pub n: u32,
    /// 0: exp, 1: sigmoid
    pub mode: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ActivateBwdPush {
    pub activated: Addr,
    pub v_out: Addr,
    pub v_raw: Addr,
    pub n: u32,
    pub mode: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct LbsFwdPush {
    pub means: Addr,
    /// 0: no offsets
    pub offsets: Addr,
    pub joints: Addr,
    pub weights: Addr,
    pub transforms: Addr,
    pub posed: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct LbsBwdPush {
    pub v_posed: Addr,
    pub joints: Addr,
    pub weights: Addr,
    pub transforms: Addr,
    pub v_means: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct LbsBwdTransformsPush {
    pub v_posed: Addr,
    pub means: Addr,
    pub offsets: Addr,
    pub joints: Addr,
    pub weights: Addr,
    pub v_transforms: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct NormalsFwdPush {
    pub positions: Addr,
    pub faces: Addr,
    pub adj_offsets: Addr,
    pub adj_faces: Addr,
    pub normals: Addr,
    pub raw: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct NormalsBwdFacesPush {
    pub v_normals: Addr,
    pub raw: Addr,
    pub faces: Addr,
    pub v_cross: Addr,
    pub faces_count: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct NormalsBwdVertsPush {
    pub positions: Addr,
    pub faces: Addr,
    pub adj_offsets: Addr,
    pub adj_faces: Addr,
    pub v_cross: Addr,
    pub v_positions: Addr,
    pub n: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct DeformTriplanePush {
    pub triplane: Addr,
    pub points: Addr,
    pub w0: Addr,
    pub h_tri: Addr,
    pub n: u32,
    pub channels: u32,
    pub res: u32,
    pub hidden: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct DeformPosePush {
    pub w0: Addr,
    pub b0: Addr,
    pub pose6d: Addr,
    pub ring: Addr,
    pub h_pose: Addr,
    pub channels: u32,
    pub hidden: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct DeformMlpPush {
    pub h_tri: Addr,
    pub h_pose: Addr,
    pub dominant: Addr,
    pub offsets: Addr,
    pub n: u32,
    pub _pad: u32,
}

/// Hidden layers `deform_mlp` takes (the first plus up to three more, one uniform buffer each).
pub const DEFORM_MAX_LAYERS: u32 = 4;
/// vec4 slots of `deform_mlp`'s `Misc` uniform buffer.
pub const DEFORM_MISC_VEC4: u32 = 1600;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct PeakFmaPush {
    pub out: Addr,
    pub iterations: u32,
    pub seed: f32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct DeformBwdPush {
    pub triplane: Addr,
    pub points: Addr,
    pub dominant: Addr,
    pub ring: Addr,
    pub pose6d: Addr,
    pub params: Addr,
    pub g_offset: Addr,
    pub d_params: Addr,
    pub d_triplane: Addr,
    pub d_pose6d: Addr,
    pub scratch: Addr,
    pub n: u32,
    pub channels: u32,
    pub res: u32,
    pub hidden: u32,
    pub layers: u32,
    pub _pad: u32,
}

/// f32 values of `deform_bwd`'s working arrays per Gaussian.
pub const DEFORM_BWD_SCRATCH: u32 = 2 * 222 + 2 * 4 * 128 + 16 + 3 * 128;

/// Largest hidden width of the deformation network's GPU kernels.
pub const DEFORM_MAX_HIDDEN: u32 = 128;

/// Keys a sort workgroup handles (`glsl/common/sort.glsl`).
pub const SORT_BLOCK: u32 = 4096;
/// Bits per radix-sort pass.
pub const SORT_RADIX_BITS: u32 = 4;
/// Values one scan workgroup handles.
pub const SCAN_BLOCK: u32 = 4096;
/// Tile edge in pixels.
pub const TILE: u32 = 16;
/// Gradient values per splat in `v_splat`: uv, conic, opacity, z, one unused, then features.
pub const fn splat_grad_stride(channels: u32) -> u32 {
    8 + channels
}
/// Most feature channels per Gaussian.
pub const MAX_CHANNELS: u32 = 16;

#[cfg(test)]
mod tests {
    #[test]
    fn every_compiled_kernel_is_in_the_table() {
        let compiled = include_str!(concat!(env!("OUT_DIR"), "/kernels_gen.rs"));
        let n = compiled.lines().filter(|l| l.starts_with("pub const")).count();
        assert_eq!(n, super::ALL_KERNELS.len(), "a glsl/*.comp is missing from the kernel table");
    }
}
