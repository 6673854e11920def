#version 460
//! composite_over: one invocation takes one pixel of a render's three colour channels moved
//! from the background they were composited over to another (the release's `img_w_albedo_bg`:
//! the colour over the photo's albedo instead of the photo), x = image + (1 - alpha) (new - old).
//! MODE 0 writes x [H,W,3]; MODE 1 takes x's cotangent back: to the image's channels as is, and
//! to alpha as -sum_c v_x (new - old) (the compositing mask is not detached, as the release's).
//! The mode is a specialization constant: llvmpipe runs both sides of a branch on a push
//! constant, masked, each access a loop over the lanes. TEXELS (`composite_over_texels`, where
//! storage loads are lane loops) reads the inputs as texels. CPU twin: cpu::seam::composite_over.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

// 0: x; 1: the cotangents.
layout(constant_id = 0) const uint MODE = 0u;

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 the render's features (colour at 0..2)
    F32In  alpha;       // [H,W] f32 its alpha
    F32In  old_bg;      // [H,W,3] f32 what it was composited over
    F32In  new_bg;      // [H,W,3] f32 what x is composited over
    F32In  v_x;         // [H,W,3] f32 x's cotangent (mode 1)
    F32Buf x;           // out [H,W,3] f32 (mode 0)
    F32Buf v_image;     // [H,W,stride] f32 added to (mode 1)
    F32Buf v_alpha;     // [H,W] f32 added to (mode 1)
    uint pixels;
    uint stride;
    uint _pad0;
    uint _pad1;
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer image_t;   // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer alpha_t;   // [H,W] f32
layout(set = 0, binding = 2) uniform textureBuffer old_t;     // [H,W,3] f32
layout(set = 0, binding = 3) uniform textureBuffer new_t;     // [H,W,3] f32
layout(set = 0, binding = 4) uniform textureBuffer vx_t;      // [H,W,3] f32 (mode 0: any buffer, never read)
float image_at(uint i) { return texelFetch(image_t, int(i)).x; }
float alpha_at(uint i) { return texelFetch(alpha_t, int(i)).x; }
float old_at(uint i) { return texelFetch(old_t, int(i)).x; }
float new_at(uint i) { return texelFetch(new_t, int(i)).x; }
float vx_at(uint i) { return texelFetch(vx_t, int(i)).x; }
#else
float image_at(uint i) { return pc.image.v[i]; }
float alpha_at(uint i) { return pc.alpha.v[i]; }
float old_at(uint i) { return pc.old_bg.v[i]; }
float new_at(uint i) { return pc.new_bg.v[i]; }
float vx_at(uint i) { return pc.v_x.v[i]; }
#endif

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.pixels) return;
    float a = alpha_at(p);
    float g_alpha = 0.0;
    [[unroll]] for (uint c = 0u; c < 3u; c++) {
        float d = new_at(3u * p + c) - old_at(3u * p + c);
        if (MODE == 0u) {
            pc.x.v[3u * p + c] = image_at(p * pc.stride + c) + (1.0 - a) * d;
        } else {
            float g = vx_at(3u * p + c);
            pc.v_image.v[p * pc.stride + c] += g;
            g_alpha -= g * d;
        }
    }
    if (MODE == 1u) pc.v_alpha.v[p] += g_alpha;
}
