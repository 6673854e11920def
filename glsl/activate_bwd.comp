#version 460
//! activate_bwd: one invocation takes one activated value's gradient back to its raw
//! parameter: exp' = exp, sigmoid' = s (1 - s), from the activated value itself. Two
//! neighbouring values an invocation, as 64-bit pairs (see activate_fwd).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 512u;   // values, two an invocation

layout(push_constant, scalar) uniform Push {
    F32In  activated;  // [n] f32 from activate_fwd
    F32In  v_out;      // [n] f32 gradient on the activated value
    F32Buf v_raw;      // out [n] f32
    uint n;
    uint mode;         // 0: exp, 1: sigmoid
} pc;

vec2 slope(vec2 y) { return pc.mode == 0u ? y : y * (1.0 - y); }

void main() {
    uint i = 2u * (flat_workgroup() * 256u + gl_LocalInvocationID.x);
    if (i >= pc.n) return;
    if (i + 1u < pc.n) {
        vec2 y = load_pair(uint64_t(pc.activated), i);
        store_pair(uint64_t(pc.v_raw), i, load_pair(uint64_t(pc.v_out), i) * slope(y));
    } else {
        pc.v_raw.v[i] = pc.v_out.v[i] * slope(vec2(pc.activated.v[i])).x;
    }
}
