#version 460
//! ssim_map: one invocation takes one (pixel, channel) of the blurred statistics, writes the
//! SSIM map value (kept for the reduction) and the map's partial derivatives with respect to
//! the blurred x, x^2 and x y, which blurred again give the gradient (ssim_grad). With a
//! weight map w (the photo's seams), the map is 1 - w (1 - SSIM), so the term's loss
//! 1 - mean(map) is the release's mean(w (1 - SSIM)), and the partials are scaled by w.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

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

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint P = pc.pixels;
    if (i >= P * pc.channels) return;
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
    pc.map.v[i] = pc.weighted != 0u ? 1.0 - w + w * m : m;
    float dm_dux = 2.0 * uy * B / (Cd * D) - m * 2.0 * ux / Cd;
    float dm_dsxx = -m / D;
    float dm_dsxy = 2.0 * A / (Cd * D);
    uint o = k * 3u * P + p;
    pc.partials.v[o] = w * (dm_dux - 2.0 * ux * dm_dsxx - uy * dm_dsxy);
    pc.partials.v[o + P] = w * dm_dsxx;
    pc.partials.v[o + 2u * P] = w * dm_dsxy;
}
