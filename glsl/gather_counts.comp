#version 460
//! gather_counts: one invocation reads the tile count of the Gaussian at one depth rank, so that
//! the scan that follows gives each Gaussian, in depth order, where its intersections start.
//! TEXELS (`gather_counts_texels`, where a CPU driver's storage loads loop over the lanes) reads
//! both inputs as u32 texels.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32In  tile_counts;            // [N] u32 per Gaussian
    U32In  gaussian_from_rank;     // [N] u32 depth-sorted Gaussian indices
    U32Buf counts_by_rank;         // out [N] u32
    uint n;
    uint _pad;
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform utextureBuffer tile_counts_t;         // [N] u32
layout(set = 0, binding = 1) uniform utextureBuffer gaussian_from_rank_t;  // [N] u32
uint tile_count(uint g) { return texelFetch(tile_counts_t, int(g)).x; }
uint gaussian_at(uint r) { return texelFetch(gaussian_from_rank_t, int(r)).x; }
#else
uint tile_count(uint g) { return pc.tile_counts.v[g]; }
uint gaussian_at(uint r) { return pc.gaussian_from_rank.v[r]; }
#endif

void main() {
    uint r = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (r >= pc.n) return;
    pc.counts_by_rank.v[r] = tile_count(gaussian_at(r));
}
