#version 460
//! rasterize_bwd: one workgroup takes one 16x16 tile, one invocation per pixel row (two rows,
//! r and r + 8, in the `_wide` build for CPU devices). Batches of the tile's list are staged
//! in shared memory back to front (the wide build reads each entry from texel buffers instead,
//! and its per-pixel terms are branch-free: the 167k cloud's backward 489 -> 334-340 ms); each
//! invocation walks its pixels through every splat they
//! blended, rebuilding transmittance from the final one (saved by rasterize_fwd), and sums the
//! splat's gradient over them (uv, conic, effective opacity, depth, features;
//! common/splat_pixel_grad.glsl). Default: invocations reduce within the subgroup, one float
//! atomic per value.
//! DETERMINISTIC: invocations' sums are added in a fixed order in shared memory and written
//! per intersection (emission index); accumulate_isects then sums each Gaussian's
//! intersections in order, so the result is bitwise reproducible.
//! On a CPU device the atomic mode takes `rasterize_bwd_blocks` (the forward's layout, culled
//! by 8x8 block: 27% faster than this kernel's wide build had been); the wide build serves the
//! deterministic mode only, so it has no atomics.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/frame.glsl"
#ifndef WIDE
#include "common/atomic.glsl"
#endif

#ifdef WIDE
// CPU devices (rasterize_bwd_wide): eight invocations, each two rows (r and r + 8). Software
// Vulkan runs a subgroup's invocations as SIMD lanes and pays each shared-memory load, subgroup
// reduction and atomic once per lane, per list entry: one subgroup per tile pays them once for
// 256 pixels instead of twice (the 167k cloud's backward 805 -> 600 ms, the sixteen-channel
// avatar's 1,830 -> 1,290 ms on Mesa 22.3.6). A GPU would hold twice the registers per
// invocation at a quarter of a warp; it takes the narrow layout.
layout(local_size_x = 8) in;
const uint LANES = 8u;
#else
layout(local_size_x = 16) in;
const uint LANES = 16u;
#endif
const uint ROWS = 16u / LANES;      // rows per invocation: r, r + LANES, ...
const uint PIX = 16u * ROWS;        // pixels per invocation
const uint ITEMS_PER_GROUP = TILE;   // one workgroup per 16x16 tile of pixels
const uint ITEMS_PER_GROUP_Y = TILE;

layout(constant_id = 0) const uint CHANNELS = 3u;
layout(constant_id = 1) const bool DETERMINISTIC = false;
// Only the first GEOMETRY_CHANNELS channels' cotangents reach the geometry (uv, conic,
// opacity): the later ones are rendered with the geometry detached (the training render's
// auxiliary colours), so they only give their features' gradient.
layout(constant_id = 2) const uint GEOMETRY_CHANNELS = 16u;
// Floats per texel of `feat_t` (Texels::features: 1, 3 or 4; the CPU layouts').
layout(constant_id = 3) const uint FEAT_TEXEL = 1u;

// Only the first COTANGENT_CHANNELS channels have cotangents: the later ones' are taken as
// zero and not read (the training render's seam map, which no loss reaches), their features'
// gradient zero.
layout(constant_id = 4) const uint COTANGENT_CHANNELS = 16u;
// Whether the depth image has a cotangent (`Cotangents::depth_cotangent`): without one its
// terms are left out, and with them two floats a pixel of state.
layout(constant_id = 5) const bool DEPTH_COTANGENT = true;

// GRAD, the floats per splat gradient: common/splat_pixel_grad.glsl.
const uint BATCH = 16u;
// Whether sums go per intersection (rows in shared memory): the deterministic mode, and the
// wide build always (a CPU device's atomic mode takes rasterize_bwd_blocks).
#ifdef WIDE
#define BY_ISECT true
#else
#define BY_ISECT DETERMINISTIC
#endif

layout(push_constant, scalar) uniform Push {
    FrameIn frame;             // Frame
    U32In  tile_ranges;         // [tiles, 2] u32
    U32In  gaussian_from_isect; // [count] u32
    U32In  emit_from_isect;     // [count] u32
    Vec4In  splat2d;            // [N,2] vec4 from project_fwd
    F32In  features;            // [N,C] f32
    F32In  transmittance;       // [H,W] f32 final T from rasterize_fwd
    U32In  last;                // [H,W] u32 list entries consumed, from rasterize_fwd
    F32In  v_out_features;      // [H,W,C] f32 cotangent of the features image
    F32In  v_out_alpha;         // [H,W] f32
    F32In  v_out_depth;         // [H,W] f32
    F32Buf v_splat;             // out [N, GRAD] f32 (atomic mode; zeroed before)
    F32Buf v_isect;             // out [capacity, GRAD] f32 by emission index (deterministic mode)
    F32In  background;          // [H,W,C] f32 per-pixel background, or 0 for the frame's
    U32In  tile_list;           // [tiles] u32 the tiles to take (tile_list's), or 0: all of them
} pc;

#ifdef WIDE
// The list's entries as texels, read per entry instead of staged in shared memory: on lavapipe
// 22.3 a shared or storage load at an index that is not a constant is a loop over the lanes
// that builds its vector through the stack (a stall per lane); a texel fetch is one gather.
layout(set = 0, binding = 0) uniform utextureBuffer isect_t;   // gaussian_from_isect
layout(set = 0, binding = 1) uniform utextureBuffer emit_t;    // emit_from_isect
layout(set = 0, binding = 2) uniform textureBuffer splat_t;    // splat2d as vec4s
layout(set = 0, binding = 3) uniform textureBuffer feat_t;     // features, FEAT_TEXEL floats a texel
#include "common/texel_features.glsl"
#else
// The GPU layout: a pixel that did not blend an entry leaves by a branch.
#define PIXEL_GRAD_SKIP
#define PIXEL_GRAD_ATOMICS
#endif
#include "common/splat_pixel_grad.glsl"

