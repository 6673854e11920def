#version 460
//! deform_bwd_triplane: one invocation takes one (Gaussian of a batch, plane) of the triplane's
//! gradient: its bilinear taps once, then each channel's feature gradient (from the backward's
//! feature-major arrays: W0's triplane columns transposed times dz_0, `deform_dense`) added at
//! the four taps with float atomics (Gaussians share texels). A Gaussian whose dominant joint is
//! 0 adds nothing.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"
#include "common/atomic.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  points;      // [N,3] f32 normalised
    U32In  dominant;    // [N] u32
    F32In  rows;        // [row_len, B] f32 (the features' gradient from feature dtri_at)
    F32Buf d_triplane;  // [3, R, R, C] f32 texel-major, accumulated
    uint first;
    uint count;
    uint dtri_at;
    uint channels;
    uint res;
    uint _pad;
} pc;

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint C = pc.channels, R = pc.res;
    if (t >= pc.count * 3u) return;
    uint b = t / 3u, k = t % 3u;
    uint i = pc.first + b;
    if (pc.dominant.v[i] == 0u) return;
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);
    vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
    vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
    vec2 f0 = floor(ij), fr = ij - f0;
    ivec2 c0 = ivec2(f0);
    // The taps inside the plane: their first channel's index (texel-major) and weights (0
    // outside).
    uvec4 at = uvec4(0u);
    vec4 w = vec4(0.0);
    [[unroll]] for (int tap = 0; tap < 4; tap++) {
        ivec2 q = c0 + ivec2(tap & 1, tap >> 1);
        if (q.x < 0 || q.y < 0 || q.x >= int(R) || q.y >= int(R)) continue;
        at[tap] = ((k * R + uint(q.y)) * R + uint(q.x)) * C;
        w[tap] = ((tap & 1) == 0 ? 1.0 - fr.x : fr.x) * ((tap >> 1) == 0 ? 1.0 - fr.y : fr.y);
    }
    for (uint c = 0u; c < C; c++) {
        float s = pc.rows.v[(pc.dtri_at + k * C + c) * pc.count + b];
        [[unroll]] for (int tap = 0; tap < 4; tap++) {
            if (w[tap] != 0.0) atomic_add_f32(pc.d_triplane, at[tap] + c, w[tap] * s);
        }
    }
}
