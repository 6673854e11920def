#version 460
//! deform_norm_bwd: one invocation takes MR adjacent Gaussians of a batch (1, 2 with PAIRS, 4 with QUADS)
//! back through one hidden layer's ReLU and GroupNorm: xhat and y's sign again from the pre-norm
//! values z (with FIRST, plus the pose half of the dominant joint) and the groups' sigma and mean
//! that `deform_norm` with SAVE kept, by the forward's own expressions, so the ReLU's mask is
//! the forward's. From the gradient dy of the layer's output (with TOP, from the offsets'
//! cotangent through the output layer, x 0.01 and zero where the dominant joint is 0, keeping
//! that cotangent for the output layer's weight gradient) it writes d = dy [y > 0] (beta's
//! gradient rows), d xhat (gamma's) and the pre-norm gradient dz over z, for `deform_dense`
//! (W^T dz) and the weight reductions. With PAIRS (an even count) a feature of the two
//! Gaussians is one 64-bit load or store, as in `deform_norm`; with QUADS (a count that is a
//! multiple of 4) four Gaussians', one vec4 texel fetch in the `_texels` variant. With ROUNDS (a CPU device's
//! layout) an invocation takes ROUNDS rounds of MR Gaussians and, instead of storing d and
//! d xhat, sums them and dz over its rounds into its slot of `sums_gb` and `sums_bias`, which
//! `deform_bwd_sum` adds in slot order: gamma's, beta's and the bias's gradients without the
//! 256 stores a Gaussian and the reductions' passes over them.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint HIDDEN = 128u;
layout(constant_id = 1) const uint LAYERS = 3u;
layout(constant_id = 2) const uint LAYER = 0u;
layout(constant_id = 3) const uint TOP = 0u;        // 1: dy from g_offset through the output layer
layout(constant_id = 4) const uint PAIRS = 0u;      // 1: two Gaussians per invocation (count even)
layout(constant_id = 5) const uint FIRST = 0u;      // 1: z plus h_pose[dominant] (layer 0)
// 0: one round of MR items an invocation, d and d xhat stored for the weight reductions.
// n: n rounds, their d xhat, d and dz summed into the invocation's slot of the sums instead (a
// CPU device's layout: llvmpipe stores lane by lane, and the sums stay on its stack).
layout(constant_id = 6) const uint ROUNDS = 0u;
// 1: four Gaussians per invocation (count a multiple of 4; with TEXELS the texels are vec4s,
// four Gaussians' feature one fetch, where PAIRS fetched two floats for two).
layout(constant_id = 7) const uint QUADS = 0u;
const uint MR = QUADS == 1u ? 4u : PAIRS + 1u;
const uint H4 = HIDDEN / 4u;
const uint PER = H4 / 4u;

layout(set = 0, binding = 0, std140) uniform Misc { vec4 v[MISC_VEC4]; } misc;

layout(push_constant, scalar) uniform Push {
    F32In  dy;         // [H, count] f32 the output's gradient (not with TOP)
    F32In  g_offset;   // [N,3] f32 the offsets' cotangent (TOP)
    U32In  dominant;   // [N] u32 (TOP, FIRST)
    F32In  h_pose;     // [22, H] f32 the first layer's pose half (FIRST)
    F32In  stats;      // [8, count] f32 from deform_norm: the groups' sigma, then their mean
    F32Buf z;          // [H, count] f32 in: the pre-norm values, out: their gradient dz
    F32Buf gx;         // out [H, count] f32 d xhat
    F32Buf d;          // out [H, count] f32
    F32Buf dout;       // out [3, count] f32 the output layer's cotangent (TOP)
    F32Buf sums_gb;    // out [slots, 2, H] f32 (ROUNDS): each slot's sums of d xhat and of d
    F32Buf sums_bias;  // out [slots, H] f32 (ROUNDS): each slot's sum of dz
    uint first;
    uint count;
    uint64_t texels;   // TEXELS: the device address of the texel buffer's first float
} pc;

float sum4(vec4 v) { return v.x + v.y + v.z + v.w; }

// The invocation's sums over its rounds (ROUNDS): gamma's, beta's and the pre-norm bias's
// gradients, per feature.
vec4 acc_g[H4], acc_b[H4], acc_z[H4];

#include "common/deform_rows.glsl"

// Features 4k..4k+3 of the items as one vec4 per item.
void load4(uint64_t a, uint k, uint b, out vec4 v[MR]) {
    vec4 p[4];
    [[unroll]] for (uint j = 0u; j < 4u; j++) p[j] = load_f(a, 4u * k + j, b);
    [[unroll]] for (uint m = 0u; m < MR; m++) v[m] = vec4(p[0][m], p[1][m], p[2][m], p[3][m]);
}
void store4(uint64_t a, uint k, uint b, vec4 v[MR]) {
    [[unroll]] for (uint j = 0u; j < 4u; j++) {
        float f[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) f[m] = v[m][j];
        store_f(a, 4u * k + j, b, items4(f));
    }
}

