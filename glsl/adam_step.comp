#version 460
//! adam_step: one invocation updates one parameter with Adam (bias-corrected moments). A
//! non-finite gradient leaves its parameter and moments untouched and is counted, so NaN never
//! spreads into the parameters and the host can name the tensor after the step. With a guard,
//! nothing moves when the guard's flag is set (a frame whose intersections overflowed: the
//! step is redone with grown buffers, from the same parameters); a step over several renders
//! folds their flags into one guard first (`guard_or`).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32Buf param;     // [n] f32, updated in place
    F32In  grad;      // [n] f32
    F32Buf m;         // [n] f32 first moment
    F32Buf v;         // [n] f32 second moment
    U32Buf bad;       // [1] u32 count of non-finite gradients, accumulated
    U32In  guard;     // [8] u32 a sort's state (overflowed at 6), or 0 for none
    uint n;
    float lr;
    float beta1;
    float beta2;
    float eps;
    float bias1;      // 1 - beta1^t
    float bias2;      // 1 - beta2^t
    uint _pad;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    if (uint64_t(pc.guard) != 0ul && pc.guard.v[6] != 0u) return;
    float g = pc.grad.v[i];
    if (isnan(g) || isinf(g)) {
        atomicAdd(pc.bad.v[0], 1u);
        return;
    }
    float m = pc.beta1 * pc.m.v[i] + (1.0 - pc.beta1) * g;
    float v = pc.beta2 * pc.v.v[i] + (1.0 - pc.beta2) * g * g;
    pc.m.v[i] = m;
    pc.v.v[i] = v;
    pc.param.v[i] -= pc.lr * (m / pc.bias1) / (sqrt(v / pc.bias2) + pc.eps);
}
