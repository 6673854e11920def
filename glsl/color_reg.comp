#version 460
//! color_reg: one invocation takes one (listed Gaussian, channel) of a colour regulariser
//! (`hand_rgb_reg`, the release's hands towards rgb_aux): r = rgb - target, keeps r^2 for the
//! mean and adds scale * r to the colour's gradient. The list holds each Gaussian once, so no
//! two invocations add to one gradient entry.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32In  idx;          // [M] u32 listed Gaussians
    F32In  rgb;          // [N,stride] f32 colours (channels 0..2)
    F32In  target;       // [N,target_stride] f32 detached target (channels 0..2)
    F32Buf terms;        // out [M*3] f32 r^2
    F32Buf v_rgb;        // [N,stride] f32 gradient, added to
    uint m;
    uint stride;
    float scale;         // weight * 2 / (3 M)
    uint target_stride;
} pc;

void main() {
    uint e = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (e >= 3u * pc.m) return;
    uint i = pc.idx.v[e / 3u], c = e % 3u;
    float r = pc.rgb.v[i * pc.stride + c] - pc.target.v[i * pc.target_stride + c];
    pc.terms.v[e] = r * r;
    pc.v_rgb.v[i * pc.stride + c] += pc.scale * r;
}
