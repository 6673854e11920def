#version 460
//! seam_images: one invocation takes one pixel, its three channels, of the photo's seam term
//! (the release's `img_boundary`: ImgLoss(colour * b, aux.detach() * b), geometry detached).
//! mode 0 writes both images from the render: x = colour * b, y = aux colour * b.
//! mode 1 takes x's cotangent back to the render: b * v_x, added to the auxiliary channels'
//! cotangent, which the render's backward keeps off the geometry and unpack_features_bwd
//! hands to the colour (aux_to_color). A pixel, not a (pixel, channel) element, an invocation:
//! no division by 3 (llvmpipe divides lane by lane) and the boundary loaded once. The mode is a
//! specialization constant (llvmpipe runs both sides of a branch on a push constant, masked);
//! TEXELS (`seam_images_texels`, where storage loads are lane loops) reads the inputs as texels.
//! CPU twin: cpu::seam::seam_images.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

// 0: the images; 1: the cotangent.
layout(constant_id = 0) const uint MODE = 0u;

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
    uint _pad;
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer image_t;      // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer boundary_t;   // [H,W] f32
layout(set = 0, binding = 2) uniform textureBuffer vx_t;         // [H,W,3] f32 (mode 0: never read)
float image_at(uint i) { return texelFetch(image_t, int(i)).x; }
float boundary_at(uint i) { return texelFetch(boundary_t, int(i)).x; }
float vx_at(uint i) { return texelFetch(vx_t, int(i)).x; }
#else
float image_at(uint i) { return pc.image.v[i]; }
float boundary_at(uint i) { return pc.boundary.v[i]; }
float vx_at(uint i) { return pc.v_x.v[i]; }
#endif

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.pixels) return;
    float b = boundary_at(p);
    uint at = p * pc.stride;
    [[unroll]] for (uint c = 0u; c < 3u; c++) {
        if (MODE == 0u) {
            pc.x.v[3u * p + c] = image_at(at + c) * b;
            pc.y.v[3u * p + c] = image_at(at + pc.aux + c) * b;
        } else {
            pc.v_image.v[at + pc.aux + c] += b * vx_at(3u * p + c);
        }
    }
}
