#version 460
//! mesh_mask_setup: one invocation takes one triangle of a mesh that `mesh_mask` rasterises:
//! it projects the three vertices through the camera (x_cam = R x + t, pinhole) and writes
//! the corners and the pixel columns of the triangle's box (centres x + 0.5, clipped to the
//! image), or an empty range where it covers nothing (a vertex at z <= near, no area, no
//! column). mesh_mask then takes (triangle, block of rows) pairs: each used to project the
//! triangle again, and most find it outside their block (on the avatar's hands and eyes the
//! projections were most of the mask's time).
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/triangle.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  verts;        // [V,3] f32 vertices
    U32In  tris;         // [T,3] u32 vertex indices
    Vec4Buf screen;      // out [T,2] vec4: (a.x, a.y, b.x, b.y), (c.x, c.y, first column, last column)
    float rot[9];        // world to camera, row-major
    float trans[3];
    float fx;
    float fy;
    float cx;
    float cy;
    float near;
    uint t;
    uint width;          // the image's (clips the columns)
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): the mesh read as texels (one gather for eight
// lanes on lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer verts_t;   // [V,3] f32
layout(set = 0, binding = 1) uniform utextureBuffer tris_t;   // [T,3] u32
vec3 vertex(uint v) { return vec3(texelFetch(verts_t, int(3u * v)).x, texelFetch(verts_t, int(3u * v + 1u)).x, texelFetch(verts_t, int(3u * v + 2u)).x); }
uint corner(uint at) { return texelFetch(tris_t, int(at)).x; }
#else
vec3 vertex(uint v) { return vec3(pc.verts.v[3u * v], pc.verts.v[3u * v + 1u], pc.verts.v[3u * v + 2u]); }
uint corner(uint at) { return pc.tris.v[at]; }
#endif

vec2 project(uint v, out bool ok) {
    vec3 x = vertex(v);
    vec3 p = vec3(pc.rot[0] * x.x + pc.rot[1] * x.y + pc.rot[2] * x.z + pc.trans[0],
                  pc.rot[3] * x.x + pc.rot[4] * x.y + pc.rot[5] * x.z + pc.trans[1],
                  pc.rot[6] * x.x + pc.rot[7] * x.y + pc.rot[8] * x.z + pc.trans[2]);
    ok = p.z > pc.near;
    return vec2(pc.fx * p.x / p.z + pc.cx, pc.fy * p.y / p.z + pc.cy);
}


void main() {
    uint tri = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (tri >= pc.t) return;
    bool ok0, ok1, ok2;
    vec2 a = project(corner(3u * tri), ok0);
    vec2 b = project(corner(3u * tri + 1u), ok1);
    vec2 c = project(corner(3u * tri + 2u), ok2);
    float area = edge(a, b, c);
    float lo = max(ceil(min(a.x, min(b.x, c.x)) - 0.5), 0.0);
    float hi = min(floor(max(a.x, max(b.x, c.x)) - 0.5), float(pc.width) - 1.0);
    // Covers nothing: the empty range (hi < lo) that mesh_mask skips.
    if (!(ok0 && ok1 && ok2) || area == 0.0 || !(hi >= lo)) { lo = 1.0; hi = 0.0; }
    pc.screen.v[2u * tri] = vec4(a, b);
    pc.screen.v[2u * tri + 1u] = vec4(c, lo, hi);
}
