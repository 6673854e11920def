#version 460
//! laplacian_reg_bwd: one invocation takes one vertex, all its channels (1 to 3; each
//! transposed entry loaded once for them) of the regulariser's gradient,
//! lap^T (2 r vertex_weight) times the scale, gathered through the transposed neighbour lists
//! (every (v, k) with idx[v,k] = u), so no two invocations write one value; it adds it into
//! the gradient of x's source.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  res;          // [N,C] f32 r from laplacian_reg
    F32In  vertex_weight;// [N] f32, or 0 for ones
    U32In  t_offsets;    // [N+1] u32 each vertex's entries in t_rows
    U32In  t_pairs;      // [E,2] u32 the vertex v whose list holds u, its weight w[v,k]'s f32 bits
    F32Buf v_out;        // [N,stride] f32 gradient, accumulated at out_offset
    uint n;
    uint c;
    uint out_stride;
    uint out_offset;
    float scale;         // 2 weight / (N C)
    uint _pad;
} pc;

// The `_texels` variant's `res_t` as vec3 texels (c = 3): one fetch a vertex instead of three.
layout(constant_id = 0) const bool VEC3 = false;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes); without vertex weights their
// binding holds another buffer, never read.
layout(set = 0, binding = 0) uniform textureBuffer res_t;        // [N,C] f32
layout(set = 0, binding = 1) uniform textureBuffer vw_t;         // [N] f32
layout(set = 0, binding = 2) uniform utextureBuffer t_offsets_t; // [N+1] u32
// The transposed entries' pairs as uvec2s: one fetch an entry instead of two.
layout(set = 0, binding = 3) uniform utextureBuffer t_pairs_t;   // [E] uvec2
float res_at(uint at) { return texelFetch(res_t, int(at)).x; }
float vertex_weight_at(uint v) { return texelFetch(vw_t, int(v)).x; }
uint t_offset(uint u) { return texelFetch(t_offsets_t, int(u)).x; }
void t_entry(uint e, out uint v, out float w) {
    uvec2 p = texelFetch(t_pairs_t, int(e)).xy;
    v = p.x;
    w = uintBitsToFloat(p.y);
}
#else
float res_at(uint at) { return pc.res.v[at]; }
float vertex_weight_at(uint v) { return pc.vertex_weight.v[v]; }
uint t_offset(uint u) { return pc.t_offsets.v[u]; }
void t_entry(uint e, out uint v, out float w) {
    v = pc.t_pairs.v[2u * e];
    w = uintBitsToFloat(pc.t_pairs.v[2u * e + 1u]);
}
#endif

float vw(uint v) { return uint64_t(pc.vertex_weight) != 0ul ? vertex_weight_at(v) : 1.0; }

// Vertex v's residual (0 past c).
vec3 res3(uint v) {
#ifdef TEXELS
    if (VEC3) return texelFetch(res_t, int(v)).xyz;
#endif
    vec3 r = vec3(0.0);
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch < pc.c) r[ch] = res_at(v * pc.c + ch);
    }
    return r;
}

void main() {
    uint u = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (u >= pc.n) return;
    vec3 g = res3(u) * vw(u);
    uint end = t_offset(u + 1u);
    for (uint e = t_offset(u); e < end; e++) {
        uint v;
        float w;
        t_entry(e, v, w);
        g += w * res3(v) * vw(v);
    }
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch >= pc.c) break;
        pc.v_out.v[u * pc.out_stride + pc.out_offset + ch] += pc.scale * g[ch];
    }
}
