#version 460
//! rasterize_fwd: one workgroup renders one 16x16 tile, one invocation per column of eight
//! pixels (x, 8 r .. 8 r + 7). Batches of the tile's depth-sorted splats are staged in shared
//! memory; each pixel blends them front to back (conventions.md, "Blending") into every feature
//! channel, alpha and depth, and keeps its final transmittance and the count of list entries it
//! consumed for the backward pass. Eight pixels per invocation: one staged splat's loads (and
//! its x offset) serve eight evaluations, since llvmpipe pays every shared-memory load once per
//! lane (one pixel per invocation: 713 ms for `bench splat`, four: 382 ms, eight: 342 ms; at
//! sixteen channels 1231, 657 and 572 ms). The evaluations (pixel, list entry) are counted
//! into `stats[1]`. TEXELS (`rasterize_fwd_texels`, a CPU device's layout) reads each entry's
//! splat from texel buffers instead of shared memory, and the per-pixel work is branch-free
//! (`bench splat`'s raster 411-425 -> 120-129 ms on lavapipe 22.3); it has no barrier and no
//! shared memory, and culls by 8x8 block, the tests shared by a subgroup's lanes (see below):
//! 239 -> 148 ms on a slower machine. With BROADCAST (where broadcasts gather: Mesa 25, not
//! 22.3) a blended entry's splat and features come from the lane that tested it. With a tile
//! list (`tile_list`'s, a CPU device's) the workgroups take only the tiles that hold splats, the
//! other tiles' pixels filled with the background before.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_KHR_shader_subgroup_vote : require
#include "common/buffers.glsl"
#include "common/frame.glsl"

layout(local_size_x = 16, local_size_y = 2) in;
const uint ITEMS_PER_GROUP = TILE;   // one workgroup per 16x16 tile of pixels
const uint ITEMS_PER_GROUP_Y = TILE;
const uint PIX = 8u;                 // pixels per invocation, down a column
const uint LANES = 32u;              // invocations per workgroup
const uint BATCH = 256u;             // splats staged at a time
// Longest list the texel variant culls: its culled walk takes up to E + 2 E / S + 2 loop
// rounds for E entries and a subgroup of S lanes (4 or more on lavapipe): 45,000 at 29,999,
// within the 60,000 the host allows (and checks, from the rounds the kernel reports).
const uint CULL_MAX = 29999u;

// Feature channels per Gaussian (1..16), fixed per pipeline so the loops unroll.
layout(constant_id = 0) const uint CHANNELS = 3u;
// Floats per texel of `feat_t` (Texels::features: 1, 3 or 4; the CPU layouts').
layout(constant_id = 1) const uint FEAT_TEXEL = 1u;
// TEXELS: the blends take each entry's splat and features from the lane that tested it
// (subgroup broadcasts) instead of fetching them again (see the culled walk).
layout(constant_id = 2) const bool BROADCAST = false;
// TEXELS: a finished pixel's transmittance is kept negated instead of a flag a pixel, eight
// registers fewer of the state that spills (`bench splat`'s raster 43 -> 40 ms on Mesa 22.3.6,
// where the tests fetch; 4-5% slower on 25.0.7, which keeps the flags).
layout(constant_id = 3) const bool SIGNED_T = false;

layout(push_constant, scalar) uniform Push {
    FrameIn frame;             // Frame
    U32In  tile_ranges;         // [tiles, 2] u32 start, end into the sorted intersections
    U32In  gaussian_from_isect; // [count] u32
    Vec4In  splat2d;            // [N,2] vec4 from project_fwd
    F32In  features;            // [N,C] f32
    F32Buf out_features;        // out [H,W,C] f32
    F32Buf out_alpha;           // out [H,W] f32
    F32Buf out_depth;           // out [H,W] f32
    F32Buf out_transmittance;   // out [H,W] f32 final T
    U32Buf out_last;            // out [H,W] u32 entries of the tile list consumed
    U32Buf stats;               // [2] u32 longest tile list (atomic max), evaluations (atomic add); zeroed per frame
    F32In  background;          // [H,W,C] f32 per-pixel background, or 0 for the frame's
    U32In  tile_list;           // [tiles] u32 the tiles to take (tile_list's), or 0: all of them
} pc;

