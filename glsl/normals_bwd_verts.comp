#version 460
//! normals_bwd_verts: one invocation gathers, for one vertex, the gradient of every incident
//! triangle's cross product (b - a) x (c - a) with respect to that vertex, in a fixed order.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  positions;     // [N,3] f32
    U32In  faces;         // [F,3] u32
    U32In  adj_offsets;   // [N+1] u32
    U32In  adj_faces;     // [sum of degrees] u32
    F32In  v_cross;       // [F,3] f32 from normals_bwd_faces
    F32Buf v_positions;   // out [N,3] f32, added to
    uint n;
    uint _pad;
} pc;

// TEXELS: whether `positions_t` and `v_cross_t` are vec3 texels (R32G32B32, where the device
// has them: one fetch a vertex or face instead of three) or floats.
layout(constant_id = 0) const bool VEC3 = false;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer positions_t;  // [N,3] f32
layout(set = 0, binding = 1) uniform utextureBuffer faces_t;     // [F,4] u32 corners and a pad (`faces4`)
layout(set = 0, binding = 2) uniform utextureBuffer adj_t;       // [N+1] u32 offsets
layout(set = 0, binding = 3) uniform utextureBuffer adj_faces_t; // [sum of degrees] u32
layout(set = 0, binding = 4) uniform textureBuffer v_cross_t;    // [F,3] f32
vec3 pos(uint i) {
    if (VEC3) return texelFetch(positions_t, int(i)).xyz;
    return vec3(texelFetch(positions_t, int(3u * i)).x, texelFetch(positions_t, int(3u * i + 1u)).x, texelFetch(positions_t, int(3u * i + 2u)).x);
}
vec3 cross_grad(uint f) {
    if (VEC3) return texelFetch(v_cross_t, int(f)).xyz;
    return vec3(texelFetch(v_cross_t, int(3u * f)).x, texelFetch(v_cross_t, int(3u * f + 1u)).x, texelFetch(v_cross_t, int(3u * f + 2u)).x);
}
uvec3 face(uint f) { return texelFetch(faces_t, int(f)).xyz; }
uint adj_offset(uint i) { return texelFetch(adj_t, int(i)).x; }
uint adj_face(uint k) { return texelFetch(adj_faces_t, int(k)).x; }
#else
vec3 pos(uint i) { return vec3(pc.positions.v[3u * i], pc.positions.v[3u * i + 1u], pc.positions.v[3u * i + 2u]); }
vec3 cross_grad(uint f) { return vec3(pc.v_cross.v[3u * f], pc.v_cross.v[3u * f + 1u], pc.v_cross.v[3u * f + 2u]); }
uvec3 face(uint f) { return uvec3(pc.faces.v[3u * f], pc.faces.v[3u * f + 1u], pc.faces.v[3u * f + 2u]); }
uint adj_offset(uint i) { return pc.adj_offsets.v[i]; }
uint adj_face(uint k) { return pc.adj_faces.v[k]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 g = vec3(0.0);
    uint end = adj_offset(i + 1u);
    for (uint k = adj_offset(i); k < end; k++) {
        uint f = adj_face(k);
        uvec3 t = face(f);
        uint ia = t.x, ib = t.y, ic = t.z;
        vec3 a = pos(ia), b = pos(ib), c = pos(ic);
        vec3 v = cross_grad(f);
        // Selects, not branches: the same sums (a vertex is one corner of each incident face).
        g += i == ia ? cross(v, c - b) : vec3(0.0);
        g += i == ib ? cross(c - a, v) : vec3(0.0);
        g += i == ic ? cross(v, b - a) : vec3(0.0);
    }
    for (uint k = 0u; k < 3u; k++) pc.v_positions.v[3u * i + k] += g[k];
}
