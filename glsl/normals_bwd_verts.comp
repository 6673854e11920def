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

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer positions_t;  // [N,3] f32
layout(set = 0, binding = 1) uniform utextureBuffer faces_t;     // [F,3] u32
layout(set = 0, binding = 2) uniform utextureBuffer adj_t;       // [N+1] u32 offsets
layout(set = 0, binding = 3) uniform utextureBuffer adj_faces_t; // [sum of degrees] u32
layout(set = 0, binding = 4) uniform textureBuffer v_cross_t;    // [F,3] f32
vec3 pos(uint i) { return vec3(texelFetch(positions_t, int(3u * i)).x, texelFetch(positions_t, int(3u * i + 1u)).x, texelFetch(positions_t, int(3u * i + 2u)).x); }
vec3 cross_grad(uint f) { return vec3(texelFetch(v_cross_t, int(3u * f)).x, texelFetch(v_cross_t, int(3u * f + 1u)).x, texelFetch(v_cross_t, int(3u * f + 2u)).x); }
uint face_vertex(uint at) { return texelFetch(faces_t, int(at)).x; }
uint adj_offset(uint i) { return texelFetch(adj_t, int(i)).x; }
uint adj_face(uint k) { return texelFetch(adj_faces_t, int(k)).x; }
#else
vec3 pos(uint i) { return vec3(pc.positions.v[3u * i], pc.positions.v[3u * i + 1u], pc.positions.v[3u * i + 2u]); }
vec3 cross_grad(uint f) { return vec3(pc.v_cross.v[3u * f], pc.v_cross.v[3u * f + 1u], pc.v_cross.v[3u * f + 2u]); }
uint face_vertex(uint at) { return pc.faces.v[at]; }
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
        uint ia = face_vertex(3u * f), ib = face_vertex(3u * f + 1u), ic = face_vertex(3u * f + 2u);
        vec3 a = pos(ia), b = pos(ib), c = pos(ic);
        vec3 v = cross_grad(f);
        // Selects, not branches: the same sums (a vertex is one corner of each incident face).
        g += i == ia ? cross(v, c - b) : vec3(0.0);
        g += i == ib ? cross(c - a, v) : vec3(0.0);
        g += i == ic ? cross(v, b - a) : vec3(0.0);
    }
    for (uint k = 0u; k < 3u; k++) pc.v_positions.v[3u * i + k] += g[k];
}
