#version 460
//! composite_over: one invocation takes one pixel of a render's three colour channels moved
//! from the background they were composited over to another (the release's `img_w_albedo_bg`:
//! the colour over the photo's albedo instead of the photo), x = image + (1 - alpha) (new - old).
//! mode 0 writes x [H,W,3]; mode 1 takes x's cotangent back: to the image's channels as is, and
//! to alpha as -sum_c v_x (new - old) (the compositing mask is not detached, as the release's).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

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
    uint mode;
    uint _pad;
} pc;

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.pixels) return;
    float a = pc.alpha.v[p];
    float g_alpha = 0.0;
    for (uint c = 0u; c < 3u; c++) {
        float d = pc.new_bg.v[3u * p + c] - pc.old_bg.v[3u * p + c];
        if (pc.mode == 0u) {
            pc.x.v[3u * p + c] = pc.image.v[p * pc.stride + c] + (1.0 - a) * d;
        } else {
            float g = pc.v_x.v[3u * p + c];
            pc.v_image.v[p * pc.stride + c] += g;
            g_alpha -= g * d;
        }
    }
    if (pc.mode == 1u) pc.v_alpha.v[p] += g_alpha;
}
