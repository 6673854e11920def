#version 460
//! expr_bwd: the gradient of the frame's expression coefficients from its canonical offsets'
//! gradient, g_c = sum over expressive entries m of dirs[m,:,c] . v_offsets[index[m]], in a
//! fixed order (the same bits every run). Pass 0: one invocation sums one coefficient over one
//! chunk of CHUNK entries into `partial`; pass 1: one invocation sums one coefficient's chunks
//! into `grad`. Each loop stays far under lavapipe's 65,535 iterations.
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

const uint CHUNK = 256u;

layout(push_constant, scalar) uniform Push {
    U32In  index;     // [M] u32 Gaussian of each expressive entry
    F32In  dirs;      // [M,3,E] f32 canonical-space expression directions
    F32In  v_offsets; // [N,3] f32 d loss / d canonical offsets
    F32Buf partial;   // [chunks, E] f32 scratch (pass 0 writes, pass 1 reads)
    F32Buf grad;      // out [E] f32 (pass 1)
    uint m;
    uint e;
    uint pass;
    uint _pad;
} pc;

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint chunks = (pc.m + CHUNK - 1u) / CHUNK;
    if (pc.pass == 0u) {
        if (t >= chunks * pc.e) return;
        uint chunk = t / pc.e, c = t % pc.e;
        float s = 0.0;
        uint end = min(pc.m, (chunk + 1u) * CHUNK);
        for (uint g = chunk * CHUNK; g < end; g++) {
            uint i = pc.index.v[g], b = 3u * pc.e * g + c;
            s += pc.dirs.v[b] * pc.v_offsets.v[3u * i] + pc.dirs.v[b + pc.e] * pc.v_offsets.v[3u * i + 1u] + pc.dirs.v[b + 2u * pc.e] * pc.v_offsets.v[3u * i + 2u];
        }
        pc.partial.v[t] = s;
    } else {
        if (t >= pc.e) return;
        float s = 0.0;
        for (uint k = 0u; k < chunks; k++) s += pc.partial.v[k * pc.e + t];
        pc.grad.v[t] = s;
    }
}
