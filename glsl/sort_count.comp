#version 460
//! sort_count: one workgroup counts the 4-bit digits of one 4096-key block at the pass's shift
//! and writes the 16 counts to the digit-major histogram (hist[digit * stride + block]).
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32Buf keys;     // [count] u32
    U32Buf state;    // [8] u32 from sort_setup: count at 0
    U32Buf hist;     // out [16, stride] u32
    uint stride;     // blocks the histogram has room for
    uint shift;      // bit offset of this pass's digit
} pc;

shared uint sh_hist[BINS];

void main() {
    uint block = flat_workgroup();
    uint count = pc.state.v[0];
    if (block * BLOCK >= count) return;
    uint t = gl_LocalInvocationID.x;
    if (t < BINS) sh_hist[t] = 0u;
    barrier();

    // Order does not matter for counting: read coalesced.
    uvec4 c = uvec4(0u);
    for (uint k = 0u; k < ITEMS; k++) {
        uint i = block * BLOCK + k * WG + t;
        if (i < count) packed_inc(c, (pc.keys.v[i] >> pc.shift) & (BINS - 1u));
    }
    for (uint d = 0u; d < BINS; d++) {
        uint n = packed_get(c, d);
        if (n != 0u) atomicAdd(sh_hist[d], n);
    }
    barrier();
    if (t < BINS) pc.hist.v[t * pc.stride + block] = sh_hist[t];
}
