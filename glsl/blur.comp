#version 460
//! blur: one invocation writes a run of RUN consecutive pixels of one plane along x or y: the
//! 11-tap Gaussian (sigma 1.5, normalised), zero padded, the separable half of SSIM's window.
//! The RUN + 10 inputs the run needs are loaded once (llvmpipe 22.3 pays every storage load
//! once per lane: eleven loads per output before, 1.3 now; runs of 8, 16 and 32 took 444, 366
//! and 337 ms of the avatar step's blurs), and the taps are summed in the same order as one
//! pixel per invocation did (out-of-image taps add an exact zero), so the result is the same
//! bits. Outputs are stored two at a time where the width is even (one 64-bit store: llvmpipe
//! 22.3 stores per lane and component, and the stores were most of the blurs): along x two
//! neighbours of the run, along y an invocation takes two neighbouring columns. Measured in one
//! recording on lavapipe 22.3, the old kernel run before and after the new one (a kernel that
//! runs second finds its input in cache: that doubled the first reading): a train step's x
//! passes about 15% faster, its y passes 47% (two-column runs of 8 and 16 rows were slower
//! than 32).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/ssim.glsl"

layout(local_size_x = 256) in;

const uint RUN = 32u;      // outputs per invocation, along the axis

layout(push_constant, scalar) uniform Push {
    F32In  src;      // [planes,H,W] f32
    F32Buf dst;      // out [planes,H,W] f32
    uint planes;
    uint width;
    uint height;
    uint axis;       // 0: along x, 1: along y
} pc;

#ifdef TEXELS
// src's buffer as texels (`blur_texels`, a CPU device's layout; src is the whole buffer): on
// lavapipe 22.3 a storage load is a loop over the lanes building its vector through the stack
// (a stall per lane), a texel fetch one gather.
layout(set = 0, binding = 0) uniform textureBuffer src_t;
float load_src(uint at) { return texelFetch(src_t, int(at)).x; }
#else
float load_src(uint at) { return pc.src.v[at]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    bool along_x = pc.axis == 0u;
    // Pairs of floats at even addresses: a plane's size, its rows' starts and RUN are even
    // with the width.
    bool pairs = (pc.width & 1u) == 0u;
    uint len = along_x ? pc.width : pc.height;        // pixels along the axis
    uint cols = !along_x && pairs ? 2u : 1u;          // columns an invocation takes along y
    uint lines = along_x ? pc.height : pc.width / cols;   // (pairs of) lines across the axis
    uint runs = (len + RUN - 1u) / RUN;
    if (i >= pc.planes * lines * runs) return;
    // Along y, neighbouring invocations take neighbouring columns (the same rows of memory).
    uint pl = i / (lines * runs), rest = i % (lines * runs);
    uint line = along_x ? rest / runs : (rest % lines) * cols;
    uint r = along_x ? rest % runs : rest / lines;
    uint base = pl * pc.width * pc.height + (along_x ? line * pc.width : line);
    uint step = along_x ? 1u : pc.width;
    int first = int(r * RUN) - 5;

    if (cols == 1u) {
        float v[RUN + 10u];
        [[unroll]] for (uint t = 0u; t < RUN + 10u; t++) {
            int at = first + int(t);
            bool inside = at >= 0 && at < int(len);
            float s = load_src(base + uint(clamp(at, 0, int(len) - 1)) * step);
            v[t] = inside ? s : 0.0;
        }
        [[unroll]] for (uint o = 0u; o < RUN; o += 2u) {
            uint at = r * RUN + o;
            if (at >= len) break;
            float s0 = 0.0, s1 = 0.0;
            [[unroll]] for (uint t = 0u; t < 11u; t++) s0 += SSIM_WINDOW[t] * v[o + t];
            [[unroll]] for (uint t = 0u; t < 11u; t++) s1 += SSIM_WINDOW[t] * v[o + 1u + t];
            if (along_x && pairs) {
                store_pair(uint64_t(pc.dst), base + at, vec2(s0, s1));
            } else {
                pc.dst.v[base + at * step] = s0;
                if (at + 1u < len) pc.dst.v[base + (at + 1u) * step] = s1;
            }
        }
    } else {
        // Columns `line` and `line + 1`; each row's two outputs stored as a pair.
        float v[RUN + 10u], u[RUN + 10u];
        [[unroll]] for (uint t = 0u; t < RUN + 10u; t++) {
            int at = first + int(t);
            bool inside = at >= 0 && at < int(len);
            uint src = base + uint(clamp(at, 0, int(len) - 1)) * step;
            float s = load_src(src), s2 = load_src(src + 1u);
            v[t] = inside ? s : 0.0;
            u[t] = inside ? s2 : 0.0;
        }
        [[unroll]] for (uint o = 0u; o < RUN; o++) {
            uint at = r * RUN + o;
            if (at >= len) break;
            float s0 = 0.0, s1 = 0.0;
            [[unroll]] for (uint t = 0u; t < 11u; t++) s0 += SSIM_WINDOW[t] * v[o + t];
            [[unroll]] for (uint t = 0u; t < 11u; t++) s1 += SSIM_WINDOW[t] * u[o + t];
            store_pair(uint64_t(pc.dst), base + at * step, vec2(s0, s1));
        }
    }
}