shared vec4 sh_a[BATCH];
shared vec4 sh_b[BATCH];
shared float sh_feat[BATCH * CHANNELS];
shared uint sh_gauss[BATCH];
shared uint sh_emit[BATCH];
shared uint sh_max_last;
shared float sh_rows[BY_ISECT ? LANES * BATCH * GRAD : 1u];

// The pixel of the tile that invocation `lane` holds as its `x`-th: column x % 16 of row
// lane + LANES * (x / 16).
uvec2 pixel_of(uvec2 tile, uint lane, uint x) {
    return uvec2(tile.x * TILE + x % 16u, tile.y * TILE + lane + LANES * (x / 16u));
}

void main() {
    Frame f = pc.frame.f;
    // With the forward's tile list (the tiles that hold splats; an empty one adds no gradient)
    // workgroup x takes its x-th tile; else workgroup (x, y) takes tile (x, y).
    uvec2 tile = gl_WorkGroupID.xy;
    if (uint64_t(pc.tile_list) != 0ul) {
        uint t = pc.tile_list.v[gl_WorkGroupID.x];
        tile = uvec2(t % f.tiles_x, t / f.tiles_x);
    }
    uint row = gl_LocalInvocationID.x;
    uint tile_id = tile.y * f.tiles_x + tile.x;
    uint start = pc.tile_ranges.v[2u * tile_id];

    uint row_max = 0u;
    [[unroll]] for (uint x = 0u; x < PIX; x++) {
        uvec2 q = pixel_of(tile, row, x);
        pixel_state(x, q.y * f.width + q.x, q.x < f.width && q.y < f.height, f);
        row_max = max(row_max, my_last[x]);
    }
    if (row == 0u) sh_max_last = 0u;
    barrier();
    atomicMax(sh_max_last, row_max);
    barrier();
    uint tile_max = sh_max_last;
    uint stop = start + tile_max;
#ifdef PIXEL_GRAD_ATOMICS
    // The invocation that adds its subgroup's sums, chosen once: every invocation of the
    // subgroup walks every entry (a subgroupElect per value was a loop over the lanes each).
    bool leader = subgroupElect();
#endif

    for (uint batch_end = stop; batch_end > start; ) {
        uint batch_lo = batch_end - min(BATCH, batch_end - start);
        barrier();
#ifndef WIDE
        for (uint j_load = batch_lo + row; j_load < batch_end; j_load += LANES) {
            uint slot = j_load - batch_lo;
            uint g = pc.gaussian_from_isect.v[j_load];
            sh_gauss[slot] = g;
            sh_emit[slot] = BY_ISECT ? pc.emit_from_isect.v[j_load] : 0u;
            sh_a[slot] = pc.splat2d.v[2u * g];
            sh_b[slot] = pc.splat2d.v[2u * g + 1u];
            for (uint c = 0u; c < CHANNELS; c++) sh_feat[slot * CHANNELS + c] = pc.features.v[g * CHANNELS + c];
        }
        barrier();
#endif
        for (uint j = batch_end; j > batch_lo; ) {
            j--;
            uint jj = j - batch_lo;
            uint pos = j - start;
            float feat[CHANNELS];
#ifdef WIDE
            uint g = texelFetch(isect_t, int(j)).x;
            vec4 a = texelFetch(splat_t, int(2u * g));
            vec4 b = texelFetch(splat_t, int(2u * g + 1u));
            fetch_features(g, feat);
#else
            uint g = sh_gauss[jj];
            vec4 a = sh_a[jj];
            vec4 b = sh_b[jj];
            [[unroll]] for (uint c = 0u; c < CHANNELS; c++) feat[c] = sh_feat[jj * CHANNELS + c];
#endif
            for (uint k = 0u; k < 8u; k++) part[k] = 0.0;
            for (uint c = 0u; c < CHANNELS; c++) part_f[c] = 0.0;
            // Unrolled: the per-pixel state stays in registers.
            [[unroll]] for (uint x = 0u; x < PIX; x++) pixel_grad(x, vec2(pixel_of(tile, row, x)) + 0.5, pos, a, b, feat);
            if (BY_ISECT) {
                uint at = (row * BATCH + jj) * GRAD;
                for (uint k = 0u; k < 8u; k++) sh_rows[at + k] = part[k];
                for (uint c = 0u; c < GRAD - 8u; c++) sh_rows[at + 8u + c] = c < CHANNELS ? part_f[min(c, CHANNELS - 1u)] : 0.0;
            } else {
#ifdef PIXEL_GRAD_ATOMICS
                add_parts(g, leader);
#endif
            }
        }
        if (BY_ISECT) {
            barrier();
            // Rows summed in row order: the same bits on every run.
            uint n = batch_end - batch_lo;
            for (uint q = row; q < n * GRAD; q += LANES) {
                uint jj = q / GRAD, k = q % GRAD;
                float s = 0.0;
                for (uint r = 0u; r < LANES; r++) s += sh_rows[(r * BATCH + jj) * GRAD + k];
#ifdef WIDE
                uint emit = texelFetch(emit_t, int(batch_lo + jj)).x;
#else
                uint emit = sh_emit[jj];
#endif
                pc.v_isect.v[emit * GRAD + k] = s;
            }
        }
        batch_end = batch_lo;
    }
}
