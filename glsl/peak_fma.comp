#version 460
//! peak_fma: one invocation runs `rounds` rounds of 12 vec4 multiply-adds on three independent
//! vec4 chains (96 flops a round) and stores a sum so nothing is optimised away: the device's
//! floating-point ceiling for `persona bench ceiling`.
//! The shape is what llvmpipe 22.3 runs fastest (measured on a Zen 3, where a native AVX2 loop
//! makes 225 GFLOP/s on two cores): every float of a lane is one vector register there, so
//! three vec4 chains are twelve registers, which fit AVX2's sixteen (the first version's eight
//! chains were 32 registers, spilled, and made 38 GFLOP/s), and twelve multiply-adds in flight
//! fill two pipes of four cycles' latency; four steps per chain and round (118-122 GFLOP/s)
//! beat two (37: the loop's own mask and branch per round), eight (98-102) and sixteen (69:
//! LLVM emits each component's steps as one dependent run, longer than the CPU's window).
//! llvmpipe 22.3 emits `fma` as a multiply and an add (no FMA instruction).
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32Buf out_;       // [invocations] f32
    uint rounds;
    float seed;
} pc;

void main() {
    uint i = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    vec4 a = vec4(pc.seed + float(i & 7u)), m = vec4(0.999999), c = vec4(1e-7);
    vec4 x0 = a, x1 = a + 1.0, x2 = a + 2.0;
    uint rounds = pc.rounds;
    for (uint k = 0u; k < rounds; k++) {
        x0 = fma(x0, m, c); x1 = fma(x1, m, c); x2 = fma(x2, m, c);
        x0 = fma(x0, m, c); x1 = fma(x1, m, c); x2 = fma(x2, m, c);
        x0 = fma(x0, m, c); x1 = fma(x1, m, c); x2 = fma(x2, m, c);
        x0 = fma(x0, m, c); x1 = fma(x1, m, c); x2 = fma(x2, m, c);
    }
    vec4 s = x0 + x1 + x2;
    pc.out_.v[i] = s.x + s.y + s.z + s.w;
}
