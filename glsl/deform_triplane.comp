#version 460
//! deform_triplane: one invocation samples one Gaussian's triplane features (three planes,
//! bilinear, align_corners=false, zeros outside, planes xy | xz | yz) and multiplies them by the
//! triplane columns of the first layer: the pose-independent half of the first layer, kept per
//! avatar.
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  triplane;   // [3, C, R, R] f32
    F32In  points;     // [N,3] f32 normalised template positions
    F32In  w0;         // [H, 3C + 126] f32 first layer
    F32Buf h_tri;      // out [N, H] f32
    uint n;
    uint channels;     // C
    uint res;          // R
    uint hidden;       // H
} pc;

void main() {
    uint i = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    uint C = pc.channels, R = pc.res, H = pc.hidden, IN = 3u * C + 126u;
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);
    float acc[MAX_HIDDEN];
    for (uint o = 0u; o < H; o++) acc[o] = 0.0;
    for (uint k = 0u; k < 3u; k++) {
        vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
        vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
        vec2 f0 = floor(ij);
        vec2 fr = ij - f0;
        ivec2 c0 = ivec2(f0);
        for (uint c = 0u; c < C; c++) {
            float s = 0.0;
            for (int dy = 0; dy < 2; dy++) {
                for (int dx = 0; dx < 2; dx++) {
                    ivec2 q = c0 + ivec2(dx, dy);
                    if (q.x < 0 || q.y < 0 || q.x >= int(R) || q.y >= int(R)) continue;
                    float w = (dx == 0 ? 1.0 - fr.x : fr.x) * (dy == 0 ? 1.0 - fr.y : fr.y);
                    s += w * pc.triplane.v[((k * C + c) * R + uint(q.y)) * R + uint(q.x)];
                }
            }
            uint col = k * C + c;
            for (uint o = 0u; o < H; o++) acc[o] += pc.w0.v[o * IN + col] * s;
        }
    }
    for (uint o = 0u; o < H; o++) pc.h_tri.v[i * H + o] = acc[o];
}
