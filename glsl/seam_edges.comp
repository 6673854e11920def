#version 460
//! seam_edges: one invocation takes a run of RUN pixels along x of the seam map (the training
//! render's canonical positions as colours, the release's `get_boundary`): kornia's normalised
//! Sobel (kernels / 8,
//! replicate border) on each of its three channels, the norm of (d/dx, d/dy) per channel, and
//! their mean above `threshold` marks an edge, except where the face mesh covers the pixel. The
//! run reads its 3 x (RUN + 2) neighbourhood once a channel (a pixel alone read 8 values).
//! Pixels whose coverage is above 0.9 also widen the mask's bounding box, which sizes the
//! dilation (seam_dilate): integer maxima, over the subgroup first and then one atomic a value
//! a subgroup, so the order does not matter. The coverage is the render's alpha, or a feature
//! channel (the face patch's: the face's own coverage).
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint RUN = 8u;   // pixels an invocation, along x

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 the render's features
    F32In  alpha;       // [H,W,alpha_stride] f32 its coverage at alpha_offset
    F32In  face;        // [H,W] f32 1 where the face mesh covers the pixel
    F32Buf edges;       // out [H,W] f32 0 / 1
    U32Buf bbox;        // [4] u32 max of (~x, ~y, x, y) over alpha > 0.9 (zeroed before)
    uint width;
    uint height;
    uint stride;
    uint offset;        // the seam map's first channel
    float threshold;
    uint alpha_stride;  // 1 for the render's alpha
    uint alpha_offset;
    uint _pad;
} pc;

float at(int x, int y, uint c) {
    uint xx = uint(clamp(x, 0, int(pc.width) - 1)), yy = uint(clamp(y, 0, int(pc.height) - 1));
    return pc.image.v[(yy * pc.width + xx) * pc.stride + pc.offset + c];
}

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint runs = (pc.width + RUN - 1u) / RUN;
    if (i >= runs * pc.height) return;
    uint y = i / runs, x0 = (i % runs) * RUN;
    float mag[RUN];
    [[unroll]] for (uint o = 0u; o < RUN; o++) mag[o] = 0.0;
    [[unroll]] for (uint c = 0u; c < 3u; c++) {
        // v[r][t]: row y - 1 + r, column x0 - 1 + t (replicated past the border).
        float v[3][RUN + 2u];
        [[unroll]] for (uint r = 0u; r < 3u; r++) {
            [[unroll]] for (uint t = 0u; t < RUN + 2u; t++) v[r][t] = at(int(x0 + t) - 1, int(y + r) - 1, c);
        }
        [[unroll]] for (uint o = 0u; o < RUN; o++) {
            float gx = (v[0][o + 2u] - v[0][o]) + 2.0 * (v[1][o + 2u] - v[1][o]) + (v[2][o + 2u] - v[2][o]);
            float gy = (v[2][o] - v[0][o]) + 2.0 * (v[2][o + 1u] - v[0][o + 1u]) + (v[2][o + 2u] - v[0][o + 2u]);
            mag[o] += sqrt(gx * gx + gy * gy) / 8.0;
        }
    }
    // The box's maxima over the invocation's and then the subgroup's covered pixels (0, the
    // maxima's start, elsewhere), then one atomic a value: an atomic a covered pixel on four
    // addresses was a loop over the lanes each, all of them contending.
    uvec4 box = uvec4(0u);
    [[unroll]] for (uint o = 0u; o < RUN; o++) {
        uint x = x0 + o;
        if (x >= pc.width) break;
        uint p = y * pc.width + x;
        bool edge = mag[o] / 3.0 > pc.threshold && pc.face.v[p] == 0.0;
        pc.edges.v[p] = edge ? 1.0 : 0.0;
        bool covered = pc.alpha.v[p * pc.alpha_stride + pc.alpha_offset] > 0.9;
        box = max(box, covered ? uvec4(~x, ~y, x, y) : uvec4(0u));
    }
    box = subgroupMax(box);
    // box.x is ~x of a covered pixel (never 0) when any lane is covered.
    if (subgroupElect() && box.x != 0u) {
        [[unroll]] for (uint k = 0u; k < 4u; k++) atomicMax(pc.bbox.v[k], box[k]);
    }
}
