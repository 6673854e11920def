#version 460
//! seam_images: one invocation takes one pixel, its three channels, of the photo's seam term
//! (the release's `img_boundary`: ImgLoss(colour * b, aux.detach() * b), geometry detached).
//! mode 0 writes both images from the render: x = colour * b, y = aux colour * b.
//! mode 1 takes x's cotangent back to the render: b * v_x, added to the auxiliary channels'
//! cotangent, which the render's backward keeps off the geometry and unpack_features_bwd
//! hands to the colour (aux_to_color). A pixel, not a (pixel, channel) element, an invocation:
//! no division by 3 (llvmpipe divides lane by lane) and the boundary loaded once.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 the render's features
    F32In  boundary;    // [H,W] f32 0 / 1
    F32In  v_x;         // [H,W,3] f32 x's cotangent (mode 1)
    F32Buf x;           // out [H,W,3] f32 (mode 0)
    F32Buf y;           // out [H,W,3] f32 (mode 0)
    F32Buf v_image;     // [H,W,stride] f32 the render's cotangent, added to (mode 1)
    uint pixels;
    uint stride;
    uint aux;           // the auxiliary colour's first channel (colour: 0)
    uint mode;
} pc;

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.pixels) return;
    float b = pc.boundary.v[p];
    uint at = p * pc.stride;
    [[unroll]] for (uint c = 0u; c < 3u; c++) {
        if (pc.mode == 0u) {
            pc.x.v[3u * p + c] = pc.image.v[at + c] * b;
            pc.y.v[3u * p + c] = pc.image.v[at + pc.aux + c] * b;
        } else {
            pc.v_image.v[at + pc.aux + c] += b * pc.v_x.v[3u * p + c];
        }
    }
}
