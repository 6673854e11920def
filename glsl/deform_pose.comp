#version 460
//! deform_pose: one invocation computes one output of the first layer's pose half for one
//! dominant joint d: b0 + W0[:, 3C:] (6D pose masked by the 4-ring of d). Depends only on the
//! frame's pose: 22 vectors a frame instead of one per Gaussian.
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  w0;         // [H, 3C + 126] f32
    F32In  b0;         // [H] f32
    F32In  pose6d;     // [21, 6] f32 first two rows of each body joint's rotation
    U32In  ring;       // [22, 21] u32 4-ring masks
    F32Buf h_pose;     // out [22, H] f32
    uint channels;
    uint hidden;
} pc;

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint H = pc.hidden, IN = 3u * pc.channels + 126u;
    if (t >= 22u * H) return;
    uint d = t / H, o = t % H;
    float s = pc.b0.v[o];
    for (uint j = 0u; j < 21u; j++) {
        if (pc.ring.v[d * 21u + j] == 0u) continue;
        for (uint k = 0u; k < 6u; k++) s += pc.w0.v[o * IN + 3u * pc.channels + 6u * j + k] * pc.pose6d.v[6u * j + k];
    }
    pc.h_pose.v[t] = s;
}
