#version 460
//! lbs_bwd_transforms: one workgroup owns one joint and sums, over every Gaussian it
//! influences, weight * v_posed (x, 1)^T: the gradient of the joint's 3x4 transform. Each
//! invocation walks a fixed stride of Gaussians and a shared-memory tree adds them in a fixed
//! order, so the result is deterministic without atomics.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1u; // one workgroup per joint

layout(push_constant, scalar) uniform Push {
    F32In  v_posed;      // [N,3] f32
    F32In  means;        // [N,3] f32 canonical means
    F32In  offsets;      // [N,3] f32 or 0
    UVec4In  joints;     // [N,2] uvec4
    Vec4In  weights;     // [N,2] vec4
    F32Buf v_transforms; // out [55,12] f32
    uint n;
    uint _pad;
} pc;

shared float sh[12][256];

void main() {
    uint joint = gl_WorkGroupID.x;
    uint t = gl_LocalInvocationID.x;
    float acc[12];
    for (uint k = 0u; k < 12u; k++) acc[k] = 0.0;
    for (uint i = t; i < pc.n; i += 256u) {
        float w = 0.0;
        for (uint h = 0u; h < 2u; h++) {
            uvec4 j = pc.joints.v[2u * i + h];
            vec4 wv = pc.weights.v[2u * i + h];
            for (uint k = 0u; k < 4u; k++) if (j[k] == joint) w += wv[k];
        }
        if (w == 0.0) continue;
        vec3 x = vec3(pc.means.v[3u * i], pc.means.v[3u * i + 1u], pc.means.v[3u * i + 2u]);
        if (uint64_t(pc.offsets) != 0ul) x += vec3(pc.offsets.v[3u * i], pc.offsets.v[3u * i + 1u], pc.offsets.v[3u * i + 2u]);
        vec3 g = w * vec3(pc.v_posed.v[3u * i], pc.v_posed.v[3u * i + 1u], pc.v_posed.v[3u * i + 2u]);
        for (uint r = 0u; r < 3u; r++) {
            acc[4u * r] += g[r] * x.x;
            acc[4u * r + 1u] += g[r] * x.y;
            acc[4u * r + 2u] += g[r] * x.z;
            acc[4u * r + 3u] += g[r];
        }
    }
    for (uint k = 0u; k < 12u; k++) sh[k][t] = acc[k];
    for (uint half_ = 128u; half_ > 0u; half_ >>= 1u) {
        barrier();
        if (t < half_) for (uint k = 0u; k < 12u; k++) sh[k][t] += sh[k][t + half_];
    }
    if (t < 12u) pc.v_transforms.v[12u * joint + t] = sh[t][0];
}
