#version 460
//! gather_rows: one invocation moves one (listed row, channel) between a full [N,stride] array
//! and a compact [M,stride] one: it gathers dst[j] = src[idx[j]], or scatter-adds
//! dst[idx[j]] += src[j] (the gradient of a gather). The list holds each row once, so no two
//! invocations write one entry.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32In  idx;          // [M] u32 listed rows of the full array
    F32In  src;          // [N or M, src_stride] f32, channels from src_offset
    F32Buf dst;          // [M or N, dst_stride] f32, channels from dst_offset: written (gather) or added to (scatter)
    uint m;
    uint channels;
    uint src_stride;
    uint src_offset;
    uint dst_stride;
    uint dst_offset;
    uint scatter;        // 0: gather, 1: scatter-add
    uint _pad;
} pc;

void main() {
    uint e = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (e >= pc.m * pc.channels) return;
    uint j = e / pc.channels, c = e % pc.channels;
    uint row = pc.idx.v[j];
    if (pc.scatter == 0u) {
        pc.dst.v[j * pc.dst_stride + pc.dst_offset + c] = pc.src.v[row * pc.src_stride + pc.src_offset + c];
    } else {
        pc.dst.v[row * pc.dst_stride + pc.dst_offset + c] += pc.src.v[j * pc.src_stride + pc.src_offset + c];
    }
}
