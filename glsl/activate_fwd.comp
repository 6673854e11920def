#version 460
//! activate_fwd: one invocation maps one raw parameter to what the renderer reads:
//! exp (log-sigma to sigma) or sigmoid (logit to opacity or colour). Two neighbouring values an
//! invocation, loaded and stored as 64-bit pairs (llvmpipe 22.3 loads and stores per lane and
//! component); an odd count's last value alone.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 512u;   // values, two an invocation

layout(push_constant, scalar) uniform Push {
    F32In  raw;     // [n] f32
    F32Buf out_;    // out [n] f32
    uint n;
    uint mode;      // 0: exp, 1: sigmoid
} pc;

float act(float x) { return pc.mode == 0u ? exp(x) : 1.0 / (1.0 + exp(-x)); }

void main() {
    uint i = 2u * (flat_workgroup() * 256u + gl_LocalInvocationID.x);
    if (i >= pc.n) return;
    if (i + 1u < pc.n) {
        vec2 x = load_pair(uint64_t(pc.raw), i);
        store_pair(uint64_t(pc.out_), i, vec2(act(x.x), act(x.y)));
    } else {
        pc.out_.v[i] = act(pc.raw.v[i]);
    }
}
