#version 460
//! l1_loss: one invocation takes one (pixel, channel) of a rendered image: its weighted, masked
//! absolute error against the target (or squared error, for L2 terms and PSNR) kept for the
//! reduction, and the gradient of the term, added to the image's cotangent.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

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

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels;
    if (i >= pc.view.pixels * K) return;
    uint p = i / K, k = i % K;
    uint at = p * pc.view.stride + pc.view.offset + k;
    float s = 1.0;
    if (uint64_t(pc.weight) != 0ul) s *= weight_at(p);
    if (uint64_t(pc.mask) != 0ul) s *= mask_at(p);
    float d = image_at(at) - target_at(i);
    if (pc.squared != 0u) {
        pc.terms.v[i] = s * d * d;
        pc.v_image.v[at] += pc.grad_scale * s * 2.0 * d;
    } else {
        pc.terms.v[i] = s * abs(d);
        pc.v_image.v[at] += pc.grad_scale * s * sign(d);
    }
}
