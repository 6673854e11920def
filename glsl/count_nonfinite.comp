#version 460
//! count_nonfinite: one invocation checks one value and counts NaN and infinities, so a
//! tensor can be reported by name before it spreads through the optimiser.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  src;      // [n] f32
    U32Buf count;    // [1] u32, accumulated
    uint n;
    uint _pad;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    float x = pc.src.v[i];
    if (isnan(x) || isinf(x)) atomicAdd(pc.count.v[0], 1u);
}
