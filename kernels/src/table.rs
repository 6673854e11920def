//! Host-side facts about the kernels that are not in their SPIR-V.
use crate::consts;

/// Tile edge in pixels.
pub const TILE: u32 = consts::TILE;
/// Floats per splat in `v_splat`: uv, conic, opacity, z, one unused, then features, padded
/// with zeros to a multiple of 4 so that each row starts on a vec4 (`project_bwd` reads it as
/// vec4 texels; the rasterizers' `GRAD`).
pub const fn splat_grad_stride(channels: u32) -> u32 {
    (8 + channels).div_ceil(4) * 4
}

#[cfg(test)]
mod tests {
    use crate::{BufferRef, Push};

    #[test]
    fn access_comes_from_the_shader() {
        let push = crate::ProjectFwdPush {
            frame: crate::FrameIn::from_address(1),
            means: crate::F32In::from_address(2),
            sigmas: crate::F32In::from_address(3),
            opacities: crate::F32In::from_address(4),
            splat2d: crate::Vec4Buf::from_address(5),
            tile_rect: crate::UVec4Buf::from_address(6),
            tile_counts: crate::U32Buf::from_address(7),
            depth_keys: crate::U32Buf::from_address(8),
        };
        let mut seen = Vec::new();
        push.buffers(&mut |a, w| seen.push((a, w)));
        assert_eq!(seen, (1..=8).map(|a| (a, a >= 5)).collect::<Vec<_>>());
        assert_eq!(<crate::ProjectFwdPush as Push>::KERNEL.name, "project_fwd");
        assert_eq!(crate::RASTERIZE_FWD.items_per_group, [crate::consts::TILE, crate::consts::TILE]);
        assert_eq!(crate::SCAN_BLOCKS.items_per_group, [crate::consts::SCAN_BLOCK, 1]);
        assert_eq!(crate::RasterizeBwdSpec::default(), crate::RasterizeBwdSpec { channels: 3, deterministic: false, geometry_channels: 16, feat_texel: 1, cotangent_channels: 16, depth_cotangent: true });
    }

    #[test]
    fn every_compiled_kernel_is_in_the_table() {
        let compiled = include_str!(concat!(env!("OUT_DIR"), "/kernels_gen.rs"));
        let n = compiled.lines().filter(|l| l.starts_with("pub const") && l.contains("crate::Kernel {")).count();
        assert_eq!(n, super::super::ALL_KERNELS.len());
        for k in crate::ALL_KERNELS {
            assert!(k.items_per_group[0] > 0 && k.items_per_group[1] > 0, "{}", k.name);
        }
    }
}
