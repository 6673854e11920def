#version 460
//! activate_bwd: one invocation takes four neighbouring activated values' gradients back to
//! their raw parameters: exp' = exp, sigmoid' = s (1 - s), from the activated value itself.
//! Read and stored as activate_fwd's (the `_texels` variant: each input's four one vec4
//! texel).
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1024u;   // values, four an invocation

// The addresses are buffers' starts (8-byte aligned, as the pairs need).
layout(push_constant, scalar) uniform Push {
    F32In  activated;  // [n] f32 from activate_fwd
    F32In  v_out;      // [n] f32 gradient on the activated value
    F32Buf v_raw;      // out [n] f32
    uint n;
    uint mode;         // 0: exp, 1: sigmoid
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer activated_t;   // [n / 4] vec4
layout(set = 0, binding = 1) uniform textureBuffer v_out_t;       // [n / 4] vec4
vec4 activated4(uint i) { return texelFetch(activated_t, int(i / 4u)); }
vec4 v_out4(uint i) { return texelFetch(v_out_t, int(i / 4u)); }
#else
vec4 activated4(uint i) { return vec4(load_pair(uint64_t(pc.activated), i), load_pair(uint64_t(pc.activated), i + 2u)); }
vec4 v_out4(uint i) { return vec4(load_pair(uint64_t(pc.v_out), i), load_pair(uint64_t(pc.v_out), i + 2u)); }
#endif

vec4 slope(vec4 y) { return pc.mode == 0u ? y : y * (1.0 - y); }

void main() {
    uint i = 4u * (flat_workgroup() * 256u + gl_LocalInvocationID.x);
    if (i >= pc.n) return;
    if (i + 4u <= pc.n) {
        vec4 g = v_out4(i) * slope(activated4(i));
        store_pair(uint64_t(pc.v_raw), i, g.xy);
        store_pair(uint64_t(pc.v_raw), i + 2u, g.zw);
        return;
    }
    for (uint k = i; k < pc.n; k++) pc.v_raw.v[k] = pc.v_out.v[k] * slope(vec4(pc.activated.v[k])).x;
}
