#version 460
//! l1_loss: one invocation takes one (pixel, channel) of a rendered image: its weighted, masked
//! absolute error against the target (or squared error, for L2 terms and PSNR) kept for the
//! reduction, and the gradient of the term, added to the image's cotangent. Two elements an
//! invocation, stored (and the cotangent read) as 64-bit pairs where the layout allows
//! (llvmpipe 22.3 loads and stores per lane and component).
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 512u;   // (pixel, channel) elements, two an invocation

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered
    F32In  target;      // [H,W,K] f32
    F32In  weight;      // [H,W] f32 per-pixel weight, or 0 for ones
    F32In  mask;        // [H,W] f32 mask, or 0 for ones
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf terms;       // out [H*W*K] f32 per-element losses
    ImageView view;
    float grad_scale;   // term weight / (H W K)
    uint squared;       // 1: (x - y)^2 instead of |x - y|
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): the inputs read as texels (one gather for
// eight lanes on lavapipe 22.3, where a storage load loops over the lanes); an absent weight
// or mask binding holds the image's buffer, never read. The cotangent stays a storage
// read-modify-write (written here).
layout(set = 0, binding = 0) uniform textureBuffer image_t;    // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;   // [H,W,K] f32
layout(set = 0, binding = 2) uniform textureBuffer weight_t;   // [H,W] f32
layout(set = 0, binding = 3) uniform textureBuffer mask_t;     // [H,W] f32
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float target_at(uint i) { return texelFetch(target_t, int(i)).x; }
float weight_at(uint p) { return texelFetch(weight_t, int(p)).x; }
float mask_at(uint p) { return texelFetch(mask_t, int(p)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float target_at(uint i) { return pc.target.v[i]; }
float weight_at(uint p) { return pc.weight.v[p]; }
float mask_at(uint p) { return pc.mask.v[p]; }
#endif

// Element i = p K + k: its term, its gradient, and its place in the cotangent.
void element(uint i, out float term, out float grad, out uint at) {
    uint K = pc.view.channels;
    uint p = i / K, k = i % K;
    at = p * pc.view.stride + pc.view.offset + k;
    float s = 1.0;
    if (uint64_t(pc.weight) != 0ul) s *= weight_at(p);
    if (uint64_t(pc.mask) != 0ul) s *= mask_at(p);
    float d = image_at(at) - target_at(i);
    if (pc.squared != 0u) {
        term = s * d * d;
        grad = pc.grad_scale * s * 2.0 * d;
    } else {
        term = s * abs(d);
        grad = pc.grad_scale * s * sign(d);
    }
}

void main() {
    uint j = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels, n = pc.view.pixels * K;
    uint i = 2u * j;
    if (i >= n) return;
    // A term of weight 0 (the MSE kept for PSNR) leaves the cotangent alone: its
    // read-modify-write, per element where the image is strided, was most of its time.
    bool grads = pc.grad_scale != 0.0;
    float t0, g0, t1, g1;
    uint at0, at1;
    element(i, t0, g0, at0);
    if ((n & 1u) == 0u) {
        element(i + 1u, t1, g1, at1);
        store_pair(uint64_t(pc.terms), i, vec2(t0, t1));
        if (!grads) return;
        // The cotangent's two values are neighbours at an even address when the view takes
        // every channel of the image from an even first one.
        if (pc.view.stride == K && (pc.view.offset & 1u) == 0u) {
            uint64_t a = uint64_t(pc.v_image);
            store_pair(a, at0, load_pair(a, at0) + vec2(g0, g1));
        } else {
            pc.v_image.v[at0] += g0;
            pc.v_image.v[at1] += g1;
        }
        return;
    }
    pc.terms.v[i] = t0;
    if (grads) pc.v_image.v[at0] += g0;
    if (i + 1u < n) {
        element(i + 1u, t1, g1, at1);
        pc.terms.v[i + 1u] = t1;
        if (grads) pc.v_image.v[at1] += g1;
    }
}
