#version 460
//! l1_loss: one invocation takes one (pixel, channel) of a rendered image: its weighted, masked
//! absolute error against the target (or squared error, for L2 terms and PSNR) kept for the
//! reduction, and the gradient of the term, added to the image's cotangent.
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

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels;
    if (i >= pc.view.pixels * K) return;
    uint p = i / K, k = i % K;
    uint at = p * pc.view.stride + pc.view.offset + k;
    float s = 1.0;
    if (uint64_t(pc.weight) != 0ul) s *= pc.weight.v[p];
    if (uint64_t(pc.mask) != 0ul) s *= pc.mask.v[p];
    float d = pc.image.v[at] - pc.target.v[i];
    if (pc.squared != 0u) {
        pc.terms.v[i] = s * d * d;
        pc.v_image.v[at] += pc.grad_scale * s * 2.0 * d;
    } else {
        pc.terms.v[i] = s * abs(d);
        pc.v_image.v[at] += pc.grad_scale * s * sign(d);
    }
}
