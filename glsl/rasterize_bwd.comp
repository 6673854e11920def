#version 460
//! rasterize_bwd: one workgroup takes one 16x16 tile, one invocation per pixel row (two rows,
//! r and r + 8, in the `_wide` build for CPU devices). Batches of the tile's list are staged
//! in shared memory back to front (the wide build reads each entry from texel buffers instead,
//! and its per-pixel terms are branch-free: the 167k cloud's backward 489 -> 334-340 ms; its
//! atomic build has no barrier: 654 -> 526 ms on a slower machine); each invocation walks its pixels through every splat they
//! blended, rebuilding transmittance from the final one (saved by rasterize_fwd), and sums the
//! splat's gradient over them (uv, conic, effective opacity, depth, features). Default:
//! invocations reduce within the subgroup, one float atomic per value.
//! DETERMINISTIC: invocations' sums are added in a fixed order in shared memory and written
//! per intersection (emission index); accumulate_isects then sums each Gaussian's
//! intersections in order, so the result is bitwise reproducible.
//! On a CPU device the atomic mode takes `rasterize_bwd_blocks` (the forward's layout, culled
//! by 8x8 block: 27% faster than this kernel's wide build); the wide build serves the
//! deterministic mode there (its atomic branch is no longer taken: the host picks the blocks
//! kernel for that).
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/frame.glsl"
#include "common/atomic.glsl"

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
const uint PX = 16u * ROWS;         // pixels per invocation
const uint ITEMS_PER_GROUP = TILE;   // one workgroup per 16x16 tile of pixels
const uint ITEMS_PER_GROUP_Y = TILE;

layout(constant_id = 0) const uint CHANNELS = 3u;
layout(constant_id = 1) const bool DETERMINISTIC = false;
// Only the first GEOMETRY_CHANNELS channels' cotangents reach the geometry (uv, conic,
// opacity): the later ones are rendered with the geometry detached (the training render's
// auxiliary colours), so they only give their features' gradient.
layout(constant_id = 2) const uint GEOMETRY_CHANNELS = 16u;

// Gradient values per splat: uv (2), conic (3), opacity, z, one unused, then the features.
const uint GRAD = 8u + CHANNELS;
const uint BATCH = 16u;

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
} pc;

#ifdef WIDE
// The list's entries as texels, read per entry instead of staged in shared memory: on lavapipe
// 22.3 a shared or storage load at an index that is not a constant is a loop over the lanes
// that builds its vector through the stack (a stall per lane); a texel fetch is one gather.
layout(set = 0, binding = 0) uniform utextureBuffer isect_t;   // gaussian_from_isect
layout(set = 0, binding = 1) uniform utextureBuffer emit_t;    // emit_from_isect
layout(set = 0, binding = 2) uniform textureBuffer splat_t;    // splat2d as vec4s
layout(set = 0, binding = 3) uniform textureBuffer feat_t;     // features as floats (vec4s where CHANNELS % 4 == 0)
layout(set = 0, binding = 4) uniform utextureBuffer last_t;    // last
#include "common/texel_features.glsl"
#endif

// Barriers only where invocations share memory: the narrow layout's staging and the
// deterministic mode's rows. llvmpipe runs a shader with barriers as coroutines and keeps
// every value live across one, here all of the per-pixel state, in the coroutine's frame in
// memory, loaded and stored around each use; the wide atomic build has none.
const bool SHARED = DETERMINISTIC
#ifndef WIDE
    || true
#endif
    ;

shared vec4 sh_a[BATCH];
shared vec4 sh_b[BATCH];
shared float sh_feat[BATCH * CHANNELS];
shared uint sh_gauss[BATCH];
shared uint sh_emit[BATCH];
shared uint sh_max_last;
shared float sh_rows[DETERMINISTIC ? LANES * BATCH * GRAD : 1u];

