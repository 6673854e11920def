#version 460
//! tile_ranges: one invocation looks at one sorted intersection and, where the tile id changes,
//! records where a tile's list starts or ends (ranges[2 * tile] and ranges[2 * tile + 1]).
//! TEXELS (`tile_ranges_texels`, where a CPU driver's storage loads loop over the lanes) reads
//! the tile ids as u32 texels.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
// Dispatched with the sort's indirect arguments: one workgroup per 4096-key block.
const uint ITEMS_PER_GROUP = 4096u;

layout(push_constant, scalar) uniform Push {
    U32In  isect_tiles;   // [count] u32 sorted tile ids
    U32In  state;         // [8] u32 from sort_setup: count at 0
    U32Buf tile_ranges;   // out [tiles, 2] u32 (zeroed before)
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform utextureBuffer isect_tiles_t;   // [count] u32
uint tile_at(uint i) { return texelFetch(isect_tiles_t, int(i)).x; }
#else
uint tile_at(uint i) { return pc.isect_tiles.v[i]; }
#endif

void main() {
    uint count = pc.state.v[0];
    uint base = flat_workgroup() * ITEMS_PER_GROUP;
    for (uint k = 0u; k < 16u; k++) {
        uint i = base + k * 256u + gl_LocalInvocationID.x;
        if (i >= count) return;
        uint tile = tile_at(i);
        // Neighbours clamped into the list, so every lane fetches (no branch around a fetch).
        uint before = tile_at(max(i, 1u) - 1u), after = tile_at(min(i + 1u, count - 1u));
        if (i == 0u || before != tile) pc.tile_ranges.v[2u * tile] = i;
        if (i + 1u == count || after != tile) pc.tile_ranges.v[2u * tile + 1u] = i + 1u;
    }
}
