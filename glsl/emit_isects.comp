#version 460
//! emit_isects: one invocation writes the (tile, Gaussian) intersections of the Gaussian at one
//! depth rank, row by row over its tile box, from its scanned offset. Ranks are in depth order,
//! so a stable sort by tile keeps each tile's list front to back (equal depths by index). The
//! sort carries each intersection's emission index (its index among the keys, which the sort
//! makes itself: `RadixSort::record_indexed`), which keeps a Gaussian's intersections findable
//! (contiguous in emission order) for the deterministic backward.
//! Intersections past the capacity are not written; the frame reports the overflow.
//! TEXELS (`emit_isects_texels`, where a CPU driver's storage loads loop over the lanes) reads
//! the inputs as texels.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/frame.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    FrameIn frame;             // Frame
    U32In  gaussian_from_rank;  // [N] u32
    U32In  isect_offsets;       // [N] u32 exclusive scan of tile counts by rank
    UVec4In  tile_rect;         // [N] uvec4 per Gaussian
    U32Buf isect_tiles;         // out [capacity] u32 tile id (the sort key; its value, the
                                // emission index, is its index: `record_indexed`)
    U32Buf gaussian_from_emit;  // out [capacity] u32
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform utextureBuffer gaussian_from_rank_t;  // [N] u32
layout(set = 0, binding = 1) uniform utextureBuffer isect_offsets_t;       // [N] u32
layout(set = 0, binding = 2) uniform utextureBuffer tile_rect_t;           // [N] uvec4
uint gaussian_at(uint r) { return texelFetch(gaussian_from_rank_t, int(r)).x; }
uint offset_at(uint r) { return texelFetch(isect_offsets_t, int(r)).x; }
uvec4 rect_of(uint g) { return texelFetch(tile_rect_t, int(g)); }
#else
uint gaussian_at(uint r) { return pc.gaussian_from_rank.v[r]; }
uint offset_at(uint r) { return pc.isect_offsets.v[r]; }
uvec4 rect_of(uint g) { return pc.tile_rect.v[g]; }
#endif

void main() {
    uint r = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    Frame f = pc.frame.f;
    if (r >= f.n_gaussians) return;
    uint g = gaussian_at(r);
    uvec4 rect = rect_of(g);
    uint at = offset_at(r);
    for (uint ty = rect.y; ty < rect.w; ty++) {
        for (uint tx = rect.x; tx < rect.z; tx++) {
            if (at >= f.isect_capacity) return;
            pc.isect_tiles.v[at] = ty * f.tiles_x + tx;
            pc.gaussian_from_emit.v[at] = g;
            at++;
        }
    }
}
