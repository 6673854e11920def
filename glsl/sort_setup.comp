#version 460
//! sort_setup: one invocation reads how many keys a GPU stage produced, clamps it to the sort's
//! capacity and writes the count and the indirect dispatch of the sort's 4096-key blocks, so
//! that the frame needs no CPU readback; also the serial layout's segments (see common/sort.glsl)
//! and their dispatch.
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 1) in;

layout(push_constant, scalar) uniform Push {
    U32In  src;      // [1] u32 keys requested (may exceed capacity)
    U32Buf state;    // out [16] u32: count, requested, dispatch x, y, z, blocks, overflowed, 0,
                     // serial dispatch x, y, z, segments, segment length, 0, 0, 0
    uint capacity;
    uint _pad;
} pc;

void main() {
    uint requested = pc.src.v[0];
    uint count = min(requested, pc.capacity);
    uint blocks = (count + SORT_BLOCK - 1u) / SORT_BLOCK;
    uint x = min(blocks, 65535u);
    uint y = x == 0u ? 1u : (blocks + x - 1u) / x;
    pc.state.v[0] = count;
    pc.state.v[1] = requested;
    pc.state.v[2] = x;
    pc.state.v[3] = y;
    pc.state.v[4] = 1u;
    pc.state.v[5] = blocks;
    pc.state.v[6] = requested > pc.capacity ? 1u : 0u;
    pc.state.v[7] = 0u;
    uint len = clamp((count + SORT_SEGMENTS - 1u) / SORT_SEGMENTS, SORT_SEG_MIN, SORT_SEG_MAX);
    uint segments = (count + len - 1u) / len;
    uint groups = (segments + SORT_SERIAL_WG - 1u) / SORT_SERIAL_WG;
    uint sx = min(groups, 65535u);
    pc.state.v[8] = sx;
    pc.state.v[9] = sx == 0u ? 1u : (groups + sx - 1u) / sx;
    pc.state.v[10] = 1u;
    pc.state.v[11] = segments;
    pc.state.v[12] = len;
    for (uint i = 13u; i < 16u; i++) pc.state.v[i] = 0u;
}