#ifdef TEXELS
// The inputs as texels (`rasterize_fwd_texels`, a CPU device's layout), read per list entry
// without staging: on lavapipe 22.3 a storage or shared-memory load at an index that is not a
// constant is a loop over the lanes that builds its vector through the stack (a stall per
// lane), most of this kernel's time; a texel fetch is one gather (a vec4 eight loads).
layout(set = 0, binding = 0) uniform utextureBuffer isect_t;   // gaussian_from_isect
layout(set = 0, binding = 1) uniform textureBuffer splat_t;    // splat2d as vec4s
layout(set = 0, binding = 2) uniform textureBuffer feat_t;     // features, FEAT_TEXEL floats a texel
uint load_gaussian(uint idx) { return texelFetch(isect_t, int(idx)).x; }
vec4 load_splat(uint at) { return texelFetch(splat_t, int(at)); }
#include "common/texel_features.glsl"
#include "common/splat_box.glsl"
#else
uint load_gaussian(uint idx) { return pc.gaussian_from_isect.v[idx]; }
vec4 load_splat(uint at) { return pc.splat2d.v[at]; }

// Features 4 c4 .. 4 c4 + 3 of Gaussian g (zero past CHANNELS), for the staging.
vec4 features4(uint g, uint c4) {
    vec4 f4 = vec4(0.0);
    [[unroll]] for (uint k = 0u; k < 4u; k++) {
        uint c = 4u * c4 + k;
        if (c < CHANNELS) f4[k] = pc.features.v[g * CHANNELS + c];
    }
    return f4;
}
#endif

#ifndef TEXELS
shared vec4 sh_a[BATCH];               // u, v, conic xx, conic xy
shared vec4 sh_b[BATCH];               // conic yy, opacity, z, _
// Features as vec4s: fewer (and wider) shared-memory reads in the inner loop.
const uint C4 = (CHANNELS + 3u) / 4u;
shared vec4 sh_feat[BATCH * C4];
shared uint sh_done;
shared uint sh_evals;
#endif

// Per pixel of this invocation's column; indexed only by unrolled loops, so it stays in
// registers (private to the invocation).
float T[PIX], depth[PIX];
float acc[PIX * CHANNELS];
uint last[PIX];
bool done[PIX];
uint live;       // pixels not done
uint evals;      // (pixel, entry) evaluations

#ifdef TEXELS
// Blends list entry `j` (Gaussian `g`, splat `a`, `b`) into the column at x centre `cx`, whose
// first row is `py0`, branch-free: llvmpipe runs a branch's body masked whether or not a lane
// takes it, so selects cost no more, and a per-entry atomic on a shared count of finished
// pixels was a loop over the lanes. (A pixel that does not blend adds 0 times the features:
// the same sums for finite features.)
void blend_entry(uint j, uint start, float feat[CHANNELS], vec4 a, vec4 b, float cx, uint py0) {
    float dx = a.x - cx;
    float px_term = -0.5 * a.z * dx * dx;
    evals += live;
    [[unroll]] for (uint k = 0u; k < PIX; k++) {
        float dy = a.y - (float(py0 + k) + 0.5);
        float power = px_term - 0.5 * b.x * dy * dy - a.w * dx * dy;
        float al = min(0.99, b.y * exp(clamp(power, -12.0, 0.0)));
        // With SIGNED_T a finished pixel holds its transmittance negated (see main), its state
        // T alone; else a flag a pixel.
        float t = T[k];
        bool reach = (SIGNED_T ? t > 0.0 : !done[k]) && power <= 0.0 && al >= 1.0 / 255.0;
        float tn = t * (1.0 - al);
        bool stop = reach && tn <= 1e-4;
        bool blend = reach && !stop;
        if (!SIGNED_T) done[k] = done[k] || stop;
        live -= stop ? 1u : 0u;
        float w = blend ? al * t : 0.0;
        [[unroll]] for (uint c = 0u; c < CHANNELS; c++) acc[k * CHANNELS + c] += w * feat[c];
        depth[k] += w * b.z;
        T[k] = blend ? tn : (SIGNED_T && stop ? -t : t);
        last[k] = blend ? j - start + 1u : last[k];
    }
}

