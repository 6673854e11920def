#version 460
//! normals_bwd_faces: one invocation takes one triangle: the gradient s of its edge cross
//! product (b - a) x (c - a), the sum of its three vertices' unnormalised-normal gradients, and
//! from it the cross product's gradient with respect to each corner, which `normals_bwd_verts`
//! sums at the vertices. Computed once a triangle instead of once a corner: the vertex pass
//! then fetches one vec4 an incident corner where it fetched the face's corners, their three
//! positions and s.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  v_normals;   // [N,3] f32 gradient on the unit normals
    F32In  raw;         // [N,3] f32 unnormalised sums from normals_fwd
    F32In  positions;   // [N,3] f32
    U32In  faces;       // [F,3] u32
    Vec4Buf v_corner;   // out [F,3] vec4 the gradient at corner k of face f at 3 f + k, w = 0
    uint faces_count;
    uint _pad;
} pc;

// TEXELS: whether the [N,3] arrays are vec3 texels (R32G32B32, where the device has them: one
// fetch a vertex instead of three) or floats.
layout(constant_id = 0) const bool VEC3 = false;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (one gather for eight lanes on
// lavapipe 22.3, where a storage load loops over the lanes), no branch.
layout(set = 0, binding = 0) uniform textureBuffer v_normals_t;  // [N,3] f32
layout(set = 0, binding = 1) uniform textureBuffer raw_t;        // [N,3] f32
layout(set = 0, binding = 2) uniform textureBuffer positions_t;  // [N,3] f32
layout(set = 0, binding = 3) uniform utextureBuffer faces_t;     // [F,4] u32 corners and a pad (`faces4`)
#include "common/texel_vec3.glsl"
vec3 raw3(uint i) { return fetch3(raw_t, i); }
vec3 grad3(uint i) { return fetch3(v_normals_t, i); }
vec3 pos(uint i) { return fetch3(positions_t, i); }
uvec3 face(uint f) { return texelFetch(faces_t, int(f)).xyz; }
#else
vec3 raw3(uint i) { return vec3(pc.raw.v[3u * i], pc.raw.v[3u * i + 1u], pc.raw.v[3u * i + 2u]); }
vec3 grad3(uint i) { return vec3(pc.v_normals.v[3u * i], pc.v_normals.v[3u * i + 1u], pc.v_normals.v[3u * i + 2u]); }
vec3 pos(uint i) { return vec3(pc.positions.v[3u * i], pc.positions.v[3u * i + 1u], pc.positions.v[3u * i + 2u]); }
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
    vec3 a = pos(t.x), b = pos(t.y), c = pos(t.z);
    pc.v_corner.v[3u * f] = vec4(cross(s, c - b), 0.0);
    pc.v_corner.v[3u * f + 1u] = vec4(cross(c - a, s), 0.0);
    pc.v_corner.v[3u * f + 2u] = vec4(cross(s, b - a), 0.0);
}
