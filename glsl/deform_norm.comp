#version 460
//! deform_norm: one invocation takes MR adjacent Gaussians (1, 2 with PAIRS, 4 with QUADS) through one
//! hidden layer's GroupNorm (4 groups, affine, eps 1e-5) and ReLU: y = max(0, xhat gamma + beta)
//! from the layer's pre-norm values z (`deform_dense`'s output; with FIRST, z plus the first
//! layer's pose half of the Gaussian's dominant joint). With SAVE it also keeps what the backward
//! needs with z: the groups' sigma and mean (`deform_norm_bwd` computes xhat again from them,
//! which costs less than storing it on lavapipe, where a store is a loop over the lanes); with
//! HEAD it applies the output layer instead of writing
//! y: the canonical mean offset, divided by 100, zero where the dominant joint is 0. gamma, beta
//! and the output layer come from `Misc` at offsets fixed by the specialization constants (the
//! scalar path, as in `deform_dense`); z, y and xhat are feature-major, so with PAIRS (an even
//! count) a feature of the two Gaussians is one 64-bit load or store (lavapipe loads and stores
//! per lane and component: half the memory operations).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint HIDDEN = 128u;   // a multiple of 16, at most 128
layout(constant_id = 1) const uint LAYERS = 3u;     // hidden layers
layout(constant_id = 2) const uint LAYER = 0u;      // this one
layout(constant_id = 3) const uint FIRST = 0u;      // 1: add h_pose[dominant]
layout(constant_id = 4) const uint SAVE = 0u;       // 1: write the groups' sigma and mean too
layout(constant_id = 5) const uint HEAD = 0u;       // 1: write the offsets instead of y
layout(constant_id = 6) const uint PAIRS = 0u;      // 1: two Gaussians per invocation (count even)
layout(constant_id = 7) const uint QUADS = 0u;      // 1: four (count a multiple of 4; common/deform_rows.glsl)
const uint MR = QUADS == 1u ? 4u : PAIRS + 1u;
const uint H4 = HIDDEN / 4u;
const uint PER = H4 / 4u;                           // vec4s per group

// Per hidden layer l: gamma (H4), beta (H4); then W_out (3 x H4) and b_out (one vec4).
layout(set = 0, binding = 0, std140) uniform Misc { vec4 v[MISC_VEC4]; } misc;

layout(push_constant, scalar) uniform Push {
    F32In  z;          // [H, count] f32 pre-norm values
    F32In  h_pose;     // [22, H] f32 the first layer's pose half (FIRST)
    U32In  dominant;   // [N] u32
    F32Buf y;          // out [H, count] f32 (not with HEAD)
    F32Buf stats;      // out [8, count] f32 (SAVE): the 4 groups' sigma, then their mean
    F32Buf offsets;    // out [N,3] f32 (HEAD)
    uint first;        // Gaussian of item 0
    uint count;
    uint64_t texels;   // TEXELS: the device address of the texel buffer's first float
} pc;

float sum4(vec4 v) { return v.x + v.y + v.z + v.w; }

#include "common/deform_rows.glsl"

void main() {
    uint b = (flat_workgroup() * 64u + gl_LocalInvocationID.x) * MR;
    if (b >= pc.count) return;
    uint dom[MR];
    [[unroll]] for (uint m = 0u; m < MR; m++) dom[m] = pc.dominant.v[pc.first + b + m];
    vec4 x[MR][H4];
    [[unroll]] for (uint k = 0u; k < H4; k++) {
        vec4 v[4];
        [[unroll]] for (uint j = 0u; j < 4u; j++) v[j] = load_f(uint64_t(pc.z), 4u * k + j, b);
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            x[m][k] = vec4(v[0][m], v[1][m], v[2][m], v[3][m]);
            if (FIRST == 1u) {
                uint a = dom[m] * HIDDEN + 4u * k;
                x[m][k] += h_pose4(a);
            }
        }
    }
    uint gb = 2u * H4 * LAYER;
    [[unroll]] for (uint g = 0u; g < 4u; g++) {
        float mean[MR], sig[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            vec4 s = vec4(0.0);
            [[unroll]] for (uint k = 0u; k < PER; k++) s += x[m][g * PER + k];
            mean[m] = sum4(s) / float(4u * PER);
            vec4 q = vec4(0.0);
            [[unroll]] for (uint k = 0u; k < PER; k++) { vec4 d = x[m][g * PER + k] - mean[m]; q += d * d; }
            sig[m] = sqrt(sum4(q) / float(4u * PER) + 1e-5);
        }
        if (SAVE == 1u) {
            store_f(uint64_t(pc.stats), g, b, items4(sig));
            store_f(uint64_t(pc.stats), 4u + g, b, items4(mean));
        }
        [[unroll]] for (uint k = 0u; k < PER; k++) {
            uint o = g * PER + k;
            vec4 xh[MR];
            [[unroll]] for (uint m = 0u; m < MR; m++) {
                xh[m] = (x[m][o] - mean[m]) / sig[m];
                x[m][o] = max(vec4(0.0), xh[m] * misc.v[gb + o] + misc.v[gb + H4 + o]);
            }
            if (HEAD == 0u) {
                [[unroll]] for (uint j = 0u; j < 4u; j++) {
                    float f[MR];
                    [[unroll]] for (uint m = 0u; m < MR; m++) f[m] = x[m][o][j];
                    store_f(uint64_t(pc.y), 4u * o + j, b, items4(f));
                }
            }
        }
    }
    if (HEAD == 1u) {
        uint wo = 2u * H4 * LAYERS;
        vec4 bo = misc.v[wo + 3u * H4];
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            float gate = dom[m] > 0u ? 0.01 : 0.0;
            [[unroll]] for (uint c = 0u; c < 3u; c++) {
                vec4 acc = vec4(0.0);
                [[unroll]] for (uint k = 0u; k < H4; k++) acc += misc.v[wo + c * H4 + k] * x[m][k];
                pc.offsets.v[3u * (pc.first + b + m) + c] = (sum4(acc) + bo[c]) * gate;
            }
        }
    }
}
