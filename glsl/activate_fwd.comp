#version 460
//! activate_fwd: one invocation maps four neighbouring raw parameters to what the renderer
//! reads: exp (log-sigma to sigma) or sigmoid (logit to opacity or colour). Stored as two
//! 64-bit pairs (llvmpipe 22.3 stores per lane and component), read as 64-bit pairs, or in the
//! `_texels` variant (a CPU device's layout) as one vec4 texel; a last partial four element by
//! element.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1024u;   // values, four an invocation

// The addresses are buffers' starts (8-byte aligned, as the pairs need).
layout(push_constant, scalar) uniform Push {
    F32In  raw;     // [n] f32
    F32Buf out_;    // out [n] f32
    uint n;
    uint mode;      // 0: exp, 1: sigmoid
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer raw_t;   // [n / 4] vec4
vec4 raw4(uint i) { return texelFetch(raw_t, int(i / 4u)); }
#else
vec4 raw4(uint i) { return vec4(load_pair(uint64_t(pc.raw), i), load_pair(uint64_t(pc.raw), i + 2u)); }
#endif

vec4 act(vec4 x) { return pc.mode == 0u ? exp(x) : 1.0 / (1.0 + exp(-x)); }

void main() {
    uint i = 4u * (flat_workgroup() * 256u + gl_LocalInvocationID.x);
    if (i >= pc.n) return;
    if (i + 4u <= pc.n) {
        vec4 y = act(raw4(i));
        store_pair(uint64_t(pc.out_), i, y.xy);
        store_pair(uint64_t(pc.out_), i + 2u, y.zw);
        return;
    }
    for (uint k = i; k < pc.n; k++) pc.out_.v[k] = act(vec4(pc.raw.v[k])).x;
}
