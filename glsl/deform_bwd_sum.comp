#version 460
//! deform_bwd_sum: one invocation adds one entry of a reduction's chunk sums, in chunk order,
//! into its gradient: out[dst_off + r rs + c cs] += sum over chunks of P[chunk, r, c].
#extension GL_EXT_samplerless_texture_functions : require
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

#ifdef TEXELS
// The chunk sums as texels (`deform_bwd_sum_texels`, a CPU device's layout): on lavapipe 22.3 a
// texel fetch of eight lanes is one gather, a storage load a loop over the lanes.
layout(set = 0, binding = 0) uniform textureBuffer partial_t;
float partial(uint at) { return texelFetch(partial_t, int(at)).x; }
#else
float partial(uint at) { return pc.partial.v[at]; }
#endif

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (t >= pc.a_n * pc.b_n) return;
    uint r = t / pc.b_n, c = t % pc.b_n;
    float s = 0.0;
    for (uint k = 0u; k < pc.chunks; k++) s += partial((k * pc.a_n + r) * pc.b_n + c);
    pc.out_.v[pc.dst_off + r * pc.rs + c * pc.cs] += s;
}
