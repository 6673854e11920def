#version 460
//! rasterize_bwd_blocks: the backward of `rasterize_fwd_texels` in its own layout (a CPU
//! device's, atomic mode): one workgroup takes one 16x16 tile, one invocation per column of
//! eight pixels (x, 8 r .. 8 r + 7), as the forward. Each subgroup walks the tile's list back to
//! front from the last entry any of its pixels blended, its lanes testing the next entries
//! one a lane against the box of the subgroup's pixels (the forward's culling); for each entry
//! that reaches the box every invocation rebuilds its pixels' transmittance from the final
//! one and sums the splat's gradient over them (uv, conic, effective opacity, depth,
//! features), and the subgroup adds its sums with one float atomic per value.
//! Against `rasterize_bwd_wide` (one subgroup per tile, every entry evaluated at all 256
//! pixels): only the blocks an entry reaches are evaluated, and each invocation holds 8 pixels'
//! state instead of 32 (less of it spilled), for up to four times the subgroup sums.
//! No barrier and no shared memory (llvmpipe runs a shader with barriers as coroutines, the
//! per-pixel state then in memory). The deterministic mode takes `rasterize_bwd_wide`.
//! BROADCAST as rasterize_fwd_texels': each entry's values from the lane that tested it. With
//! the forward's tile list only the tiles that hold splats (an empty one adds no gradient).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require
#include "common/buffers.glsl"
#include "common/frame.glsl"
#include "common/atomic.glsl"

layout(local_size_x = 16, local_size_y = 2) in;
const uint ITEMS_PER_GROUP = TILE;   // one workgroup per 16x16 tile of pixels
const uint ITEMS_PER_GROUP_Y = TILE;
const uint PIX = 8u;                 // pixels per invocation, down a column
// Longest walk the culled loop takes (as the forward's: up to E + 2 E / S + 2 loop rounds for
// E entries and S lanes a subgroup, within lavapipe's 65,535); a longer one is walked entry
// by entry.
const uint BWD_CULL_MAX = 29999u;

layout(constant_id = 0) const uint CHANNELS = 3u;
// Only the first GEOMETRY_CHANNELS channels' cotangents reach the geometry (as rasterize_bwd).
layout(constant_id = 1) const uint GEOMETRY_CHANNELS = 16u;
// Floats per texel of `feat_t` (Texels::features: 1, 3 or 4; the CPU layouts').
layout(constant_id = 2) const uint FEAT_TEXEL = 1u;
// Each entry's Gaussian, splat and features from the lane that tested it (subgroup
// broadcasts) instead of fetched again, as rasterize_fwd_texels' BROADCAST.
layout(constant_id = 3) const bool BROADCAST = false;

// Only the first COTANGENT_CHANNELS channels have cotangents (as rasterize_bwd).
layout(constant_id = 4) const uint COTANGENT_CHANNELS = 16u;
// Whether the depth image has a cotangent (`Cotangents::depth_cotangent`): without one its
// terms are left out (as rasterize_bwd).
layout(constant_id = 5) const bool DEPTH_COTANGENT = true;

// GRAD, the floats per splat gradient: common/splat_pixel_grad.glsl.
layout(push_constant, scalar) uniform Push {
    FrameIn frame;             // Frame
    U32In  tile_ranges;         // [tiles, 2] u32
    F32In  transmittance;       // [H,W] f32 final T from rasterize_fwd
    U32In  last;                // [H,W] u32 list entries consumed, from rasterize_fwd
    F32In  v_out_features;      // [H,W,C] f32 cotangent of the features image
    F32In  v_out_alpha;         // [H,W] f32
    F32In  v_out_depth;         // [H,W] f32
    F32Buf v_splat;             // out [N, GRAD] f32 (zeroed before)
    F32In  background;          // [H,W,C] f32 per-pixel background, or 0 for the frame's
    U32In  tile_list;           // [tiles] u32 the tiles to take (tile_list's), or 0: all of them
} pc;

// The list's entries as texels (a texel fetch is one gather on lavapipe 22.3, where a storage
// load at a computed index is a loop over the lanes).
layout(set = 0, binding = 0) uniform utextureBuffer isect_t;   // gaussian_from_isect
layout(set = 0, binding = 1) uniform textureBuffer splat_t;    // splat2d as vec4s
layout(set = 0, binding = 2) uniform textureBuffer feat_t;     // features, FEAT_TEXEL floats a texel
#include "common/texel_features.glsl"
#include "common/splat_box.glsl"

#define PIXEL_GRAD_ATOMICS
#include "common/splat_pixel_grad.glsl"

// List entry `pos` (Gaussian `g`, splat `a`, `b`, features `feat`) over this invocation's
// pixels, its sums added by `leader`.
void entry_grad(uint pos, uint g, vec4 a, vec4 b, float feat[CHANNELS], float cx, uint py0, bool leader) {
    [[unroll]] for (uint k = 0u; k < 8u; k++) part[k] = 0.0;
    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) part_f[c] = 0.0;
    [[unroll]] for (uint k = 0u; k < PIX; k++) pixel_grad(k, vec2(cx, float(py0 + k) + 0.5), pos, a, b, feat);
    add_parts(g, leader);
}

// List entry `pos` (Gaussian `g`), its splat and features fetched.
void entry_grad_fetched(uint pos, uint g, float cx, uint py0, bool leader) {
    float feat[CHANNELS];
    fetch_features(g, feat);
    entry_grad(pos, g, texelFetch(splat_t, int(2u * g)), texelFetch(splat_t, int(2u * g + 1u)), feat, cx, py0, leader);
}

