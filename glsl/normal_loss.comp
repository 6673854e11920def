#version 460
//! normal_loss: one invocation takes one pixel of a rendered normal image (normals splatted on
//! a background of -1, in the release's camera axes with y and z negated): where both the
//! render and the target cover the pixel, |u - w| per channel plus (1 - u . w) (the raw dot of
//! the blended normals, as the release's NormalLoss), kept per channel for the reduction, and
//! the gradient added to the image's cotangent.
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered, 3 channels from view.offset, background -1
    F32In  target;      // [H,W,3] f32 in [0,1]: (normal + 1) / 2 * valid, 0 = no target
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf terms;       // out [H*W*3] f32 per-element losses
    ImageView view;
    float grad_scale;   // term weight / (3 H W)
    uint _pad;
} pc;

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.view.pixels) return;
    uint at = p * pc.view.stride + pc.view.offset;
    vec3 u = vec3(pc.image.v[at], pc.image.v[at + 1u], pc.image.v[at + 2u]);
    vec3 t = vec3(pc.target.v[3u * p], pc.target.v[3u * p + 1u], pc.target.v[3u * p + 2u]);
    // An uncovered pixel renders exactly the background (-1, i.e. 0 once mapped to [0,1]).
    bool valid = any(notEqual(u, vec3(-1.0))) && any(notEqual(t, vec3(0.0)));
    vec3 w = 2.0 * t - 1.0;
    float cosine = 1.0 - dot(u, w);
    for (uint c = 0u; c < 3u; c++) {
        pc.terms.v[3u * p + c] = valid ? abs(u[c] - w[c]) + cosine : 0.0;
        if (valid) pc.v_image.v[at + c] += pc.grad_scale * (sign(u[c] - w[c]) - 3.0 * w[c]);
    }
}
