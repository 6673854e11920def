#version 460
//! mesh_mask: one invocation takes one (triangle, block of ROWS pixel rows) of a mesh
//! rasterised as a coverage mask (the release's `pix_to_face != -1` for the SMPL-X hand and
//! eye meshes): it projects the triangle's three vertices through the camera (x_cam = R x + t,
//! pinhole) and sets mask = 1 on each pixel of its rows whose centre lies inside it, edges
//! included, either winding. Every writer writes the same 1, so overlapping triangles need no
//! order. A triangle with a vertex at z <= near, or of no area, covers nothing. Blocks of rows
//! rather than single rows: most triangles span a row or two, and each invocation's cost is
//! mostly the projection (one per row before: 2.2 s of a 152k-Gaussian training step on
//! lavapipe). A block is at most ROWS x `width` iterations (lavapipe stops an invocation's loops
//! after 65,535: widths up to 8,191).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ROWS = 8u;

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
} pc;

vec2 project(uint v, out bool ok) {
    vec3 x = vec3(pc.verts.v[3u * v], pc.verts.v[3u * v + 1u], pc.verts.v[3u * v + 2u]);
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
    uint blocks = (pc.height + ROWS - 1u) / ROWS;
    if (e >= pc.t * blocks) return;
    uint tri = e / blocks, block = e % blocks;
    bool ok0, ok1, ok2;
    vec2 a = project(pc.tris.v[3u * tri], ok0);
    vec2 b = project(pc.tris.v[3u * tri + 1u], ok1);
    vec2 c = project(pc.tris.v[3u * tri + 2u], ok2);
    float area = edge(a, b, c);
    if (!(ok0 && ok1 && ok2) || area == 0.0) return;
    // Pixel centres x + 0.5 within the triangle's box, clipped to the image.
    float lo = max(ceil(min(a.x, min(b.x, c.x)) - 0.5), 0.0);
    float hi = min(floor(max(a.x, max(b.x, c.x)) - 0.5), float(pc.width) - 1.0);
    if (hi < lo) return;
    float y_lo = min(a.y, min(b.y, c.y)), y_hi = max(a.y, max(b.y, c.y));
    float s = sign(area);
    uint last = min(block * ROWS + ROWS, pc.height);
    for (uint row = block * ROWS; row < last; row++) {
        float y = float(row) + 0.5;
        if (y < y_lo || y > y_hi) continue;
        for (uint x = uint(lo); x <= uint(hi); x++) {
            vec2 p = vec2(float(x) + 0.5, y);
            if (s * edge(b, c, p) >= 0.0 && s * edge(c, a, p) >= 0.0 && s * edge(a, b, p) >= 0.0) pc.mask.v[row * pc.width + x] = 1.0;
        }
    }
}
