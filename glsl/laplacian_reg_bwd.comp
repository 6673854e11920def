#version 460
//! laplacian_reg_bwd: one invocation takes one vertex, all its channels (1 to 3; each
//! transposed entry loaded once for them) of the regulariser's gradient,
//! lap^T (2 r vertex_weight) times the scale, gathered through the transposed neighbour lists
//! (every (v, k) with idx[v,k] = u), so no two invocations write one value; it adds it into
//! the gradient of x's source.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  res;          // [N,C] f32 r from laplacian_reg
    F32In  vertex_weight;// [N] f32, or 0 for ones
    U32In  t_offsets;    // [N+1] u32 each vertex's entries in t_rows
    U32In  t_rows;       // [E] u32 the vertex v whose list holds u
    F32In  t_weights;    // [E] f32 its weight w[v,k]
    F32Buf v_out;        // [N,stride] f32 gradient, accumulated at out_offset
    uint n;
    uint c;
    uint out_stride;
    uint out_offset;
    float scale;         // 2 weight / (N C)
    uint _pad;
} pc;

float vw(uint v) { return uint64_t(pc.vertex_weight) != 0ul ? pc.vertex_weight.v[v] : 1.0; }

void main() {
    uint u = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (u >= pc.n) return;
    float g[3];
    float wu = vw(u);
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) g[ch] = ch < pc.c ? pc.res.v[u * pc.c + ch] * wu : 0.0;
    for (uint e = pc.t_offsets.v[u]; e < pc.t_offsets.v[u + 1u]; e++) {
        uint v = pc.t_rows.v[e];
        float w = pc.t_weights.v[e];
        float wv = vw(v);
        [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
            if (ch >= pc.c) break;
            g[ch] += w * pc.res.v[v * pc.c + ch] * wv;
        }
    }
    [[unroll]] for (uint ch = 0u; ch < 3u; ch++) {
        if (ch >= pc.c) break;
        pc.v_out.v[u * pc.out_stride + pc.out_offset + ch] += pc.scale * g[ch];
    }
}
