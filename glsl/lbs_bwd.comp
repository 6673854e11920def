#version 460
//! lbs_bwd: one invocation takes one Gaussian's posed-mean gradient back to its canonical mean
//! (and offset, the same): the weighted sum of its influences' transposed rotations applied to
//! it. The joint transforms' gradient is lbs_bwd_transforms.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  v_posed;      // [N,3] f32
    UVec4In  joints;     // [N,2] uvec4
    Vec4In  weights;     // [N,2] vec4
    F32In  transforms;   // [55,12] f32
    F32Buf v_means;      // out [N,3] f32
    uint n;
    uint _pad;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 g = vec3(pc.v_posed.v[3u * i], pc.v_posed.v[3u * i + 1u], pc.v_posed.v[3u * i + 2u]);
    vec3 out_ = vec3(0.0);
    for (uint h = 0u; h < 2u; h++) {
        uvec4 j = pc.joints.v[2u * i + h];
        vec4 w = pc.weights.v[2u * i + h];
        for (uint k = 0u; k < 4u; k++) {
            if (w[k] == 0.0) continue;
            uint b = 12u * j[k];
            // R^T g
            out_ += w[k] * vec3(
                pc.transforms.v[b] * g.x + pc.transforms.v[b + 4u] * g.y + pc.transforms.v[b + 8u] * g.z,
                pc.transforms.v[b + 1u] * g.x + pc.transforms.v[b + 5u] * g.y + pc.transforms.v[b + 9u] * g.z,
                pc.transforms.v[b + 2u] * g.x + pc.transforms.v[b + 6u] * g.y + pc.transforms.v[b + 10u] * g.z);
        }
    }
    pc.v_means.v[3u * i] = out_.x;
    pc.v_means.v[3u * i + 1u] = out_.y;
    pc.v_means.v[3u * i + 2u] = out_.z;
}
