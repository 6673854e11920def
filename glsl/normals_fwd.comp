#version 460
//! normals_fwd: one invocation gives one vertex (one Gaussian) its area-weighted normal: the
//! sum of its incident triangles' edge cross products (twice their areas along their normals),
//! normalised. The unnormalised sum is kept for the backward.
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

vec3 pos(uint i) { return vec3(pc.positions.v[3u * i], pc.positions.v[3u * i + 1u], pc.positions.v[3u * i + 2u]); }

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 u = vec3(0.0);
    for (uint k = pc.adj_offsets.v[i]; k < pc.adj_offsets.v[i + 1u]; k++) {
        uint f = pc.adj_faces.v[k];
        vec3 a = pos(pc.faces.v[3u * f]), b = pos(pc.faces.v[3u * f + 1u]), c = pos(pc.faces.v[3u * f + 2u]);
        u += cross(b - a, c - a);
    }
    float len = length(u);
    vec3 n = len > 0.0 ? u / len : vec3(0.0);
    for (uint k = 0u; k < 3u; k++) {
        pc.normals.v[3u * i + k] = n[k];
        pc.raw.v[3u * i + k] = u[k];
    }
}
