#version 460
//! laplacian_reg: one invocation takes one vertex, all its channels (1 to 3), of the release's
//! LaplacianReg (its neighbour list and weights are loaded once for every channel):
//! r = lap(x) - lap(template) where the vertex keeps its template's shape (else lap(x)), with
//! lap(x)_v = x_v + sum_k w[v,k] x_{idx[v,k]} over at most 10 neighbours and x = a (+ b); it
//! keeps r for the backward and r^2 vertex_weight for the reduction.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  a;            // [N,stride] f32, channels from a_offset
    F32In  b;            // [N,C] f32 added to a, or 0
    F32In  templ;        // [N,C] f32 template, or 0
    U32In  use_template; // [N] u32 1: regularise against the template, or 0 for none
    F32In  vertex_weight;// [N] f32, or 0 for ones
    U32In  nbr_idx;      // [N,10] u32
    F32In  nbr_w;        // [N,10] f32
    F32Buf res;          // out [N,C] f32 r
    F32Buf terms;        // out [N*C] f32 r^2 vertex_weight
    uint n;
    uint c;
    uint a_stride;
    uint a_offset;
} pc;

float x_at(uint v, uint ch) {
    float x = pc.a.v[v * pc.a_stride + pc.a_offset + ch];
    if (uint64_t(pc.b) != 0ul) x += pc.b.v[v * pc.c + ch];
    return x;
}

void main() {
    uint v = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (v >= pc.n) return;
    bool use_t = uint64_t(pc.templ) != 0ul && (uint64_t(pc.use_template) == 0ul || pc.use_template.v[v] != 0u);
    float r[3], rt[3];
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        r[ch] = ch < pc.c ? x_at(v, ch) : 0.0;
        rt[ch] = use_t && ch < pc.c ? pc.templ.v[v * pc.c + ch] : 0.0;
    }
    for (uint k = 0u; k < 10u; k++) {
        uint u = pc.nbr_idx.v[10u * v + k];
        float w = pc.nbr_w.v[10u * v + k];
        [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
            if (ch >= pc.c) break;
            r[ch] += w * x_at(u, ch);
            if (use_t) rt[ch] += w * pc.templ.v[u * pc.c + ch];
        }
    }
    float vw = uint64_t(pc.vertex_weight) != 0ul ? pc.vertex_weight.v[v] : 1.0;
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch >= pc.c) break;
        float d = r[ch] - rt[ch];
        pc.res.v[v * pc.c + ch] = d;
        pc.terms.v[v * pc.c + ch] = d * d * vw;
    }
}
