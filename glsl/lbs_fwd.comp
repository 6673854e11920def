#version 460
//! lbs_fwd: one invocation moves one Gaussian: its canonical mean plus offset, blended through
//! its eight (joint, weight) influences' transforms FK(pose) FK(canonical)^-1 (translation
//! included), gives its posed mean.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
// TEXELS: `means_t` and `offsets_t` are vec3 texels (`Texels::features(_, 3)` where the device
// has them: one fetch a mean instead of three).
layout(constant_id = 0) const bool VEC3 = false;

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

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): every input read as texels, since on lavapipe
// 22.3 a texel fetch of eight lanes is one gather and a storage load a loop over the lanes; the
// influences blended without a branch (a zero weight adds zero), as divergent branches cost
// masked copies of the live state there.
layout(set = 0, binding = 0) uniform textureBuffer means_t;     // [N,3] f32
layout(set = 0, binding = 1) uniform textureBuffer offsets_t;   // [N,3] f32 (means again for none)
layout(set = 0, binding = 2) uniform utextureBuffer joints_t;   // [N,2] uvec4
layout(set = 0, binding = 3) uniform textureBuffer weights_t;   // [N,2] vec4
layout(set = 0, binding = 4) uniform textureBuffer rows_t;      // [55,3] vec4 transform rows

vec3 load3(uint i) {
    if (VEC3) return texelFetch(means_t, int(i)).xyz;
    return vec3(texelFetch(means_t, int(3u * i)).x, texelFetch(means_t, int(3u * i + 1u)).x, texelFetch(means_t, int(3u * i + 2u)).x);
}
vec3 offset3(uint i) {
    if (VEC3) return texelFetch(offsets_t, int(i)).xyz;
    return vec3(texelFetch(offsets_t, int(3u * i)).x, texelFetch(offsets_t, int(3u * i + 1u)).x, texelFetch(offsets_t, int(3u * i + 2u)).x);
}
uvec4 joints4(uint at) { return texelFetch(joints_t, int(at)); }
vec4 weights4(uint at) { return texelFetch(weights_t, int(at)); }
vec3 apply(uint j, vec3 x) {
    vec4 h = vec4(x, 1.0);
    return vec3(dot(texelFetch(rows_t, int(3u * j)), h), dot(texelFetch(rows_t, int(3u * j + 1u)), h), dot(texelFetch(rows_t, int(3u * j + 2u)), h));
}
#else
vec3 load3(uint i) { return vec3(pc.means.v[3u * i], pc.means.v[3u * i + 1u], pc.means.v[3u * i + 2u]); }
vec3 offset3(uint i) { return vec3(pc.offsets.v[3u * i], pc.offsets.v[3u * i + 1u], pc.offsets.v[3u * i + 2u]); }
uvec4 joints4(uint at) { return pc.joints.v[at]; }
vec4 weights4(uint at) { return pc.weights.v[at]; }
vec3 apply(uint j, vec3 x) {
    uint b = 12u * j;
    return vec3(
        pc.transforms.v[b] * x.x + pc.transforms.v[b + 1u] * x.y + pc.transforms.v[b + 2u] * x.z + pc.transforms.v[b + 3u],
        pc.transforms.v[b + 4u] * x.x + pc.transforms.v[b + 5u] * x.y + pc.transforms.v[b + 6u] * x.z + pc.transforms.v[b + 7u],
        pc.transforms.v[b + 8u] * x.x + pc.transforms.v[b + 9u] * x.y + pc.transforms.v[b + 10u] * x.z + pc.transforms.v[b + 11u]);
}
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 x = load3(i);
    if (uint64_t(pc.offsets) != 0ul) x += offset3(i);
    vec3 p = vec3(0.0);
    for (uint h = 0u; h < 2u; h++) {
        uvec4 j = joints4(2u * i + h);
        vec4 w = weights4(2u * i + h);
        for (uint k = 0u; k < 4u; k++) {
#ifdef TEXELS
            p += w[k] * apply(j[k], x);
#else
            if (w[k] != 0.0) p += w[k] * apply(j[k], x);
#endif
        }
    }
    pc.posed.v[3u * i] = p.x;
    pc.posed.v[3u * i + 1u] = p.y;
    pc.posed.v[3u * i + 2u] = p.z;
}
