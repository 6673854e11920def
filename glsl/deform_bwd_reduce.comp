#version 460
//! deform_bwd_reduce: one invocation sums MR rows of one outer-product reduction over one chunk
//! of CHUNK Gaussians of a batch, for every column: P[chunk, r, c] = sum over the chunk's
//! Gaussians b of A(r, b) B(c, b), where A and B are feature ranges of the backward's
//! feature-major arrays (`record_backward`'s layout), or B is ones (a feature sum) or the one-hot
//! of the Gaussian's dominant joint (a per-joint sum). A weight gradient is such a sum
//! (dz_l y_{l-1}^T). As in `deform_dense`, the invocation's MR x CHUNK values of A are loaded once
//! and stay in registers (constant-indexed), and each B value, the same for every lane of the
//! workgroup (its address depends on the workgroup and loop counters only: lavapipe still loads
//! it per lane, but every lane reads the same cache line), serves MR multiply-adds. `deform_bwd_sum` adds the chunks in a fixed order, so the
//! result does not depend on scheduling.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 8) in;

const uint CHUNK = 256u;
const uint C4 = CHUNK / 4u;
// 0: B is features b_off.., 1: ones (b_n = 1), 2: one-hot of the dominant joint (b_n = 22).
layout(constant_id = 0) const uint MODE = 0u;
layout(constant_id = 1) const uint MR = 16u;        // rows of A per invocation, 1..16 (the one-hot mode's sums hold 16 x 22)

layout(push_constant, scalar) uniform Push {
    F32In  rows;        // [row_len, B] f32 the batch's feature-major arrays
    U32In  dominant;    // [N] u32 (one-hot mode)
    F32Buf partial;     // out [chunks, a_n, b_n] f32
    uint first;         // the batch's first Gaussian (one-hot mode)
    uint count;         // B
    uint a_off;
    uint a_n;
    uint b_off;
    uint b_n;
} pc;

// B = the one-hot of the dominant joint: a plain loop over the chunk (per-joint sums in a local
// array: 22 MR floats).
void sums(uint chunk, uint r0, uint b0) {
    uint end = min(pc.count, b0 + CHUNK);
    float acc[16u * 22u];
    for (uint e = 0u; e < MR * 22u; e++) acc[e] = 0.0;
    for (uint b = b0; b < end; b++) {
        uint c = pc.dominant.v[pc.first + b];
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            uint r = min(r0 + m, pc.a_n - 1u);
            acc[c * MR + m] += pc.rows.v[(pc.a_off + r) * pc.count + b];
        }
    }
    for (uint c = 0u; c < pc.b_n; c++) {
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            if (r0 + m < pc.a_n) pc.partial.v[(chunk * pc.a_n + r0 + m) * pc.b_n + c] = acc[c * MR + m];
        }
    }
}

void main() {
    // A workgroup takes one chunk and eight row groups: B's addresses are the same for every
    // lane (they depend on the workgroup and loop counters only; 3x faster on lavapipe than a
    // chunk per lane). Lanes past the rows read the last row and write nothing.
    uint groups = (pc.a_n + MR - 1u) / MR, blocks = (groups + 7u) / 8u;
    uint wg = flat_workgroup(), chunk = wg / blocks;
    uint r0 = MR * ((wg % blocks) * 8u + gl_LocalInvocationID.x), b0 = chunk * CHUNK;
    if (MODE == 2u) {
        sums(chunk, r0, b0);
        return;
    }
    // Past the batch's end the Gaussian index is clamped (the load stays in bounds) and A is 0.
    uint last = pc.count - 1u;
    vec4 a[MR][C4];
    [[unroll]] for (uint m = 0u; m < MR; m++) {
        uint base = (pc.a_off + min(r0 + m, pc.a_n - 1u)) * pc.count;
        [[unroll]] for (uint k = 0u; k < C4; k++) {
            uvec4 b = uvec4(b0 + 4u * k) + uvec4(0u, 1u, 2u, 3u);
            uvec4 q = min(b, uvec4(last)) + base;
            vec4 v = vec4(pc.rows.v[q.x], pc.rows.v[q.y], pc.rows.v[q.z], pc.rows.v[q.w]);
            a[m][k] = mix(vec4(0.0), v, lessThanEqual(b, uvec4(last)));
        }
    }
    for (uint c = 0u; c < pc.b_n; c++) {
        vec4 acc[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] = vec4(0.0);
        uint base = (pc.b_off + c) * pc.count;
        [[unroll]] for (uint k = 0u; k < C4; k++) {
            uint b = b0 + 4u * k;
            vec4 bv = vec4(1.0);
            if (MODE == 0u) bv = vec4(pc.rows.v[base + min(b, last)], pc.rows.v[base + min(b + 1u, last)], pc.rows.v[base + min(b + 2u, last)], pc.rows.v[base + min(b + 3u, last)]);
            [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] += bv * a[m][k];
        }
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            if (r0 + m < pc.a_n) pc.partial.v[(chunk * pc.a_n + r0 + m) * pc.b_n + c] = acc[m].x + acc[m].y + acc[m].z + acc[m].w;
        }
    }
}