// List entry `j`'s Gaussian and splat, and a float of its features (`feature_line`).
void fetch_entry(uint j, out uint g, out vec4 a, out vec4 b, out float f0) {
    g = load_gaussian(j);
    a = load_splat(2u * g);
    b = load_splat(2u * g + 1u);
    f0 = BROADCAST ? 0.0 : feature_line(g);
}

// Blends list entry `j` (Gaussian `g`), its splat and features fetched.
void blend_entry_fetched(uint j, uint start, uint g, float cx, uint py0) {
    float feat[CHANNELS];
    fetch_features(g, feat);
    blend_entry(j, start, feat, load_splat(2u * g), load_splat(2u * g + 1u), cx, py0);
}
#endif

void main() {
    Frame f = pc.frame.f;
    // With a tile list (tile_list's, the tiles that hold splats) workgroup x takes its x-th
    // tile; else workgroup (x, y) takes tile (x, y).
    uvec2 tile = gl_WorkGroupID.xy;
    if (uint64_t(pc.tile_list) != 0ul) {
        uint t = pc.tile_list.v[gl_WorkGroupID.x];
        tile = uvec2(t % f.tiles_x, t / f.tiles_x);
    }
    uint lid = gl_LocalInvocationIndex;
    uint px = tile.x * TILE + gl_LocalInvocationID.x;
    uint py0 = tile.y * TILE + gl_LocalInvocationID.y * PIX;
    float cx = float(px) + 0.5;
    uint tile_id = tile.y * f.tiles_x + tile.x;
    uint start = pc.tile_ranges.v[2u * tile_id];
    uint end = pc.tile_ranges.v[2u * tile_id + 1u];

    live = 0u;
    [[unroll]] for (uint k = 0u; k < PIX; k++) {
        T[k] = 1.0;
        depth[k] = 0.0;
        last[k] = 0u;
        done[k] = !(px < f.width && py0 + k < f.height);
        live += done[k] ? 0u : 1u;
#ifdef TEXELS
        if (SIGNED_T) T[k] = done[k] ? -1.0 : 1.0;
#endif
        [[unroll]] for (uint c = 0u; c < CHANNELS; c++) acc[k * CHANNELS + c] = 0.0;
    }
    evals = 0u;

    // The host checks this after the frame: software Vulkan caps an invocation's loop
    // iterations, which a long enough list would pass.
    if (lid == 0u) atomicMax(pc.stats.v[0], end - start);

#ifdef TEXELS
    // No barrier and no shared memory in this variant: llvmpipe runs a shader with barriers as
    // coroutines, and every value live across a barrier, here all of the per-pixel state,
    // then lives in the coroutine's frame in memory, loaded and stored around each use. With
    // no staging each invocation walks the list until its own pixels are done.
    // Culling: llvmpipe leaves a loop once no lane goes on (a branch it runs masked), so only
    // the entries that reach a box holding the subgroup's pixels (by the ellipse itself,
    // `splat_reaches_box`: the square of the splat's extent let 7% more evaluations through,
    // 13.2 -> 12.3 million) are blended, each in a round of an inner loop. The box is the
    // bounding box of the subgroup's pixel centres, the same for every lane whatever lanes
    // the driver groups (llvmpipe's subgroup is one SIMD vector of consecutive x: of 8 lanes
    // an 8x8 block, of 16 a 16x8 one). Any box that holds the pixels gives the same image;
    // about 60% of the entries miss it (the 167k cloud's evaluations 37.1 -> 13.2 million).
    vec2 block_lo, block_hi;
    subgroup_box(px, py0, PIX, block_lo, block_hi);
    uint rounds = 0u;    // this invocation's loop iterations, for the host's check
    if (end - start <= CULL_MAX) {
        // Each round of the outer loop tests one entry a lane, the next gl_SubgroupSize
        // entries (at most 32, one word of the ballot), then blends those that reach the box
        // in order. The tests' fetches (an isect and two splat texels an entry, most of the
        // walk when each lane tested every entry) are shared by the lanes: `bench splat`'s
        // raster 166 -> 148 ms. The outer loop's condition is the subgroup's, so that every
        // lane takes part in every ballot. A loop nested one level deeper (a loop over the
        // ballot's words) made every blend slower than the tests saved.
        uint step = min(gl_SubgroupSize, 32u);
        // Each round fetches the next round's entries before it blends its own, so that their
        // loads (by Gaussian: random reads over the projection, a cache miss each) overlap the
        // blends instead of stalling the next round's tests: `bench splat`'s raster 3.5%
        // faster on Mesa 22.3.6, 7% on 25.0.7 (a copy of the splats in list order instead,
        // written by `isect_gaussians`, cost more in its per-lane stores than it saved).
        // Without BROADCAST the fetch also takes a float of each entry's features, the first
        // touch of their cache line (by Gaussian, a miss: 19% of this kernel's samples on Mesa
        // 22.3.6 stalled in the blends' first feature fetch), so that the blends' fetches hit
        // (kept by `keep_loaded`): `bench train-step`'s forward raster 0.85 of its time while
        // the machine's neighbours were busy, 0.96 in a quiet phase, where misses cost less. With
        // BROADCAST the round's features are one gather at its start, and the same float
        // fetched a round ahead gained nothing (0.98 of the time, within the noise).
        uint g_next = 0u;
        vec4 al_next = vec4(0.0), bl_next = vec4(0.0);
        float f_next = 0.0;
        if (start < end) fetch_entry(min(start + gl_SubgroupInvocationID, end - 1u), g_next, al_next, bl_next, f_next);
        for (uint j0 = start; j0 < end; j0 += step) {
            rounds += 2u;   // this loop's round and the inner loop's last (leaving) one
            if (!subgroupAny(live > 0u)) break;
            uint j = j0 + gl_SubgroupInvocationID;
            uint gl = g_next;
            vec4 al = al_next, bl = bl_next;
            float fl = f_next;
            fetch_entry(min(j + step, end - 1u), g_next, al_next, bl_next, f_next);
            bool hit = gl_SubgroupInvocationID < step && j < end && splat_reaches_box(al, bl, block_lo, block_hi);
            uint m = keep_loaded(subgroupBallot(hit).x, fl);
            if (BROADCAST) {
                // Every lane fetches its own entry's features (one gather serves the subgroup),
                // and each blend takes the tested lane's values: a broadcast at a lane index
                // uniform in the subgroup (from the ballot) instead of four fetches of one
                // address by every lane.
                float featl[CHANNELS];
                fetch_features(gl, featl);
                while (m != 0u) {
                    rounds++;
                    uint lane = uint(findLSB(m));
                    m &= m - 1u;
                    float feat[CHANNELS];
                    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) feat[c] = subgroupBroadcast(featl[c], lane);
                    blend_entry(j0 + lane, start, feat, subgroupBroadcast(al, lane), subgroupBroadcast(bl, lane), cx, py0);
                }
            } else {
                while (m != 0u) {
                    rounds++;
                    uint jj = j0 + uint(findLSB(m));
                    m &= m - 1u;
                    blend_entry_fetched(jj, start, load_gaussian(jj), cx, py0);
                }
            }
        }
    } else {
        for (uint j = start; j < end && live > 0u; j++) {
            rounds++;
            blend_entry_fetched(j, start, load_gaussian(j), cx, py0);
        }
    }
    atomicAdd(pc.stats.v[1], evals);
    // The host checks the larger of this and the list's length.
    atomicMax(pc.stats.v[0], rounds);
