#version 460
//! lbs_bwd_transforms: one workgroup owns a chunk of 1024 Gaussians (four per invocation) and
//! writes, for every joint, the chunk's sum of weight * v_posed (x, 1)^T: its part of the
//! gradient of the joint's 3x4 transform (`lbs_bwd_transforms_sum` adds the chunks). The
//! joints the chunk touches are found first (an integer OR into a shared 64-bit mask), so only
//! those are reduced; each reduction has a fixed order, deterministic without float
//! atomics. Untouched joints get zeros. (One workgroup per joint walking all Gaussians read
//! every Gaussian's influences 55 times.)
//!
//! The `_texels` variant (a CPU device's layout) turns the reduction around: the chunk's
//! touched joints are listed first (each invocation ORs 16 Gaussians' joints into a private
//! mask, then one shared OR), and invocation k walks the chunk's Gaussians in order for the
//! k-th touched joint, reading each one's inputs as texels (the same texel in every lane: one
//! gather on lavapipe 22.3, where storage and shared loads are loops over the lanes) and
//! keeping the joint's 12 sums in registers. A chunk in mesh order touches a few joints, so
//! one or two vectors of lanes do the walking; no shared-memory reduction.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

#ifdef TEXELS
layout(local_size_x = 64) in;
#else
layout(local_size_x = 256) in;
#endif
const uint ITEMS_PER_GROUP = 1024u;
const uint JOINTS = 55u;

// TEXELS: the [N,3] arrays' views hold vec3s (`Texels::features`), else floats.
layout(constant_id = 0) const bool VEC3 = false;

