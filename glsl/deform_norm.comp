#version 460
//! deform_norm: one invocation takes one Gaussian through one hidden layer's GroupNorm (4 groups,
//! affine, eps 1e-5) and ReLU: y = max(0, xhat gamma + beta) from the layer's pre-norm values z
//! (`deform_dense`'s output; with FIRST, z plus the first layer's pose half of the Gaussian's
//! dominant joint). With SAVE it also keeps what the backward needs (xhat and the groups'
//! sigma); with HEAD it applies the output layer instead of writing y: the canonical mean offset,
//! divided by 100, zero where the dominant joint is 0. gamma, beta and the output layer come from
//! `Misc` at offsets fixed by the specialization constants (the scalar path, as in
//! `deform_dense`); z, y and xhat are feature-major.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint HIDDEN = 128u;   // a multiple of 16, at most 128
layout(constant_id = 1) const uint LAYERS = 3u;     // hidden layers
layout(constant_id = 2) const uint LAYER = 0u;      // this one
layout(constant_id = 3) const uint FIRST = 0u;      // 1: add h_pose[dominant]
layout(constant_id = 4) const uint SAVE = 0u;       // 1: write xhat and sigma too
layout(constant_id = 5) const uint HEAD = 0u;       // 1: write the offsets instead of y
const uint H4 = HIDDEN / 4u;
const uint PER = H4 / 4u;                           // vec4s per group

// Per hidden layer l: gamma (H4), beta (H4); then W_out (3 x H4) and b_out (one vec4).
layout(set = 0, binding = 0, std140) uniform Misc { vec4 v[MISC_VEC4]; } misc;

layout(push_constant, scalar) uniform Push {
    F32In  z;          // [H, count] f32 pre-norm values
    F32In  h_pose;     // [22, H] f32 the first layer's pose half (FIRST)
    U32In  dominant;   // [N] u32
    F32Buf y;          // out [H, count] f32 (not with HEAD)
    F32Buf xhat;       // out [H, count] f32 (SAVE)
    F32Buf sigma;      // out [4, count] f32 (SAVE)
    F32Buf offsets;    // out [N,3] f32 (HEAD)
    uint first;        // Gaussian of item 0
    uint count;
} pc;

float sum4(vec4 v) { return v.x + v.y + v.z + v.w; }

void main() {
    uint b = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (b >= pc.count) return;
    uint n = pc.count, i = pc.first + b;
    uint dom = pc.dominant.v[i];
    vec4 x[H4];
    [[unroll]] for (uint k = 0u; k < H4; k++) {
        uint f = 4u * k;
        x[k] = vec4(pc.z.v[f * n + b], pc.z.v[(f + 1u) * n + b], pc.z.v[(f + 2u) * n + b], pc.z.v[(f + 3u) * n + b]);
        if (FIRST == 1u) {
            uint a = dom * HIDDEN + f;
            x[k] += vec4(pc.h_pose.v[a], pc.h_pose.v[a + 1u], pc.h_pose.v[a + 2u], pc.h_pose.v[a + 3u]);
        }
    }
    uint gb = 2u * H4 * LAYER;
    [[unroll]] for (uint g = 0u; g < 4u; g++) {
        vec4 s = vec4(0.0);
        [[unroll]] for (uint k = 0u; k < PER; k++) s += x[g * PER + k];
        float mean = sum4(s) / float(4u * PER);
        vec4 q = vec4(0.0);
        [[unroll]] for (uint k = 0u; k < PER; k++) { vec4 d = x[g * PER + k] - mean; q += d * d; }
        float sig = sqrt(sum4(q) / float(4u * PER) + 1e-5);
        if (SAVE == 1u) pc.sigma.v[g * n + b] = sig;
        [[unroll]] for (uint k = 0u; k < PER; k++) {
            uint o = g * PER + k;
            vec4 xh = (x[o] - mean) / sig;
            x[o] = max(vec4(0.0), xh * misc.v[gb + o] + misc.v[gb + H4 + o]);
            [[unroll]] for (uint j = 0u; j < 4u; j++) {
                uint at = (4u * o + j) * n + b;
                if (SAVE == 1u) pc.xhat.v[at] = xh[j];
                if (HEAD == 0u) pc.y.v[at] = x[o][j];
            }
        }
    }
    if (HEAD == 1u) {
        uint wo = 2u * H4 * LAYERS;
        float gate = dom > 0u ? 0.01 : 0.0;
        vec4 bo = misc.v[wo + 3u * H4];
        [[unroll]] for (uint c = 0u; c < 3u; c++) {
            vec4 acc = vec4(0.0);
            [[unroll]] for (uint k = 0u; k < H4; k++) acc += misc.v[wo + c * H4 + k] * x[k];
            pc.offsets.v[3u * i + c] = (sum4(acc) + bo[c]) * gate;
        }
    }
}
