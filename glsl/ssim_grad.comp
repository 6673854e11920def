#version 460
//! ssim_grad: one invocation takes one (pixel, channel): d SSIM / d x from the blurred partial
//! derivatives, scaled by the term's weight and added to the image's cotangent.
#extension GL_EXT_samplerless_texture_functions : require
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

#ifdef TEXELS
// The `_texels` variant (where storage loads loop over the lanes): inputs as texels; the
// cotangent stays a storage read-modify-write.
layout(set = 0, binding = 0) uniform textureBuffer image_t;      // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;     // [H,W,K] f32
layout(set = 0, binding = 2) uniform textureBuffer partials_t;   // [K,3,H,W] f32
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float target_at(uint i) { return texelFetch(target_t, int(i)).x; }
float partial_at(uint at) { return texelFetch(partials_t, int(at)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float target_at(uint i) { return pc.target.v[i]; }
float partial_at(uint at) { return pc.partials.v[at]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels, P = pc.view.pixels;
    if (i >= P * K) return;
    uint p = i / K, k = i % K;
    uint at = p * pc.view.stride + pc.view.offset + k;
    float x = image_at(at), y = target_at(i);
    uint o = k * 3u * P + p;
    float g = partial_at(o) + 2.0 * x * partial_at(o + P) + y * partial_at(o + 2u * P);
    pc.v_image.v[at] += pc.grad_scale * g;
}
