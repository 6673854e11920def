#version 460
//! deform_sample: one invocation samples one Gaussian's triplane features (three planes,
//! bilinear, align_corners=false, zeros outside, planes xy | xz | yz) into a feature-major array
//! (`deform_dense`'s input): the first layer's triplane inputs. The triplane is texel-major
//! (`texel_major`: a texel's C channels are contiguous), so a tap's channels share one or two
//! cache lines; channel-major planes lie R*R*4 bytes apart (64 KiB at R = 128), the same cache
//! set on a CPU for every channel. With PAIRS (C even) the channels come two at a time in
//! 64-bit loads (lavapipe loads per lane and 32/64-bit component).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint PAIRS = 0u;  // 1: C is even (not with TEXELS)
layout(constant_id = 1) const uint VEC4 = 0u;   // 1: C is a multiple of 4 (TEXELS)

#ifdef TEXELS
// The triplane as texels (`deform_sample_texels`, a CPU device's layout): on lavapipe 22.3 a
// texel fetch of eight lanes is one gather, a storage load a loop over the lanes.
layout(set = 0, binding = 0) uniform textureBuffer triplane_t;
// The same texels four channels at a time (VEC4): a quarter of the fetches (the 152k backward's
// samples on 22.3.6: 44-48 -> 37-40 ms; the stores are the rest).
layout(set = 0, binding = 1) uniform textureBuffer triplane4_t;
#endif

layout(push_constant, scalar) uniform Push {
    F32In  triplane;   // [3, R, R, C] f32 texel-major
    F32In  points;     // [N,3] f32 normalised template positions
    F32Buf tri;        // out [3C, count] f32 feature-major, Gaussians first..first + count
    uint first;
    uint count;
    uint channels;     // C
    uint res;          // R
} pc;

void main() {
    uint b = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (b >= pc.count) return;
    uint i = pc.first + b, C = pc.channels, R = pc.res;
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);
    PairsIn pairs = PairsIn(uint64_t(pc.triplane));
    for (uint k = 0u; k < 3u; k++) {
        vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
        vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
        vec2 f0 = floor(ij), fr = ij - f0;
        ivec2 c0 = ivec2(f0);
        // The taps: first channel's index and weight; a tap outside the plane reads the
        // plane's first texel with weight 0 (no divergent branch around the loads).
        uvec4 at = uvec4(k * R * R * C);
        vec4 w = vec4(0.0);
        [[unroll]] for (int t = 0; t < 4; t++) {
            ivec2 q = c0 + ivec2(t & 1, t >> 1);
            if (q.x < 0 || q.y < 0 || q.x >= int(R) || q.y >= int(R)) continue;
            at[t] = ((k * R + uint(q.y)) * R + uint(q.x)) * C;
            w[t] = ((t & 1) == 0 ? 1.0 - fr.x : fr.x) * ((t >> 1) == 0 ? 1.0 - fr.y : fr.y);
        }
        uint out0 = k * C * pc.count + b;
#ifdef TEXELS
        if (VEC4 == 1u) {
            for (uint c = 0u; c < C; c += 4u) {
                vec4 s = vec4(0.0);
                [[unroll]] for (int t = 0; t < 4; t++) s += w[t] * texelFetch(triplane4_t, int((at[t] + c) / 4u));
                [[unroll]] for (uint j = 0u; j < 4u; j++) pc.tri.v[out0 + (c + j) * pc.count] = s[j];
            }
        } else {
            for (uint c = 0u; c < C; c++) {
                float s = 0.0;
                [[unroll]] for (int t = 0; t < 4; t++) s += w[t] * texelFetch(triplane_t, int(at[t] + c)).x;
                pc.tri.v[out0 + c * pc.count] = s;
            }
        }
#else
        if (PAIRS == 1u) {
            for (uint c = 0u; c < C; c += 2u) {
                vec2 s = vec2(0.0);
                [[unroll]] for (int t = 0; t < 4; t++) s += w[t] * uintBitsToFloat(unpackUint2x32(pairs.v[(at[t] + c) / 2u]));
                pc.tri.v[out0 + c * pc.count] = s.x;
                pc.tri.v[out0 + (c + 1u) * pc.count] = s.y;
            }
        } else {
            for (uint c = 0u; c < C; c++) {
                float s = 0.0;
                [[unroll]] for (int t = 0; t < 4; t++) s += w[t] * pc.triplane.v[at[t] + c];
                pc.tri.v[out0 + c * pc.count] = s;
            }
        }
#endif
    }
}
