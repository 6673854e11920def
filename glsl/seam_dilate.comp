#version 460
//! seam_dilate: one invocation takes a run of RUN pixels along `axis` of the seam edges'
//! dilation by a square of ones (kornia's `dilation`, the border left out), one axis per
//! dispatch: the maximum over the pixels within `r` along `axis`. The run reads its RUN + 2 r
//! pixels once (a pixel alone read 2 r + 1); along y neighbouring lanes take neighbouring
//! columns. The square's side is the release's: round(ratio * the
//! longer side of the alpha > 0.9 box), made odd (no dilation when no pixel is that opaque).
//! The second axis also writes the photo's image weight, 1 off the seams and `low` on them.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint RUN = 8u;   // pixels an invocation, along the axis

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
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint W = pc.width;
    bool along_x = pc.axis == 0u;
    uint len = along_x ? W : pc.height, across = along_x ? pc.height : W;
    uint runs = (len + RUN - 1u) / RUN;
    if (i >= runs * across) return;
    // The run's line (a row along x, a column along y) and its first pixel on the line.
    uint line = along_x ? i / runs : i % W, s0 = (along_x ? i % runs : i / W) * RUN;
    int r = int(radius());
    float m[RUN];
    [[unroll]] for (uint o = 0u; o < RUN; o++) m[o] = 0.0;
    int hi = min(int(s0 + RUN - 1u) + r, int(len) - 1);
    for (int t = max(int(s0) - r, 0); t <= hi; t++) {
        float v = pc.src.v[along_x ? line * W + uint(t) : uint(t) * W + line];
        [[unroll]] for (uint o = 0u; o < RUN; o++) m[o] = abs(t - int(s0 + o)) <= r ? max(m[o], v) : m[o];
    }
    [[unroll]] for (uint o = 0u; o < RUN; o++) {
        uint s = s0 + o;
        if (s >= len) break;
        uint p = along_x ? line * W + s : s * W + line;
        pc.dst.v[p] = m[o];
        if (!along_x) pc.weight.v[p] = 1.0 - (1.0 - pc.low) * m[o];
    }
}
