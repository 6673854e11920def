#version 460
//! deform_bwd_chain: one invocation takes one Gaussian of a batch through the network again and
//! back, writing what the weight gradients need as rows of the batch's arrays (no atomics;
//! `deform_bwd_reduce` sums the rows): per hidden layer its output y_l, the first layer's
//! triplane sample, the ReLU-masked output gradient d_l and d_l * xhat_l (for beta and gamma),
//! the pre-norm gradient dz_l, and the output's cotangent. As in `deform_mlp`, the hidden
//! layers' weights come from uniform buffers indexed by loop counters only and the activations
//! and their gradients stay in registers (the width is a specialization constant and the
//! inner loops unroll); a row loop reads one scalar of dz from the batch row. A Gaussian whose
//! dominant joint is 0 has zero offset and writes zero rows. It also writes the triplane
//! features' gradient, which `deform_bwd_triplane` spreads over the texels.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint HIDDEN = 128u;   // multiple of 16, at most 128
layout(constant_id = 1) const uint LAYERS = 3u;     // hidden layers, 1..4
layout(constant_id = 2) const uint TRI4 = 24u;      // ceil(3C / 4): the triplane features as vec4s
const uint H4 = HIDDEN / 4u;
const uint PER = H4 / 4u;                           // vec4s per GroupNorm group (4 groups)

// Hidden layers 1..3: W_l [H,H] row-major as vec4 (`deform_mlp`'s buffers).
layout(set = 0, binding = 0, std140) uniform W1 { vec4 w[4096]; } w1;
layout(set = 0, binding = 1, std140) uniform W2 { vec4 w[4096]; } w2;
layout(set = 0, binding = 2, std140) uniform W3 { vec4 w[4096]; } w3;
// Per hidden layer l: gamma (H4), beta (H4), bias (H4, unused for l = 0); then W_out (3 x H4)
// and b_out (one vec4).
const uint MISC_VEC4 = 1600u;
layout(set = 0, binding = 3, std140) uniform Misc { vec4 v[MISC_VEC4]; } misc;

layout(push_constant, scalar) uniform Push {
    F32In  triplane;    // [3, C, R, R] f32
    F32In  points;      // [N,3] f32 normalised
    U32In  dominant;    // [N] u32 in 0..21
    F32In  h_pose;      // [22, H] f32 the first layer's pose half plus b0 (deform_pose)
    F32In  w0;          // [H, 3C + 126] f32 the first layer
    F32In  g_offset;    // [N,3] f32 cotangent of the offsets
    F32Buf rows;        // out [B, ROW] f32 per Gaussian of the batch (layout in the *_at functions)
    uint first;         // the batch's first Gaussian
    uint count;         // B
    uint channels;
    uint res;
} pc;

// A batch row: [y_l (L*H) | dz_l (L*H) | d_l (L*H) | d_l xhat_l (L*H) | tri (3C) | dout (4) | dy (H) | sig (4L) | dtri (3C)].
uint row_len() { return 4u * LAYERS * HIDDEN + 6u * pc.channels + 4u + HIDDEN + 4u * LAYERS; }
uint y_at(uint l) { return l * HIDDEN; }
uint dz_at(uint l) { return (LAYERS + l) * HIDDEN; }
uint d_at(uint l) { return (2u * LAYERS + l) * HIDDEN; }
uint gx_at(uint l) { return (3u * LAYERS + l) * HIDDEN; }
uint tri_at() { return 4u * LAYERS * HIDDEN; }
uint dout_at() { return tri_at() + 3u * pc.channels; }
uint sig_at(uint l) { return dout_at() + 4u + HIDDEN + 4u * l; }
uint dtri_at() { return sig_at(LAYERS); }

// Four consecutive entries of W0's row o from column col (0 past the triplane columns).
vec4 w0_4(uint o, uint col) {
    uint IN = 3u * pc.channels + 126u, P = 3u * pc.channels, at = o * IN + col;
    return vec4(pc.w0.v[at], col + 1u < P ? pc.w0.v[at + 1u] : 0.0, col + 2u < P ? pc.w0.v[at + 2u] : 0.0, col + 3u < P ? pc.w0.v[at + 3u] : 0.0);
}

