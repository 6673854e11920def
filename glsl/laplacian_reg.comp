#version 460
//! laplacian_reg: one invocation takes one vertex, all its channels (1 to 3), of the release's
//! LaplacianReg (its neighbour list and weights are loaded once for every channel):
//! r = lap(x) + base, with lap(x)_v = x_v + sum_k w[v,k] x_{idx[v,k]} over at most 10
//! neighbours, x = a (+ b), and base a term's constant part (the template's, computed once on
//! the host: `template_base`); it keeps r for the backward and the sum over its channels of
//! r^2 vertex_weight for the reduction (one store a vertex, and a third of the reduction's
//! input).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  a;            // [N,stride] f32, channels from a_offset
    F32In  b;            // [N,C] f32 added to a, or 0
    F32In  base;         // [N,C] f32 added to r, or 0
    F32In  vertex_weight;// [N] f32, or 0 for ones
    U32In  nbr;          // [N,10,2] u32 (neighbour index, weight's f32 bits)
    F32Buf res;          // out [N,C] f32 r
    F32Buf terms;        // out [N] f32 sum over channels of r^2 vertex_weight
    uint n;
    uint c;
    uint a_stride;
    uint a_offset;
} pc;

// The `_texels` variant's reads of a vertex's three channels (c = 3), as the host bound them:
// A_TEXEL floats per texel of `a_t` (1: a float a fetch; 3: `a` is [N,3]; 4: its stride and
// offset are multiples of four, one vec4 texel holds the vertex's channels), and whether `b_t`
// and `base_t` ([N,3]) are vec3 texels. One fetch for three: x is most of the kernel's
// fetches (up to 66 a vertex as floats).
layout(constant_id = 0) const uint A_TEXEL = 1u;
layout(constant_id = 1) const bool VEC3 = false;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): every input read as texels (one gather for
// eight lanes on lavapipe 22.3, where a storage load loops over the lanes); an absent input's
// binding holds some other buffer, never read.
layout(set = 0, binding = 0) uniform textureBuffer a_t;          // [N,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer b_t;          // [N,C] f32
layout(set = 0, binding = 2) uniform textureBuffer base_t;       // [N,C] f32
layout(set = 0, binding = 3) uniform textureBuffer vw_t;         // [N] f32
// The neighbour lists' pairs as uvec2s: one fetch a neighbour instead of two.
layout(set = 0, binding = 4) uniform utextureBuffer nbr_t;       // [N,10] uvec2
float a_at(uint at) { return texelFetch(a_t, int(at)).x; }
float b_at(uint at) { return texelFetch(b_t, int(at)).x; }
float base_at(uint at) { return texelFetch(base_t, int(at)).x; }
float vertex_weight_at(uint v) { return texelFetch(vw_t, int(v)).x; }
void nbr_at(uint at, out uint u, out float w) {
    uvec2 p = texelFetch(nbr_t, int(at)).xy;
    u = p.x;
    w = uintBitsToFloat(p.y);
}
#else
float a_at(uint at) { return pc.a.v[at]; }
float b_at(uint at) { return pc.b.v[at]; }
float base_at(uint at) { return pc.base.v[at]; }
float vertex_weight_at(uint v) { return pc.vertex_weight.v[v]; }
void nbr_at(uint at, out uint u, out float w) {
    u = pc.nbr.v[2u * at];
    w = uintBitsToFloat(pc.nbr.v[2u * at + 1u]);
}
#endif

// Vertex v's channels of `a` (0 past c): one texel where the host bound `a_t` so.
vec3 a3(uint v) {
    uint at = v * pc.a_stride + pc.a_offset;
#ifdef TEXELS
    if (A_TEXEL == 4u) return texelFetch(a_t, int(at / 4u)).xyz;
    if (A_TEXEL == 3u) return texelFetch(a_t, int(v)).xyz;
#endif
    vec3 x = vec3(0.0);
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch < pc.c) x[ch] = a_at(at + ch);
    }
    return x;
}

// Vertex v's channels of `b` (0 past c).
vec3 b3(uint v) {
#ifdef TEXELS
    if (VEC3) return texelFetch(b_t, int(v)).xyz;
#endif
    vec3 x = vec3(0.0);
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch < pc.c) x[ch] = b_at(v * pc.c + ch);
    }
    return x;
}

// Vertex v's channels of x = a (+ b).
vec3 x3(uint v) {
    vec3 x = a3(v);
    if (uint64_t(pc.b) != 0ul) x += b3(v);
    return x;
}

// Vertex v's constant part (0 past c).
vec3 base3(uint v) {
#ifdef TEXELS
    if (VEC3) return texelFetch(base_t, int(v)).xyz;
#endif
    vec3 t = vec3(0.0);
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch < pc.c) t[ch] = base_at(v * pc.c + ch);
    }
    return t;
}

void main() {
    uint v = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (v >= pc.n) return;
    vec3 r = x3(v);
    for (uint k = 0u; k < 10u; k++) {
        uint u;
        float w;
        nbr_at(10u * v + k, u, w);
        r += w * x3(u);
    }
    if (uint64_t(pc.base) != 0ul) r += base3(v);
    float vw = uint64_t(pc.vertex_weight) != 0ul ? vertex_weight_at(v) : 1.0;
    float term = 0.0;
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch >= pc.c) break;
        pc.res.v[v * pc.c + ch] = r[ch];
        term += r[ch] * r[ch] * vw;
    }
    pc.terms.v[v] = term;
}
