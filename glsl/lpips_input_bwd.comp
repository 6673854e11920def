#version 460
//! lpips_input_bwd: one invocation takes one pixel: the backbone's input gradient (image 0)
//! through the scaling layer and the [0,1] -> [-1,1] map, added to the rendered image's
//! cotangent at its view.
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  grad_batch; // [3, H*W] f32 d loss / d backbone input, image 0
    F32Buf v_image;    // [H,W,stride] f32 cotangent, accumulated
    ImageView view;
} pc;

const vec3 SCALE = vec3(0.458, 0.448, 0.450);

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint P = pc.view.pixels;
    if (p >= P) return;
    for (uint c = 0u; c < 3u; c++) {
        pc.v_image.v[p * pc.view.stride + pc.view.offset + c] += pc.grad_batch.v[c * P + p] * 2.0 / SCALE[c];
    }
}
