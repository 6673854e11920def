#version 460
//! ssim_stats_x: one invocation writes a run of RUN consecutive pixels along x of one row of
//! one channel: SSIM's five statistics of the image x against the target y (x, y, x^2, y^2,
//! x y), each blurred along x with the 11-tap window (zero padded). The first half of the
//! separable blur with the products fused in: the RUN + 10 pixels of x and y a run needs are
//! read once, where the statistics were written as five planes and read back (llvmpipe 22.3
//! loads and stores per lane and component, so the planes' traffic was most of SSIM's time).
//! The taps are summed in `blur`'s order. Outputs are stored two neighbours at a time where
//! the width is even (one 64-bit store). ssim_map_y blurs them along y. CPU twin:
//! cpu::loss::ssim_weighted (its first blur pass).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"
#include "common/ssim.glsl"

layout(local_size_x = 256) in;

const uint STATS_RUN = 16u;   // outputs per invocation, along x

layout(push_constant, scalar) uniform Push {
    F32In  image;    // [H,W,stride] f32
    F32In  target;   // [H,W,K] f32
    F32Buf stats;    // out [K,5,H,W] f32 x, y, x^2, y^2, x y blurred along x
    ImageView view;
    uint width;
    uint height;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels (a texel fetch is one
// gather on lavapipe 22.3, a storage load a loop over the lanes).
layout(set = 0, binding = 0) uniform textureBuffer image_t;    // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;   // [H,W,K] f32
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float target_at(uint i) { return texelFetch(target_t, int(i)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float target_at(uint i) { return pc.target.v[i]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint W = pc.width, H = pc.height, K = pc.view.channels, P = pc.view.pixels;
    uint runs = (W + STATS_RUN - 1u) / STATS_RUN;
    if (i >= K * H * runs) return;
    uint k = i / (H * runs), rest = i % (H * runs);
    uint row = rest / runs, r = rest % runs;
    int first = int(r * STATS_RUN) - 5;

    float x[STATS_RUN + 10u], y[STATS_RUN + 10u];
    [[unroll]] for (uint t = 0u; t < STATS_RUN + 10u; t++) {
        int at = first + int(t);
        bool inside = at >= 0 && at < int(W);
        uint p = row * W + uint(clamp(at, 0, int(W) - 1));
        float xv = image_at(p * pc.view.stride + pc.view.offset + k), yv = target_at(p * K + k);
        x[t] = inside ? xv : 0.0;
        y[t] = inside ? yv : 0.0;
    }
    // Plane q of channel k starts at (5 k + q) P; with W even, P, the row's start and every
    // run's start are even, so two neighbours are one aligned pair.
    bool pairs = (W & 1u) == 0u;
    uint base = k * 5u * P + row * W;
    [[unroll]] for (uint o = 0u; o < STATS_RUN; o += 2u) {
        uint at = r * STATS_RUN + o;
        if (at >= W) break;
        float s[2][5];
        [[unroll]] for (uint j = 0u; j < 2u; j++) {
            [[unroll]] for (uint q = 0u; q < 5u; q++) s[j][q] = 0.0;
            [[unroll]] for (uint t = 0u; t < 11u; t++) {
                float xv = x[o + j + t], yv = y[o + j + t];
                s[j][0] += SSIM_WINDOW[t] * xv;
                s[j][1] += SSIM_WINDOW[t] * yv;
                s[j][2] += SSIM_WINDOW[t] * (xv * xv);
                s[j][3] += SSIM_WINDOW[t] * (yv * yv);
                s[j][4] += SSIM_WINDOW[t] * (xv * yv);
            }
        }
        [[unroll]] for (uint q = 0u; q < 5u; q++) {
            uint dst = base + q * P + at;
            if (pairs) {
                store_pair(uint64_t(pc.stats), dst, vec2(s[0][q], s[1][q]));
            } else {
                pc.stats.v[dst] = s[0][q];
                if (at + 1u < W) pc.stats.v[dst + 1u] = s[1][q];
            }
        }
    }
}
