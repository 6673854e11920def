#version 460
//! lbs_bwd: one invocation takes one Gaussian's posed-mean gradient back to its canonical mean
//! (and offset, the same): the weighted sum of its influences' transposed rotations applied to
//! it. The joint transforms' gradient is lbs_bwd_transforms.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
// TEXELS: `v_posed_t` is vec3 texels (`Texels::features(_, 3)` where the device has them).
layout(constant_id = 0) const bool VEC3 = false;

layout(push_constant, scalar) uniform Push {
    F32In  v_posed;      // [N,3] f32
    UVec4In  joints;     // [N,2] uvec4
    Vec4In  weights;     // [N,2] vec4
    F32In  transforms;   // [55,12] f32
    F32Buf v_means;      // out [N,3] f32
    uint n;
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes), influences without a branch (a
// zero weight adds zero).
layout(set = 0, binding = 0) uniform textureBuffer v_posed_t;   // [N,3] f32
layout(set = 0, binding = 1) uniform utextureBuffer joints_t;   // [N,2] uvec4
layout(set = 0, binding = 2) uniform textureBuffer weights_t;   // [N,2] vec4
layout(set = 0, binding = 3) uniform textureBuffer rows_t;      // [55,3] vec4 transform rows
vec3 grad3(uint i) {
    if (VEC3) return texelFetch(v_posed_t, int(i)).xyz;
    return vec3(texelFetch(v_posed_t, int(3u * i)).x, texelFetch(v_posed_t, int(3u * i + 1u)).x, texelFetch(v_posed_t, int(3u * i + 2u)).x);
}
uvec4 joints4(uint at) { return texelFetch(joints_t, int(at)); }
vec4 weights4(uint at) { return texelFetch(weights_t, int(at)); }
// R^T g from the rows (R's rows are the vec4s' xyz).
vec3 rotate_back(uint j, vec3 g) {
    return g.x * texelFetch(rows_t, int(3u * j)).xyz + g.y * texelFetch(rows_t, int(3u * j + 1u)).xyz + g.z * texelFetch(rows_t, int(3u * j + 2u)).xyz;
}
#else
vec3 grad3(uint i) { return vec3(pc.v_posed.v[3u * i], pc.v_posed.v[3u * i + 1u], pc.v_posed.v[3u * i + 2u]); }
uvec4 joints4(uint at) { return pc.joints.v[at]; }
vec4 weights4(uint at) { return pc.weights.v[at]; }
vec3 rotate_back(uint j, vec3 g) {
    uint b = 12u * j;
    return vec3(
        pc.transforms.v[b] * g.x + pc.transforms.v[b + 4u] * g.y + pc.transforms.v[b + 8u] * g.z,
        pc.transforms.v[b + 1u] * g.x + pc.transforms.v[b + 5u] * g.y + pc.transforms.v[b + 9u] * g.z,
        pc.transforms.v[b + 2u] * g.x + pc.transforms.v[b + 6u] * g.y + pc.transforms.v[b + 10u] * g.z);
}
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 g = grad3(i);
    vec3 out_ = vec3(0.0);
    for (uint h = 0u; h < 2u; h++) {
        uvec4 j = joints4(2u * i + h);
        vec4 w = weights4(2u * i + h);
        for (uint k = 0u; k < 4u; k++) {
#ifdef TEXELS
            out_ += w[k] * rotate_back(j[k], g);
#else
            if (w[k] != 0.0) out_ += w[k] * rotate_back(j[k], g);
#endif
        }
    }
    pc.v_means.v[3u * i] = out_.x;
    pc.v_means.v[3u * i + 1u] = out_.y;
    pc.v_means.v[3u * i + 2u] = out_.z;
}
