#version 460
//! ssim_prepare: one invocation takes one (pixel, channel) and writes the five planes SSIM
//! blurs: x, y, x^2, y^2, x y (planes [K,5,H,W]).
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  image;    // [H,W,stride] f32
    F32In  target;   // [H,W,K] f32
    F32Buf planes;   // out [K,5,H,W] f32
    ImageView view;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels, P = pc.view.pixels;
    if (i >= P * K) return;
    uint p = i / K, k = i % K;
    float x = pc.image.v[p * pc.view.stride + pc.view.offset + k];
    float y = pc.target.v[i];
    uint base = k * 5u * P + p;
    pc.planes.v[base] = x;
    pc.planes.v[base + P] = y;
    pc.planes.v[base + 2u * P] = x * x;
    pc.planes.v[base + 3u * P] = y * y;
    pc.planes.v[base + 4u * P] = x * y;
}
