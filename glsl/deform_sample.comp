#version 460
//! deform_sample: one invocation samples one Gaussian's triplane features (three planes,
//! bilinear, align_corners=false, zeros outside, planes xy | xz | yz) into a feature-major array
//! (`deform_dense`'s input): the first layer's triplane inputs.
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  triplane;   // [3, C, R, R] f32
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
    for (uint k = 0u; k < 3u; k++) {
        vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
        vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
        vec2 f0 = floor(ij), fr = ij - f0;
        ivec2 c0 = ivec2(f0);
        for (uint c = 0u; c < C; c++) {
            float s = 0.0;
            for (int t = 0; t < 4; t++) {
                ivec2 q = c0 + ivec2(t & 1, t >> 1);
                if (q.x < 0 || q.y < 0 || q.x >= int(R) || q.y >= int(R)) continue;
                float w = ((t & 1) == 0 ? 1.0 - fr.x : fr.x) * ((t >> 1) == 0 ? 1.0 - fr.y : fr.y);
                s += w * pc.triplane.v[((k * C + c) * R + uint(q.y)) * R + uint(q.x)];
            }
            pc.tri.v[(k * C + c) * pc.count + b] = s;
        }
    }
}
