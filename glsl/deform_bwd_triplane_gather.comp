#version 460
//! deform_bwd_triplane_gather: one invocation writes every channel of one texel of the
//! triplane's gradient (the deterministic mode's `deform_bwd_triplane`): the sum over the
//! Gaussians of the four cells whose taps reach the texel (`deform_tri_keys`, sorted by cell;
//! entries in the order of their index) of tap weight x the feature's gradient, in that fixed
//! order, so every run adds the same numbers in the same order. The features' gradients come
//! from every batch of the backward, item-major (`dtri` [N, 3C]: an entry's C channels of its
//! plane lie together). TEXELS (`deform_bwd_triplane_gather_texels`, where storage loads are
//! lane loops, or C is a multiple of 4 on a CPU device) reads the entries, fractions and
//! gradients as texels, the gradients four
//! channels a fetch where C is a multiple of 4 (they were one random cache line a channel,
//! from a feature-major copy).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

// Triplane channels (1..MAX_CHANNELS), fixed per pipeline so the channel loops unroll.
layout(constant_id = 0) const uint CHANNELS = 32u;

layout(push_constant, scalar) uniform Push {
    U32In  ranges;      // [cells + 1, 2] u32 start, end of each cell in the sorted entries
    U32In  vals;        // [3N] u32 sorted entries (3 i + k)
    F32In  frs;         // [3N,2] f32 by entry
    F32In  dtri;        // [N, 3C] f32 item-major
    F32Buf d_triplane;  // out [3, R, R, C] f32 texel-major
    uint n;
    uint res;
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform utextureBuffer vals_t;   // vals
layout(set = 0, binding = 1) uniform textureBuffer frs_t;     // frs
layout(set = 0, binding = 2) uniform textureBuffer dtri_t;    // dtri
layout(set = 0, binding = 3) uniform textureBuffer dtri4_t;   // dtri as vec4s
uint load_val(uint e) { return texelFetch(vals_t, int(e)).x; }
float load_fr(uint at) { return texelFetch(frs_t, int(at)).x; }
float load_dtri(uint at) { return texelFetch(dtri_t, int(at)).x; }
#else
uint load_val(uint e) { return pc.vals.v[e]; }
float load_fr(uint at) { return pc.frs.v[at]; }
float load_dtri(uint at) { return pc.dtri.v[at]; }
#endif

void main() {
    uint q = flat_workgroup() * 64u + gl_LocalInvocationID.x, R = pc.res;
    if (q >= 3u * R * R) return;
    uint qx = q % R, qy = q / R % R, k = q / (R * R);
    float acc[CHANNELS];
    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) acc[c] = 0.0;
    [[unroll]] for (uint tap = 0u; tap < 4u; tap++) {
        uint dx = tap & 1u, dy = tap >> 1u;
        uint cell = (k * (R + 1u) + qy + 1u - dy) * (R + 1u) + qx + 1u - dx;
        uint start = pc.ranges.v[2u * cell], end = pc.ranges.v[2u * cell + 1u];
        // Four entries a round: software Vulkan caps an invocation's loop iterations at 65,535,
        // and one cell may hold every Gaussian (the host allows 4 x 60,000 on a CPU device).
        for (uint e0 = start; e0 < end; e0 += 4u) {
            [[unroll]] for (uint j = 0u; j < 4u; j++) {
                uint e = min(e0 + j, end - 1u);
                uint v = load_val(e), i = v / 3u;
                float fx = load_fr(2u * v), fy = load_fr(2u * v + 1u);
                // Past the cell's end the last entry again, with weight 0 (the loads stay in
                // the cell and nothing branches).
                float w = e0 + j < end ? (dx == 0u ? 1.0 - fx : fx) * (dy == 0u ? 1.0 - fy : fy) : 0.0;
                uint at = (3u * i + k) * CHANNELS;
#ifdef TEXELS
                if (CHANNELS % 4u == 0u) {
                    [[unroll]] for (uint c = 0u; c < CHANNELS; c += 4u) {
                        vec4 g = texelFetch(dtri4_t, int((at + c) / 4u));
                        [[unroll]] for (uint q = 0u; q < 4u; q++) acc[c + q] += w * g[q];
                    }
                } else {
                    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) acc[c] += w * load_dtri(at + c);
                }
#else
                [[unroll]] for (uint c = 0u; c < CHANNELS; c++) acc[c] += w * load_dtri(at + c);
#endif
            }
        }
    }
    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) pc.d_triplane.v[q * CHANNELS + c] = acc[c];
}
