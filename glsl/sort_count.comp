#version 460
//! sort_count: one workgroup counts the 8-bit digits of one 4096-key block at the pass's shift
//! and writes the 256 counts to the digit-major histogram hist[digit * blocks + block], with
//! `blocks` the sort's block count from sort_setup, so the table has no gaps to clear.
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = SORT_BLOCK;

layout(push_constant, scalar) uniform Push {
    UVec4In  keys;   // [count] u32, read as uvec4 (buffers are whole 16-byte words)
    U32In  state;    // [8] u32 from sort_setup: count at 0, blocks at 5
    U32Buf hist;     // out [256, blocks] u32
    uint shift;      // bit offset of this pass's digit
    uint _pad;
} pc;

shared uint sh_hist[SORT_BINS];

void main() {
    uint block = flat_workgroup();
    uint count = pc.state.v[0];
    uint blocks = pc.state.v[5];
    if (block >= blocks) return;
    uint t = gl_LocalInvocationID.x;
    sh_hist[t] = 0u;
    barrier();
    // Order does not matter for counting: read coalesced, four keys a load.
    for (uint k = 0u; k < SORT_ITEMS / 4u; k++) {
        uint q = block * (SORT_BLOCK / 4u) + k * SORT_WG + t;
        if (q * 4u >= count) break;
        uvec4 key = pc.keys.v[q];
        for (uint l = 0u; l < 4u; l++) {
            if (q * 4u + l < count) atomicAdd(sh_hist[(key[l] >> pc.shift) & (SORT_BINS - 1u)], 1u);
        }
    }
    barrier();
    pc.hist.v[t * blocks + block] = sh_hist[t];
}
