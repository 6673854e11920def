#version 460
//! maxpool_fwd: one invocation takes one output element of a k x k, stride-s max-pool without
//! padding (floor-sized output, as torch's and flax's defaults): the largest value of its
//! window, the first one in row-major order on ties (maxpool_bwd routes to the same one).
//! TEXELS (`maxpool_fwd_texels`, where storage loads are loops over the lanes: Mesa 22.3) reads
//! the input as texels.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

// The window's side (the push constants' ksize), fixed per pipeline so that its loops unroll
// (with TEXELS, `bench lpips`'s VGG pools 143-151 -> 107-115 ms on Mesa 22.3.6).
layout(constant_id = 0) const uint KS = 2u;

layout(push_constant, scalar) uniform Push {
    F32In  input_;     // [planes, H, W] f32
    F32Buf output_;    // out [planes, Ho, Wo] f32
    uint planes;
    uint height;
    uint width;
    uint out_h;
    uint out_w;
    uint ksize;      // = KS
    uint stride;
    uint _pad;
} pc;

#ifdef TEXELS
layout(set = 0, binding = 0) uniform textureBuffer input_t;   // input_
float input_at(uint i) { return texelFetch(input_t, int(i)).x; }
#else
float input_at(uint i) { return pc.input_.v[i]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint hw = pc.out_h * pc.out_w;
    if (i >= pc.planes * hw) return;
    uint plane = i / hw, r = i % hw;
    uint y0 = (r / pc.out_w) * pc.stride, x0 = (r % pc.out_w) * pc.stride;
    uint base = plane * pc.height * pc.width;
    float best = input_at(base + y0 * pc.width + x0);
    [[unroll]] for (uint ky = 0u; ky < KS; ky++) {
        [[unroll]] for (uint kx = 0u; kx < KS; kx++) {
            float v = input_at(base + (y0 + ky) * pc.width + x0 + kx);
            if (v > best) best = v;
        }
    }
    pc.output_.v[i] = best;
}
