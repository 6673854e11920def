#version 460
//! expr_fwd: one invocation moves one expressive Gaussian (one whose body-model expression
//! directions are not all zero): it adds dirs[m] . expr, the frame's expression offset in
//! canonical space, into that Gaussian's canonical offset. Each Gaussian appears once in
//! `index`, so the adds never race.
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  expr;      // [E] f32 the frame's expression coefficients
    U32In  index;     // [M] u32 Gaussian of each expressive entry
    F32In  dirs;      // [M,3,E] f32 canonical-space expression directions
    F32Buf offsets;   // in/out [N,3] f32 canonical offsets
    uint m;
    uint e;
} pc;

void main() {
    uint g = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (g >= pc.m) return;
    vec3 d = vec3(0.0);
    uint b = 3u * pc.e * g;
    for (uint c = 0u; c < pc.e; c++) {
        float x = pc.expr.v[c];
        d += x * vec3(pc.dirs.v[b + c], pc.dirs.v[b + pc.e + c], pc.dirs.v[b + 2u * pc.e + c]);
    }
    uint i = pc.index.v[g];
    pc.offsets.v[3u * i] += d.x;
    pc.offsets.v[3u * i + 1u] += d.y;
    pc.offsets.v[3u * i + 2u] += d.z;
}
