#version 460
//! deform_bwd_reduce: one invocation sums MR rows of one outer-product reduction over one chunk
//! of CHUNK Gaussians of a batch, for every column: P[chunk, r, c] = sum over the chunk's
//! Gaussians b of A(r, b) B(c, b), where A and B are feature ranges of the backward's
//! feature-major arrays (`record_backward`'s layout), or B is ones (a feature sum) or the one-hot
//! of the Gaussian's dominant joint (a per-joint sum). A weight gradient is such a sum
//! (dz_l y_{l-1}^T). As in `deform_dense`, the invocation's MR x CHUNK values of A are loaded once
//! and stay in registers (constant-indexed), and each B value, the same for every lane of the
//! workgroup, serves MR multiply-adds. `deform_bwd_sum` adds the chunks in a fixed order, so the
//! result does not depend on scheduling.
//!
//! With TILES (`deform_bwd_reduce_tiles`, a CPU device's layout, modes 0 and 1): one invocation
//! sums a tile of RT rows x CT columns over its own chunk instead, a Gaussian at a time: RT
//! values of A and CT of B, each lane its own, read from a texel buffer (a gather of eight lanes
//! on lavapipe 22.3; with STORAGE, `deform_bwd_reduce_tiles_storage`, by storage loads), then
//! RT CT multiply-adds on accumulators that stay in the first-level cache (A's 16 x 256 values
//! per lane above do not: 128 KiB per eight lanes). The eight lanes of a
//! workgroup take the Gaussians of eight chunks in turn, so one gather reads one cache line.
//! Four of its Gaussians a step, so that each accumulator is loaded and stored once per four
//! multiply-adds (llvmpipe spills the 512 of them to the stack); with VEC4 (a count that is a
//! multiple of 4) the four are consecutive and each row's come in one vec4 texel.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 8) in;  // TILES: the eight chunks of a group

const uint CHUNK = 256u;
const uint C4 = CHUNK / 4u;
// 0: B is features b_off.., 1: ones (b_n = 1), 2: one-hot of the dominant joint (b_n = 22).
layout(constant_id = 0) const uint MODE = 0u;
layout(constant_id = 1) const uint MR = 16u;        // rows of A per invocation, 1..16 (the one-hot mode's sums hold 16 x 22)
layout(constant_id = 2) const uint RT = 16u;        // TILES: a tile's rows, 1..16
layout(constant_id = 3) const uint CT = 32u;        // TILES: a tile's columns, 1..32
// TILES, texels: 1: rows_t is a vec4 view and each lane takes four consecutive Gaussians a step
// (the count a multiple of 4): a quarter of the fetches, each costing about what a float's does.
layout(constant_id = 4) const uint VEC4 = 0u;
// TILES: Gaussians a lane's chunk, an eighth of a backward batch (`BWD_BATCH` / 8): a
// batch's chunk sums are then 8 instead of 32, and `deform_bwd_sum`'s pass over them took 0.75 of
// its time on Mesa 25.0.7 (0.92 on 22.3.6, whose texel sum cost less).
const uint TCHUNK = 1024u;

layout(push_constant, scalar) uniform Push {
    F32In  rows;        // [row_len, B] f32 the batch's feature-major arrays
    U32In  dominant;    // [N] u32 (one-hot mode)
    F32Buf partial;     // out [chunks, a_n, b_n] f32
    uint first;         // the batch's first Gaussian (one-hot mode)
    uint count;         // B
    uint a_off;
    uint a_n;
    uint b_off;
    uint b_n;
} pc;

// B = the one-hot of the dominant joint: a plain loop over the chunk (per-joint sums in a local
// array: 22 MR floats).
void sums(uint chunk, uint r0, uint b0) {
    uint end = min(pc.count, b0 + CHUNK);
    float acc[16u * 22u];
    for (uint e = 0u; e < MR * 22u; e++) acc[e] = 0.0;
    for (uint b = b0; b < end; b++) {
        uint c = pc.dominant.v[pc.first + b];
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            uint r = min(r0 + m, pc.a_n - 1u);
            acc[c * MR + m] += pc.rows.v[(pc.a_off + r) * pc.count + b];
        }
    }
    for (uint c = 0u; c < pc.b_n; c++) {
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            if (r0 + m < pc.a_n) pc.partial.v[(chunk * pc.a_n + r0 + m) * pc.b_n + c] = acc[c * MR + m];
        }
    }
}

