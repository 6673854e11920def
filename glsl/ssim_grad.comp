#version 460
//! ssim_grad: one invocation takes one (pixel, channel): d SSIM / d x from the blurred partial
//! derivatives, scaled by the term's weight and added to the image's cotangent.
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32
    F32In  target;      // [H,W,K] f32
    F32In  partials;    // [K,3,H,W] f32 blurred
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    ImageView view;
    float grad_scale;   // d loss / d SSIM divided by H W K (for w (1 - SSIM): -w / (H W K))
    uint _pad;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels, P = pc.view.pixels;
    if (i >= P * K) return;
    uint p = i / K, k = i % K;
    uint at = p * pc.view.stride + pc.view.offset + k;
    float x = pc.image.v[at], y = pc.target.v[i];
    uint o = k * 3u * P + p;
    float g = pc.partials.v[o] + 2.0 * x * pc.partials.v[o + P] + y * pc.partials.v[o + 2u * P];
    pc.v_image.v[at] += pc.grad_scale * g;
}
