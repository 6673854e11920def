#version 460
//! normals_fwd: one invocation gives one vertex (one Gaussian) its area-weighted normal: the
//! sum of its incident triangles' edge cross products (twice their areas along their normals),
//! normalised. The unnormalised sum is kept for the backward.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  positions;     // [N,3] f32 posed vertices
    U32In  faces;         // [F,3] u32
    U32In  adj_offsets;   // [N+1] u32 CSR of incident faces
    U32In  adj_faces;     // [sum of degrees] u32
    F32Buf normals;       // out [N,3] f32 unit normals
    F32Buf raw;           // out [N,3] f32 unnormalised sums
    uint n;
    uint _pad;
} pc;

// TEXELS: floats per texel of `positions_t`, 3 (one R32G32B32 texel a vertex, where the device
// has them: a third of the fetches) or 1.
layout(constant_id = 0) const uint POS_TEXEL = 1u;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): the mesh read as texels (one gather for eight
// lanes on lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer positions_t;  // [N,3] f32
layout(set = 0, binding = 1) uniform utextureBuffer faces_t;     // [F,4] u32 corners and a pad (`faces4`)
layout(set = 0, binding = 2) uniform utextureBuffer adj_t;       // [N+1] u32 offsets
layout(set = 0, binding = 3) uniform utextureBuffer adj_faces_t; // [sum of degrees] u32
vec3 pos(uint i) {
    if (POS_TEXEL == 3u) return texelFetch(positions_t, int(i)).xyz;
    return vec3(texelFetch(positions_t, int(3u * i)).x, texelFetch(positions_t, int(3u * i + 1u)).x, texelFetch(positions_t, int(3u * i + 2u)).x);
}
// A face's three corners in one uvec4 texel (three fetches as [F,3]).
uvec3 face(uint f) { return texelFetch(faces_t, int(f)).xyz; }
uint adj_offset(uint i) { return texelFetch(adj_t, int(i)).x; }
uint adj_face(uint k) { return texelFetch(adj_faces_t, int(k)).x; }
#else
vec3 pos(uint i) { return vec3(pc.positions.v[3u * i], pc.positions.v[3u * i + 1u], pc.positions.v[3u * i + 2u]); }
uvec3 face(uint f) { return uvec3(pc.faces.v[3u * f], pc.faces.v[3u * f + 1u], pc.faces.v[3u * f + 2u]); }
uint adj_offset(uint i) { return pc.adj_offsets.v[i]; }
uint adj_face(uint k) { return pc.adj_faces.v[k]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 u = vec3(0.0);
    uint end = adj_offset(i + 1u);
    for (uint k = adj_offset(i); k < end; k++) {
        uvec3 t = face(adj_face(k));
        vec3 a = pos(t.x), b = pos(t.y), c = pos(t.z);
        u += cross(b - a, c - a);
    }
    float len = length(u);
    vec3 n = len > 0.0 ? u / len : vec3(0.0);
    for (uint k = 0u; k < 3u; k++) {
        pc.normals.v[3u * i + k] = n[k];
        pc.raw.v[3u * i + k] = u[k];
    }
}
