#version 460
//! lpips_head: one invocation takes one pixel of one tapped layer: it unit-normalises the two
//! images' feature vectors over channels (u = f / (|f| + 1e-10)), applies the linear head to
//! the squared difference and divides by the layer's pixel count (its share of the spatial
//! mean), and writes grad_scale times the gradient of that share with respect to image 0's
//! features, times the ReLU mask when nothing downstream applies it (the deepest tap), and
//! times `factor[0]` where a factor is given (a scale the step computes on the GPU: the mean
//! of the photo's seam weights, by which the release's weighted ImgLoss scales LPIPS).
//! TEXELS (`lpips_head_texels`, where storage loads are loops over the lanes: Mesa 22.3) reads
//! the features and the head's weights as texels, one gather each (`bench lpips`, VGG's heads
//! 298-330 -> 185-204 ms on Mesa 22.3.6).
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  feat;       // [2, C, P] f32 ReLU outputs of image 0 (rendered) and 1 (target)
    F32In  lin;        // [C] f32 the linear head's weights
    F32Buf terms;      // out [P] f32 this pixel's share of the distance
    F32Buf grad;       // out [C, P] f32 grad_scale * d share / d feat[0]
    F32In  factor;     // [1] f32 multiplies grad_scale, or 0 for none
    uint channels;
    uint pixels;
    float grad_scale;
    uint mask;         // 1: zero the gradient where feat[0] <= 0
    uint want_grad;    // 0: the distance only
    uint _pad;
} pc;

const float EPS = 1e-10;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer feat_t;   // feat
layout(set = 0, binding = 1) uniform textureBuffer lin_t;    // lin
float feat_at(uint i) { return texelFetch(feat_t, int(i)).x; }
float lin_at(uint c) { return texelFetch(lin_t, int(c)).x; }
#else
float feat_at(uint i) { return pc.feat.v[i]; }
float lin_at(uint c) { return pc.lin.v[c]; }
#endif

void main() {
    uint p = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (p >= pc.pixels) return;
    uint C = pc.channels, P = pc.pixels, other = C * P;
    float s0 = 0.0, s1 = 0.0;
    for (uint c = 0u; c < C; c++) {
        float a = feat_at(c * P + p), b = feat_at(other + c * P + p);
        s0 += a * a;
        s1 += b * b;
    }
    float r0 = sqrt(s0), n0 = 1.0 / (r0 + EPS), n1 = 1.0 / (sqrt(s1) + EPS);
    float inv_p = 1.0 / float(P);
    // d share / d u_c = 2 w_c (u_c - v_c) / P; dot = sum_c (d share / d u_c) f0_c.
    float value = 0.0, dot_ = 0.0;
    for (uint c = 0u; c < C; c++) {
        float a = feat_at(c * P + p), d = a * n0 - feat_at(other + c * P + p) * n1;
        float w = lin_at(c);
        value += w * d * d;
        dot_ += 2.0 * w * d * inv_p * a;
    }
    pc.terms.v[p] = value * inv_p;
    if (pc.want_grad == 0u) return;
    // d u_c / d f_j = delta_cj n0 - f_c f_j / (r0 (r0 + eps)^2).
    float k = r0 > 0.0 ? dot_ * n0 * n0 / r0 : 0.0;
    float scale = pc.grad_scale * (uint64_t(pc.factor) != 0ul ? pc.factor.v[0] : 1.0);
    for (uint c = 0u; c < C; c++) {
        float a = feat_at(c * P + p), d = a * n0 - feat_at(other + c * P + p) * n1;
        float g = 2.0 * lin_at(c) * d * inv_p * n0 - a * k;
        if (pc.mask != 0u && !(a > 0.0)) g = 0.0;
        pc.grad.v[c * P + p] = scale * g;
    }
}
