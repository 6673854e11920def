#version 460
//! deform_bwd_triplane_gather: one invocation writes one channel of one texel of the triplane's
//! gradient (the deterministic mode's `deform_bwd_triplane`): the sum over the Gaussians of the
//! four cells whose taps reach the texel (`deform_tri_keys`, sorted by cell; entries in the
//! order of their index) of tap weight x the feature's gradient, in that fixed order, so every
//! run adds the same numbers in the same order. The features' gradients come from every batch
//! of the backward (`dtri`, each batch's [3C, count] block after the one before).
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    U32In  ranges;      // [cells + 1, 2] u32 start, end of each cell in the sorted entries
    U32In  vals;        // [3N] u32 sorted entries (3 i + k)
    F32In  frs;         // [3N,2] f32 by entry
    F32In  dtri;        // [N, 3C] f32 the batches' [3C, count] blocks, batch after batch
    F32Buf d_triplane;  // out [3, R, R, C] f32 texel-major
    uint n;
    uint res;
    uint channels;
    uint batch;         // Gaussians a batch (BWD_BATCH)
} pc;

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint C = pc.channels, R = pc.res;
    if (t >= 3u * R * R * C) return;
    uint c = t % C, q = t / C, qx = q % R, qy = q / R % R, k = q / (R * R);
    float acc = 0.0;
    [[unroll]] for (uint tap = 0u; tap < 4u; tap++) {
        uint dx = tap & 1u, dy = tap >> 1u;
        uint cell = (k * (R + 1u) + qy + 1u - dy) * (R + 1u) + qx + 1u - dx;
        uint start = pc.ranges.v[2u * cell], end = pc.ranges.v[2u * cell + 1u];
        // Four entries a round: software Vulkan caps an invocation's loop iterations at 65,535,
        // and a cell may hold every Gaussian (the host allows 4 x 60,000 at most).
        for (uint e0 = start; e0 < end; e0 += 4u) {
            [[unroll]] for (uint j = 0u; j < 4u; j++) {
                uint e = e0 + j;
                if (e < end) {
                    uint v = pc.vals.v[e], i = v / 3u;
                    float fx = pc.frs.v[2u * v], fy = pc.frs.v[2u * v + 1u];
                    float w = (dx == 0u ? 1.0 - fx : fx) * (dy == 0u ? 1.0 - fy : fy);
                    uint first = i / pc.batch * pc.batch, count = min(pc.batch, pc.n - first);
                    acc += w * pc.dtri.v[first * 3u * C + (k * C + c) * count + (i - first)];
                }
            }
        }
    }
    pc.d_triplane.v[(q * C) + c] = acc;
}
