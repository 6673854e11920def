#version 460
//! normals_bwd_faces: one invocation sums, for one triangle, the gradients of the unnormalised
//! normals of its three vertices: the gradient of its edge cross product.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  v_normals;   // [N,3] f32 gradient on the unit normals
    F32In  raw;         // [N,3] f32 unnormalised sums from normals_fwd
    U32In  faces;       // [F,3] u32
    F32Buf v_cross;     // out [F,3] f32
    uint faces_count;
    uint _pad;
} pc;

// TEXELS: whether `v_normals_t` and `raw_t` are vec3 texels (R32G32B32, where the device has
// them: one fetch a vertex instead of three) or floats.
layout(constant_id = 0) const bool VEC3 = false;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes), no branch.
layout(set = 0, binding = 0) uniform textureBuffer v_normals_t;  // [N,3] f32
layout(set = 0, binding = 1) uniform textureBuffer raw_t;        // [N,3] f32
layout(set = 0, binding = 2) uniform utextureBuffer faces_t;     // [F,4] u32 corners and a pad (`faces4`)
vec3 raw3(uint i) {
    if (VEC3) return texelFetch(raw_t, int(i)).xyz;
    return vec3(texelFetch(raw_t, int(3u * i)).x, texelFetch(raw_t, int(3u * i + 1u)).x, texelFetch(raw_t, int(3u * i + 2u)).x);
}
vec3 grad3(uint i) {
    if (VEC3) return texelFetch(v_normals_t, int(i)).xyz;
    return vec3(texelFetch(v_normals_t, int(3u * i)).x, texelFetch(v_normals_t, int(3u * i + 1u)).x, texelFetch(v_normals_t, int(3u * i + 2u)).x);
}
uvec3 face(uint f) { return texelFetch(faces_t, int(f)).xyz; }
#else
vec3 raw3(uint i) { return vec3(pc.raw.v[3u * i], pc.raw.v[3u * i + 1u], pc.raw.v[3u * i + 2u]); }
vec3 grad3(uint i) { return vec3(pc.v_normals.v[3u * i], pc.v_normals.v[3u * i + 1u], pc.v_normals.v[3u * i + 2u]); }
uvec3 face(uint f) { return uvec3(pc.faces.v[3u * f], pc.faces.v[3u * f + 1u], pc.faces.v[3u * f + 2u]); }
#endif

vec3 v_raw(uint i) {
    vec3 u = raw3(i);
    vec3 g = grad3(i);
    float len = length(u);
    vec3 n = u / len;
    return len == 0.0 ? vec3(0.0) : (g - n * dot(n, g)) / len;
}

void main() {
    uint f = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (f >= pc.faces_count) return;
    uvec3 t = face(f);
    vec3 s = v_raw(t.x) + v_raw(t.y) + v_raw(t.z);
    for (uint k = 0u; k < 3u; k++) pc.v_cross.v[3u * f + k] = s[k];
}
