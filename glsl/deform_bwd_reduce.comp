#version 460
//! deform_bwd_reduce: one invocation sums an 8x8 block of one outer-product reduction over one
//! chunk of CHUNK batch rows (`deform_bwd_chain`'s): P[chunk, r, c] = sum over the chunk's rows
//! b of A(b, r) B(b, c), where A and B are column ranges of the rows, or B is ones (a column
//! sum) or the one-hot of the row's dominant joint (a per-joint sum). A weight gradient is
//! such a sum (dz_l^T y_{l-1}); `deform_bwd_sum` adds the chunks in a fixed order, so the
//! result does not depend on scheduling.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

const uint CHUNK = 256u;

layout(push_constant, scalar) uniform Push {
    F32In  rows;        // [B, row_len] f32 the batch's rows
    U32In  dominant;    // [N] u32 (one-hot mode)
    F32Buf partial;     // out [chunks, a_n, b_n] f32
    uint first;         // the batch's first Gaussian (one-hot mode)
    uint count;         // B
    uint row_len;
    uint a_off;
    uint a_n;
    uint b_off;
    uint b_n;
    uint b_mode;        // 0: columns b_off.., 1: ones (b_n = 1), 2: one-hot dominant joint (b_n = 22)
} pc;

float b_value(uint row, uint b, uint c) {
    if (c >= pc.b_n) return 0.0;
    if (pc.b_mode == 1u) return 1.0;
    if (pc.b_mode == 2u) return pc.dominant.v[pc.first + b] == c ? 1.0 : 0.0;
    return pc.rows.v[row + pc.b_off + c];
}

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint rb = (pc.a_n + 7u) / 8u, cb = (pc.b_n + 7u) / 8u;
    uint chunks = (pc.count + CHUNK - 1u) / CHUNK;
    if (t >= chunks * rb * cb) return;
    uint chunk = t / (rb * cb), blk = t % (rb * cb);
    uint r0 = 8u * (blk / cb), c0 = 8u * (blk % cb);
    // 8 rows of A by 8 columns of B: 64 sums from 16 loads per batch row.
    vec4 lo[8], hi[8];
    [[unroll]] for (uint k = 0u; k < 8u; k++) { lo[k] = vec4(0.0); hi[k] = vec4(0.0); }
    uint end = min(pc.count, (chunk + 1u) * CHUNK);
    for (uint b = chunk * CHUNK; b < end; b++) {
        uint row = b * pc.row_len;
        vec4 bl = vec4(b_value(row, b, c0), b_value(row, b, c0 + 1u), b_value(row, b, c0 + 2u), b_value(row, b, c0 + 3u));
        vec4 bh = vec4(b_value(row, b, c0 + 4u), b_value(row, b, c0 + 5u), b_value(row, b, c0 + 6u), b_value(row, b, c0 + 7u));
        [[unroll]] for (uint k = 0u; k < 8u; k++) {
            float a = r0 + k < pc.a_n ? pc.rows.v[row + pc.a_off + r0 + k] : 0.0;
            lo[k] += a * bl;
            hi[k] += a * bh;
        }
    }
    [[unroll]] for (uint k = 0u; k < 8u; k++) {
        [[unroll]] for (uint j = 0u; j < 8u; j++) {
            uint r = r0 + k, c = c0 + j;
            if (r < pc.a_n && c < pc.b_n) pc.partial.v[(chunk * pc.a_n + r) * pc.b_n + c] = j < 4u ? lo[k][j] : hi[k][j - 4u];
        }
    }
}
