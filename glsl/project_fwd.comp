#version 460
//! project_fwd: one invocation projects one isotropic Gaussian. It applies the camera, the EWA
//! Jacobian with the 1.3-field-of-view clamp, the optional 3D filter and the 2D filter (with or
//! without Mip-Splatting compensation), and writes the screen-space splat, the tight box of tiles
//! it touches, its tile count and its depth sort key. Culled Gaussians get zero tiles.
//! TEXELS (`project_fwd_texels`, where a CPU driver's storage loads loop over the lanes) reads
//! the inputs as texels.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/frame.glsl"
#include "common/project.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    FrameIn frame;       // Frame
    F32In  means;         // [N,3] f32 world-space centres
    F32In  sigmas;        // [N] f32 isotropic standard deviations
    F32In  opacities;     // [N] f32 opacities before compensation
    Vec4Buf splat2d;      // out [N,2] vec4: (u, v, conic_xx, conic_xy), (conic_yy, opacity, z, cull_q)
    UVec4Buf tile_rect;   // out [N] uvec4: tile box (x0, y0, x1, y1), end exclusive
    U32Buf tile_counts;   // out [N] u32: tiles in the box (0: culled)
    U32Buf depth_keys;    // out [N] u32: float bits of camera z (monotonic for z > 0), sorted with their indices
} pc;

// TEXELS: floats per texel of `means_t`, 3 (one R32G32B32 texel a mean, where the device has
// them) or 1.
layout(constant_id = 0) const uint MEAN_TEXEL = 1u;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer means_t;      // [N,3] f32
layout(set = 0, binding = 1) uniform textureBuffer sigmas_t;     // [N] f32
layout(set = 0, binding = 2) uniform textureBuffer opacities_t;  // [N] f32
vec3 load_mean(uint i) {
    if (MEAN_TEXEL == 3u) return texelFetch(means_t, int(i)).xyz;
    return vec3(texelFetch(means_t, int(3u * i)).x, texelFetch(means_t, int(3u * i + 1u)).x, texelFetch(means_t, int(3u * i + 2u)).x);
}
float load_sigma(uint i) { return texelFetch(sigmas_t, int(i)).x; }
float load_opacity(uint i) { return texelFetch(opacities_t, int(i)).x; }
#else
vec3 load_mean(uint i) { return vec3(pc.means.v[3u * i], pc.means.v[3u * i + 1u], pc.means.v[3u * i + 2u]); }
float load_sigma(uint i) { return pc.sigmas.v[i]; }
float load_opacity(uint i) { return pc.opacities.v[i]; }
#endif

// Gaussian i's splat and tile box, two floats a 64-bit store (llvmpipe 22.3 stores per lane
// and component): `bench splat`'s project_fwd 0.78 of its time on 22.3.6, 0.93 on 25.0.7.
void store_splat(uint i, vec4 a, vec4 b, uvec4 rect) {
    uint64_t sp = uint64_t(pc.splat2d);
    store_pair(sp, 8u * i, a.xy);
    store_pair(sp, 8u * i + 2u, a.zw);
    store_pair(sp, 8u * i + 4u, b.xy);
    store_pair(sp, 8u * i + 6u, b.zw);
    PairsBuf tr = PairsBuf(uint64_t(pc.tile_rect));
    tr.v[2u * i] = packUint2x32(rect.xy);
    tr.v[2u * i + 1u] = packUint2x32(rect.zw);
}

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    Frame f = pc.frame.f;
    if (i >= f.n_gaussians) return;

    Splat s = project_splat(f, load_mean(i), load_sigma(i), load_opacity(i));

    if (!s.visible) {
        store_splat(i, vec4(0.0), vec4(0.0), uvec4(0u));
        pc.tile_counts.v[i] = 0u;
        pc.depth_keys.v[i] = 0xffffffffu;
        return;
    }
    store_splat(i, vec4(s.uv, s.conic.x, s.conic.y), vec4(s.conic.z, s.opacity, s.z, s.cull_q), s.rect);
    pc.tile_counts.v[i] = (s.rect.z - s.rect.x) * (s.rect.w - s.rect.y);
    pc.depth_keys.v[i] = floatBitsToUint(s.z);
}
