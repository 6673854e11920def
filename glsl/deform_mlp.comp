#version 460
//! deform_mlp: one invocation finishes one Gaussian's network: its first-layer sum (triplane
//! half plus its dominant joint's pose half), then GroupNorm and ReLU, the remaining hidden
//! layers fused with their weights staged in shared memory 32 rows at a time, and the linear
//! output divided by 100 (zero where the dominant joint is 0): the canonical mean offset.
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32Buf h_tri;      // [N, H] f32 from deform_triplane
    F32Buf h_pose;     // [22, H] f32 from deform_pose
    U32Buf dominant;   // [N] u32 dominant joint in 0..21
    F32Buf net;        // packed parameters (common/deform.glsl)
    F32Buf offsets;    // out [N,3] f32
    uint n;
    uint hidden;       // H (multiple of 4, at most 128)
    uint layers;       // hidden layers L
    uint _pad;
} pc;

const uint ROWS = 32u;
shared float sh_w[ROWS * MAX_HIDDEN];
shared float sh_b[ROWS];

void group_norm_relu(inout float x[MAX_HIDDEN], uint l, uint H) {
    uint per = H / GN_GROUPS;
    for (uint g = 0u; g < GN_GROUPS; g++) {
        float mean = 0.0;
        for (uint k = 0u; k < per; k++) mean += x[g * per + k];
        mean /= float(per);
        float var = 0.0;
        for (uint k = 0u; k < per; k++) { float d = x[g * per + k] - mean; var += d * d; }
        float inv = inversesqrt(var / float(per) + 1e-5);
        for (uint k = 0u; k < per; k++) {
            uint o = g * per + k;
            x[o] = max(0.0, (x[o] - mean) * inv * pc.net.v[gn_gamma_at(l, H) + o] + pc.net.v[gn_beta_at(l, H) + o]);
        }
    }
}

void main() {
    uint i = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint t = gl_LocalInvocationID.x;
    bool live = i < pc.n;
    uint H = pc.hidden, L = pc.layers;
    uint dom = live ? pc.dominant.v[i] : 0u;
    float x[MAX_HIDDEN];
    float y[MAX_HIDDEN];
    for (uint o = 0u; o < H; o++) x[o] = live ? pc.h_tri.v[i * H + o] + pc.h_pose.v[dom * H + o] : 0.0;
    group_norm_relu(x, 0u, H);
    for (uint l = 1u; l < L; l++) {
        uint base = hidden_w_at(l, H, L);
        for (uint r0 = 0u; r0 < H; r0 += ROWS) {
            barrier();
            for (uint q = t; q < ROWS * H; q += 64u) sh_w[q] = (r0 + q / H < H) ? pc.net.v[base + r0 * H + q] : 0.0;
            if (t < ROWS && r0 + t < H) sh_b[t] = pc.net.v[base + H * H + r0 + t];
            barrier();
            for (uint r = 0u; r < ROWS && r0 + r < H; r++) {
                float s = sh_b[r];
                for (uint k = 0u; k < H; k++) s += sh_w[r * H + k] * x[k];
                y[r0 + r] = s;
            }
        }
        for (uint o = 0u; o < H; o++) x[o] = y[o];
        group_norm_relu(x, l, H);
    }
    if (!live) return;
    uint wo = out_w_at(H, L);
    float gate = dom > 0u ? 0.01 : 0.0;
    for (uint c = 0u; c < 3u; c++) {
        float s = pc.net.v[wo + 3u * H + c];
        for (uint k = 0u; k < H; k++) s += pc.net.v[wo + c * H + k] * x[k];
        pc.offsets.v[3u * i + c] = s * gate;
    }
}
