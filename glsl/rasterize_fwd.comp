#version 460
//! rasterize_fwd: one workgroup renders one 16x16 tile, one invocation per pixel. Batches of the
//! tile's depth-sorted splats are staged in shared memory; each pixel blends them front to back
//! (conventions.md, "Blending") into every feature channel, alpha and depth, and keeps its final
//! transmittance and the count of list entries it consumed for the backward pass.
#include "common/buffers.glsl"
#include "common/frame.glsl"

layout(local_size_x = 16, local_size_y = 16) in;
const uint ITEMS_PER_GROUP = TILE;   // one workgroup per 16x16 tile of pixels
const uint ITEMS_PER_GROUP_Y = TILE;

// Feature channels per Gaussian (1..16), fixed per pipeline so the loops unroll.
layout(constant_id = 0) const uint CHANNELS = 3u;

layout(push_constant, scalar) uniform Push {
    FrameIn frame;             // Frame
    U32In  tile_ranges;         // [tiles, 2] u32 start, end into the sorted intersections
    U32In  gaussian_from_isect; // [count] u32
    Vec4In  splat2d;            // [N,2] vec4 from project_fwd
    F32In  features;            // [N,C] f32
    F32Buf out_features;        // out [H,W,C] f32
    F32Buf out_alpha;           // out [H,W] f32
    F32Buf out_depth;           // out [H,W] f32
    F32Buf out_transmittance;   // out [H,W] f32 final T
    U32Buf out_last;            // out [H,W] u32 entries of the tile list consumed
    U32Buf stats;               // [1] u32 longest tile list (atomic max; zeroed per frame)
    F32In  background;          // [H,W,C] f32 per-pixel background, or 0 for the frame's
} pc;

shared vec4 sh_a[256];                 // u, v, conic xx, conic xy
shared vec4 sh_b[256];                 // conic yy, opacity, z, _
// Features as vec4s: fewer (and wider) shared-memory reads in the inner loop.
const uint C4 = (CHANNELS + 3u) / 4u;
shared vec4 sh_feat[256 * C4];
shared uint sh_done;

void main() {
    Frame f = pc.frame.f;
    uvec2 tile = gl_WorkGroupID.xy;
    uint lid = gl_LocalInvocationIndex;
    uvec2 pix = tile * TILE + gl_LocalInvocationID.xy;
    bool inside = pix.x < f.width && pix.y < f.height;
    vec2 centre = vec2(pix) + 0.5;
    uint tile_id = tile.y * f.tiles_x + tile.x;
    uint start = pc.tile_ranges.v[2u * tile_id];
    uint end = pc.tile_ranges.v[2u * tile_id + 1u];

    float T = 1.0;
    vec4 acc[C4];
    for (uint c = 0u; c < C4; c++) acc[c] = vec4(0.0);
    float depth = 0.0;
    uint last = 0u;
    bool done = !inside;

    if (lid == 0u) {
        sh_done = 0u;
        // The host checks this after the frame: software Vulkan caps an invocation's loop
        // iterations, which a long enough list would pass.
        atomicMax(pc.stats.v[0], end - start);
    }
    barrier();
    if (done) atomicAdd(sh_done, 1u);

    for (uint batch = start; batch < end; batch += 256u) {
        barrier();
        // Every invocation reads sh_done after the same barrier: the break is uniform.
        if (sh_done == 256u) break;
        uint idx = batch + lid;
        if (idx < end) {
            uint g = pc.gaussian_from_isect.v[idx];
            sh_a[lid] = pc.splat2d.v[2u * g];
            sh_b[lid] = pc.splat2d.v[2u * g + 1u];
            for (uint c4 = 0u; c4 < C4; c4++) {
                vec4 f4 = vec4(0.0);
                for (uint k = 0u; k < 4u; k++) {
                    uint c = 4u * c4 + k;
                    if (c < CHANNELS) f4[k] = pc.features.v[g * CHANNELS + c];
                }
                sh_feat[lid * C4 + c4] = f4;
            }
        }
        barrier();
        if (done) continue;
        uint n = min(256u, end - batch);
        for (uint j = 0u; j < n; j++) {
            vec4 a = sh_a[j];
            vec4 b = sh_b[j];
            vec2 d = a.xy - centre;
            float power = -0.5 * (a.z * d.x * d.x + b.x * d.y * d.y) - a.w * d.x * d.y;
            if (power > 0.0) continue;
            float alpha = min(0.99, b.y * exp(power));
            if (alpha < 1.0 / 255.0) continue;
            float next_T = T * (1.0 - alpha);
            if (next_T <= 1e-4) {
                done = true;
                atomicAdd(sh_done, 1u);
                break;
            }
            float w = alpha * T;
            for (uint c4 = 0u; c4 < C4; c4++) acc[c4] += w * sh_feat[j * C4 + c4];
            depth += w * b.z;
            T = next_T;
            last = batch + j - start + 1u;
        }
    }

    if (!inside) return;
    uint p = pix.y * f.width + pix.x;
    bool per_pixel = uint64_t(pc.background) != 0ul;
    for (uint c = 0u; c < CHANNELS; c++) {
        float bg = per_pixel ? pc.background.v[p * CHANNELS + c] : f.background[c];
        pc.out_features.v[p * CHANNELS + c] = acc[c / 4u][c % 4u] + T * bg;
    }
    pc.out_alpha.v[p] = 1.0 - T;
    pc.out_depth.v[p] = depth;
    pc.out_transmittance.v[p] = T;
    pc.out_last.v[p] = last;
}
