#version 460
//! mesh_mask: one invocation takes one (triangle, block of `rows` pixel rows) of a mesh
//! rasterised as a coverage mask (the release's `pix_to_face != -1` for the SMPL-X hand and
//! eye meshes): it projects the triangle's three vertices through the camera (x_cam = R x + t,
//! pinhole) and sets mask = 1 on each pixel of its rows whose centre lies inside it, edges
//! included, either winding. Every writer writes the same 1, so overlapping triangles need no
//! order. A triangle with a vertex at z <= near, or of no area, covers nothing. Blocks of rows
//! rather than single rows: most triangles span a row or two, and each invocation's cost is
//! mostly the projection. The host picks `rows` so that a block's loops stay within lavapipe's
//! 65,535 iterations (rows x (width + 1)); invocations go block-major, so the lanes of a
//! vector share a block and leave together when none of their triangles reaches it.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  verts;        // [V,3] f32 vertices
    U32In  tris;         // [T,3] u32 vertex indices
    F32Buf mask;         // out [H,W] f32: 1 where covered (the caller zeroes it)
    float rot[9];        // world to camera, row-major
    float trans[3];
    float fx;
    float fy;
    float cx;
    float cy;
    float near;
    uint t;
    uint width;
    uint height;
    uint rows;           // pixel rows a block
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

// Twice the signed area of (a, b, p).
float edge(vec2 a, vec2 b, vec2 p) {
    return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
}

void main() {
    uint e = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint blocks = (pc.height + pc.rows - 1u) / pc.rows;
    if (e >= pc.t * blocks) return;
    uint tri = e % pc.t, block = e / pc.t;
    bool ok0, ok1, ok2;
    vec2 a = project(corner(3u * tri), ok0);
    vec2 b = project(corner(3u * tri + 1u), ok1);
    vec2 c = project(corner(3u * tri + 2u), ok2);
    float area = edge(a, b, c);
    if (!(ok0 && ok1 && ok2) || area == 0.0) return;
    // Pixel centres x + 0.5 within the triangle's box, clipped to the image.
    float lo = max(ceil(min(a.x, min(b.x, c.x)) - 0.5), 0.0);
    float hi = min(floor(max(a.x, max(b.x, c.x)) - 0.5), float(pc.width) - 1.0);
    if (hi < lo) return;
    float y_lo = min(a.y, min(b.y, c.y)), y_hi = max(a.y, max(b.y, c.y));
    float s = sign(area);
    uint first = block * pc.rows;
    uint last = min(first + pc.rows, pc.height);
    if (float(last) - 0.5 < y_lo || float(first) + 0.5 > y_hi) return;
    for (uint row = first; row < last; row++) {
        float y = float(row) + 0.5;
        if (y < y_lo || y > y_hi) continue;
        for (uint x = uint(lo); x <= uint(hi); x++) {
            vec2 p = vec2(float(x) + 0.5, y);
            if (s * edge(b, c, p) >= 0.0 && s * edge(c, a, p) >= 0.0 && s * edge(a, b, p) >= 0.0) pc.mask.v[row * pc.width + x] = 1.0;
        }
    }
}
