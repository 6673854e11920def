#version 460
//! sort_count: one workgroup counts the 4-bit digits of one 4096-key block at the pass's shift
//! and writes the 16 counts to the digit-major histogram (hist[digit * stride + block]).
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = SORT_BLOCK;

layout(push_constant, scalar) uniform Push {
    UVec4In  keys;   // [count] u32, read as uvec4 (buffers are whole 16-byte words)
    U32In  state;    // [8] u32 from sort_setup: count at 0
    U32Buf hist;     // out [16, stride] u32
    uint stride;     // blocks the histogram has room for
    uint shift;      // bit offset of this pass's digit
} pc;

shared uint sh_hist[SORT_BINS];

void main() {
    uint block = flat_workgroup();
    uint count = pc.state.v[0];
    if (block * SORT_BLOCK >= count) return;
    uint t = gl_LocalInvocationID.x;
    if (t < SORT_BINS) sh_hist[t] = 0u;
    barrier();

    // Order does not matter for counting: read coalesced, four keys a load (memory
    // operations, not arithmetic, are what software Vulkan pays for).
    uvec4 c = uvec4(0u);
    for (uint k = 0u; k < SORT_ITEMS / 4u; k++) {
        uint q = block * (SORT_BLOCK / 4u) + k * SORT_WG + t;
        if (q * 4u >= count) break;
        uvec4 key = pc.keys.v[q];
        for (uint l = 0u; l < 4u; l++) {
            if (q * 4u + l < count) packed_inc(c, (key[l] >> pc.shift) & (SORT_BINS - 1u));
        }
    }
    for (uint d = 0u; d < SORT_BINS; d++) {
        uint n = packed_get(c, d);
        if (n != 0u) atomicAdd(sh_hist[d], n);
    }
    barrier();
    if (t < SORT_BINS) pc.hist.v[t * pc.stride + block] = sh_hist[t];
}
