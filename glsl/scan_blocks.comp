#version 460
//! scan_blocks: one workgroup replaces one 4096-value block of u32 by its exclusive prefix sum
//! and writes the block's total to `sums[block]`; scanning the sums the same way and adding
//! them back (scan_add) completes a scan of any length.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32Buf data;   // [n] u32, scanned in place
    U32Buf sums;   // out [ceil(n / 4096)] u32 block totals
    uint n;
    uint _pad;
} pc;

#include "common/block_scan.glsl"
const uint ITEMS_PER_GROUP = SCAN_BLOCK;

void main() {
    uint block = flat_workgroup();
    if (block * ITEMS_PER_GROUP >= pc.n) return;
    uint t = gl_LocalInvocationID.x;
    uint first = block * ITEMS_PER_GROUP + t * 16u;

    uint x[16];
    uint s = 0u;
    for (uint j = 0u; j < 16u; j++) {
        uint i = first + j;
        uint v = i < pc.n ? pc.data.v[i] : 0u;
        x[j] = s;
        s += v;
    }
    block_scan(t, s);
    uint base = sh_part[t] + sh_part2[t >> 4u];
    for (uint j = 0u; j < 16u; j++) {
        uint i = first + j;
        if (i < pc.n) pc.data.v[i] = x[j] + base;
    }
    if (t == 0u) pc.sums.v[block] = sh_total;
}
