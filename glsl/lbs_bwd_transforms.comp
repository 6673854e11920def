#version 460
//! lbs_bwd_transforms: one workgroup owns a chunk of 1024 Gaussians (four per invocation) and
//! writes, for every joint, the chunk's sum of weight * v_posed (x, 1)^T: its part of the
//! gradient of the joint's 3x4 transform (`lbs_bwd_transforms_sum` adds the chunks). The
//! joints the chunk touches are found first (an integer OR into a shared 64-bit mask), so only
//! those are reduced; each reduction has a fixed order, deterministic without float
//! atomics. Untouched joints get zeros. (One workgroup per joint walking all Gaussians read
//! every Gaussian's influences 55 times.)
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1024u;
const uint JOINTS = 55u;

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
