#version 460
//! lbs_bwd_transforms_sum: one workgroup owns one joint and adds its 12 transform-gradient
//! values over the chunks of `lbs_bwd_transforms`, each invocation a fixed stride of chunks and
//! a shared-memory tree after, so the sum's order is fixed (deterministic).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1u; // one workgroup per joint
const uint JOINTS = 55u;

layout(push_constant, scalar) uniform Push {
    F32In  partial;      // [chunks,55,12] f32
    F32Buf v_transforms; // out [55,12] f32
    uint chunks;
    uint _pad;
} pc;

shared float sh[12][256];

void main() {
    uint joint = gl_WorkGroupID.x;
    uint t = gl_LocalInvocationID.x;
    float acc[12];
    for (uint k = 0u; k < 12u; k++) acc[k] = 0.0;
    for (uint c = t; c < pc.chunks; c += 256u) {
        uint at = (c * JOINTS + joint) * 12u;
        for (uint k = 0u; k < 12u; k++) acc[k] += pc.partial.v[at + k];
    }
    for (uint k = 0u; k < 12u; k++) sh[k][t] = acc[k];
    for (uint half_ = 128u; half_ > 0u; half_ >>= 1u) {
        barrier();
        if (t < half_) for (uint k = 0u; k < 12u; k++) sh[k][t] += sh[k][t + half_];
    }
    if (t < 12u) pc.v_transforms.v[12u * joint + t] = sh[t][0];
}
