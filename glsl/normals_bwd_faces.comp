#version 460
//! normals_bwd_faces: one invocation sums, for one triangle, the gradients of the unnormalised
//! normals of its three vertices: the gradient of its edge cross product.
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

vec3 v_raw(uint i) {
    vec3 u = vec3(pc.raw.v[3u * i], pc.raw.v[3u * i + 1u], pc.raw.v[3u * i + 2u]);
    vec3 g = vec3(pc.v_normals.v[3u * i], pc.v_normals.v[3u * i + 1u], pc.v_normals.v[3u * i + 2u]);
    float len = length(u);
    if (len == 0.0) return vec3(0.0);
    vec3 n = u / len;
    return (g - n * dot(n, g)) / len;
}

void main() {
    uint f = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (f >= pc.faces_count) return;
    vec3 s = v_raw(pc.faces.v[3u * f]) + v_raw(pc.faces.v[3u * f + 1u]) + v_raw(pc.faces.v[3u * f + 2u]);
    for (uint k = 0u; k < 3u; k++) pc.v_cross.v[3u * f + k] = s[k];
}
