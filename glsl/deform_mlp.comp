#version 460
//! deform_mlp: one invocation finishes one Gaussian's network: its first-layer sum (triplane
//! half plus its dominant joint's pose half), GroupNorm and ReLU, the remaining hidden layers
//! and the linear output divided by 100 (zero where the dominant joint is 0): the canonical mean
//! offset. Weights come from uniform buffers indexed by loop counters only, so every invocation
//! reads the same address (the form GPUs broadcast); activations stay in registers (the width
//! is a specialization constant and the inner loops unroll). Unrolling the row loops too would
//! make lavapipe's offsets constant (its scalar-load path) but takes minutes to compile.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint HIDDEN = 128u;   // multiple of 4, at most 128
layout(constant_id = 1) const uint LAYERS = 3u;     // hidden layers, 1..4
const uint H4 = HIDDEN / 4u;
const uint ITEMS_PER_GROUP = 64u; // one Gaussian per invocation

// Hidden layers 1..3: W_l [H,H] row-major as vec4 (64 KiB at H = 128).
layout(set = 0, binding = 0, std140) uniform W1 { vec4 w[4096]; } w1;
layout(set = 0, binding = 1, std140) uniform W2 { vec4 w[4096]; } w2;
layout(set = 0, binding = 2, std140) uniform W3 { vec4 w[4096]; } w3;
// The rest, as vec4s: per hidden layer l: gamma (H4), beta (H4), bias (H4, unused for l = 0);
// then W_out (3 x H4) and b_out (one vec4).
const uint MISC_VEC4 = 1600u;
layout(set = 0, binding = 3, std140) uniform Misc { vec4 v[MISC_VEC4]; } misc;

layout(push_constant, scalar) uniform Push {
    F32In  h_tri;      // [N, H] f32 from deform_triplane
    F32In  h_pose;     // [22, H] f32 from deform_pose
    U32In  dominant;   // [N] u32 dominant joint in 0..21
    F32Buf offsets;    // out [N,3] f32
    uint n;
    uint _pad;
} pc;

vec4 weight(uint l, uint i) {
    return l == 1u ? w1.w[i] : (l == 2u ? w2.w[i] : w3.w[i]);
}

void group_norm_relu(inout vec4 x[H4], uint l) {
    const uint per = H4 / 4u; // vec4s per group (4 groups)
    [[unroll]] for (uint g = 0u; g < 4u; g++) {
        vec4 s = vec4(0.0);
        [[unroll]] for (uint k = 0u; k < per; k++) s += x[g * per + k];
        float mean = (s.x + s.y + s.z + s.w) / float(4u * per);
        vec4 q = vec4(0.0);
        [[unroll]] for (uint k = 0u; k < per; k++) { vec4 d = x[g * per + k] - mean; q += d * d; }
        float inv = inversesqrt((q.x + q.y + q.z + q.w) / float(4u * per) + 1e-5);
        [[unroll]] for (uint k = 0u; k < per; k++) {
            uint o = g * per + k;
            x[o] = max(vec4(0.0), (x[o] - mean) * inv * misc.v[3u * H4 * l + o] + misc.v[3u * H4 * l + H4 + o]);
        }
    }
}

void main() {
    uint i = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    uint dom = pc.dominant.v[i];
    vec4 x[H4];
    [[unroll]] for (uint k = 0u; k < H4; k++) {
        uint a = i * HIDDEN + 4u * k, b = dom * HIDDEN + 4u * k;
        x[k] = vec4(pc.h_tri.v[a], pc.h_tri.v[a + 1u], pc.h_tri.v[a + 2u], pc.h_tri.v[a + 3u])
             + vec4(pc.h_pose.v[b], pc.h_pose.v[b + 1u], pc.h_pose.v[b + 2u], pc.h_pose.v[b + 3u]);
    }
    group_norm_relu(x, 0u);
    [[unroll]] for (uint l = 1u; l < LAYERS; l++) {
        float y[HIDDEN];
        for (uint r = 0u; r < HIDDEN; r++) {
            vec4 acc = vec4(0.0);
            [[unroll]] for (uint k = 0u; k < H4; k++) acc += weight(l, r * H4 + k) * x[k];
            y[r] = acc.x + acc.y + acc.z + acc.w + misc.v[3u * H4 * l + 2u * H4 + r / 4u][r % 4u];
        }
        [[unroll]] for (uint k = 0u; k < H4; k++) x[k] = vec4(y[4u * k], y[4u * k + 1u], y[4u * k + 2u], y[4u * k + 3u]);
        group_norm_relu(x, l);
    }
    uint wo = 3u * H4 * LAYERS;
    float gate = dom > 0u ? 0.01 : 0.0;
    vec4 bo = misc.v[wo + 3u * H4];
    for (uint c = 0u; c < 3u; c++) {
        vec4 acc = vec4(0.0);
        [[unroll]] for (uint k = 0u; k < H4; k++) acc += misc.v[wo + c * H4 + k] * x[k];
        pc.offsets.v[3u * i + c] = (acc.x + acc.y + acc.z + acc.w + bo[c]) * gate;
    }
}
