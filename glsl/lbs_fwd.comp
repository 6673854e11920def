#version 460
//! lbs_fwd: one invocation moves one Gaussian: its canonical mean plus offset, blended through
//! its eight (joint, weight) influences' transforms FK(pose) FK(canonical)^-1 (translation
//! included), gives its posed mean.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  means;        // [N,3] f32 canonical means
    F32In  offsets;      // [N,3] f32 canonical offsets, or 0 for none
    UVec4In  joints;     // [N,2] uvec4 influence joints
    Vec4In  weights;     // [N,2] vec4 influence weights (sum 1)
    F32In  transforms;   // [55,12] f32 row-major 3x4 per joint
    F32Buf posed;        // out [N,3] f32
    uint n;
    uint _pad;
} pc;

vec3 apply(uint j, vec3 x) {
    uint b = 12u * j;
    return vec3(
        pc.transforms.v[b] * x.x + pc.transforms.v[b + 1u] * x.y + pc.transforms.v[b + 2u] * x.z + pc.transforms.v[b + 3u],
        pc.transforms.v[b + 4u] * x.x + pc.transforms.v[b + 5u] * x.y + pc.transforms.v[b + 6u] * x.z + pc.transforms.v[b + 7u],
        pc.transforms.v[b + 8u] * x.x + pc.transforms.v[b + 9u] * x.y + pc.transforms.v[b + 10u] * x.z + pc.transforms.v[b + 11u]);
}

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 x = vec3(pc.means.v[3u * i], pc.means.v[3u * i + 1u], pc.means.v[3u * i + 2u]);
    if (uint64_t(pc.offsets) != 0ul) x += vec3(pc.offsets.v[3u * i], pc.offsets.v[3u * i + 1u], pc.offsets.v[3u * i + 2u]);
    vec3 p = vec3(0.0);
    for (uint h = 0u; h < 2u; h++) {
        uvec4 j = pc.joints.v[2u * i + h];
        vec4 w = pc.weights.v[2u * i + h];
        for (uint k = 0u; k < 4u; k++) {
            if (w[k] != 0.0) p += w[k] * apply(j[k], x);
        }
    }
    pc.posed.v[3u * i] = p.x;
    pc.posed.v[3u * i + 1u] = p.y;
    pc.posed.v[3u * i + 2u] = p.z;
}
