#version 460
//! isect_gaussians: one invocation looks up the Gaussian of one sorted intersection through
//! its emission index, so the rasterizers read Gaussians directly.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
// Dispatched with the sort's indirect arguments: one workgroup per 4096-key block.
const uint ITEMS_PER_GROUP = 4096u;

layout(push_constant, scalar) uniform Push {
    U32In  emit_from_isect;      // [count] u32 sorted emission indices
    U32In  gaussian_from_emit;   // [count] u32
    U32In  state;                // [8] u32 from sort_setup: count at 0
    U32Buf gaussian_from_isect;  // out [count] u32
} pc;

void main() {
    uint count = pc.state.v[0];
    uint base = flat_workgroup() * ITEMS_PER_GROUP;
    for (uint k = 0u; k < 16u; k++) {
        uint i = base + k * 256u + gl_LocalInvocationID.x;
        if (i >= count) return;
        pc.gaussian_from_isect.v[i] = pc.gaussian_from_emit.v[pc.emit_from_isect.v[i]];
    }
}
