#version 460
//! blur: one invocation writes one pixel of one plane: the 11-tap Gaussian (sigma 1.5,
//! normalised) along x or y, zero padded, the separable half of SSIM's window.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  src;      // [planes,H,W] f32
    F32Buf dst;      // out [planes,H,W] f32
    uint planes;
    uint width;
    uint height;
    uint axis;       // 0: along x, 1: along y
} pc;

const float WINDOW[11] = float[](1.028380084e-03, 7.598758135e-03, 3.600077213e-02, 1.093606895e-01,
    2.130055377e-01, 2.660117249e-01, 2.130055377e-01, 1.093606895e-01, 3.600077213e-02,
    7.598758135e-03, 1.028380084e-03);

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint P = pc.width * pc.height;
    if (i >= P * pc.planes) return;
    uint pl = i / P, p = i % P;
    int x = int(p % pc.width), y = int(p / pc.width);
    float s = 0.0;
    for (int t = 0; t < 11; t++) {
        int xx = pc.axis == 0u ? x + t - 5 : x;
        int yy = pc.axis == 0u ? y : y + t - 5;
        if (xx >= 0 && xx < int(pc.width) && yy >= 0 && yy < int(pc.height)) {
            s += WINDOW[t] * pc.src.v[pl * P + uint(yy) * pc.width + uint(xx)];
        }
    }
    pc.dst.v[i] = s;
}
