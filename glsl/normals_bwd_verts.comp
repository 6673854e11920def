#version 460
//! normals_bwd_verts: one invocation gathers, for one vertex, the gradient of every incident
//! triangle's cross product (b - a) x (c - a) with respect to that vertex, in a fixed order.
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

vec3 pos(uint i) { return vec3(pc.positions.v[3u * i], pc.positions.v[3u * i + 1u], pc.positions.v[3u * i + 2u]); }

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 g = vec3(0.0);
    for (uint k = pc.adj_offsets.v[i]; k < pc.adj_offsets.v[i + 1u]; k++) {
        uint f = pc.adj_faces.v[k];
        uint ia = pc.faces.v[3u * f], ib = pc.faces.v[3u * f + 1u], ic = pc.faces.v[3u * f + 2u];
        vec3 a = pos(ia), b = pos(ib), c = pos(ic);
        vec3 v = vec3(pc.v_cross.v[3u * f], pc.v_cross.v[3u * f + 1u], pc.v_cross.v[3u * f + 2u]);
        if (i == ia) g += cross(v, c - b);
        if (i == ib) g += cross(c - a, v);
        if (i == ic) g += cross(v, b - a);
    }
    for (uint k = 0u; k < 3u; k++) pc.v_positions.v[3u * i + k] += g[k];
}
