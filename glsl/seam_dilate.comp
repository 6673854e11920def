#version 460
//! seam_dilate: one invocation takes one pixel of the seam edges' dilation by a square of ones
//! (kornia's `dilation`, the border left out), one axis per dispatch: the maximum over the
//! pixels within `r` along `axis`. The square's side is the release's: round(ratio * the
//! longer side of the alpha > 0.9 box), made odd (no dilation when no pixel is that opaque).
//! The second axis also writes the photo's image weight, 1 off the seams and `low` on them.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  src;         // [H,W] f32
    U32In  bbox;        // [4] u32 from seam_edges
    F32Buf dst;         // out [H,W] f32
    F32Buf weight;      // out [H,W] f32 (axis 1 only)
    uint width;
    uint height;
    uint axis;          // 0: along x, 1: along y
    float ratio;        // 0.015 of the box
    float low;          // the image weight on a seam (0.1)
    uint _pad;
} pc;

// The dilation's half side (<= 64, far beyond 2048-pixel frames' 16).
uint radius() {
    uint min_x = ~pc.bbox.v[0], min_y = ~pc.bbox.v[1];
    if (pc.bbox.v[0] == 0u) return 0u;
    uint size = max(pc.bbox.v[3] - min_y, pc.bbox.v[2] - min_x) + 1u;
    uint k = uint(roundEven(pc.ratio * float(size)));
    if (k % 2u == 0u) k += 1u;
    return min(k / 2u, 64u);
}

void main() {
    uint p = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (p >= pc.width * pc.height) return;
    int x = int(p % pc.width), y = int(p / pc.width);
    int r = int(radius());
    float m = 0.0;
    for (int d = -r; d <= r; d++) {
        int xx = pc.axis == 0u ? x + d : x, yy = pc.axis == 0u ? y : y + d;
        if (xx < 0 || yy < 0 || xx >= int(pc.width) || yy >= int(pc.height)) continue;
        m = max(m, pc.src.v[uint(yy) * pc.width + uint(xx)]);
    }
    pc.dst.v[p] = m;
    if (pc.axis == 1u) pc.weight.v[p] = 1.0 - (1.0 - pc.low) * m;
}
