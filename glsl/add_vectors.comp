#version 460
//! add_vectors: one invocation adds four neighbouring elements, out = a + b (out may be a):
//! the refined render's canonical means (base means plus the network's offsets) and gradients
//! summed over several renders. The four are stored as two 64-bit pairs (llvmpipe 22.3 stores
//! per lane and component); the `_texels` variant reads each input's four as one vec4 texel
//! (a CPU device's layout: one gather for eight lanes, where a storage load loops over them).
//! A last partial four go element by element.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1024u;   // elements, four an invocation

// The addresses are buffers' starts (8-byte aligned, as the pairs need).
layout(push_constant, scalar) uniform Push {
    F32In  a;         // [n] f32
    F32In  b;         // [n] f32
    F32Buf out_;      // out [n] f32
    uint n;
    uint _pad;
} pc;

#ifdef TEXELS
// An invocation reads its own four elements of `a` before it writes them (when out is a), and
// no other invocation touches them, so the read through the texel view is ordered by the data.
layout(set = 0, binding = 0) uniform textureBuffer a_t;   // [n / 4] vec4
layout(set = 0, binding = 1) uniform textureBuffer b_t;   // [n / 4] vec4
vec4 a4(uint i) { return texelFetch(a_t, int(i / 4u)); }
vec4 b4(uint i) { return texelFetch(b_t, int(i / 4u)); }
#else
vec4 a4(uint i) { return vec4(pc.a.v[i], pc.a.v[i + 1u], pc.a.v[i + 2u], pc.a.v[i + 3u]); }
vec4 b4(uint i) { return vec4(pc.b.v[i], pc.b.v[i + 1u], pc.b.v[i + 2u], pc.b.v[i + 3u]); }
#endif

void main() {
    uint i = 4u * (flat_workgroup() * 256u + gl_LocalInvocationID.x);
    if (i >= pc.n) return;
    if (i + 4u <= pc.n) {
        vec4 s = a4(i) + b4(i);
        store_pair(uint64_t(pc.out_), i, s.xy);
        store_pair(uint64_t(pc.out_), i + 2u, s.zw);
        return;
    }
    for (uint k = i; k < pc.n; k++) pc.out_.v[k] = pc.a.v[k] + pc.b.v[k];
}
