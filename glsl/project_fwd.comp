#version 460
//! project_fwd: one invocation projects one isotropic Gaussian. It applies the camera, the EWA
//! Jacobian with the 1.3-field-of-view clamp, the optional 3D filter and the 2D filter (with or
//! without Mip-Splatting compensation), and writes the screen-space splat, the tight box of tiles
//! it touches, its tile count and its depth sort key. Culled Gaussians get zero tiles.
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
    U32Buf depth_keys;    // out [N] u32: float bits of camera z (monotonic for z > 0)
    U32Buf depth_vals;    // out [N] u32: Gaussian index
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    Frame f = pc.frame.f;
    if (i >= f.n_gaussians) return;

    vec3 mean = vec3(pc.means.v[3u * i], pc.means.v[3u * i + 1u], pc.means.v[3u * i + 2u]);
    Splat s = project_splat(f, mean, pc.sigmas.v[i], pc.opacities.v[i]);

    pc.depth_vals.v[i] = i;
    if (!s.visible) {
        pc.splat2d.v[2u * i] = vec4(0.0);
        pc.splat2d.v[2u * i + 1u] = vec4(0.0);
        pc.tile_rect.v[i] = uvec4(0u);
        pc.tile_counts.v[i] = 0u;
        pc.depth_keys.v[i] = 0xffffffffu;
        return;
    }
    pc.splat2d.v[2u * i] = vec4(s.uv, s.conic.x, s.conic.y);
    pc.splat2d.v[2u * i + 1u] = vec4(s.conic.z, s.opacity, s.z, s.cull_q);
    pc.tile_rect.v[i] = s.rect;
    pc.tile_counts.v[i] = (s.rect.z - s.rect.x) * (s.rect.w - s.rect.y);
    pc.depth_keys.v[i] = floatBitsToUint(s.z);
}
