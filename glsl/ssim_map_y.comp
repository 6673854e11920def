#version 460
//! ssim_map_y: one invocation takes a run of RUN rows of two neighbouring columns (one where
//! the width is odd) of one channel: it blurs the five statistics (ssim_stats_x's, blurred
//! along x) along y, and from them the SSIM map values (their sum over the run is stored for
//! the reduction) and writes the map's partial derivatives with respect to the blurred x (total), x^2 and x y, which blurred
//! again give the gradient (ssim_grad_y). With a weight map w (the photo's seams) the map is
//! 1 - w (1 - SSIM), so the term's loss 1 - mean(map) is the release's mean(w (1 - SSIM)),
//! and the partials are scaled by w. The second half of the separable blur with the map fused
//! in: the blurred statistics never go to memory (llvmpipe 22.3 loads and stores per lane and
//! component), nor does the map. Taps in `blur`'s order; each output's two columns are one
//! 64-bit store.
//! CPU twin: cpu::loss::ssim_weighted (its second blur pass and map).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/ssim.glsl"

layout(local_size_x = 256) in;

const uint MAP_RUN = 16u;   // rows per invocation

layout(push_constant, scalar) uniform Push {
    F32In  stats;    // [K,5,H,W] f32 x, y, x^2, y^2, x y blurred along x
    F32In  weight;   // [H,W] f32 per-pixel weight (read when weighted)
    F32Buf map;      // out [invocations] f32 each run's sum of the map
    F32Buf partials; // out [K,3,H,W] f32 dm/dmu_x (total), dm/dE[x^2], dm/dE[xy]
    uint width;
    uint height;
    uint channels;
    uint weighted;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels; without a weight its
// binding holds the statistics' buffer, never read.
layout(set = 0, binding = 0) uniform textureBuffer stats_t;    // [K,5,H,W] f32
layout(set = 0, binding = 1) uniform textureBuffer weight_t;   // [H,W] f32
float stat_at(uint at) { return texelFetch(stats_t, int(at)).x; }
float weight_at(uint p) { return texelFetch(weight_t, int(p)).x; }
#else
float stat_at(uint at) { return pc.stats.v[at]; }
float weight_at(uint p) { return pc.weight.v[p]; }
#endif

// Invocation c's run: its partials written, the sum of its map values returned.
float run_map(SsimColumns c, uint W, uint H, uint P) {
    uint k = c.k, col = c.col;
    int first = int(c.r * MAP_RUN) - 5;
    uint sbase = k * 5u * P;
    float sum = 0.0;

    // v[q][t][j]: statistic q of row first + t, column col + j (zero outside the image),
    // loaded as the rows come into the window.
    float v[5][MAP_RUN + 10u][2];
#define LOAD_ROW(t) SSIM_LOAD_ROW(v, t, 5u, stat_at, sbase, first, c, W, H, P)
    [[unroll]] for (uint t = 0u; t < 10u; t++) LOAD_ROW(t)
    bool weighted = pc.weighted != 0u;
    [[unroll]] for (uint o = 0u; o < MAP_RUN; o++) {
        LOAD_ROW(o + 10u)
        uint at = c.r * MAP_RUN + o;
        if (at >= H) break;
        SsimOut e[2];
        [[unroll]] for (uint j = 0u; j < 2u; j++) {
            float s[5];
            [[unroll]] for (uint q = 0u; q < 5u; q++) {
                s[q] = 0.0;
                [[unroll]] for (uint t = 0u; t < 11u; t++) s[q] += SSIM_WINDOW[t] * v[q][o + t][j];
            }
            uint p = at * W + col + j;
            float w = weighted ? weight_at(min(p, P - 1u)) : 1.0;
            e[j] = ssim_element(s[0], s[1], s[2], s[3], s[4], w, weighted);
        }
        uint p = at * W + col;
        uint pb = k * 3u * P + p;
        if (c.cols == 2u) {
            sum += e[0].map + e[1].map;
            [[unroll]] for (uint q = 0u; q < 3u; q++) store_pair(uint64_t(pc.partials), pb + q * P, vec2(e[0].partial[q], e[1].partial[q]));
        } else {
            sum += e[0].map;
            [[unroll]] for (uint q = 0u; q < 3u; q++) pc.partials.v[pb + q * P] = e[0].partial[q];
        }
    }
#undef LOAD_ROW
    return sum;
}

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    SsimColumns c;
    if (!ssim_columns(i, pc.width, pc.height, pc.channels, MAP_RUN, false, c)) return;
    pc.map.v[i] = run_map(c, pc.width, pc.height, pc.width * pc.height);
}
