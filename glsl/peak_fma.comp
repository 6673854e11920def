#version 460
//! peak_fma: one invocation runs `iterations` / 3 rounds of 24 vec4 multiply-adds on three
//! independent vec4 chains (64 flops per iteration) and stores a sum so nothing is optimised
//! away: the device's floating-point ceiling for `persona bench ceiling`.
//! Three vec4 chains are twelve independent multiply-adds in flight, enough to fill two FMA
//! pipes of four cycles' latency, and on a CPU device (llvmpipe keeps one vector register per
//! float of a lane, across eight or sixteen lanes) twelve registers, which fit AVX2's sixteen:
//! the first version's eight vec4 chains were 32 registers, spilled to the stack, and measured
//! 38 GFLOP/s where this one measures 75-78 on the same lavapipe (and a native AVX2 loop 225).
//! Twenty-four multiply-adds per round keep the loop's own cost small (eight per round: 48).
#extension GL_EXT_control_flow_attributes : require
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
    vec4 x0 = a, x1 = a + 1.0, x2 = a + 2.0;
    for (uint k = 0u; k < pc.iterations / 3u; k++) {
        [[unroll]] for (uint j = 0u; j < 8u; j++) {
            x0 = fma(x0, m, c); x1 = fma(x1, m, c); x2 = fma(x2, m, c);
        }
    }
    vec4 s = x0 + x1 + x2;
    pc.out_.v[i] = s.x + s.y + s.z + s.w;
}
