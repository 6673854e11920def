#version 460
//! ssim_prepare: one invocation takes one (pixel, channel) and writes the five planes SSIM
//! blurs: x, y, x^2, y^2, x y (planes [K,5,H,W]).
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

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

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels, P = pc.view.pixels;
    if (i >= P * K) return;
    uint p = i / K, k = i % K;
    float x = image_at(p * pc.view.stride + pc.view.offset + k);
    float y = target_at(i);
    uint base = k * 5u * P + p;
    pc.planes.v[base] = x;
    pc.planes.v[base + P] = y;
    pc.planes.v[base + 2u * P] = x * x;
    pc.planes.v[base + 3u * P] = y * y;
    pc.planes.v[base + 4u * P] = x * y;
}
