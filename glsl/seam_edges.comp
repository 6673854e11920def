#version 460
//! seam_edges: one invocation takes one pixel of the seam map (the training render's canonical
//! positions as colours, the release's `get_boundary`): kornia's normalised Sobel (kernels / 8,
//! replicate border) on each of its three channels, the norm of (d/dx, d/dy) per channel, and
//! their mean above `threshold` marks an edge, except where the face mesh covers the pixel.
//! Pixels whose coverage is above 0.9 also widen the mask's bounding box, which sizes the
//! dilation (seam_dilate); integer max atomics, so the order does not matter. The coverage is
//! the render's alpha, or a feature channel (the face patch's: the face's own coverage).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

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
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.width * pc.height) return;
    int x = int(p % pc.width), y = int(p / pc.width);
    float mag = 0.0;
    for (uint c = 0u; c < 3u; c++) {
        float gx = (at(x + 1, y - 1, c) - at(x - 1, y - 1, c)) + 2.0 * (at(x + 1, y, c) - at(x - 1, y, c)) + (at(x + 1, y + 1, c) - at(x - 1, y + 1, c));
        float gy = (at(x - 1, y + 1, c) - at(x - 1, y - 1, c)) + 2.0 * (at(x, y + 1, c) - at(x, y - 1, c)) + (at(x + 1, y + 1, c) - at(x + 1, y - 1, c));
        mag += sqrt(gx * gx + gy * gy) / 8.0;
    }
    bool edge = mag / 3.0 > pc.threshold && pc.face.v[p] == 0.0;
    pc.edges.v[p] = edge ? 1.0 : 0.0;
    if (pc.alpha.v[p * pc.alpha_stride + pc.alpha_offset] > 0.9) {
        atomicMax(pc.bbox.v[0], ~uint(x));
        atomicMax(pc.bbox.v[1], ~uint(y));
        atomicMax(pc.bbox.v[2], uint(x));
        atomicMax(pc.bbox.v[3], uint(y));
    }
}
