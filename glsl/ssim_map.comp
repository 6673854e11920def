#version 460
//! ssim_map: one invocation takes two neighbouring pixels of one channel (elements 2 j and
//! 2 j + 1 of the [K,H,W] planes) of the blurred statistics, writes the
//! SSIM map value (kept for the reduction) and the map's partial derivatives with respect to
//! the blurred x, x^2 and x y, which blurred again give the gradient (ssim_grad). With a
//! weight map w (the photo's seams), the map is 1 - w (1 - SSIM), so the term's loss
//! 1 - mean(map) is the release's mean(w (1 - SSIM)), and the partials are scaled by w. Where
//! the pixel count is even each output's two values are one 64-bit store (llvmpipe 22.3 stores
//! per lane and component).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 512u;   // (pixel, channel) elements, two an invocation

layout(push_constant, scalar) uniform Push {
    F32In  stats;    // [K,5,H,W] f32 blurred x, y, x^2, y^2, x y
    F32Buf map;      // out [K,H,W] f32
    F32Buf partials; // out [K,3,H,W] f32 dm/dmu_x (total), dm/dE[x^2], dm/dE[xy]
    F32In  weight;   // [H,W] f32 per-pixel weight (read when weighted)
    uint pixels;
    uint channels;
    uint weighted;
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (where storage loads loop over the lanes): inputs as texels; without
// a weight its binding holds the statistics' buffer, never read.
layout(set = 0, binding = 0) uniform textureBuffer stats_t;    // [K,5,H,W] f32
layout(set = 0, binding = 1) uniform textureBuffer weight_t;   // [H,W] f32
float stat_at(uint at) { return texelFetch(stats_t, int(at)).x; }
float weight_at(uint p) { return texelFetch(weight_t, int(p)).x; }
#else
float stat_at(uint at) { return pc.stats.v[at]; }
float weight_at(uint p) { return pc.weight.v[p]; }
#endif

const float C1 = 0.0001;
const float C2 = 0.0009;

struct Out {
    float map, partial[3];
};

// The map and partials of element i = k P + p.
Out element(uint i) {
    uint P = pc.pixels;
    uint k = i / P, p = i % P;
    uint b = k * 5u * P + p;
    float ux = stat_at(b), uy = stat_at(b + P);
    float sxx = stat_at(b + 2u * P) - ux * ux;
    float syy = stat_at(b + 3u * P) - uy * uy;
    float sxy = stat_at(b + 4u * P) - ux * uy;
    float A = 2.0 * ux * uy + C1, B = 2.0 * sxy + C2;
    float Cd = ux * ux + uy * uy + C1, D = sxx + syy + C2;
    float m = A * B / (Cd * D);
    float w = pc.weighted != 0u ? weight_at(p) : 1.0;
    float dm_dux = 2.0 * uy * B / (Cd * D) - m * 2.0 * ux / Cd;
    float dm_dsxx = -m / D;
    float dm_dsxy = 2.0 * A / (Cd * D);
    Out r;
    r.map = pc.weighted != 0u ? 1.0 - w + w * m : m;
    r.partial[0] = w * (dm_dux - 2.0 * ux * dm_dsxx - uy * dm_dsxy);
    r.partial[1] = w * dm_dsxx;
    r.partial[2] = w * dm_dsxy;
    return r;
}

void store(uint i, Out r) {
    uint P = pc.pixels;
    uint o = (i / P) * 3u * P + i % P;
    pc.map.v[i] = r.map;
    for (uint q = 0u; q < 3u; q++) pc.partials.v[o + q * P] = r.partial[q];
}

void main() {
    uint j = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint P = pc.pixels, n = P * pc.channels;
    uint i = 2u * j;
    if (i >= n) return;
    Out r0 = element(i);
    if ((P & 1u) != 0u) {
        // Odd pixel count: the two elements may lie in two channels; stored one at a time.
        store(i, r0);
        if (i + 1u < n) store(i + 1u, element(i + 1u));
        return;
    }
    // P even: i and i + 1 are neighbouring pixels of one channel, at even addresses.
    Out r1 = element(i + 1u);
    uint o = (i / P) * 3u * P + i % P;
    store_pair(uint64_t(pc.map), i, vec2(r0.map, r1.map));
    [[unroll]] for (uint q = 0u; q < 3u; q++) store_pair(uint64_t(pc.partials), o + q * P, vec2(r0.partial[q], r1.partial[q]));
}
