#version 460
//! add_vectors: one invocation adds one element, out = a + b (out may be a): the refined
//! render's canonical means (base means plus the network's offsets) and the mean offsets'
//! gradient summed over the two renders.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  a;         // [n] f32
    F32In  b;         // [n] f32
    F32Buf out_;      // out [n] f32
    uint n;
    uint _pad;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    pc.out_.v[i] = pc.a.v[i] + pc.b.v[i];
}
