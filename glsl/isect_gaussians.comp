#version 460
//! isect_gaussians: one invocation looks up the Gaussian of one sorted intersection through
//! its emission index, so the rasterizers read Gaussians directly. TEXELS
//! (`isect_gaussians_texels`, where a CPU driver's storage loads loop over the lanes) reads both
//! inputs as u32 texels.
#extension GL_EXT_samplerless_texture_functions : require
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

#ifdef TEXELS
layout(set = 0, binding = 0) uniform utextureBuffer emit_from_isect_t;     // [count] u32
layout(set = 0, binding = 1) uniform utextureBuffer gaussian_from_emit_t;  // [count] u32
uint emit_at(uint i) { return texelFetch(emit_from_isect_t, int(i)).x; }
uint gaussian_of(uint e) { return texelFetch(gaussian_from_emit_t, int(e)).x; }
#else
uint emit_at(uint i) { return pc.emit_from_isect.v[i]; }
uint gaussian_of(uint e) { return pc.gaussian_from_emit.v[e]; }
#endif

void main() {
    uint count = pc.state.v[0];
    uint base = flat_workgroup() * ITEMS_PER_GROUP;
    for (uint k = 0u; k < 16u; k++) {
        uint i = base + k * 256u + gl_LocalInvocationID.x;
        if (i >= count) return;
        pc.gaussian_from_isect.v[i] = gaussian_of(emit_at(i));
    }
}
