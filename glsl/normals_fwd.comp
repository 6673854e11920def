#version 460
//! normals_fwd: one invocation gives one vertex (one Gaussian) its area-weighted normal: the
//! sum of its incident triangles' edge cross products (twice their areas along their normals,
//! from `normals_fwd_faces`), normalised. The unnormalised sum is kept for the backward.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    Vec4In face_cross;    // [F] vec4 each triangle's cross product (normals_fwd_faces)
    U32In  adj_offsets;   // [N+1] u32 CSR of incident faces
    U32In  adj_faces;     // [sum of degrees] u32
    F32Buf normals;       // out [N,3] f32 unit normals
    F32Buf raw;           // out [N,3] f32 unnormalised sums
    uint n;
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): read as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer face_cross_t;  // [F] vec4
layout(set = 0, binding = 1) uniform utextureBuffer adj_t;        // [N+1] u32 offsets
layout(set = 0, binding = 2) uniform utextureBuffer adj_faces_t;  // [sum of degrees] u32
vec3 face_cross(uint f) { return texelFetch(face_cross_t, int(f)).xyz; }
uint adj_offset(uint i) { return texelFetch(adj_t, int(i)).x; }
uint adj_face(uint k) { return texelFetch(adj_faces_t, int(k)).x; }
#else
vec3 face_cross(uint f) { return pc.face_cross.v[f].xyz; }
uint adj_offset(uint i) { return pc.adj_offsets.v[i]; }
uint adj_face(uint k) { return pc.adj_faces.v[k]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 u = vec3(0.0);
    uint end = adj_offset(i + 1u);
    for (uint k = adj_offset(i); k < end; k++) u += face_cross(adj_face(k));
    float len = length(u);
    vec3 n = len > 0.0 ? u / len : vec3(0.0);
    for (uint k = 0u; k < 3u; k++) {
        pc.normals.v[3u * i + k] = n[k];
        pc.raw.v[3u * i + k] = u[k];
    }
}