// This lane's entry of the walk's round that ends before `j1` (back to front, one entry a
// lane; lanes past the round's `min(step, j1 - start)` entries take its last): its Gaussian and
// splat, the current value of its first gradient sum, and a float of its features. The splat
// gradients are a random access over N x GRAD floats, and the first atomic of an entry stalled
// on its cache miss (13-16% of this kernel's samples on both Mesa versions); loaded a round
// ahead, one gather for the subgroup, the misses overlap each other and this round's work
// (this kernel 0.85-0.90 of its time on Mesa 25.0.7). Without BROADCAST the features' first
// float brings their cache line in for the entry's fetches, as in the forward's walk (with the
// sum, this kernel 0.90-0.92 of its time on Mesa 22.3.6, where each entry loaded its sum before
// its fetches). The sum goes only to keep_loaded, which keeps the load alive with it; the load
// races with other subgroups' atomics, and whatever it reads changes no sum.
void fetch_entry(uint j1, uint start, uint step, out uint g, out vec4 a, out vec4 b, out float sum0, out float f0) {
    uint j = j1 - 1u - min(gl_SubgroupInvocationID, min(step, j1 - start) - 1u);
    g = texelFetch(isect_t, int(j)).x;
    a = texelFetch(splat_t, int(2u * g));
    b = texelFetch(splat_t, int(2u * g + 1u));
    sum0 = pc.v_splat.v[g * GRAD];
    f0 = BROADCAST ? 0.0 : feature_line(g);
}

void main() {
    Frame f = pc.frame.f;
    // With a tile list (tile_list's, the tiles that hold splats) workgroup x takes its x-th
    // tile; else workgroup (x, y) takes tile (x, y).
    uvec2 tile = gl_WorkGroupID.xy;
    if (uint64_t(pc.tile_list) != 0ul) {
        uint t = pc.tile_list.v[gl_WorkGroupID.x];
        tile = uvec2(t % f.tiles_x, t / f.tiles_x);
    }
    uint px = tile.x * TILE + gl_LocalInvocationID.x;
    uint py0 = tile.y * TILE + gl_LocalInvocationID.y * PIX;
    float cx = float(px) + 0.5;
    uint tile_id = tile.y * f.tiles_x + tile.x;
    uint start = pc.tile_ranges.v[2u * tile_id];

    uint my_max = 0u;
    [[unroll]] for (uint k = 0u; k < PIX; k++) {
        uint py = py0 + k;
        pixel_state(k, py * f.width + px, px < f.width && py < f.height, f);
        my_max = max(my_max, my_last[k]);
    }
    // The subgroup's walk: every entry any of its pixels blended (all of its lanes walk the
    // same entries, which the subgroup sums need), and the box of its pixel centres, the same
    // for every lane whatever lanes the driver groups.
    uint stop = start + subgroupMax(my_max);
    bool leader = subgroupElect();
    vec2 block_lo, block_hi;
    subgroup_box(px, py0, PIX, block_lo, block_hi);

    if (stop - start <= BWD_CULL_MAX) {
        // Each round tests the next entries back to front, one a lane (at most 32, one word
        // of the ballot), then takes those that reach the box in order; the loops' conditions
        // are the subgroup's. A pixel outside the box never blended an entry that misses it
        // (the forward culled by the same box), so its terms would be zero.
        uint step = min(gl_SubgroupSize, 32u);
        uint lane = gl_SubgroupInvocationID;
        // Each round fetches the next round's entries before it takes its own (as the
        // forward's walk), their cache misses overlapping this round's gradients (this kernel
        // 2% faster on Mesa 25.0.7; within the noise on 22.3.6).
        uint g_next = 0u;
        vec4 al_next = vec4(0.0), bl_next = vec4(0.0);
        float sum_next = 0.0, f_next = 0.0;
        if (stop > start) fetch_entry(stop, start, step, g_next, al_next, bl_next, sum_next, f_next);
        for (uint j1 = stop; j1 > start; ) {
            uint n = min(step, j1 - start);
            uint gl = g_next;
            vec4 al = al_next, bl = bl_next;
            float suml = sum_next, fl = f_next;
            if (j1 - n > start) fetch_entry(j1 - n, start, step, g_next, al_next, bl_next, sum_next, f_next);
            bool hit = lane < n && splat_reaches_box(al, bl, block_lo, block_hi);
            uint m = keep_loaded(keep_loaded(subgroupBallot(hit).x, fl), suml);
            if (BROADCAST) {
                float featl[CHANNELS];
                fetch_features(gl, featl);
                while (m != 0u) {
                    uint from = uint(findLSB(m));
                    m &= m - 1u;
                    float feat[CHANNELS];
                    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) feat[c] = subgroupBroadcast(featl[c], from);
                    entry_grad(j1 - 1u - from - start, subgroupBroadcast(gl, from), subgroupBroadcast(al, from), subgroupBroadcast(bl, from), feat, cx, py0, leader);
                }
            } else {
                while (m != 0u) {
                    uint j = j1 - 1u - uint(findLSB(m));
                    m &= m - 1u;
                    entry_grad_fetched(j - start, texelFetch(isect_t, int(j)).x, cx, py0, leader);
                }
            }
            j1 -= n;
        }
    } else {
        for (uint j = stop; j > start; ) {
            j--;
            entry_grad_fetched(j - start, texelFetch(isect_t, int(j)).x, cx, py0, leader);
        }
    }
}