layout(push_constant, scalar) uniform Push {
    F32In  v_posed;      // [N,3] f32
    F32In  means;        // [N,3] f32 canonical means
    F32In  offsets;      // [N,3] f32 or 0
    UVec4In  joints;     // [N,2] uvec4
    Vec4In  weights;     // [N,2] vec4
    F32Buf partial;      // out [ceil(N/1024),55,12] f32
    uint n;
    uint _pad;
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer v_posed_t;   // [N,3] f32 (vec3s with VEC3)
layout(set = 0, binding = 1) uniform textureBuffer means_t;     // [N,3] f32 (vec3s with VEC3)
layout(set = 0, binding = 2) uniform textureBuffer offsets_t;   // [N,3] f32 (means again for none)
layout(set = 0, binding = 3) uniform utextureBuffer joints_t;   // [N,2] uvec4
layout(set = 0, binding = 4) uniform textureBuffer weights_t;   // [N,2] vec4

#include "common/texel_vec3.glsl"

shared uint touched[2];
shared uint listed[64];

void main() {
    uint chunk = gl_WorkGroupID.x;
    uint t = gl_LocalInvocationID.x;
    uint begin = chunk * ITEMS_PER_GROUP;
    uint end = min(begin + ITEMS_PER_GROUP, pc.n);
    if (t < 2u) touched[t] = 0u;
    barrier();
    uvec2 m = uvec2(0u);
    for (uint i = begin + t; i < end; i += 64u) {
        for (uint h = 0u; h < 2u; h++) {
            uvec4 j = texelFetch(joints_t, int(2u * i + h));
            vec4 w = texelFetch(weights_t, int(2u * i + h));
            for (uint k = 0u; k < 4u; k++) {
                bool on = w[k] != 0.0 && j[k] < JOINTS;
                m.x |= on && j[k] < 32u ? 1u << j[k] : 0u;
                m.y |= on && j[k] >= 32u ? 1u << (j[k] - 32u) : 0u;
            }
        }
    }
    if (m.x != 0u) atomicOr(touched[0], m.x);
    if (m.y != 0u) atomicOr(touched[1], m.y);
    barrier();
    uvec2 all_ = uvec2(touched[0], touched[1]);
    uint count = uint(bitCount(all_.x) + bitCount(all_.y));
    if (t < JOINTS) {
        // Joint t's place among the touched ones; an untouched joint's sums are zeros.
        uint below = t < 32u ? uint(bitCount(all_.x & ((1u << t) - 1u))) : uint(bitCount(all_.x) + bitCount(all_.y & ((1u << (t - 32u)) - 1u)));
        bool on = ((t < 32u ? all_.x >> t : all_.y >> (t - 32u)) & 1u) != 0u;
        if (on) listed[below] = t;
        else for (uint k = 0u; k < 12u; k++) pc.partial.v[(chunk * JOINTS + t) * 12u + k] = 0.0;
    }
    barrier();
    if (t >= count) return;
    uint joint = listed[t];
    bool offsets = uint64_t(pc.offsets) != 0ul;
    // Row r of the joint's [3,4] gradient: sum of (w g_r) (x, 1).
    vec4 acc[3] = vec4[3](vec4(0.0), vec4(0.0), vec4(0.0));
    for (uint i = begin; i < end; i++) {
        vec4 w0 = texelFetch(weights_t, int(2u * i)), w1 = texelFetch(weights_t, int(2u * i + 1u));
        uvec4 j0 = texelFetch(joints_t, int(2u * i)), j1 = texelFetch(joints_t, int(2u * i + 1u));
        // This joint's weight in the Gaussian (0 for most: a sum of zeros, no branch).
        float wq = dot(w0, vec4(equal(j0, uvec4(joint)))) + dot(w1, vec4(equal(j1, uvec4(joint))));
        vec3 x = fetch3(means_t, i);
        if (offsets) x += fetch3(offsets_t, i);
        vec3 gw = wq * fetch3(v_posed_t, i);
        vec4 xh = vec4(x, 1.0);
        acc[0] += gw.x * xh;
        acc[1] += gw.y * xh;
        acc[2] += gw.z * xh;
    }
    uint out0 = (chunk * JOINTS + joint) * 12u;
    for (uint r = 0u; r < 3u; r++) {
        for (uint c = 0u; c < 4u; c++) pc.partial.v[out0 + 4u * r + c] = acc[r][c];
    }
}
#else
shared uint mask[2];
shared float sh[12][256];
shared float part[12][16];

void main() {
    uint chunk = gl_WorkGroupID.x;
    uint t = gl_LocalInvocationID.x;
    if (t < 2u) mask[t] = 0u;
    barrier();
    // This invocation's Gaussians: posed gradient g, skinned position x (offsets included).
    vec3 g[4];
    vec3 x[4];
    uvec4 j[8];
    vec4 w[8];
    for (uint q = 0u; q < 4u; q++) {
        uint i = chunk * ITEMS_PER_GROUP + q * 256u + t;
        g[q] = vec3(0.0);
        x[q] = vec3(0.0);
        j[2u * q] = uvec4(0u);
        j[2u * q + 1u] = uvec4(0u);
        w[2u * q] = vec4(0.0);
        w[2u * q + 1u] = vec4(0.0);
        if (i >= pc.n) continue;
        g[q] = vec3(pc.v_posed.v[3u * i], pc.v_posed.v[3u * i + 1u], pc.v_posed.v[3u * i + 2u]);
        x[q] = vec3(pc.means.v[3u * i], pc.means.v[3u * i + 1u], pc.means.v[3u * i + 2u]);
        if (uint64_t(pc.offsets) != 0ul) x[q] += vec3(pc.offsets.v[3u * i], pc.offsets.v[3u * i + 1u], pc.offsets.v[3u * i + 2u]);
        for (uint h = 0u; h < 2u; h++) {
            j[2u * q + h] = pc.joints.v[2u * i + h];
            w[2u * q + h] = pc.weights.v[2u * i + h];
            for (uint k = 0u; k < 4u; k++) {
                uint jj = j[2u * q + h][k];
                if (w[2u * q + h][k] != 0.0 && jj < JOINTS) atomicOr(mask[jj >> 5u], 1u << (jj & 31u));
            }
        }
    }
    barrier();
    uint m0 = mask[0];
    uint m1 = mask[1];
    for (uint joint = 0u; joint < JOINTS; joint++) {
        bool touched = ((joint < 32u ? m0 : m1) & (1u << (joint & 31u))) != 0u;
        uint out0 = (chunk * JOINTS + joint) * 12u;
        if (!touched) {
            if (t < 12u) pc.partial.v[out0 + t] = 0.0;
            continue;
        }
        float acc[12];
        for (uint k = 0u; k < 12u; k++) acc[k] = 0.0;
        for (uint q = 0u; q < 4u; q++) {
            float wq = 0.0;
            for (uint h = 0u; h < 2u; h++) {
                for (uint k = 0u; k < 4u; k++) if (j[2u * q + h][k] == joint) wq += w[2u * q + h][k];
            }
            vec3 gw = wq * g[q];
            for (uint r = 0u; r < 3u; r++) {
                acc[4u * r] += gw[r] * x[q].x;
                acc[4u * r + 1u] += gw[r] * x[q].y;
                acc[4u * r + 2u] += gw[r] * x[q].z;
                acc[4u * r + 3u] += gw[r];
            }
        }
        // Two fixed levels instead of an 8-step tree (barriers are the cost on CPU devices):
        // 192 invocations each add 16 of one value's 256, then 12 add those 16.
        for (uint k = 0u; k < 12u; k++) sh[k][t] = acc[k];
        barrier();
        if (t < 192u) {
            uint k = t / 16u, p = t % 16u;
            float s = 0.0;
            for (uint e = 0u; e < 16u; e++) s += sh[k][16u * p + e];
            part[k][p] = s;
        }
        barrier();
        if (t < 12u) {
            float s = 0.0;
            for (uint p = 0u; p < 16u; p++) s += part[t][p];
            pc.partial.v[out0 + t] = s;
        }
        // `sh` and `part` are read before the next joint overwrites them.
        barrier();
    }
}
#endif
