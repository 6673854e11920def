#version 460
//! lpips_input_fwd: one invocation takes one pixel: the rendered (through its view) and target
//! colours in [0, 1] mapped to [-1, 1] (`lpips(normalize=True)`) and through LPIPS's scaling
//! layer, (x - shift) / scale, into a planar two-image batch for the backbone.
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  image;      // [H,W,stride] f32 rendered
    F32In  target;     // [H,W,3] f32
    F32Buf batch;      // out [2, 3, H*W] f32
    ImageView view;    // 3 channels of the rendered image
} pc;

const vec3 SHIFT = vec3(-0.030, -0.088, -0.188);
const vec3 SCALE = vec3(0.458, 0.448, 0.450);

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint P = pc.view.pixels;
    if (p >= P) return;
    for (uint c = 0u; c < 3u; c++) {
        float x = pc.image.v[p * pc.view.stride + pc.view.offset + c];
        float y = pc.target.v[p * 3u + c];
        pc.batch.v[c * P + p] = (2.0 * x - 1.0 - SHIFT[c]) / SCALE[c];
        pc.batch.v[(3u + c) * P + p] = (2.0 * y - 1.0 - SHIFT[c]) / SCALE[c];
    }
}
