#version 460
//! scan_add: one workgroup adds the scanned total of all earlier blocks to one 4096-value block,
//! the last step of a multi-level exclusive scan.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 4096u; // one block of the scan

layout(push_constant, scalar) uniform Push {
    U32Buf data;   // [n] u32, block-scanned by scan_blocks
    U32In  sums;   // [ceil(n / 4096)] u32, exclusive-scanned block totals
    uint n;
    uint _pad;
} pc;

void main() {
    uint block = flat_workgroup();
    if (block == 0u || block * ITEMS_PER_GROUP >= pc.n) return;
    uint add = pc.sums.v[block];
    for (uint k = 0u; k < 16u; k++) {
        uint i = block * ITEMS_PER_GROUP + k * 256u + gl_LocalInvocationID.x;
        if (i < pc.n) pc.data.v[i] += add;
    }
}
