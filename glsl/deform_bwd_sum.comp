#version 460
//! deform_bwd_sum: one invocation adds one entry of a reduction's chunk sums, in chunk order,
//! into its gradient: out[dst_off + r rs + c cs] += sum over chunks of P[chunk, r, c].
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  partial;     // [chunks, a_n, b_n] f32 from deform_bwd_reduce
    F32Buf out_;        // the gradient, accumulated
    uint chunks;
    uint a_n;
    uint b_n;
    uint dst_off;
    uint rs;
    uint cs;
} pc;

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (t >= pc.a_n * pc.b_n) return;
    uint r = t / pc.b_n, c = t % pc.b_n;
    float s = 0.0;
    for (uint k = 0u; k < pc.chunks; k++) s += pc.partial.v[(k * pc.a_n + r) * pc.b_n + c];
    pc.out_.v[pc.dst_off + r * pc.rs + c * pc.cs] += s;
}
