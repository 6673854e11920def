#version 460
//! tile_list: one invocation looks at one tile's intersection range and, where the list is not
//! empty, appends the tile's index to `list`, counted in `args[0]`: the x of the indirect
//! dispatch (y and z set to 1 before) by which a CPU device's rasterizers, forward and
//! backward, take only the tiles that hold splats. On llvmpipe a workgroup costs about as much
//! whether or not its tile has splats (every `if` runs masked; an empty 512x512 frame's
//! forward took 7 ms), and an empty tile's pixels are the background, filled before. The
//! list's order is the subgroups' order of arrival. CPU twin: cpu::render::tile_list.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_ballot : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32In  tile_ranges;   // [tiles, 2] u32 start, end
    U32Buf list;          // out [tiles] u32 the non-empty tiles, the first args[0] of them
    U32Buf args;          // [3] u32 indirect dispatch: x counted here (0 before), y = z = 1
    uint tiles;
    uint _pad;
} pc;

void main() {
    uint t = gl_GlobalInvocationID.x;
    bool full = t < pc.tiles && pc.tile_ranges.v[2u * min(t, pc.tiles - 1u) + 1u] > pc.tile_ranges.v[2u * min(t, pc.tiles - 1u)];
    // One atomic a subgroup: its lanes' places from the ballot.
    uvec4 b = subgroupBallot(full);
    uint n = subgroupBallotBitCount(b);
    uint base = 0u;
    if (subgroupElect() && n > 0u) base = atomicAdd(pc.args.v[0], n);
    base = subgroupBroadcastFirst(base);
    if (full) pc.list.v[base + subgroupBallotExclusiveBitCount(b)] = t;
}
