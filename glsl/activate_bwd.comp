#version 460
//! activate_bwd: one invocation takes one activated value's gradient back to its raw
//! parameter: exp' = exp, sigmoid' = s (1 - s), from the activated value itself.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  activated;  // [n] f32 from activate_fwd
    F32In  v_out;      // [n] f32 gradient on the activated value
    F32Buf v_raw;      // out [n] f32
    uint n;
    uint mode;         // 0: exp, 1: sigmoid
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    float y = pc.activated.v[i];
    pc.v_raw.v[i] = pc.v_out.v[i] * (pc.mode == 0u ? y : y * (1.0 - y));
}
