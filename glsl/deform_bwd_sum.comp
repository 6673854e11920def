#version 460
//! deform_bwd_sum: one invocation adds one entry of a reduction's chunk sums, in chunk order,
//! into its gradient: out[dst_off + r rs + c cs] += sum over chunks of P[chunk, r, c]; with VEC4
//! four consecutive entries (c .. c + 3; b_n a multiple of 4), one vec4 texel a chunk in the
//! `_texels` variant (a texel fetch costs about the same whatever its width on lavapipe 22.3).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint VEC4 = 0u;
const uint PER = VEC4 == 1u ? 4u : 1u;   // entries an invocation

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
// texel fetch of eight lanes is one gather, a storage load a loop over the lanes. Floats, or
// vec4s with VEC4.
layout(set = 0, binding = 0) uniform textureBuffer partial_t;
vec4 partial(uint at) {
    return VEC4 == 1u ? texelFetch(partial_t, int(at / 4u)) : vec4(texelFetch(partial_t, int(at)).x, 0.0, 0.0, 0.0);
}
#else
vec4 partial(uint at) {
    vec4 v = vec4(0.0);
    [[unroll]] for (uint e = 0u; e < PER; e++) v[e] = pc.partial.v[at + e];
    return v;
}
#endif

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint groups = pc.b_n / PER;
    if (t >= pc.a_n * groups) return;
    uint r = t / groups, c = (t % groups) * PER;
    vec4 s = vec4(0.0);
    for (uint k = 0u; k < pc.chunks; k++) s += partial((k * pc.a_n + r) * pc.b_n + c);
    [[unroll]] for (uint e = 0u; e < PER; e++) pc.out_.v[pc.dst_off + r * pc.rs + (c + e) * pc.cs] += s[e];
}
