#version 460
//! deform_norm_bwd: one invocation takes one Gaussian of a batch back through one hidden layer's
//! ReLU and GroupNorm (`deform_norm` with SAVE kept y, xhat and sigma): from the gradient dy of
//! the layer's output (with TOP, from the offsets' cotangent through the output layer, x 0.01
//! and zero where the dominant joint is 0, keeping that cotangent for the output layer's weight
//! gradient) it writes d = dy [y > 0] (beta's gradient rows), d xhat over xhat's place (gamma's)
//! and the pre-norm gradient dz, for `deform_dense` (W^T dz) and the weight reductions.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint HIDDEN = 128u;
layout(constant_id = 1) const uint LAYERS = 3u;
layout(constant_id = 2) const uint LAYER = 0u;
layout(constant_id = 3) const uint TOP = 0u;        // 1: dy from g_offset through the output layer
const uint H4 = HIDDEN / 4u;
const uint PER = H4 / 4u;

layout(set = 0, binding = 0, std140) uniform Misc { vec4 v[MISC_VEC4]; } misc;

layout(push_constant, scalar) uniform Push {
    F32In  dy;         // [H, count] f32 the output's gradient (not with TOP)
    F32In  g_offset;   // [N,3] f32 the offsets' cotangent (TOP)
    U32In  dominant;   // [N] u32 (TOP)
    F32In  y;          // [H, count] f32 from deform_norm
    F32In  sigma;      // [4, count] f32 from deform_norm
    F32Buf xhat;       // [H, count] f32 in: xhat, out: d xhat
    F32Buf d;          // out [H, count] f32
    F32Buf dz;         // out [H, count] f32
    F32Buf dout;       // out [3, count] f32 the output layer's cotangent (TOP)
    uint first;
    uint count;
} pc;

float sum4(vec4 v) { return v.x + v.y + v.z + v.w; }

vec4 load4(F32Buf a, uint f, uint n, uint b) {
    return vec4(a.v[f * n + b], a.v[(f + 1u) * n + b], a.v[(f + 2u) * n + b], a.v[(f + 3u) * n + b]);
}

void main() {
    uint b = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (b >= pc.count) return;
    uint n = pc.count, i = pc.first + b;
    vec4 dy[H4];
    if (TOP == 1u) {
        float gate = pc.dominant.v[i] > 0u ? 0.01 : 0.0;
        vec3 g = gate * vec3(pc.g_offset.v[3u * i], pc.g_offset.v[3u * i + 1u], pc.g_offset.v[3u * i + 2u]);
        [[unroll]] for (uint c = 0u; c < 3u; c++) pc.dout.v[c * n + b] = g[c];
        uint wo = 2u * H4 * LAYERS;
        [[unroll]] for (uint k = 0u; k < H4; k++) dy[k] = misc.v[wo + k] * g.x + misc.v[wo + H4 + k] * g.y + misc.v[wo + 2u * H4 + k] * g.z;
    } else {
        [[unroll]] for (uint k = 0u; k < H4; k++) {
            uint f = 4u * k;
            dy[k] = vec4(pc.dy.v[f * n + b], pc.dy.v[(f + 1u) * n + b], pc.dy.v[(f + 2u) * n + b], pc.dy.v[(f + 3u) * n + b]);
        }
    }
    uint gb = 2u * H4 * LAYER;
    [[unroll]] for (uint g = 0u; g < 4u; g++) {
        vec4 m1 = vec4(0.0), m2 = vec4(0.0);
        vec4 xh[PER];
        [[unroll]] for (uint k = 0u; k < PER; k++) {
            uint o = g * PER + k, f = 4u * o;
            vec4 yv = vec4(pc.y.v[f * n + b], pc.y.v[(f + 1u) * n + b], pc.y.v[(f + 2u) * n + b], pc.y.v[(f + 3u) * n + b]);
            xh[k] = load4(pc.xhat, f, n, b);
            vec4 dd = mix(vec4(0.0), dy[o], greaterThan(yv, vec4(0.0)));
            [[unroll]] for (uint j = 0u; j < 4u; j++) {
                pc.d.v[(f + j) * n + b] = dd[j];
                pc.xhat.v[(f + j) * n + b] = dd[j] * xh[k][j];
            }
            vec4 dh = dd * misc.v[gb + o];
            m1 += dh;
            m2 += dh * xh[k];
            dy[o] = dh;
        }
        float mean1 = sum4(m1) / float(4u * PER), mean2 = sum4(m2) / float(4u * PER);
        float sig = pc.sigma.v[g * n + b];
        [[unroll]] for (uint k = 0u; k < PER; k++) {
            uint o = g * PER + k;
            vec4 dzv = (dy[o] - mean1 - xh[k] * mean2) / sig;
            [[unroll]] for (uint j = 0u; j < 4u; j++) pc.dz.v[(4u * o + j) * n + b] = dzv[j];
        }
    }
}
