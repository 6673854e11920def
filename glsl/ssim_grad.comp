#version 460
//! ssim_grad: one invocation takes elements 2 j and 2 j + 1 in (pixel, channel) order: d SSIM /
//! d x from the blurred partial derivatives, scaled by the term's weight and added to the
//! image's cotangent. Where the two are neighbours in the cotangent at an even address (the
//! view takes every channel of the image, an even number of elements, an even first channel)
//! the cotangent's two values are read and written as one 64-bit value each (llvmpipe 22.3
//! loads and stores per lane and component).
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 512u;   // (pixel, channel) elements, two an invocation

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

// The scaled gradient of element i = p K + k, and its place in the cotangent.
float element(uint i, out uint at) {
    uint K = pc.view.channels, P = pc.view.pixels;
    uint p = i / K, k = i % K;
    at = p * pc.view.stride + pc.view.offset + k;
    float x = image_at(at), y = target_at(i);
    uint o = k * 3u * P + p;
    float g = partial_at(o) + 2.0 * x * partial_at(o + P) + y * partial_at(o + 2u * P);
    return pc.grad_scale * g;
}

void main() {
    uint j = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels, n = pc.view.pixels * K;
    uint i = 2u * j;
    if (i >= n) return;
    uint at0, at1;
    float g0 = element(i, at0);
    bool pairs = pc.view.stride == K && (n & 1u) == 0u && (pc.view.offset & 1u) == 0u;
    if (pairs) {
        float g1 = element(i + 1u, at1);
        uint64_t a = uint64_t(pc.v_image);
        store_pair(a, at0, load_pair(a, at0) + vec2(g0, g1));
        return;
    }
    pc.v_image.v[at0] += g0;
    if (i + 1u < n) {
        float g1 = element(i + 1u, at1);
        pc.v_image.v[at1] += g1;
    }
}
