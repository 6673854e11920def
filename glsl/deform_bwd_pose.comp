#version 460
//! deform_bwd_pose: one invocation takes one gradient entry of the first layer's pose half from
//! S[d] = sum of dz_0 over the Gaussians whose dominant joint is d (`deform_bwd_reduce`'s
//! one-hot sums, all batches): b0 (sum over d), a pose column of W0 (S through the 4-ring mask
//! times the 6D pose) or a 6D pose value (W0's pose column transposed times the masked S).
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  s_joint;     // [22, H] f32
    U32In  ring;        // [22, 21] u32 4-ring masks
    F32In  pose6d;      // [21, 6] f32
    F32In  params;      // packed, W0 [H, 3C + 126] first
    F32Buf d_params;    // packed gradient, accumulated (b0 and W0's pose columns)
    F32Buf d_pose6d;    // out [21, 6] f32
    uint channels;
    uint hidden;
} pc;

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint H = pc.hidden, P = 3u * pc.channels, IN = P + 126u;
    if (t < H) {
        float s = 0.0;
        for (uint d = 0u; d < 22u; d++) s += pc.s_joint.v[d * H + t];
        pc.d_params.v[H * IN + t] += s;   // b0 follows W0
    } else if (t < H + 126u * H) {
        uint e = t - H, o = e / 126u, col = e % 126u, j = col / 6u;
        float s = 0.0;
        for (uint d = 0u; d < 22u; d++) if (pc.ring.v[d * 21u + j] != 0u) s += pc.s_joint.v[d * H + o];
        pc.d_params.v[o * IN + P + col] += s * pc.pose6d.v[col];
    } else if (t < H + 126u * H + 126u) {
        uint col = t - H - 126u * H;
        uint j = col / 6u;
        float s = 0.0;
        for (uint d = 0u; d < 22u; d++) {
            if (pc.ring.v[d * 21u + j] == 0u) continue;
            for (uint o = 0u; o < H; o++) s += pc.params.v[o * IN + P + col] * pc.s_joint.v[d * H + o];
        }
        pc.d_pose6d.v[col] = s;
    }
}