vec4 weight(uint l, uint i) {
    return l == 1u ? w1.w[i] : (l == 2u ? w2.w[i] : w3.w[i]);
}

vec4 load4(uint at) {
    return vec4(pc.rows.v[at], pc.rows.v[at + 1u], pc.rows.v[at + 2u], pc.rows.v[at + 3u]);
}

void store4(uint at, vec4 x) {
    pc.rows.v[at] = x.x; pc.rows.v[at + 1u] = x.y; pc.rows.v[at + 2u] = x.z; pc.rows.v[at + 3u] = x.w;
}

float sum4(vec4 x) { return x.x + x.y + x.z + x.w; }

void main() {
    uint b = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (b >= pc.count) return;
    uint i = pc.first + b;
    uint C = pc.channels, R = pc.res, IN = 3u * C + 126u;
    uint row = b * row_len();
    uint dom = pc.dominant.v[i];
    if (dom == 0u) {
        // Zero offset, zero gradient: every row entry the reductions read is 0.
        for (uint k = 0u; k < dout_at() + 4u; k++) pc.rows.v[row + k] = 0.0;
        return;
    }
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);
    for (uint k = 0u; k < 3u; k++) {
        vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
        vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
        vec2 f0 = floor(ij), fr = ij - f0;
        ivec2 c0 = ivec2(f0);
        for (uint c = 0u; c < C; c++) {
            float s = 0.0;
            for (int t = 0; t < 4; t++) {
                ivec2 q = c0 + ivec2(t & 1, t >> 1);
                if (q.x < 0 || q.y < 0 || q.x >= int(R) || q.y >= int(R)) continue;
                float w = ((t & 1) == 0 ? 1.0 - fr.x : fr.x) * ((t >> 1) == 0 ? 1.0 - fr.y : fr.y);
                s += w * pc.triplane.v[((k * C + c) * R + uint(q.y)) * R + uint(q.x)];
            }
            pc.rows.v[row + tri_at() + k * C + c] = s;
        }
    }

    // Forward. Layer 0's pre-norm values: the pose half plus W0's triplane columns.
    vec4 tri[TRI4];
    [[unroll]] for (uint k = 0u; k < TRI4; k++) {
        uint col = 4u * k;
        tri[k] = vec4(pc.rows.v[row + tri_at() + col], col + 1u < 3u * C ? pc.rows.v[row + tri_at() + col + 1u] : 0.0,
                      col + 2u < 3u * C ? pc.rows.v[row + tri_at() + col + 2u] : 0.0, col + 3u < 3u * C ? pc.rows.v[row + tri_at() + col + 3u] : 0.0);
    }
    vec4 x[H4];
    for (uint o = 0u; o < HIDDEN; o++) {
        vec4 acc = vec4(0.0);
        [[unroll]] for (uint k = 0u; k < TRI4; k++) acc += w0_4(o, 4u * k) * tri[k];
        pc.rows.v[row + dz_at(0u) + o] = pc.h_pose.v[dom * HIDDEN + o] + sum4(acc);
    }
    [[unroll]] for (uint l = 0u; l < LAYERS; l++) {
        if (l > 0u) {
            for (uint r = 0u; r < HIDDEN; r++) {
                vec4 acc = vec4(0.0);
                [[unroll]] for (uint k = 0u; k < H4; k++) acc += weight(l, r * H4 + k) * x[k];
                pc.rows.v[row + dz_at(l) + r] = sum4(acc) + misc.v[3u * H4 * l + 2u * H4 + r / 4u][r % 4u];
            }
        }
        [[unroll]] for (uint k = 0u; k < H4; k++) x[k] = load4(row + dz_at(l) + 4u * k);
        [[unroll]] for (uint g = 0u; g < 4u; g++) {
            vec4 s = vec4(0.0);
            [[unroll]] for (uint k = 0u; k < PER; k++) s += x[g * PER + k];
            float mean = sum4(s) / float(4u * PER);
            vec4 q = vec4(0.0);
            [[unroll]] for (uint k = 0u; k < PER; k++) { vec4 d = x[g * PER + k] - mean; q += d * d; }
            float sig = sqrt(sum4(q) / float(4u * PER) + 1e-5);
            pc.rows.v[row + sig_at(l) + g] = sig;
            [[unroll]] for (uint k = 0u; k < PER; k++) {
                uint o = g * PER + k;
                vec4 xh = (x[o] - mean) / sig;
                store4(row + gx_at(l) + 4u * o, xh);
                x[o] = max(vec4(0.0), xh * misc.v[3u * H4 * l + o] + misc.v[3u * H4 * l + H4 + o]);
                store4(row + y_at(l) + 4u * o, x[o]);
            }
        }
    }

    // Backward: the output's cotangent (x 0.01, the gate), then each layer down.
    vec3 dout = 0.01 * vec3(pc.g_offset.v[3u * i], pc.g_offset.v[3u * i + 1u], pc.g_offset.v[3u * i + 2u]);
    store4(row + dout_at(), vec4(dout, 0.0));
    uint wo = 3u * H4 * LAYERS;
    vec4 dy[H4];
    [[unroll]] for (uint k = 0u; k < H4; k++) dy[k] = misc.v[wo + k] * dout.x + misc.v[wo + H4 + k] * dout.y + misc.v[wo + 2u * H4 + k] * dout.z;
    [[unroll]] for (uint ll = LAYERS; ll > 0u; ll--) {
        uint l = ll - 1u;
        [[unroll]] for (uint g = 0u; g < 4u; g++) {
            vec4 m1 = vec4(0.0), m2 = vec4(0.0);
            [[unroll]] for (uint k = 0u; k < PER; k++) {
                uint o = g * PER + k;
                vec4 d = mix(vec4(0.0), dy[o], greaterThan(load4(row + y_at(l) + 4u * o), vec4(0.0)));
                store4(row + d_at(l) + 4u * o, d);
                vec4 dh = d * misc.v[3u * H4 * l + o];
                m1 += dh;
                m2 += dh * load4(row + gx_at(l) + 4u * o);
                dy[o] = dh; // dy holds dh until the second sweep
            }
            float mean1 = sum4(m1) / float(4u * PER), mean2 = sum4(m2) / float(4u * PER);
            float sig = pc.rows.v[row + sig_at(l) + g];
            [[unroll]] for (uint k = 0u; k < PER; k++) {
                uint o = g * PER + k;
                vec4 xh = load4(row + gx_at(l) + 4u * o);
                store4(row + dz_at(l) + 4u * o, (dy[o] - mean1 - xh * mean2) / sig);
                store4(row + gx_at(l) + 4u * o, load4(row + d_at(l) + 4u * o) * xh);
            }
        }
        if (l > 0u) {
            // dy_{l-1} = W_l^T dz_l: one row of W_l per dz entry.
            [[unroll]] for (uint k = 0u; k < H4; k++) dy[k] = vec4(0.0);
            for (uint o = 0u; o < HIDDEN; o++) {
                float dz = pc.rows.v[row + dz_at(l) + o];
                [[unroll]] for (uint k = 0u; k < H4; k++) dy[k] += weight(l, o * H4 + k) * dz;
            }
        }
    }
    // The triplane features' gradient, W0's triplane columns transposed times dz_0, for
    // `deform_bwd_triplane` to spread over the taps.
    [[unroll]] for (uint k = 0u; k < TRI4; k++) tri[k] = vec4(0.0);
    for (uint o = 0u; o < HIDDEN; o++) {
        float dz = pc.rows.v[row + dz_at(0u) + o];
        [[unroll]] for (uint k = 0u; k < TRI4; k++) tri[k] += w0_4(o, 4u * k) * dz;
    }
    [[unroll]] for (uint k = 0u; k < TRI4; k++) {
        [[unroll]] for (uint j = 0u; j < 4u; j++) if (4u * k + j < 3u * C) pc.rows.v[row + dtri_at() + 4u * k + j] = tri[k][j];
    }
}
