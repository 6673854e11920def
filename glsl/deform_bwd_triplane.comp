#version 460
//! deform_bwd_triplane: one invocation takes one (Gaussian of a batch, plane, channel) of the
//! triplane's gradient: the feature's gradient from the backward's feature-major arrays (W0's triplane columns
//! transposed times dz_0, `deform_dense`), added at the
//! four bilinear taps with float atomics (Gaussians share texels). A Gaussian whose dominant
//! joint is 0 adds nothing.
#include "common/buffers.glsl"
#include "common/atomic.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  points;      // [N,3] f32 normalised
    U32In  dominant;    // [N] u32
    F32In  rows;        // [row_len, B] f32 (the features' gradient from feature dtri_at)
    F32Buf d_triplane;  // [3, C, R, R] f32, accumulated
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
    if (t >= pc.count * 3u * C) return;
    uint b = t / (3u * C), col = t % (3u * C), k = col / C, c = col % C;
    uint i = pc.first + b;
    if (pc.dominant.v[i] == 0u) return;
    float s = pc.rows.v[(pc.dtri_at + col) * pc.count + b];
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);
    vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
    vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
    vec2 f0 = floor(ij), fr = ij - f0;
    ivec2 c0 = ivec2(f0);
    for (int tap = 0; tap < 4; tap++) {
        ivec2 q = c0 + ivec2(tap & 1, tap >> 1);
        if (q.x < 0 || q.y < 0 || q.x >= int(R) || q.y >= int(R)) continue;
        float w = ((tap & 1) == 0 ? 1.0 - fr.x : fr.x) * ((tap >> 1) == 0 ? 1.0 - fr.y : fr.y);
        atomic_add_f32(pc.d_triplane, ((k * C + c) * R + uint(q.y)) * R + uint(q.x), w * s);
    }
}
