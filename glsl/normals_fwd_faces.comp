#version 460
//! normals_fwd_faces: one invocation gives one triangle its edge cross product (b - a) x (c - a),
//! twice its area along its normal, for `normals_fwd` to sum at its vertices. Computed once a
//! triangle instead of once a corner: `normals_fwd` then fetches one vec4 an incident face where
//! it fetched the face's corners and their three positions.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  positions;     // [N,3] f32 posed vertices
    U32In  faces;         // [F,3] u32
    Vec4Buf face_cross;   // out [F] vec4 the cross product, w = 0
    uint faces_count;
    uint _pad;
} pc;

// TEXELS: floats per texel of `positions_t`, 3 (one R32G32B32 texel a vertex, where the device
// has them) or 1.
layout(constant_id = 0) const uint POS_TEXEL = 1u;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): the mesh read as texels (one gather for eight
// lanes on lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer positions_t;  // [N,3] f32
layout(set = 0, binding = 1) uniform utextureBuffer faces_t;     // [F,4] u32 corners and a pad (`faces4`)
const bool VEC3 = POS_TEXEL == 3u;
#include "common/texel_vec3.glsl"
vec3 pos(uint i) { return fetch3(positions_t, i); }
uvec3 face(uint f) { return texelFetch(faces_t, int(f)).xyz; }
#else
vec3 pos(uint i) { return vec3(pc.positions.v[3u * i], pc.positions.v[3u * i + 1u], pc.positions.v[3u * i + 2u]); }
uvec3 face(uint f) { return uvec3(pc.faces.v[3u * f], pc.faces.v[3u * f + 1u], pc.faces.v[3u * f + 2u]); }
#endif

void main() {
    uint f = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (f >= pc.faces_count) return;
    uvec3 t = face(f);
    vec3 a = pos(t.x), b = pos(t.y), c = pos(t.z);
    pc.face_cross.v[f] = vec4(cross(b - a, c - a), 0.0);
}
