#version 460
//! peak_fma: one invocation runs `iterations` rounds of 8 independent vec4 multiply-adds (64
//! flops a round) and stores a sum so nothing is optimised away: the device's floating-point
//! ceiling for `persona bench ceiling`.
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32Buf out_;       // [invocations] f32
    uint iterations;
    float seed;
} pc;

void main() {
    uint i = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    vec4 a = vec4(pc.seed + float(i & 7u)), m = vec4(0.999999), c = vec4(1e-7);
    vec4 x0 = a, x1 = a + 1.0, x2 = a + 2.0, x3 = a + 3.0, x4 = a + 4.0, x5 = a + 5.0, x6 = a + 6.0, x7 = a + 7.0;
    for (uint k = 0u; k < pc.iterations; k++) {
        x0 = fma(x0, m, c); x1 = fma(x1, m, c); x2 = fma(x2, m, c); x3 = fma(x3, m, c);
        x4 = fma(x4, m, c); x5 = fma(x5, m, c); x6 = fma(x6, m, c); x7 = fma(x7, m, c);
    }
    vec4 s = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7;
    pc.out_.v[i] = s.x + s.y + s.z + s.w;
}