// The pixel of the tile that invocation `lane` holds as its `x`-th: column x % 16 of row
// lane + LANES * (x / 16).
uvec2 pixel_of(uvec2 tile, uint lane, uint x) {
    return uvec2(tile.x * TILE + x % 16u, tile.y * TILE + lane + LANES * (x / 16u));
}

void main() {
    Frame f = pc.frame.f;
    uvec2 tile = gl_WorkGroupID.xy;
    uint row = gl_LocalInvocationID.x;
    uint tile_id = tile.y * f.tiles_x + tile.x;
    uint start = pc.tile_ranges.v[2u * tile_id];
    uint end = pc.tile_ranges.v[2u * tile_id + 1u];

    // Per pixel of this invocation: its state, walking back to front.
    float T[PX], T_final[PX], g_alpha[PX], g_depth[PX], behind_z[PX];
    float g_feat[PX * CHANNELS], behind[PX * CHANNELS];
    uint my_last[PX];
    uint row_max = 0u;
    [[unroll]] for (uint x = 0u; x < PX; x++) {
        uvec2 q = pixel_of(tile, row, x);
        uint px = q.x, py = q.y;
        bool inside = px < f.width && py < f.height;
        uint p = py * f.width + px;
        T_final[x] = inside ? pc.transmittance.v[p] : 1.0;
        T[x] = T_final[x];
        my_last[x] = inside ? pc.last.v[p] : 0u;
        g_alpha[x] = inside ? pc.v_out_alpha.v[p] : 0.0;
        g_depth[x] = inside ? pc.v_out_depth.v[p] : 0.0;
        behind_z[x] = 0.0;
        for (uint c = 0u; c < CHANNELS; c++) {
            g_feat[x * CHANNELS + c] = inside ? pc.v_out_features.v[p * CHANNELS + c] : 0.0;
            // What lies behind every splat starts as the background seen through them all.
            float bg = inside && uint64_t(pc.background) != 0ul ? pc.background.v[p * CHANNELS + c] : f.background[c];
            behind[x * CHANNELS + c] = T_final[x] * bg;
        }
        row_max = max(row_max, my_last[x]);
    }
    uint tile_max = 0u;
    if (SHARED) {
        if (row == 0u) sh_max_last = 0u;
        barrier();
        atomicMax(sh_max_last, row_max);
        barrier();
        tile_max = sh_max_last;
    } else {
#ifdef WIDE
        // Every invocation reads the whole tile's counts (256 texel fetches) instead of
        // meeting the others at a barrier: all of them walk the same entries, which their
        // subgroup sums need.
        uint rows = min(TILE, f.height - tile.y * TILE), cols = min(TILE, f.width - tile.x * TILE);
        for (uint i = 0u; i < rows * cols; i++) {
            uint p = (tile.y * TILE + i / cols) * f.width + tile.x * TILE + i % cols;
            tile_max = max(tile_max, texelFetch(last_t, int(p)).x);
        }
#endif
    }
    uint stop = start + tile_max;
    // The invocation that adds its subgroup's sums, chosen once: every invocation of the
    // subgroup walks every entry (a subgroupElect per value was a loop over the lanes each).
    bool leader = subgroupElect();

    for (uint batch_end = stop; batch_end > start; ) {
        uint batch_lo = batch_end - min(BATCH, batch_end - start);
        if (SHARED) barrier();
#ifndef WIDE
        for (uint j_load = batch_lo + row; j_load < batch_end; j_load += LANES) {
            uint slot = j_load - batch_lo;
            uint g = pc.gaussian_from_isect.v[j_load];
            sh_gauss[slot] = g;
            sh_emit[slot] = DETERMINISTIC ? pc.emit_from_isect.v[j_load] : 0u;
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
            float part[8];      // uv, conic, opacity, z, unused
            float part_f[CHANNELS];
            for (uint k = 0u; k < 8u; k++) part[k] = 0.0;
            for (uint c = 0u; c < CHANNELS; c++) part_f[c] = 0.0;
            // Unrolled: the per-pixel state stays in registers (indexing it with a loop
            // variable would put it in scratch memory, a loop over lanes per access on lavapipe).
            // The pixel's terms with selects, not branches, in the wide (CPU) layout: llvmpipe
            // runs a divergent branch with its lanes masked, every assignment under a mask a
            // load, blend and store of the spilled per-pixel state. A GPU skips instead.
            [[unroll]] for (uint x = 0u; x < PX; x++) {
#ifndef WIDE
                if (pos >= my_last[x]) continue;
#endif
                vec2 d = a.xy - (vec2(pixel_of(tile, row, x)) + 0.5);
                float power = -0.5 * (a.z * d.x * d.x + b.x * d.y * d.y) - a.w * d.x * d.y;
                // Clamped: no pixel below e^-12 is blended (alpha < 1/255 for any opacity), and
                // lanes masked off still compute, so an underflowing exp() would make denormals
                // (microcode assists on x86 CPUs where the driver keeps them; benches/README,
                // session 8).
                float G = exp(clamp(power, -12.0, 0.0));
                float raw = b.y * G;
                float alpha = min(0.99, raw);
                bool use = pos < my_last[x] && power <= 0.0 && alpha >= 1.0 / 255.0;
#ifndef WIDE
                if (!use) continue;
#endif
                float ra = use ? 1.0 / (1.0 - alpha) : 1.0;
                T[x] = use ? T[x] * ra : T[x];
                float w = alpha * T[x];
                float v_alpha = 0.0;
                [[unroll]] for (uint c = 0u; c < CHANNELS; c++) {
                    float fc = feat[c];
                    float gc = g_feat[x * CHANNELS + c];
                    part_f[c] = use ? part_f[c] + w * gc : part_f[c];
                    if (c < GEOMETRY_CHANNELS) {
                        v_alpha += gc * (T[x] * fc - behind[x * CHANNELS + c] * ra);
                        behind[x * CHANNELS + c] = use ? behind[x * CHANNELS + c] + w * fc : behind[x * CHANNELS + c];
                    }
                }
                v_alpha += g_alpha[x] * T_final[x] * ra;
                v_alpha += g_depth[x] * (T[x] * b.z - behind_z[x] * ra);
                part[6] = use ? part[6] + w * g_depth[x] : part[6];
                behind_z[x] = use ? behind_z[x] + w * b.z : behind_z[x];
                bool geo = use && raw < 0.99;
                float v_power = v_alpha * b.y * G;
                part[5] = geo ? part[5] + v_alpha * G : part[5];
                part[2] = geo ? part[2] + v_power * -0.5 * d.x * d.x : part[2];
                part[3] = geo ? part[3] + v_power * -d.x * d.y : part[3];
                part[4] = geo ? part[4] + v_power * -0.5 * d.y * d.y : part[4];
                part[0] = geo ? part[0] + v_power * -(a.z * d.x + a.w * d.y) : part[0];
                part[1] = geo ? part[1] + v_power * -(b.x * d.y + a.w * d.x) : part[1];
            }
            if (DETERMINISTIC) {
                uint at = (row * BATCH + jj) * GRAD;
                for (uint k = 0u; k < 8u; k++) sh_rows[at + k] = part[k];
                for (uint c = 0u; c < CHANNELS; c++) sh_rows[at + 8u + c] = part_f[c];
            } else {
                for (uint k = 0u; k < 7u; k++) {
                    float s = subgroupAdd(part[k]);
                    if (leader && s != 0.0) atomic_add_f32(pc.v_splat, g * GRAD + k, s);
                }
                for (uint c = 0u; c < CHANNELS; c++) {
                    float s = subgroupAdd(part_f[c]);
                    if (leader && s != 0.0) atomic_add_f32(pc.v_splat, g * GRAD + 8u + c, s);
                }
            }
        }
        if (DETERMINISTIC) {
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
