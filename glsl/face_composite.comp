#version 460
//! face_composite: one invocation takes one pixel of a face render (`face_features`' channels,
//! rendered over black) composited over the image behind it by the face's own coverage m
//! (channel 3), as the release's `render_face_img` does: x = face colour + bg (1 - m). Always
//! the initial colour's x[0..3] (`face_geo`, `patch_face_geo`); with `full` (sixteen
//! channels) also the colour's x[3..6] (`patch_face`), and the seam term's pair with m
//! detached: x[6..9] = (colour, geometry detached, + bg (1 - m)) b and y = (auxiliary colour +
//! bg (1 - m)) b, b the face's seam boundary; m itself is copied out for the mask term. Mode
//! 1 writes the render's cotangent [H,W,stride] from those of x and m (y is a constant).
//! The mode is a specialization constant: llvmpipe runs both sides of a branch on a push
//! constant, masked, each storage access a loop over the lanes.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

// 0: the forward's outputs; 1: the cotangents.
layout(constant_id = 0) const uint MODE = 0u;

layout(push_constant, scalar) uniform Push {
    F32In  render;      // [H,W,stride] f32 the face render's features
    F32In  bg;          // [H,W,3] f32 the image behind (the photo, or its face patch)
    F32In  boundary;    // [H,W] f32 0 / 1 (patch)
    F32In  v_x;         // [H,W,3 or 9] f32 x's cotangent (mode 1)
    F32In  v_m;         // [H,W] f32 m's cotangent (mode 1)
    F32Buf x;           // out [H,W,3 or 9] f32 (mode 0)
    F32Buf y;           // out [H,W,3] f32 (mode 0, patch)
    F32Buf m;           // out [H,W] f32 (mode 0)
    F32Buf v_render;    // out [H,W,stride] f32 (mode 1)
    uint pixels;
    uint stride;        // 4, or 16 with patch
    uint full;          // 1: the patch's sixteen channels and all its images
    uint _pad;
} pc;

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.pixels) return;
    uint r = p * pc.stride;
    uint k = pc.full != 0u ? 9u : 3u;
    float m = pc.render.v[r + 3u];
    float b = pc.full != 0u ? pc.boundary.v[p] : 0.0;
    if (MODE == 0u) {
        pc.m.v[p] = m;
        for (uint c = 0u; c < 3u; c++) {
            float behind = pc.bg.v[3u * p + c] * (1.0 - m);
            pc.x.v[k * p + c] = pc.render.v[r + c] + behind;
            if (pc.full != 0u) {
                pc.x.v[k * p + 3u + c] = pc.render.v[r + 4u + c] + behind;
                pc.x.v[k * p + 6u + c] = (pc.render.v[r + 7u + c] + behind) * b;
                pc.y.v[3u * p + c] = (pc.render.v[r + 10u + c] + behind) * b;
            }
        }
    } else {
        for (uint c = 0u; c < pc.stride; c++) pc.v_render.v[r + c] = 0.0;
        float g_m = pc.full != 0u ? pc.v_m.v[p] : 0.0;
        for (uint c = 0u; c < 3u; c++) {
            float g = pc.v_x.v[k * p + c];
            pc.v_render.v[r + c] = g;
            if (pc.full != 0u) {
                float gc = pc.v_x.v[k * p + 3u + c];
                pc.v_render.v[r + 4u + c] = gc;
                pc.v_render.v[r + 7u + c] = pc.v_x.v[k * p + 6u + c] * b;
                g += gc;
            }
            g_m -= g * pc.bg.v[3u * p + c];
        }
        pc.v_render.v[r + 3u] = g_m;
    }
}
