#version 460
//! reduce_sum: one workgroup sums 4096 floats in a fixed order (16 per invocation, then a
//! shared-memory tree) and writes scale times the sum: repeated, any length reduces to one
//! value, the same bits every run.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  src;    // [n] f32
    F32Buf dst;    // out [ceil(n / 4096)] f32
    uint n;
    float scale;
    uint src_at;   // TEXELS: src's first float in the texel view of its buffer
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): src read as texels of its whole buffer (one
// gather for eight lanes on lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer src_t;
float src_value(uint i) { return texelFetch(src_t, int(pc.src_at + i)).x; }
#else
float src_value(uint i) { return pc.src.v[i]; }
#endif

const uint ITEMS_PER_GROUP = 4096u;
shared float sh[256];

void main() {
    uint block = flat_workgroup();
    if (block * ITEMS_PER_GROUP >= pc.n) return;
    uint t = gl_LocalInvocationID.x;
    float s = 0.0;
    for (uint j = 0u; j < 16u; j++) {
        uint i = block * ITEMS_PER_GROUP + t * 16u + j;
        if (i < pc.n) s += src_value(i);
    }
    sh[t] = s;
    for (uint half_ = 128u; half_ > 0u; half_ >>= 1u) {
        barrier();
        if (t < half_) sh[t] += sh[t + half_];
    }
    if (t == 0u) pc.dst.v[block] = sh[0] * pc.scale;
}
