#version 460
//! blur: one invocation writes a run of RUN consecutive pixels along x of one row of one
//! plane: the 11-tap Gaussian (sigma 1.5, normalised), zero padded, the separable half of
//! SSIM's window along x (SSIM's backward takes its three partials through it; ssim_grad_y
//! does the y half with the gradient). The RUN + 10 inputs the run needs are loaded once
//! (llvmpipe 22.3 pays every storage load once per lane: eleven loads per output before, 1.3
//! now; runs of 8, 16 and 32 took 444, 366 and 337 ms of the avatar step's blurs), and the
//! taps are summed in the same order as one pixel per invocation did (out-of-image taps add an
//! exact zero). Outputs are stored two neighbours at a time where the width is even (one
//! 64-bit store: llvmpipe 22.3 stores per lane and component; about 15% faster in one
//! recording against the one-float stores). CPU twin: cpu::loss::blur (its first pass).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/ssim.glsl"

layout(local_size_x = 256) in;

const uint RUN = 32u;      // outputs per invocation, along x
// 1: the inputs four a vec4 texel (`src_t` then holds vec4s; W a multiple of 4, so every row
// starts on a texel and a texel lies inside the row or outside it): RUN / 4 + 4 fetches a run
// instead of RUN + 10 (a texel fetch costs about the same whatever its width on lavapipe 22.3).
layout(constant_id = 0) const uint VEC4 = 0u;

layout(push_constant, scalar) uniform Push {
    F32In  src;      // [planes,H,W] f32
    F32Buf dst;      // out [planes,H,W] f32
    uint planes;
    uint width;
    uint height;
    uint _pad;
} pc;

#ifdef TEXELS
// src's buffer as texels (`blur_texels`, a CPU device's layout; src is the whole buffer): on
// lavapipe 22.3 a storage load is a loop over the lanes building its vector through the stack
// (a stall per lane), a texel fetch one gather. With VEC4 on Mesa 25 as well, where one vec4
// fetch costs less than the storage variant's gathers of the same four floats.
layout(set = 0, binding = 0) uniform textureBuffer src_t;
float load_src(uint at) { return texelFetch(src_t, int(at)).x; }
vec4 load_src4(uint at) { return texelFetch(src_t, int(at / 4u)); }
#else
float load_src(uint at) { return pc.src.v[at]; }
vec4 load_src4(uint at) { return vec4(load_pair(uint64_t(pc.src), at), load_pair(uint64_t(pc.src), at + 2u)); }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint W = pc.width;
    uint runs = (W + RUN - 1u) / RUN;
    if (i >= pc.planes * pc.height * runs) return;
    uint line = i / runs, r = i % runs;   // line: plane * H + row
    uint base = line * W;
    int first = int(r * RUN) - 5;
    float v[RUN + 10u];
    if (VEC4 == 1u) {
        // The texels from column first - 3 (a multiple of 4) on: RUN + 16 columns.
        float w[RUN + 16u];
        [[unroll]] for (uint b = 0u; b < RUN / 4u + 4u; b++) {
            int at = first - 3 + 4 * int(b);
            bool inside = at >= 0 && at < int(W);
            vec4 s = load_src4(base + uint(clamp(at, 0, int(W) - 4)));
            [[unroll]] for (uint e = 0u; e < 4u; e++) w[4u * b + e] = inside ? s[e] : 0.0;
        }
        [[unroll]] for (uint t = 0u; t < RUN + 10u; t++) v[t] = w[t + 3u];
    } else {
        [[unroll]] for (uint t = 0u; t < RUN + 10u; t++) {
            int at = first + int(t);
            bool inside = at >= 0 && at < int(W);
            float s = load_src(base + uint(clamp(at, 0, int(W) - 1)));
            v[t] = inside ? s : 0.0;
        }
    }
    // Pairs of floats at even addresses: with W even, every row's start and RUN are even.
    bool pairs = (W & 1u) == 0u;
    [[unroll]] for (uint o = 0u; o < RUN; o += 2u) {
        uint at = r * RUN + o;
        if (at >= W) break;
        float s0 = 0.0, s1 = 0.0;
        [[unroll]] for (uint t = 0u; t < 11u; t++) s0 += SSIM_WINDOW[t] * v[o + t];
        [[unroll]] for (uint t = 0u; t < 11u; t++) s1 += SSIM_WINDOW[t] * v[o + 1u + t];
        if (pairs) {
            store_pair(uint64_t(pc.dst), base + at, vec2(s0, s1));
        } else {
            pc.dst.v[base + at] = s0;
            if (at + 1u < W) pc.dst.v[base + at + 1u] = s1;
        }
    }
}