#ifdef TILES
#ifdef STORAGE
// `deform_bwd_reduce_tiles_storage`: where storage loads gather (Mesa 25) and the count is not a
// multiple of 4, a float texel fetch is a call of a helper function each: 410-469 -> 303-307 ms
// for the 152k backward's reductions. A vec4 fetch (VEC4) pays there too: one call for four.
float load_row(int at) { return pc.rows.v[at]; }
vec4 load_row4(int at) { return vec4(pc.rows.v[at], pc.rows.v[at + 1], pc.rows.v[at + 2], pc.rows.v[at + 3]); }
#else
// The same rows as pc.rows, read as texels: on lavapipe 22.3 a texel fetch of eight lanes is
// one gather, a storage load a loop over the lanes (one load each).
layout(set = 0, binding = 0) uniform textureBuffer rows_t;  // [row_len, B] f32
float load_row(int at) { return texelFetch(rows_t, at).x; }
vec4 load_row4(int at) { return texelFetch(rows_t, at / 4); }  // VEC4: at a multiple of 4
#endif

void main() {
    // Workgroup (tile row, tile column, group of eight chunks); lane l takes Gaussians l, l + 8,
    // ... of the group's 8 CHUNK and writes chunk 8 group + l. Rows and columns past the tile's
    // end read the last one and write nothing.
    uint tr = (pc.a_n + RT - 1u) / RT, tc = (pc.b_n + CT - 1u) / CT;
    uint wg = flat_workgroup(), r0 = RT * (wg % tr), c0 = CT * (wg / tr % tc), group = wg / (tr * tc);
    uint lane = gl_LocalInvocationID.x, chunk = 8u * group + lane, n = pc.count;
    uint end = min(n, (group + 1u) * 8u * TCHUNK);
    int a_at[RT], b_at[CT];
    [[unroll]] for (uint r = 0u; r < RT; r++) a_at[r] = int((pc.a_off + min(r0 + r, pc.a_n - 1u)) * n);
    [[unroll]] for (uint c = 0u; c < CT; c++) b_at[c] = int((pc.b_off + min(c0 + c, pc.b_n - 1u)) * n);
    float acc[RT][CT];
    [[unroll]] for (uint r = 0u; r < RT; r++) [[unroll]] for (uint c = 0u; c < CT; c++) acc[r][c] = 0.0;
    // Four Gaussians a step: llvmpipe keeps the RT x CT accumulators on the stack, so each is
    // loaded and stored once for four multiply-adds (a store per multiply-add bounded the loop).
    // With VEC4, lane l takes Gaussians 4l .. 4l + 3, 32 + 4l .. of the group instead, one
    // vec4 a row; with the count a multiple of 4, so is `end`, a step is all inside or all
    // past it, and the single Gaussians' loop below has nothing left.
    uint b = group * 8u * TCHUNK + (VEC4 == 1u ? 4u * lane : lane);
    for (; b + (VEC4 == 1u ? 3u : 24u) < end; b += 32u) {
        float av[4][RT], bv[4][CT];
        if (VEC4 == 1u) {
            [[unroll]] for (uint r = 0u; r < RT; r++) {
                vec4 t = load_row4(a_at[r] + int(b));
                [[unroll]] for (uint j = 0u; j < 4u; j++) av[j][r] = t[j];
            }
            [[unroll]] for (uint c = 0u; c < CT; c++) {
                vec4 t = MODE == 0u ? load_row4(b_at[c] + int(b)) : vec4(1.0);
                [[unroll]] for (uint j = 0u; j < 4u; j++) bv[j][c] = t[j];
            }
        } else {
            [[unroll]] for (uint j = 0u; j < 4u; j++) {
                [[unroll]] for (uint r = 0u; r < RT; r++) av[j][r] = load_row(a_at[r] + int(b + 8u * j));
                [[unroll]] for (uint c = 0u; c < CT; c++) bv[j][c] = MODE == 0u ? load_row(b_at[c] + int(b + 8u * j)) : 1.0;
            }
        }
        [[unroll]] for (uint r = 0u; r < RT; r++) {
            [[unroll]] for (uint c = 0u; c < CT; c++) {
                float a = acc[r][c];
                [[unroll]] for (uint j = 0u; j < 4u; j++) a = fma(av[j][r], bv[j][c], a);
                acc[r][c] = a;
            }
        }
    }
    for (; b < end; b += 8u) {
        float av[RT], bv[CT];
        [[unroll]] for (uint r = 0u; r < RT; r++) av[r] = load_row(a_at[r] + int(b));
        [[unroll]] for (uint c = 0u; c < CT; c++) bv[c] = MODE == 0u ? load_row(b_at[c] + int(b)) : 1.0;
        [[unroll]] for (uint r = 0u; r < RT; r++) {
            [[unroll]] for (uint c = 0u; c < CT; c++) acc[r][c] = fma(av[r], bv[c], acc[r][c]);
        }
    }
    [[unroll]] for (uint r = 0u; r < RT; r++) {
        [[unroll]] for (uint c = 0u; c < CT; c++) {
            if (r0 + r < pc.a_n && c0 + c < pc.b_n) pc.partial.v[(chunk * pc.a_n + r0 + r) * pc.b_n + c0 + c] = acc[r][c];
        }
    }
}
#else
void main() {
    // A workgroup takes one chunk and eight row groups: B's addresses are the same for every
    // lane (they depend on the workgroup and loop counters only; 3x faster on lavapipe than a
    // chunk per lane). Lanes past the rows read the last row and write nothing.
    uint groups = (pc.a_n + MR - 1u) / MR, blocks = (groups + 7u) / 8u;
    uint wg = flat_workgroup(), chunk = wg / blocks;
    uint r0 = MR * ((wg % blocks) * 8u + gl_LocalInvocationID.x), b0 = chunk * CHUNK;
    if (MODE == 2u) {
        sums(chunk, r0, b0);
        return;
    }
    // Past the batch's end the Gaussian index is clamped (the load stays in bounds) and A is 0.
    uint last = pc.count - 1u;
    vec4 a[MR][C4];
    [[unroll]] for (uint m = 0u; m < MR; m++) {
        uint base = (pc.a_off + min(r0 + m, pc.a_n - 1u)) * pc.count;
        [[unroll]] for (uint k = 0u; k < C4; k++) {
            uvec4 b = uvec4(b0 + 4u * k) + uvec4(0u, 1u, 2u, 3u);
            uvec4 q = min(b, uvec4(last)) + base;
            vec4 v = vec4(pc.rows.v[q.x], pc.rows.v[q.y], pc.rows.v[q.z], pc.rows.v[q.w]);
            a[m][k] = mix(vec4(0.0), v, lessThanEqual(b, uvec4(last)));
        }
    }
    for (uint c = 0u; c < pc.b_n; c++) {
        vec4 acc[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] = vec4(0.0);
        uint base = (pc.b_off + c) * pc.count;
        [[unroll]] for (uint k = 0u; k < C4; k++) {
            uint b = b0 + 4u * k;
            vec4 bv = vec4(1.0);
            if (MODE == 0u) bv = vec4(pc.rows.v[base + min(b, last)], pc.rows.v[base + min(b + 1u, last)], pc.rows.v[base + min(b + 2u, last)], pc.rows.v[base + min(b + 3u, last)]);
            [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] += bv * a[m][k];
        }
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            if (r0 + m < pc.a_n) pc.partial.v[(chunk * pc.a_n + r0 + m) * pc.b_n + c] = acc[m].x + acc[m].y + acc[m].z + acc[m].w;
        }
    }
}
#endif