// The MR items from b: d, d xhat and dz (d and d xhat stored, or with ROUNDS added to the
// invocation's sums). Not `live` (a round past the batch, at a clamped b): dy is zero, so every
// sum gets zeros, and nothing is stored; the lanes never diverge around the sums (writes in a
// divergent loop are masked blends on llvmpipe).
void round_at(uint b, bool live) {
    vec4 dy[H4][MR];
    if (TOP == 1u) {
        uint wo = 2u * H4 * LAYERS;
        vec3 g[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            uint i = pc.first + b + m;
            float gate = pc.dominant.v[i] > 0u ? 0.01 : 0.0;
            g[m] = (live ? gate : 0.0) * vec3(pc.g_offset.v[3u * i], pc.g_offset.v[3u * i + 1u], pc.g_offset.v[3u * i + 2u]);
        }
        if (live) {
            [[unroll]] for (uint c = 0u; c < 3u; c++) {
                float f[MR];
                [[unroll]] for (uint m = 0u; m < MR; m++) f[m] = g[m][c];
                store_f(uint64_t(pc.dout), c, b, items4(f));
            }
        }
        [[unroll]] for (uint k = 0u; k < H4; k++) {
            [[unroll]] for (uint m = 0u; m < MR; m++) dy[k][m] = misc.v[wo + k] * g[m].x + misc.v[wo + H4 + k] * g[m].y + misc.v[wo + 2u * H4 + k] * g[m].z;
        }
    } else {
        [[unroll]] for (uint k = 0u; k < H4; k++) {
            load4(uint64_t(pc.dy), k, b, dy[k]);
            [[unroll]] for (uint m = 0u; m < MR; m++) dy[k][m] = live ? dy[k][m] : vec4(0.0);
        }
    }
    uint dom[MR];
    [[unroll]] for (uint m = 0u; m < MR; m++) dom[m] = FIRST == 1u ? pc.dominant.v[pc.first + b + m] : 0u;
    uint gb = 2u * H4 * LAYER;
    [[unroll]] for (uint g = 0u; g < 4u; g++) {
        vec4 sig = load_f(uint64_t(pc.stats), g, b), mu = load_f(uint64_t(pc.stats), 4u + g, b);
        vec4 m1[MR], m2[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) { m1[m] = vec4(0.0); m2[m] = vec4(0.0); }
        vec4 xh[PER][MR];
        [[unroll]] for (uint k = 0u; k < PER; k++) {
            uint o = g * PER + k;
            vec4 zv[MR], dd[MR], dx[MR];
            load4(uint64_t(pc.z), o, b, zv);
            [[unroll]] for (uint m = 0u; m < MR; m++) {
                if (FIRST == 1u) {
                    uint a = dom[m] * HIDDEN + 4u * o;
                    zv[m] += h_pose4(a);
                }
                // deform_norm's xhat and pre-ReLU value, by its expressions.
                xh[k][m] = (zv[m] - mu[m]) / sig[m];
                vec4 pre = xh[k][m] * misc.v[gb + o] + misc.v[gb + H4 + o];
                dd[m] = mix(vec4(0.0), dy[o][m], greaterThan(pre, vec4(0.0)));
                dx[m] = dd[m] * xh[k][m];
                if (ROUNDS > 0u) { acc_g[o] += dx[m]; acc_b[o] += dd[m]; }
                vec4 dh = dd[m] * misc.v[gb + o];
                m1[m] += dh;
                m2[m] += dh * xh[k][m];
                dy[o][m] = dh;
            }
            if (ROUNDS == 0u) {
                store4(uint64_t(pc.d), o, b, dd);
                store4(uint64_t(pc.gx), o, b, dx);
            }
        }
        [[unroll]] for (uint k = 0u; k < PER; k++) {
            uint o = g * PER + k;
            vec4 dzv[MR];
            [[unroll]] for (uint m = 0u; m < MR; m++) {
                float mean1 = sum4(m1[m]) / float(4u * PER), mean2 = sum4(m2[m]) / float(4u * PER);
                dzv[m] = (dy[o][m] - mean1 - xh[k][m] * mean2) / sig[m];
                if (ROUNDS > 0u) acc_z[o] += dzv[m];
            }
            if (live) store4(uint64_t(pc.z), o, b, dzv);
        }
    }
}

void main() {
    uint slot = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (ROUNDS == 0u) {
        uint b = slot * MR;
        if (b < pc.count) round_at(b, true);
        return;
    }
    [[unroll]] for (uint k = 0u; k < H4; k++) { acc_g[k] = vec4(0.0); acc_b[k] = vec4(0.0); acc_z[k] = vec4(0.0); }
    // Round t takes the workgroup's t-th 64 MR items, lanes side by side as without ROUNDS.
    for (uint t = 0u; t < ROUNDS; t++) {
        uint b = ((flat_workgroup() * ROUNDS + t) * 64u + gl_LocalInvocationID.x) * MR;
        round_at(min(b, pc.count - MR), b < pc.count);
    }
    // Every slot is written (zeros past the batch), two features a store.
    [[unroll]] for (uint k = 0u; k < H4; k++) {
        [[unroll]] for (uint j = 0u; j < 4u; j += 2u) {
            uint f = 4u * k + j;
            store_pair(uint64_t(pc.sums_gb), 2u * slot * HIDDEN + f, vec2(acc_g[k][j], acc_g[k][j + 1u]));
            store_pair(uint64_t(pc.sums_gb), (2u * slot + 1u) * HIDDEN + f, vec2(acc_b[k][j], acc_b[k][j + 1u]));
            store_pair(uint64_t(pc.sums_bias), slot * HIDDEN + f, vec2(acc_z[k][j], acc_z[k][j + 1u]));
        }
    }
}
