#version 460
//! gather_counts: one invocation reads the tile count of the Gaussian at one depth rank, so that
//! the scan that follows gives each Gaussian, in depth order, where its intersections start.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32In  tile_counts;            // [N] u32 per Gaussian
    U32In  gaussian_from_rank;     // [N] u32 depth-sorted Gaussian indices
    U32Buf counts_by_rank;         // out [N] u32
    uint n;
    uint _pad;
} pc;

void main() {
    uint r = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (r >= pc.n) return;
    pc.counts_by_rank.v[r] = pc.tile_counts.v[pc.gaussian_from_rank.v[r]];
}
