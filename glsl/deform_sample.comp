#version 460
//! deform_sample: one invocation samples one Gaussian's triplane features (three planes,
//! bilinear, align_corners=false, zeros outside, planes xy | xz | yz) into a feature-major array
//! (`deform_dense`'s input): the first layer's triplane inputs. The triplane is texel-major
//! (`texel_major`: a texel's C channels are contiguous), so a tap's channels share one or two
//! cache lines; channel-major planes lie R*R*4 bytes apart (64 KiB at R = 128), the same cache
//! set on a CPU for every channel. With PAIRS (C even) the channels come two at a time in
//! 64-bit loads (lavapipe loads per lane and 32/64-bit component). With TWO (the `_texels`
//! variant, C a multiple of 4, an even count) an invocation samples two neighbouring Gaussians.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint PAIRS = 0u;  // 1: C is even (not with TEXELS)
layout(constant_id = 1) const uint VEC4 = 0u;   // 1: C is a multiple of 4 (TEXELS)
// 1 (with VEC4): two neighbouring Gaussians an invocation (count even), each feature's two
// values one 64-bit store (llvmpipe 22.3 stores lane by lane: the stores were most of the time
// left after the vec4 fetches).
layout(constant_id = 2) const uint TWO = 0u;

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

vec3 point(uint i) { return vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]); }

// The taps in plane k of the Gaussian at p: each tap's first channel's index and its weight; a
// tap outside the plane reads the plane's first texel with weight 0 (no divergent branch around
// the loads).
void taps(vec3 p, uint k, out uvec4 at, out vec4 w) {
    uint C = pc.channels, R = pc.res;
    vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
    vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
    vec2 f0 = floor(ij), fr = ij - f0;
    ivec2 c0 = ivec2(f0);
    at = uvec4(k * R * R * C);
    w = vec4(0.0);
    [[unroll]] for (int t = 0; t < 4; t++) {
        ivec2 q = c0 + ivec2(t & 1, t >> 1);
        if (q.x < 0 || q.y < 0 || q.x >= int(R) || q.y >= int(R)) continue;
        at[t] = ((k * R + uint(q.y)) * R + uint(q.x)) * C;
        w[t] = ((t & 1) == 0 ? 1.0 - fr.x : fr.x) * ((t >> 1) == 0 ? 1.0 - fr.y : fr.y);
    }
}

#ifdef TEXELS
// Gaussian i's four channels from c of plane k's bilinear sample.
vec4 sample4(uvec4 at, vec4 w, uint c) {
    vec4 s = vec4(0.0);
    [[unroll]] for (int t = 0; t < 4; t++) s += w[t] * texelFetch(triplane4_t, int((at[t] + c) / 4u));
    return s;
}
#endif

void main() {
    uint slot = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint C = pc.channels;
#ifdef TEXELS
    if (TWO == 1u) {
        // Gaussians b and b + 1 (b even), each feature's pair one 64-bit store.
        uint b = 2u * slot;
        if (b >= pc.count) return;
        vec3 p0 = point(pc.first + b), p1 = point(pc.first + b + 1u);
        for (uint k = 0u; k < 3u; k++) {
            uvec4 at0, at1;
            vec4 w0, w1;
            taps(p0, k, at0, w0);
            taps(p1, k, at1, w1);
            uint out0 = k * C * pc.count + b;
            for (uint c = 0u; c < C; c += 4u) {
                vec4 s0 = sample4(at0, w0, c), s1 = sample4(at1, w1, c);
                [[unroll]] for (uint j = 0u; j < 4u; j++) store_pair(uint64_t(pc.tri), out0 + (c + j) * pc.count, vec2(s0[j], s1[j]));
            }
        }
        return;
    }
#endif
    uint b = slot;
    if (b >= pc.count) return;
    vec3 p = point(pc.first + b);
    PairsIn pairs = PairsIn(uint64_t(pc.triplane));
    for (uint k = 0u; k < 3u; k++) {
        uvec4 at;
        vec4 w;
        taps(p, k, at, w);
        uint out0 = k * C * pc.count + b;
#ifdef TEXELS
        if (VEC4 == 1u) {
            for (uint c = 0u; c < C; c += 4u) {
                vec4 s = sample4(at, w, c);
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
