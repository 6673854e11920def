#version 460
//! activate_fwd: one invocation maps one raw parameter to what the renderer reads:
//! exp (log-sigma to sigma) or sigmoid (logit to opacity or colour).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  raw;     // [n] f32
    F32Buf out_;    // out [n] f32
    uint n;
    uint mode;      // 0: exp, 1: sigmoid
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    float x = pc.raw.v[i];
    pc.out_.v[i] = pc.mode == 0u ? exp(x) : 1.0 / (1.0 + exp(-x));
}