#else
    if (lid == 0u) {
        sh_done = 0u;
        sh_evals = 0u;
    }
    barrier();
    atomicAdd(sh_done, PIX - live);
    for (uint batch = start; batch < end; batch += BATCH) {
        barrier();
        // Every invocation reads sh_done after the same barrier: the break is uniform.
        if (sh_done == TILE * TILE) break;
        [[unroll]] for (uint s = 0u; s < BATCH / LANES; s++) {
            uint slot = s * LANES + lid;
            uint idx = batch + slot;
            if (idx < end) {
                uint g = load_gaussian(idx);
                sh_a[slot] = load_splat(2u * g);
                sh_b[slot] = load_splat(2u * g + 1u);
                [[unroll]] for (uint c4 = 0u; c4 < C4; c4++) sh_feat[slot * C4 + c4] = features4(g, c4);
            }
        }
        barrier();
        if (live == 0u) continue;
        uint n = min(BATCH, end - batch);
        for (uint j = 0u; j < n; j++) {
            vec4 a = sh_a[j];
            vec4 b = sh_b[j];
            float dx = a.x - cx;
            float px_term = -0.5 * a.z * dx * dx;
            // Branch-free per pixel: llvmpipe runs a divergent branch with its lanes masked
            // and every assignment under a mask as a load, blend and store of the spilled
            // per-pixel state; selects cost one blend. Same operations, same results.
            bool any = false;
            uint stops = 0u;
            float alpha[PIX];
            [[unroll]] for (uint k = 0u; k < PIX; k++) {
                float dy = a.y - (float(py0 + k) + 0.5);
                float power = px_term - 0.5 * b.x * dy * dy - a.w * dx * dy;
                // exp clamped: nothing below e^-12 is blended (alpha < 1/255), and an underflow
                // would make denormals, slow on x86 CPUs (see rasterize_bwd).
                float al = min(0.99, b.y * exp(clamp(power, -12.0, 0.0)));
                evals += done[k] ? 0u : 1u;
                bool blend = !done[k] && power <= 0.0 && al >= 1.0 / 255.0;
                // A splat that would take the pixel's transmittance to 1e-4 or below ends it
                // and is not blended.
                bool stop = blend && T[k] * (1.0 - al) <= 1e-4;
                done[k] = done[k] || stop;
                stops += stop ? 1u : 0u;
                blend = blend && !stop;
                alpha[k] = blend ? al : 0.0;
                any = any || blend;
            }
            if (stops > 0u) {
                live -= stops;
                atomicAdd(sh_done, stops);
            }
            if (live == 0u) break;
            if (!any) continue;
            vec4 feat[C4];
            [[unroll]] for (uint c4 = 0u; c4 < C4; c4++) feat[c4] = sh_feat[j * C4 + c4];
            [[unroll]] for (uint k = 0u; k < PIX; k++) {
                bool blend = alpha[k] > 0.0;
                float w = alpha[k] * T[k];
                [[unroll]] for (uint c = 0u; c < CHANNELS; c++) acc[k * CHANNELS + c] = blend ? acc[k * CHANNELS + c] + w * feat[c / 4u][c % 4u] : acc[k * CHANNELS + c];
                depth[k] = blend ? depth[k] + w * b.z : depth[k];
                T[k] = blend ? T[k] * (1.0 - alpha[k]) : T[k];
                last[k] = blend ? batch + j - start + 1u : last[k];
            }
        }
    }
    atomicAdd(sh_evals, evals);
    barrier();
    if (lid == 0u) atomicAdd(pc.stats.v[1], sh_evals);
#endif
#ifdef TEXELS
    if (SIGNED_T) {
        [[unroll]] for (uint k = 0u; k < PIX; k++) T[k] = abs(T[k]);
    }
#endif
    bool per_pixel = uint64_t(pc.background) != 0ul;
    [[unroll]] for (uint k = 0u; k < PIX; k++) {
        uint py = py0 + k;
        if (px >= f.width || py >= f.height) continue;
        uint p = py * f.width + px;
        [[unroll]] for (uint c = 0u; c < CHANNELS; c++) {
            float bg = per_pixel ? pc.background.v[p * CHANNELS + c] : f.background[c];
            pc.out_features.v[p * CHANNELS + c] = acc[k * CHANNELS + c] + T[k] * bg;
        }
        pc.out_alpha.v[p] = 1.0 - T[k];
        pc.out_depth.v[p] = depth[k];
        pc.out_transmittance.v[p] = T[k];
        pc.out_last.v[p] = last[k];
    }
}
