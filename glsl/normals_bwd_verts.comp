#version 460
//! normals_bwd_verts: one invocation gathers, for one vertex, the gradient of every incident
//! triangle's cross product (b - a) x (c - a) with respect to that vertex (normals_bwd_faces'
//! corner gradients), in a fixed order: the triangles', corner by corner.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32In  adj_offsets;   // [N+1] u32 CSR of incident corners
    U32In  adj_corners;   // [3F] u32 3 f + k for corner k of face f, in face order
    Vec4In v_corner;      // [3F] vec4 from normals_bwd_faces
    F32Buf v_positions;   // out [N,3] f32, added to
    uint n;
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform utextureBuffer adj_t;          // [N+1] u32 offsets
layout(set = 0, binding = 1) uniform utextureBuffer adj_corners_t;  // [3F] u32
layout(set = 0, binding = 2) uniform textureBuffer v_corner_t;      // [3F] vec4
uint adj_offset(uint i) { return texelFetch(adj_t, int(i)).x; }
uint adj_corner(uint k) { return texelFetch(adj_corners_t, int(k)).x; }
vec3 corner_grad(uint c) { return texelFetch(v_corner_t, int(c)).xyz; }
#else
uint adj_offset(uint i) { return pc.adj_offsets.v[i]; }
uint adj_corner(uint k) { return pc.adj_corners.v[k]; }
vec3 corner_grad(uint c) { return pc.v_corner.v[c].xyz; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 g = vec3(0.0);
    uint end = adj_offset(i + 1u);
    for (uint k = adj_offset(i); k < end; k++) g += corner_grad(adj_corner(k));
    for (uint k = 0u; k < 3u; k++) pc.v_positions.v[3u * i + k] += g[k];
}
