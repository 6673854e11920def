#version 460
//! ssim_prepare: one invocation takes two neighbouring pixels of one channel and writes the
//! five planes SSIM blurs: x, y, x^2, y^2, x y (planes [K,5,H,W]), each pair as one 64-bit store
//! where the pixel count is even (llvmpipe 22.3 stores per lane and component).
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 512u;   // (pixel, channel) elements, two an invocation

layout(push_constant, scalar) uniform Push {
    F32In  image;    // [H,W,stride] f32
    F32In  target;   // [H,W,K] f32
    F32Buf planes;   // out [K,5,H,W] f32
    ImageView view;
} pc;

#ifdef TEXELS
// The `_texels` variant (where storage loads loop over the lanes): inputs as texels.
layout(set = 0, binding = 0) uniform textureBuffer image_t;    // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;   // [H,W,K] f32
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float target_at(uint i) { return texelFetch(target_t, int(i)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float target_at(uint i) { return pc.target.v[i]; }
#endif

// The planes of element (p, k).
void prepare(uint p, uint k) {
    uint K = pc.view.channels, P = pc.view.pixels;
    float x = image_at(p * pc.view.stride + pc.view.offset + k);
    float y = target_at(p * K + k);
    uint base = k * 5u * P + p;
    pc.planes.v[base] = x;
    pc.planes.v[base + P] = y;
    pc.planes.v[base + 2u * P] = x * x;
    pc.planes.v[base + 3u * P] = y * y;
    pc.planes.v[base + 4u * P] = x * y;
}

void main() {
    uint j = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels, P = pc.view.pixels;
    if ((P & 1u) != 0u) {
        // Odd pixel count: elements 2 j and 2 j + 1 in (pixel, channel) order, one at a time.
        for (uint i = 2u * j; i < min(2u * j + 2u, P * K); i++) prepare(i / K, i % K);
        return;
    }
    uint half_p = P / 2u;
    if (j >= half_p * K) return;
    uint k = j / half_p, p = 2u * (j % half_p);
    uint at = p * pc.view.stride + pc.view.offset + k;
    vec2 x = vec2(image_at(at), image_at(at + pc.view.stride));
    vec2 y = vec2(target_at(p * K + k), target_at((p + 1u) * K + k));
    uint64_t a = uint64_t(pc.planes);
    uint base = k * 5u * P + p;
    store_pair(a, base, x);
    store_pair(a, base + P, y);
    store_pair(a, base + 2u * P, x * x);
    store_pair(a, base + 3u * P, y * y);
    store_pair(a, base + 4u * P, x * y);
}
