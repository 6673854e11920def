#version 460
//! sort_setup: one invocation reads how many keys a GPU stage produced, clamps it to the sort's
//! capacity and writes the count and the indirect dispatch of the sort's 4096-key blocks, so
//! that the frame needs no CPU readback.
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 1) in;

layout(push_constant, scalar) uniform Push {
    U32In  src;      // [1] u32 keys requested (may exceed capacity)
    U32Buf state;    // out [8] u32: count, requested, dispatch x, y, z, blocks, overflowed, 0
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
}
