#version 460
//! accumulate_isects: one invocation sums, in emission order, the per-intersection gradients
//! of the Gaussian at one depth rank (deterministic backward).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32In  gaussian_from_rank;  // [N] u32
    U32In  isect_offsets;       // [N] u32 exclusive scan of tile counts by rank
    U32In  counts;              // [N] u32 tile counts per Gaussian
    F32In  v_isect;             // [capacity, stride] f32 by emission index
    F32Buf v_splat;             // out [N, stride] f32
    uint n;
    uint stride;
} pc;

void main() {
    uint r = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (r >= pc.n) return;
    uint g = pc.gaussian_from_rank.v[r];
    uint first = pc.isect_offsets.v[r];
    uint count = pc.counts.v[g];
    for (uint k = 0u; k < pc.stride; k++) {
        float s = 0.0;
        for (uint e = first; e < first + count; e++) s += pc.v_isect.v[e * pc.stride + k];
        pc.v_splat.v[g * pc.stride + k] = s;
    }
}
