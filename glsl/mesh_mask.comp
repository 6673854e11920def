#version 460
//! mesh_mask: one invocation takes one (triangle, block of `rows` pixel rows) of a mesh
//! rasterised as a coverage mask (the release's `pix_to_face != -1` for the SMPL-X hand and
//! eye meshes): from the triangle's projected corners and columns (mesh_mask_setup) it sets
//! mask = 1 on each pixel of its rows whose centre lies inside it, edges included, either
//! winding. Every writer writes the same 1, so overlapping triangles need no order. Blocks of
//! rows rather than single rows: most triangles span a row or two. The host picks `rows` so
//! that a block's loops stay within lavapipe's 65,535 iterations (rows x (width + 1));
//! invocations go block-major, so the lanes of a vector share a block and leave together when
//! none of their triangles reaches it.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/triangle.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    Vec4In screen;       // [T,2] vec4 from mesh_mask_setup: corners a, b; c, first and last column
    F32Buf mask;         // out [H,W] f32: 1 where covered (the caller zeroes it)
    uint t;
    uint width;
    uint height;
    uint rows;           // pixel rows a block
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): the triangles read as texels (one gather for
// eight lanes on lavapipe 22.3, where a storage load loops over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer screen_t;   // [T,2] vec4
vec4 screen(uint at) { return texelFetch(screen_t, int(at)); }
#else
vec4 screen(uint at) { return pc.screen.v[at]; }
#endif


void main() {
    uint e = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint blocks = (pc.height + pc.rows - 1u) / pc.rows;
    if (e >= pc.t * blocks) return;
    uint tri = e % pc.t, block = e / pc.t;
    vec4 ab = screen(2u * tri), rest = screen(2u * tri + 1u);
    vec2 a = ab.xy, b = ab.zw, c = rest.xy;
    // Pixel centres x + 0.5 within the triangle's box, clipped to the image (empty where it
    // covers nothing).
    float lo = rest.z, hi = rest.w;
    if (hi < lo) return;
    float y_lo = min(a.y, min(b.y, c.y)), y_hi = max(a.y, max(b.y, c.y));
    uint first = block * pc.rows;
    uint last = min(first + pc.rows, pc.height);
    if (float(last) - 0.5 < y_lo || float(first) + 0.5 > y_hi) return;
    float s = sign(edge(a, b, c));
    for (uint row = first; row < last; row++) {
        float y = float(row) + 0.5;
        if (y < y_lo || y > y_hi) continue;
        for (uint x = uint(lo); x <= uint(hi); x++) {
            vec2 p = vec2(float(x) + 0.5, y);
            if (s * edge(b, c, p) >= 0.0 && s * edge(c, a, p) >= 0.0 && s * edge(a, b, p) >= 0.0) pc.mask.v[row * pc.width + x] = 1.0;
        }
    }
}
